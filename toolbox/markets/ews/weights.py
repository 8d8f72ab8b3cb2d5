"""EWS stage 3: the composite index and its weights (source, 1/NSR, or a linear
programme on a hinge surrogate of the Alessi-Detken loss)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from toolbox.errors import FitError, InputError
from toolbox.markets.ews.panel import WEIGHTINGS
from toolbox.markets.ews.signals import GridMetrics


# ============================================================================ composite
@dataclass(frozen=True)
class CompositeOptions:
    """Composite index (6.1).

    Parameters
    ----------
    weights : {"source", "nsr", "optimised"}
        ``source``: share of crashes detected, normalised; ``nsr``: 1/NSR (KLR),
        normalised, with NSR floored at ``nsr_floor``; ``optimised``: the LP of
        :func:`optimise_weights`.
    threshold : float
        Warning when the index exceeds it (0.3 in the source).
    max_nsr : float
        Components are the indicators with NSR below this (1 in the source).
    mu : float
        Preference weight of missed crashes in the usefulness / the LP loss.
    margin : float
        Hinge margin of the LP surrogate.
    """
    weights: str = "source"
    threshold: float = 0.3
    max_nsr: float = 1.0
    nsr_floor: float = 0.05
    mu: float = 0.5
    margin: float = 0.1

    def __post_init__(self):
        if self.weights not in WEIGHTINGS:
            raise InputError(f"weights must be one of {', '.join(WEIGHTINGS)}, got {self.weights!r}")
        if not 0.0 <= self.threshold < 1.0:
            raise InputError(f"composite threshold must be in [0, 1), got {self.threshold}")
        if not 0.0 < self.mu < 1.0:
            raise InputError(f"mu must be in (0, 1), got {self.mu}")
        if self.nsr_floor <= 0 or self.margin < 0 or self.max_nsr <= 0:
            raise InputError("nsr_floor and max_nsr must be > 0 and margin >= 0")


def composite_index(signals: np.ndarray, weights: np.ndarray, renormalise: bool = True) -> np.ndarray:
    """The composite (6.1) per month.

    ``renormalise=True``: ``I_t = sum_i w_i c_it / sum_i w_i [c_it observed]`` over the
    components observed in month ``t`` (NaN if none with positive weight is), the
    source's reading. ``renormalise=False``: ``I_t = sum_i w_i c_it`` with a missing
    component counted as not signalling (linear in ``w``: used with optimised weights).
    """
    S = np.atleast_2d(np.asarray(signals, dtype=float))
    w = np.asarray(weights, dtype=float)
    if S.shape[1] != len(w):
        raise InputError(f"{S.shape[1]} signal columns but {len(w)} weights")
    avail = np.isfinite(S)
    num = np.nan_to_num(S) @ w
    if not renormalise:
        return num
    den = avail @ w
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)
    return out


def optimise_weights(signals: np.ndarray, y: np.ndarray, threshold: float = 0.3,
                     mu: float = 0.5, margin: float = 0.1) -> np.ndarray:
    """Weights ``w >= 0, sum w = 1`` minimising a hinge surrogate of the Alessi-Detken loss.

    The LP (solved by HiGHS through :func:`scipy.optimize.linprog`)::

        min  mu/N+ sum_{t: y=1} s_t + (1-mu)/N- sum_{t: y=0} s_t
        s.t. sum_i w_i c_it + s_t >= threshold + margin     (y_t = 1)
             sum_i w_i c_it - s_t <= threshold - margin     (y_t = 0)
             sum_i w_i = 1,  w >= 0,  s >= 0

    with ``c_it`` the 0/1 signal (0 where the component is missing, as in
    ``composite_index(..., renormalise=False)``): a crash-window month is pushed above
    ``threshold + margin`` and a calm month below ``threshold - margin``; ``s`` are the
    hinge slacks. Only the months given (training months) enter.
    """
    from scipy.optimize import linprog

    S = np.atleast_2d(np.asarray(signals, dtype=float))
    y = np.asarray(y, dtype=float)
    keep = np.isfinite(y) & np.isfinite(S).any(axis=1)
    S, y = S[keep], y[keep]
    n = S.shape[1]
    if n == 0:
        raise FitError("no components to weight")
    if n == 1:
        return np.ones(1)
    pos, neg = y == 1, y == 0
    npos, nneg = int(pos.sum()), int(neg.sum())
    if npos == 0 or nneg == 0:
        raise FitError(f"weight optimisation needs months before and away from crashes (have {npos} and {nneg})")
    c = np.nan_to_num(S)
    T = len(y)
    cost = np.r_[np.zeros(n), np.where(pos, mu / npos, (1 - mu) / nneg)]
    rows_pos = -c[pos]
    rows_neg = c[neg]
    A_ub = np.zeros((T, n + T))
    A_ub[:npos, :n] = rows_pos
    A_ub[npos:, :n] = rows_neg
    ip, ineg = np.flatnonzero(pos), np.flatnonzero(neg)
    A_ub[np.arange(npos), n + ip] = -1.0
    A_ub[npos + np.arange(nneg), n + ineg] = -1.0
    A_eq = np.r_[np.ones(n), np.zeros(T)][None, :]
    b_ub = np.r_[np.full(npos, -(threshold + margin)), np.full(nneg, threshold - margin)]
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=[1.0],
                  bounds=[(0, None)] * (n + T), method="highs")
    if res.status != 0:
        raise FitError(f"weight LP failed: {res.message}")
    w = np.clip(res.x[:n], 0.0, None)
    return w / w.sum()


def fit_weights(signals: np.ndarray, y: np.ndarray, metrics: Sequence[GridMetrics],
                options: CompositeOptions) -> np.ndarray:
    """Weights over all indicators (0 for those that are not components)."""
    n = len(metrics)
    w = np.zeros(n)
    comp = [i for i, m in enumerate(metrics) if np.isfinite(m.nsr) and m.nsr < options.max_nsr and m.A > 0]
    if not comp:
        return w
    if options.weights == "source":
        raw = np.array([metrics[i].crashes_detected / metrics[i].total_crashes if metrics[i].total_crashes else 0.0
                        for i in comp])
    elif options.weights == "nsr":
        raw = np.array([1.0 / max(metrics[i].nsr, options.nsr_floor) for i in comp])
    else:
        raw = optimise_weights(np.asarray(signals)[:, comp], y, options.threshold, options.mu, options.margin)
    if raw.sum() <= 0:
        raw = np.ones(len(comp))
    w[comp] = raw / raw.sum()
    return w


