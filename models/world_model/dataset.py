"""World-model datasets: sharded safetensors files plus a JSON manifest.

A dataset directory holds::

    dataset.json             the manifest (schema, vocabulary hash, source, counts, command, shards)
    shard-00000.safetensors  one shard: a fixed number of transitions from whole episodes

Each transition keeps the State (facts, features), the Action (index), the next State and the
Outcome (success and violation kind). Facts are stored bit-packed. A shard's safetensors header
carries its own JSON metadata (schema, vocabulary hash, source, job key, the episodes it holds),
so a shard written just before a kill and not yet in the manifest is recognised and adopted when
the collection is resumed. Nothing is pickled: safetensors and JSON only.

Violation codes: 0 = success (no violation), then ``1 + list(Violation).index(kind)``.

Schema 2 adds the column ``probe``: True for an *action probe*, an extra action tried at a visited
state without moving on (the episode goes on from the state before it; see :mod:`.collect`).
Probes share the episode id and step of the trajectory transition taken at that state. Schema 1
datasets (no probes) still load, with ``probe`` all False.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uamcts.errors import DatasetError
from uamcts.domain.outcome import Violation
from uamcts.domain.state import NUM_FEATURES
from uamcts.domain.vocabulary import NUM_ACTIONS, NUM_FACTS, vocabulary_hash

SCHEMA_VERSION = 2
READABLE_SCHEMAS = (1, 2)  # schema 1: no probe column (read as no probes)
MANIFEST = "dataset.json"
KIND = "uamcts-wm-transitions"
VIOLATIONS: tuple[Violation, ...] = tuple(Violation)
VIOLATION_NAMES: tuple[str, ...] = ("none",) + tuple(v.value for v in VIOLATIONS)


def violation_code(v: Violation | None) -> int:
    return 0 if v is None else 1 + VIOLATIONS.index(Violation(v))


def violation_of(code: int) -> Violation | None:
    return None if int(code) == 0 else VIOLATIONS[int(code) - 1]


@dataclass
class Transitions:
    """A column store of transitions (all arrays share the first dimension N)."""

    facts: np.ndarray  # bool [N, F]
    features: np.ndarray  # float32 [N, D]
    actions: np.ndarray  # int64 [N]
    next_facts: np.ndarray  # bool [N, F]
    next_features: np.ndarray  # float32 [N, D]
    success: np.ndarray  # bool [N]
    violation: np.ndarray  # int8 [N] (see module docstring)
    episode: np.ndarray  # int64 [N]: episode id, unique within the collection
    step: np.ndarray  # int32 [N]: index of the transition in its episode
    episodes: list[dict] = field(default_factory=list)  # per-episode metadata (id, task, layout, ...)
    probe: np.ndarray | None = None  # bool [N]: an action probe (off the trajectory); None = no probes
    # bool [N]: the row came from the physics source. Not stored in shards (a dataset has one
    # source, in its manifest): set by :func:`load_dataset`, so that rows of several datasets can
    # be told apart once concatenated (:func:`load_datasets`). None = no physics rows.
    physics: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.actions)
        self.probe = np.zeros(n, bool) if self.probe is None else np.asarray(self.probe, bool)
        self.physics = np.zeros(n, bool) if self.physics is None else np.asarray(self.physics, bool)

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    def subset(self, idx: np.ndarray) -> "Transitions":
        idx = np.asarray(idx)
        keep = set(np.unique(self.episode[idx]).tolist())
        return Transitions(
            self.facts[idx], self.features[idx], self.actions[idx], self.next_facts[idx],
            self.next_features[idx], self.success[idx], self.violation[idx], self.episode[idx],
            self.step[idx], [e for e in self.episodes if e["id"] in keep], self.probe[idx],
            self.physics[idx],
        )

    @staticmethod
    def concatenate(parts: list["Transitions"]) -> "Transitions":
        if not parts:
            return Transitions.empty()
        cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
        return Transitions(
            cat("facts"), cat("features"), cat("actions"), cat("next_facts"), cat("next_features"),
            cat("success"), cat("violation"), cat("episode"), cat("step"),
            [e for p in parts for e in p.episodes], cat("probe"), cat("physics"),
        )

    @staticmethod
    def empty() -> "Transitions":
        return Transitions(
            np.zeros((0, NUM_FACTS), bool), np.zeros((0, NUM_FEATURES), np.float32),
            np.zeros(0, np.int64), np.zeros((0, NUM_FACTS), bool),
            np.zeros((0, NUM_FEATURES), np.float32), np.zeros(0, bool), np.zeros(0, np.int8),
            np.zeros(0, np.int64), np.zeros(0, np.int32), [],
        )

    def episode_slices(self) -> list[np.ndarray]:
        """Indices of each episode's trajectory transitions (probes left out), in step order."""
        order = np.lexsort((self.step, self.episode))
        order = order[~self.probe[order]]
        ep = self.episode[order]
        cuts = np.flatnonzero(np.diff(ep)) + 1
        return np.split(order, cuts) if len(order) else []

    def counts(self) -> dict:
        v = np.bincount(self.violation.astype(np.int64), minlength=len(VIOLATION_NAMES))
        return {
            "transitions": len(self),
            "episodes": int(len(np.unique(self.episode))),
            "successes": int(self.success.sum()),
            "failures": int((~self.success).sum()),
            "probes": int(self.probe.sum()),
            "violations": {VIOLATION_NAMES[i]: int(v[i]) for i in range(1, len(VIOLATION_NAMES))},
        }


class TransitionBuffer:
    """Append one transition at a time; :meth:`freeze` makes a :class:`Transitions`."""

    def __init__(self) -> None:
        self.rows: dict[str, list] = {k: [] for k in (
            "facts", "features", "actions", "next_facts", "next_features", "success", "violation",
            "episode", "step", "probe")}
        self.episodes: list[dict] = []

    def __len__(self) -> int:
        return len(self.rows["actions"])

    def add(self, state, action: int, next_state, outcome, episode: int, step: int, probe: bool = False) -> None:
        r = self.rows
        r["facts"].append(np.asarray(state.facts, bool))
        r["features"].append(np.asarray(state.features, np.float32))
        r["actions"].append(int(action))
        r["next_facts"].append(np.asarray(next_state.facts, bool))
        r["next_features"].append(np.asarray(next_state.features, np.float32))
        r["success"].append(bool(outcome.success))
        r["violation"].append(violation_code(outcome.violation))
        r["episode"].append(int(episode))
        r["step"].append(int(step))
        r["probe"].append(bool(probe))

    def freeze(self) -> Transitions:
        if not len(self):
            t = Transitions.empty()
            t.episodes = list(self.episodes)
            return t
        r = self.rows
        return Transitions(
            np.stack(r["facts"]), np.stack(r["features"]).astype(np.float32),
            np.asarray(r["actions"], np.int64), np.stack(r["next_facts"]),
            np.stack(r["next_features"]).astype(np.float32), np.asarray(r["success"], bool),
            np.asarray(r["violation"], np.int8), np.asarray(r["episode"], np.int64),
            np.asarray(r["step"], np.int32), list(self.episodes), np.asarray(r["probe"], bool),
        )


# --------------------------------------------------------------------------------------------
# Shards
# --------------------------------------------------------------------------------------------


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def write_shard(path: Path, data: Transitions, meta: dict) -> dict:
    """Write ``data`` atomically (temporary file + rename); returns the shard's manifest entry."""
    from safetensors.numpy import save_file

    tensors = {
        "facts": np.packbits(data.facts, axis=1),
        "features": np.ascontiguousarray(data.features, np.float32),
        "actions": data.actions.astype(np.int16),
        "next_facts": np.packbits(data.next_facts, axis=1),
        "next_features": np.ascontiguousarray(data.next_features, np.float32),
        "success": data.success.astype(np.uint8),
        "violation": data.violation.astype(np.int8),
        "episode": data.episode.astype(np.int64),
        "step": data.step.astype(np.int32),
        "probe": data.probe.astype(np.uint8),
    }
    header = dict(meta, schema_version=SCHEMA_VERSION, vocabulary_hash=vocabulary_hash(),
                  num_facts=NUM_FACTS, transitions=len(data), episodes=data.episodes)
    path = Path(path)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    # one metadata key: safetensors writes several in a per-process random order, and the shard's
    # bytes (hence its sha256) must not depend on the process that wrote it
    save_file(tensors, str(tmp), metadata={"uamcts": json.dumps(header)})
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)
    c = data.counts()
    return {"file": path.name, "key": meta.get("key"), "transitions": len(data),
            "episodes": c["episodes"], "successes": c["successes"], "probes": c["probes"],
            "violations": c["violations"], "sha256": _sha256(path)}


def read_shard_header(path: Path) -> dict:
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="numpy") as f:
            md = f.metadata() or {}
        return json.loads(md["uamcts"])
    except Exception as err:  # noqa: BLE001 - any parse failure means a damaged shard
        raise DatasetError(f"dataset shard {path} is damaged or not a shard ({err})") from None


def read_shard(path: Path) -> Transitions:
    from safetensors import safe_open

    path = Path(path)
    try:
        with safe_open(str(path), framework="numpy") as f:
            md = f.metadata() or {}
            t = {k: f.get_tensor(k) for k in f.keys()}
        header = json.loads(md["uamcts"])
        episodes = header.get("episodes", [])
    except Exception as err:  # noqa: BLE001
        raise DatasetError(f"dataset shard {path} is damaged ({err})") from None
    if header.get("vocabulary_hash") != vocabulary_hash():
        raise DatasetError(
            f"dataset shard {path} was made for scene vocabulary {header.get('vocabulary_hash')}, "
            f"this scene has {vocabulary_hash()}")
    n = int(header["transitions"])
    try:
        data = Transitions(
            np.unpackbits(t["facts"], axis=1, count=NUM_FACTS).astype(bool),
            t["features"].astype(np.float32), t["actions"].astype(np.int64),
            np.unpackbits(t["next_facts"], axis=1, count=NUM_FACTS).astype(bool),
            t["next_features"].astype(np.float32), t["success"].astype(bool),
            t["violation"].astype(np.int8), t["episode"].astype(np.int64),
            t["step"].astype(np.int32), episodes,
            t["probe"].astype(bool) if "probe" in t else None,  # schema 1: no probes
        )
    except KeyError as err:
        raise DatasetError(f"dataset shard {path} lacks the tensor {err}") from None
    if len(data) != n or data.features.shape[1:] != (NUM_FEATURES,) or (
            len(data) and int(data.actions.max()) >= NUM_ACTIONS):
        raise DatasetError(f"dataset shard {path} is inconsistent with its header")
    return data


# --------------------------------------------------------------------------------------------
# Manifest and loading
# --------------------------------------------------------------------------------------------


def read_manifest(directory: Path) -> dict:
    directory = Path(directory)
    path = directory / MANIFEST
    if not path.is_file():
        raise DatasetError(f"{directory} is not a world-model dataset (no {MANIFEST})")
    try:
        m = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise DatasetError(f"dataset manifest {path} is damaged ({err})") from None
    if m.get("kind") != KIND:
        raise DatasetError(f"{path} is not a world-model dataset manifest")
    if m.get("schema_version") not in READABLE_SCHEMAS:
        raise DatasetError(
            f"dataset {directory} has schema version {m.get('schema_version')}, this uamcts reads "
            f"{', '.join(map(str, READABLE_SCHEMAS))}")
    if m.get("vocabulary_hash") != vocabulary_hash():
        raise DatasetError(
            f"dataset {directory} was made for scene vocabulary {m.get('vocabulary_hash')}, this "
            f"scene has {vocabulary_hash()}; collect it again")
    return m


def write_manifest(directory: Path, manifest: dict) -> None:
    path = Path(directory) / MANIFEST
    tmp = path.with_name(MANIFEST + f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(manifest, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, path)


def load_dataset(directory: Path, *, verify: bool = False, allow_incomplete: bool = True) -> tuple[Transitions, dict]:
    """All shards of a dataset (in manifest order) and its manifest.

    ``verify`` also checks every shard's sha256 against the manifest. An incomplete collection
    (stopped before its target) loads what it has unless ``allow_incomplete`` is False.
    """
    directory = Path(directory)
    m = read_manifest(directory)
    if not m.get("complete", False) and not allow_incomplete:
        raise DatasetError(f"dataset {directory} is incomplete; rerun the collect command to finish it")
    parts = []
    for entry in m.get("shards", []):
        p = directory / entry["file"]
        if not p.is_file():
            raise DatasetError(f"dataset {directory}: shard {entry['file']} is missing")
        if verify and _sha256(p) != entry.get("sha256"):
            raise DatasetError(f"dataset {directory}: shard {entry['file']} does not match its checksum")
        parts.append(read_shard(p))
    if not parts:
        raise DatasetError(f"dataset {directory} has no shards yet")
    data = Transitions.concatenate(parts)
    data.physics[:] = m.get("source") == "physics"
    return data, m


def load_datasets(directories, *, verify: bool = False) -> tuple[Transitions, list[dict]]:
    """Several datasets as one (in the order given) and their manifests.

    Episode ids are unique only within one collection, so every dataset after the first has its
    ids (rows and episode metadata) shifted past the previous ones: training splits and
    bootstraps by episode and must not merge two datasets' episodes. Each row keeps whether it
    came from physics (``Transitions.physics``).
    """
    directories = [Path(d) for d in directories]
    if not directories:
        raise DatasetError("no dataset directory given")
    if len(set(directories)) != len(directories):
        raise DatasetError(f"a dataset directory is given twice: {', '.join(map(str, directories))}")
    parts, manifests, offset = [], [], 0
    for d in directories:
        data, m = load_dataset(d, verify=verify)
        if offset:
            data.episode = data.episode + offset
            data.episodes = [dict(e, id=int(e["id"]) + offset) for e in data.episodes]
        offset = int(data.episode.max()) + 1 if len(data) else offset
        parts.append(data)
        manifests.append(m)
    return (parts[0] if len(parts) == 1 else Transitions.concatenate(parts)), manifests


__all__ = [
    "MANIFEST",
    "READABLE_SCHEMAS",
    "SCHEMA_VERSION",
    "TransitionBuffer",
    "Transitions",
    "VIOLATION_NAMES",
    "load_dataset",
    "load_datasets",
    "read_manifest",
    "read_shard",
    "read_shard_header",
    "violation_code",
    "violation_of",
    "write_manifest",
    "write_shard",
]
