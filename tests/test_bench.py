"""`uamcts bench`: shape of the output, section handling and exit codes. No timing assertions:
speed is reported by the benchmark, never asserted by tests."""

from __future__ import annotations

import json
import math

import pytest

from uamcts import benchmarks
from uamcts.benchmarks import SECTIONS, Section, format_table, resolve_sections, run_benchmarks
from uamcts.cli import main
from uamcts.errors import UnknownNameError

KITCHEN_FIGURES = {
    "kitchen_cold_build_s", "kitchen_import_s", "kitchen_warm_build_s", "kitchen_reset_s",
    "mj_step_us", "mj_step_us_no_contact", "kitchen_step_us", "state_read_us",
    "render_ms", "render_ms_shadows",
}


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


@pytest.mark.slow
def test_bench_kitchen_quick_json(tmp_path, capsys):
    out = tmp_path / "sub" / "bench.json"
    assert main(["bench", "--quick", "--only", "kitchen", "--json", "--out", str(out)]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == obj
    meta = obj.pop("meta")
    missing = KITCHEN_FIGURES - set(obj)
    assert not missing, (missing, obj.get("render_error"))
    for key in KITCHEN_FIGURES:
        assert _positive(obj[key]), (key, obj[key])
    assert isinstance(obj["mj_step_ncon"], int) and obj["mj_step_ncon"] > 0
    # flat: no nested objects outside meta (section configs live in meta["config"])
    assert all(not isinstance(v, (dict, list)) for v in obj.values())
    assert meta["sections"] == {"kitchen": "ran"}
    assert meta["config"]["kitchen"]["kitchen_bench_config"]["quick"] is True
    assert meta["quick"] is True and meta["requested"] == ["kitchen"]
    for key in ("machine", "python", "mujoco", "torch", "MUJOCO_GL", "timestamp"):
        assert key in meta
    assert meta["machine"]["cores"] >= 1 and isinstance(meta["machine"]["cpu"], str)


def test_unknown_section_exits_2_listing_valid(capsys):
    assert main(["bench", "--only", "kitchen,warp_drive"]) == 2
    err = capsys.readouterr().err
    assert "warp_drive" in err and "planner, kitchen, skills, world_model" in err


def test_out_must_be_json(tmp_path, capsys):
    assert main(["bench", "--only", "kitchen", "--out", str(tmp_path / "x.txt")]) == 2
    assert ".json" in capsys.readouterr().err


def test_resolve_sections():
    assert resolve_sections(None) == list(SECTIONS)
    assert resolve_sections(["kitchen,planner"]) == ["planner", "kitchen"]  # registry order
    assert resolve_sections(["kitchen", " kitchen "]) == ["kitchen"]
    with pytest.raises(UnknownNameError) as e:
        resolve_sections(["gpu"])
    assert "planner" in str(e.value)


@pytest.fixture
def fake_sections(monkeypatch, tmp_path):
    """A registry of stand-in sections: one fine, one missing, one that raises."""
    pkg = tmp_path / "fakebench"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "good.py").write_text(
        "def measure(quick=False):\n"
        "    return {'good_per_s': 10.0 if quick else 100.0, 'good_n': 3, 'good_cfg': {'q': quick}}\n")
    (pkg / "bad.py").write_text("def measure(quick=False):\n    raise RuntimeError('boom')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    fake = {s.name: s for s in (
        Section("good", "fakebench.good", "works"),
        Section("missing", "fakebench.not_written_yet", "absent"),
        Section("nopkg", "no_such_package_xyz.benchmark", "absent parent"),
        Section("bad", "fakebench.bad", "raises"),
    )}
    monkeypatch.setattr(benchmarks, "SECTIONS", fake)
    return fake


def test_missing_sections_skipped_and_errors_isolated(fake_sections):
    r = run_benchmarks(quick=True)
    assert r.figures == {"good_per_s": 10.0, "good_n": 3}
    s = r.meta["sections"]
    assert s["good"] == "ran"
    assert s["missing"].startswith("skipped:") and s["nopkg"].startswith("skipped:")
    assert s["bad"] == "error: RuntimeError: boom"
    assert not r.ok and set(r.errors) == {"bad"}
    assert r.meta["config"]["good"] == {"good_cfg": {"q": True}}
    table = format_table(r)
    assert "good_per_s" in table and "boom" in table and "skipped" in table


def test_cli_exit_1_on_section_error(fake_sections, capsys):
    assert main(["bench", "--json", "--quiet", "--only", "good"]) == 0
    assert json.loads(capsys.readouterr().out)["good_per_s"] == 100.0
    assert main(["bench", "--json", "--quiet", "--only", "good,bad"]) == 1
    cap = capsys.readouterr()
    assert json.loads(cap.out)["meta"]["sections"]["bad"].startswith("error")
    assert "boom" in cap.err


def test_real_registry_names_modules():
    # the registry points at each package's benchmark module; planner's exists already
    assert SECTIONS["planner"].module == "uamcts.planner.benchmark"
    assert SECTIONS["kitchen"].module == "uamcts.sim.benchmark"
    assert benchmarks._module_exists("uamcts.planner.benchmark")
    assert benchmarks._module_exists("uamcts.sim.benchmark")


@pytest.mark.slow
def test_the_skills_section_times_the_executor_the_episode_runs():
    """The overhead ratio divides the primitives' wall time by the physics time of the executor
    that ran them: a bench that timed another executor read 0 s of physics (a ratio of nan)."""
    from uamcts.skills.benchmark import expert_episode

    out = expert_episode(max_steps=2)
    assert out["expert_mj_step_wall_s"] > 0
    assert math.isfinite(out["executor_overhead_ratio"]) and out["executor_overhead_ratio"] > 1.0
