"""Train the perception network on collected frames (:mod:`.collect`) and write its checkpoint.

Episodes are split by seed: the shards of the ``--val-seeds`` are held out for the figures the
checkpoint's ``metrics.json`` records. Losses: a fact's logit where the frames show it, the
"shown" logit everywhere, feature errors where the entity is in view.

``python -m uamcts.models.perception.train --data DIR --out DIR``; ``--help`` for the options.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from uamcts.models.perception.labels import VISUAL, observable
from uamcts.models.perception.network import FEATURE_TARGET_INDEX, FEATURE_TARGETS, PerceptionConfig

FORMAT = "uamcts-perception"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class TrainSettings:
    epochs: int = 12
    batch_size: int = 64
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 2
    time_budget_s: float = 1800.0
    feature_weight: float = 4.0
    seen_pos_weight: float = 2.0


def load_shards(data: Path, seeds: set[int] | None = None, exclude: set[int] | None = None):
    """Concatenated arrays of the shards in ``data`` (by the seed in their names)."""
    keys = ("head_rgb", "head_depth", "wrist_rgb", "wrist_depth", "counts", "facts", "features",
            "proprio")
    parts: dict[str, list] = {k: [] for k in keys}
    names = []
    for p in sorted(Path(data).glob("*.npz")):
        if p.name.endswith(".tmp.npz"):
            continue
        seed = int(p.stem.rsplit("_", 1)[1])
        if seeds is not None and seed not in seeds:
            continue
        if exclude is not None and seed in exclude:
            continue
        with np.load(p, allow_pickle=False) as d:
            for k in keys:
                parts[k].append(d[k])
        names.append(p.stem)
    if not names:
        return None, []
    return {k: np.concatenate(v) for k, v in parts.items()}, names


def targets(arrays: dict) -> dict:
    """The training targets of loaded arrays: facts, where they are shown, feature targets and
    their mask (an entity's features count where its object or fixture is in view)."""
    from uamcts.models.perception.labels import ENTITY_INDEX, MIN_PIXELS

    facts = arrays["facts"]
    shown = observable(arrays["counts"], facts) & VISUAL
    seen = (arrays["counts"] >= MIN_PIXELS).any(axis=1)
    mask = np.zeros((len(facts), len(FEATURE_TARGETS)), dtype=bool)
    for j, name in enumerate(FEATURE_TARGETS):
        ent, _, what = name.partition(".")
        if what in ("x", "y", "z"):
            mask[:, j] = seen[:, ENTITY_INDEX[f"object:{ent}"]]
        else:
            from uamcts.models.perception.labels import _fixture_of_joints

            fixture = _fixture_of_joints()[name]
            mask[:, j] = seen[:, ENTITY_INDEX[f"fixture:{fixture}"]]
    return {"facts": facts, "shown": shown, "seen": seen,
            "features": arrays["features"][:, FEATURE_TARGET_INDEX], "feature_mask": mask}


def _batches(n: int, size: int, rng: np.random.Generator):
    order = rng.permutation(n)
    for i in range(0, n, size):
        yield order[i:i + size]


def evaluate(net, arrays: dict, tg: dict, batch: int = 256) -> dict:
    """Accuracy of the visual facts where shown, of "shown", and feature errors, on arrays."""
    import torch

    pf, pe, feats = predict_arrays(net, arrays, batch)
    shown = tg["shown"]
    correct = (pf > 0.5) == tg["facts"]
    seen_acc = float(((pe > 0.5) == tg["seen"]).mean())
    seen_recall = float((pe > 0.5)[tg["seen"]].mean()) if tg["seen"].any() else float("nan")
    shown_acc = float(correct[shown].mean()) if shown.any() else float("nan")
    # the samples where every shown fact is right
    exact = float(np.mean([(correct[i] | ~shown[i]).all() for i in range(len(pf))]))
    err = np.abs(feats - tg["features"])
    m = tg["feature_mask"]
    pos = np.array([n.rsplit(".", 1)[1] in ("x", "y", "z") for n in FEATURE_TARGETS])
    del torch
    return {
        "samples": int(len(pf)),
        "shown_fact_accuracy": shown_acc,
        "entity_detection_accuracy": seen_acc,
        "entity_detection_recall": seen_recall,
        "frames_all_shown_facts_right": exact,
        "position_error_m_median": float(np.median(err[:, pos][m[:, pos]])) if m[:, pos].any() else None,
        "joint_error_median": float(np.median(err[:, ~pos][m[:, ~pos]])) if m[:, ~pos].any() else None,
    }


def predict_arrays(net, arrays: dict, batch: int = 256):
    import torch

    out_f, out_s, out_x = [], [], []
    net.eval()
    with torch.no_grad():
        for i in range(0, len(arrays["facts"]), batch):
            sl = slice(i, i + batch)
            f, s, x = net(*(torch.from_numpy(arrays[k][sl]) for k in
                            ("head_rgb", "head_depth", "wrist_rgb", "wrist_depth", "proprio")))
            out_f.append(torch.sigmoid(f).numpy())
            out_s.append(torch.sigmoid(s).numpy())
            out_x.append(x.numpy())
    return np.concatenate(out_f), np.concatenate(out_s), np.concatenate(out_x)


def train(data: Path, out: Path, val_seeds: set[int], cfg: PerceptionConfig = PerceptionConfig(),
          settings: TrainSettings = TrainSettings(), progress=True) -> dict:
    import torch
    from torch.nn import functional as F

    from uamcts.models.perception.network import build_network

    torch.manual_seed(settings.seed)
    torch.set_num_threads(settings.threads)
    rng = np.random.default_rng(settings.seed)
    tr, tr_names = load_shards(data, exclude=val_seeds)
    va, va_names = load_shards(data, seeds=val_seeds)
    if tr is None:
        raise SystemExit(f"error: no training shards in {data}")
    ttr = targets(tr)
    net = build_network(cfg)
    opt = torch.optim.AdamW(net.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    n = len(tr["facts"])
    steps = settings.epochs * ((n + settings.batch_size - 1) // settings.batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, settings.lr, total_steps=steps)
    t0 = time.perf_counter()
    pos_weight = torch.tensor(settings.seen_pos_weight)
    history = []
    from tqdm import tqdm

    bar = tqdm(total=steps, desc="training", disable=not progress)
    stopped = False
    for epoch in range(settings.epochs):
        net.train()
        losses = []
        for idx in _batches(n, settings.batch_size, rng):
            inputs = [torch.from_numpy(tr[k][idx]) for k in
                      ("head_rgb", "head_depth", "wrist_rgb", "wrist_depth", "proprio")]
            f, s, x = net(*inputs)
            facts = torch.from_numpy(ttr["facts"][idx]).float()
            shown = torch.from_numpy(ttr["shown"][idx])
            l_f = F.binary_cross_entropy_with_logits(f, facts, reduction="none")
            l_f = (l_f * shown).sum() / shown.sum().clamp(min=1)
            # an entity missed costs more than one imagined: the estimator then keeps its memory
            l_s = F.binary_cross_entropy_with_logits(
                s, torch.from_numpy(ttr["seen"][idx]).float(), pos_weight=pos_weight)
            fm = torch.from_numpy(ttr["feature_mask"][idx]).float()
            l_x = (F.smooth_l1_loss(x, torch.from_numpy(ttr["features"][idx]), reduction="none",
                                    beta=0.05) * fm).sum() / fm.sum().clamp(min=1)
            loss = l_f + l_s + settings.feature_weight * l_x
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            losses.append(float(loss.detach()))
            bar.update(1)
            if time.perf_counter() - t0 > settings.time_budget_s:
                stopped = True
                break
        history.append({"epoch": epoch, "loss": float(np.mean(losses))})
        bar.set_postfix(loss=f"{np.mean(losses):.4f}")
        if stopped:
            break
    bar.close()
    metrics = {"train": evaluate(net, tr, ttr), "history": history,
               "train_seconds": time.perf_counter() - t0, "stopped_by_time_budget": stopped}
    if va is not None:
        metrics["validation"] = evaluate(net, va, targets(va))
    save(out, net, cfg, settings, metrics, tr_names, va_names, data)
    return metrics


def episode_priors(data: Path, names: list[str]) -> dict:
    """What the estimator assumes before it sees: per object, how often each place held it when a
    training episode began, and per memory fact (hot, cold, clean that does not show) how often
    it held then."""
    from uamcts.models.perception.labels import MEMORY
    from uamcts.domain.vocabulary import FACTS, OBJECTS

    first = []
    for n in names:
        with np.load(Path(data) / f"{n}.npz", allow_pickle=False) as d:
            first.append(d["facts"][0])
    first = np.array(first)
    location: dict[str, dict[str, float]] = {}
    for o in OBJECTS:
        idx = [i for i, f in enumerate(FACTS) if f.predicate in ("in", "on") and f.args[0] == o.name]
        counts = first[:, idx].sum(axis=0)
        if counts.sum() == 0:
            continue
        location[o.name] = {FACTS[i].key: round(float(c / counts.sum()), 4)
                            for i, c in zip(idx, counts) if c > 0}
    memory = {FACTS[i].key: round(float(first[:, i].mean()), 4) for i in np.flatnonzero(MEMORY)}
    return {"location": location, "memory": memory, "episodes": len(names)}


def save(out: Path, net, cfg: PerceptionConfig, settings: TrainSettings, metrics: dict,
         tr_names: list[str], va_names: list[str], data: Path | None = None) -> Path:
    from uamcts.models.safetensors_io import write_checkpoint_file
    from uamcts.domain.vocabulary import vocabulary_hash

    tensors = {k: v.detach().numpy() for k, v in net.state_dict().items()}
    layouts = sorted({n.split("_Panda_")[0] for n in tr_names})
    header = {"format": FORMAT, "format_version": FORMAT_VERSION,
              "vocabulary_hash": vocabulary_hash(), "config": cfg.to_dict(),
              "settings": asdict(settings),
              "dataset": {"train_episodes": len(tr_names), "validation_episodes": len(va_names),
                          "layouts": layouts},
              "priors": episode_priors(data, tr_names) if data is not None else {}}
    out = Path(out)
    write_checkpoint_file(out, tensors, header)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    (out / "config.json").write_text(json.dumps(header, indent=2) + "\n")
    return out


def training_parser(prog: str, description: str, settings) -> argparse.ArgumentParser:
    """The options every training on collected frames takes (``settings``: its defaults)."""
    p = argparse.ArgumentParser(prog=prog, description=description)
    p.add_argument("--data", required=True, help="directory of collected shards")
    p.add_argument("--out", required=True, help="checkpoint directory to write")
    p.add_argument("--val-seeds", default="108,109", help="seeds held out (default 108,109)")
    p.add_argument("--epochs", type=int, default=settings.epochs)
    p.add_argument("--threads", type=int, default=settings.threads)
    p.add_argument("--time-budget", type=float, default=settings.time_budget_s)
    return p


def run_training(a: argparse.Namespace, train_fn, settings_cls, **kw) -> int:
    """Check the common options, train, print the figures; 2 on bad input."""
    from uamcts.models.perception.collect import parse_range

    try:
        val = set(parse_range(a.val_seeds))
    except ValueError:
        print(f"error: bad --val-seeds {a.val_seeds!r}; write e.g. 108,109", file=sys.stderr)
        return 2
    if not Path(a.data).is_dir():
        print(f"error: --data {a.data} is not a directory", file=sys.stderr)
        return 2
    settings = settings_cls(epochs=a.epochs, threads=a.threads, time_budget_s=a.time_budget)
    m = train_fn(Path(a.data), Path(a.out), val, settings=settings, **kw)
    print(json.dumps({k: v for k, v in m.items() if k != "history"}, indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = training_parser("python -m uamcts.models.perception.train", __doc__.split("\n")[0],
                        TrainSettings)
    return run_training(p.parse_args(argv), train, TrainSettings)


if __name__ == "__main__":
    raise SystemExit(main())
