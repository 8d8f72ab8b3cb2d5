"""Sequential fault detection: a chi-square CUSUM on whitened residuals.

Residuals are as in :mod:`toolbox.fdi.decision.detection` (``(n_steps, p)`` or
``(n_runs, n_steps, p)``; sample ``k`` at ``t0_s + k * dt_s``); a NaN sample leaves the
statistic where it was.

Sequential test
    Page's CUSUM on the log-likelihood ratio of a covariance inflation of the whitened
    residual ``z = V^{-1/2} R`` from ``I`` to ``rho I`` (``rho > 1``):
    ``l(k) = (1 - 1/rho) q(k) / 2 - p ln(rho) / 2`` with ``q(k) = z(k)' z(k)``,
    ``S(k) = max(0, S(k-1) + l(k))``, alarm when ``S(k) > h``. A mean shift ``d`` of
    ``z`` raises ``E q`` from ``p`` to ``p + |d|^2``, so the test reacts to biases
    (stuck actuators) as well as to noise growth. The threshold ``h`` is set from a
    target mean time between false alarms ``T`` (average run length ``T / dt`` samples)
    by the Brook & Evans (1972) Markov-chain computation of the in-control average run
    length under the white Gaussian null (``q ~ chi2(p)``), exact up to the chain's
    discretisation; Lorden's bound ``ARL0 >= exp(h)`` is returned beside it as a check.
    The null is exact for Kalman-filter innovations; for residuals that are not white,
    the achieved rate differs and should be measured on fault-free runs
    (:func:`~toolbox.fdi.decision.detection.count_alarm_episodes`).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Optional, Tuple, Union

import numpy as np

from toolbox.errors import InputError
from toolbox.fdi.decision.detection import (ArrayLike, _StatisticResult, _first_alarm, _quad,
                                            as_residuals)
from toolbox.lazy import lazy_module

stats = lazy_module("scipy.stats")

__all__ = ["cusum_statistic", "cusum_arl", "cusum_threshold", "CusumResult", "cusum_detect",
           "CUSUM_MAX_ARL_SAMPLES"]


def _cusum_coeffs(p: int, rho: float) -> Tuple[float, float]:
    if not np.isfinite(rho) or rho <= 1.0:
        raise InputError(f"variance_ratio must be > 1, got {rho}")
    a = 0.5 * (1.0 - 1.0 / rho)
    b = 0.5 * p * np.log(rho)
    return a, b


def cusum_statistic(residuals: ArrayLike, V: ArrayLike, variance_ratio: float = 4.0) -> np.ndarray:
    """Page's CUSUM ``S(k)`` of the chi-square log-likelihood ratio (no restart).

    Shape ``(n_steps,)`` or ``(n_runs, n_steps)``; ``S(-1) = 0``.
    """
    q = _quad(residuals, V)
    p = np.asarray(residuals).shape[-1]
    a, b = _cusum_coeffs(p, float(variance_ratio))
    # a NaN sample is not evidence: it leaves S where it was
    llr = np.where(np.isnan(q), 0.0, a * q - b)
    # S(k) = C(k) - min(0, min_{j<=k} C(j)) with C the cumulative sum of the increments
    csum = np.cumsum(llr, axis=-1)
    return csum - np.minimum(np.minimum.accumulate(csum, axis=-1), 0.0)


#: the longest in-control average run length (samples) :func:`cusum_threshold` solves for:
#: the chain's linear solve loses about ``ARL * 1e-16`` in relative accuracy (measured
#: against a formulation without cancellation: 1e-4 at 7e11 samples, 1e-2 at 1e14), so up
#: to 1e13 the threshold is within about 1e-3 of its exact value
CUSUM_MAX_ARL_SAMPLES = 1e13


def cusum_arl(h: float, p: int, variance_ratio: float = 4.0, n_states: int = 400) -> float:
    """In-control average run length (samples) of the chi-square CUSUM with threshold ``h``.

    Brook & Evans Markov chain: state 0 is ``S = 0``; ``(0, h]`` is cut into
    ``n_states`` cells represented by their midpoints; increments are
    ``a q - b`` with ``q ~ chi2(p)`` (white Gaussian residual). Returns the expected
    number of samples to the first ``S > h`` starting from ``S = 0``.
    """
    if not np.isfinite(h) or h <= 0:
        raise InputError(f"CUSUM threshold h must be positive, got {h}")
    a, b = _cusum_coeffs(int(p), float(variance_ratio))
    m = int(n_states)
    w = h / m
    edges = w * np.arange(m + 1)                     # cell j = (edges[j], edges[j+1]]
    starts = np.concatenate([[0.0], 0.5 * (edges[:-1] + edges[1:])])   # state values

    def cdf(x):  # P(a q - b <= x)
        return stats.chi2.cdf((x + b) / a, p)

    # P(next S <= e) from each start state = cdf(e - s); S' = max(0, s + X)
    Fe = cdf(edges[None, :] - starts[:, None])       # (m+1, m+1)
    P = np.empty((m + 1, m + 1))
    P[:, 0] = Fe[:, 0]                                # S' = 0  <=> s + X <= 0
    P[:, 1:] = np.diff(Fe, axis=1)                    # S' in cell j
    arl = np.linalg.solve(np.eye(m + 1) - P, np.ones(m + 1))
    return float(arl[0])


def cusum_threshold(mtbfa_s: float, dt_s: float, p: int, variance_ratio: float = 4.0,
                    n_states: int = 400) -> Tuple[float, float]:
    """CUSUM threshold ``h`` giving a mean time between false alarms ``mtbfa_s``.

    Solves ``cusum_arl(h) = mtbfa_s / dt_s`` (Brook & Evans chain under the white
    Gaussian null). Returns ``(h, lorden_h)`` where ``lorden_h = ln(mtbfa_s / dt_s)`` is
    the threshold from Lorden's bound ``ARL0 >= exp(h)`` (conservative). Cached.
    """
    return _cusum_threshold(float(mtbfa_s), float(dt_s), int(p), float(variance_ratio), int(n_states))


@functools.lru_cache(maxsize=64)
def _cusum_threshold(mtbfa_s: float, dt_s: float, p: int, variance_ratio: float,
                     n_states: int) -> Tuple[float, float]:
    from scipy.optimize import brentq

    if not np.isfinite(mtbfa_s) or mtbfa_s <= 0 or not np.isfinite(dt_s) or dt_s <= 0:
        raise InputError(f"mtbfa_s and dt_s must be positive, got {mtbfa_s}, {dt_s}")
    target = mtbfa_s / dt_s
    if target <= 1.5:
        raise InputError(f"target mean time between false alarms {mtbfa_s} s is not longer "
                         f"than the sample time {dt_s} s")
    if target > CUSUM_MAX_ARL_SAMPLES:
        raise InputError(
            f"a mean time between false alarms of {mtbfa_s:.3g} s at {dt_s:g} s samples is "
            f"{target:.3g} samples; the CUSUM threshold is computed (Brook & Evans chain, "
            f"double precision) up to {CUSUM_MAX_ARL_SAMPLES:.0e} samples, i.e. a budget of at "
            f"least {3600.0 / (CUSUM_MAX_ARL_SAMPLES * dt_s):.3g} false alarms per hour at this "
            f"sample time")
    lorden = float(np.log(target))

    def f(lh):
        arl = cusum_arl(np.exp(lh), p, variance_ratio, n_states)
        if not (np.isfinite(arl) and arl > 0):   # cannot happen below the limit; stay safe
            raise InputError(f"the CUSUM's average run length is not resolved at h = "
                             f"{np.exp(lh):.4g}")
        return np.log(arl) - np.log(target)

    # Lorden: ARL0 >= exp(h), so h = ln(target) brackets the root from above
    lo, hi = np.log(1e-3), np.log(max(lorden, 1.0))
    while f(hi) < 0:
        hi += np.log(1.25)
        if hi > np.log(1e4):
            raise InputError(f"no CUSUM threshold reaches an average run length of {target:.3g} samples")
    if f(lo) > 0:
        return float(np.exp(lo)), lorden
    return float(np.exp(brentq(f, lo, hi, xtol=1e-10))), lorden


@dataclass(frozen=True, eq=False)
class CusumResult(_StatisticResult):
    """Outcome of the sequential chi-square CUSUM (see module docstring)."""

    statistic: np.ndarray
    threshold: float
    lorden_threshold: float
    variance_ratio: float
    mtbfa_s: float
    dof: int
    dt_s: float
    t0_s: float
    arm_time_s: float
    detected: Union[bool, np.ndarray]
    detection_index: Union[int, np.ndarray]
    detection_time_s: Union[float, np.ndarray]

    _statistic_label = "S(k) (-)"

    def plot(self, ax=None, title: str = "chi-square CUSUM"):
        """Plot ``S(k)`` against time with the threshold; returns the axes."""
        return self._plot(ax, title)


def cusum_detect(residuals: ArrayLike, V: ArrayLike, *, dt_s: float, mtbfa_s: float = 3600.0,
                 variance_ratio: float = 4.0, arm_time_s: float = 0.0, t0_s: float = 0.0,
                 threshold: Optional[float] = None) -> CusumResult:
    """Sequential chi-square CUSUM with threshold from a mean time between false alarms.

    Parameters
    ----------
    residuals, V, dt_s, arm_time_s, t0_s
        As in :func:`~toolbox.fdi.decision.detection.chi2_detect`.
    mtbfa_s : float
        Target mean time between false alarms (s) under the white Gaussian null.
    variance_ratio : float
        Covariance inflation ``rho > 1`` the test is tuned to.
    threshold : float, optional
        Use this ``h`` instead (e.g. calibrated on fault-free runs).
    """
    if dt_s is None or not np.isfinite(dt_s) or dt_s <= 0:
        raise InputError(f"dt_s must be a positive sample time, got {dt_s}")
    r = as_residuals(residuals, missing=True)
    p = r.shape[-1]
    h, lorden = cusum_threshold(mtbfa_s, dt_s, p, variance_ratio)
    if threshold is not None:
        if not np.isfinite(threshold) or threshold <= 0:
            raise InputError(f"CUSUM threshold must be positive, got {threshold}")
        h = float(threshold)
    stat = cusum_statistic(r, V, variance_ratio)
    det, idx, tdet = _first_alarm(stat, h, arm_time_s, dt_s, t0_s, r.ndim == 2)
    return CusumResult(stat, h, lorden, float(variance_ratio), float(mtbfa_s), p, float(dt_s),
                       float(t0_s), float(arm_time_s), det, idx, tdet)
