"""The sweep report: table.md in Table I's layout, table.csv, and the three plots."""

from __future__ import annotations

import csv
import io

import pytest

from uamcts.agent.metrics import table
from uamcts.agent.report import plot_metrics, render_table_csv, render_table_md, write_report

TASKS = ["T1", "T2"]
METHODS = ["wm", "full"]


def _row(task, method, success, steps=10, simulations=100, fv=0, seed=0):
    return {"task": task, "method": method, "seed": seed, "success": success, "steps": steps,
            "simulations": simulations, "feasibility_violations": fv, "wall_time_s": 1.5}


@pytest.fixture
def rows():
    return [_row("T1", "full", True, 10, 120, 1, 0), _row("T1", "full", False, 10, 900, 0, 1),
            _row("T2", "full", True, 20, 300, 0, 0), _row("T2", "full", True, 20, 500, 1, 1),
            _row("T1", "wm", False, 30, 640, 3, 0)]  # wm has no T2 episodes


def test_markdown_table(rows):
    md = render_table_md(rows, TASKS, METHODS, header="# My sweep")
    lines = md.splitlines()
    assert lines[0] == "# My sweep"
    assert "| method | T1 | T2 | average |" in lines
    full = next(line for line in lines if line.startswith("| full |"))
    cells = [c.strip() for c in full.strip("|").split("|")][1:]
    lo, hi = [round(100 * x) for x in table(rows, TASKS, METHODS)["full"]["T1"]["success_ci95"]]
    assert cells[0] == f"50% [{lo}-{hi}] / 120 / 5%"
    assert cells[1].startswith("100% [") and cells[1].endswith("/ 400 / 2%")
    assert cells[2] == "75% / 260 / 3%"  # the average: no interval, mean rates, pooled violations
    wm = next(line for line in lines if line.startswith("| wm |"))
    wm_cells = [c.strip() for c in wm.strip("|").split("|")][1:]
    assert wm_cells[0].startswith("0% [0-") and wm_cells[0].endswith("/ n/a / 10%")
    assert wm_cells[1] == "-"  # no episodes: no numbers
    assert "Episodes per method: wm 1, full 4." in md
    # wm never succeeds: its efficiency is n/a, what it spent per episode is still shown
    assert "Simulations per episode, every episode counted: wm 640, full 455." in md


def test_markdown_table_states_the_papers_ordering_pair_by_pair():
    rows = [_row(t, m, ok, seed=s) for t in TASKS for s in range(5)
            for m, ok in (("wm", False), ("wm+llm", s < 2), ("full", True))]
    md = render_table_md(rows, TASKS, ["wm", "wm+llm", "full"])
    line = next(x for x in md.splitlines() if x.startswith("Paired success"))
    assert line == ("Paired success (the same task and seed): full vs wm+llm: 10 pairs, only full "
                    "solved 6, only wm+llm 0 (exact McNemar p = 0.031); wm+llm vs wm: 10 pairs, "
                    "only wm+llm solved 4, only wm 0 (exact McNemar p = 0.12).")
    # a sweep of methods the ordering does not compare has no such line
    assert "Paired success" not in render_table_md(rows, TASKS, ["wm", "full"])


def test_markdown_table_without_header(rows):
    md = render_table_md(rows, TASKS, METHODS)
    assert md.startswith("Each cell: success rate [95% Wilson interval]")


def test_csv_table(rows):
    text = render_table_csv(rows, TASKS, METHODS)
    got = list(csv.DictReader(io.StringIO(text)))
    assert [(r["method"], r["task"]) for r in got] == [
        (m, c) for m in METHODS for c in TASKS + ["avg"]]
    by = {(r["method"], r["task"]): r for r in got}
    t = table(rows, TASKS, METHODS)
    for (m, c), r in by.items():
        s = t[m][c]
        assert int(r["episodes"]) == s["episodes"] and int(r["successes"]) == s["successes"]
        assert int(r["primitives"]) == s["primitives"]
    assert float(by["full", "T2"]["simulations_per_success"]) == 400.0
    assert float(by["full", "avg"]["success_rate"]) == 0.75
    assert by["wm", "T1"]["simulations_per_success"] == ""  # NaN is an empty cell
    assert float(by["wm", "T1"]["simulations_per_episode"]) == 640.0
    assert float(by["full", "avg"]["simulations_per_episode"]) == 455.0
    assert by["wm", "T2"]["simulations_per_episode"] == ""
    assert by["wm", "T2"]["success_rate"] == "" and by["wm", "T2"]["episodes"] == "0"
    assert float(by["full", "T1"]["success_ci95_low"]) < 0.5 < float(by["full", "T1"]["success_ci95_high"])


def _is_png(path):
    from PIL import Image

    with Image.open(path) as im:
        im.verify()
        return im.format == "PNG" and im.size[0] > 100 and im.size[1] > 100


def test_plots(rows, tmp_path):
    paths = plot_metrics(rows, TASKS, METHODS, tmp_path)
    assert [p.name for p in paths] == ["success.png", "efficiency.png", "violations.png"]
    assert all(_is_png(p) for p in paths)


def test_plots_of_a_method_without_success(tmp_path):
    paths = plot_metrics([_row("T1", "wm", False)], ["T1"], ["wm"], tmp_path)
    assert all(_is_png(p) for p in paths)


def test_the_efficiency_plot_says_where_nothing_succeeded(rows, tmp_path, monkeypatch):
    """A cell with episodes and no success is labelled, not drawn as a zero; a cell without
    episodes (wm's T2) is neither; the efficiencies here span under 10x, so the axis is linear."""
    import matplotlib.axes

    labels, scales = [], []
    real_text, real_scale = matplotlib.axes.Axes.text, matplotlib.axes.Axes.set_yscale
    monkeypatch.setattr(matplotlib.axes.Axes, "text",
                        lambda self, x, y, s, *a, **k: labels.append((round(x, 2), s)) or real_text(self, x, y, s, *a, **k))
    monkeypatch.setattr(matplotlib.axes.Axes, "set_yscale",
                        lambda self, v, **k: scales.append(v) or real_scale(self, v, **k))
    plot_metrics(rows, TASKS, METHODS, tmp_path)
    # wm is the first of two methods: its bars sit left of each column's centre (T1 0, avg 2)
    assert labels == [(-0.2, "no success"), (1.8, "no success")]
    assert scales == []
    labels.clear()
    wide = rows + [_row("T2", "wm", True, simulations=5000)]
    plot_metrics(wide, TASKS, METHODS, tmp_path)
    assert scales == ["log"] and labels == [(-0.2, "no success")]  # 120 to 5000: a log axis


def test_write_report(rows, tmp_path):
    out = tmp_path / "sweep"
    paths = write_report(rows, TASKS, METHODS, out, header="# h")
    assert set(paths) == {"table.md", "table.csv", "success.png", "efficiency.png",
                          "violations.png"}
    for p in paths.values():
        assert p.parent == out and p.is_file() and p.stat().st_size > 0
    assert (out / "table.md").read_text() == render_table_md(rows, TASKS, METHODS, "# h")
    assert not list(out.glob("*.tmp*"))  # written atomically, nothing left behind



# -- backend fallbacks ------------------------------------------------------------------------
def _usage(prior_fallbacks=0, scorer_fallbacks=0, **reasons):
    return {"prior": {"calls": 40, "backend_calls": 10, "cache_hits": 30,
                      "fallbacks": prior_fallbacks, "fallback_reasons": reasons,
                      "breaker_open_s": 0.0},
            "scorer": {"calls": 40, "fallbacks": scorer_fallbacks, "fallback_reasons": {}}}


def test_a_cell_whose_episodes_fell_back_is_marked_with_a_footnote(rows):
    rows[0]["backend_usage"] = _usage(3, timeout=2, http_503=1)
    rows[1]["backend_usage"] = _usage(0)
    rows[2]["backend_usage"] = _usage(0, 2)  # the scorer, without reasons
    md = render_table_md(rows, TASKS, METHODS)
    full = next(line for line in md.splitlines() if line.startswith("| full |"))
    cells = [c.strip() for c in full.strip("|").split("|")][1:]
    assert all(c.endswith("†") for c in cells)  # T1, T2 and the average
    wm = next(line for line in md.splitlines() if line.startswith("| wm |"))
    assert "†" not in wm
    assert "- full, T1: 1 of 2 episodes fell back on a backend: prior timeout 2, http_503 1" in md
    assert "- full, T2: 1 of 2 episodes fell back on a backend: scorer unspecified 2" in md


def test_episodes_ended_by_a_backend_error_are_marked_too(rows):
    rows.append(_row("T2", "wm", False, 0, 0, 0, seed=5) | {"end_reason": "backend_error",
                                                           "error": "BackendError: gone"})
    md = render_table_md(rows, TASKS, METHODS)
    assert "- wm, T2: 1 of 1 episodes ended on a backend error" in md
    wm = next(line for line in md.splitlines() if line.startswith("| wm |"))
    assert [c.strip().endswith("†") for c in wm.strip("|").split("|")][1:] == [False, True, True]


def test_a_table_without_fallbacks_is_as_it_was(rows):
    """No dagger and no footnote: the tables of sweeps without backend_usage (every kept one)
    render exactly as before the marking existed."""
    for r in rows[:2]:
        r["backend_usage"] = _usage(0)
    assert render_table_md(rows, TASKS, METHODS) == render_table_md(
        [{k: v for k, v in r.items() if k != "backend_usage"} for r in rows], TASKS, METHODS)
    assert "†" not in render_table_md(rows, TASKS, METHODS)


def test_write_report_redacts_the_header(rows, tmp_path):
    header = "# T\n\nCommand: `uamcts eval --prior-options '{\"api_key\": \"sk-9\"}'`"
    write_report(rows, TASKS, METHODS, tmp_path, header)
    md = (tmp_path / "table.md").read_text()
    assert "sk-9" not in md and '"api_key": "***redacted***"' in md
