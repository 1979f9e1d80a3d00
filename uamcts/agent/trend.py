"""Several sweeps that differ in one setting, side by side: success, efficiency and violations
per method at each value of the setting, and the paired test of the paper's ordering pairs.

The question it answers: *where* does a component of the method matter? With the learned prior
at its default strength `full` and `wm+llm` both solve every task, so the VLM's shaping shows
only in the simulations spent; mixing the prior with the uniform distribution
(``--prior-options '{"mix": m}'``) and sweeping ``m`` shows where the shaping starts to decide
success. Each sweep directory is one value; the value is read from the directory's
``config.json`` (:func:`setting_value`), so the sweeps need no naming convention.

Pure functions over result rows; ``uamcts trend`` is the command around them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from uamcts.agent.config import methods_in_order
from uamcts.agent.metrics import ordering_pairs, summarise
from uamcts.agent.report import count_or_dash, rate_or_dash

DEFAULT = "default"  # the value shown where a sweep left the setting at the agent's default


#: settings holding free-form options: any option name may follow (``prior_options.mix``)
_OPTIONS = ("prior_options", "scorer_options")
#: settings holding planner fields: a PlannerConfig field follows (``planner_resolved.horizon``)
_PLANNER = ("planner", "planner_resolved")


def setting_keys() -> list[str]:
    """The keys ``--by`` accepts: the agent config's settings (as config.json writes them),
    with ``<option>`` and ``<field>`` standing for any backend option and planner field."""
    import dataclasses

    from uamcts.agent.config import AgentConfig

    plain = [f.name for f in dataclasses.fields(AgentConfig)
             if f.name not in _OPTIONS + _PLANNER] + ["motion_revision"]
    return plain + [f"{k}.<option>" for k in _OPTIONS] + [f"{k}.<field>" for k in _PLANNER]


def check_setting_key(key: str) -> None:
    """An UnknownNameError (listing :func:`setting_keys`) unless ``key`` names a setting."""
    import dataclasses

    from uamcts.errors import UnknownNameError
    from uamcts.planner.config import PlannerConfig

    head, _, rest = key.partition(".")
    if head in _OPTIONS:
        ok = bool(rest)
    elif head in _PLANNER:
        ok = rest in {f.name for f in dataclasses.fields(PlannerConfig)}
    else:
        ok = not rest and head in setting_keys()
    if not ok:
        raise UnknownNameError("setting", key, setting_keys())


def setting_value(config: dict[str, Any], key: str) -> Any:
    """The value of ``key`` (dotted: ``prior_options.mix``, ``num_simulations``) in a sweep's
    ``config.json``: read from each method's agent config; :data:`DEFAULT` where none sets it.
    A key that names no setting is an UnknownNameError (:func:`check_setting_key`); a setting
    that differs between the methods of one sweep is a ValueError (the sweep is then no single
    point of the trend)."""
    check_setting_key(key)
    agents = config.get("agent") or {}
    values = set()
    for agent in agents.values():
        v: Any = agent
        for part in key.split("."):
            v = v.get(part) if isinstance(v, dict) else None
            if v is None:
                break
        values.add(DEFAULT if v is None else _hashable(v))
    if len(values) > 1:
        raise ValueError(f"{key} differs between the methods of one sweep: {sorted(map(str, values))}")
    return values.pop() if values else DEFAULT


def _hashable(v: Any) -> Any:
    if isinstance(v, list):
        return tuple(_hashable(x) for x in v)
    if isinstance(v, dict):  # a nested option: compared as its JSON text
        import json

        return json.dumps(v, sort_keys=True)
    return v


def _sort_key(value: Any) -> tuple:
    # the default first, then numbers in order, then the rest by their text
    if value == DEFAULT:
        return (0, 0.0, "")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (1, float(value), "")
    return (2, 0.0, str(value))


def trend(points: Sequence[tuple[Any, Sequence[dict[str, Any]]]],
          methods: Sequence[str] | None = None) -> dict[str, Any]:
    """``points``: (value, rows of the sweep at that value). Returns ``values`` (sorted: the
    default first, then numbers), ``methods``, and ``points``: per value, per method the
    summary (:func:`uamcts.agent.metrics.summarise`: success rate with its Wilson interval,
    simulations per success and per episode, violations per primitive) and ``paired``, the
    exact McNemar test of each ordering pair both of whose methods the sweep ran (the same task
    and seed)."""
    methods = list(methods) if methods else methods_in_order(r["method"] for _, rows in points for r in rows)
    ordered = sorted(points, key=lambda p: _sort_key(p[0]))
    values = [v for v, _ in ordered]
    if len(set(map(str, values))) != len(values):
        raise ValueError(f"two sweeps have the same value: {[str(v) for v in values]}")
    out_points = []
    for value, rows in ordered:
        per_method = {}
        for m in methods:
            mine = [r for r in rows if r["method"] == m]
            if not mine:
                continue
            per_method[m] = summarise(mine)
        paired = ordering_pairs(rows, list(per_method))
        worlds = sorted({str(r.get("world")) for r in rows})
        out_points.append({"value": value, "worlds": worlds, "methods": per_method, "paired": paired})
    return {"values": values, "methods": methods, "points": out_points}


def _p(p: float) -> str:
    return f"{p:.2g}" if p < 0.01 else f"{p:.2f}"


def render_trend_md(result: dict[str, Any], key: str, sources: Sequence[str] = ()) -> str:
    """A table per value: each method's success [95% interval] / simulations per success /
    violations, and the paired tests."""
    methods = [m for m in result["methods"] if any(m in p["methods"] for p in result["points"])]
    lines = [f"# Success against `{key}`", ""]
    if sources:
        lines += ["Sweeps: " + ", ".join(f"`{s}`" for s in sources), ""]
    worlds = sorted({w for p in result["points"] for w in p["worlds"]})
    lines += [f"World: {', '.join(worlds)}." if len(worlds) == 1 else
              f"Worlds: {', '.join(worlds)} (each value's in brackets).", ""]
    lines += ["Each cell: success rate [95% Wilson interval] / simulations per successful episode / "
              "violations per executed primitive, pooled over the sweep's tasks and seeds.", "",
              f"| {key} | " + " | ".join(methods) + " | paired (only A / only B, exact McNemar p) |",
              "|---|" + "---|" * (len(methods) + 1)]
    mixed = len({tuple(p["worlds"]) for p in result["points"]}) > 1
    for point in result["points"]:
        # sweeps of different worlds (physics, symbolic) are no single trend: each says its own
        label = f"{point['value']} ({', '.join(point['worlds'])})" if mixed else str(point["value"])
        cells = []
        for m in methods:
            s = point["methods"].get(m)
            if s is None:
                cells.append("")
                continue
            lo, hi = s["success_ci95"]
            cells.append(f"{rate_or_dash(s['success_rate'])} [{100 * lo:.0f}-{100 * hi:.0f}] / "
                         f"{count_or_dash(s['simulations_per_success'])} / {100 * s['violation_rate']:.1f}%")
        paired = "; ".join(f"{name}: {p['only_a']} / {p['only_b']} (p = {_p(p['p'])})"
                           for name, p in point["paired"].items())
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {paired} |")
    return "\n".join(lines) + "\n"


def plot_trend(result: dict[str, Any], key: str, path: str | Path) -> Path:
    """Success rate (with its 95% Wilson interval) per method against the setting's value, and
    simulations per success below; values shown evenly spaced, in order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    labels = [str(v) for v in result["values"]]
    x = list(range(len(labels)))
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 6.0), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 2]})
    n = max(1, len(result["methods"]))
    for i, m in enumerate(result["methods"]):
        xs, ys, lo, hi, eff = [], [], [], [], []
        for xi, point in zip(x, result["points"]):
            s = point["methods"].get(m)
            if s is None:
                continue
            dx = (i - (n - 1) / 2) * 0.06  # a little apart, so the intervals do not hide each other
            xs.append(xi + dx)
            ys.append(100 * s["success_rate"])
            low, high = s["success_ci95"]
            lo.append(100 * (s["success_rate"] - low))
            hi.append(100 * (high - s["success_rate"]))
            eff.append(s["simulations_per_success"])
        if not xs:
            continue
        line = top.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=m)
        colour = line[0].get_color()
        good = [(a, e) for a, e in zip(xs, eff) if e is not None and e == e]
        if good:
            bottom.plot([a for a, _ in good], [e for _, e in good], marker="o", color=colour)
    top.set_ylabel("success rate (%)")
    top.set_ylim(-3, 103)
    top.grid(alpha=0.3)
    top.legend(loc="lower left", fontsize=8)
    bottom.set_ylabel("simulations per success")
    bottom.set_xlabel(key)
    bottom.grid(alpha=0.3)
    bottom.set_xticks(x, labels)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = ["DEFAULT", "check_setting_key", "plot_trend", "setting_keys", "render_trend_md", "setting_value", "trend"]
