"""The benchmark runs and reports its keys (its numbers are never asserted)."""

import numpy as np

from uamcts.planner.benchmark import MLPEnsemble, measure, reference_puct
from uamcts.planner.toy import TreeMDP


def test_measure_quick_returns_the_documented_keys(monkeypatch):
    import uamcts.planner.benchmark as b

    monkeypatch.setattr(b, "extension_effects",
                        lambda episodes, budget: {"paper": {"sims_per_decision": 1.0}})
    res = measure(quick=True)
    for k in ("planner_sims_per_s", "planner_ensemble_transitions_per_s",
              "reference_puct_sims_per_s", "ext_paper_sims_per_decision"):
        assert res[k] > 0


def test_ensemble_contract():
    m = MLPEnsemble()
    s = [np.zeros(m.state_dim, dtype=np.float32)] * 3
    ns, p, u = m.step(s, np.array([0, 1, 2]))
    assert len(ns) == 3 and p.shape == u.shape == (3,)
    assert ((p > 0) & (p < 1)).all() and (u >= 0).all()


def test_reference_puct_agrees_with_the_planner_on_a_clear_tree():
    m = TreeMDP(branching=3, depth=2, seed=3)
    assert reference_puct(m, (), 500, c_puct=4.0, gamma=1.0) == int(np.argmax(m.optimal_q()))
