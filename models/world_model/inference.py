"""Fast batched inference of the ensemble, and the planner adapter.

:class:`NumpyEnsemble` is the planner's path: weights are pre-extracted from the checkpoint into
numpy arrays with every constant folded in (feature standardisation into the first layer, the
one-hot action into a per-action bias table, the padding mask into the categorical biases, the
feature-delta de-standardisation into the last layer), the K members' first layers are one matrix
product and the later layers one batched ``matmul``. :class:`TorchEnsemble` computes the same
with ``torch.inference_mode`` (kept for the speed comparison in :mod:`.benchmark`; the numpy
path is faster at both batch 1 and batch 256 on these machines, see docs/world_model.md).

**The ensemble's prediction.** Member k gives class probabilities p_k,g for every categorical
group g, Bernoulli probabilities q_k,j for every free fact j, a success probability s_k and a
feature-delta mean mu_k. The prediction is the members' mean: next facts = argmax of the mean
class probabilities per group and (mean q > 0.5) per free fact; p_success = mean s_k; next features
= features + mean mu_k.

**u_WM** is the members' disagreement: the variance across members of every predicted
probability, summed over every class of every head::

    u_WM = sum_g sum_c Var_k[p_k,g,c] + 2 sum_j Var_k[q_k,j] + 2 Var_k[s_k]

(population variance over the K members; a Bernoulli head counts twice because its two classes,
q and 1 - q, have the same variance). It is 0 when all members agree, however unsure each of them
is (aleatoric noise does not count), and grows with their disagreement; it is summed rather than
averaged over heads because one wrong fact already makes the predicted state wrong. (The
Jensen-Shannon divergence was the other candidate; it costs twice the operations for a similar
error AUROC, see docs/world_model.md.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from uamcts.errors import ConfigError
from uamcts.domain.state import NUM_FEATURES, State
from uamcts.domain.vocabulary import NUM_ACTIONS, NUM_FACTS

from . import kernels
from .checkpoint import Checkpoint, load_checkpoint
from .network import output_layout, structure_for

_EPS = 1e-7


@dataclass
class Prediction:
    next_facts: np.ndarray  # bool [B, F]
    next_features: np.ndarray  # float32 [B, D]
    p_success: np.ndarray  # float [B]
    u_wm: np.ndarray  # float [B]
    fact_probs: np.ndarray | None = None  # float [B, F]: P(fact true) under the mean prediction
    member_success: np.ndarray | None = None  # [K, B]


def _flush(a: np.ndarray) -> np.ndarray:
    """Subnormal weights (weight decay leaves some) to zero: they slow BLAS down a hundredfold."""
    a = np.ascontiguousarray(a, dtype=np.float32)
    a[np.abs(a) < 1e-30] = 0.0
    return a


class NumpyEnsemble:
    """The ensemble in numpy with pre-extracted, constant-folded weights."""

    SMALL = 4  # batches up to this size take the sparse (gather) input path
    # batches up to this size run the whole prediction in the compiled per-transition loop
    # (:mod:`.kernels`); larger ones use numpy's matrix products for the later layers (measured
    # crossover at 6-8 on the 2-core machine, see docs/world_model.md)
    KERNEL_MAX_BATCH = 6
    # larger batches run in blocks of this many rows: a block's intermediates (5 members x 128
    # rows x 225 probabilities) stay in the 2 MB L2 cache; measured, 128-row blocks are 1.6x
    # faster per row than one 256-row block
    CHUNK = 128

    def __init__(self, ckpt: Checkpoint):
        cfg = self.config = ckpt.config
        self.source = ckpt.source
        self.structure = st = structure_for(cfg)
        self.out = out = output_layout(st)
        K = self.K = cfg.members
        t = ckpt.tensors
        n = len(cfg.hidden) + 1
        norm = ckpt.normaliser
        F, D, A = NUM_FACTS, NUM_FEATURES, NUM_ACTIONS
        G, W, Nb = st.num_groups, st.width, st.num_bits
        self.G, self.W, self.Nb = G, W, Nb
        GW = self.GW = G * W
        NP = self.NP = GW + Nb + 1  # the probability block: categorical | free facts | success
        fd = cfg.features_to_facts
        self.towers = []  # per tower: (H0, later weights, later biases)
        wf_all, wd_all, wa_all = [], [], []
        for prefix in ("", "f"):
            n = sum(1 for k in t if k.startswith(prefix + "weights."))
            w0 = t[prefix + "weights.0"].astype(np.float64)  # [K, in, H0]
            b0 = t[prefix + "biases.0"].astype(np.float64)[:, 0, :]  # [K, H0]
            H0 = w0.shape[2]
            if prefix == "f" or fd:
                wf, wd, wa = w0[:, :F], w0[:, F:F + D], w0[:, F + D:]
                # features enter raw: (f - m) / s folded into the weights and the bias
                b0 = b0 - np.einsum("d,kdh->kh", norm.feat_mean / norm.feat_std, wd)
                wd = wd / norm.feat_std[None, :, None]
            else:
                wf, wa = w0[:, :F], w0[:, F:]
                wd = np.zeros((K, D, H0))
            flat = lambda w: w.transpose(1, 0, 2).reshape(w.shape[1], K * H0)  # noqa: E731
            wf_all.append(flat(wf))
            wd_all.append(flat(wd))
            wa_all.append(flat(wa + b0[:, None, :]))
            ws = [t[f"{prefix}weights.{i}"].astype(np.float64) for i in range(1, n)]
            bs = [t[f"{prefix}biases.{i}"].astype(np.float64) for i in range(1, n)]
            if prefix == "":
                # fold the padding mask into the categorical biases
                bs[-1] = bs[-1].copy()
                bs[-1][:, :, out.cat] += np.where(st.valid, 0.0, -1e4).reshape(-1)
            else:
                # keep the means (drop the log-variance), fold the delta de-standardisation in
                ws[-1] = ws[-1][:, :, :D] * norm.delta_std
                bs[-1] = bs[-1][:, :, :D] * norm.delta_std + norm.delta_mean
            self.towers.append((H0, [w.astype(np.float32) for w in ws], [b.astype(np.float32) for b in bs]))
        self.Hd, self.Hc = self.towers[0][0], self.towers[1][0]
        self.w_fact = np.ascontiguousarray(np.concatenate(wf_all, 1), dtype=np.float32)
        # the features only reach the feature tower unless features_to_facts
        self.feat_cols = slice(0, K * (self.Hd + self.Hc)) if fd else slice(K * self.Hd, K * (self.Hd + self.Hc))
        self.w_feat = np.ascontiguousarray(np.concatenate(wd_all, 1)[:, self.feat_cols], dtype=np.float32)
        self.act_table = np.ascontiguousarray(np.concatenate(wa_all, 1), dtype=np.float32)
        self.H1 = K * (self.Hd + self.Hc)
        self.w_fact, self.w_feat, self.act_table = (_flush(a) for a in (self.w_fact, self.w_feat, self.act_table))
        self.towers = [(H, [_flush(w) for w in ws], [_flush(b) for b in bs]) for H, ws, bs in self.towers]
        # small batches run both towers as one block-diagonal network per member (half the calls;
        # at batch 1 numpy's per-call overhead, not arithmetic, is what costs)
        (Hd, wd_, bd_), (Hc, wc_, bc_) = self.towers
        self.fused = None
        if len(wd_) == len(wc_):
            perm = np.concatenate([np.concatenate([np.arange(k * Hd, (k + 1) * Hd),
                                                   K * Hd + np.arange(k * Hc, (k + 1) * Hc)]) for k in range(K)])
            layers = []
            for wa_, ba_, wb_, bb_ in zip(wd_, bd_, wc_, bc_):
                a_in, a_out = wa_.shape[1:]
                b_in, b_out = wb_.shape[1:]
                w = np.zeros((K, a_in + b_in, a_out + b_out), np.float32)
                w[:, :a_in, :a_out] = wa_
                w[:, a_in:, a_out:] = wb_
                layers.append((w, np.concatenate([ba_, bb_], axis=2)))
            self.fused = (perm, layers)
        # the residual skip, linear in the facts: cat gain_k * onehot(current class) with the none
        # class = 1 - (facts of the group); free facts gain_k * (2 x - 1); success 0
        self.residual = bool(cfg.residual)
        gc = t["gain_cat"].astype(np.float64).reshape(K) if cfg.residual else np.zeros(K)
        gb = t["gain_bit"].astype(np.float64).reshape(K) if cfg.residual else np.zeros(K)
        S = np.zeros((F, NP))
        c = np.zeros(NP)
        for g in range(G):
            for w in range(1, W):
                f = st.table[g, w]
                if f >= 0:
                    S[f, g * W + w] = 1.0
                    S[f, g * W] = -1.0
            c[g * W] = 1.0
        for j, f in enumerate(st.bits):
            S[f, GW + j] = 2.0
            c[GW + j] = -1.0
        gains = np.concatenate([np.repeat(gc[:, None], GW, 1), np.repeat(gb[:, None], Nb + 1, 1)], 1)  # [K, NP]
        skip = S[:, None, :] * gains[None]  # [F, K, NP]
        self.skip_const = (c[None] * gains).astype(np.float32)  # [K, NP]
        # small batches gather the rows of the true facts once for layer 1 and the skip
        self.w_sparse = np.ascontiguousarray(
            np.concatenate([self.w_fact, skip.reshape(F, K * NP).astype(np.float32)], axis=1))
        assert self.towers[0][1][-1].shape[2] == NP
        self.gain_cat = gc.astype(np.float32).reshape(K, 1, 1, 1)
        self.gain_bit = gb.astype(np.float32).reshape(K, 1, 1)
        self._table_safe = np.where(st.table >= 0, st.table, 0).reshape(-1)
        self._table_real = (st.table >= 0).reshape(1, G, W)
        self._bits = st.bits
        self._decode = np.where(st.table >= 0, st.table, F)  # none / padding -> a dummy column
        self._garange = np.arange(G)[None, :]
        self._group_base = (np.arange(G) * W)[None, :]
        self._onesW = np.ones(W, dtype=np.float32)
        self._onesK = np.full((1, K), 1.0 / K, dtype=np.float32)  # the members' mean as a product
        # u_WM weights: every class of a categorical head once, a Bernoulli head's two classes
        # (q and 1 - q have the same variance) twice, padding never
        self._uweight = np.concatenate([st.valid.reshape(-1).astype(np.float32),
                                        np.full(Nb + 1, 2.0, np.float32)])
        # the compiled per-transition loop (:mod:`.kernels`) over the same folded weights
        self.use_kernel = kernels.AVAILABLE
        self._kernel_args = None
        if kernels.AVAILABLE:
            self._kernel_args = (
                self.w_sparse, self.act_table, self.w_feat, int(self.feat_cols.start), int(self.H1), int(K),
                int(self.Hd), int(self.Hc), *kernels.pack_tower(*self.towers[0][1:]),
                *kernels.pack_tower(*self.towers[1][1:]), self.skip_const, bool(self.residual),
                int(G), int(W), self._uweight, np.ascontiguousarray(self._decode), np.ascontiguousarray(self._bits))

    @property
    def num_actions(self) -> int:
        return NUM_ACTIONS

    @staticmethod
    def _tower(h, K, B, H0, ws, bs):
        # a contiguous [K, B, H0] copy: numpy's stacked matmul leaves BLAS for strided operands
        h = np.ascontiguousarray(h.reshape(B, K, H0).transpose(1, 0, 2))
        last = len(ws) - 1
        for i, (w, b) in enumerate(zip(ws, bs)):
            h = np.matmul(h, w)
            h += b
            if i < last:
                np.maximum(h, 0, out=h)
        return h

    def _forward(self, facts: np.ndarray, features: np.ndarray, actions: np.ndarray):
        """(feature-delta means [K, B, D], probability-block logits with the residual [K, B, NP])."""
        B, K, NP, H1 = facts.shape[0], self.K, self.NP, self.H1
        small = B <= self.SMALL
        same = B > 1 and facts.strides[0] == 0  # a broadcast view: every row the same state
        if small:  # a few sparse fact rows: gather the weight rows of the true facts
            r = np.empty((B, self.w_sparse.shape[1]), dtype=np.float32)
            for i in range(B):
                np.add.reduce(self.w_sparse[facts[i]], axis=0, out=r[i])
            h = r[:, :H1] + self.act_table[actions]
        elif same:  # one state, many actions (a planner expansion): the facts' product once
            h = self.act_table[actions]
            h += facts[:1].astype(np.float32) @ self.w_fact
        elif self.use_kernel:  # the true facts' rows summed (compiled), not a dense product
            h = np.empty((B, H1), dtype=np.float32)
            # features and ReLU included; the actions were range-checked by predict
            kernels.first_layer_rows(facts, features, actions, self.w_fact, self.act_table, self.w_feat,
                                     self.feat_cols.start, h)
        else:
            h = facts.astype(np.float32) @ self.w_fact
            h += self.act_table[actions]
        if small or same or not self.use_kernel:
            if features.strides[0] == 0 and B > 1:
                h[:, self.feat_cols] += features[:1] @ self.w_feat
            else:
                h[:, self.feat_cols] += features @ self.w_feat
            np.maximum(h, 0, out=h)
        (Hd, wd, bd), (Hc, wc, bc) = self.towers
        if small and self.fused is not None:
            perm, layers = self.fused
            hh = np.ascontiguousarray(h[:, perm].reshape(B, K, Hd + Hc).transpose(1, 0, 2))
            last = len(layers) - 1
            for i, (w, b) in enumerate(layers):
                hh = np.matmul(hh, w)
                hh += b
                if i < last:
                    np.maximum(hh, 0, out=hh)
            z, mean = hh[:, :, :NP], hh[:, :, NP:]
        else:
            z = self._tower(h[:, :K * Hd], K, B, Hd, wd, bd)  # [K, B, NP]
            mean = self._tower(h[:, K * Hd:], K, B, Hc, wc, bc)  # [K, B, D]
        if not self.residual:
            return mean, z
        if small:
            z += r[:, H1:].reshape(B, K, NP).transpose(1, 0, 2)
            z += self.skip_const[:, None, :]
            return mean, z
        G, W, GW = self.G, self.W, self.GW
        fr = facts[:1] if same else facts  # the skip of one state broadcasts over the actions
        Br = fr.shape[0]
        cur = fr[:, self._table_safe].reshape(Br, G, W)
        cur &= self._table_real
        # the current class of every group (0, the "none" class, when no fact of it is true; the
        # groups are exclusive): its logit gets the gain, as an indexed add (a dense multiply-add
        # over every class cost 0.8 ms at batch 256)
        cls = cur.argmax(axis=2) + self._group_base  # [Br, G]
        if same:
            z[:, :, cls[0]] += self.gain_cat[:, :, 0]
        else:
            z[:, np.arange(B)[:, None], cls] += self.gain_cat[:, :, 0]
        sign = fr[:, self._bits].astype(np.float32)
        sign *= 2.0
        sign -= 1.0
        sign = sign * self.gain_bit  # [K, Br, Nb]
        z[:, :, GW:-1] += sign
        return mean, z

    def predict(self, facts: np.ndarray, features: np.ndarray, actions: np.ndarray,
                details: bool = False) -> Prediction:
        facts = np.asarray(facts, dtype=bool)
        if facts.ndim == 1:
            facts = facts[None]
        B, K, G, W, GW = facts.shape[0], self.K, self.G, self.W, self.GW
        features = np.asarray(features, dtype=np.float32).reshape(B, NUM_FEATURES)
        actions = np.asarray(actions, dtype=np.int64).reshape(-1)
        if actions.shape[0] != B:
            raise ConfigError(f"predict: {B} states but {actions.shape[0]} actions")
        if self.use_kernel and not details and B <= self.KERNEL_MAX_BATCH and not (B > 1 and facts.strides[0] == 0):
            return self._predict_kernel(facts, features, actions)  # checks its actions itself, at no cost
        if B and (actions.min() < 0 or actions.max() >= NUM_ACTIONS):
            raise ConfigError(f"predict: action indices must be in 0..{NUM_ACTIONS - 1}")
        if B > self.CHUNK:
            parts = [self._predict_block(facts[i:i + self.CHUNK], features[i:i + self.CHUNK],
                                         actions[i:i + self.CHUNK], details) for i in range(0, B, self.CHUNK)]
            cat = lambda name, axis=0: (None if getattr(parts[0], name) is None  # noqa: E731
                                        else np.concatenate([getattr(p, name) for p in parts], axis=axis))
            return Prediction(cat("next_facts"), cat("next_features"), cat("p_success"), cat("u_wm"),
                              cat("fact_probs"), cat("member_success", 1))
        return self._predict_block(facts, features, actions, details)

    def _predict_block(self, facts, features, actions, details: bool) -> Prediction:
        B, K, G, W, GW = facts.shape[0], self.K, self.G, self.W, self.GW
        mean, z = self._forward(facts, features, actions)
        # z becomes the members' probabilities in place: softmax per group, sigmoid per free fact
        # exp can neither overflow nor empty a group, and no probability becomes subnormal (x86
        # arithmetic on subnormal floats is a hundred times slower): [-30, 50] keeps every
        # probability above e^-80, and the floor below keeps its square above 1e-36
        np.minimum(z, 50.0, out=z)  # two one-sided ufuncs: np.clip is four times slower
        np.maximum(z, -30.0, out=z)
        np.exp(z, out=z)
        if G:
            zc = z[:, :, :GW].reshape(K, B, G, W)
            s = zc @ self._onesW  # the group sums as a product: numpy's short-axis sums are slow
            np.reciprocal(s, out=s)
            # each group's reciprocal repeated over its W classes: the product then runs along
            # whole rows (a broadcast over the 15-wide class axis is three times slower)
            z[:, :, :GW] *= np.repeat(s, W, axis=2)
        zb = z[:, :, GW:]
        zb /= zb + 1.0
        np.maximum(z, 1e-18, out=z)
        pm = (self._onesK @ z.reshape(K, -1)).reshape(B, self.NP)  # mean over members
        z *= z
        sq = (self._onesK @ z.reshape(K, -1)).reshape(B, self.NP)
        sq -= pm * pm  # the members' variance of every probability
        u = sq @ self._uweight
        nxt = np.zeros((B, NUM_FACTS + 1), dtype=bool)
        if G:
            pmc = pm[:, :GW].reshape(B, G, W)
            nxt[np.arange(B)[:, None], self._decode[self._garange, pmc.argmax(axis=2)]] = True
        nxt[:, self._bits] = pm[:, GW:-1] > 0.5
        next_features = (self._onesK @ mean.reshape(K, -1)).reshape(B, NUM_FEATURES)
        next_features += features
        fact_probs = member_success = None
        if details:
            fact_probs = np.zeros((B, NUM_FACTS + 1), dtype=np.float32)
            if G:
                np.add.at(fact_probs, (slice(None), self._decode.reshape(-1)), pm[:, :GW])
            fact_probs[:, self._bits] = pm[:, GW:-1]
            fact_probs = fact_probs[:, :NUM_FACTS]
            member_success = np.sqrt(z[:, :, -1])
        return Prediction(nxt[:, :NUM_FACTS], next_features, pm[:, -1].astype(np.float64),
                          np.maximum(u, 0.0).astype(np.float64), fact_probs, member_success)

    def _predict_kernel(self, facts, features, actions) -> Prediction:
        B = facts.shape[0]
        nxt = np.empty((B, NUM_FACTS + 1), dtype=bool)  # the last column takes "no fact" classes
        next_features = np.empty((B, NUM_FEATURES), dtype=np.float32)
        p_success = np.empty(B, dtype=np.float64)
        u = np.empty(B, dtype=np.float64)
        bad = kernels.predict_rows(facts, features, actions, *self._kernel_args, nxt, next_features, p_success, u)
        if bad >= 0:
            raise ConfigError(f"predict: action index {int(actions[bad])} out of range; valid: 0..{NUM_ACTIONS - 1}")
        return Prediction(nxt[:, :NUM_FACTS], next_features, p_success, u)


class TorchEnsemble:
    """The same prediction with the torch network under ``torch.inference_mode`` (for comparison)."""

    def __init__(self, ckpt: Checkpoint):
        import torch

        from .network import build_network

        self.torch = torch
        self.config = ckpt.config
        self.net = build_network(ckpt.config)
        # subnormal weights to zero, as the numpy path does (they slow CPU arithmetic down)
        state = {k: torch.from_numpy(_flush(np.array(v))) for k, v in ckpt.tensors.items()}
        state["mask"] = self.net.mask
        self.net.load_state_dict(state, strict=True)
        self.net.eval()
        n = ckpt.normaliser
        self.fm, self.fs = torch.from_numpy(n.feat_mean), torch.from_numpy(n.feat_std)
        self.dm, self.ds = torch.from_numpy(n.delta_mean), torch.from_numpy(n.delta_std)
        st = self.net.structure
        self.table_safe = torch.from_numpy(np.where(st.table >= 0, st.table, 0).reshape(-1))
        self.table_real = torch.from_numpy((st.table >= 0).reshape(1, *st.table.shape))
        self.bits = torch.from_numpy(st.bits)
        self.decode = torch.from_numpy(np.where(st.table >= 0, st.table, NUM_FACTS))
        self.table_valid = torch.from_numpy(st.valid.astype(np.float32))[None]
        self.eye = torch.eye(NUM_ACTIONS)

    @property
    def num_actions(self) -> int:
        return NUM_ACTIONS

    def predict(self, facts, features, actions, details: bool = False) -> Prediction:
        torch = self.torch
        with torch.inference_mode():
            # copies (np.array): a read-only input (a cached state's facts) would otherwise be
            # shared with torch, which warns since it cannot promise not to write it
            f = torch.from_numpy(np.array(facts, dtype=bool, ndmin=2))
            B = f.shape[0]
            x = torch.from_numpy(np.array(features, dtype=np.float32).reshape(B, NUM_FEATURES))
            a = torch.as_tensor(np.asarray(actions, np.int64).reshape(-1))
            ff = f.float()
            inp = torch.cat([ff, (x - self.fm) / self.fs, self.eye[a]], dim=1)
            K = self.config.members
            st = self.net.structure
            G, W = st.num_groups, st.width
            cur = (f[:, self.table_safe].reshape(B, G, W) & self.table_real)
            none = ~cur.any(dim=2, keepdim=True)
            cur = cur.clone()
            cur[..., :1] |= none
            o = self.net(inp.unsqueeze(0).expand(K, B, -1), cur.float(), ff[:, self.bits])
            nxt = torch.zeros(B, NUM_FACTS + 1, dtype=torch.bool)
            u = torch.zeros(B, dtype=torch.float64)
            if G:
                p = torch.softmax(o["cat"].clamp(-30, 50), dim=3).clamp_min(1e-18)
                pm = p.mean(0)
                var = (p * p).mean(0) - pm * pm
                u += (var * self.table_valid).sum((1, 2)).double()
                cls = pm.argmax(2)
                nxt[torch.arange(B)[:, None], self.decode[torch.arange(G)[None], cls]] = True
            q = torch.sigmoid(torch.cat([o["bits"], o["success"].unsqueeze(-1)], -1).clamp(-30, 50)).clamp_min(1e-18)
            qm = q.mean(0)
            u += 2 * ((q * q).mean(0) - qm * qm).sum(1).double()
            nxt[:, self.bits] = qm[:, :-1] > 0.5
            ps = qm[:, -1]
            nf = x + (o["mean"] * self.ds + self.dm).mean(0)
            return Prediction(nxt[:, :NUM_FACTS].numpy(), nf.numpy(), ps.double().numpy(),
                              u.clamp_min(0).numpy())


def _fast_states(facts: np.ndarray, features: np.ndarray) -> list[State]:
    """States from validated arrays without re-checking every row (the planner's hot path)."""
    keys = np.packbits(facts, axis=1)
    facts.setflags(write=False)
    features.setflags(write=False)
    out = []
    new = object.__new__
    setattr_ = object.__setattr__
    for i in range(facts.shape[0]):
        s = new(State)
        setattr_(s, "facts", facts[i])
        setattr_(s, "features", features[i])
        setattr_(s, "_key", keys[i].tobytes())
        out.append(s)
    return out


class EnsembleWorldModel:
    """The planner's ``WorldModel`` over kitchen :class:`State` objects.

    ``step(states, actions) -> (next_states, p_success, u_wm)``; next states are built from the
    predicted facts (argmax per group, threshold 0.5 per free fact) and predicted features.
    """

    def __init__(self, ensemble: NumpyEnsemble | TorchEnsemble):
        self.ensemble = ensemble
        self.num_actions = NUM_ACTIONS
        self.source = getattr(ensemble, "source", "unknown")

    @classmethod
    def load(cls, path=None, backend: str = "numpy") -> "EnsembleWorldModel":
        ckpt = load_checkpoint(path)
        if backend == "numpy":
            return cls(NumpyEnsemble(ckpt))
        if backend == "torch":
            return cls(TorchEnsemble(ckpt))
        from uamcts.errors import UnknownNameError

        raise UnknownNameError("world-model backend", backend, ("numpy", "torch"))

    def predict_states(self, states: Sequence[State], actions) -> Prediction:
        n = len(states)
        if n and all(s is states[0] for s in states):
            facts = np.broadcast_to(states[0].facts, (n, NUM_FACTS))
            feats = np.broadcast_to(states[0].features, (n, NUM_FEATURES))
        else:
            facts = np.stack([s.facts for s in states]) if n else np.zeros((0, NUM_FACTS), bool)
            feats = np.stack([s.features for s in states]) if n else np.zeros((0, NUM_FEATURES), np.float32)
        return self.ensemble.predict(facts, feats, np.asarray(actions, dtype=np.int64))

    def step(self, states: Sequence[State], actions) -> tuple[list[State], np.ndarray, np.ndarray]:
        actions = np.asarray(actions, dtype=np.int64).reshape(-1)
        if len(states) != actions.shape[0]:
            raise ConfigError(f"step: {len(states)} states but {actions.shape[0]} actions")
        if len(actions) and (actions.min() < 0 or actions.max() >= NUM_ACTIONS):
            raise ConfigError(f"step: action indices must be in [0, {NUM_ACTIONS})")
        if not len(states):
            return [], np.zeros(0), np.zeros(0)
        pred = self.predict_states(states, actions)
        nxt = _fast_states(np.ascontiguousarray(pred.next_facts), np.ascontiguousarray(pred.next_features))
        return nxt, pred.p_success, pred.u_wm


def load_world_model(path=None, backend: str = "numpy") -> EnsembleWorldModel:
    """The planner adapter for a checkpoint (the shipped default when ``path`` is None)."""
    return EnsembleWorldModel.load(path, backend)


__all__ = ["EnsembleWorldModel", "NumpyEnsemble", "Prediction", "TorchEnsemble", "load_world_model"]
