"""The learned progress scorer and action prior: parser, training, checkpoints, shipped weights."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uamcts.errors import CheckpointError
from uamcts.models import make_prior, make_scorer
from uamcts.models.observation import Observation
from uamcts.models.learned.network import (
    LearnedConfig,
    TrainSettings,
    load_checkpoint,
    save_checkpoint,
    train_model,
)
from uamcts.models.scorers.task_text import parse_instruction
from uamcts.domain.tasks import TASKS, get_task, training_tasks
from uamcts.domain.vocabulary import ACTIONS

FAST = TrainSettings(epochs=6, batch_size=64, lr=5e-3, seed=0, time_budget_s=30.0, val_fraction=0.0)


@pytest.fixture(scope="module")
def tiny_data():
    from uamcts.models.learned.data import build_dataset

    return build_dataset(6, seeds_per_task=1, walks_per_state=1, walk_len=2, replan_fraction=0.1,
                         layouts=("galley",))


@pytest.fixture(scope="module")
def tiny_scorer(tiny_data):
    return train_model(tiny_data, LearnedConfig(kind="scorer", members=2, hidden=16), FAST)


@pytest.fixture(scope="module")
def t1_trajectory():
    from uamcts.models.quality import expert_trajectories

    return expert_trajectories([0], tasks=[get_task("T1")])[0]


# -- the instruction parser -------------------------------------------------------------------
def test_parser_reads_the_family_instructions():
    for task in training_tasks(120):
        spec = parse_instruction(task.instruction)
        assert (spec.template, spec.obj, spec.target) == task.triple, task.instruction


def test_parser_reads_paraphrases():
    s = parse_instruction("Take the knife from the drawer, wash it and place it on the dining table, then tidy.")
    assert (s.template, s.obj, s.target) == ("clean_place", "knife", "dining_table")
    s = parse_instruction("Store a slice of bread in the fridge.")
    assert (s.template, s.obj, s.target, s.placed) == ("slice_place", "bread", "fridge", "bread_slice")
    s = parse_instruction("Chill the apple, then put it on the counter beside the sink")
    assert (s.template, s.obj, s.target) == ("cool_place", "apple", "counter_sink")
    s = parse_instruction("do something")
    assert (s.template, s.obj, s.target) == ("place", None, None)


# -- training and checkpoints -----------------------------------------------------------------
def test_training_on_a_tiny_dataset_lowers_the_loss(tiny_data, tiny_scorer):
    assert (~tiny_data.expert).any() and tiny_data.expert.any()
    _ckpt, m = tiny_scorer
    assert m["train_loss"] < m["initial_train_loss"]
    from dataclasses import replace

    _ckpt, m = train_model(tiny_data, LearnedConfig(kind="prior", members=1, hidden=16), replace(FAST, epochs=20))
    assert m["train_loss"] < 0.8 * m["initial_train_loss"]


def test_training_data_never_holds_evaluation_tasks(tiny_data):
    evaluation = {t.instruction for t in TASKS}
    assert not evaluation & set(tiny_data.instructions)


def test_checkpoint_round_trip_gives_identical_predictions(tmp_path, tiny_scorer, t1_trajectory):
    from uamcts.models.scorers.learned import LearnedScorer
    from uamcts.models.learned.features import state_inputs
    from uamcts.models.learned.network import scorer_forward

    ckpt, _ = tiny_scorer
    path = save_checkpoint(tmp_path / "sc", ckpt)
    assert path.name == "model.safetensors"
    assert b"pickle" not in path.read_bytes()[:64]
    task = t1_trajectory.task
    facts = np.stack([s.facts for s in t1_trajectory.states])
    want = scorer_forward(ckpt.tensors, state_inputs(facts, parse_instruction(task.instruction))).mean(0)
    scorer = LearnedScorer(checkpoint=tmp_path / "sc")
    phi, u = scorer.score([Observation(s) for s in t1_trajectory.states], task)
    np.testing.assert_array_equal(phi, np.clip(want, 0, 1))
    assert np.all((u >= 0) & (u <= 0.25))
    again, _ = LearnedScorer(checkpoint=path).score(t1_trajectory.states, task)
    np.testing.assert_array_equal(phi, again)


def _header_and_data(path):
    raw = path.read_bytes()
    n = int.from_bytes(raw[:8], "little")
    return raw, n


def test_mismatched_vocabulary_is_refused(tmp_path, tiny_scorer):
    ckpt, _ = tiny_scorer
    p = save_checkpoint(tmp_path / "v", ckpt, vocab_hash="0000000000000000")
    with pytest.raises(CheckpointError, match="vocabulary"):
        load_checkpoint(p, kind="scorer")


def test_damaged_files_are_refused(tmp_path, tiny_scorer):
    ckpt, _ = tiny_scorer
    p = save_checkpoint(tmp_path / "d", ckpt)
    raw, n = _header_and_data(p)
    flipped = bytearray(raw)
    flipped[8 + n + 17] ^= 0xFF  # a byte of the tensor data
    bad = tmp_path / "flipped.safetensors"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(CheckpointError, match="checksum"):
        load_checkpoint(bad, kind="scorer")
    cut = tmp_path / "cut.safetensors"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match="damaged"):
        load_checkpoint(cut, kind="scorer")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError):
        load_checkpoint(junk, kind="scorer")
    with pytest.raises(CheckpointError, match="not a prior"):
        load_checkpoint(p, kind="prior")
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing", kind="scorer")


def test_the_header_is_json_with_provenance(tmp_path, tiny_scorer):
    from uamcts.domain.vocabulary import vocabulary_hash

    ckpt, _ = tiny_scorer
    p = save_checkpoint(tmp_path / "h", ckpt)
    raw, n = _header_and_data(p)
    header = json.loads(json.loads(raw[8:8 + n])["__metadata__"]["uamcts"])
    assert header["format"] == "uamcts-learned-model" and header["kind"] == "scorer"
    assert header["vocabulary_hash"] == vocabulary_hash()
    assert header["config"]["members"] == 2
    assert "never T1-T5" in header["training"]["dataset"]["source"]


# -- the shipped checkpoints ------------------------------------------------------------------
def test_shipped_scorer_loads_and_orders_t1(t1_trajectory):
    from scipy.stats import spearmanr

    scorer = make_scorer("learned")
    assert scorer.info()["privileged"] is False and scorer.label == "learned"
    phi, u = scorer.score(t1_trajectory.states, t1_trajectory.task)
    rho = spearmanr(np.arange(len(phi)), phi).statistic
    assert rho > 0.7
    assert phi[-1] > 0.8 and phi[0] < 0.2
    assert np.all((u >= 0) & (u <= 0.25))
    _, h = make_scorer("learned", uncertainty="entropy").score(t1_trajectory.states[:3], t1_trajectory.task)
    assert np.all((h >= 0) & (h <= np.log(11) + 1e-9))


def test_shipped_prior_beats_chance_on_t1(t1_trajectory):
    prior = make_prior("learned")
    assert prior.info()["privileged"] is False
    hits = []
    for state, a in zip(t1_trajectory.states[:-1], t1_trajectory.plan):
        probs, u_pi = prior.distribution(Observation(state), t1_trajectory.task, ACTIONS)
        assert probs.shape == (len(ACTIONS),) and abs(probs.sum() - 1) < 1e-9 and probs.min() > 0
        assert 0 <= u_pi <= np.log(len(ACTIONS)) + 1e-9
        hits.append(int(np.argmax(probs)) == a.index)
    assert np.mean(hits) > 0.3
    probs, _ = prior.distribution(t1_trajectory.states[0], t1_trajectory.task, ["go to the sink", "dance"])
    assert probs.shape == (2,) and probs.min() > 0


def test_train_scorer_command_writes_a_checkpoint(tmp_path, capsys):
    from uamcts.cli import main

    rc = main(["train-scorer", "--tasks", "3", "--seeds-per-task", "1", "--walks", "1", "--epochs", "2",
               "--members", "2", "--hidden", "8", "--out", str(tmp_path / "cli"), "--no-progress", "--json"])
    assert rc == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["examples"] > 0 and (tmp_path / "cli" / "model.safetensors").is_file()
    assert (tmp_path / "cli" / "metrics.json").is_file()
    make_scorer("learned", checkpoint=tmp_path / "cli")


# -- DAgger -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_prior(tiny_data):
    return train_model(tiny_data, LearnedConfig(kind="prior", members=1, hidden=16), FAST)


def test_a_dagger_round_labels_the_visited_states_with_an_optimal_action(tiny_data, tiny_prior):
    from uamcts.models.learned.data import add_policy_states, progress_label
    from uamcts.domain import rules as D
    from uamcts.domain.astar import search

    ckpt, _ = tiny_prior
    more = add_policy_states(tiny_data, ckpt, seeds_per_task=1, temperature=2.0, explore=0.3, seed=3)
    n0, n1 = len(tiny_data.a_label), len(more.a_label)
    assert n1 > n0 and len(more.progress) - len(tiny_data.progress) == n1 - n0
    assert more.instructions == tiny_data.instructions
    assert more.meta["dagger"][-1]["states"] == n1 - n0
    tasks = training_tasks(tiny_data.meta["n_tasks"], tiny_data.meta["task_seed"])
    rng = np.random.default_rng(0)
    for i in rng.choice(np.arange(n0, n1), size=min(12, n1 - n0), replace=False):
        task = tasks[int(more.a_task_of[i])]
        facts = more.a_facts[i]
        after, violation, _ = D.apply(facts, int(more.a_label[i]))
        # the label is the first action of SOME optimal plan: it shortens the optimal plan by one
        assert violation is None
        assert search(after, task.goal).length == search(facts, task.goal).length - 1
        want = progress_label(task, facts, search(facts, task.goal).length, tiny_data.meta["label"])
        assert more.progress[len(tiny_data.progress) + (i - n0)] == pytest.approx(want)


def test_dagger_refuses_a_scorer_checkpoint(tiny_data, tiny_scorer):
    from uamcts.errors import ConfigError
    from uamcts.models.learned.data import add_policy_states

    with pytest.raises(ConfigError, match="rolls out a prior"):
        add_policy_states(tiny_data, tiny_scorer[0])


def test_train_prior_command_runs_dagger_rounds(tmp_path, capsys):
    from uamcts.cli import main

    rc = main(["train-prior", "--tasks", "3", "--seeds-per-task", "1", "--walks", "1", "--epochs", "2",
               "--hidden", "8", "--dagger-rounds", "2", "--dagger-seeds", "1", "--out", str(tmp_path / "p"),
               "--no-progress", "--json"])
    assert rc == 0
    metrics = json.loads(capsys.readouterr().out)
    rounds = metrics["dagger"]
    assert [r["round"] for r in rounds] == [0, 1, 2]
    assert rounds[0]["examples"] < rounds[1]["examples"] < rounds[2]["examples"]
    assert len(metrics["dataset"]["dagger"]) == 2
    make_prior("learned", checkpoint=tmp_path / "p")


def test_bad_dagger_arguments_exit_2(tmp_path):
    from uamcts.cli import main

    try:  # refused by argparse (SystemExit 2) or by the command (return 2): exit code 2 either way
        code = main(["train-prior", "--dagger-rounds", "-1", "--out", str(tmp_path / "x")])
    except SystemExit as e:
        code = e.code
    assert code == 2


def test_the_blended_progress_label_moves_with_every_optimal_action():
    from uamcts.models.learned.data import PLAN_HORIZON, progress_label
    from uamcts.domain import rules as D
    from uamcts.domain.initial import sample_initial
    from uamcts.domain.astar import search

    task = training_tasks(8)[3]
    facts = sample_initial(task, "galley", np.random.default_rng(0)).facts()
    plan = search(facts, task.goal).plan
    labels = []
    for j, a in enumerate(plan):
        labels.append(progress_label(task, facts, len(plan) - j))
        assert progress_label(task, facts, len(plan) - j, "checklist") == task.checklist_progress(facts)
        facts, _, _ = D.apply(facts, a)
    labels.append(progress_label(task, facts, 0))
    assert labels[-1] == pytest.approx(1.0)
    steps = np.diff(labels)
    # strictly increasing once the plan is within the horizon; never decreasing before
    assert np.all(steps >= 0) and np.all(steps[-min(len(steps), PLAN_HORIZON - 1):] > 0)
    assert progress_label(task, facts, None) == pytest.approx(0.5 * task.checklist_progress(facts))


def test_closing_the_target_before_its_object_is_in_it_is_an_action_input():
    from uamcts.models.learned.features import ACTION_DIM, action_inputs
    from uamcts.domain import rules as D
    from uamcts.domain.initial import sample_initial

    task = get_task("T2")
    spec = parse_instruction(task.instruction)
    idx = {a.name: a.index for a in ACTIONS}
    facts = sample_initial(task, "galley", np.random.default_rng(0)).facts()
    for a in ("navigate(fridge)", "open(fridge)", "pickup(bread)", "put(counter_fridge)",
              "navigate(drawer)", "open(drawer)", "pickup(knife)", "navigate(fridge)",
              "slice(bread)", "put(counter_fridge)"):
        facts, violation, _ = D.apply(facts, idx[a])
        assert violation is None, a
    early = action_inputs(facts, spec)[0, :, -1]
    assert ACTION_DIM == action_inputs(facts, spec).shape[-1]
    assert early[idx["close(fridge)"]] == 1.0  # the slice is still on the counter
    assert early.sum() == 1.0  # only closing the target, not the drawer or a pickup
    for a in ("pickup(bread_slice)", "put(fridge)"):
        facts, violation, _ = D.apply(facts, idx[a])
        assert violation is None, a
    assert action_inputs(facts, spec)[0, idx["close(fridge)"], -1] == 0.0  # now it is done
