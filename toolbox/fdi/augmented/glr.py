"""Matched (generalised likelihood ratio) tests on the surfaces' fault signatures.

The window chi-square sums every innovation direction of a window: ``9 N`` degrees of
freedom for a window of ``N`` steps, most of them noise for a given fault. A surface
fault has a known shape in the whitened innovations: a change of the surface's position
``u`` from step ``j`` on leaves ``s(k - j) u`` (the step signature, the sum of the
designer's model's impulse responses, :meth:`AugmentedFilter.impulse_responses`),
including what the filter's disturbance and bias states take of it - the signature
decays as they absorb the fault, but its first part is there whatever the filter's
gains do next. For each surface and an onset ``M`` steps back, the likelihood ratio of
a step of unknown size against no fault is

    ``g = (s' z)^2 / (s' s)``

(chi-square with one degree of freedom for white innovations): one direction instead of
``9 N``, so a fault the chi-square's window shows at a fifth of its threshold's excess
can cross this one. The statistic at step ``k`` is the largest over the three surfaces
of ``g`` for the onset ``k - M + 1`` (a fault beginning there is tested when its
``M``-step signature is complete). Nothing is trained on faults: the signatures come
from the model; the thresholds from the fault-free flights' tail, like the
chi-square's.
"""
from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from toolbox.errors import InputError

__all__ = ["step_templates", "glr_statistic", "fault_free_profile", "stuck_onsets"]


def step_templates(bank: np.ndarray, M: int, inputs=(0, 1, 2)) -> np.ndarray:
    """Step signatures ``(B, 2, len(inputs), M, 9)`` from a signature bank ``(B, 2, 12,
    lags, 9)`` (impulse responses at ``B`` points of the run, for an impulse at a step
    of parity 0 or 1): a unit step from a step of parity ``p`` gives, ``l`` steps on,
    ``sum_{m <= l} h[(p + m) % 2][l - m]``."""
    bank = np.asarray(bank, float)
    M = int(M)
    if M < 1 or M > bank.shape[3]:
        raise InputError(f"a step signature of {M} steps needs that many lags, the bank "
                         f"has {bank.shape[3]}")
    inputs = list(inputs)
    B = bank.shape[0]
    out = np.zeros((B, 2, len(inputs), M, bank.shape[4]))
    for p in (0, 1):
        for m in range(M):
            h = bank[:, (p + m) % 2][:, inputs, :M - m]          # (B, nin, M - m, 9)
            out[:, p, :, m:] += h
    return out


def glr_statistic(z: np.ndarray, templates: np.ndarray, bank_steps: np.ndarray,
                  valid: np.ndarray = None) -> np.ndarray:
    """The matched statistic ``(runs, n)`` of whitened innovations ``z`` (runs, n, 9;
    NaN where a run is lost): at step ``k`` the largest over the templates' inputs of
    ``(s' z)^2 / (s' s)`` for a step beginning at ``k - M + 1`` (``M`` the templates'
    length), the template of the bank point at or before the onset; NaN before ``M - 1``
    steps and where ``valid`` (runs, n) is False."""
    z = np.asarray(z, float)
    runs, n, ns = z.shape
    B, _, nin, M, _ = templates.shape
    out = np.full((runs, n), np.nan)
    if M > n:
        return out
    zz = np.nan_to_num(z, nan=0.0)
    norm = np.sqrt(np.maximum((templates ** 2).sum(axis=(3, 4)), 1e-300))
    # (B, 2, nin, 9, M): the windows' layout (signal, lag), unit norm
    Tn = np.swapaxes(templates / norm[..., None, None], 3, 4).reshape(B, 2, nin, ns * M)
    steps = np.asarray(bank_steps, int)
    last = n - M + 1                                 # onsets 0 .. last - 1
    for b in range(B):
        j0 = 0 if b == 0 else int(steps[b])
        j1 = last if b + 1 >= B else min(int(steps[b + 1]), last)
        if j1 <= j0:
            continue
        win = sliding_window_view(zz[:, j0:j1 + M - 1], M, axis=1)   # (runs, j, 9, M)
        for p in (0, 1):
            o = (p - j0) % 2
            w = win[:, o::2]
            cnt = w.shape[1]
            if not cnt:
                continue
            proj = w.reshape(runs * cnt, ns * M) @ Tn[b, p].T         # (runs*cnt, nin)
            g = (proj ** 2).max(axis=1).reshape(runs, cnt)
            js = np.arange(j0 + o, j1, 2)
            out[:, js + M - 1] = g
    if valid is not None:
        out[~np.asarray(valid, bool)] = np.nan
    out[~np.isfinite(z).all(axis=2)] = np.nan
    return out


def fault_free_profile(statistics, width: int, quantile: float = 0.95) -> np.ndarray:
    """How much larger than elsewhere in the run a statistic runs at each step on
    fault-free flights ``(n,)``, >= 1: the flights' ``quantile`` at each step, the
    largest within ``width`` steps either side (the FCS's own manoeuvres begin at the
    same time of every run of a campaign; the designer's model misses part of what they
    do, and that part lies along the surfaces' signatures), over its median along the
    run. A statistic divided by it has one tail along the run, so one threshold holds
    in the manoeuvres and between them. ``statistics``: a list of ``(n,)`` runs."""
    X = np.stack([np.asarray(s, float) for s in statistics])
    n = X.shape[1]
    ok = np.isfinite(X)
    q = np.full(n, np.nan)
    cols = ok.sum(axis=0) >= max(10, int(np.ceil(1.0 / (1.0 - quantile))))
    if cols.any():
        q[cols] = np.nanquantile(X[:, cols], quantile, axis=0)
    if not np.isfinite(q).any():
        return np.ones(n)
    med = float(np.nanmedian(q))
    q = np.where(np.isfinite(q), q, med)
    w = max(0, int(width))
    padded = np.pad(q, w, mode="edge")
    peak = sliding_window_view(padded, 2 * w + 1).max(axis=1)
    return np.maximum(peak / max(med, 1e-300), 1.0)


def stuck_onsets(raw: np.ndarray, fresh: np.ndarray, n_valid: np.ndarray, repeats: int
                 ) -> tuple:
    """Where a sensor stops moving: per run the first step ``(runs,)`` (-1: none) at
    which one signal's fresh samples have been exactly equal ``repeats`` times running,
    and that signal's index (-1: none). A live unit's samples carry the specification's
    noise: two fresh samples exactly equal do not happen; a stuck unit's are all equal.
    ``raw`` (runs, n, 9) the measurements, ``fresh`` (n, 9) the steps each signal
    updates at, ``n_valid`` (runs,) the steps a run was flown for."""
    raw = np.asarray(raw, float)
    runs, n, ns = raw.shape
    K = max(1, int(repeats))
    first = np.full(runs, np.iinfo(np.int64).max)
    which = np.full(runs, -1)
    for c in range(ns):
        idx = np.flatnonzero(fresh[:n, c])
        if idx.size <= K:
            continue
        v = raw[:, idx, c]
        eq = (v[:, 1:] == v[:, :-1]) & np.isfinite(v[:, 1:])
        cs = np.cumsum(np.c_[np.zeros(runs, int), eq.astype(int)], axis=1)
        full = (cs[:, K:] - cs[:, :-K]) == K              # K equalities ending at j + K
        steps = idx[K:][None, :]
        hit = full & (steps < np.asarray(n_valid, int)[:, None])
        any_ = hit.any(axis=1)
        k = np.where(any_, steps[0, np.argmax(hit, axis=1)], np.iinfo(np.int64).max)
        better = k < first
        first = np.where(better, k, first)
        which = np.where(better, c, which)
    first = np.where(which >= 0, first, -1)
    return first, which
