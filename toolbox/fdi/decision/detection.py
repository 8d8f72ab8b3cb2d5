"""Residual-based fault detection: the windowed chi-square test of the source (eq. 3.2),
and the helpers every residual test shares (covariances, whitening, crossings, results).

Residuals are arrays of shape ``(n_steps, p)`` (one run) or ``(n_runs, n_steps, p)``
(a batch); sample ``k`` is at time ``t0_s + k * dt_s``.

Windowed test (source ch. 3)
    ``I(k) = sum_{j=k-N+1..k} R(j)' V^-1 R(j)``, chi-square with ``N p`` degrees of
    freedom when ``R`` is zero-mean white Gaussian with covariance ``V``. A fault is
    declared at the first ``k`` (with a full window, at or after the arming time) where
    ``I(k) > eps``, ``eps = chi2.isf(Pf, N p)`` (the upper tail: exact for tiny Pf).
    ``I(k)`` is undefined (NaN) for the first ``N - 1`` samples, where the window is
    not yet full, and for every window holding a NaN sample: a missing sample is not
    evidence, so such a window is not tested (:func:`window_sums`; an infinite sample
    makes its windows +inf); the CUSUM holds its value over a NaN sample.

The sequential chi-square CUSUM is in :mod:`toolbox.fdi.decision.cusum`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Union

import numpy as np

from toolbox.errors import InputError
from toolbox.fdi.decision.windows import window_sums
from toolbox.lazy import lazy_module

stats = lazy_module("scipy.stats")

ArrayLike = Union[np.ndarray, Sequence]

__all__ = [
    "chi2_threshold", "window_samples", "as_residuals", "estimate_covariance",
    "whiten", "windowed_statistic", "window_sums", "first_crossing", "count_alarm_episodes",
    "DetectionResult", "chi2_detect", "disjoint_window_statistic",
]


# --------------------------------------------------------------------------- helpers
def chi2_threshold(pf: float, dof: int) -> float:
    """Threshold ``eps`` with ``P(chi2(dof) > eps) = pf``.

    Parameters
    ----------
    pf : float
        False-alarm probability of one test, in (0, 1).
    dof : int
        Degrees of freedom (``N p`` for the windowed test).
    """
    pf = float(pf)
    if not (0.0 < pf < 1.0) or not np.isfinite(pf):
        raise InputError(f"Pf must lie in (0, 1), got {pf}")
    if int(dof) != dof or int(dof) < 1:
        raise InputError(f"degrees of freedom must be a positive integer, got {dof}")
    # the upper tail directly: 1 - pf rounds to 1 below about 1e-16 (ppf would give inf)
    eps = float(stats.chi2.isf(pf, int(dof)))
    if not np.isfinite(eps):
        raise InputError(f"Pf {pf:g} gives no finite chi-square threshold with {int(dof)} "
                         f"degrees of freedom; choose a larger Pf")
    return eps


def window_samples(window: Optional[int] = None, window_s: Optional[float] = None,
                   dt_s: Optional[float] = None) -> int:
    """Window length in samples, from ``window`` (samples) or ``window_s`` and ``dt_s``.

    With seconds, the window holds ``round(window_s / dt_s)`` samples (so the source's
    "N = 5 seconds" with 30 degrees of freedom and 6 outputs means ``dt_s = 1``).
    """
    if (window is None) == (window_s is None):
        raise InputError("give exactly one of window (samples) or window_s (seconds)")
    if window is not None:
        if int(window) != window or int(window) < 1:
            raise InputError(f"window must be a positive whole number of samples, got {window}")
        return int(window)
    if dt_s is None or not np.isfinite(dt_s) or dt_s <= 0:
        raise InputError(f"window_s needs a positive sample time dt_s, got {dt_s}")
    if not np.isfinite(window_s) or window_s <= 0:
        raise InputError(f"window_s must be positive, got {window_s}")
    n = int(round(window_s / dt_s))
    if n < 1:
        raise InputError(f"window_s = {window_s} s is shorter than one sample of {dt_s} s")
    return n


def as_residuals(residuals: ArrayLike, name: str = "residuals", missing: bool = False) -> np.ndarray:
    """Check and return residuals as a float array ``(n_steps, p)`` or ``(n_runs, n_steps, p)``.

    With ``missing`` NaN samples are let through (the tests take no evidence from them,
    see :func:`window_sums`); infinite values are refused either way."""
    r = np.asarray(residuals, dtype=float)
    if r.ndim not in (2, 3):
        raise InputError(f"{name} must have shape (n_steps, p) or (n_runs, n_steps, p), "
                         f"got shape {r.shape}")
    if r.shape[-1] < 1 or r.shape[-2] < 1:
        raise InputError(f"{name} is empty (shape {r.shape})")
    bad = np.isinf(r) if missing else ~np.isfinite(r)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InputError(f"{name} contain {'infinite' if missing else 'non-finite'} values "
                         f"(first at index {idx})")
    return r


def _check_cov(V: ArrayLike, p: int, name: str = "V", cond_max: float = 1e12) -> np.ndarray:
    V = np.asarray(V, dtype=float)
    if V.shape != (p, p):
        raise InputError(f"{name} must be {p}x{p} to match {p} residual channels, got {V.shape}")
    if not np.all(np.isfinite(V)):
        raise InputError(f"{name} contains non-finite values")
    if not np.allclose(V, V.T, rtol=1e-8, atol=1e-12 * max(1.0, np.abs(V).max())):
        raise InputError(f"{name} is not symmetric")
    w = np.linalg.eigvalsh(V)
    if w[0] <= 0:
        raise InputError(f"{name} is singular or indefinite (smallest eigenvalue {w[0]:.3g})")
    cond = w[-1] / w[0]
    if cond > cond_max:
        raise InputError(f"{name} is ill-conditioned (condition number {cond:.3g} > {cond_max:.3g})")
    return V


def estimate_covariance(fault_free: ArrayLike, *, ddof: int = 1, cond_max: float = 1e10,
                        names: Optional[Sequence[str]] = None) -> np.ndarray:
    """Residual covariance ``V`` from fault-free residuals (pooled over runs and time).

    Parameters
    ----------
    fault_free : array ``(n_steps, p)`` or ``(n_runs, n_steps, p)``
        Residuals of runs without fault.
    ddof : int
        Delta degrees of freedom of the sample covariance.
    cond_max : float
        Largest accepted condition number.
    names : sequence of str, optional
        Channel names used in error messages.

    Raises
    ------
    InputError
        Too few samples, a channel with zero variance, or a singular / ill-conditioned
        covariance (the message names the problem).
    """
    r = as_residuals(fault_free, "fault-free residuals")
    p = r.shape[-1]
    x = r.reshape(-1, p)
    n = x.shape[0]
    names = list(names) if names is not None else [f"channel {i}" for i in range(p)]
    if len(names) != p:
        raise InputError(f"names has {len(names)} entries for {p} residual channels")
    if n - ddof <= p:
        raise InputError(f"{n} fault-free samples are too few to estimate a {p}x{p} covariance")
    V = np.cov(x, rowvar=False, ddof=ddof).reshape(p, p)
    var = np.diag(V)
    scale = max(float(var.max()), np.finfo(float).tiny)
    zero = [names[i] for i in range(p) if var[i] <= 1e-14 * scale or var[i] == 0.0]
    if zero:
        raise InputError(f"singular residual covariance: zero variance in {', '.join(zero)}")
    w = np.linalg.eigvalsh(V)
    cond = w[-1] / w[0] if w[0] > 0 else np.inf
    if w[0] <= 0 or cond > cond_max:
        corr = V / np.sqrt(np.outer(var, var))
        np.fill_diagonal(corr, 0.0)
        i, j = np.unravel_index(np.argmax(np.abs(corr)), corr.shape)
        raise InputError(
            f"singular or ill-conditioned residual covariance (condition number {cond:.3g} > "
            f"{cond_max:.3g}); most correlated pair: {names[i]} and {names[j]} "
            f"(correlation {corr[i, j]:.6f})")
    return V


def whiten(residuals: ArrayLike, V: ArrayLike) -> np.ndarray:
    """Whitened residuals ``z = L^-1 R`` with ``V = L L'`` (same shape as ``residuals``)."""
    r = as_residuals(residuals, missing=True)
    V = _check_cov(V, r.shape[-1])
    L = np.linalg.cholesky(V)
    Linv = np.linalg.inv(L)
    return r @ Linv.T


def _quad(residuals: ArrayLike, V: ArrayLike) -> np.ndarray:
    z = whiten(residuals, V)
    return np.einsum("...i,...i->...", z, z)


def windowed_statistic(residuals: ArrayLike, V: ArrayLike, window: int) -> np.ndarray:
    """``I(k)`` of eq. (3.2) by cumulative sums; NaN where the window is not full.

    Returns an array of shape ``(n_steps,)`` or ``(n_runs, n_steps)``.
    """
    r = as_residuals(residuals, missing=True)
    n_steps = r.shape[-2]
    N = int(window)
    if N < 1:
        raise InputError(f"window must be at least 1 sample, got {window}")
    if N > n_steps:
        raise InputError(f"window of {N} samples is longer than the run ({n_steps} samples)")
    return window_sums(_quad(r, V), N)


def disjoint_window_statistic(residuals: ArrayLike, V: ArrayLike, window: int) -> np.ndarray:
    """The windowed statistic over non-overlapping windows ``[0, N), [N, 2N), ...``.

    Independent chi-square(``N p``) draws when the residual is white: the basis of an exact
    binomial check of the false-alarm probability. Shape ``(..., n_steps // N)``.
    """
    r = as_residuals(residuals, missing=True)
    N = int(window)
    n_steps = r.shape[-2]
    if N < 1 or N > n_steps:
        raise InputError(f"window of {N} samples does not fit a run of {n_steps} samples")
    q = _quad(r, V)
    m = n_steps // N
    return q[..., : m * N].reshape(q.shape[:-1] + (m, N)).sum(axis=-1)


def first_crossing(statistic: np.ndarray, threshold: float, start: int = 0) -> np.ndarray:
    """Index of the first sample ``k >= start`` with ``statistic[k] > threshold`` (-1 if none)."""
    s = np.asarray(statistic, dtype=float)
    above = np.nan_to_num(s, nan=-np.inf) > threshold
    if start > 0:
        above[..., :start] = False
    hit = above.any(axis=-1)
    idx = np.argmax(above, axis=-1)
    return np.where(hit, idx, -1)


def count_alarm_episodes(statistic: np.ndarray, threshold: float, start: int = 0) -> np.ndarray:
    """Number of alarm episodes (up-crossings of ``threshold``) from sample ``start`` on.

    A run of consecutive samples above the threshold counts once; the statistic being
    above the threshold at ``start`` counts as an episode.
    """
    s = np.asarray(statistic, dtype=float)[..., start:]
    above = np.nan_to_num(s, nan=-np.inf) > threshold
    if above.shape[-1] == 0:
        return np.zeros(above.shape[:-1], dtype=int)
    rising = above[..., 1:] & ~above[..., :-1]
    return rising.sum(axis=-1) + above[..., 0].astype(int)


def _times(n_steps: int, dt_s: float, t0_s: float) -> np.ndarray:
    return t0_s + dt_s * np.arange(n_steps)


def _arm_index(arm_time_s: float, dt_s: float, t0_s: float) -> int:
    if not np.isfinite(arm_time_s):
        raise InputError(f"arm_time_s must be finite, got {arm_time_s}")
    return max(0, int(np.ceil((arm_time_s - t0_s) / dt_s - 1e-9)))


def _plot_statistic(stat: np.ndarray, threshold: float, dt_s: float, t0_s: float,
                    det_time, ylabel: str, title: str, ax=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3.5))
    s = np.atleast_2d(stat)
    t = _times(s.shape[-1], dt_s, t0_s)
    for row in s:
        ax.plot(t, row, lw=0.8)
    ax.axhline(threshold, color="k", ls="--", lw=1, label=f"threshold {threshold:.4g}")
    for td in np.atleast_1d(det_time):
        if np.isfinite(td):
            ax.axvline(td, color="r", ls=":", lw=1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="upper left")
    return ax


def _common_to_pandas(stat, threshold, dt_s, t0_s, name):
    import pandas as pd

    s = np.atleast_2d(stat)
    t = _times(s.shape[-1], dt_s, t0_s)
    run = np.repeat(np.arange(s.shape[0]), s.shape[1])
    return pd.DataFrame({"run": run, "time_s": np.tile(t, s.shape[0]), name: s.ravel(),
                         "threshold": threshold, "alarm": np.nan_to_num(s.ravel(), nan=-np.inf) > threshold})


# --------------------------------------------------------------------------- shared
class _StatisticResult:
    """Methods shared by the results of a statistic compared with one threshold.

    Subclasses are frozen dataclasses with ``statistic``, ``threshold``, ``dt_s``, ``t0_s``
    and ``detection_time_s`` fields and a ``_statistic_label`` for the plot's axis.
    """

    _statistic_label = "statistic (-)"

    @property
    def batched(self) -> bool:
        return np.ndim(self.statistic) == 2

    def to_pandas(self):
        """Long table: run, time_s, statistic, threshold, alarm."""
        return _common_to_pandas(self.statistic, self.threshold, self.dt_s, self.t0_s, "statistic")

    def _plot(self, ax, title):
        return _plot_statistic(self.statistic, self.threshold, self.dt_s, self.t0_s,
                               self.detection_time_s, self._statistic_label, title, ax)


def _first_alarm(stat: np.ndarray, threshold: float, arm_time_s: float, dt_s: float,
                 t0_s: float, single_run: bool):
    """``(detected, index, time_s)`` of the first crossing at or after arming."""
    n_steps = stat.shape[-1]
    arm = _arm_index(arm_time_s, dt_s, t0_s)
    if arm >= n_steps:
        raise InputError(f"arm_time_s = {arm_time_s} s is after the end of the run "
                         f"({t0_s + (n_steps - 1) * dt_s:g} s)")
    idx = first_crossing(stat, threshold, arm)
    det = idx >= 0
    tdet = np.where(det, t0_s + dt_s * idx, np.nan)
    if single_run:
        return bool(det), int(idx), float(tdet)
    return det, idx, tdet


# --------------------------------------------------------------------------- chi-square test
@dataclass(frozen=True, eq=False)
class DetectionResult(_StatisticResult):
    """Outcome of the windowed chi-square test.

    Attributes
    ----------
    statistic : ndarray
        ``I(k)``, shape ``(n_steps,)`` or ``(n_runs, n_steps)``; NaN before the window fills.
    threshold : float
        ``eps = chi2.isf(pf, dof)``.
    dof : int
        ``N p``.
    pf : float
        False-alarm probability of one test.
    window : int
        Window length ``N`` in samples.
    dt_s, t0_s, arm_time_s : float
        Sample time, time of sample 0 and arming time (seconds).
    detected : bool or ndarray of bool
        Whether ``I(k) > eps`` at some ``k`` at or after the arming time.
    detection_index : int or ndarray of int
        First such ``k`` (-1 if none).
    detection_time_s : float or ndarray
        ``t0_s + k dt_s`` (NaN if none).
    """

    statistic: np.ndarray
    threshold: float
    dof: int
    pf: float
    window: int
    dt_s: float
    t0_s: float
    arm_time_s: float
    detected: Union[bool, np.ndarray]
    detection_index: Union[int, np.ndarray]
    detection_time_s: Union[float, np.ndarray]

    _statistic_label = "I(k) (-)"

    @property
    def window_s(self) -> float:
        return self.window * self.dt_s

    def alarm_episodes(self, start_time_s: Optional[float] = None) -> Union[int, np.ndarray]:
        """Number of alarm episodes (up-crossings) from ``start_time_s`` (default: arming)."""
        t = self.arm_time_s if start_time_s is None else start_time_s
        n = count_alarm_episodes(self.statistic, self.threshold, _arm_index(t, self.dt_s, self.t0_s))
        return n if self.batched else int(n)

    def summary(self):
        """One row per run: detected, detection_time_s, threshold, dof, window_s, pf."""
        import pandas as pd

        return pd.DataFrame({"detected": np.atleast_1d(self.detected),
                             "detection_time_s": np.atleast_1d(self.detection_time_s),
                             "threshold": self.threshold, "dof": self.dof,
                             "window_s": self.window_s, "pf": self.pf})

    def plot(self, ax=None, title: str = "windowed chi-square statistic"):
        """Plot ``I(k)`` against time with the threshold; returns the axes."""
        return self._plot(ax, title)


def chi2_detect(residuals: ArrayLike, V: ArrayLike, *, dt_s: float, window: Optional[int] = None,
                window_s: Optional[float] = None, pf: float = 0.001, arm_time_s: float = 0.0,
                t0_s: float = 0.0, threshold: Optional[float] = None) -> DetectionResult:
    """Windowed chi-square fault detection (source eq. 3.2-3.3).

    Parameters
    ----------
    residuals : array ``(n_steps, p)`` or ``(n_runs, n_steps, p)``
        Residuals ``R(k)`` (plant minus model, or filter innovations).
    V : array ``(p, p)``
        Residual covariance under no fault (from :func:`estimate_covariance`, or the
        innovation covariance ``S`` of a Kalman filter).
    dt_s : float
        Sample time (s).
    window, window_s : int or float
        Window length ``N`` in samples, or in seconds (exactly one of them).
    pf : float
        False-alarm probability of one test, in (0, 1); the threshold is
        ``chi2.isf(pf, N p)``.
    arm_time_s : float
        Crossings before this time are ignored for ``detected``/``detection_time_s``.
    t0_s : float
        Time of sample 0.
    threshold : float, optional
        ``chi2.isf(pf, N p)`` computed already (a caller that keeps it saves importing
        SciPy's statistics); None: computed here.
    """
    if dt_s is None or not np.isfinite(dt_s) or dt_s <= 0:
        raise InputError(f"dt_s must be a positive sample time, got {dt_s}")
    r = as_residuals(residuals, missing=True)
    N = window_samples(window, window_s, dt_s)
    n_steps, p = r.shape[-2], r.shape[-1]
    if N > n_steps:
        raise InputError(f"window of {N} samples ({N * dt_s:g} s) is longer than the run "
                         f"({n_steps} samples, {n_steps * dt_s:g} s)")
    dof = N * p
    eps = chi2_threshold(pf, dof) if threshold is None else float(threshold)
    stat = windowed_statistic(r, V, N)
    det, idx, tdet = _first_alarm(stat, eps, arm_time_s, dt_s, t0_s, r.ndim == 2)
    return DetectionResult(stat, eps, dof, float(pf), N, float(dt_s), float(t0_s),
                           float(arm_time_s), det, idx, tdet)
