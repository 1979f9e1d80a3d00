"""Correctness of Algorithm 1 on small MDPs with known optima (no timing here)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uamcts.errors import ConfigError
from uamcts.planner import (Planner, PlannerConfig, ProtocolError, TablePrior, UniformPrior,
                            hybrid_ucb, preset, search, shaped_return,
                            shaped_reward)
from uamcts.planner.toy import ChainMDP, FactWorld, TreeMDP, TrivialModel

from planner_models import Bandit, Counter, HashPotential, TwoBranches

# The paper's form with every uncertainty off: plain PUCT with rewards.
PLAIN = dict(lambda_wm=0.0, lambda_vlm=0.0, lambda_pi=0.0, beta=0.0, alpha=0.0, horizon=0,
             phi=0.5)


def cfg(**kw):
    base = dict(PLAIN)
    base.update(kw)
    return PlannerConfig(**base)


def _clear_instances(n, gap=0.15, **kw):
    """Seeds of random tree MDPs whose best root action is ahead by at least ``gap``: with
    mean-value backups, near-ties need far more simulations than a unit test should spend."""
    out, seed = [], 0
    while len(out) < n:
        q = np.sort(TreeMDP(seed=seed, **kw).optimal_q())
        if q[-1] - q[-2] >= gap:
            out.append(seed)
        seed += 1
    return out


@pytest.mark.parametrize("seed", _clear_instances(8, branching=3, depth=3, gamma=0.9))
def test_random_tree_mdp_optimal_action(seed):
    m = TreeMDP(branching=3, depth=3, seed=seed, gamma=0.9)
    # rewards are N(0, 1): scale c_puct to the spread of returns
    r = Planner(cfg(num_simulations=3000, gamma=0.9, c_puct=4.0)).search((), m, rng=seed)
    assert r.action == int(np.argmax(m.optimal_q()))


@pytest.mark.parametrize("seed", range(4))
def test_deceptive_tree_finds_the_far_reward(seed):
    m = TreeMDP(branching=3, depth=4, seed=seed, deceptive=True)
    q = m.optimal_q()
    r = Planner(cfg(num_simulations=4000, gamma=1.0, c_puct=4.0)).search((), m, rng=seed)
    assert r.action == int(np.argmax(q))


def test_deceptive_chain_goes_on():
    m = ChainMDP(length=6, bait=0.3, prize=1.0)
    r = Planner(cfg(num_simulations=2000, gamma=1.0)).search(0, m, rng=0)
    assert r.action == 1
    assert r.q[1] == pytest.approx(1.0, abs=0.15)


def test_deceptive_chain_rollouts_help_with_small_budget():
    m = ChainMDP(length=4, bait=0.3, prize=1.0)
    r = Planner(cfg(num_simulations=200, gamma=1.0, horizon=4)).search(0, m, rng=0)
    assert r.action == 1


# -- PUCT reference -------------------------------------------------------------------------------
class _RNode:
    def __init__(self, state, terminal):
        self.state, self.terminal = state, terminal
        self.N = 0
        self.children = None  # list of [child, reward, n, w]


def _reference_puct(model, root_state, sims, c_puct, gamma, prior):
    """Plain node-based PUCT: Q = W/N (0 unvisited), expansion = first visit, leaf value 0."""
    def expand(node):
        a = np.arange(model.num_actions)
        ns, _, _ = model.step([node.state] * len(a), a)
        r = model.reward([node.state] * len(a), a, ns)
        term = model.is_terminal(ns)
        node.P = prior(node.state)
        node.children = [[_RNode(s, bool(t)), float(x), 0, 0.0] for s, x, t in zip(ns, r, term)]

    root = _RNode(root_state, False)
    expand(root)
    root.N = 1
    for _ in range(sims):
        node, path = root, []
        while node.children is not None:
            best, best_a = -math.inf, 0
            for a, (_, _, n, w) in enumerate(node.children):
                q = w / n if n else 0.0
                s = q + c_puct * node.P[a] * math.sqrt(node.N) / (1 + n)
                if s > best:
                    best, best_a = s, a
            path.append((node, best_a))
            node = node.children[best_a][0]
            if node.terminal:
                break
        if not node.terminal and node.children is None:
            expand(node)
        node.N += 1
        g = 0.0
        for parent, a in reversed(path):
            edge = parent.children[a]
            g = edge[1] + gamma * g
            edge[2] += 1
            edge[3] += g
            parent.N += 1
    return np.array([e[2] for e in root.children])


@pytest.mark.parametrize("seed", range(3))
def test_visit_counts_equal_plain_puct_reference_uniform_prior(seed):
    m = TreeMDP(branching=3, depth=4, seed=seed)
    r = Planner(cfg(num_simulations=400, gamma=0.95, c_puct=1.5)).search((), m, rng=seed)
    ref = _reference_puct(m, (), 400, 1.5, 0.95, lambda s: np.full(3, 1 / 3))
    np.testing.assert_array_equal(r.visits, ref)


def test_visit_counts_equal_reference_with_a_prior():
    m = TreeMDP(branching=3, depth=4, seed=5)
    fn = lambda s: np.array([1.0, 2.0, 4.0]) + 0.1 * len(s)  # noqa: E731
    prior = TablePrior(fn)
    r = Planner(cfg(num_simulations=300, c_puct=1.0)).search((), m, prior=prior, rng=0)
    ref = _reference_puct(m, (), 300, 1.0, 0.95, lambda s: prior.distribution(s)[0])
    np.testing.assert_array_equal(r.visits, ref)


def test_inlined_scores_equal_eq5_reference():
    w = FactWorld(n=4, ordered=2)
    c = preset("full", num_simulations=60, horizon=3)
    r = Planner(c).search(w.initial(), w, w.scorer(), w.prior(), rng=1)
    t = r.tree
    for node in range(t.num_nodes):
        e = t.edges[node]
        if e is None:
            continue
        q = np.where(np.asarray(e.n) > 0, np.asarray(e.w) / np.maximum(e.n, 1), c.q_init)
        ref = hybrid_ucb(q, e.prior, t.visits[node], e.n, e.u, t.phi_used[node], c.c_puct,
                         c.rho_max, c.c_u_max)
        sq = math.sqrt(t.visits[node])
        got = np.asarray(e.qb) + sq * np.asarray(e.x)
        np.testing.assert_allclose(got, ref, atol=1e-9)
        # the 'node' schedule uses the node's progress Phi(s)
        assert t.phi_used[node] == t.phi[node]


def test_one_simulation_backs_up_the_shaped_return_of_eq_2():
    m = Counter(num_actions=3, length=50)
    c = cfg(num_simulations=1, horizon=4, beta=0.7, alpha=0.2, gamma=0.9, phi=0.5)
    r = Planner(c).search(0, m, m, rng=0)
    a = r.action
    # edge root->1 shaped reward, then rollout from state 1 for 4 steps, bootstrap at state 5
    rewards = [0.1 * s for s in range(1, 6)]
    phis = [s / 10 for s in range(0, 6)]
    g_leaf = shaped_return(rewards[1:], phis[1:], 0.7, 0.9, 0.2)
    expected = rewards[0] + 0.7 * (0.9 * phis[1] - phis[0]) + 0.9 * g_leaf
    assert r.q[a] == pytest.approx(expected)


@pytest.mark.parametrize("sg", [None, 0.9, 1.0])
def test_the_shaping_discount_is_eq_1s_only(sg):
    """shaping_gamma replaces gamma inside Eq. 1's shaping term and nowhere else: the backed-up
    value is the shaped return with that term, the return's own discount still gamma."""
    m = Counter(num_actions=3, length=50)
    c = cfg(num_simulations=1, horizon=4, beta=0.7, alpha=0.2, gamma=0.9, phi=0.5,
            shaping_gamma=sg)
    r = Planner(c).search(0, m, m, rng=0)
    rewards = [0.1 * s for s in range(1, 6)]
    phis = [s / 10 for s in range(0, 6)]
    g_leaf = shaped_return(rewards[1:], phis[1:], 0.7, 0.9, 0.2, shaping_gamma=sg)
    first = float(shaped_reward(rewards[0], phis[0], phis[1], 0.7, 0.9, shaping_gamma=sg))
    assert r.q[r.action] == pytest.approx(first + 0.9 * g_leaf)
    if sg == 1.0:  # the shaping is the sum of discounted progress differences: no leak
        assert first == pytest.approx(rewards[0] + 0.7 * (phis[1] - phis[0]))


def test_with_a_shaping_discount_of_1_progress_is_not_worth_less_deeper():
    """Eq. 1 as written telescopes to gamma^T Phi(s_T) - Phi(s_0): the same end potential is
    worth less the longer the path. With shaping_gamma = 1 only the discount of the later
    differences remains, and a path that stands still costs nothing."""
    phis_short = [0.5, 0.6]
    phis_long = [0.5, 0.5, 0.5, 0.5, 0.6]
    for sg, long_is_worse_by_more_than in ((None, 0.05), (1.0, None)):
        short = shaped_return([0.0], phis_short, 1.0, 0.95, 0.0, shaping_gamma=sg)
        long_ = shaped_return([0.0] * 4, phis_long, 1.0, 0.95, 0.0, shaping_gamma=sg)
        if long_is_worse_by_more_than is not None:
            assert short - long_ > long_is_worse_by_more_than
        else:
            assert long_ == pytest.approx(0.95 ** 3 * 0.1) and short == pytest.approx(0.1)
    still = shaped_return([0.0] * 3, [0.5] * 4, 1.0, 0.95, 0.0, shaping_gamma=1.0)
    assert still == 0.0


# -- shaping ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", _clear_instances(4, branching=3, depth=3, gamma=0.9))
def test_potential_based_shaping_keeps_the_optimal_action(seed):
    m = TreeMDP(branching=3, depth=3, seed=seed, gamma=0.9)
    best = int(np.argmax(m.optimal_q()))
    for beta in (0.0, 1.0):
        c = cfg(num_simulations=3000, gamma=0.9, c_puct=4.0, beta=beta,
                terminal_potential="zero")
        r = Planner(c).search((), m, HashPotential(), rng=seed)
        assert r.action == best, beta


# -- uncertainty -----------------------------------------------------------------------------------
def test_rho_avoids_and_c_u_explores_the_uncertain_branch():
    m = TwoBranches(depth=3, u_hi=1.0)
    base = dict(num_simulations=300, gamma=1.0, c_puct=1.0)
    averse = Planner(cfg(**base, lambda_wm=1.0, phi=1.0, rho_max=0.5, c_u_max=0.0)).search(
        (), m, rng=0)
    seeking = Planner(cfg(**base, lambda_wm=1.0, phi=0.0, rho_max=0.0, c_u_max=0.5)).search(
        (), m, rng=0)
    neutral = Planner(cfg(**base, lambda_wm=0.0)).search((), m, rng=0)
    assert averse.action == 0 and averse.visits[0] > 2 * averse.visits[1]
    assert seeking.action == 1 and seeking.visits[1] > 2 * seeking.visits[0]
    assert averse.visits[1] < neutral.visits[1] < seeking.visits[1]


def test_uncertainty_is_eq_4_cached_per_edge():
    w = FactWorld(n=3, ordered=2, u_base=0.1)
    c = preset("full", num_simulations=20, horizon=2, lambda_wm=0.5, lambda_vlm=2.0,
               lambda_pi=3.0)
    r = Planner(c).search(w.initial(), w, w.scorer(u_vlm=0.2), w.prior(), rng=0)
    _, upi = w.prior().distribution(w.initial())
    np.testing.assert_allclose(r.u, 0.5 * 0.1 + 2.0 * 0.2 + 3.0 * upi)


def test_split_uncertainty_is_opt_in():
    w = FactWorld(n=3, ordered=2)
    a = Planner(preset("full", num_simulations=40)).search(w.initial(), w, w.scorer(),
                                                           w.prior(), rng=0)
    b = Planner(preset("full", num_simulations=40, split_uncertainty=True)).search(
        w.initial(), w, w.scorer(), w.prior(), rng=0)
    assert a.action == b.action == 0
    np.testing.assert_allclose(a.u, b.u)


# -- feasibility -----------------------------------------------------------------------------------
def test_p_success_makes_the_planner_avoid_infeasible_actions():
    m = Bandit(rewards=[0.5, 1.0], p=[1.0, 0.1])
    r = Planner(cfg(num_simulations=100, violation_penalty=0.5)).search(0, m, rng=0)
    assert r.action == 0
    assert r.q[1] == pytest.approx(0.1 * 1.0 - 0.9 * 0.5)
    ignore = Planner(cfg(num_simulations=100, feasibility="ignore")).search(0, m, rng=0)
    assert ignore.action == 1


def test_sampled_feasibility_in_rollouts_ends_them():
    w = FactWorld(n=4, ordered=4, p_infeasible=0.0)
    c = preset("wm", num_simulations=50, horizon=6, feasibility="sample")
    r = Planner(c).search(w.initial(), w, rng=0)
    assert r.action == 0  # the only feasible first step


# -- determinism -----------------------------------------------------------------------------------
def test_same_seed_same_tree_and_other_seed_other_rollouts():
    w = FactWorld(n=4, ordered=2)
    c = preset("full", num_simulations=80, horizon=4, dirichlet_fraction=0.25)
    runs = [Planner(c).search(w.initial(), w, w.scorer(), w.prior(), rng=np.random.default_rng(7))
            for _ in range(2)]
    a, b = (r.tree.to_arrays() for r in runs)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    other = Planner(c).search(w.initial(), w, w.scorer(), w.prior(), rng=8).tree.to_arrays()
    assert not np.array_equal(np.nan_to_num(other["children_values"][0]),
                              np.nan_to_num(a["children_values"][0]))


# -- legal mask, results ---------------------------------------------------------------------------
def test_legal_mask_is_respected():
    m = Bandit(rewards=[0.1, 1.0, 0.5])
    r = Planner(cfg(num_simulations=50)).search(0, m, rng=0, legal=[True, False, True])
    assert r.action == 2 and r.visits[1] == 0
    assert r.prior[1] == 0.0 and r.prior.sum() == pytest.approx(1.0)


def test_result_fields_and_policy():
    m = TreeMDP(branching=3, depth=3, seed=0)
    r = search((), m, config=cfg(num_simulations=64))
    assert r.simulations_used == 64 and r.visits.sum() == 64 and r.stop_reason == "budget"
    assert r.visits.shape == r.q.shape == r.u.shape == r.prior.shape == (3,)
    assert r.action == int(np.argmax(r.visits))
    np.testing.assert_allclose(r.policy(), r.visits / 64)
    assert r.policy(0.0)[r.action] == 1.0
    assert r.principal_variation()[0] == r.action
    assert 0 <= r.sample_action(np.random.default_rng(0)) < 3
    arrays = r.tree.to_arrays()
    assert arrays["children_visits"].shape == (r.tree.num_nodes, 3)


# -- bad input -------------------------------------------------------------------------------------
class _BadPrior:
    def distribution(self, state):
        return np.full(4, 0.25), 0.0


class _BadStep(TrivialModel):
    def step(self, states, actions):
        ns, p, u = super().step(states, actions)
        return ns[:-1], p, u


class _BadP(TrivialModel):
    def step(self, states, actions):
        ns, p, u = super().step(states, actions)
        return ns, p * 2, u


def test_bad_input_gives_clear_errors():
    m = TrivialModel(num_actions=3, max_depth=3)
    p = Planner(preset("full", num_simulations=5))
    with pytest.raises(ProtocolError, match="4 probabilities for 3 actions"):
        p.search(0, m, prior=_BadPrior(), rng=0)
    with pytest.raises(ProtocolError, match="2 next states for a batch of 3"):
        p.search(0, _BadStep(3, 3), rng=0)
    with pytest.raises(ProtocolError, match="p_success outside"):
        p.search(0, _BadP(3, 3), rng=0)
    with pytest.raises(ConfigError, match="budget of 0"):
        p.search(0, m, rng=0, num_simulations=0)
    with pytest.raises(ProtocolError, match="legal mask has 2 entries for 3"):
        p.search(0, m, rng=0, legal=[True, False])
    with pytest.raises(ProtocolError, match="num_actions"):
        p.search(0, object(), rng=0)
    with pytest.raises(ProtocolError, match="terminal"):
        p.search(3, m, rng=0)
    with pytest.raises(ConfigError):
        Planner({"num_simulations": 3})  # type: ignore[arg-type]
    with pytest.raises(ProtocolError):
        UniformPrior(0)


def test_the_root_record_is_what_the_search_saw_and_the_root_mask_narrows_the_choice():
    w = FactWorld(n=4, ordered=2, risky=[1])
    scorer, prior = w.scorer(), w.prior()
    s0 = w.initial()
    seen = []

    def mask(legal, imagined_next):
        seen.append(list(imagined_next))
        legal[0] = False  # the best action, masked by the caller
        return legal

    planner = Planner(preset("full", num_simulations=32))
    r = planner.search(s0, w, scorer, prior, rng=0, root_mask=mask, record_root=True)
    ns, p, u = w.step([s0] * w.num_actions, np.arange(w.num_actions))
    assert seen == [ns] and r.root.next_states == ns
    assert np.array_equal(r.root.p_success, p) and np.array_equal(r.root.u_wm, u)
    phi, uv = scorer.score([s0])
    assert (r.root.phi, r.root.u_vlm) == (float(phi[0]), float(uv[0]))
    P, upi = prior.distribution(s0)
    assert np.allclose(r.root.prior, P, atol=1e-12) and r.root.u_pi == pytest.approx(upi)
    assert r.action != 0 and r.visits[0] == 0
    plain = Planner(preset("full", num_simulations=32)).search(s0, w, scorer, prior, rng=0)
    assert plain.root is None and plain.action == 0


def test_a_root_mask_that_leaves_nothing_legal_is_a_protocol_error():
    w = FactWorld(n=3)
    with pytest.raises(ProtocolError, match="root_mask"):
        Planner(preset("full", num_simulations=8)).search(
            w.initial(), w, root_mask=lambda legal, ns: np.zeros_like(legal))


def test_without_a_scorer_or_prior_the_root_record_says_so():
    w = FactWorld(n=3)
    r = Planner(preset("wm", num_simulations=8)).search(w.initial(), w, record_root=True)
    assert r.root.phi is None and r.root.prior is None and len(r.root.next_states) == 6
