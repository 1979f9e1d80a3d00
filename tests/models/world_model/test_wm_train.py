"""Training lowers the loss and learns a deterministic toy transition exactly."""

from __future__ import annotations

import json

import numpy as np

from uamcts.models.world_model.checkpoint import load_checkpoint
from uamcts.models.world_model.dataset import TransitionBuffer
from uamcts.models.world_model.inference import NumpyEnsemble
from uamcts.models.world_model.network import WMConfig
from uamcts.models.world_model.train import TrainConfig, split_episodes, train
from uamcts.domain.vocabulary import ACTIONS, FACTS, Verb


def test_training_lowers_the_loss_and_writes_its_reports(tiny_ckpt):
    out, metrics = tiny_ckpt
    c = metrics["curves"]
    assert c["train_loss"][-1] < 0.6 * c["train_loss"][0]
    assert min(c["val_loss"]) < c["val_loss"][0] and metrics["best_val_loss"] == min(c["val_loss"])
    for name in ("model.safetensors", "metrics.json", "config.json", "loss_curves.png"):
        assert (out / name).is_file(), name
    m = json.loads((out / "metrics.json").read_text())
    assert m["source"] == "symbolic" and m["steps"] > 0 and m["val_one_step_exact_match"] is not None


def _toy_navigation(n_episodes=60, steps=30, seed=0):
    """A deterministic toy: from kitchen states, navigate(s) moves the robot to station s."""
    from uamcts.models.world_model.sources import SymbolicSource
    from uamcts.domain.tasks import training_tasks

    rng = np.random.default_rng(seed)
    nav = [a.index for a in ACTIONS if a.verb is Verb.NAVIGATE]
    src = SymbolicSource(noise=0.0)
    buf = TransitionBuffer()
    for e, task in enumerate(training_tasks(n_episodes, seed=seed)):
        s = src.reset(task, "galley", int(rng.integers(1 << 30)))
        for k in range(steps):
            a = int(rng.choice(nav))
            nxt, outcome, _ = src.step(a)
            buf.add(s, a, nxt, outcome, e, k)
            s = nxt
        buf.episodes.append({"id": e})
    return buf.freeze()


def test_learns_a_deterministic_toy_transition(tmp_path):
    data = _toy_navigation(n_episodes=300, steps=8)
    train(data, tmp_path / "toy", config=WMConfig(members=2, hidden=(32, 32)),
          train_config=TrainConfig(epochs=20, batch_size=64, lr=3e-3, eval_every=100, threads=1,
                                   time_budget_s=60, bootstrap=False), progress=False)
    model = NumpyEnsemble(load_checkpoint(tmp_path / "toy"))
    pred = model.predict(data.facts, data.features, data.actions)
    assert (pred.next_facts == data.next_facts).all(axis=1).mean() >= 0.99
    assert pred.p_success.min() > 0.9  # navigating always succeeds
    # where the robot ends up is learned for unseen kitchens too
    test = _toy_navigation(n_episodes=20, seed=1)
    pred = model.predict(test.facts, test.features, test.actions)
    at = [i for i, f in enumerate(FACTS) if f.predicate == "at"]
    assert (pred.next_facts[:, at] == test.next_facts[:, at]).all(axis=1).mean() >= 0.99


def test_episode_split_is_by_episode(tiny_data):
    tr, va = split_episodes(tiny_data, 0.1, 0)
    assert not set(tiny_data.episode[tr]) & set(tiny_data.episode[va])
    assert len(tr) + len(va) == len(tiny_data)


def test_time_budget_caps_training(tiny_data, tmp_path):
    m = train(tiny_data, tmp_path / "b", config=WMConfig(members=2, hidden=(16,)),
              train_config=TrainConfig(epochs=1000, batch_size=64, eval_every=50, time_budget_s=4, threads=1),
              progress=False)
    assert m["train_wall_time_s"] < 12
