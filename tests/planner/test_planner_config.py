import pytest

from uamcts.errors import ConfigError, UnknownNameError
from uamcts.planner import PRESETS, PlannerConfig, preset


def test_defaults_valid_and_every_symbol_of_algorithm_1_present():
    cfg = PlannerConfig()
    for name in ("num_simulations", "horizon", "gamma", "beta", "alpha", "lambda_wm",
                 "lambda_vlm", "lambda_pi", "phi", "rho_max", "c_u_max", "c_puct"):
        assert hasattr(cfg, name)


def test_presets_match_table_1():
    assert set(PRESETS) == {"wm", "wm+vlm", "wm+llm", "full"}
    wm = preset("wm")
    assert wm.beta == 0 and wm.lambda_vlm == 0 and wm.lambda_pi == 0 and not wm.use_prior
    v = preset("wm+vlm")
    assert v.beta > 0 and v.lambda_vlm > 0 and v.lambda_pi == 0 and not v.use_prior
    llm = preset("wm+llm")
    assert llm.beta == 0 and llm.lambda_pi > 0 and llm.use_prior
    full = preset("full")
    assert full.beta > 0 and full.lambda_vlm > 0 and full.lambda_pi > 0 and full.use_prior
    assert preset("full", num_simulations=7).num_simulations == 7


def test_unknown_preset_lists_valid_names():
    with pytest.raises(UnknownNameError) as e:
        preset("mcts")
    assert "wm+vlm" in str(e.value) and e.value.kind == "planner preset"


@pytest.mark.parametrize("field,value", [
    ("num_simulations", 0), ("num_simulations", -3), ("num_simulations", 2.5),
    ("horizon", -1), ("gamma", 0.0), ("gamma", 1.5), ("alpha", 0.5), ("alpha", -0.1),
    ("beta", -1.0), ("lambda_wm", -0.1), ("lambda_vlm", -1), ("lambda_pi", -2),
    ("rho_max", -1), ("c_u_max", -1), ("c_puct", -1), ("phi", 1.5), ("phi", "sometimes"),
    ("batch_size", 0), ("virtual_loss", -1), ("feasibility", "maybe"),
    ("rollout_policy", "greedy"), ("gamma", float("nan")), ("transpositions", 1),
])
def test_bad_values_raise_config_error(field, value):
    with pytest.raises(ConfigError) as e:
        PlannerConfig(**{field: value})
    assert field in str(e.value) or str(value) in str(e.value)


def test_budget_zero_message_is_clear():
    with pytest.raises(ConfigError, match="num_simulations must be >= 1"):
        PlannerConfig(num_simulations=0)


def test_dict_round_trip_and_unknown_field():
    cfg = preset("full", horizon=3)
    assert PlannerConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(UnknownNameError):
        PlannerConfig.from_dict({"horizn": 3})
    with pytest.raises(UnknownNameError):
        cfg.replace(horizn=3)


def test_frozen():
    with pytest.raises(Exception):
        PlannerConfig().horizon = 3


def test_profiles_lay_their_settings_over_every_preset():
    from uamcts.planner.config import DEFAULT_SIMULATIONS, PROFILES

    assert set(PROFILES) == {"paper", "agent"}
    for name in PRESETS:
        assert preset(name, "paper") == PRESETS[name]  # the paper profile adds nothing
        agent = preset(name, "agent")
        for k, v in PROFILES["agent"].items():
            assert getattr(agent, k) == v, (name, k)
        # what the profile does not name is the preset's
        assert agent.lambda_pi == PRESETS[name].lambda_pi and agent.phi == PRESETS[name].phi
    # overrides win over the profile
    assert preset("full", "agent", horizon=7).horizon == 7
    assert PlannerConfig().num_simulations == DEFAULT_SIMULATIONS == PRESETS["full"].num_simulations


def test_unknown_profile_lists_valid_names():
    with pytest.raises(UnknownNameError, match="planner profile 'fast'; valid: paper, agent"):
        preset("full", "fast")
