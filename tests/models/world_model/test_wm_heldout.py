"""Evaluation: the metrics exist, open loop at horizon 1 is the one-step exact match."""

from __future__ import annotations

import json

import numpy as np

from uamcts.models.world_model.checkpoint import load_checkpoint
from uamcts.models.world_model.heldout import evaluate, rollout_match, summary_lines
from uamcts.models.world_model.inference import NumpyEnsemble
from uamcts.domain.tasks import TASK_IDS


def test_eval_sets_are_unseen(tiny_eval):
    from uamcts.models.world_model.collect import HELDOUT_LAYOUT, TRAIN_SEED_LIMIT

    assert set(tiny_eval) == {"unseen_seeds", "unseen_layout", "t1_t5_expert"}
    for name, data in tiny_eval.items():
        assert all(e["seed"] >= TRAIN_SEED_LIMIT for e in data.episodes), name
    assert {e["layout"] for e in tiny_eval["unseen_layout"].episodes} == {HELDOUT_LAYOUT}
    assert {e["task"] for e in tiny_eval["t1_t5_expert"].episodes} <= set(TASK_IDS)
    assert tiny_eval["t1_t5_expert"].success.all()


def test_evaluate_reports_the_required_keys(tiny_ckpt, tiny_eval, tmp_path):
    model = NumpyEnsemble(load_checkpoint(tiny_ckpt[0]))
    r = evaluate(model, tiny_eval, plot=tmp_path / "cal.png")
    for key in ("one_step_exact_match", "h10_exact_match", "p_success_auroc", "u_wm_error_auroc"):
        assert key in r
    assert 0 <= r["one_step_exact_match"] <= 1 and 0.5 < r["p_success_auroc"] <= 1
    s = r["subsets"]["unseen_seeds"]
    assert s["open_loop"][1] == round(s["one_step_exact_match"], 5)
    assert s["per_fact_f1"] and all(0 <= v <= 1 for v in s["per_fact_f1"].values())
    assert r["subsets"]["t1_t5_expert"]["p_success_auroc"] is None  # experts never fail
    assert (tmp_path / "cal.png").stat().st_size > 1000
    json.dumps(r)
    assert summary_lines(r)


class _Oracle:
    """The symbolic domain as a 'model': exact facts, so every open-loop window matches."""

    def predict(self, facts, features, actions, details=False):
        from uamcts.models.world_model.inference import Prediction
        from uamcts.domain import rules as D

        nxt = np.stack([D.apply(f, int(a))[0] for f, a in zip(facts, actions)])
        ok = np.array([D.apply(f, int(a))[1] is None for f, a in zip(facts, actions)], float)
        return Prediction(nxt, np.asarray(features, np.float32), ok, np.zeros(len(ok)),
                          nxt.astype(np.float32) if details else None)


def test_open_loop_of_an_exact_model_is_perfect(tiny_eval):
    ol = rollout_match(_Oracle(), tiny_eval["unseen_seeds"], max_h=10)
    assert all(a == b for a, b in ol.values()) and ol[10][1] > 0
    lengths = [len(r) for r in tiny_eval["unseen_seeds"].episode_slices()]
    assert ol[1][1] == sum(lengths) and ol[10][1] == sum(max(0, n - 9) for n in lengths)
