"""The switchable extensions: each against the paper's form (correctness, not timing)."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.planner import Planner, PlannerConfig, preset
from uamcts.planner.toy import FactWorld, TreeMDP, TrivialModel

PLAIN = dict(lambda_wm=0.0, lambda_vlm=0.0, lambda_pi=0.0, beta=0.0, alpha=0.0, horizon=0,
             phi=0.5)


def world():
    w = FactWorld(n=5, ordered=3)
    return w, w.scorer(), w.prior()


def test_transpositions_merge_nodes_and_keep_the_plan():
    w, sc, pr = world()
    base = preset("full", num_simulations=200, horizon=3)
    a = Planner(base).search(w.initial(), w, sc, pr, rng=0)
    b = Planner(base.replace(transpositions=True)).search(w.initial(), w, sc, pr, rng=0)
    assert b.action == a.action == 0
    assert b.stats["expansions"] < a.stats["expansions"]
    keys = [k for k in b.tree.key if k is not None]
    assert len(keys) == len(set(keys))  # one node per state


def _first_step_with_reuse():
    """A reusing planner after its first search in the fact world: (the world, its scorer and
    prior, the planner, its config, the next state, the first search's node of that state, the
    first result). The later searches must use the same models, or the tree is not reused."""
    w, sc, pr = world()
    c = preset("full", num_simulations=100, horizon=3, reuse_subtree=True)
    p = Planner(c)
    r1 = p.search(w.initial(), w, sc, pr, rng=0)
    s1 = w.apply(w.initial(), r1.action)
    child = r1.tree.edges[r1.tree.root].child[r1.action]
    return w, sc, pr, p, c, s1, child, r1


def test_subtree_reuse_carries_visits_into_the_next_step():
    w, sc, pr, p, c, s1, child, r1 = _first_step_with_reuse()
    carried = sum(r1.tree.edges[child].n)
    assert carried > 0
    r2 = p.search(s1, w, sc, pr, rng=1)
    assert r2.simulations_used == 100 - carried
    assert r2.visits.sum() == 100
    # a state the tree has not seen starts afresh
    r3 = Planner(c).search(s1, w, sc, pr, rng=1)
    assert r3.simulations_used == 100


def test_reuse_is_dropped_when_the_models_change():
    w, sc, pr = world()
    p = Planner(preset("full", num_simulations=50, reuse_subtree=True))
    r1 = p.search(w.initial(), w, sc, pr, rng=0)
    r2 = p.search(w.apply(w.initial(), r1.action), w, w.scorer(), pr, rng=0)
    assert r2.simulations_used == 50


def test_adaptive_stop_returns_the_same_action_with_fewer_simulations():
    for seed in range(4):
        m = TreeMDP(branching=4, depth=3, seed=seed)
        c = PlannerConfig(**PLAIN, num_simulations=800, c_puct=2.0)
        full = Planner(c).search((), m, rng=0)
        early = Planner(c.replace(adaptive_stop=True, stop_goal_confidence=0.0)).search(
            (), m, rng=0)
        assert early.action == full.action
        assert early.simulations_used < full.simulations_used
        assert early.stop_reason == "decided"


def test_adaptive_stop_on_a_confident_imagined_goal():
    w, sc, pr = world()
    c = preset("full", num_simulations=400, horizon=5, adaptive_stop=True)
    r = Planner(c).search(w.initial(), w, sc, pr, rng=0)
    assert r.stop_reason in ("goal", "decided") and r.simulations_used < 400
    assert r.action == 0


def test_batched_leaves_with_virtual_loss_find_the_optimum_with_fewer_model_calls():
    m = TreeMDP(branching=3, depth=3, seed=1, gamma=0.9)
    c = PlannerConfig(**PLAIN, num_simulations=2000, gamma=0.9, c_puct=4.0)
    seq = Planner(c).search((), m, rng=0)
    bat = Planner(c.replace(batch_size=8)).search((), m, rng=0)
    assert bat.action == seq.action == int(np.argmax(m.optimal_q()))
    assert bat.simulations_used == 2000 and bat.visits.sum() == 2000
    m = TrivialModel(num_actions=8, max_depth=20)
    c = preset("wm", num_simulations=128, horizon=4)
    seq = Planner(c).search(0, m, rng=0)
    bat = Planner(c.replace(batch_size=16)).search(0, m, rng=0)
    assert seq.stats["wm_calls"] == 1 + 128 * 5
    assert bat.stats["wm_calls"] == 1 + 8 * 5
    assert bat.stats["wm_transitions"] <= seq.stats["wm_transitions"]  # duplicates share


def test_virtual_loss_spreads_a_batch():
    m = TreeMDP(branching=4, depth=3, seed=0)
    c = PlannerConfig(**PLAIN, num_simulations=8, batch_size=8, virtual_loss=1.0)
    r = Planner(c).search((), m, rng=0)
    assert (r.visits > 0).sum() >= 3


def test_cache_saves_prior_and_scorer_calls_and_keeps_the_result():
    w, sc, pr = world()
    c = preset("full", num_simulations=150, horizon=4)
    a = Planner(c).search(w.initial(), w, sc, pr, rng=0)
    b = Planner(c.replace(cache=True)).search(w.initial(), w, sc, pr, rng=0)
    assert b.action == a.action
    np.testing.assert_array_equal(a.visits, b.visits)
    assert b.stats["scorer_states"] < a.stats["scorer_states"]
    assert b.stats["cache_hits"] > 0


class _CountingModel:
    """The toy world model, recording the states of every all-action call and single rows."""

    def __init__(self, world):
        self.world = world
        self.num_actions = world.num_actions
        self.all_action_calls: list = []
        self.rows = 0

    def step(self, states, actions):
        if len(states) == self.num_actions and all(s == states[0] for s in states):
            self.all_action_calls.append(states[0])
        self.rows += len(states)
        return self.world.step(states, actions)

    def __getattr__(self, name):
        return getattr(self.world, name)


def test_cache_imagines_each_state_once_with_the_same_tree():
    """With ``cache``, every action from a state is imagined once: the expansions of states met
    before and the rollouts' steps are read back, and the search is the one without the cache."""
    w, sc, pr = world()
    for policy in ("feasible", "uniform"):
        c = preset("full", num_simulations=300, horizon=4, rollout_policy=policy)
        plain, cached = _CountingModel(w), _CountingModel(w)
        a = Planner(c).search(w.initial(), plain, sc, pr, task=w, rng=0)
        b = Planner(c.replace(cache=True)).search(w.initial(), cached, sc, pr, task=w, rng=0)
        assert b.action == a.action
        np.testing.assert_array_equal(a.visits, b.visits)
        np.testing.assert_allclose(a.q, b.q)
        assert b.stats["expansions"] == a.stats["expansions"]
        calls = cached.all_action_calls
        assert len(calls) == len(set(calls))  # no state imagined twice
        assert len(set(plain.all_action_calls)) < len(plain.all_action_calls)  # it could have been
        assert cached.rows < plain.rows


def test_adaptive_phi_moves_phi_with_uncertainty():
    w = FactWorld(n=4, ordered=2, risky=(1,), u_risky=2.0)
    c = preset("full", num_simulations=100, horizon=2, phi="adaptive", adaptive_gain=0.5)
    r = Planner(c).search(w.initial(), w, w.scorer(), w.prior(), rng=0)
    t = r.tree
    diffs = [abs(t.phi_used[n] - t.phi[n]) for n in t.phi_used]
    assert max(diffs) > 0.0
    assert all(0.0 <= v <= 1.0 for v in t.phi_used.values())


def test_legal_mask_from_the_task_applies_at_every_node():
    class Masked(FactWorld):
        def legal_mask(self, states):
            m = np.ones((len(states), self.num_actions), dtype=bool)
            m[:, self.n:] = False  # never clear a fact
            return m

    w = Masked(n=4, ordered=2)
    r = Planner(preset("full", num_simulations=60, horizon=2)).search(
        w.initial(), w, w.scorer(), w.prior(), rng=0)
    for e in r.tree.edges:
        if e is not None:
            assert sum(e.n[w.n:]) == 0


def solves_the_fact_world(config: PlannerConfig, steps: int = 8) -> bool:
    """Plan and execute in the fact world with one planner (its tree kept between steps)."""
    w, sc, pr = world()
    p = Planner(config)
    rng = np.random.default_rng(0)
    s = w.initial()
    for _ in range(steps):
        r = p.search(s, w, sc, pr, rng=rng)
        s = w.execute(s, r.action, rng)
        if all(s):
            break
    return all(s)


@pytest.mark.parametrize("ext", ["transpositions", "cache", "reuse_subtree", "adaptive_stop"])
def test_each_extension_alone_still_solves_the_fact_world(ext):
    assert solves_the_fact_world(preset("full", num_simulations=150, horizon=4).replace(**{ext: True}))


def test_normalize_q_concentrates_a_search_on_small_return_differences():
    # returns a hundredth of the usual size: c_puct's bonus drowns them unless Q is rescaled
    hits = {False: 0, True: 0}
    share = {False: 0.0, True: 0.0}
    for seed in range(6):
        m = TreeMDP(branching=4, depth=3, seed=seed)
        m.rewards = {k: 0.01 * v for k, v in m.rewards.items()}
        best = int(np.argmax(m.optimal_q(())))
        for norm in (False, True):
            c = PlannerConfig(**PLAIN, num_simulations=200, c_puct=1.25, normalize_q=norm)
            r = Planner(c).search((), m, rng=0)
            hits[norm] += r.action == best
            share[norm] += r.visits[best] / r.visits.sum() / 6
    assert hits[True] >= 4 and hits[True] > hits[False]
    assert share[True] > share[False] + 0.15


def test_normalize_q_makes_the_search_blind_to_the_scale_of_returns():
    m = TreeMDP(branching=4, depth=3, seed=0)
    c = PlannerConfig(**PLAIN, num_simulations=200, normalize_q=True)
    a = Planner(c).search((), m, rng=0)
    m.rewards = {k: 0.01 * v for k, v in m.rewards.items()}
    b = Planner(c).search((), m, rng=0)
    assert a.visits.tolist() == b.visits.tolist()


def test_normalize_q_with_a_reused_tree_still_solves_the_fact_world():
    assert solves_the_fact_world(preset("full", num_simulations=100, horizon=3, reuse_subtree=True,
                                        normalize_q=True))


def _uniform_search(first_play: str, sims: int = 30):
    """A root with two infeasible actions the model gives p = 0.3 (above prune_below): no prior,
    no scorer, a violation penalty; the other eight actions are feasible."""
    w = FactWorld(n=5, ordered=3, p_infeasible=0.3)
    c = PlannerConfig(**PLAIN, num_simulations=sims, use_prior=False, violation_penalty=0.5,
                      prune_below=0.1, first_play=first_play)
    return Planner(c).search(w.initial(), w, rng=0)


def test_first_play_immediate_tries_confident_actions_before_doubtful_ones():
    # 12 simulations: each of the 8 feasible actions once, then some a second time (the
    # exploration bonus reaches the doubtful two only later, as it should)
    plain, informed = _uniform_search("q_init", 12), _uniform_search("immediate", 12)
    # by index order the constant q_init sends early visits to actions 1 and 2 (infeasible)
    assert plain.visits[1] > 0 and plain.visits[2] > 0
    assert informed.visits[1] == informed.visits[2] == 0
    assert informed.visits[[0, 3, 4]].min() > 0


def test_first_play_immediate_values_unvisited_edges_by_their_known_first_step():
    r = _uniform_search("immediate", sims=3)
    e = r.tree.edges[r.tree.root]
    for a in range(len(e.n)):
        if e.n[a] == 0:
            expected = e.p[a] * e.r[a] - (1.0 - e.p[a]) * 0.5
            assert e.qb[a] == pytest.approx(expected + e.bias[a])


def test_first_play_keeps_the_fact_world_solved():
    assert solves_the_fact_world(preset("full", num_simulations=100, horizon=3, violation_penalty=0.5,
                                        first_play="immediate"))
    assert solves_the_fact_world(preset("wm+vlm", num_simulations=150, horizon=3, violation_penalty=0.5,
                                        first_play="immediate"))


def test_first_play_must_be_a_known_mode():
    from uamcts.errors import ConfigError

    with pytest.raises(ConfigError, match="first_play"):
        PlannerConfig(first_play="optimistic")


# -- final_action "secure" ---------------------------------------------------------------------
def _misled_bandit(rule: str, sims: int = 40, **extra):
    """Action 0: the prior's favourite (P = 0.7), worth 0.1; actions 1-5 split the rest of the
    prior and are worth 0.5 each (valued so before their first visit: first_play "immediate").
    A search this short follows P: action 0 keeps the plurality of visits while the five better
    ones share theirs."""
    from planner_models import Bandit
    from uamcts.planner.protocols import TablePrior

    m = Bandit([0.1] + [0.5] * 5)
    prior = TablePrior(lambda s: np.array([0.7] + [0.06] * 5))
    c = PlannerConfig(**PLAIN, num_simulations=sims, c_puct=1.25, first_play="immediate",
                      final_action=rule, **extra)
    return Planner(c).search("root", m, prior=prior, rng=0)


def test_most_visited_follows_a_wrong_prior_in_a_short_search():
    r = _misled_bandit("visits")
    assert r.action == 0 and r.visits[0] > r.visits[1:].max()


def test_secure_final_action_takes_the_better_value_with_enough_visits():
    r = _misled_bandit("secure")
    assert r.action in (1, 2, 3, 4, 5)
    assert r.visits[r.action] > 0
    # the same search: only the choice differs
    v = _misled_bandit("visits")
    np.testing.assert_array_equal(r.visits, v.visits)


def test_secure_bound_prefers_visits_when_values_tie():
    from uamcts.planner.search import _secure_action
    from uamcts.planner.tree import Edges

    e = Edges(state=[None] * 3, p=[1.0] * 3, uwm=[0.0] * 3, phi=[0.0] * 3, uvlm=[0.0] * 3,
              reward=[0.0] * 3, r=[0.0] * 3, term=[0] * 3, u=[0.0] * 3, legal=None,
              prior=[1 / 3] * 3, cpp=[0.4] * 3)
    e.n, e.qb = [2, 9, 0], [0.3, 0.3, 5.0]  # an unvisited edge never wins, whatever its value
    assert _secure_action(e, 0.25) == 1
    e.qb = [0.6, 0.3, 5.0]  # 0.6 - 0.25/sqrt(2) = 0.42 > 0.3 - 0.25/3 = 0.22
    assert _secure_action(e, 0.25) == 0
    assert _secure_action(e, 1.0) == 1  # wider bound: 0.6 - 0.71 < 0.3 - 0.33
    e.legal = [False, True, True]
    assert _secure_action(e, 0.0) == 1
    e.n = [0, 0, 0]
    assert _secure_action(e, 0.25) == 1  # nothing visited: most visited rule (lowest legal)


def test_secure_adaptive_stop_waits_for_the_leaders_to_agree():
    kw = dict(sims=40, adaptive_stop=True, stop_goal_confidence=0.0)
    visits, secure = _misled_bandit("visits", **kw), _misled_bandit("secure", **kw)
    # most visited: action 0 can no longer be overtaken in visits, so the search stops on it
    assert visits.stop_reason == "decided" and visits.action == 0
    assert visits.simulations_used < 40
    # secure: the visit leader is not the secure action, so the search spends its budget
    assert secure.stop_reason == "budget" and secure.simulations_used == 40
    assert secure.action != 0


def test_secure_final_action_keeps_the_fact_world_solved():
    assert solves_the_fact_world(preset("full", num_simulations=100, horizon=3, violation_penalty=0.5,
                                        first_play="immediate", final_action="secure"))
    assert solves_the_fact_world(preset("wm+llm", num_simulations=100, horizon=3,
                                        violation_penalty=0.5, final_action="secure"))


def test_final_action_and_its_width_are_validated():
    from uamcts.errors import ConfigError

    with pytest.raises(ConfigError, match="final_action"):
        PlannerConfig(final_action="max_q")
    with pytest.raises(ConfigError, match="secure_c"):
        PlannerConfig(secure_c=-0.1)


@pytest.mark.parametrize("bad", [0.0, 1.5, -1.0, "one", True])
def test_the_shaping_discount_is_validated(bad):
    from uamcts.errors import ConfigError

    with pytest.raises(ConfigError, match="shaping_gamma"):
        PlannerConfig(shaping_gamma=bad)
    assert PlannerConfig(shaping_gamma=1.0).shaping_gamma == 1.0
    assert PlannerConfig.from_dict({"shaping_gamma": None}).shaping_gamma is None


def test_a_root_mask_keeps_the_reused_subtree_without_the_masked_actions():
    w, sc, pr, p, c, s1, child, r1 = _first_step_with_reuse()
    row = list(r1.tree.edges[child].n)
    masked = max(range(len(row)), key=lambda a: row[a])  # the reused root's favourite
    assert row[masked] > 0
    legal = np.ones(len(row), dtype=bool)
    legal[masked] = False
    r2 = p.search(s1, w, sc, pr, rng=1, legal=legal)
    carried = sum(row) - row[masked]
    assert r2.simulations_used == 100 - carried  # reused, less what the mask took away
    assert r2.visits[masked] == 0 and r2.action != masked
    assert r2.visits.sum() == 100
    assert r2.prior[masked] == 0.0 and r2.prior.sum() == pytest.approx(1.0)
    e = r2.tree.edges[r2.tree.root]
    assert r2.tree.visits[r2.tree.root] == 1 + sum(e.n)


def test_a_mask_that_leaves_nothing_of_the_reused_root_changes_nothing():
    from uamcts.planner.search import _mask_reused_root

    w, sc, pr = world()
    r1 = Planner(preset("full", num_simulations=60, horizon=3)).search(w.initial(), w, sc, pr, rng=0)
    t = r1.tree
    child = t.edges[t.root].child[r1.action]
    e = t.edges[child]
    A = len(e.n)
    e.legal = [a != 0 for a in range(A)]  # as if action 0 had been pruned there
    before = (list(e.n), list(e.prior), t.visits[child])
    only_0 = np.zeros(A, dtype=bool)
    only_0[0] = True
    assert not _mask_reused_root(t, child, only_0, 1.25)
    assert (list(e.n), list(e.prior), t.visits[child]) == before
