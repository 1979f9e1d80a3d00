"""The report of a sweep: ``table.md`` (Table I's layout), ``table.csv`` and PNG plots."""

from __future__ import annotations

import csv
import io
import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from uamcts.agent.metrics import fallback_table, ordering_pairs, table

#: Table I of the paper (AI2-THOR), averaged over its tasks: success rate, simulations per
#: successful episode, feasibility violations. Shown beside ours, never mixed with it.
PAPER_TABLE_I = {
    "wm": {"success_rate": None, "simulations_per_success": 2400, "violation_rate": None},
    "full": {"success_rate": 0.49, "simulations_per_success": 900, "violation_rate": 0.06},
}


def _pct(x: float) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.0f}%"


def _num(x: float) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.0f}"


def rate_or_dash(x: float) -> str:
    """A rate as a whole percent, "-" for NaN (compare's and trend's tables)."""
    return "-" if x != x else f"{100 * x:.0f}%"


def count_or_dash(x: float) -> str:
    """A count with thousands separators, "-" for NaN."""
    return "-" if x != x else f"{x:,.0f}"


def render_table_md(rows: Sequence[dict[str, Any]], tasks: Sequence[str], methods: Sequence[str],
                    header: str = "") -> str:
    t = table(rows, tasks, methods)
    fb = fallback_table(rows, tasks, methods)
    cols = list(tasks) + ["avg"]
    out = io.StringIO()
    if header:
        out.write(header.rstrip() + "\n\n")
    out.write("Each cell: success rate [95% Wilson interval] / simulations per successful episode "
              "/ feasibility violations per executed primitive.\n\n")
    out.write("| method | " + " | ".join(c if c != "avg" else "average" for c in cols) + " |\n")
    out.write("|---" * (len(cols) + 1) + "|\n")
    for m in methods:
        cells = []
        for c in cols:
            s = t[m][c]
            if not s["episodes"]:
                cells.append("-")
                continue
            lo, hi = s["success_ci95"]
            ci = f" [{100 * lo:.0f}-{100 * hi:.0f}]" if c != "avg" else ""
            f = fb[m] if c == "avg" else fb[m]["tasks"][c]
            mark = f" {DAGGER}" if f["fell_back"] or f["backend_errors"] else ""
            cells.append(f"{_pct(s['success_rate'])}{ci} / {_num(s['simulations_per_success'])}"
                         f" / {_pct(s['violation_rate'])}{mark}")
        out.write(f"| {m} | " + " | ".join(cells) + " |\n")
    notes = fallback_notes(fb, tasks, methods)
    if notes:
        out.write(f"\n{DAGGER} Not on the models alone: where a backend failed it answered with its "
                  "fallback (a uniform prior, a neutral score), or the episode ended on a backend "
                  "error (a failure here):\n\n" + "".join(f"- {n}\n" for n in notes))
    out.write("\nEpisodes per method: " + ", ".join(
        f"{m} {sum(t[m][c]['episodes'] for c in tasks)}" for m in methods) + ".\n")
    spent = [m for m in methods if t[m]["avg"]["episodes"]]
    if spent:
        # planning efficiency counts successful episodes only, so a method that never succeeds
        # has none; what its search cost per episode is still worth reading beside the others'
        out.write("Simulations per episode, every episode counted: " + ", ".join(
            f"{m} {_num(t[m]['avg']['simulations_per_episode'])}" for m in spent) + ".\n")
    # the paper's ordering, episode by episode: both methods of a pair met the same scene (task
    # and seed), so the pairs one solved and the other did not carry the comparison
    lines = [f"{name}: {ps['pairs']} pairs, only {name.split(' vs ')[0]} solved {ps['only_a']}, "
             f"only {name.split(' vs ')[1]} {ps['only_b']} (exact McNemar p = {ps['p']:.2g})"
             for name, ps in ordering_pairs(rows, methods).items() if ps["pairs"]]
    if lines:
        out.write("Paired success (the same task and seed): " + "; ".join(lines) + ".\n")
    return out.getvalue()


#: marks a cell of table.md some of whose episodes did not plan on their models alone
DAGGER = "†"


def fallback_notes(fb: dict[str, dict[str, Any]], tasks: Sequence[str],
                   methods: Sequence[str]) -> list[str]:
    """One line per marked cell of :func:`uamcts.agent.metrics.fallback_table`:
    ``"full, T2: 3 of 10 episodes fell back on a backend: prior timeout 5, http 2"``."""
    notes = []
    for m in methods:
        for t in tasks:
            f = fb[m]["tasks"][t]
            parts = []
            if f["fell_back"]:
                reasons = "; ".join(f"{kind} " + ", ".join(f"{r} {n}" for r, n in rs.items())
                                    for kind, rs in f["reasons"].items())
                parts.append(f"{f['fell_back']} of {f['episodes']} episodes fell back on a "
                             f"backend: {reasons}")
            if f["backend_errors"]:
                parts.append(f"{f['backend_errors']} of {f['episodes']} episodes ended on a "
                             "backend error")
            if parts:
                notes.append(f"{m}, {t}: " + "; ".join(parts))
    return notes


def render_table_csv(rows, tasks, methods) -> str:
    t = table(rows, tasks, methods)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["method", "task", "episodes", "successes", "success_rate", "success_ci95_low",
                "success_ci95_high", "simulations_per_success", "violation_rate", "primitives",
                "steps_mean", "wall_time_s_mean", "simulations_per_episode"])
    for m in methods:
        for c in list(tasks) + ["avg"]:
            s = t[m][c]
            w.writerow([m, c, s["episodes"], s["successes"], _f(s["success_rate"]),
                        _f(s["success_ci95"][0]), _f(s["success_ci95"][1]),
                        _f(s["simulations_per_success"]), _f(s["violation_rate"]), s["primitives"],
                        _f(s["steps_mean"]), _f(s["wall_time_s_mean"]),
                        _f(s["simulations_per_episode"])])
    return buf.getvalue()


def _f(x) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.4f}"


def plot_metrics(rows, tasks, methods, out_dir: Path) -> list[Path]:
    """success.png (with Wilson intervals), efficiency.png, violations.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    t = table(rows, tasks, methods)
    cols = list(tasks) + ["avg"]
    x = np.arange(len(cols))
    width = 0.8 / max(1, len(methods))
    paths = []
    specs = [("success.png", "success_rate", "task success rate", True),
             ("efficiency.png", "simulations_per_success", "simulations per successful episode",
              False),
             ("violations.png", "violation_rate", "feasibility violations per primitive", True)]
    for fname, key, label, frac in specs:
        fig, ax = plt.subplots(figsize=(1.4 * len(cols) + 2, 3.2))
        efficiency = key == "simulations_per_success"
        for i, m in enumerate(methods):
            at = x + (i - (len(methods) - 1) / 2) * width
            vals = [t[m][c][key] for c in cols]
            if efficiency:
                # a cell with episodes but no success has no efficiency: said in the bar's
                # place, not drawn as a zero that reads like a free search
                for xi, c in zip(at, cols):
                    if t[m][c]["episodes"] and not t[m][c]["successes"]:
                        ax.text(xi, 0.02, "no success", rotation=90, ha="center", va="bottom",
                                fontsize=6, color="0.35", transform=ax.get_xaxis_transform())
            missing = float("nan") if efficiency else 0.0  # no bar at all, on a log axis too
            vals = [missing if v is None or (isinstance(v, float) and math.isnan(v)) else v for v in vals]
            kw = {}
            if key == "success_rate":
                lo = [t[m][c]["success_ci95"][0] for c in cols]
                hi = [t[m][c]["success_ci95"][1] for c in cols]
                kw["yerr"] = [np.maximum(0, np.subtract(vals, lo)), np.maximum(0, np.subtract(hi, vals))]
                kw["capsize"] = 2
            ax.bar(at, vals, width, label=m, **kw)
        ax.set_xticks(x, [c if c != "avg" else "average" for c in cols])
        ax.set_ylabel(label)
        ax.set_xlim(-0.5, len(cols) - 0.5)
        if efficiency:
            positive = [v for v in (t[m][c][key] for m in methods for c in cols)
                        if isinstance(v, (int, float)) and math.isfinite(v) and v > 0]
            if not positive:
                ax.set_ylim(0, 1)  # nothing succeeded: an empty axis, not one centred on zero
            elif max(positive) > 10 * min(positive):
                # 50 against 2,000 simulations: on a linear axis the methods that matter are slivers
                ax.set_yscale("log")
                ax.set_ylabel(label + " (log)")
        if frac:
            ax.set_ylim(0, 1.05 if key == "success_rate" else None)
        # above the axes: inside, it covered the tallest bars (the average column's)
        ax.legend(fontsize=7, ncol=len(methods), loc="lower center", bbox_to_anchor=(0.5, 1.0),
                  frameon=False)
        fig.tight_layout()
        p = out_dir / fname
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def code_counts(rows) -> str:
    """The code versions a table's episodes ran on, with how many each (rows from before the code
    was recorded count as "unrecorded")."""
    counts = Counter(r.get("code", "unrecorded") for r in rows)
    return ", ".join(f"{label} ({n} episodes)" for label, n in counts.most_common()) or "-"


def backends_summary(rows) -> str:
    """Every backend the rows used, by role: "world_model: wm_mixed; prior: learned; ..."."""
    seen: dict[str, set[str]] = {}
    for r in rows:
        for k, v in (r.get("backends") or {}).items():
            seen.setdefault(k, set()).add(str(v))
    return "; ".join(f"{k}: {', '.join(sorted(v))}" for k, v in seen.items()) or "n/a"


def finite(x):
    """NaN (a cell without successes has no efficiency) becomes None: JSON has no NaN."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite(v) for v in x]
    return x


def print_summary(summary: dict, out_dir, paths: dict[str, Path], as_json: bool) -> None:
    """What eval and report print: the summary as strict JSON, or the table and the files."""
    import json

    if as_json:
        print(json.dumps(finite(summary), indent=2))
    else:
        print((Path(out_dir) / "table.md").read_text())
        print("wrote " + ", ".join(str(p) for p in paths.values()))


def write_report(rows, tasks, methods, out_dir, header: str = "") -> dict[str, Path]:
    """table.md (secrets redacted: its header holds the command line), table.csv, the plots."""
    from uamcts.agent.evaluation import write_atomic
    from uamcts.agent.redact import redact

    out_dir = Path(out_dir)
    paths = {"table.md": out_dir / "table.md", "table.csv": out_dir / "table.csv"}
    write_atomic(paths["table.md"], redact(render_table_md(rows, tasks, methods, header)))
    write_atomic(paths["table.csv"], render_table_csv(rows, tasks, methods))
    for p in plot_metrics(rows, tasks, methods, out_dir):
        paths[p.name] = p
    return paths


__all__ = ["DAGGER", "PAPER_TABLE_I", "backends_summary", "fallback_notes", "code_counts", "count_or_dash", "finite", "plot_metrics", "print_summary", "rate_or_dash",
           "render_table_csv", "render_table_md", "write_report"]
