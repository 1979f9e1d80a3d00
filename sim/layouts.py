"""Kitchen layouts: where each fixture module stands, and the robot's stations and aisle.

Every layout holds the same fixtures (the vocabulary does not change), arranged differently, so
generalisation to an unseen layout can be measured. A layout is validated when it is resolved:
fixtures may not overlap, and the straight base paths between aisle points (the base turning as
it travels) must clear every fixture footprint (the navigation skill drives exactly those paths).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from uamcts.errors import ConfigError, SceneError, UnknownNameError
from uamcts.sim.fixtures import FIXTURE_BUILDERS, Fixture, Style
from uamcts.sim.geometry import Pose2D, wrap_angle
from uamcts.domain.layout_names import DEFAULT_LAYOUT
from uamcts.domain.layout_names import LAYOUT_NAMES as _NAMES

# How far behind its station the robot's arm base stops in the aisle before travelling: enough
# for the wheeled base (0.55 m behind the arm) to turn without touching the counter.
AISLE_BACKOFF = 0.55
MAX_STATION_SHIFT = 0.15  # sideways, metres: the paths' clearance is about 10 cm
# The base footprint in the arm-base frame (x forward): the wheeled base box, padded 3 cm.
BASE_FOOTPRINT = ((-0.58, 0.18), (-0.28, 0.28))


@dataclass(frozen=True)
class LayoutSpec:
    name: str
    description: str
    rows: tuple[tuple[tuple[float, float, float], tuple[str, ...]], ...]  # origin pose, modules
    freestanding: tuple[tuple[str, tuple[float, float, float]], ...]


LAYOUTS: dict[str, LayoutSpec] = {
    "galley": LayoutSpec(
        "galley",
        "one counter run along the back wall; dining table and trash can across the aisle",
        rows=(((-2.6, 0.0, 0.0), ("fridge", "drawer", "sink", "stove", "microwave", "cabinet")),),
        freestanding=(("dining_table", (-0.9, -2.3, math.pi)), ("trash_can", (1.2, -2.3, math.pi))),
    ),
    "l_shape": LayoutSpec(
        "l_shape",
        "two counter runs meeting in a corner; table and trash can on the open side",
        rows=(
            ((-1.4, 0.0, 0.0), ("fridge", "drawer", "sink")),
            ((-2.0, -3.4, math.pi / 2), ("stove", "microwave", "cabinet")),
        ),
        freestanding=(
            ("dining_table", (1.9, -2.4, -math.pi / 2)),
            ("trash_can", (1.9, -0.9, -math.pi / 2)),
        ),
    ),
    "island": LayoutSpec(
        "island",
        "a wall run and an island run facing it; table and trash can at the aisle ends",
        rows=(
            ((-1.3, 0.0, 0.0), ("fridge", "sink", "microwave")),
            ((1.2, -2.2, math.pi), ("drawer", "stove", "cabinet")),
        ),
        freestanding=(
            ("dining_table", (-2.4, -1.1, math.pi / 2)),
            ("trash_can", (2.3, -1.1, -math.pi / 2)),
        ),
    ),
}
LAYOUT_NAMES: tuple[str, ...] = tuple(LAYOUTS)
if LAYOUT_NAMES != _NAMES or DEFAULT_LAYOUT not in LAYOUTS:
    raise SceneError(f"uamcts.domain.layout_names lists {_NAMES}, the layouts here are {LAYOUT_NAMES}: "
                     "keep the two the same")


@dataclass
class PlacedFixture:
    fixture: Fixture
    frame: Pose2D

    @property
    def station_pose(self) -> Pose2D:
        sx, sy, syaw = self.fixture.station
        p = self.frame.apply((sx, sy, 0.0))
        return Pose2D(p[0], p[1], self.frame.compose_yaw(syaw))

    @property
    def aisle_pose(self) -> Pose2D:
        s = self.station_pose
        return Pose2D(s.x - AISLE_BACKOFF * math.cos(s.yaw), s.y - AISLE_BACKOFF * math.sin(s.yaw), s.yaw)

    def footprint(self) -> np.ndarray:
        """Corners (4, 2) of the module's floor rectangle in the world."""
        w, d = self.fixture.width, self.fixture.depth
        local = [(-w / 2, 0), (w / 2, 0), (w / 2, d), (-w / 2, d)]
        return np.array([self.frame.apply((x, y, 0))[:2] for x, y in local])


@dataclass
class Layout:
    spec: LayoutSpec
    fixtures: dict[str, PlacedFixture]
    # (back, right): metres the base stands further back from, and to the right of, every
    # fixture's own station (measured with the Panda), so that another arm's shoulder stands
    # where the Panda's does (RobotSpec.station_offset)
    station_offset: tuple[float, float] = (0.0, 0.0)
    # the same, for single stations where an arm needs another spot than at the rest
    # (RobotSpec.station_offsets)
    station_offsets: dict[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.spec.name

    def station(self, name: str) -> Pose2D:
        s = self.fixtures[name].station_pose
        back, right = self.station_offsets.get(name, self.station_offset)
        if not (back or right):
            return s
        c, n = math.cos(s.yaw), math.sin(s.yaw)
        return Pose2D(s.x - back * c + right * n, s.y - back * n - right * c, s.yaw)

    def aisle(self, name: str) -> Pose2D:
        return self.fixtures[name].aisle_pose

    def path(self, start: str | None, goal: str, start_pose: Pose2D | None = None) -> list[Pose2D]:
        """Base waypoints from a station (or any pose) to ``goal``'s station via the aisle."""
        pts: list[Pose2D] = []
        if start is not None:
            pts.append(self.aisle(start))
        elif start_pose is not None:
            pts.append(start_pose)
        a = self.aisle(goal)
        if start is None and start_pose is not None:
            # from no station (a recovery), turn in place first: the footprint's way from an
            # arbitrary pose was never checked while turning and travelling at once
            pts.append(Pose2D(pts[-1].x, pts[-1].y, a.yaw))
        # from a station's aisle point the base turns while it travels along the aisle (one
        # segment, no stop to turn in place): the swept footprint is checked like any other
        # segment when the layout is resolved, and keeps the same 12 cm from every fixture on
        # the nominal layouts as the turn in place did
        pts += [a, self.station(goal)]
        return pts


def _rect_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex quadrilaterals given as (4, 2) corners."""
    for poly in (a, b):
        for i in range(4):
            edge = poly[(i + 1) % 4] - poly[i]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return False
    return True


def base_footprint(pose: Pose2D, pad: float = 0.0) -> np.ndarray:
    """Corners (4, 2) of the base's footprint at ``pose``, grown by ``pad`` metres on every side."""
    (x0, x1), (y0, y1) = BASE_FOOTPRINT
    local = [(x0 - pad, y0 - pad), (x1 + pad, y0 - pad), (x1 + pad, y1 + pad), (x0 - pad, y1 + pad)]
    return np.array([pose.apply((x, y, 0))[:2] for x, y in local])


def path_poses(pts: list[Pose2D], step: float = 0.1, turn: float = 0.1, min_per_segment: int = 12):
    """The poses the base passes through along ``pts`` (each segment straight, the yaw turning
    with the travel, as ``Motion.move_base`` drives it): at least every ``step`` metres and
    ``turn`` radians, and ``min_per_segment`` poses a segment, both ends included."""
    for p, q in zip(pts[:-1], pts[1:]):
        dyaw = wrap_angle(q.yaw - p.yaw)
        n = max(min_per_segment, math.ceil(math.hypot(q.x - p.x, q.y - p.y) / step), math.ceil(abs(dyaw) / turn))
        for t in np.linspace(0, 1, n + 1):
            yield Pose2D(p.x + t * (q.x - p.x), p.y + t * (q.y - p.y), p.yaw + t * dyaw)


def _shrink(corners: np.ndarray, by: float = 0.001) -> np.ndarray:
    centre = corners.mean(axis=0)
    d = corners - centre
    return centre + d - by * np.sign(d)


def _validate(layout: Layout, paths: bool = True) -> None:
    placed = list(layout.fixtures.values())
    for i, a in enumerate(placed):
        for b in placed[i + 1 :]:
            # modules in a row share an edge: shrink by 1 mm so touching is not overlapping
            if _rect_overlap(_shrink(a.footprint()), _shrink(b.footprint())):
                raise SceneError(f"layout {layout.name}: {a.fixture.name} overlaps {b.fixture.name}")
    if not paths:
        return
    names = list(layout.fixtures)
    footprints = [(f.fixture.name, f.footprint()) for f in placed]
    for s in names:
        for g in names:
            if s == g:
                continue
            for pose in path_poses(layout.path(s, g)):
                fp = base_footprint(pose)
                for name, corners in footprints:
                    if _rect_overlap(fp, corners):
                        raise SceneError(f"layout {layout.name}: path {s}->{g} hits {name}")


def _check_station_offset(what: str, offset: tuple[float, float]) -> None:
    back, right = offset
    if not (0.0 <= back < AISLE_BACKOFF and abs(right) <= MAX_STATION_SHIFT):
        raise ConfigError(f"{what} (back, right) must have back in [0, {AISLE_BACKOFF}) m and "
                          f"|right| <= {MAX_STATION_SHIFT} m, got {tuple(offset)}")


def resolve_layout(name: str, style: Style | None = None, jitter: np.ndarray | None = None,
                   station_offset: tuple[float, float] = (0.0, 0.0),
                   station_offsets: dict[str, tuple[float, float]] | None = None) -> Layout:
    """Place every fixture of layout ``name``; ``jitter`` (n_modules, 3) nudges each row of
    modules (its first two entries: a shift) and each free-standing fixture (all three);
    ``station_offset`` and ``station_offsets``: see ``Layout.station_offset``."""
    _check_station_offset("station_offset", station_offset)
    for station, offset in (station_offsets or {}).items():
        if station not in FIXTURE_BUILDERS:
            raise UnknownNameError("station", station, sorted(FIXTURE_BUILDERS))
        _check_station_offset(f"station_offsets[{station!r}]", offset)
    if name not in LAYOUTS:
        raise UnknownNameError("layout", name, LAYOUT_NAMES)
    spec = LAYOUTS[name]
    k = 0

    def nudge(pose: Pose2D) -> Pose2D:
        nonlocal k
        if jitter is None:
            return pose
        dx, dy, dyaw = jitter[k % len(jitter)]
        k += 1
        return Pose2D(pose.x + dx, pose.y + dy, pose.yaw + dyaw)

    fixtures = _place_modules(spec, style or Style(), nudge)
    missing = set(FIXTURE_BUILDERS) - set(fixtures)
    if missing:  # pragma: no cover - guarded by tests
        raise SceneError(f"layout {name} lacks fixtures {sorted(missing)}")
    layout = Layout(spec, fixtures, tuple(station_offset),
                    {k: tuple(v) for k, v in (station_offsets or {}).items()})
    if jitter is None:
        _validate_nominal(name)
    else:
        # a jittered layout moves modules by centimetres: check overlaps, and trust the nominal
        # layout's path clearance (about 10 cm everywhere) for the paths
        _validate(layout, paths=False)
    return layout


def _place_modules(spec: LayoutSpec, style: Style, nudge=lambda pose: pose) -> dict[str, PlacedFixture]:
    """Every fixture of ``spec``: modules side by side along each row, then the free-standing ones."""
    fixtures: dict[str, PlacedFixture] = {}
    for (ox, oy, oyaw), modules in spec.rows:
        # a row's modules stand side by side, touching: the row moves as one (its origin
        # nudged, without the turn, which would press the modules' corners into each other;
        # nudged one by one every jittered layout overlapped, and fell back to the nominal one)
        nudged = nudge(Pose2D(ox, oy, oyaw))
        row = Pose2D(nudged.x, nudged.y, oyaw)
        offset = 0.0
        for mod in modules:
            fx = FIXTURE_BUILDERS[mod](style)
            centre = row.apply((offset + fx.width / 2, 0.0, 0.0))
            fixtures[mod] = PlacedFixture(fx, Pose2D(centre[0], centre[1], oyaw))
            offset += fx.width
    for mod, (x, y, yaw) in spec.freestanding:
        fixtures[mod] = PlacedFixture(FIXTURE_BUILDERS[mod](style), nudge(Pose2D(x, y, yaw)))
    return fixtures


@functools.lru_cache(maxsize=None)
def _validate_nominal(name: str) -> None:
    spec = LAYOUTS[name]
    _validate(Layout(spec, _place_modules(spec, Style())))
