"""Optimal plans in the symbolic domain: A* with an admissible heuristic (and BFS to check it).

Every primitive costs 1, so an optimal plan is a shortest action sequence from the initial facts
to a state satisfying the goal (a conjunction of positive and negative fact literals).

The heuristic (:func:`heuristic`) is a sum of lower bounds over DISJOINT classes of actions, so it
never overestimates:

* puts and pickups: an object that must still visit k distinct receptacles (the sink basin to be
  cleaned, the fridge to be cooled, a microwave or burner to be heated, its goal receptacle)
  needs k puts and k pickups (one fewer if it is in the hand now); a held non-goal object must be
  put down before anything that needs an empty hand;
* slices: one per goal slice that does not exist yet, plus picking up (and, if the slice must then
  move, putting down) a knife, plus moving the loaf onto a surface if it is in a container;
* opens and closes: a closed container that a goal object must leave or enter is opened once;
  a door that is (or will be) open and must end closed is closed once; cooling needs one close of
  the fridge;
* toggles: the faucet on once if something must be cleaned (and off again if the goal wants it
  off), one heater on if something must be heated and no burner runs, appliances on now that must
  end off are switched off;
* navigation: every station where one of the counted actions must happen, other than the current
  one, needs one navigate;
* the one-arm door dance, at most one per container: (a) a goal object must leave container ``r``
  that must end closed, and none of its remaining destinations is at ``r``'s station: after the
  pickup the hand must be emptied before ``close(r)``, either by an extra put (and pickup) at that
  station or by coming back to it later; (b) a goal object not in the hand must enter the closed
  container ``r`` and lies at another station, with no other destination at ``r``'s station:
  ``open(r)`` needs an empty hand, so the robot visits ``r``'s station, fetches the object and
  comes back, or sets the object down there on an extra receptacle. Either way one more action
  (a navigate to that station, or a put) than the other terms count; the stations differ
  between containers (one door per station), so these extra actions are distinct.

Visited states are keyed by the canonical compact tuple of :mod:`uamcts.domain.rules` (a
bijection with the packed fact vector of a consistent state). A node cap and a depth cap raise
:class:`SearchLimitError`; an exhausted search raises :class:`NoPlanError`.
"""

from __future__ import annotations

import heapq
import itertools
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from uamcts.errors import UamctsError
from uamcts.domain import rules as D
from uamcts.domain.vocabulary import ACTIONS, FACT_INDEX, Action

class PlanningError(UamctsError):
    """The symbolic search could not produce a plan."""

class SearchLimitError(PlanningError):
    """The search hit its node or depth cap before finding a plan."""

class NoPlanError(PlanningError):
    """No action sequence reaches the goal from these facts."""

# --------------------------------------------------------------------------------------------
# Goals
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Goal:
    """A conjunction: every fact in ``true`` holds and none in ``false`` does (fact keys)."""

    true: tuple[str, ...] = ()
    false: tuple[str, ...] = ()
    _compiled: tuple = field(default=(), repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        from uamcts.errors import UnknownNameError

        object.__setattr__(self, "true", tuple(self.true))
        object.__setattr__(self, "false", tuple(self.false))
        for key in self.true + self.false:
            if key not in FACT_INDEX:
                raise UnknownNameError("fact", key, FACT_INDEX)
        object.__setattr__(self, "_compiled", _compile(self.true, self.false))

    def satisfied(self, facts: np.ndarray) -> bool:
        facts = np.asarray(facts, dtype=bool)
        return all(facts[FACT_INDEX[k]] for k in self.true) and not any(
            facts[FACT_INDEX[k]] for k in self.false
        )

    def unsatisfied(self, facts: np.ndarray) -> list[str]:
        """The literals that fail, as ``"open(fridge)"`` / ``"not open(fridge)"``."""
        facts = np.asarray(facts, dtype=bool)
        out = [k for k in self.true if not facts[FACT_INDEX[k]]]
        out += [f"not {k}" for k in self.false if facts[FACT_INDEX[k]]]
        return out

@dataclass(frozen=True)
class _Compiled:
    checks: tuple  # (kind, a, b, want)
    loc_goal: dict  # object -> receptacle
    clean: int
    hot: int
    cold: int
    closed: int  # receptacle bitmask that must end closed
    off: int  # appliance bitmask that must end off
    objects: tuple[int, ...]  # goal objects (location or property)

def _compile(true: tuple[str, ...], false: tuple[str, ...]) -> _Compiled:
    checks = []
    loc_goal: dict[int, int] = {}
    clean = hot = cold = closed = off = 0
    for want, keys in ((True, true), (False, false)):
        for key in keys:
            kind, a, b = D._DECODE[FACT_INDEX[key]]
            checks.append((kind, a, b, want))
            if want and kind == 2:
                loc_goal[a] = b
            elif want and kind == 5:
                clean |= 1 << a
            elif want and kind == 7:
                hot |= 1 << a
            elif want and kind == 8:
                cold |= 1 << a
            elif not want and kind == 3:
                closed |= 1 << a
            elif not want and kind == 4:
                off |= 1 << a
    objs = set(loc_goal)
    for m in (clean, hot, cold):
        objs |= {o for o in range(D.NO) if m >> o & 1}
    return _Compiled(tuple(checks), loc_goal, clean, hot, cold, closed, off, tuple(sorted(objs)))

def _holds(s: D.Compact, kind: int, a: int, b: int) -> bool:
    if kind == 0:
        return s.station == a
    if kind == 1:
        return s.held == a
    if kind == 2:
        return s.loc[a] == b
    if kind == 3:
        return bool(s.opened >> a & 1)
    if kind == 4:
        return bool(s.on >> a & 1)
    if kind == 5:
        return bool(s.clean >> a & 1)
    if kind == 6:
        return bool(s.sliced >> a & 1)
    if kind == 7:
        return bool(s.hot >> a & 1)
    return bool(s.cold >> a & 1)

def goal_test(s: D.Compact, goal: Goal) -> bool:
    return all(_holds(s, k, a, b) == w for k, a, b, w in goal._compiled.checks)

# --------------------------------------------------------------------------------------------
# Heuristic
# --------------------------------------------------------------------------------------------

_HEAT = -2  # pseudo-receptacle: "some microwave or burner"
_HEAT_PLACES = frozenset((D.MICROWAVE_R, *D.BURNERS_R))
_HEATERS = (1 << D.MICROWAVE_A) | sum(1 << a for a in D.BURNER_REC)
_BURNERS_ON = sum(1 << a for a in D.BURNER_REC)
_HEAT_STATIONS = frozenset(D.REC_STATION[r] for r in _HEAT_PLACES)

def _closed(s: D.Compact, r: int) -> bool:
    return D.REC_OPENABLE[r] and not s.opened >> r & 1

def heuristic(s: D.Compact, goal: Goal) -> int:
    """An admissible lower bound on the number of actions from ``s`` to ``goal``."""
    g: _Compiled = goal._compiled
    puts = picks = slices = toggles = 0
    stations: set[int] = set()
    need_open = 0
    cold_needed = clean_needed = heat_needed = False
    dance = 0  # containers whose door forces an extra visit or an extra put (one arm)
    goal_objs = g.objects

    for o in goal_objs:
        cur = s.loc[o]
        held = s.held == o
        exists = held or cur >= 0
        target = g.loc_goal.get(o, -1)
        W: set[int] = set()
        if g.clean >> o & 1 and not s.clean >> o & 1:
            clean_needed = True
            if cur != D.SINK_BASIN:
                W.add(D.SINK_BASIN)
        if g.cold >> o & 1 and not s.cold >> o & 1:
            cold_needed = True
            if cur != D.FRIDGE:
                W.add(D.FRIDGE)
        if g.hot >> o & 1 and not s.hot >> o & 1:
            heat_needed = True
            if cur not in _HEAT_PLACES:
                W.add(_HEAT)
        if target >= 0 and cur != target:
            if target in _HEAT_PLACES:
                W.discard(_HEAT)
            W.add(target)
        if not exists and D.IS_SLICE[o]:
            loaf = next(lf for lf, sl in D.SLICE_OF_LOAF.items() if sl == o)
            if target >= 0 and not D.REC_CONTAINER[target]:
                W.discard(target)  # the slice may appear right there
            if not s.sliced >> loaf & 1:
                slices += 1
                # the knife
                if s.held < 0 or not D.IS_KNIFE[s.held]:
                    knives = [k for k in D.KNIVES if k not in goal_objs]
                    if knives and len(D.KNIVES) == 1:
                        k = knives[0]
                        picks += 1
                        if W:
                            puts += 1
                        kr = s.loc[k]
                        if kr >= 0:
                            stations.add(D.REC_STATION[kr])
                            if _closed(s, kr):
                                need_open |= 1 << kr
                elif W and s.held not in goal_objs:
                    puts += 1  # the held knife goes down before the slice is picked up
                # the loaf must lie on a surface
                if loaf not in goal_objs:
                    lr = s.loc[loaf]
                    if s.held == loaf:
                        puts += 1
                    elif lr >= 0 and D.REC_CONTAINER[lr]:
                        puts += 1
                        picks += 1
                        stations.add(D.REC_STATION[lr])
                        if _closed(s, lr):
                            need_open |= 1 << lr
            cur = -1
        n = len(W)
        puts += n
        p = max(0, n - held)
        picks += p
        for r in W:
            if r >= 0:
                stations.add(D.REC_STATION[r])
                if _closed(s, r):
                    need_open |= 1 << r
        if p > 0 and cur >= 0:
            stations.add(D.REC_STATION[cur])
            if _closed(s, cur):
                need_open |= 1 << cur
        # one arm: the door dance (see the module docstring)
        if cur >= 0 and W:
            w_st = {D.REC_STATION[r] for r in W if r >= 0}
            if _HEAT in W:
                w_st |= _HEAT_STATIONS
            cst = D.REC_STATION[cur]
            if D.REC_OPENABLE[cur] and g.closed >> cur & 1 and cst not in w_st:
                dance |= 1 << cur  # leaving a door that must end closed
            if not held:
                for r in W:
                    if r < 0 or not _closed(s, r):
                        continue
                    rst = D.REC_STATION[r]
                    if rst == cst or (_HEAT in W and rst in _HEAT_STATIONS):
                        continue
                    if any(x != r and x >= 0 and D.REC_STATION[x] == rst for x in W):
                        continue
                    dance |= 1 << r  # entering a closed door, the object fetched from elsewhere

    # toggles
    faucet_on = s.on >> D.FAUCET & 1
    if clean_needed and not faucet_on:
        toggles += 1
        stations.add(D.APP_STATION[D.FAUCET])
        if g.off >> D.FAUCET & 1:
            toggles += 1
    heat_toggle = heat_needed and not (s.on & _BURNERS_ON)
    if heat_toggle:
        toggles += 1
        if (g.off & _HEATERS) == _HEATERS and not (s.on & _HEATERS):
            toggles += 1
    for a in range(D.NA):
        if g.off >> a & 1 and s.on >> a & 1:
            toggles += 1
            stations.add(D.APP_STATION[a])

    opens = bin(need_open).count("1")
    close_mask = (s.opened | need_open) & g.closed
    if cold_needed:
        close_mask |= 1 << D.FRIDGE
    closes = bin(close_mask).count("1")
    for r in range(D.NR):
        if (need_open | close_mask) >> r & 1:
            stations.add(D.REC_STATION[r])

    # a held object that is not part of the goal must go down before any empty-hand action
    if s.held >= 0 and s.held not in goal_objs and not (slices and D.IS_KNIFE[s.held]):
        if picks or opens or closes or toggles:
            puts += 1

    stations.discard(s.station)
    extra = bin(dance).count("1")
    return len(stations) + puts + picks + slices + toggles + opens + closes + extra

# --------------------------------------------------------------------------------------------
# Search
# --------------------------------------------------------------------------------------------

DEFAULT_MAX_NODES = 400_000
DEFAULT_MAX_DEPTH = 60

@dataclass(frozen=True)
class SearchResult:
    plan: tuple[Action, ...]
    expanded: int
    generated: int

    @property
    def length(self) -> int:
        return len(self.plan)

    @property
    def names(self) -> list[str]:
        return [a.name for a in self.plan]

def _as_goal(goal) -> Goal:
    if isinstance(goal, Goal):
        return goal
    inner = getattr(goal, "goal", None)  # a Task
    if isinstance(inner, Goal):
        return inner
    raise TypeError(f"expected a Goal or a Task, got {type(goal).__name__}")

def _reconstruct(parent: dict, s) -> tuple[Action, ...]:
    plan = []
    while True:
        prev = parent[s]
        if prev is None:
            break
        s, a = prev
        plan.append(ACTIONS[a])
    return tuple(reversed(plan))

def search(
    facts: np.ndarray,
    goal,
    *,
    method: str = "astar",
    max_nodes: int = DEFAULT_MAX_NODES,
    max_depth: int = DEFAULT_MAX_DEPTH,
) -> SearchResult:
    """An optimal plan from ``facts`` to ``goal`` (a :class:`Goal` or a Task).

    ``method`` is ``"astar"`` (default) or ``"bfs"`` (uninformed; for checking the heuristic on
    small problems). Deterministic: ties break by depth, then by insertion order (action index).
    """
    goal = _as_goal(goal)
    start = D.to_compact(facts)
    if method == "bfs":
        return _bfs(start, goal, max_nodes, max_depth)
    if method != "astar":
        from uamcts.errors import UnknownNameError

        raise UnknownNameError("search method", method, ("astar", "bfs"))
    return _astar(start, goal, max_nodes, max_depth)

def _astar(start, goal: Goal, max_nodes: int, max_depth: int) -> SearchResult:
    tie = itertools.count()
    best = {start: 0}
    parent = {start: None}
    heap = [(heuristic(start, goal), 0, next(tie), start)]
    expanded = generated = 0
    depth_cut = False
    while heap:
        f, neg_g, _, s = heapq.heappop(heap)
        g = -neg_g
        if g > best[s]:
            continue
        if goal_test(s, goal):
            return SearchResult(_reconstruct(parent, s), expanded, generated)
        if g >= max_depth:
            depth_cut = True
            continue
        expanded += 1
        if expanded > max_nodes:
            raise SearchLimitError(f"search expanded more than {max_nodes} nodes without a plan")
        ng = g + 1
        for a, t in D.successors(s):
            generated += 1
            if ng < best.get(t, 1 << 30):
                best[t] = ng
                parent[t] = (s, a)
                heapq.heappush(heap, (ng + heuristic(t, goal), -ng, next(tie), t))
    if depth_cut:
        raise SearchLimitError(f"no plan within {max_depth} actions")
    raise NoPlanError("no action sequence reaches the goal")

def _bfs(start, goal: Goal, max_nodes: int, max_depth: int) -> SearchResult:
    parent = {start: None}
    frontier = deque([(start, 0)])
    expanded = generated = 0
    depth_cut = False
    if goal_test(start, goal):
        return SearchResult((), 0, 0)
    while frontier:
        s, g = frontier.popleft()
        if g >= max_depth:
            depth_cut = True
            continue
        expanded += 1
        if expanded > max_nodes:
            raise SearchLimitError(f"search expanded more than {max_nodes} nodes without a plan")
        for a, t in D.successors(s):
            generated += 1
            if t in parent:
                continue
            parent[t] = (s, a)
            if goal_test(t, goal):
                return SearchResult(_reconstruct(parent, t), expanded, generated)
            frontier.append((t, g + 1))
    if depth_cut:
        raise SearchLimitError(f"no plan within {max_depth} actions")
    raise NoPlanError("no action sequence reaches the goal")

def optimal_plan(facts: np.ndarray, goal, **kw) -> list[Action]:
    """The optimal action list (see :func:`search`)."""
    return list(search(facts, goal, **kw).plan)

def optimal_length(facts: np.ndarray, goal, **kw) -> int:
    """The length of an optimal plan (0 when the goal already holds)."""
    return search(facts, goal, **kw).length

def goal_from_literals(true: Iterable[str] = (), false: Iterable[str] = ()) -> Goal:
    return Goal(tuple(true), tuple(false))

__all__ = [
    "Goal",
    "NoPlanError",
    "PlanningError",
    "SearchLimitError",
    "SearchResult",
    "goal_from_literals",
    "heuristic",
    "optimal_length",
    "optimal_plan",
    "search",
]
