"""AgentConfig: validation (every unknown name is an UnknownNameError), the planner it resolves
to, the config hash that keys results; the shared CLI arguments; make_world."""

from __future__ import annotations

import argparse
import json
import re

import pytest

from uamcts.agent import AGENT_PLANNER_DEFAULTS, METHODS, WORLDS, AgentConfig, make_world
from uamcts.agent.cli_args import add_agent_arguments, agent_config, check_world_model
from uamcts.errors import CheckpointError, ConfigError, UamctsError, UnknownNameError


def test_methods_and_worlds_are_the_papers():
    assert METHODS == ("wm", "wm+vlm", "wm+llm", "full")
    assert WORLDS == ("physics", "symbolic")


def test_defaults():
    c = AgentConfig()
    from uamcts.models import PRIOR_NAMES, SCORER_NAMES

    assert (c.method, c.world, c.layout, c.robot) == ("full", "physics", "galley", "Panda")
    assert c.scorer in SCORER_NAMES and c.prior in PRIOR_NAMES
    assert c.num_simulations == 64 and c.max_steps is None and c.retry_limit == 1
    assert c.world_model is None and c.planner == {}


@pytest.mark.parametrize("field, value, valid", [
    ("method", "wm+magic", "wm, wm+vlm, wm+llm, full"),
    ("world", "moon", "physics, symbolic"),
    ("layout", "mansion", "galley"),
    ("robot", "R2D2", "Panda"),
    ("scorer", "crystal_ball", "oracle"),
    ("prior", "horoscope", "embedding"),
])
def test_unknown_names_raise_unknown_name_error(field, value, valid):
    with pytest.raises(UnknownNameError) as err:
        AgentConfig(**{field: value})
    assert err.value.kind == field and err.value.name == value
    assert f"unknown {field} {value!r}" in str(err.value) and valid in str(err.value)


def test_replace_validates_too():
    with pytest.raises(UnknownNameError):
        AgentConfig(world="symbolic").replace(method="nope")


@pytest.mark.parametrize("kw, text", [
    (dict(num_simulations=0), "num_simulations"),
    (dict(max_steps=0), "max_steps"),
    (dict(retry_limit=-1), "retry_limit"),
    (dict(mask_no_ops="yes"), "mask_no_ops must be true or false"),
    (dict(planner={"horizon": -1}), "horizon"),
    (dict(timestep=0.05), "timestep must be between 0.0005 and 0.01 s"),
    (dict(timestep=0.002, world="symbolic"), "the symbolic world has no physics step"),
])
def test_out_of_range_values_are_config_errors(kw, text):
    with pytest.raises(ConfigError, match=text) as err:
        AgentConfig(**kw)
    assert not isinstance(err.value, UnknownNameError)


def test_unknown_planner_override_is_rejected():
    with pytest.raises(UnknownNameError, match="planner config field 'bogus'"):
        AgentConfig(planner={"bogus": 1})


def test_planner_config_adds_the_agent_defaults_and_the_budget():
    p = AgentConfig(method="full", num_simulations=12).planner_config()
    assert p.num_simulations == 12
    for k, v in AGENT_PLANNER_DEFAULTS.items():
        assert getattr(p, k) == v, k
    # overrides win over the agent defaults
    q = AgentConfig(planner={"reuse_subtree": False, "horizon": 2}).planner_config()
    assert q.reuse_subtree is False and q.horizon == 2


def test_planner_profile_is_named_and_hash_neutral_at_its_default():
    from uamcts.planner.config import DEFAULT_SIMULATIONS, PRESETS

    agent = AgentConfig(world="symbolic")
    assert agent.planner_profile == "agent" and agent.num_simulations == DEFAULT_SIMULATIONS
    assert "planner_profile" not in agent.to_dict()  # rows written before the field resume
    paper = AgentConfig(world="symbolic", planner_profile="paper")
    assert paper.to_dict()["planner_profile"] == "paper"
    assert paper.config_hash() != agent.config_hash()
    # the paper profile is the preset as written, with the budget and overrides on top
    assert paper.planner_config() == PRESETS["full"]
    q = AgentConfig(world="symbolic", planner_profile="paper", num_simulations=9,
                    planner={"horizon": 2}).planner_config()
    assert q.num_simulations == 9 and q.horizon == 2 and q.prune_below == PRESETS["full"].prune_below


@pytest.mark.parametrize("profile, error", [("fast", UnknownNameError), (3, ConfigError)])
def test_bad_planner_profile_is_a_config_error(profile, error):
    with pytest.raises(error, match="planner.profile"):
        AgentConfig(world="symbolic", planner_profile=profile)


@pytest.mark.parametrize("method, scorer, prior", [
    ("wm", False, False), ("wm+vlm", True, False), ("wm+llm", False, True), ("full", True, True)])
def test_methods_differ_in_scorer_and_prior(method, scorer, prior):
    c = AgentConfig(method=method)
    assert c.uses_scorer is scorer and c.uses_prior is prior


def test_methods_share_the_stopping_rule():
    # "simulations per successful episode" compares like with like
    cfgs = [AgentConfig(method=m).planner_config() for m in METHODS]
    for k in ("adaptive_stop", "reuse_subtree", "violation_penalty", "num_simulations"):
        assert len({getattr(p, k) for p in cfgs}) == 1, k


def test_to_dict_is_json_and_has_the_resolved_planner():
    d = AgentConfig(world="symbolic", planner={"horizon": 3}).to_dict()
    json.dumps(d)
    assert d["planner"] == {"horizon": 3} and d["planner_resolved"]["horizon"] == 3
    assert d["planner_resolved"]["num_simulations"] == 64


def test_config_hash_is_stable_and_sensitive():
    from uamcts.models import PRIOR_NAMES, SCORER_NAMES

    base = AgentConfig(world="symbolic", num_simulations=8)
    h = base.config_hash()
    assert re.fullmatch(r"[0-9a-f]{12}", h)
    assert AgentConfig(world="symbolic", num_simulations=8).config_hash() == h
    changed = [base.replace(method="wm"), base.replace(num_simulations=9),
               base.replace(world="physics"), base.replace(layout="island"),
               base.replace(retry_limit=0), base.replace(max_steps=5),
               base.replace(planner={"horizon": 2}),
               base.replace(scorer=next(n for n in SCORER_NAMES if n != base.scorer)),
               base.replace(prior=next(n for n in PRIOR_NAMES if n != base.prior)),
               base.replace(world_model="somewhere.safetensors")]
    hashes = [c.config_hash() for c in changed]
    assert h not in hashes and len(set(hashes)) == len(hashes)


def test_a_later_planner_field_at_its_old_behaviour_keeps_the_hash():
    """Fields of HASH_NEUTRAL_DEFAULTS at their default are left out of the hash (a directory
    written before they existed resumes); set to anything else they change it, and the
    resolved config written beside the results still names them."""
    from uamcts.planner.config import HASH_NEUTRAL_DEFAULTS, PlannerConfig

    base = AgentConfig(world="symbolic")
    for name, default in HASH_NEUTRAL_DEFAULTS.items():
        assert getattr(PlannerConfig(), name) == default
        assert name in base.to_dict()["planner_resolved"]
    assert base.replace(planner={"shaping_gamma": 1.0}).config_hash() != base.config_hash()
    # the hash of the rows kept by the weld (benchmarks/results/table1_assisted_grasps, written
    # before shaping_gamma existed, when the weld and the rules grounder were the defaults) is
    # still theirs
    assert AgentConfig(method="full", grasp="assisted", grounder="rules").config_hash() == "ccc28231b136"
    # the friction grasp hashes as the rows that asked for it by name
    rules = AgentConfig(method="full", grounder="rules")
    assert rules.config_hash() == AgentConfig(method="full", grasp="physical", grounder="rules").config_hash() \
        != "ccc28231b136"
    # the default grounder (the cascade) is hashed by name; the rules, the default before, are not
    assert "grounder" not in rules.to_dict()
    assert AgentConfig(method="full").to_dict()["grounder"] == "cascade"
    assert AgentConfig(method="full").config_hash() != rules.config_hash()


def test_the_physics_step_is_resolved_into_the_hash():
    """A physics episode's hash holds the step it runs at: the default (None) and the same value
    written out hash alike, the earlier 2 ms does not; the symbolic world has none."""
    from uamcts.sim.kitchen_model import TIMESTEP

    default = AgentConfig()
    assert default.physics_timestep() == TIMESTEP == 0.004
    assert default.to_dict()["timestep"] == TIMESTEP
    assert AgentConfig(timestep=TIMESTEP).config_hash() == default.config_hash()
    assert AgentConfig(timestep=0.002).config_hash() != default.config_hash()
    assert AgentConfig(world="symbolic").to_dict()["timestep"] is None


def test_the_motion_revision_is_hashed_into_physics_episodes(monkeypatch):
    """A change of how the robot moves (skills.motion.MOTION_REVISION) changes a physics
    episode's hash, so its rows are never resumed with the earlier motions'; symbolic episodes
    move no robot and keep their hash."""
    from uamcts.skills import motion

    physics, symbolic = AgentConfig(), AgentConfig(world="symbolic")
    assert physics.to_dict()["motion_revision"] == motion.MOTION_REVISION
    assert symbolic.to_dict()["motion_revision"] is None
    before = physics.config_hash(), symbolic.config_hash()
    monkeypatch.setattr(motion, "MOTION_REVISION", motion.MOTION_REVISION + 1)
    assert physics.config_hash() != before[0]
    assert symbolic.config_hash() == before[1]


# -- cli_args --------------------------------------------------------------------------------
def _parse(argv, method=True):
    p = argparse.ArgumentParser()
    add_agent_arguments(p, method=method)
    return p.parse_args(argv)


def test_agent_config_from_arguments():
    args = _parse(["--method", "wm", "--world", "symbolic", "--layout", "island", "--robot", "UR5e",
                   "--simulations", "9", "--max-steps", "3", "--planner", '{"horizon": 2}'])
    assert agent_config(_parse(["--timestep", "0.002"])).timestep == 0.002
    c = agent_config(args)
    assert (c.method, c.world, c.layout, c.robot, c.num_simulations, c.max_steps) == (
        "wm", "symbolic", "island", "UR5e", 9, 3)
    assert c.planner == {"horizon": 2}
    # without --method (eval), the method is given explicitly
    c2 = agent_config(_parse(["--world", "symbolic"], method=False), method="wm+vlm")
    assert c2.method == "wm+vlm"


def test_an_arm_the_skills_are_not_validated_on_gets_a_note(capsys):
    """In physics, an arm the expert sweep has not validated gets one line on stderr naming the
    arms that work; a validated arm, or the symbolic world, gets none."""
    from uamcts.sim.robots import ROBOTS, unvalidated_robot_note

    agent_config(_parse(["--robot", "Kinova3"]))
    err = capsys.readouterr().err
    assert "not validated on the Kinova3" in err and "Panda, UR5e, Sawyer" in err
    for argv in (["--robot", "Sawyer"], ["--robot", "UR5e"], ["--robot", "Kinova3", "--world", "symbolic"]):
        agent_config(_parse(argv))
        assert capsys.readouterr().err == ""
    assert {n for n, s in ROBOTS.items() if s.validated} == {"Panda", "Sawyer", "UR5e"}
    assert unvalidated_robot_note("Panda") is None


def test_the_agents_masks_and_retries_from_arguments():
    c = agent_config(_parse(["--retry-limit", "0", "--revisit-limit", "3", "--no-op-mask", "off"]))
    assert (c.retry_limit, c.revisit_limit, c.mask_no_ops) == (0, 3, False)
    assert c.config_hash() != AgentConfig().replace(retry_limit=0, revisit_limit=3).config_hash()
    with pytest.raises(ConfigError, match="revisit_limit must be >= 0"):
        agent_config(_parse(["--revisit-limit", "-1"]))


def test_argument_defaults_are_the_config_defaults():
    c = agent_config(_parse([]))
    assert c == AgentConfig()


@pytest.mark.parametrize("text, match", [("{not json", "JSON object"), ("[1, 2]", "JSON object"),
                                         ('"horizon"', "JSON object")])
def test_bad_planner_json_is_a_config_error(text, match):
    with pytest.raises(ConfigError, match=match):
        agent_config(_parse(["--planner", text]))


def test_bad_names_from_arguments():
    with pytest.raises(UnknownNameError):
        agent_config(_parse(["--prior", "tea_leaves"]))


def test_check_world_model_missing_path(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        check_world_model(str(tmp_path / "missing.safetensors"))


def test_check_world_model_damaged_file(tmp_path):
    p = tmp_path / "damaged.safetensors"
    p.write_bytes(b"this is not a checkpoint")
    with pytest.raises(UamctsError, match="damaged"):
        check_world_model(str(p))


def test_check_world_model_default_loads():
    check_world_model(None)


# -- worlds ----------------------------------------------------------------------------------
def test_make_world_unknown():
    with pytest.raises(UnknownNameError, match="unknown world 'moon'"):
        make_world("moon")


def test_symbolic_world_has_no_frames_and_is_seeded():
    from uamcts.domain.tasks import get_task

    w = make_world("symbolic")
    assert w.name == "symbolic" and w.frame() is None
    w.set_frame_callback(lambda _w: None)  # nothing to film; accepted
    s0 = w.reset(get_task("T2"), 3)
    again = make_world("symbolic").reset(get_task("T2"), 3)
    assert s0 == again
    assert (s0.features == again.features).all()
    state, outcome = w.step(0)
    assert outcome.physics_steps == 0
    w.close()


# -- strict_backends and field checking ------------------------------------------------------
def test_strict_backends_is_in_the_config_and_its_hash_only_when_true():
    """Off (the default), the field is neither in to_dict (config.json) nor in the hash, so every
    configuration from before it keeps its hash: the Table I rows kept by the weld (ccc28231b136)
    and a symbolic one's, both computed before the field existed."""
    default = AgentConfig(method="full", grasp="assisted", grounder="rules")
    assert "strict_backends" not in default.to_dict()
    assert default.config_hash() == "ccc28231b136"
    assert AgentConfig(world="symbolic", num_simulations=8, max_steps=3,
                       grounder="rules").config_hash() == SYMBOLIC_HASH
    strict = default.replace(strict_backends=True)
    assert strict.to_dict()["strict_backends"] is True
    assert strict.config_hash() != default.config_hash()
    assert strict.replace(strict_backends=False).config_hash() == default.config_hash()


#: AgentConfig(world="symbolic", num_simulations=8, max_steps=3).config_hash() before
#: strict_backends existed
SYMBOLIC_HASH = "7109d7e70b65"


def test_a_planner_override_of_the_budget_is_a_config_error_not_a_type_error():
    with pytest.raises(ConfigError, match="'num_simulations' is an AgentConfig field") as err:
        AgentConfig(world="symbolic", planner={"num_simulations": 8})
    assert not isinstance(err.value, TypeError)


def test_an_unknown_field_is_an_unknown_name_listing_the_fields():
    with pytest.raises(UnknownNameError, match="unknown AgentConfig field 'simulations'") as err:
        AgentConfig(world="symbolic", simulations=8)
    assert "num_simulations" in str(err.value) and "strict_backends" in str(err.value)
    with pytest.raises(UnknownNameError, match="'bogus'"):
        AgentConfig(world="symbolic").replace(bogus=1)


@pytest.mark.parametrize("kw, text", [
    (dict(num_simulations="8"), "num_simulations must be an integer, got '8'"),
    (dict(num_simulations=8.0), "num_simulations must be an integer"),
    (dict(max_steps=True), "max_steps must be an integer or None"),
    (dict(retry_limit=None), "retry_limit must be an integer"),
    (dict(planner="horizon=3"), "planner must be a dict"),
    (dict(prior_options=None), "prior_options must be a dict"),
    (dict(strict_backends="yes"), "strict_backends must be true or false"),
    (dict(mask_no_ops=1), "mask_no_ops must be true or false"),
    (dict(world=None), "world must be a string"),
    (dict(timestep="0.004"), "timestep must be a number or None"),
])
def test_ill_typed_fields_are_config_errors_naming_the_field(kw, text):
    with pytest.raises(ConfigError, match=re.escape(text)):
        AgentConfig(**{"world": "symbolic", **kw})


def test_numpy_integers_and_paths_are_still_accepted(tmp_path):
    import numpy as np

    c = AgentConfig(world="symbolic", num_simulations=np.int64(8), max_steps=np.int32(3))
    assert c.planner_config().num_simulations == 8
    assert AgentConfig(world="symbolic", world_model=tmp_path / "wm").world_model == tmp_path / "wm"


def test_the_kitchen_config_owns_the_layout_robot_and_physics_step():
    from uamcts.sim.kitchen import KitchenConfig
    from uamcts.sim.kitchen_model import TIMESTEP

    c = AgentConfig(layout="island", robot="UR5e", timestep=0.002, grasp="physical")
    k = c.kitchen_config()
    assert isinstance(k, KitchenConfig)
    assert (k.layout, k.robot, k.timestep) == ("island", "UR5e", 0.002)
    assert c.physics_timestep() == 0.002
    assert AgentConfig().kitchen_config().timestep == TIMESTEP == AgentConfig().physics_timestep()
    assert c.skill_config().grasp_mode == "physical"
    symbolic = AgentConfig(world="symbolic")
    assert symbolic.skill_config() is None and symbolic.physics_timestep() is None


def test_a_physics_world_takes_a_kitchen_config_and_nothing_else():
    from uamcts.skills.physics_world import PhysicsWorld

    with pytest.raises(ConfigError, match="KitchenConfig"):
        PhysicsWorld("island")
