"""The search's view of the models (uamcts.planner.imagination): contracts checked on every
batch, memo tables that answer repeated states without a model call, feasible rollout actions."""

from __future__ import annotations

import numpy as np
import pytest

from planner_models import Bandit
from uamcts.planner import ConstantScorer, ProtocolError, TablePrior
from uamcts.planner.imagination import LRU, Imagination, SearchCaches, checked_vector
from uamcts.planner.tree import TERM_GOAL, TERM_NONE


class CountingBandit(Bandit):
    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.calls = 0

    def step(self, states, actions):
        self.calls += 1
        return super().step(states, actions)


def imagination(wm, *, caches=True, prior=None, scorer=None, threshold=0.5):
    stats = dict(wm_calls=0, wm_transitions=0, scorer_calls=0, scorer_states=0, prior_calls=0,
                 cache_hits=0)
    im = Imagination(wm.num_actions, wm, scorer, prior, wm, use_prior=prior is not None,
                     use_scorer=scorer is not None, key=lambda s: s,
                     caches=SearchCaches.sized(64) if caches else None,
                     feasible_threshold=threshold, stats=stats)
    return im, stats


def test_every_action_from_a_state_is_asked_once_and_then_read_from_the_memo():
    wm = CountingBandit([0.0, 1.0, 0.5])
    im, stats = imagination(wm)
    ns, ps, uw, rs, codes = im.imagine_all("root")
    assert ns == [("leaf", 0), ("leaf", 1), ("leaf", 2)] and rs == [0.0, 1.0, 0.5]
    # a positive reward on a terminal state is the goal; the others merely end
    assert codes[1] == TERM_GOAL and codes[0] != TERM_NONE
    assert im.imagine_all("root") is im.imagine_all("root")
    assert wm.calls == 1 and stats["cache_hits"] == 2 and stats["wm_transitions"] == 3
    # the rollout's step reads its transition from the same entry
    ns, ps, rs, codes = im.rollout_step(["root"], np.array([2]))
    assert ns == [("leaf", 2)] and rs == [0.5] and wm.calls == 1


def test_without_caches_every_call_goes_to_the_model():
    wm = CountingBandit([0.0, 1.0])
    im, _ = imagination(wm, caches=False)
    im.imagine_all("root")
    im.imagine_all("root")
    assert wm.calls == 2


def test_rollout_actions_are_drawn_from_those_the_model_believes_feasible():
    wm = CountingBandit([0.0, 0.0, 0.0, 0.0], p=[0.1, 0.9, 0.2, 0.8])
    im, _ = imagination(wm)
    acts = im.feasible_actions(["root"] * 200, np.random.default_rng(0))
    assert set(acts.tolist()) == {1, 3}
    # none believed feasible: every action stays possible
    im, _ = imagination(CountingBandit([0.0, 0.0], p=[0.1, 0.2]))
    assert set(im.feasible_actions(["root"] * 100, np.random.default_rng(0)).tolist()) == {0, 1}


def test_priors_and_scores_are_memoised_by_state_key():
    wm = Bandit([0.0, 1.0])
    prior = TablePrior(lambda s: [0.25, 0.75])
    im, stats = imagination(wm, prior=prior, scorer=ConstantScorer(0.5, 0.1))
    (p, upi), = im.priors(["root"])
    assert p == pytest.approx([0.25, 0.75]) and 0.0 < upi < 1.0
    im.priors(["root"])
    assert stats["prior_calls"] == 1 and stats["cache_hits"] == 1
    assert im.score(["a", "b"]) == ([0.5, 0.5], [0.1, 0.1])
    assert im.score(["b", "a", "c"]) == ([0.5, 0.5, 0.5], [0.1, 0.1, 0.1])
    assert stats["scorer_calls"] == 2 and stats["scorer_states"] == 3  # only "c" was new


def test_a_model_that_breaks_its_contract_is_named():
    class Short(Bandit):
        def step(self, states, actions):
            ns, p, u = super().step(states, actions)
            return ns[:-1], p, u

    im, _ = imagination(Short([0.0, 1.0]), caches=False)
    with pytest.raises(ProtocolError, match="world_model.step returned 1 next states"):
        im.imagine_all("root")

    class Improbable(Bandit):
        def step(self, states, actions):
            ns, p, u = super().step(states, actions)
            return ns, p + 1.0, u

    im, _ = imagination(Improbable([0.0, 1.0]), caches=False)
    with pytest.raises(ProtocolError, match="p_success outside"):
        im.imagine_all("root")
    with pytest.raises(ProtocolError, match="for a batch of 3"):
        checked_vector([1.0, 2.0], 3, "phi", "scorer.score")


def test_a_full_table_is_emptied_rather_than_grown():
    t = LRU(2)
    t.put("a", 1)
    t.put("b", 2)
    t.put("c", 3)
    assert dict(t) == {"c": 3}
