"""Compiled loops (numba) for the ensemble's prediction: the planner's small batches end to end,
and the first layer of large batches.

Why: at batch 1 the numpy path (:class:`~.inference.NumpyEnsemble`) is a few dozen array
operations on vectors of a few hundred floats, and numpy's per-call overhead, not the arithmetic,
is most of its ~130 us. :func:`predict_rows` makes one transition one pass of plain loops over the
same constant-folded weights: the true facts' rows of the first layer are summed (a state has
about 15 true facts of 202), layer inputs that ReLU zeroed are skipped, rows are added four or
eight at a time (a pass is bound by the loads and stores of its output), and the softmax, the
members' mean and variance (u_WM) and the decoding happen in the same pass. The arithmetic is the
numpy path's, in float32, with the same clipping and floors (exp by a polynomial, relative error
below 4e-6); the two paths agree to float rounding (tests/models/test_world_model_kernels.py).

For large batches numpy's matrix products are faster than these loops from about 8 rows on (the
weights are re-read for every row here); there only the first layer, a sum of the true facts'
rows instead of a dense product with all 202, runs here (:func:`first_layer_rows`).

numba is a core dependency; if it cannot be imported (``AVAILABLE`` False) the numpy path serves
every batch.
"""

from __future__ import annotations

import math

import numpy as np

try:  # numba compiles the loop; without it the numpy path serves every batch
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - numba is a core dependency; kept for odd platforms
    AVAILABLE = False

    def njit(*args, **kwargs):  # noqa: D103
        return (lambda f: f) if not args or not callable(args[0]) else args[0]


def pack_tower(weights: list[np.ndarray], biases: list[np.ndarray]):
    """A tower's later layers as numba takes them: a tuple of weights [K, in, out] and a tuple of
    biases [K, out], all C-contiguous float32 (homogeneous tuples index at run time)."""
    ws = tuple(np.ascontiguousarray(w, np.float32) for w in weights)
    bs = tuple(np.ascontiguousarray(b.reshape(b.shape[0], -1), np.float32) for b in biases)
    return ws, bs


_JIT = dict(cache=True, nogil=True, error_model="numpy", fastmath=True)
_LO, _HI, _FLOOR, _ZERO, _ONE = (np.float32(v) for v in (-30.0, 50.0, 1e-18, 0.0, 1.0))


@njit(**_JIT)
def _add_rows(dst, w, rows, scale, n):  # pragma: no cover - compiled
    """``dst[j] += sum_t scale[t] * w[rows[t], j]`` for the first ``n`` listed rows.

    Eight (then four) rows per pass over ``dst``: a pass is bound by its loads and stores of
    ``dst``, so blocking rows keeps ``dst`` in registers longer (four rows measured 3x faster than
    one row per pass, eight a little faster again)."""
    m = dst.shape[0]
    t = 0
    while t + 8 <= n:
        r0, r1, r2, r3 = rows[t], rows[t + 1], rows[t + 2], rows[t + 3]
        r4, r5, r6, r7 = rows[t + 4], rows[t + 5], rows[t + 6], rows[t + 7]
        s0, s1, s2, s3 = scale[t], scale[t + 1], scale[t + 2], scale[t + 3]
        s4, s5, s6, s7 = scale[t + 4], scale[t + 5], scale[t + 6], scale[t + 7]
        for j in range(m):
            dst[j] += ((s0 * w[r0, j] + s1 * w[r1, j]) + (s2 * w[r2, j] + s3 * w[r3, j])
                       + ((s4 * w[r4, j] + s5 * w[r5, j]) + (s6 * w[r6, j] + s7 * w[r7, j])))
        t += 8
    while t + 4 <= n:
        r0, r1, r2, r3 = rows[t], rows[t + 1], rows[t + 2], rows[t + 3]
        s0, s1, s2, s3 = scale[t], scale[t + 1], scale[t + 2], scale[t + 3]
        for j in range(m):
            dst[j] += s0 * w[r0, j] + s1 * w[r1, j] + s2 * w[r2, j] + s3 * w[r3, j]
        t += 4
    while t < n:
        r0, s0 = rows[t], scale[t]
        for j in range(m):
            dst[j] += s0 * w[r0, j]
        t += 1


@njit(**_JIT)
def _nonzero(x, rows, vals):  # pragma: no cover - compiled
    """The indices and values of ``x``'s non-zero entries (ReLU zeroes some); returns how many."""
    n = 0
    for i in range(x.shape[0]):
        if x[i] != 0:
            rows[n] = i
            vals[n] = x[i]
            n += 1
    return n


@njit(**_JIT)
def _member_mlp(x, ws, bs, k, scratch_a, scratch_b, rows, vals):  # pragma: no cover - compiled
    """Member ``k``'s later layers on the input ``x``; ReLU between layers, none after the last.
    Returns a view of the scratch buffer holding the output."""
    n_layers = len(ws)
    src = x
    for layer in range(n_layers):
        w = ws[layer][k]  # [in, out]: the inner loop runs along contiguous rows (vectorised)
        b = bs[layer][k]
        n_out = w.shape[1]
        dst = scratch_a[:n_out] if layer % 2 == 0 else scratch_b[:n_out]
        dst[:] = b
        n = _nonzero(src, rows, vals)
        _add_rows(dst, w, rows, vals, n)
        if layer < n_layers - 1:
            for j in range(n_out):
                dst[j] = max(dst[j], _ZERO)
        src = dst
    return src


@njit(**_JIT)
def _first_layer(facts_row, features_row, action, w_sparse, act_table, w_feat, feat_lo, H1, h, rows, vals):  # pragma: no cover
    """Layer 1 of every member and tower, and the residual skip's columns, into ``h``: the rows
    of the true facts (a state has about 15 of 202), the action's row (the first layer's bias
    folded in), the raw features' product; ReLU on the hidden part."""
    h[:H1] = act_table[action]
    h[H1:] = _ZERO
    n = 0
    for f in range(facts_row.shape[0]):
        if facts_row[f]:
            rows[n] = f
            vals[n] = _ONE
            n += 1
    _add_rows(h, w_sparse, rows, vals, n)
    n = _nonzero(features_row, rows, vals)
    _add_rows(h[feat_lo:feat_lo + w_feat.shape[1]], w_feat, rows, vals, n)
    for c in range(H1):
        h[c] = max(h[c], _ZERO)


@njit(**_JIT)
def first_layer_rows(facts, features, actions, w_fact, act_table, w_feat, feat_lo, h):  # pragma: no cover
    """Layer 1 (after ReLU) of a batch into ``h`` [B, H1], for the numpy path's later layers:
    summing the ~15 true facts' rows is a fifth of the work of the dense product with all 202.
    Returns -1, or the first row whose action index is out of range."""
    for r in range(facts.shape[0]):
        if actions[r] < 0 or actions[r] >= act_table.shape[0]:
            return r
    rows = np.empty(max(w_fact.shape[0], w_feat.shape[0]), np.int64)
    vals = np.empty(rows.shape[0], np.float32)
    H1 = h.shape[1]
    for r in range(facts.shape[0]):
        _first_layer(facts[r], features[r], actions[r], w_fact, act_table, w_feat, feat_lo, H1, h[r], rows, vals)
    return -1


_LOG2E = np.float32(1.4426950408889634)
# 2^n for the integer part of x log2(e), x in [-30, 50] (n in [-44, 73])
_POW2 = np.ldexp(np.float32(1.0), np.arange(-44, 74)).astype(np.float32)
# 2^f on [-0.5, 0.5): the degree-6 Taylor polynomial of exp(f ln 2) (truncation error < 2e-7)
_C = tuple(np.float32(v) for v in (1.0, 0.6931471805599453, 0.2402265069591007, 0.05550410866482158,
                                     0.009618129107628477, 0.0013333558146428443, 0.00015403530393381608))


@njit(inline="always", **{k: v for k, v in _JIT.items() if k != "cache"})
def _exp(x):  # pragma: no cover - compiled
    """exp(x) for x in [-30, 50] without a libm call (a call per element costs more than the
    arithmetic): 2^n from a table times a polynomial for 2^f. Relative error below 4e-6 over the
    range (measured; it comes from rounding x log2(e) to float32), against numpy's 1 ulp."""
    t = x * _LOG2E
    n = math.floor(t + np.float32(0.5))  # f in [-0.5, 0.5), where the polynomial is accurate
    f = t - n
    p = _C[6]
    p = p * f + _C[5]
    p = p * f + _C[4]
    p = p * f + _C[3]
    p = p * f + _C[2]
    p = p * f + _C[1]
    p = p * f + _C[0]
    return p * _POW2[int(n) + 44]


@njit(**_JIT)
def _accumulate_probabilities(z, skip, skip_const_k, residual, G, W, pm, psq):  # pragma: no cover
    """Member logits ``z`` to probabilities (softmax per group, sigmoid per free fact and for
    success, the numpy path's clipping and floor), added to the running sums ``pm`` and ``psq``."""
    NP = z.shape[0]
    GW = G * W
    for c in range(NP):
        v = z[c]
        if residual:
            v += skip[c] + skip_const_k[c]
        z[c] = _exp(min(max(v, _LO), _HI))
    for g in range(G):
        s = _ZERO
        for w in range(W):
            s += z[g * W + w]
        inv = _ONE / s
        for w in range(W):
            z[g * W + w] *= inv
    for c in range(GW, NP):
        z[c] = z[c] / (z[c] + _ONE)
    for c in range(NP):
        p = max(z[c], _FLOOR)
        pm[c] += p
        psq[c] += p * p


@njit(**_JIT)
def predict_rows(facts, features, actions, w_sparse, act_table, w_feat, feat_lo, H1, K, Hd, Hc,
                 d_ws, d_bs, c_ws, c_bs, skip_const, residual, G, W, uweight, decode, bits,
                 out_facts, out_features, out_ps, out_u):  # pragma: no cover - compiled
    """Every transition of the batch; writes next facts (with a dummy last column), next
    features, p_success and u_WM into the ``out_`` arrays. Returns -1, or the first row whose
    action index is out of range (nothing is computed then)."""
    B = facts.shape[0]
    D = features.shape[1]
    NP = G * W + bits.shape[0] + 1
    GW = G * W
    width = 1
    for layer in range(len(d_ws)):
        width = max(width, d_ws[layer].shape[2])
    for layer in range(len(c_ws)):
        width = max(width, c_ws[layer].shape[2])
    h = np.empty(w_sparse.shape[1], np.float32)
    sa = np.empty(width, np.float32)
    sb = np.empty(width, np.float32)
    pm = np.empty(NP, np.float32)
    psq = np.empty(NP, np.float32)
    fm = np.empty(D, np.float32)
    inv_k = _ONE / np.float32(K)
    longest = max(max(w_sparse.shape[0], w_feat.shape[0]), max(H1, width))
    rows = np.empty(longest, np.int64)
    vals = np.empty(longest, np.float32)
    for r in range(B):
        if actions[r] < 0 or actions[r] >= act_table.shape[0]:
            return r
    for r in range(B):
        _first_layer(facts[r], features[r], actions[r], w_sparse, act_table, w_feat, feat_lo, H1, h, rows, vals)
        pm[:] = _ZERO
        psq[:] = _ZERO
        fm[:] = _ZERO
        for k in range(K):
            z = _member_mlp(h[k * Hd:(k + 1) * Hd], d_ws, d_bs, k, sa, sb, rows, vals)
            _accumulate_probabilities(z, h[H1 + k * NP:H1 + (k + 1) * NP], skip_const[k], residual, G, W, pm, psq)
            m = _member_mlp(h[K * Hd + k * Hc:K * Hd + (k + 1) * Hc], c_ws, c_bs, k, sa, sb, rows, vals)
            for c in range(D):
                fm[c] += m[c]
        u = _ZERO
        for c in range(NP):
            mean = pm[c] * inv_k
            pm[c] = mean
            u += (psq[c] * inv_k - mean * mean) * uweight[c]
        out_u[r] = max(u, _ZERO)
        out_ps[r] = pm[NP - 1]
        out_facts[r, :] = False
        for g in range(G):
            best = 0
            for w in range(1, W):
                if pm[g * W + w] > pm[g * W + best]:
                    best = w
            out_facts[r, decode[g, best]] = True
        for j in range(bits.shape[0]):
            out_facts[r, bits[j]] = pm[GW + j] > 0.5
        for c in range(D):
            out_features[r, c] = features[r, c] + fm[c] * inv_k
    return -1


__all__ = ["AVAILABLE", "first_layer_rows", "pack_tower", "predict_rows"]
