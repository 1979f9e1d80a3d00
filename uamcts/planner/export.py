"""Export a search tree for figures: JSON, Graphviz dot, or one self-contained HTML page.

Every node carries its visits N(s), value, Phi(s) (scorer progress) and the phi used by Eq. 5;
every edge its action, N, Q, u (Eq. 4), P (prior), shaped reward and p_success. ``min_visits``
and ``max_nodes`` prune big trees (most visited first), which is what the paper's "search tree
with and without priors" figures need: plot the same decision with ``preset("wm")`` and
``preset("full")``.
"""

from __future__ import annotations

import html
import json
import math
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from uamcts.errors import ConfigError
from uamcts.planner.tree import Tree


def _f(x: float) -> float | None:
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else round(x, 6)


def tree_to_dict(tree: Tree, *, action_names: Sequence[str] | None = None, min_visits: int = 1,
                 max_nodes: int = 500, max_depth: int = 64) -> dict[str, Any]:
    """A nested dict from the root: ``{"id", "visits", "value", "phi", "phi_used", "terminal",
    "children": [{"action", "name", "visits", "q", "u", "p", "reward", "p_success", "node"}]}``.

    Edges with fewer than ``min_visits`` visits are left out; at most ``max_nodes`` nodes are
    written (breadth first, most visited edges first). A node reached twice (transpositions) is
    written once; later edges to it carry ``"ref": id``.
    """
    if action_names is not None and len(action_names) != tree.num_actions:
        raise ConfigError(f"{len(action_names)} action names for {tree.num_actions} actions")
    written: set[int] = set()
    count = 0

    def node_dict(n: int) -> dict[str, Any]:
        return {"id": n, "visits": tree.visits[n], "value": _f(tree.value(n)),
                "phi": _f(tree.phi[n]), "phi_used": _f(tree.phi_used.get(n)),
                "u_vlm": _f(tree.u_vlm[n]), "u_pi": _f(tree.u_pi.get(n)),
                "terminal": tree.terminal[n], "depth": tree.depth[n], "children": []}

    root = node_dict(tree.root)
    written.add(tree.root)
    count = 1
    frontier = [(tree.root, root)]
    while frontier:
        nxt = []
        for n, d in frontier:
            e = tree.edges[n]
            if e is None or d["depth"] - tree.depth[tree.root] >= max_depth:
                continue
            q = tree.q(n)
            order = sorted(range(tree.num_actions), key=lambda a: -e.n[a])
            for a in order:
                na = e.n[a]
                if na < min_visits or (e.legal is not None and not e.legal[a]):
                    continue
                edge = {"action": a,
                        "name": action_names[a] if action_names is not None else str(a),
                        "visits": na, "q": _f(float(q[a])), "u": _f(e.u[a]),
                        "p": _f(e.prior[a]), "reward": _f(e.r[a]),
                        "p_success": _f(e.p[a]), "terminal": e.term[a]}
                c = e.child[a]
                if c >= 0:
                    if c in written:
                        edge["ref"] = c
                    elif count < max_nodes:
                        child = node_dict(c)
                        written.add(c)
                        count += 1
                        edge["node"] = child
                        nxt.append((c, child))
                d["children"].append(edge)
        frontier = nxt
    return {"num_actions": tree.num_actions, "num_nodes": tree.num_nodes, "root": root}


def to_json(tree: Tree, path: str | Path | None = None, **kw: Any) -> str:
    """The tree as JSON text (see :func:`tree_to_dict`); written to ``path`` if given."""
    text = json.dumps(tree_to_dict(tree, **kw), indent=1)
    if path is not None:
        Path(path).write_text(text)
    return text


def _walk(d: dict):
    stack = [d["root"]]
    while stack:
        n = stack.pop()
        yield n
        for e in n["children"]:
            if "node" in e:
                stack.append(e["node"])


def to_dot(tree: Tree, path: str | Path | None = None, **kw: Any) -> str:
    """Graphviz dot text: node labels N, V, Phi, phi; edge labels action, N, Q, u, P.

    Edge width grows with visits. Render with ``dot -Tpng tree.dot -o tree.png``.
    """
    d = tree_to_dict(tree, **kw)
    rootv = max(1, d["root"]["visits"])
    lines = ["digraph search_tree {", '  rankdir=TB; node [shape=box, fontsize=10, '
             'fontname="Helvetica"]; edge [fontsize=9, fontname="Helvetica"];']
    for n in _walk(d):
        fill = {0: "white", 1: "lightgrey", 2: "palegreen"}[n["terminal"]]
        lab = (f"#{n['id']}\\nN={n['visits']} V={_fmt(n['value'])}\\n"
               f"Phi={_fmt(n['phi'])} phi={_fmt(n['phi_used'])}")
        lines.append(f'  n{n["id"]} [label="{lab}", style=filled, fillcolor={fill}];')
        for e in n["children"]:
            target = e["node"]["id"] if "node" in e else e.get("ref")
            name = e["name"].replace('"', "'")
            lab = (f"{name}\\nN={e['visits']} Q={_fmt(e['q'])}\\nu={_fmt(e['u'])} "
                   f"P={_fmt(e['p'])}")
            w = 0.5 + 4.0 * e["visits"] / rootv
            if target is None:
                lines.append(f'  x{n["id"]}_{e["action"]} [label="", shape=point];')
                target = f'x{n["id"]}_{e["action"]}'
            else:
                target = f"n{target}"
            style = ", style=dashed" if "ref" in e else ""
            lines.append(f'  n{n["id"]} -> {target} [label="{lab}", penwidth={w:.2f}{style}];')
    lines.append("}")
    text = "\n".join(lines) + "\n"
    if path is not None:
        Path(path).write_text(text)
    return text


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.3g}"


def to_html(tree: Tree, path: str | Path | None = None, title: str = "search tree",
            **kw: Any) -> str:
    """One self-contained HTML page (no scripts, no external files): nested collapsible nodes
    with a bar per edge whose length is its share of the parent's visits."""
    d = tree_to_dict(tree, **kw)

    def render(n: dict, depth: int) -> str:
        parts = []
        tot = max(1, sum(e["visits"] for e in n["children"]))
        for e in n["children"]:
            pct = 100.0 * e["visits"] / tot
            head = (f'<span class="a">{html.escape(e["name"])}</span> '
                    f'<span class="bar" style="width:{pct:.1f}px"></span> '
                    f'N={e["visits"]} Q={_fmt(e["q"])} u={_fmt(e["u"])} P={_fmt(e["p"])} '
                    f'r\'={_fmt(e["reward"])} p<sub>s</sub>={_fmt(e["p_success"])}')
            if "node" in e:
                c = e["node"]
                head += (f' &rarr; <span class="n">#{c["id"]} N={c["visits"]} '
                         f'&Phi;={_fmt(c["phi"])} &phi;={_fmt(c["phi_used"])}</span>')
                body = render(c, depth + 1)
                opn = " open" if depth < 1 else ""
                parts.append(f"<details{opn}><summary>{head}</summary>{body}</details>"
                             if body else f'<div class="leaf">{head}</div>')
            else:
                ref = f' &rarr; #{e["ref"]} (shared)' if "ref" in e else ""
                parts.append(f'<div class="leaf">{head}{ref}</div>')
        return "".join(parts)

    r = d["root"]
    page = f"""<!DOCTYPE html><html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font:13px sans-serif;margin:1em}}details,.leaf{{margin-left:1.4em}}
summary{{cursor:pointer}}.bar{{display:inline-block;height:.7em;background:#4a7;}}
.a{{font-weight:bold}}.n{{color:#555}}</style></head><body>
<h3>{html.escape(title)}</h3>
<p>root #{r["id"]}: N={r["visits"]} V={_fmt(r["value"])} &Phi;={_fmt(r["phi"])}
&phi;={_fmt(r["phi_used"])} &middot; {d["num_nodes"]} nodes, {d["num_actions"]} actions</p>
{render(r, 0)}
<script type="application/json" id="tree">{html.escape(json.dumps(d))}</script>
</body></html>
"""
    if path is not None:
        Path(path).write_text(page)
    return page


def save_tree(tree: Tree, path: str | Path, **kw: Any) -> Path:
    """Write by extension: ``.json``, ``.dot``, ``.html``, or ``.png`` / ``.svg`` / ``.pdf``
    (these need Graphviz's ``dot`` on PATH; ConfigError otherwise)."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".json":
        to_json(tree, path, **kw)
    elif ext in (".dot", ".gv"):
        to_dot(tree, path, **kw)
    elif ext in (".html", ".htm"):
        to_html(tree, path, **kw)
    elif ext in (".png", ".svg", ".pdf"):
        exe = shutil.which("dot")
        if exe is None:
            raise ConfigError(f"writing {ext} needs Graphviz's dot on PATH; write .dot or .html")
        subprocess.run([exe, f"-T{ext[1:]}", "-o", str(path)], input=to_dot(tree, **kw),
                       text=True, check=True)
    else:
        raise ConfigError(f"unknown tree format {ext!r}; use .json, .dot, .html, .png, .svg, .pdf")
    return path


__all__ = ["tree_to_dict", "to_json", "to_dot", "to_html", "save_tree"]
