"""How well a grounder reads instructions: accuracy on tasks whose true goal is known, refusal of
what must be refused, confidence against correctness, latency.

Three kinds of text, each with its truth:

* **tasks**: T1-T5 and a suite's tasks (``uamcts.domain.suites``), each instruction and each of
  its rewordings (``domain/suites/table1_rewordings.json`` for T1-T5) against the task's goal.
  A reading is *correct* when the goal is understood (confidence at the threshold) and equals
  the true goal as a set of literals;
* **refused**: texts that name nothing in the kitchen, ask what it cannot do, contradict
  themselves or are too long (``domain/suites/refused_instructions.json``); a reading is correct
  when it is not understood;
* **more sets** (:data:`EXTRA_SETS`), each written blind by someone who saw neither the
  grounders nor the other sets' texts: ``heldout_*``, ``test_*``, ``dev3_*`` and ``test3_*`` to
  ``test15_*`` (``domain/suites/``; their README says in which voices, docs/language.md which
  were development data when each figure was measured). Each was a blind test when first read;
  ``test14_*`` and ``test15_*`` are the ones no grounder has been revised or trained on.

``sets`` picks the rewording and refusal sets read (:data:`SET_NAMES`; ``dev`` is the first
three kinds' own files); the canonical instructions are always read.

Each text is grounded on its task's first observation (seed 0), as the agent grounds it.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from uamcts.errors import ConfigError
from uamcts.domain.suites import SUITES_DIR

TABLE1_REWORDINGS = SUITES_DIR / "table1_rewordings.json"
REFUSED = SUITES_DIR / "refused_instructions.json"
#: (label, rewordings file, refused file) of the sets written blind, besides the suites' own, in
#: the order they were written
EXTRA_SETS = tuple((name, SUITES_DIR / f"{name}_rewordings.json", SUITES_DIR / f"{name}_refused.json")
                   for name in ("heldout", "test", "dev3", "test3", "test4", "test5", "test6",
                                "test7", "test8", "test9", "test10", "test11", "test12", "test13", "test14", "test15",
                                "test16", "test17", "test18", "test19"))
#: the sets ``evaluate_grounder(sets=...)`` can pick
SET_NAMES = ("dev",) + tuple(name for name, _r, _p in EXTRA_SETS)


def check_sets(sets: Sequence[str]) -> None:
    """A ConfigError naming the first of ``sets`` that is not in :data:`SET_NAMES`."""
    unknown = [x for x in sets if x not in SET_NAMES]
    if unknown:
        raise ConfigError(f"unknown text set {unknown[0]!r}; valid: {', '.join(SET_NAMES)}")


def set_of(row: dict[str, Any]) -> str:
    """The set a text row belongs to: ``dev`` for T1-T5's and the suites' own rewordings and the
    first refused corpus, else the extra set's label (``test3``, ...)."""
    label = row["set"].split("-")[0]
    return label if label in SET_NAMES else "dev"


def task_texts(suites: Sequence[str] = ("unseen",)) -> list[dict[str, Any]]:
    """Every (task, text, kind) to read: canonical and reworded, T1-T5 and the suites."""
    from uamcts.domain.suites import load_suite
    from uamcts.domain.tasks import TASKS

    extra = json.loads(TABLE1_REWORDINGS.read_text()) if TABLE1_REWORDINGS.is_file() else {}
    rows = []
    for t in TASKS:
        rows.append({"set": "table1", "task": t, "text": t.instruction, "kind": "canonical"})
        for r in extra.get(t.id, []):
            rows.append({"set": "table1", "task": t, "text": r, "kind": "reworded"})
    for name in suites:
        for st in load_suite(name):
            rows.append({"set": name, "task": st.task, "text": st.task.instruction,
                         "kind": "canonical"})
            for r in st.rewordings:
                rows.append({"set": name, "task": st.task, "text": r, "kind": "reworded"})
    from uamcts.domain.tasks import get_task

    for name, path, _refused in EXTRA_SETS:
        if not path.is_file():
            continue
        for tid, texts in json.loads(path.read_text()).items():
            if "/" in tid and tid.split("/")[0] not in suites:
                continue
            task = get_task(tid)
            label = f"{name}-" + ("table1" if "/" not in tid else tid.split("/")[0])
            for r in texts:
                rows.append({"set": label, "task": task, "text": r, "kind": "reworded"})
    return rows


def refused_texts() -> list[dict[str, Any]]:
    out = []
    for label, path in [("dev", REFUSED)] + [(n, p) for n, _r, p in EXTRA_SETS]:
        if not path.is_file():
            continue
        for e in json.loads(path.read_text()):
            if isinstance(e, str):  # a bare text: no reason given
                e = {"text": e}
            text = e["text"] * int(e.get("repeat", 1))
            out.append({"text": text, "why": e.get("why", ""), "set": label})
    return out


def sample_texts(rows: list[dict[str, Any]], per_set: int, seed: int = 0) -> list[dict[str, Any]]:
    """A seeded sample of ``per_set`` rewordings (or refused texts) of every set; canonical
    instructions are all kept. For grounders too slow to read every text (a language model on
    two cores takes seconds a text); the same seed gives the same texts to every grounder."""
    rng = np.random.default_rng(seed)
    keep, by_set = [], {}
    for i, r in enumerate(rows):
        if r.get("kind") == "canonical":
            keep.append(i)
        else:
            by_set.setdefault(r["set"], []).append(i)
    for name in sorted(by_set):
        idx = by_set[name]
        if len(idx) > per_set:
            idx = sorted(rng.choice(idx, size=per_set, replace=False).tolist())
        keep += idx
    return [rows[i] for i in sorted(keep)]


def evaluate_grounder(grounder, suites: Sequence[str] = ("unseen",), layout: str = "galley",
                      progress=None, sample: int | None = None, seed: int = 0,
                      sets: Sequence[str] | None = None) -> dict[str, Any]:
    """Accuracy by set and kind, refusals by reason, confidence bins, latency (see the module).
    ``sample``: read a seeded sample of that many texts per set (:func:`sample_texts`);
    ``sets``: only these rewording and refusal sets (:data:`SET_NAMES`), canonical texts all."""
    from uamcts.domain.goals import format_goal, same_goal
    from uamcts.domain.initial import sample_initial

    threshold = grounder.threshold
    rows = task_texts(suites)
    refused = refused_texts()
    if sets is not None:
        check_sets(sets)
        rows = [r for r in rows if r["kind"] == "canonical" or set_of(r) in sets]
        refused = [r for r in refused if set_of(r) in sets]
    if sample is not None:
        rows, refused = sample_texts(rows, sample, seed), sample_texts(refused, sample, seed)
    total = len(rows) + len(refused)
    done = 0
    results = []
    facts_of: dict[str, np.ndarray] = {}
    for r in rows:
        task = r["task"]
        if task.id not in facts_of:
            facts_of[task.id] = sample_initial(task, layout, np.random.default_rng(0)).facts()
        t0 = time.perf_counter()
        g = grounder.ground(r["text"], facts_of[task.id])
        dt = time.perf_counter() - t0
        ok = g.understood(threshold) and same_goal(g.goal, task.goal)
        results.append({"set": r["set"], "task": task.id, "kind": r["kind"], "text": r["text"],
                        "correct": bool(ok), "understood": g.understood(threshold),
                        "confidence": float(g.confidence),
                        "read": None if g.goal is None else format_goal(g.goal),
                        "true": format_goal(task.goal), "reason": g.reason, "seconds": dt})
        done += 1
        if progress:
            progress(done, total)
    refusals = []
    for r in refused:
        t0 = time.perf_counter()
        try:
            g = grounder.ground(r["text"])
        except ConfigError:  # empty text: refused before any grounder reads it
            g = None
        dt = time.perf_counter() - t0
        refusals.append({"text": r["text"][:200], "why": r["why"], "set": r["set"],
                         "refused": g is None or not g.understood(threshold),
                         "confidence": 0.0 if g is None else float(g.confidence),
                         "read": None if g is None or g.goal is None else format_goal(g.goal),
                         "seconds": dt})
        done += 1
        if progress:
            progress(done, total)
    return summarise(grounder, results, refusals, sample)


def _rate(xs: list[bool]) -> float | None:
    return float(np.mean(xs)) if xs else None


def summarise(grounder, results: list[dict], refusals: list[dict], sample: int | None = None) -> dict[str, Any]:
    by: dict[str, dict[str, Any]] = {}
    for key in sorted({(r["set"], r["kind"]) for r in results}):
        sel = [r["correct"] for r in results if (r["set"], r["kind"]) == key]
        by[f"{key[0]}/{key[1]}"] = {"n": len(sel), "accuracy": _rate(sel)}
    reworded = [r["correct"] for r in results if r["kind"] == "reworded"]
    canonical = [r["correct"] for r in results if r["kind"] == "canonical"]
    why: dict[str, dict[str, Any]] = {}
    for w in sorted({r["why"] for r in refusals}):
        sel = [r["refused"] for r in refusals if r["why"] == w]
        why[w] = {"n": len(sel), "refused": _rate(sel)}
    by_refusal_set = {}
    for st in sorted({r["set"] for r in refusals}):
        sel = [r["refused"] for r in refusals if r["set"] == st]
        by_refusal_set[st] = {"n": len(sel), "refused": _rate(sel)}
    bins = []
    for lo, hi in ((0.0, 0.5), (0.5, 0.8), (0.8, 0.95), (0.95, 1.01)):
        sel = [r for r in results if lo <= r["confidence"] < hi]
        bins.append({"confidence": f"[{lo:.2f}, {min(hi, 1.0):.2f}{')' if hi < 1.01 else ']'}",
                     "n": len(sel), "correct": _rate([r["correct"] and r["read"] == r["read"]
                                                      and r["read"] is not None
                                                      and r["correct"] for r in sel])})
    times = [r["seconds"] for r in results + refusals]
    return {
        "grounder": grounder.name,
        "sample": sample,
        "info": grounder.info(),
        "threshold": grounder.threshold,
        "accuracy": {"canonical": _rate(canonical), "reworded": _rate(reworded),
                     "all": _rate(canonical + reworded), "n": len(canonical) + len(reworded),
                     "by_set": by},
        "refusals": {"n": len(refusals), "refused": _rate([r["refused"] for r in refusals]),
                     "by_reason": why, "by_set": by_refusal_set},
        "confidence_bins": bins,
        "latency_s": {"median": float(np.median(times)) if times else None,
                      "p95": float(np.percentile(times, 95)) if times else None},
        "usage": grounder.usage(),
        "errors": [r for r in results if not r["correct"]],
        "accepted_refusals": [r for r in refusals if not r["refused"]],
    }


def render_markdown(reports: Sequence[dict[str, Any]]) -> str:
    sets = sorted({k for rep in reports for k in rep["accuracy"]["by_set"]})
    refusal_sets = [n for n in ["dev"] + [name for name, _r, _f in EXTRA_SETS]
                    if any(n in rep["refusals"]["by_set"] for rep in reports)]
    head = ("| grounder | " + " | ".join(sets) + " | all rewordings | refused ("
            + " / ".join(refusal_sets) + ") | median s |")
    lines = [head, "|" + "---|" * (len(sets) + 4)]
    for rep in reports:
        cells = []
        for s in sets:
            d = rep["accuracy"]["by_set"].get(s)
            cells.append("-" if not d or d["accuracy"] is None else
                         f"{100 * d['accuracy']:.0f}% ({d['n']})")
        rw = rep["accuracy"]["reworded"]
        rw_text = "-" if rw is None else f"{100 * rw:.1f}%"
        parts = []
        for st in refusal_sets:
            d = rep["refusals"]["by_set"].get(st)
            if d and d["refused"] is not None:
                parts.append(f"{100 * d['refused']:.0f}% of {d['n']}")
        rf_text = " / ".join(parts) or "-"
        lines.append(f"| {rep['grounder']} | " + " | ".join(cells)
                     + f" | {rw_text} | {rf_text} | {rep['latency_s']['median']:.3f} |")
    return "\n".join(lines) + "\n"


__all__ = ["evaluate_grounder", "refused_texts", "render_markdown", "sample_texts", "summarise", "task_texts"]
