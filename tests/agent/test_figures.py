"""The qualitative figures, drawn from real searches and traces of symbolic episodes."""

from __future__ import annotations

import pytest

from uamcts.agent.figures import (imagined_line, plot_episode, plot_imagined,
                                  plot_root_uncertainty, plot_tree, plot_trees_side_by_side,
                                  root_actions)
from uamcts.domain.vocabulary import ACTIONS


def _png(path):
    from PIL import Image

    with Image.open(path) as im:
        im.verify()
        return im.format == "PNG" and im.size[0] > 100 and im.size[1] > 100


@pytest.fixture(scope="module")
def full_episode(full_agent):
    r = full_agent.run_episode("T1", 0, keep_trees=True)
    return r, full_agent.first_search, list(full_agent.trees)


@pytest.fixture(scope="module")
def wm_episode(wm_agent):
    r = wm_agent.run_episode("T1", 0, keep_trees=True)
    return r, wm_agent.first_search


def test_plot_tree(full_episode, tmp_path):
    _r, first, _trees = full_episode
    p = plot_tree(first.tree, tmp_path / "tree.png", title="first decision", max_depth=2)
    assert p == tmp_path / "tree.png" and _png(p)


def test_plot_trees_side_by_side(full_episode, wm_episode, tmp_path):
    _r, first, trees = full_episode
    p = plot_trees_side_by_side([("full", first.tree), ("wm", wm_episode[1].tree),
                                 ("full, last decision", trees[-1])], tmp_path / "trees.png")
    assert _png(p)


def test_plot_root_uncertainty(full_episode, tmp_path):
    p = plot_root_uncertainty(full_episode[1], tmp_path / "root.png", top=5)
    assert _png(p)


def test_root_actions_are_the_legal_ones_most_visited_first(full_episode, wm_episode):
    for first in (full_episode[1], wm_episode[1]):
        legal = first.tree.edges[first.tree.root].legal
        shown, n_legal = root_actions(first, top=len(legal))
        assert n_legal == sum(legal) < len(legal)  # T1's first state rules actions out
        assert sorted(shown.tolist()) == [a for a in range(len(legal)) if legal[a]]
        visits = first.visits[shown]
        assert (visits[:-1] >= visits[1:]).all()
        assert shown[0] == first.action
        assert len(root_actions(first, top=3)[0]) == 3


def _label_boxes(ax):
    ax.figure.canvas.draw()
    renderer = ax.figure.canvas.get_renderer()
    return [t.get_window_extent(renderer) for t in ax.texts]


@pytest.fixture(scope="module")
def wide_wm_search(wm_agent):
    """T1's first decision searched as the demo's picture does, with the default budget (64
    simulations): without a prior the visits spread over every navigation."""
    import numpy as np

    from uamcts.agent.bindings import KitchenTaskModel
    from uamcts.agent.config import AgentConfig
    from uamcts.planner import Planner
    from uamcts.domain.tasks import get_task

    state = wm_agent.world().reset(get_task("T1"), 0)
    cfg = AgentConfig(world="symbolic", method="wm").planner_config()
    return Planner(cfg).search(state, wm_agent.world_model, None, None,
                               task=KitchenTaskModel(get_task("T1")), rng=np.random.default_rng(0))


def test_tree_labels_do_not_print_over_each_other(wide_wm_search):
    # four children a node: sixteen edges at depth 2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(11, 4.2))
    try:
        plot_tree(wide_wm_search.tree, None, ax=ax)
        boxes = _label_boxes(ax)
        assert len(boxes) >= 8
        overlapping = [(i, j) for i in range(len(boxes)) for j in range(i + 1, len(boxes))
                       if boxes[i].overlaps(boxes[j])]
        assert overlapping == []
        # the crowded row stands upright, the root's row does not
        rotations = {round(t.get_position()[1], 2): t.get_rotation() for t in ax.texts}
        assert rotations[-0.5] == 0 and rotations[-1.5] == 90
    finally:
        plt.close(fig)


def test_imagined_line(full_episode):
    first = full_episode[1]
    line = imagined_line(first, max_len=4)
    assert 1 <= len(line) <= 4
    names = {a.name for a in ACTIONS}
    for s in line:
        assert set(s) == {"action", "visits", "p_success", "phi", "u"}
        assert s["action"] in names and s["visits"] >= 1 and 0.0 <= s["p_success"] <= 1.0


def test_imagined_line_of_a_fresh_search(wm_agent):
    # right after the search, the principal variation starts with the chosen action
    from uamcts.agent.bindings import KitchenTaskModel
    from uamcts.planner import Planner
    from uamcts.domain.tasks import get_task

    state = wm_agent.world().reset(get_task("T1"), 0)
    result = Planner(wm_agent.config.planner_config()).search(
        state, wm_agent.world_model, None, None, task=KitchenTaskModel(get_task("T1")), rng=0)
    assert imagined_line(result)[0]["action"] == ACTIONS[int(result.action)].name


def test_first_search_still_shows_the_first_decision(full_episode):
    r, first, _trees = full_episode
    assert imagined_line(first)[0]["action"] == r.trace[0].action_name


def test_plot_imagined(full_episode, wm_episode, tmp_path):
    assert _png(plot_imagined(full_episode[1], tmp_path / "imagined.png"))
    assert _png(plot_imagined(wm_episode[1], tmp_path / "imagined_wm.png"))


@pytest.mark.parametrize("as_dicts", [False, True])
def test_plot_episode(full_episode, wm_episode, as_dicts, tmp_path):
    for name, r in (("full", full_episode[0]), ("wm", wm_episode[0])):  # wm: no Phi, no prior
        trace = [s.to_dict() for s in r.trace] if as_dicts else r.trace
        assert _png(plot_episode(trace, tmp_path / f"{name}.png", title=name))


def test_plot_episode_marks_violations(full_episode, tmp_path):
    trace = [s.to_dict() for s in full_episode[0].trace]
    trace[0] = {**trace[0], "success": False, "violation": "collision"}
    assert _png(plot_episode(trace, tmp_path / "v.png"))
