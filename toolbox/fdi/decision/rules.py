"""Decision rules with thresholds a user can state: false alarms per flight hour.

One API for three rules on (whitened) residuals sampled every ``dt_s`` seconds::

    d = Decision(rule="chi2", false_alarms_per_hour=0.1, dt_s=0.1, window=5)
    d.threshold(n_channels=6)          # from the residual's law, no simulation
    res = d.detect(innovations, V=S)   # alarm times per run

Missing samples: a residual sample that is NaN is not evidence. The chi2 rule does not
test a window that holds one, the GLR uses only windows clear of it (and does not test at
the sample itself), the CUSUM holds its value over it. An infinite sample (an overflow)
is overwhelming evidence: the statistics are +inf there.

A *false alarm* is an alarm episode: the start of a stretch of tests above the threshold
(for the CUSUM, which restarts at zero after every alarm, each alarm). Budgets are rates of
episodes per hour of fault-free flight under the white Gaussian null (Kalman innovations
with their covariance ``S``; for other residuals measure the rate on fault-free runs).

``"chi2"`` (windowed chi-square, window ``N`` samples, tested every ``m`` samples)
    With ``I(k)`` the sum of ``q = z'z`` over the last ``N`` samples, two successive tests
    share ``N - m`` samples: ``I(k) = C + In``, ``I(k - m) = C + Out`` with ``C``, ``In``,
    ``Out`` independent chi-square of ``(N - m) p``, ``m p``, ``m p`` degrees of freedom.
    The probability that a test starts an episode is then exactly
    ``u(eta) = P(C + In > eta >= C + Out) = int_0^eta f_C(c) Sf_In(eta - c) F_Out(eta - c) dc``
    (one-dimensional quadrature, absolute tolerance zero so small probabilities keep their
    relative precision; for ``m >= N``: ``u = Sf (1 - Sf)``). The rate per hour is
    ``u(eta) * 3600 / (m dt)``; ``eta`` solves rate = budget (Brent on ``log u``, bracketed
    above by ``chi2.isf(target, N p)`` since ``u <= P(I > eta)``). This is exact for white
    Gaussian residuals in steady state, not an approximation; holding ``P(I > eta)`` per test
    instead over-counts by the mean episode length (``threshold_per_test``, for comparison).
``"cusum"``
    The chi-square CUSUM of :mod:`toolbox.fdi.decision.detection` (covariance inflation
    ``variance_ratio``), restarted at zero after each alarm, so alarms form a renewal
    process with mean spacing ARL0: ``h`` solves ``ARL0(h) dt = 3600 / budget`` by the
    Brook & Evans chain (:func:`toolbox.fdi.decision.cusum.cusum_threshold`).
``"glr"`` (window-limited GLR for a mean shift of unknown size and direction)
    ``g(k) = max_{1 <= w <= M} |sum_{i=k-w+1..k} z_i|^2 / (2 w)`` (over the windows that
    hold no NaN sample; NaN at a NaN sample); each term is
    ``chi2(p) / 2`` under the null, so ``P(g(k) > h) <= M chi2.sf(2 h, p)`` (Bonferroni over
    window lengths) and the episode rate is at most ``M chi2.sf(2h, p) 3600 / dt``. The
    threshold holds this *upper bound* to the budget: the achieved rate is lower (measured
    by Monte Carlo in the tests).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.lazy import lazy_module

integrate = lazy_module("scipy.integrate")
optimize = lazy_module("scipy.optimize")
stats = lazy_module("scipy.stats")

__all__ = ["RULES", "Decision", "DecisionResult", "chi2_upcrossing_probability",
           "chi2_rate_threshold", "chi2_false_alarms_per_hour", "glr_statistic", "glr_threshold", "poisson_rate_interval",
           "alarm_episode_starts"]

RULES = ("chi2", "cusum", "glr")
_HOUR_S = 3600.0


def chi2_upcrossing_probability(eta: float, window: int, stride: int, p: int) -> float:
    """Probability that a test of the windowed chi-square statistic starts an episode.

    ``P(I(k) > eta >= I(k - stride))`` for white Gaussian residuals with identity covariance,
    ``window`` samples per window and ``p`` channels (see the module docstring).
    """
    N, m, p = int(window), int(stride), int(p)
    if eta <= 0:
        return float(stats.chi2.sf(eta, N * p) * 0.0)
    if m >= N:
        sf = stats.chi2.sf(eta, N * p)
        return float(sf * (1.0 - sf))
    dC, dI = (N - m) * p, m * p

    def f(c):
        return stats.chi2.pdf(c, dC) * stats.chi2.sf(eta - c, dI) * stats.chi2.cdf(eta - c, dI)

    val, _ = integrate.quad(f, 0.0, eta, epsabs=0.0, epsrel=1e-10, limit=200,
                            points=[max(eta - 3.0 * dI, 0.0), eta - 0.5 * dI if eta > dI else eta / 2])
    return float(val)


def _check_budget(false_alarms_per_hour: float) -> float:
    r = float(false_alarms_per_hour)
    if not np.isfinite(r) or r <= 0:
        raise InputError(f"false-alarm budget must be a positive rate per hour, got "
                         f"{false_alarms_per_hour}")
    return r


#: the smallest probability per test a threshold is solved for (double precision's
#: normal range ends near 2.2e-308; the tail integrals need some room above it)
MIN_TEST_PROBABILITY = 1e-300


def _check_target(target: float, budget: float, tests_per_s: float = None) -> None:
    """A probability per test a threshold can be solved for (one line naming the limit)."""
    if target >= 0.2:
        at = f" at {tests_per_s:g} tests per second" if tests_per_s else " at this rate"
        raise InputError(f"a budget of {budget:g} false alarms per hour{at} is not a small "
                         f"probability per test ({target:.3g})")
    if not target >= MIN_TEST_PROBABILITY:
        raise InputError(f"a budget of {budget:g} false alarms per hour is {target:.3g} per test, "
                         f"below the smallest probability per test a threshold is computed for "
                         f"({MIN_TEST_PROBABILITY:g})")


@functools.lru_cache(maxsize=256)
def chi2_rate_threshold(false_alarms_per_hour: float, dt_s: float, window: int, stride: int,
                        p: int) -> float:
    """Threshold ``eta`` of the windowed chi-square test for a rate of episodes per hour."""
    r = _check_budget(false_alarms_per_hour)
    target = r * stride * dt_s / _HOUR_S          # episode starts per test
    _check_target(target, r, 1.0 / (stride * dt_s))
    dof = window * p
    hi = float(stats.chi2.isf(target, dof))
    g = lambda eta: np.log(chi2_upcrossing_probability(eta, window, stride, p)) - np.log(target)  # noqa: E731
    if g(hi) > 0:  # cannot happen (u <= sf), but stay safe
        return hi
    lo = hi
    for _ in range(60):
        lo = 0.8 * lo
        if g(lo) > 0:
            break
    else:
        raise InputError("no chi-square threshold meets the false-alarm budget")
    return float(optimize.brentq(g, lo, hi, xtol=1e-10, rtol=1e-12))


def chi2_false_alarms_per_hour(threshold: float, dt_s: float, window: int, stride: int,
                               p: int) -> float:
    """Episodes per hour of the windowed chi-square test at a given threshold (white null);
    e.g. what a threshold set from a per-test probability costs per flight hour."""
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise InputError(f"dt_s must be positive, got {dt_s}")
    return float(chi2_upcrossing_probability(threshold, window, stride, p) * _HOUR_S / (stride * dt_s))


def glr_threshold(false_alarms_per_hour: float, dt_s: float, window: int, p: int) -> float:
    """Window-limited GLR threshold from the Bonferroni bound (see the module docstring)."""
    r = _check_budget(false_alarms_per_hour)
    target = r * dt_s / (_HOUR_S * window)
    _check_target(target, r)
    return float(stats.chi2.isf(target, p) / 2.0)


def glr_statistic(z: np.ndarray, window: int) -> np.ndarray:
    """``g(k)`` of whitened residuals ``z`` ``(..., n, p)``; windows shorter than ``window``
    at the start use what is there. Shape ``(..., n)``."""
    z = np.asarray(z, float)
    n = z.shape[-2]
    nan = np.isnan(z).any(axis=-1)                                 # (..., n) missing samples
    inf = np.isinf(z).any(axis=-1) & ~nan                          # overflowed samples
    z0 = np.where((nan | inf)[..., None], 0.0, z)
    cs = np.concatenate([np.zeros(z.shape[:-2] + (1, z.shape[-1])), np.cumsum(z0, axis=-2)], axis=-2)

    def count(mask):
        return np.concatenate([np.zeros(mask.shape[:-1] + (1,)), np.cumsum(mask, axis=-1)], axis=-1)

    n_nan, n_inf = count(nan), count(inf)
    g = np.zeros(z.shape[:-1])
    for w in range(1, int(window) + 1):
        if w > n:
            break
        d = cs[..., w:, :] - cs[..., :-w, :]                       # sums ending at k = w-1 ..
        gw = np.einsum("...i,...i->...", d, d) / (2.0 * w)
        gw[(n_inf[..., w:] - n_inf[..., :-w]) > 0] = np.inf        # overwhelming evidence
        gw[(n_nan[..., w:] - n_nan[..., :-w]) > 0] = 0.0           # a window with a NaN sample
        g[..., w - 1:] = np.maximum(g[..., w - 1:], gw)
    g[nan] = np.nan          # a NaN sample is not evidence: no test there
    return g


def alarm_episode_starts(statistic: np.ndarray, threshold: float, start: int = 0) -> np.ndarray:
    """Boolean array marking samples where an episode above ``threshold`` starts (from ``start``)."""
    s = np.nan_to_num(np.asarray(statistic, float), nan=-np.inf) > threshold
    s[..., :start] = False
    out = s.copy()
    out[..., 1:] &= ~s[..., :-1]
    return out


def _cusum_restart(q: np.ndarray, a: float, b: float, h: float,
                   block: int = 4096) -> Tuple[np.ndarray, np.ndarray]:
    """CUSUM of increments ``a q - b`` restarted at zero after every alarm (one run ``(n,)``).

    Blockwise: from a state ``S0`` at a block's start, ``S(k) = C(k) + max(S0, -min_{j<=k} C(j))``
    with ``C`` the cumulative sum inside the block.
    """
    llr = np.where(np.isnan(q), 0.0, a * q - b)   # a NaN sample leaves S where it was
    n = llr.size
    stat = np.empty(n)
    alarms = np.zeros(n, dtype=bool)
    i, s0 = 0, 0.0
    while i < n:
        c = np.cumsum(llr[i:i + block])
        s = c + np.maximum(s0, -np.minimum.accumulate(c))
        above = np.flatnonzero(s > h)
        if above.size == 0:
            stat[i:i + c.size] = s
            s0 = float(s[-1])
            i += c.size
            continue
        j = above[0]
        stat[i:i + j + 1] = s[:j + 1]
        alarms[i + j] = True
        i, s0 = i + j + 1, 0.0
    return stat, alarms


def poisson_rate_interval(count: int, exposure: float, confidence: float = 0.95) -> Tuple[float, float, float]:
    """Rate ``count / exposure`` and its exact (Garwood) two-sided interval."""
    k = int(count)
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else stats.chi2.ppf(a / 2, 2 * k) / 2.0
    hi = stats.chi2.ppf(1 - a / 2, 2 * k + 2) / 2.0
    return k / exposure, lo / exposure, hi / exposure


@dataclass(frozen=True, eq=False)
class DecisionResult:
    """Alarms of a decision rule on one run or a batch.

    Attributes
    ----------
    statistic : ndarray ``(n_steps,)`` or ``(n_runs, n_steps)``
        The rule's statistic at every sample (chi-square: NaN where untested).
    threshold : float
    alarms : ndarray of bool, same shape
        Samples where an alarm (episode) starts.
    dt_s, t0_s, arm_time_s : float
    rule : str
    """

    statistic: np.ndarray
    threshold: float
    alarms: np.ndarray
    dt_s: float
    t0_s: float
    arm_time_s: float
    rule: str

    @property
    def alarm_times_s(self) -> List[np.ndarray]:
        """Alarm times (s) per run (a list, one array per run)."""
        a = np.atleast_2d(self.alarms)
        return [self.t0_s + self.dt_s * np.flatnonzero(row) for row in a]

    @property
    def first_alarm_s(self):
        """First alarm time per run (NaN if none); a float for a single run."""
        t = np.array([row[0] if row.size else np.nan for row in self.alarm_times_s])
        return float(t[0]) if np.ndim(self.alarms) == 1 else t

    @property
    def n_alarms(self):
        n = np.atleast_2d(self.alarms).sum(axis=-1)
        return int(n[0]) if np.ndim(self.alarms) == 1 else n


@dataclass(frozen=True)
class Decision:
    """A decision rule whose threshold comes from a false-alarm budget.

    Parameters
    ----------
    rule : {"chi2", "cusum", "glr"}
    false_alarms_per_hour : float
        Budget of alarm episodes per hour of fault-free flight (> 0).
    dt_s : float
        Residual sample time, s (the source's 0.1 s).
    window : int
        ``chi2``: window length ``N`` in samples; ``glr``: longest window ``M``.
    tests_per_s : float, optional
        ``chi2``: how often the statistic is tested (default: every sample); must make
        the stride ``1 / (tests_per_s dt_s)`` a whole number of samples.
    variance_ratio : float
        ``cusum``: covariance inflation tuned for.
    """

    rule: str = "chi2"
    false_alarms_per_hour: float = 0.1
    dt_s: float = 0.1
    window: int = 5
    tests_per_s: Optional[float] = None
    variance_ratio: float = 4.0

    def __post_init__(self):
        if self.rule not in RULES:
            raise InputError(f"unknown decision rule {self.rule!r}; choose one of {', '.join(RULES)}")
        _check_budget(self.false_alarms_per_hour)
        if not (np.isfinite(self.dt_s) and self.dt_s > 0):
            raise InputError(f"dt_s must be positive, got {self.dt_s}")
        if int(self.window) != self.window or self.window < 1:
            raise InputError(f"window must be a positive whole number of samples, got {self.window}")
        if self.tests_per_s is not None:
            if not (np.isfinite(self.tests_per_s) and self.tests_per_s > 0):
                raise InputError(f"tests_per_s must be positive, got {self.tests_per_s}")
            m = 1.0 / (self.tests_per_s * self.dt_s)
            if abs(m - round(m)) > 1e-9 or round(m) < 1:
                raise InputError(f"{self.tests_per_s:g} tests per second is not a whole number "
                                 f"of {self.dt_s:g} s samples apart")
        if self.rule == "cusum" and not self.variance_ratio > 1:
            raise InputError(f"variance_ratio must be > 1, got {self.variance_ratio}")
        self._check_limits()

    def _check_limits(self) -> None:
        """The budget within what :meth:`threshold` can solve for (checked at once, before
        any simulation; the same messages as the solvers)."""
        r = float(self.false_alarms_per_hour)
        if self.rule == "cusum":
            from toolbox.fdi.decision.cusum import CUSUM_MAX_ARL_SAMPLES

            arl = _HOUR_S / (r * self.dt_s)
            if arl > CUSUM_MAX_ARL_SAMPLES:
                from toolbox.fdi.decision.cusum import cusum_threshold

                cusum_threshold(_HOUR_S / r, self.dt_s, 1)   # raises, naming the limit
            return
        per = self.stride if self.rule == "chi2" else 1.0 / int(self.window)
        _check_target(r * per * self.dt_s / _HOUR_S, r,
                      1.0 / (self.stride * self.dt_s) if self.rule == "chi2" else None)

    @property
    def stride(self) -> int:
        """Samples between two tests (chi2)."""
        if self.tests_per_s is None:
            return 1
        return int(round(1.0 / (self.tests_per_s * self.dt_s)))

    @property
    def test_rate_per_s(self) -> float:
        return 1.0 / (self.stride * self.dt_s) if self.rule == "chi2" else 1.0 / self.dt_s

    def threshold(self, n_channels: int) -> float:
        """The threshold for ``n_channels`` whitened residual channels."""
        p = int(n_channels)
        if p < 1:
            raise InputError(f"need at least one residual channel, got {n_channels}")
        if self.rule == "chi2":
            return chi2_rate_threshold(float(self.false_alarms_per_hour), float(self.dt_s),
                                       int(self.window), self.stride, p)
        if self.rule == "cusum":
            from toolbox.fdi.decision.cusum import cusum_threshold

            return cusum_threshold(_HOUR_S / self.false_alarms_per_hour, self.dt_s, p,
                                   self.variance_ratio)[0]
        return glr_threshold(self.false_alarms_per_hour, self.dt_s, int(self.window), p)

    def threshold_per_test(self, n_channels: int) -> float:
        """chi2 only: the naive threshold holding ``P(I > eta)`` per test to the budget
        (over-counts overlapping windows; for comparison)."""
        if self.rule != "chi2":
            raise InputError("threshold_per_test is defined for the chi2 rule")
        target = self.false_alarms_per_hour * self.stride * self.dt_s / _HOUR_S
        return float(stats.chi2.isf(target, self.window * int(n_channels)))

    def statistic(self, z: np.ndarray) -> np.ndarray:
        """The rule's statistic of whitened residuals ``z`` (chi2 and glr; cusum restarts
        at alarms, see :meth:`detect`)."""
        z = np.asarray(z, float)
        if self.rule == "chi2":
            from toolbox.fdi.decision.windows import window_sums

            q = np.einsum("...i,...i->...", z, z)
            N = int(self.window)
            out = window_sums(q, N)      # NaN for a window holding a NaN sample: untested
            tested = np.zeros(q.shape[-1], dtype=bool)
            tested[N - 1::self.stride] = True
            out[..., ~tested] = np.nan
            return out
        if self.rule == "glr":
            return glr_statistic(z, int(self.window))
        raise InputError("the cusum statistic depends on its restarts; use detect()")

    def detect(self, residuals: np.ndarray, V: Optional[np.ndarray] = None, *,
               arm_time_s: float = 0.0, t0_s: float = 0.0) -> DecisionResult:
        """Alarms on residuals ``(n_steps, p)`` or ``(n_runs, n_steps, p)``.

        Parameters
        ----------
        residuals : array
            Residuals; whitened with ``V`` (their covariance) if given, else taken as
            whitened already (e.g. ``InnovationResult.normalized``).
        arm_time_s : float
            Alarms before this time are ignored.
        """
        from toolbox.fdi.decision.cusum import _cusum_coeffs
        from toolbox.fdi.decision.detection import as_residuals, whiten

        r = as_residuals(residuals, missing=True)
        z = whiten(r, V) if V is not None else r
        p, n = z.shape[-1], z.shape[-2]
        if self.rule == "chi2" and self.window > n:
            raise InputError(f"window of {self.window} samples is longer than the run ({n})")
        h = self.threshold(p)
        start = max(0, int(np.ceil((arm_time_s - t0_s) / self.dt_s - 1e-9)))
        if self.rule == "cusum":
            a, b = _cusum_coeffs(p, float(self.variance_ratio))
            q = np.einsum("...i,...i->...", z, z)
            q2 = np.atleast_2d(q)
            stat = np.empty(q2.shape)
            alarms = np.zeros(q2.shape, dtype=bool)
            for i, row in enumerate(q2):
                stat[i], alarms[i] = _cusum_restart(row, a, b, h)
            alarms[:, :start] = False
            if q.ndim == 1:
                stat, alarms = stat[0], alarms[0]
        else:
            stat = self.statistic(z)
            if self.rule == "chi2":
                tested = stat[..., self.window - 1::self.stride]
                al = alarm_episode_starts(tested, h)
                alarms = np.zeros(stat.shape, dtype=bool)
                alarms[..., self.window - 1::self.stride] = al
                alarms[..., :start] = False
            else:
                alarms = alarm_episode_starts(stat, h, start)
        return DecisionResult(stat, float(h), alarms, float(self.dt_s), float(t0_s),
                              float(arm_time_s), self.rule)
