"""The shipped default checkpoint: present, small, labelled with its source, and usable."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.models.world_model.checkpoint import CHECKPOINT_DIR, default_checkpoint, load_checkpoint


@pytest.fixture(scope="module")
def shipped():
    # the default checkpoint is a deliverable: a missing or unloadable one fails, never skips
    return load_checkpoint(default_checkpoint())


#: a shipped checkpoint's directory says what it was trained on
SHIPPED_DIRS = {"symbolic": "wm_symbolic", "physics": "wm_physics", "physics+symbolic": "wm_mixed"}


def test_shipped_checkpoint_is_small_and_labelled(shipped):
    assert shipped.path.stat().st_size < 8 * 1024 * 1024
    assert shipped.path.parent.name == SHIPPED_DIRS[shipped.source]
    assert shipped.path.is_relative_to(CHECKPOINT_DIR)
    readme = shipped.path.parent / "README.md"
    assert readme.is_file() and shipped.source in readme.read_text()


def test_shipped_checkpoint_predicts_the_symbolic_domain(shipped, tiny_eval):
    from uamcts.models.world_model.inference import NumpyEnsemble

    assert "symbolic" in shipped.source, "a physics-only checkpoint needs its own figures here"
    d = tiny_eval["unseen_seeds"]
    p = NumpyEnsemble(shipped).predict(d.facts, d.features, d.actions)
    assert (p.next_facts == d.next_facts).all(axis=1).mean() > 0.9


def test_shipped_checkpoint_answers_every_action_at_expert_states(shipped):
    """What the planner asks: all 51 actions at the states of the T1-T5 optimal plans."""
    from uamcts.models.world_model.heldout import all_action_metrics, all_action_set
    from uamcts.models.world_model.inference import NumpyEnsemble

    assert "symbolic" in shipped.source, "a physics-only checkpoint needs its own figures here"
    m = all_action_metrics(NumpyEnsemble(shipped), all_action_set(seeds=1, seed=1, layouts=("galley",)))
    assert m["p_success_accuracy"] > 0.95 and m["p_success_auroc"] > 0.97
    assert m["feasible_exact_match"] > 0.9
