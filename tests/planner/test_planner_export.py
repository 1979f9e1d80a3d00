import json

import pytest

from uamcts.errors import ConfigError
from uamcts.planner import Planner, preset, save_tree, to_dot, to_html, to_json, tree_to_dict
from uamcts.planner.toy import FactWorld


@pytest.fixture(scope="module")
def result():
    w = FactWorld(n=3, ordered=2)
    return Planner(preset("full", num_simulations=40, horizon=2, transpositions=True)).search(
        w.initial(), w, w.scorer(), w.prior(), rng=0)


def test_json_has_visits_q_u_p_phi(result, tmp_path):
    d = json.loads(to_json(result.tree, tmp_path / "t.json"))
    root = d["root"]
    assert root["visits"] == result.tree.visits[result.tree.root]
    assert {"phi", "phi_used", "value"} <= set(root)
    e = root["children"][0]
    assert {"action", "visits", "q", "u", "p", "p_success", "reward"} <= set(e)
    assert sum(c["visits"] for c in root["children"]) == result.visits.sum()
    assert json.loads((tmp_path / "t.json").read_text()) == d


def test_pruning_and_names(result):
    names = [f"act{i}" for i in range(result.tree.num_actions)]
    d = tree_to_dict(result.tree, action_names=names, max_nodes=3, min_visits=2)
    assert d["root"]["children"][0]["name"].startswith("act")
    with pytest.raises(ConfigError):
        tree_to_dict(result.tree, action_names=["x"])


def test_dot_and_html(result, tmp_path):
    dot = to_dot(result.tree)
    assert dot.startswith("digraph") and "N=" in dot and "Phi=" in dot and "u=" in dot
    page = to_html(result.tree, tmp_path / "t.html", title="with priors")
    assert "<details" in page and "with priors" in page and "src=" not in page
    save_tree(result.tree, tmp_path / "t.dot")
    assert (tmp_path / "t.dot").read_text() == dot
    with pytest.raises(ConfigError):
        save_tree(result.tree, tmp_path / "t.xyz")
