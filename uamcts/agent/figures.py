"""Pictures of the paper's qualitative results, drawn with matplotlib (no Graphviz needed).

- :func:`plot_tree`: the most visited part of a search tree (node size ~ visits, colour ~ Phi);
  draw the same decision searched by ``wm`` and by ``full`` to see the effect of the prior;
- :func:`plot_root_uncertainty`: visits, Q, u (Eq. 4) and P over the root's legal actions;
- :func:`plot_imagined`: the principal variation imagined by the world model, with Phi and
  p_success along it;
- :func:`plot_episode`: Phi, checklist progress and the three uncertainties along an episode.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from uamcts.domain.vocabulary import ACTIONS


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _short(a: int) -> str:
    return ACTIONS[a].name.replace("navigate", "go").replace("toggle_", "").replace("pickup", "pick")


# an edge label of two 6-point lines ("go(dining_table)", "N=12 Q=-0.11") is about this wide
LABEL_WIDTH_IN = 0.8


def _closest_label_gaps(labels) -> dict[float, float]:
    """For each row of labels (their y), the smallest horizontal distance between two of them
    (infinite for a row of one)."""
    rows: dict[float, list[float]] = {}
    for x, y, _text in labels:
        rows.setdefault(y, []).append(x)
    return {y: float(np.min(np.diff(sorted(xs)))) if len(xs) > 1 else math.inf
            for y, xs in rows.items()}


def plot_tree(tree, path, *, title: str = "search tree", max_children: int = 4,
              max_depth: int = 3, ax=None) -> Path | None:
    """The most visited ``max_children`` edges per node down to ``max_depth``."""
    plt = _plt()
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(11, 4.8))
    nodes: list[tuple[float, int, int, int]] = []   # (x, depth, node, visits)
    edges: list[tuple[int, int, str, int, float]] = []
    leaves = [0]

    def place(n: int, depth: int) -> float:
        e = tree.edges[n]
        kids = []
        if e is not None and depth < max_depth:
            order = sorted((a for a in range(tree.num_actions) if e.n[a] > 0 and e.child[a] >= 0),
                           key=lambda a: -e.n[a])[:max_children]
            kids = [(a, e.child[a]) for a in order]
        if not kids:
            x = float(leaves[0])
            leaves[0] += 1
        else:
            xs = [place(c, depth + 1) for _a, c in kids]
            x = float(np.mean(xs))
            q = tree.q(n)
            for (a, c), _xc in zip(kids, xs):
                edges.append((n, c, _short(a), e.n[a], float(q[a])))
        nodes.append((x, depth, n, tree.visits[n]))
        return x

    place(tree.root, 0)
    pos = {n: (x, -d) for x, d, n, _v in nodes}
    vmax = max(v for *_r, v in nodes) or 1
    # labels sit at the edges' midpoints; where siblings are many to a row (a search without a
    # prior spreads its visits) two neighbouring labels are closer than a label is wide, and
    # the labels of that depth stand upright so that they do not print over each other
    width_in = ax.get_position().width * ax.figure.get_figwidth()
    inches_per_unit = width_in / max(leaves[0], 1)
    labels = [((pos[p][0] + pos[c][0]) / 2, (pos[p][1] + pos[c][1]) / 2, f"{label}\nN={nv} Q={q:.2f}")
              for p, c, label, nv, q in edges]
    upright = {y for y, gap in _closest_label_gaps(labels).items()
               if gap * inches_per_unit < LABEL_WIDTH_IN}
    for (p, c, _label, nv, _q), (x, y, text) in zip(edges, labels):
        (x0, y0), (x1, y1) = pos[p], pos[c]
        ax.plot([x0, x1], [y0, y1], color="0.6", lw=0.5 + 3.0 * nv / vmax, zorder=1)
        ax.text(x, y, text, fontsize=6, ha="center", va="center",
                rotation=90 if y in upright else 0,
                bbox=dict(fc="white", ec="none", alpha=0.7, pad=0.5))
    xs = [pos[n][0] for _x, _d, n, _v in nodes]
    ys = [pos[n][1] for _x, _d, n, _v in nodes]
    sizes = [30 + 400 * v / vmax for *_r, v in nodes]
    phis = [tree.phi[n] for _x, _d, n, _v in nodes]
    sc = ax.scatter(xs, ys, s=sizes, c=phis, cmap="viridis", vmin=0, vmax=1, zorder=2,
                    edgecolors="k", linewidths=0.5)
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks(range(0, -max_depth - 1, -1), [f"depth {d}" for d in range(max_depth + 1)],
                  fontsize=7)
    ax.figure.colorbar(sc, ax=ax, label="Phi (progress)", fraction=0.03)
    if own:
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return Path(path)
    return None


def plot_trees_side_by_side(trees: Sequence[tuple[str, Any]], path) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(len(trees), 1, figsize=(11, 4.2 * len(trees)))
    axes = np.atleast_1d(axes)
    for ax, (title, tree) in zip(axes, trees):
        plot_tree(tree, None, title=title, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def root_actions(result, top: int = 12) -> tuple[np.ndarray, int]:
    """The root actions :func:`plot_root_uncertainty` shows, and how many were legal: the
    ``top`` most visited (ties: the more probable under the prior, then the lower index) of the
    actions the search could take at the root. An action the root's expansion ruled out (its
    precondition fails, or the no-op mask) has neither u nor visits, and a bar of zero beside
    the others would read as "certain, and ignored"."""
    tree = result.tree
    root_edges = tree.edges[tree.root] if tree is not None else None
    legal = (np.asarray(root_edges.legal, bool) if root_edges is not None
             else np.ones(result.visits.size, bool))
    candidates = np.flatnonzero(legal)
    order = candidates[np.lexsort((candidates, -result.prior[candidates],
                                   -result.visits[candidates]))]
    return order[:top], int(candidates.size)


def plot_root_uncertainty(result, path, *, top: int = 12, title: str = "root actions") -> Path:
    """Visits, Q, u and P of the root actions :func:`root_actions` picks."""
    plt = _plt()
    order, n_legal = root_actions(result, top)
    names = [_short(int(a)) for a in order]
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.4), sharey=True)
    rows = [("visits N", result.visits[order]), ("Q", np.nan_to_num(result.q[order])),
            ("uncertainty u (Eq. 4)", result.u[order]), ("prior P", result.prior[order])]
    y = np.arange(len(order))
    for ax, (label, vals) in zip(axes, rows):
        ax.barh(y, vals, color="C0")
        ax.set_title(label, fontsize=9)
        ax.tick_params(labelsize=7)
    axes[0].set_yticks(y, names)
    axes[0].invert_yaxis()
    fig.suptitle(f"{title} ({len(order)} of the {n_legal} actions legal at the root, of "
                 f"{result.visits.size})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def imagined_line(result, max_len: int = 12) -> list[dict[str, Any]]:
    """The principal variation with what the world model and the scorer imagined along it."""
    t = result.tree
    node, out = t.root, []
    for a in result.principal_variation(max_len):
        e = t.edges[node]
        out.append({"action": ACTIONS[a].name, "visits": e.n[a], "p_success": float(e.p[a]),
                    "phi": float(e.phi[a]), "u": float(e.u[a])})
        node = e.child[a]
        if node < 0:
            break
    return out


def plot_imagined(result, path, title: str = "imagined rollout (principal variation)") -> Path:
    plt = _plt()
    line = imagined_line(result)
    fig, ax = plt.subplots(figsize=(max(5, 0.9 * len(line) + 2), 3.2))
    x = np.arange(len(line))
    ax.plot(x, [s["phi"] for s in line], "o-", label="Phi (imagined)")
    ax.plot(x, [s["p_success"] for s in line], "s--", label="p_success")
    ax.plot(x, [s["u"] for s in line], "^:", label="u")
    ax.set_xticks(x, [s["action"] for s in line], rotation=35, ha="right", fontsize=7)
    ax.set_ylim(-0.05, max(1.05, max([s["u"] for s in line] + [0]) + 0.05))
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_episode(trace: Sequence[Any], path, title: str = "episode") -> Path:
    """Phi, checklist progress (referee) and the uncertainties of every executed step."""
    plt = _plt()
    rows = [r if isinstance(r, dict) else r.to_dict() for r in trace]
    x = np.arange(1, len(rows) + 1)

    def col(k):
        return [np.nan if r.get(k) is None else r[k] for r in rows]

    fig, ax = plt.subplots(figsize=(max(6, 0.45 * len(rows) + 2), 3.4))
    ax.plot(x, col("progress"), "k-", lw=2, label="checklist progress (referee)")
    for k, style in (("phi", "o-"), ("u_wm", "s:"), ("u_vlm", "^:"), ("u_pi", "v:")):
        vals = col(k)
        if not all(isinstance(v, float) and math.isnan(v) for v in vals):
            ax.plot(x, vals, style, ms=3, label=k)
    for r, xi in zip(rows, x):
        if r.get("violation"):
            ax.axvline(xi, color="r", alpha=0.3)
    ax.set_xlabel("executed primitive (red: violation)")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=7, ncol=3)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


__all__ = ["imagined_line", "plot_episode", "plot_imagined", "plot_root_uncertainty", "root_actions",
           "plot_tree", "plot_trees_side_by_side"]
