"""Sums over sliding windows of per-sample statistics, with the rule for samples that are
missing (NaN) or overflowed (inf); the window chi-square of :mod:`toolbox.fdi.decision.detection`
and :class:`toolbox.fdi.decision.rules.Decision` both use it."""
from __future__ import annotations

import numpy as np

__all__ = ["window_sums"]


def window_sums(q: np.ndarray, window: int) -> np.ndarray:
    """Sums of ``q`` (non-negative per-sample statistics, e.g. ``z'z``) over the last
    ``window`` samples, along the last axis.

    NaN where the window is not yet full, and where it holds a NaN sample: a NaN sample
    (a signal a source does not have, a run cut where it left the aerodynamic data) is
    not evidence, neither of a fault nor of its absence, so a window that holds one is not
    tested; windows clear of it are tested again. An infinite sample (a residual that
    overflowed) is overwhelming evidence: its windows sum to +inf.
    """
    q = np.asarray(q, float)
    N = int(window)
    out = np.full(q.shape, np.nan)
    if N > q.shape[-1]:
        return out
    nan, inf = np.isnan(q), np.isinf(q)
    c = np.cumsum(np.where(nan | inf, 0.0, q), axis=-1)
    out[..., N - 1] = c[..., N - 1]
    out[..., N:] = c[..., N:] - c[..., :-N]
    for mask, value in ((inf, np.inf), (nan, np.nan)):      # NaN wins over inf
        if mask.any():
            out[_windows_holding(mask, N)] = value
    return out


def _windows_holding(mask: np.ndarray, N: int) -> np.ndarray:
    """Where the window of ``N`` samples ending at each sample holds a ``mask`` sample."""
    nb = np.cumsum(mask, axis=-1)
    held = np.zeros(mask.shape, dtype=bool)
    held[..., N - 1] = nb[..., N - 1] > 0
    held[..., N:] = (nb[..., N:] - nb[..., :-N]) > 0
    return held
