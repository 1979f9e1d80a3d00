"""Training on a physics and a symbolic dataset together: loading, the sample shares, the command."""

from __future__ import annotations

import importlib.util
import json
import sys
import types

import numpy as np
import pytest

from uamcts.cli import main
from uamcts.errors import ConfigError, DatasetError
from uamcts.models.world_model import collect as C
from uamcts.models.world_model.dataset import load_dataset, load_datasets
from uamcts.models.world_model.train import TrainConfig, _mixed_sample
from uamcts.domain.outcome import Outcome, Violation

PUT_CABINET = 23  # put(cabinet): fails in the stand-in physics below, as a loaf under the roof does


class _StandInKitchenEnv:
    """The KitchenEnv interface on the symbolic source, where put(cabinet) never succeeds."""

    def __init__(self, layout="galley"):
        from uamcts.models.world_model.sources import SymbolicSource

        self.layout, self.src = layout, SymbolicSource()

    def reset(self, seed=None, options=None):
        s = self.src.reset(options["task"], self.layout, seed)
        return {"facts": s.facts, "features": s.features}, {"state": s}

    def step(self, action):
        if action == PUT_CABINET:
            from uamcts.domain.state import State

            s = State(self.src.facts, self.src.features)
            out = Outcome(False, Violation.UNREACHABLE, "stand-in physics: no way under the roof")
        else:
            s, out, _ = self.src.step(action)
        return {"facts": s.facts, "features": s.features}, 0.0, False, False, {"outcome": out, "state": s}


@pytest.fixture(scope="module")
def two_datasets(tmp_path_factory):
    """A symbolic dataset (1200 rows with probes) and a stand-in physics one (300 rows)."""
    root = tmp_path_factory.mktemp("mixed")
    C.collect(root / "sym", 1200, source="symbolic", shard_size=400, progress=False,
              policy=C.PolicyConfig(probes=1))
    mp = pytest.MonkeyPatch()
    mod = types.ModuleType("uamcts.skills.env")
    mod.KitchenEnv = _StandInKitchenEnv
    mp.setitem(sys.modules, "uamcts.skills.env", mod)
    real = importlib.util.find_spec
    mp.setattr(importlib.util, "find_spec", lambda name, *a: object() if name == "uamcts.skills.env" else real(name, *a))
    try:
        C.collect(root / "phys", 300, source="physics", shard_size=100, progress=False)
    finally:
        mp.undo()
    return root / "sym", root / "phys"


def test_rows_know_their_source_and_episodes_stay_apart(two_datasets):
    sym_dir, phys_dir = two_datasets
    sym, _ = load_dataset(sym_dir)
    phys, _ = load_dataset(phys_dir)
    assert not sym.physics.any() and phys.physics.all()
    both, manifests = load_datasets([sym_dir, phys_dir])
    assert [m["source"] for m in manifests] == ["symbolic", "physics"]
    assert len(both) == len(sym) + len(phys) and int(both.physics.sum()) == len(phys)
    # the two collections number their episodes from the same start: shifted, they share none
    assert set(np.unique(sym.episode)) & set(np.unique(phys.episode))
    sym_eps, phys_eps = set(both.episode[~both.physics]), set(both.episode[both.physics])
    assert not sym_eps & phys_eps and len(phys_eps) == len(np.unique(phys.episode))
    assert {e["id"] for e in both.episodes} == sym_eps | phys_eps
    with pytest.raises(DatasetError, match="given twice"):
        load_datasets([sym_dir, sym_dir])


def test_a_member_sample_holds_the_asked_shares(two_datasets):
    data, _ = load_datasets(list(two_datasets))
    tr = np.arange(len(data))
    traj = int((~data.physics & ~data.probe).sum())
    tc = TrainConfig(probe_fraction=0.3, physics_fraction=0.25)
    s = _mixed_sample(np.random.default_rng(0), data, tr, tc)
    n = len(s)
    assert int((~data.physics[s] & ~data.probe[s]).sum()) == traj  # the symbolic trajectory, in full
    assert data.physics[s].mean() == pytest.approx(0.25, abs=2 / n)
    assert data.probe[s].mean() == pytest.approx(0.3, abs=2 / n)
    # no probe share asked: the symbolic probes come along with the trajectory rows
    s2 = _mixed_sample(np.random.default_rng(0), data, tr, TrainConfig(physics_fraction=0.4))
    assert data.physics[s2].mean() == pytest.approx(0.4, abs=2 / len(s2))
    assert int((~data.physics[s2]).sum()) == int((~data.physics).sum())


def test_shares_must_leave_room_for_the_trajectory():
    with pytest.raises(ConfigError, match="physics_fraction"):
        TrainConfig(physics_fraction=1.0)
    with pytest.raises(ConfigError, match="below 1"):
        TrainConfig(probe_fraction=0.5, physics_fraction=0.5)


def test_train_wm_on_both_sources(two_datasets, tmp_path, capsys):
    sym_dir, phys_dir = two_datasets
    ck = tmp_path / "ck"
    assert main(["train-wm", "--data", str(sym_dir), "--data", str(phys_dir), "--physics-fraction", "0.3",
                 "--out", str(ck), "--members", "2", "--hidden", "16", "--epochs", "3", "--time-budget", "60",
                 "--threads", "1", "--no-progress", "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["source"] == "physics+symbolic"
    assert metrics["physics_train_transitions"] + metrics["physics_val_transitions"] == 300
    assert metrics["dataset"]["used_physics_transitions"] == 300
    assert [d["source"] for d in metrics["dataset"]["datasets"]] == ["symbolic", "physics"]
    if metrics["physics_val_transitions"]:
        assert 0.0 <= metrics["val_one_step_exact_match_physics"] <= 1.0
        # the state kept is chosen on the facts' and p_success's losses, weighted by the share
        q = 0.3
        assert metrics["val_selection_loss"] == pytest.approx(
            (1 - q) * metrics["val_discrete_loss_symbolic"] + q * metrics["val_discrete_loss_physics"])
    from uamcts.models.world_model.checkpoint import load_checkpoint

    assert load_checkpoint(ck).source == "physics+symbolic"


def test_a_physics_share_needs_both_sources(two_datasets, tmp_path, capsys):
    sym_dir, _ = two_datasets
    assert main(["train-wm", "--data", str(sym_dir), "--physics-fraction", "0.3", "--out", str(tmp_path / "x"),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--physics-fraction" in err and "symbolic" in err and len(err.strip().splitlines()) == 1
