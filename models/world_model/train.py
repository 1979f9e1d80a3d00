"""Training the ensemble on a collected dataset (torch, CPU).

* Episodes are split into training and validation (``val_fraction`` of the episodes, by episode,
  so that no validation transition shares an episode with a training one).
* Every member draws its own bootstrap resample (with replacement, as large as the training set)
  and its own minibatches from it; the members differ by that and by their initialisation.
* Loss of a member: cross-entropy of every categorical fact group + binary cross-entropy of every
  free fact (both summed over heads) + ``success_weight`` x BCE of p_success + ``feature_weight`` x
  the Gaussian negative log-likelihood of the standardised feature deltas (mean over features).
  The members' losses are averaged. Adam with weight decay, a cosine learning-rate schedule.
* ``time_budget_s`` caps the wall time: the schedule is sized from the measured speed of the first
  steps so that it completes within the budget.
* The state with the lowest validation loss is kept. Loss curves (PNG), metrics (JSON) and the
  resolved config (JSON) are written beside the checkpoint.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from uamcts.errors import ConfigError, DatasetError

from .checkpoint import Checkpoint, save_checkpoint
from .dataset import Transitions
from .network import Normaliser, WMConfig, build_network


@dataclass(frozen=True)
class TrainConfig:
    epochs: float = 30.0  # passes over each member's bootstrap sample (upper bound)
    batch_size: int = 256  # per member
    lr: float = 2e-3
    weight_decay: float = 1e-5
    success_weight: float = 1.0
    feature_weight: float = 0.1
    val_fraction: float = 0.05
    eval_every: int = 500  # steps between validation passes
    max_val: int = 20_000  # validation transitions used per pass
    time_budget_s: float = 840.0
    # "wall": the budget is wall time; "cpu": process CPU time / torch threads, i.e. the wall time
    # the run would take on that many dedicated cores (a fair clock on a shared machine)
    budget_clock: str = "wall"
    bootstrap: bool = True
    feature_noise: float = 0.5  # share of samples whose input features get Gaussian noise
    noise_scale: tuple[float, float] = (0.02, 1.0)  # log-uniform range of that noise (delta stds)
    threads: int = 0  # torch threads (0: torch's default)
    seed: int = 0
    # share of action-probe rows in each member's sample (None: as they come in the data); the
    # trajectory rows are bootstrapped in full, the probes resampled to this share
    probe_fraction: float | None = None
    # share of physics-source rows in each member's sample when training on physics and symbolic
    # datasets together (None: as they come in the data). Physics rows are few (a primitive costs
    # seconds of simulation, a symbolic one microseconds) but they are the ones that say what
    # physics does differently: resampling them to a fixed share keeps them from drowning
    physics_fraction: float | None = None

    def __post_init__(self) -> None:
        if self.batch_size < 1 or self.epochs <= 0 or self.lr <= 0:
            raise ConfigError("batch_size, epochs and lr must be positive")
        if self.budget_clock not in ("wall", "cpu"):
            raise ConfigError(f"budget_clock must be 'wall' or 'cpu', got {self.budget_clock!r}")
        if self.probe_fraction is not None and not 0.0 <= self.probe_fraction < 1.0:
            raise ConfigError(f"probe_fraction must be in [0, 1), got {self.probe_fraction}")
        if self.physics_fraction is not None and not 0.0 <= self.physics_fraction < 1.0:
            raise ConfigError(f"physics_fraction must be in [0, 1), got {self.physics_fraction}")
        if (self.probe_fraction or 0.0) + (self.physics_fraction or 0.0) >= 1.0:
            raise ConfigError(f"probe_fraction + physics_fraction must stay below 1, got "
                              f"{self.probe_fraction} + {self.physics_fraction}")
        if not 0.0 < self.val_fraction < 0.5:
            raise ConfigError(f"val_fraction must be in (0, 0.5), got {self.val_fraction}")


class _Tensors:
    """The dataset as torch tensors the training loop indexes."""

    def __init__(self, data: Transitions, norm: Normaliser, structure, torch):
        self.n = len(data)
        self.facts = torch.from_numpy(data.facts.astype(np.uint8))
        self.feats = torch.from_numpy(((data.features - norm.feat_mean) / norm.feat_std).astype(np.float32))
        self.actions = torch.from_numpy(data.actions.astype(np.int64))
        cur_cls, cur_bits, _ = structure.encode(data.facts)
        nxt_cls, nxt_bits, self.conflicts = structure.encode(data.next_facts)
        self.cur_cls = torch.from_numpy(cur_cls)
        self.cur_bits = torch.from_numpy(cur_bits)
        self.nxt_cls = torch.from_numpy(nxt_cls)
        self.nxt_bits = torch.from_numpy(nxt_bits)
        self.success = torch.from_numpy(data.success.astype(np.float32))
        delta = (data.next_features - data.features - norm.delta_mean) / norm.delta_std
        self.delta = torch.from_numpy(delta.astype(np.float32))
        # a feature shift of e delta-stds is e * this in standardised input units
        self.delta_to_feat = torch.from_numpy((norm.delta_std / norm.feat_std).astype(np.float32))


def _batch(T: _Tensors, idx, eye, W, torch, noise=None):
    """idx [K, B] -> network inputs and targets.

    ``noise`` [K, B, D] is a perturbation of the input features in units of each feature's delta
    standard deviation (the size of a one-step prediction error); the delta target is then taken
    from the perturbed input, so the model learns to pull drifted features back (what the open
    loop needs: its own predicted features are its next input).
    """
    f = T.facts[idx].float()
    feats = T.feats[idx]
    delta = T.delta[idx]
    if noise is not None:
        feats = feats + noise * T.delta_to_feat
        delta = delta - noise
    x = torch.cat([f, feats, eye[T.actions[idx]]], dim=-1)
    G = T.cur_cls.shape[1]
    cur = torch.nn.functional.one_hot(T.cur_cls[idx], W).float() if G else torch.zeros(*idx.shape, 0, W)
    return x, cur, T.cur_bits[idx], (T.nxt_cls[idx], T.nxt_bits[idx], T.success[idx], delta)


def member_losses(out, targets, cfg: TrainConfig, torch):
    """Per-member losses [K] and their parts (means over members) for logging."""
    F = torch.nn.functional
    cls, bits, succ, delta = targets
    K = out["bits"].shape[0]
    if out["cat"].shape[2]:
        ce = F.cross_entropy(out["cat"].flatten(0, 2), cls.flatten(), reduction="none")
        ce = ce.view(K, -1, out["cat"].shape[2]).sum(2).mean(1)
    else:
        ce = torch.zeros(K)
    bce = F.binary_cross_entropy_with_logits(out["bits"], bits, reduction="none").sum(2).mean(1)
    sl = F.binary_cross_entropy_with_logits(out["success"], succ, reduction="none").mean(1)
    lv = out["logvar"]
    # the mean by squared error (the open loop feeds it back), the variance by the Gaussian NLL
    # of the detached mean (so that a large predicted variance cannot excuse a bad mean)
    mse = ((out["mean"] - delta) ** 2).mean((1, 2))
    nll = (0.5 * ((out["mean"].detach() - delta) ** 2 * torch.exp(-lv) + lv)).mean((1, 2))
    total = ce + bce + cfg.success_weight * sl + cfg.feature_weight * (mse + 0.1 * nll)
    return total, {"facts": float((ce + bce).mean().detach()), "success": float(sl.mean().detach()),
                   "features": float(mse.mean().detach())}


def _mixed_sample(rng: np.random.Generator, data: Transitions, tr_idx: np.ndarray, tc: TrainConfig) -> np.ndarray:
    """One member's sample with physics rows (and probes, if asked) resampled to fixed shares.

    The symbolic trajectory rows are bootstrapped in full and set the size: with shares p (probes)
    and q (physics) of the sample, n_probe = n_traj * p / (1 - p - q), n_physics likewise with q.
    """
    phys = data.physics[tr_idx]
    # probes without a share of their own come along with the trajectory rows
    probe = data.probe[tr_idx] & ~phys if tc.probe_fraction is not None else np.zeros_like(phys)
    base = tr_idx[~phys & ~probe]
    shares = [(tr_idx[phys], tc.physics_fraction)]
    if tc.probe_fraction is not None:
        shares.append((tr_idx[probe], tc.probe_fraction))
    rest = 1.0 - sum(f for _, f in shares)
    out = [rng.choice(base, size=len(base), replace=True) if tc.bootstrap else base]
    for idx, share in shares:
        if not len(idx):
            continue
        n = int(round(len(base) * share / rest))
        out.append(rng.choice(idx, size=n, replace=n > len(idx) or tc.bootstrap))
    return rng.permutation(np.concatenate(out))


def _validate(net, T: _Tensors, idx: np.ndarray, cfg: TrainConfig, eye, torch) -> dict:
    net.eval()
    K = net.cfg.members
    W = net.structure.width
    tot, disc, exact, n = 0.0, 0.0, 0, 0
    ps_all, succ_all = [], []
    with torch.inference_mode():
        for s in range(0, len(idx), 4096):
            b = torch.from_numpy(idx[s:s + 4096])
            ib = b.unsqueeze(0).expand(K, -1)
            x, cur, cb, tg = _batch(T, ib, eye, W, torch)
            out = net(x, cur, cb)
            loss, parts = member_losses(out, tg, cfg, torch)
            tot += float(loss.mean()) * len(b)
            disc += (parts["facts"] + cfg.success_weight * parts["success"]) * len(b)
            ok = torch.ones(len(b), dtype=torch.bool)
            if out["cat"].shape[2]:
                pm = torch.softmax(out["cat"], -1).mean(0)
                ok &= (pm.argmax(-1) == tg[0][0]).all(1)
            qm = torch.sigmoid(out["bits"]).mean(0)
            ok &= ((qm > 0.5).float() == tg[1][0]).all(1)
            exact += int(ok.sum())
            ps_all.append(torch.sigmoid(out["success"]).mean(0).numpy())
            succ_all.append(tg[2][0].numpy())
            n += len(b)
    net.train()
    ps, y = np.concatenate(ps_all), np.concatenate(succ_all)
    return {"val_loss": tot / max(n, 1), "val_discrete_loss": disc / max(n, 1),
            "val_one_step_exact_match": exact / max(n, 1),
            "val_p_success_auroc": _auroc(ps, y)}


def _auroc(score: np.ndarray, label: np.ndarray) -> float | None:
    label = np.asarray(label) > 0.5
    if label.all() or not label.any():
        return None
    from sklearn.metrics import roc_auc_score

    return float(roc_auc_score(label, score))


def split_episodes(data: Transitions, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    eps = np.unique(data.episode)
    if len(eps) < 2:
        raise DatasetError("the dataset needs at least 2 episodes (training and validation)")
    rng = np.random.default_rng([seed, 17])
    n_val = max(1, int(round(val_fraction * len(eps))))
    val_eps = rng.choice(eps, size=n_val, replace=False)
    is_val = np.isin(data.episode, val_eps)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def _train(data: Transitions, out, *, config: WMConfig = WMConfig(), train_config: TrainConfig = TrainConfig(),
          source: str = "symbolic", dataset_meta: dict | None = None, progress: bool = True,
          command: str | None = None) -> dict:
    """Train on ``data``, write the checkpoint directory ``out``; returns the metrics dict."""
    import torch

    tc = train_config
    if tc.threads:
        torch.set_num_threads(tc.threads)
    torch.manual_seed(tc.seed)
    threads = torch.get_num_threads()
    if tc.budget_clock == "cpu":
        clock = lambda: time.process_time() / threads  # noqa: E731
    else:
        clock = time.perf_counter
    t_start = time.perf_counter()
    c_start = clock()
    cpu_start = time.process_time()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tr_idx, va_idx = split_episodes(data, tc.val_fraction, tc.seed)
    if len(tr_idx) < 2:
        raise DatasetError("the dataset is too small to train on")
    norm = Normaliser.fit(data.features[tr_idx], data.next_features[tr_idx])
    net = build_network(config)
    structure = net.structure
    T = _Tensors(data, norm, structure, torch)
    eye = torch.eye(_num_actions())
    W = structure.width
    K = config.members
    rng = np.random.default_rng([tc.seed, 23])
    traj_idx, probe_idx = tr_idx[~data.probe[tr_idx]], tr_idx[data.probe[tr_idx]]
    phys_idx = tr_idx[data.physics[tr_idx]]
    if tc.physics_fraction is not None and 0 < len(phys_idx) < len(tr_idx):
        boots = [_mixed_sample(rng, data, tr_idx, tc) for _ in range(K)]
    elif tc.probe_fraction is not None and len(probe_idx) and len(traj_idx):
        n_probe = int(round(len(traj_idx) * tc.probe_fraction / (1.0 - tc.probe_fraction)))

        def sample():
            t = rng.choice(traj_idx, size=len(traj_idx), replace=True) if tc.bootstrap else traj_idx
            p = rng.choice(probe_idx, size=n_probe, replace=n_probe > len(probe_idx) or tc.bootstrap)
            return rng.permutation(np.concatenate([t, p]))

        boots = [sample() for _ in range(K)]
    else:
        boots = [rng.choice(tr_idx, size=len(tr_idx), replace=True) if tc.bootstrap else rng.permutation(tr_idx)
                 for _ in range(K)]
    B = min(tc.batch_size, len(tr_idx))
    steps_per_epoch = max(1, len(tr_idx) // B)
    planned = max(1, int(math.ceil(tc.epochs * steps_per_epoch)))
    va_eval = va_idx if len(va_idx) <= tc.max_val else np.sort(rng.choice(va_idx, tc.max_val, replace=False))
    # with a physics share, validation mirrors the training mixture: the symbolic and the physics
    # validation rows (all of them: they are few) are scored apart and their losses weighted by it
    va_phys = va_idx[data.physics[va_idx]] if tc.physics_fraction is not None else va_idx[:0]
    if len(va_phys) and len(va_phys) < len(va_idx):
        va_sym = va_idx[~data.physics[va_idx]]
        va_eval = va_sym if len(va_sym) <= tc.max_val else np.sort(rng.choice(va_sym, tc.max_val, replace=False))
    else:
        va_phys = va_idx[:0]
    decay, no_decay = [], []
    for name, p in net.named_parameters():
        (decay if name.split(".")[0] in ("weights", "fweights") else no_decay).append(p)
    opt = torch.optim.Adam([{"params": decay, "weight_decay": tc.weight_decay},
                            {"params": no_decay, "weight_decay": 0.0}], lr=tc.lr)
    curves = {"step": [], "train_loss": [], "val_step": [], "val_loss": [], "val_exact": []}
    best = {"val_loss": math.inf}
    best_state = None
    perms = [rng.permutation(len(b)) for b in boots]
    cursor = 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=planned, desc="train-wm", unit="step", dynamic_ncols=True)
    total_steps = planned
    prep_s = time.perf_counter() - t_start
    t_mark, step_mark = clock(), 0
    step = 0
    running, parts_acc, n_acc = 0.0, {}, 0

    def set_lr(s: int) -> None:
        warm = min(1.0, (s + 1) / max(1, min(200, total_steps // 20)))
        lr = tc.lr * warm * 0.5 * (1 + math.cos(math.pi * min(1.0, s / max(total_steps, 1))))
        for g in opt.param_groups:
            g["lr"] = max(lr, tc.lr * 0.01)

    def evaluate_now(s: int) -> None:
        nonlocal best_state
        m = _validate(net, T, va_eval, tc, eye, torch)
        if len(va_phys):
            mp = _validate(net, T, va_phys, tc, eye, torch)
            q = tc.physics_fraction
            m = {**{f"{k}_symbolic": v for k, v in m.items()}, **{f"{k}_physics": v for k, v in mp.items()},
                 "val_loss": (1 - q) * m["val_loss"] + q * mp["val_loss"],
                 "val_one_step_exact_match": (1 - q) * m["val_one_step_exact_match"]
                 + q * mp["val_one_step_exact_match"],
                 "val_p_success_auroc": m["val_p_success_auroc"],
                 # the state kept is chosen on the losses of the facts and p_success alone: the
                 # planner reads nothing else (the open loop does not feed predicted features to
                 # the fact heads). On the total loss, a run at share 0.1 kept step 11.5k of
                 # 27.9k: the physics rows' loss rose from there while their exact match (and
                 # the symbolic rows') went on rising to the end
                 "val_selection_loss": (1 - q) * m["val_discrete_loss"] + q * mp["val_discrete_loss"]}
            curves.setdefault("val_exact_physics", []).append(mp["val_one_step_exact_match"])
        curves["val_step"].append(s)
        curves["val_loss"].append(m["val_loss"])
        curves["val_exact"].append(m["val_one_step_exact_match"])
        score = m.get("val_selection_loss", m["val_loss"])
        if score < best.get("val_selection_loss", best["val_loss"]):
            best.update(m, step=s)
            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
        if bar:
            bar.set_postfix(val_loss=f"{m['val_loss']:.4f}", exact=f"{m['val_one_step_exact_match']:.4f}")

    evaluate_now(0)  # the untrained ensemble: where the curves start
    while step < total_steps:
        if cursor + B > len(boots[0]):
            perms = [rng.permutation(len(b)) for b in boots]
            cursor = 0
        idx = np.stack([boots[k][perms[k][cursor:cursor + B]] for k in range(K)])
        cursor += B
        set_lr(step)
        noise = None
        if tc.feature_noise > 0:
            lo, hi = np.log(tc.noise_scale[0]), np.log(tc.noise_scale[1])
            scale = np.exp(rng.uniform(lo, hi, (K, B, 1))) * (rng.random((K, B, 1)) < tc.feature_noise)
            noise = torch.from_numpy(scale.astype(np.float32)) * torch.randn(K, B, T.feats.shape[1])
        x, cur, cb, tg = _batch(T, torch.from_numpy(idx), eye, W, torch, noise)
        o = net(x, cur, cb)
        loss_k, parts = member_losses(o, tg, tc, torch)
        loss = loss_k.mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        running += float(loss.detach())
        n_acc += 1
        for k, v in parts.items():
            parts_acc[k] = parts_acc.get(k, 0.0) + v
        step += 1
        if bar:
            bar.update(1)
        if step == 20:
            t_mark, step_mark = clock(), step  # speed measured after the warm-up
        if step > 20 and (step == 80 or step % tc.eval_every == 0):
            # fit the schedule to the time budget from the measured speed (validation included)
            per_step = (clock() - t_mark) / (step - step_mark)
            remaining = tc.time_budget_s - (clock() - c_start) - 2.0
            afford = step + max(1, int(remaining / per_step))
            new_total = min(planned, afford)
            if new_total != total_steps:
                total_steps = max(step + 1, new_total)
                if bar:
                    bar.total = total_steps
                    bar.refresh()
        if step % 50 == 0 or step == total_steps:
            curves["step"].append(step)
            curves["train_loss"].append(running / max(n_acc, 1))
            running, n_acc = 0.0, 0
        if step % tc.eval_every == 0 or step == total_steps:
            evaluate_now(step)
    if bar:
        bar.close()
    if best_state is not None:
        net.load_state_dict(best_state)
    train_s = time.perf_counter() - t_start
    cpu_s = time.process_time() - cpu_start
    tensors = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in net.state_dict().items()
               if k != "mask"}
    meta = {
        "dataset": dataset_meta or {},
        "training": {"steps": step, "planned_steps": planned, "batch_size": B, "members": K,
                     "train_transitions": int(len(tr_idx)), "val_transitions": int(len(va_idx)),
                     "wall_time_s": round(train_s, 1), "cpu_time_s": round(cpu_s, 1), "prep_s": round(prep_s, 1), "torch_threads": torch.get_num_threads(),
                     "best_step": best.get("step"), "group_conflicts": T.conflicts,
                     "train_config": asdict(tc), "command": command},
    }
    path = save_checkpoint(out, Checkpoint(config, norm, tensors, source, meta))
    metrics = {
        "checkpoint": str(path), "source": source, "train_wall_time_s": round(train_s, 1),
        "train_cpu_time_s": round(cpu_s, 1), "budget_clock": tc.budget_clock,
        "prep_s": round(prep_s, 1),
        "steps": step, "epochs": round(step * B / max(len(tr_idx), 1), 2),
        "train_transitions": int(len(tr_idx)), "val_transitions": int(len(va_idx)),
        "final_train_loss": curves["train_loss"][-1] if curves["train_loss"] else None,
        "best_val_loss": best.get("val_loss"), "best_step": best.get("step"),
        "val_one_step_exact_match": best.get("val_one_step_exact_match"),
        "val_p_success_auroc": best.get("val_p_success_auroc"),
        **{k: best[k] for k in sorted(best) if k.endswith(("_physics", "_symbolic"))},
        "val_selection_loss": best.get("val_selection_loss"),
        "physics_train_transitions": int(data.physics[tr_idx].sum()),
        "physics_val_transitions": int(len(va_phys)),
        "checkpoint_bytes": path.stat().st_size, "torch_threads": torch.get_num_threads(),
        "group_conflicts": T.conflicts, "config": config.to_dict(), "train_config": asdict(tc),
        "dataset": dataset_meta or {}, "command": command, "curves": curves,
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    (out / "config.json").write_text(json.dumps({"model": config.to_dict(), "train": asdict(tc),
                                                 "source": source}, indent=2) + "\n")
    plot_curves(curves, out / "loss_curves.png")
    return metrics


def train(data: Transitions, out, **kwargs) -> dict:
    """Train on ``data``, write the checkpoint directory ``out``; returns the metrics dict.

    Keyword arguments: ``config`` (WMConfig), ``train_config`` (TrainConfig), ``source``,
    ``dataset_meta``, ``progress``, ``command``. Subnormal floats are flushed to zero while it
    runs (they slow CPU arithmetic down a hundredfold; weight decay produces them).
    """
    import torch

    torch.set_flush_denormal(True)
    try:
        return _train(data, out, **kwargs)
    finally:
        torch.set_flush_denormal(False)


def _num_actions() -> int:
    from uamcts.domain.vocabulary import NUM_ACTIONS

    return NUM_ACTIONS


def plot_curves(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    if curves["step"]:
        a.plot(curves["step"], curves["train_loss"], label="train (bootstrap batches)", lw=1)
    if curves["val_step"]:
        a.plot(curves["val_step"], curves["val_loss"], label="validation", marker="o", ms=3)
        b.plot(curves["val_step"], curves["val_exact"], marker="o", ms=3, color="tab:green",
               label="weighted" if curves.get("val_exact_physics") else None)
        if curves.get("val_exact_physics"):
            b.plot(curves["val_step"], curves["val_exact_physics"], marker="s", ms=3, color="tab:red",
                   label="physics rows")
            b.legend()
    a.set_yscale("log")
    a.set_xlabel("step")
    a.set_ylabel("loss (per member, summed heads)")
    a.legend()
    a.set_title("loss")
    b.set_xlabel("step")
    b.set_ylabel("one-step exact match")
    b.set_title("validation next-fact exact match")
    b.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["TrainConfig", "member_losses", "plot_curves", "split_episodes", "train"]
