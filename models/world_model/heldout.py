"""Evaluating a world-model checkpoint on episodes it never trained on.

Evaluation subsets (see :mod:`.collect`): ``unseen_seeds`` (training layouts, the exploration
policy, initial-condition seeds the training split never draws), ``unseen_layout`` (the held-out
layout) and ``t1_t5_expert`` (the optimal plans of T1-T5, whose (template, object, target)
triples the task family never produces, on every layout). They come from a collected dataset
(``uamcts collect --split eval``) or are generated on the fly from the checkpoint's source.

Metrics, per subset:

``one_step_exact_match``
    fraction of transitions whose whole predicted next fact vector equals the real one;
``h{H}_exact_match`` (H = 1..20, reported for 1, 5, 10, 20)
    open loop: from every step t of every episode the model is fed its own predicted states
    (facts and features) for H steps with the episode's real actions; the fraction of windows
    whose predicted facts at t + H equal the real ones (None when no episode is that long);
``per_fact_f1`` / ``macro_f1``
    one-step F1 of every fact that is true somewhere in the subset (real or predicted);
    ``flip_f1``: micro F1 of predicting which facts change;
``p_success_auroc``, ``p_success_ece``
    AUROC of p_success against the real outcomes and its expected calibration error (10 bins);
``u_wm_error_auroc``
    AUROC of u_WM for predicting the model's own one-step errors: a transition is an error when
    the predicted next facts differ from the real ones or p_success is on the wrong side of 0.5;
    ``u_wm_fact_error_auroc`` counts fact errors only;
``feature_mae``
    mean absolute error of the one-step next features (raw units).

``all_actions`` (what the planner asks): at every state along the optimal plans of T1-T5 (the
symbolic source, every layout, evaluation seeds), ALL actions, with the symbolic domain's answer
as the truth: ``p_success_auroc``, ``p_success_accuracy`` (at 0.5), ``p_success_ece``,
``feasible_exact_match`` (next facts of the feasible actions), ``infeasible_exact_match`` (an
infeasible action leaves the facts unchanged), ``u_wm_error_auroc`` and the worst actions.

The top-level keys of :func:`evaluate` are those of ``unseen_seeds`` (the model's quality is judged
on unseen seeds), except ``u_wm_error_auroc`` which pools every subset (errors are rare on any one
of them); each subset's own numbers are under ``subsets``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .dataset import Transitions

HORIZONS = (1, 5, 10, 20)
MAX_HORIZON = 20


def _auroc(score, label) -> float | None:
    label = np.asarray(label, dtype=bool)
    if label.all() or not label.any():
        return None
    from sklearn.metrics import roc_auc_score

    return float(roc_auc_score(label, np.asarray(score, dtype=np.float64)))


def _ece(p, y, bins: int = 10) -> float | None:
    if not len(p):
        return None
    p, y = np.asarray(p, float), np.asarray(y, float)
    idx = np.minimum((p * bins).astype(int), bins - 1)
    e = 0.0
    for b in range(bins):
        m = idx == b
        if m.any():
            e += m.mean() * abs(p[m].mean() - y[m].mean())
    return float(e)


def _f1(pred: np.ndarray, true: np.ndarray) -> float | None:
    tp = float(np.sum(pred & true))
    fp = float(np.sum(pred & ~true))
    fn = float(np.sum(~pred & true))
    if tp + fp + fn == 0:
        return None
    return 2 * tp / (2 * tp + fp + fn)


def eval_sets(source: str = "symbolic", transitions: int = 6000, seed: int = 0, data_dir=None) -> dict[str, Transitions]:
    """The evaluation subsets: from ``data_dir`` (an eval-split dataset) or generated now."""
    from .collect import EVAL_SUBSETS, PolicyConfig, generate, plan_jobs

    if data_dir is not None:
        from .dataset import load_dataset

        data, _ = load_dataset(Path(data_dir))
        sub = {e["id"]: e.get("subset", "unknown") for e in data.episodes}
        names = np.array([sub.get(int(i), "unknown") for i in data.episode])
        out = {}
        for name in EVAL_SUBSETS:
            idx = np.flatnonzero(names == name)
            if len(idx):
                out[name] = data.subset(idx)
        if not out:
            from uamcts.errors import DatasetError

            raise DatasetError(f"{data_dir} holds no evaluation episodes (collect it with --split eval)")
        return out
    jobs = plan_jobs(transitions * 3, split="eval", source=source, seed=seed,
                     shard_size=transitions, policy=PolicyConfig())
    return {j.subset: generate(j) for j in jobs}


def all_action_set(seeds: int = 4, seed: int = 0, layouts=None) -> Transitions:
    """Every action at every state along the optimal plans of T1-T5 (symbolic source).

    ``seeds`` evaluation seeds (>= 2**30, as the evaluation split draws them) per (task, layout);
    every row is a probe: the state's episode and its step along the plan; the state after the
    last action (the goal) is included.
    """
    from uamcts.domain.astar import search
    from uamcts.domain.tasks import TASKS
    from uamcts.domain.vocabulary import NUM_ACTIONS

    from .collect import HELDOUT_LAYOUT, TRAIN_LAYOUTS, TRAIN_SEED_LIMIT
    from .dataset import TransitionBuffer
    from .sources import SymbolicSource

    layouts = tuple(layouts) if layouts else TRAIN_LAYOUTS + (HELDOUT_LAYOUT,)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 51]))
    src = SymbolicSource()
    buf = TransitionBuffer()
    ep = 0
    for task in TASKS:
        for layout in layouts:
            for _ in range(seeds):
                env_seed = int(rng.integers(TRAIN_SEED_LIMIT, 2 * TRAIN_SEED_LIMIT))
                state = src.reset(task, layout, env_seed)
                plan = [a.index for a in search(state.facts, task.goal).plan]
                for k in range(len(plan) + 1):
                    for a in range(NUM_ACTIONS):
                        nxt, out = src.probe(a, state)
                        buf.add(state, a, nxt, out, ep, k, probe=True)
                    if k < len(plan):
                        state, out, _ = src.step(plan[k])
                        assert out.success, "an optimal plan failed in the symbolic domain"
                buf.episodes.append({"id": ep, "subset": "all_actions", "task": task.id, "layout": layout,
                                     "seed": env_seed, "steps": len(plan) + 1})
                ep += 1
    return buf.freeze()


def all_action_metrics(model, data: Transitions) -> dict:
    """What the planner needs: p_success and next facts of every action at the visited states."""
    from uamcts.domain.vocabulary import ACTIONS

    B = 4096
    preds = [model.predict(data.facts[s:s + B], data.features[s:s + B], data.actions[s:s + B], details=True)
             for s in range(0, len(data), B)]
    nf = np.concatenate([p.next_facts for p in preds])
    ps = np.concatenate([p.p_success for p in preds])
    u = np.concatenate([p.u_wm for p in preds])
    y = data.success
    fact_ok = (nf == data.next_facts).all(axis=1)
    succ_ok = (ps > 0.5) == y
    feas = y
    err = ~succ_ok | (feas & ~fact_ok)
    per_action = {}
    for a in np.unique(data.actions):
        m = data.actions == a
        per_action[ACTIONS[int(a)].name] = float(succ_ok[m].mean())
    worst = dict(sorted(per_action.items(), key=lambda kv: kv[1])[:8])
    return {
        "states": int(len(data) // max(len(np.unique(data.actions)), 1)),
        "queries": len(data),
        "episodes": int(len(np.unique(data.episode))),
        "feasible_rate": float(y.mean()) if len(data) else None,
        "p_success_auroc": _auroc(ps, y),
        "p_success_accuracy": float(succ_ok.mean()),
        "p_success_ece": _ece(ps, y),
        "false_success": int(((ps > 0.5) & ~y).sum()),
        "false_failure": int(((ps <= 0.5) & y).sum()),
        "feasible_exact_match": float(fact_ok[feas].mean()) if feas.any() else None,
        "infeasible_exact_match": float(fact_ok[~feas].mean()) if (~feas).any() else None,
        "u_wm_error_auroc": _auroc(u, err),
        "errors": int(err.sum()),
        "worst_actions_accuracy": {k: round(v, 4) for k, v in worst.items()},
    }


def rollout_match(model, data: Transitions, max_h: int = MAX_HORIZON) -> dict[int, tuple[int, int]]:
    """Open-loop exact matches: {h: (matches, windows)} for h = 1..max_h, from every start."""
    eps = data.episode_slices()
    starts, rows = [], []
    for rows_e in eps:
        n = len(rows_e)
        for t in range(n):
            starts.append(rows_e[t])
            rows.append(np.pad(rows_e[t:t + max_h], (0, max(0, max_h - (n - t))), constant_values=-1))
    if not starts:
        return {h: (0, 0) for h in range(1, max_h + 1)}
    starts = np.asarray(starts)
    rows = np.stack(rows)  # [Nw, max_h]: row of step t + k - 1, -1 past the end
    facts = data.facts[starts].copy()
    feats = data.features[starts].copy()
    out = {}
    for k in range(max_h):
        alive = rows[:, k] >= 0
        if not alive.any():
            out.update({h: (0, 0) for h in range(k + 1, max_h + 1)})
            break
        r = rows[alive, k]
        pred = model.predict(facts[alive], feats[alive], data.actions[r])
        match = (pred.next_facts == data.next_facts[r]).all(axis=1)
        out[k + 1] = (int(match.sum()), int(alive.sum()))
        facts[alive] = pred.next_facts
        feats[alive] = pred.next_features
    return out


def subset_metrics(model, data: Transitions, max_h: int = MAX_HORIZON) -> tuple[dict, dict]:
    """(metrics, raw one-step arrays for pooling and plots)."""
    from uamcts.domain.vocabulary import FACTS

    B = 4096
    preds = [model.predict(data.facts[s:s + B], data.features[s:s + B], data.actions[s:s + B], details=True)
             for s in range(0, len(data), B)]
    nf = np.concatenate([p.next_facts for p in preds])
    probs = np.concatenate([p.fact_probs for p in preds])
    ps = np.concatenate([p.p_success for p in preds])
    u = np.concatenate([p.u_wm for p in preds])
    nfeat = np.concatenate([p.next_features for p in preds])
    fact_ok = (nf == data.next_facts).all(axis=1)
    succ_ok = (ps > 0.5) == data.success
    err = ~fact_ok | ~succ_ok
    per_fact = {}
    for i, f in enumerate(FACTS):
        v = _f1(nf[:, i], data.next_facts[:, i])
        if v is not None:
            per_fact[f.key] = round(v, 4)
    flips_pred = nf != data.facts
    flips_true = data.next_facts != data.facts
    ol = rollout_match(model, data, max_h)
    m = {
        "transitions": len(data),
        "episodes": int(len(np.unique(data.episode))),
        "success_rate": float(data.success.mean()) if len(data) else None,
        "one_step_exact_match": float(fact_ok.mean()),
        "one_step_errors": int((~fact_ok).sum()),
        "macro_f1": float(np.mean(list(per_fact.values()))) if per_fact else None,
        "flip_f1": _f1(flips_pred, flips_true),
        "p_success_auroc": _auroc(ps, data.success),
        "p_success_accuracy": float(succ_ok.mean()),
        "p_success_ece": _ece(ps, data.success),
        "u_wm_error_auroc": _auroc(u, err),
        "u_wm_fact_error_auroc": _auroc(u, ~fact_ok),
        "u_wm_mean": float(u.mean()),
        "feature_mae": float(np.abs(nfeat - data.next_features).mean()),
        "open_loop": {h: (round(a / b, 5) if b else None) for h, (a, b) in ol.items()},
        "open_loop_windows": {h: b for h, (a, b) in ol.items()},
        "per_fact_f1": per_fact,
    }
    for h in HORIZONS:
        m[f"h{h}_exact_match"] = m["open_loop"].get(h)
    raw = {"p": ps, "y": data.success, "u": u, "err": err, "fact_err": ~fact_ok,
           "probs": probs, "next": data.next_facts}
    return m, raw


def evaluate(model, sets: dict[str, Transitions], *, plot: Path | None = None,
             all_actions: Transitions | None = None) -> dict:
    subsets, raws = {}, {}
    for name, data in sets.items():
        subsets[name], raws[name] = subset_metrics(model, data)
    pool = {k: np.concatenate([r[k] for r in raws.values()]) for k in ("p", "y", "u", "err", "fact_err")}
    pooled = {
        "u_wm_error_auroc": _auroc(pool["u"], pool["err"]),
        "u_wm_fact_error_auroc": _auroc(pool["u"], pool["fact_err"]),
        "p_success_auroc": _auroc(pool["p"], pool["y"]),
        "p_success_ece": _ece(pool["p"], pool["y"]),
        "errors": int(pool["err"].sum()),
        "transitions": int(len(pool["err"])),
    }
    head = subsets.get("unseen_seeds") or next(iter(subsets.values()))
    result = {
        "one_step_exact_match": head["one_step_exact_match"],
        "h5_exact_match": head.get("h5_exact_match"),
        "h10_exact_match": head.get("h10_exact_match"),
        "h20_exact_match": head.get("h20_exact_match"),
        "p_success_auroc": head["p_success_auroc"],
        "u_wm_error_auroc": pooled["u_wm_error_auroc"],
        "macro_f1": head["macro_f1"],
        "flip_f1": head["flip_f1"],
        "pooled": pooled,
        "subsets": subsets,
    }
    if all_actions is not None and len(all_actions):
        result["all_actions"] = all_action_metrics(model, all_actions)
    if plot is not None:
        calibration_plot(raws, Path(plot))
        result["calibration_plot"] = str(plot)
    return result


def calibration_plot(raws: dict, path: Path, bins: int = 10) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    edges = np.linspace(0, 1, bins + 1)
    for ax, key, title in ((axes[0], "p", "p_success vs real outcome"),
                           (axes[1], "probs", "next-fact probabilities vs real facts")):
        ax.plot([0, 1], [0, 1], color="grey", lw=1, ls="--")
        for name, r in raws.items():
            if key == "p":
                p, y = r["p"], r["y"].astype(float)
            else:
                p, y = r["probs"].reshape(-1), r["next"].reshape(-1).astype(float)
            idx = np.minimum((p * bins).astype(int), bins - 1)
            xs, ys = [], []
            for b in range(bins):
                m = idx == b
                if m.sum() >= 5:
                    xs.append(p[m].mean())
                    ys.append(y[m].mean())
            ax.plot(xs, ys, marker="o", ms=4, label=f"{name} (ECE {_ece(p, y):.3f})")
        ax.set_xlabel("predicted probability")
        ax.set_ylabel("observed frequency")
        ax.set_title(title)
        ax.set_xticks(edges[::2])
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary_lines(result: dict) -> list[str]:
    def f(x):
        return "n/a" if x is None else (f"{x:.4f}" if isinstance(x, float) else str(x))

    lines = [
        f"one-step exact match (unseen seeds): {f(result['one_step_exact_match'])}",
        f"open loop exact match h5 / h10 / h20: {f(result['h5_exact_match'])} / "
        f"{f(result['h10_exact_match'])} / {f(result['h20_exact_match'])}",
        f"p_success AUROC: {f(result['p_success_auroc'])}    u_WM error AUROC (pooled): "
        f"{f(result['u_wm_error_auroc'])}",
    ]
    aa = result.get("all_actions")
    if aa:
        lines.append(
            f"all actions at T1-T5 expert states ({aa['states']} states, {aa['queries']} queries): "
            f"p_success AUROC {f(aa['p_success_auroc'])}  accuracy {f(aa['p_success_accuracy'])}  "
            f"feasible exact match {f(aa['feasible_exact_match'])}  u_WM AUROC {f(aa['u_wm_error_auroc'])}")
    for name, m in result["subsets"].items():
        lines.append(
            f"  {name:<14} n={m['transitions']:<6} 1-step {f(m['one_step_exact_match'])}  "
            f"h10 {f(m['h10_exact_match'])}  h20 {f(m['h20_exact_match'])}  "
            f"p_succ AUROC {f(m['p_success_auroc'])}  u_WM AUROC {f(m['u_wm_error_auroc'])}  "
            f"flip F1 {f(m['flip_f1'])}")
    return lines


__all__ = ["HORIZONS", "all_action_metrics", "all_action_set", "calibration_plot", "eval_sets", "evaluate", "rollout_match", "subset_metrics",
           "summary_lines"]
