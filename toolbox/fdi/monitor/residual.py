"""Actuator monitors: the measured surface position against the nominal actuator driven by
the flight control system's own command.

Why this residual
    On the range every surface's actuator is the model's first-order lag with rate and
    position limits (:class:`models.f16.parameters.ActuatorChannel`: the command is
    saturated to the travel, ``x_dot = clip(gain (cmd - x), +-rate)``), integrated by the
    closed loop's classical RK4 with the command held over each step. The actuator's
    state depends on nothing but its command, and the flight computer knows the command
    exactly, so a replica of that law (:func:`actuator_replica`, started at the trim
    deflection the FCS is referenced to) follows the healthy surface to rounding error
    whatever the aircraft does: plant mismatch, turbulence and manoeuvres do not reach
    this residual at all. What remains is the position sensor (LVDT): its white noise,
    its per-run bias, its sample rate and its delay (one 10 ms step by default), all of
    stated size in :class:`toolbox.flight.sensors.SensorSpec`. That holds for a unit that
    is its specification exactly; a run's drawn unit (bandwidth, rate limit, load effect,
    the sensor's scale factor and delay within their stated tolerances) leaves a
    deviation the nuisance regression of :mod:`toolbox.fdi.monitor.nuisance` estimates
    per run (``MonitorOptions.nuisance``, the default). A failure of the surface
    (jam, runaway, float, oscillation) moves the position away from the replica; a loss
    of effectiveness does not (the LVDT reads the real position) and is left to
    :mod:`toolbox.fdi.monitor.loe`.

Whitening
    ``r[k] = y[k] - x[k - d]`` at the sensor's update instants (``d`` its delay in steps).
    The unknown bias is estimated by the running mean of ``r`` up to ``guard`` samples
    before ``k``, shrunk towards zero by the bias prior (posterior mean with prior sd
    ``bias_sd``, ``lambda = sigma^2 / bias_sd^2``); ``z = (r - b_hat) / sigma``. Under
    no failure the ``z`` of a window are independent N(0, 1) noise plus one common error
    ``(b - b_hat) / sigma`` of variance ``v = 1 / (n + lambda)`` (``n`` samples in the
    estimate; the guard, longer than the longest window, keeps them disjoint from the
    window), which the statistic's normalisation carries. After a surface's first alarm
    its bias estimate is frozen so that a standing failure is not absorbed.

Decision
    A window-limited GLR for a mean shift of unknown size and sign on each surface,
    ``g(k) = max_w (sum of the last w z)^2 / (2 w)`` over a geometric set of window
    lengths ``w`` (1, 2, 4, ... samples): one sample catches a large fault at once,
    the longer windows a slowly growing one. Its threshold comes from the per-hour budget
    through the Bonferroni bound of :mod:`toolbox.fdi.decision.rules` with one term per window
    length: ``P(g(k) > h) <= K chi2_1.sf(2 h)``, so the episode rate is at most
    ``K chi2_1.sf(2 h) 3600 / dt`` per hour (an upper bound: the achieved rate is lower,
    checked by Monte Carlo on the range).
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.flight.control import MEAS_NAMES
from toolbox.lazy import lazy_module

stats = lazy_module("scipy.stats")

__all__ = ["SURFACE_CHANNELS", "ActuatorLaw", "actuator_laws", "actuator_replica",
           "MonitorOptions", "PositionResiduals", "position_residuals", "glr_windows_statistic",
           "glr_windows_threshold", "episode_starts"]

#: surface name -> index in the model's channels (thrust is channel 0)
SURFACE_CHANNELS = {"elevator": 1, "aileron": 2, "rudder": 3}
_HOUR_S = 3600.0
#: noise sd used for a noise-free position sensor (the replica matches to ~1e-12 deg)
SIGMA_FLOOR_DEG = 1e-3


@dataclass(frozen=True)
class ActuatorLaw:
    """The range's actuator law of one surface (deg, deg/s, 1/s)."""

    min_pos: float
    max_pos: float
    rate_limit: float
    gain_per_s: float


def actuator_laws(model) -> Tuple[ActuatorLaw, ...]:
    """The three surfaces' laws from an :class:`~models.f16.F16Model`'s channels."""
    out = []
    for s, ch in SURFACE_CHANNELS.items():
        c = model.channels[ch]
        if c.gain_per_s is None:
            raise InputError(f"the {s} has no actuator dynamics in this model")
        out.append(ActuatorLaw(c.min_pos, c.max_pos, c.rate_limit, c.gain_per_s))
    return tuple(out)


def _replica_loop_1(tg, x0, rate, gain, h):
    """:func:`_replica_loop` for one surface, ``tg`` (N, n), ``x0`` (N,): in-place
    arithmetic on preallocated rows (the same stages; ``gain (c - (x + a k))`` written
    ``gain (c - x) - gain a k``, equal to rounding)."""
    N, n = tg.shape
    T = np.ascontiguousarray(tg.T)
    x = np.empty((n + 1, N))
    x[0] = x0
    h6, gh2, gh = h / 6.0, gain * h / 2.0, gain * h
    ge, k, e, acc = (np.empty(N) for _ in range(4))
    mn, mx, mul, sub, add = np.minimum, np.maximum, np.multiply, np.subtract, np.add
    nr = -rate
    for j in range(n):
        xk = x[j]
        sub(T[j], xk, out=ge)
        mul(ge, gain, out=ge)
        mn(mx(ge, nr, out=k), rate, out=k)                          # k1
        mul(k, h6, out=acc)
        for c_stage, w in ((gh2, 2.0 * h6), (gh2, 2.0 * h6), (gh, h6)):   # k2, k3, k4
            mul(k, -c_stage, out=e)
            add(e, ge, out=e)
            mn(mx(e, nr, out=k), rate, out=k)
            mul(k, w, out=e)
            add(acc, e, out=acc)
        add(xk, acc, out=x[j + 1])
    return x.T


def _replica_loop(tg, x0, lo, hi, rate, gain, h):
    """The exact RK4 loop (``tg`` already saturated to the travel), (..., n, S)."""
    if tg.ndim == 3 and tg.shape[-1] == 1:
        x0b = np.broadcast_to(np.asarray(x0, float).reshape(-1), tg.shape[:1])
        return _replica_loop_1(tg[:, :, 0], x0b, float(rate[0]), float(gain[0]), h)[:, :, None]
    n = tg.shape[-2]
    x = np.empty(tg.shape[:-2] + (n + 1, tg.shape[-1]))
    xk = np.array(np.broadcast_to(np.asarray(x0, float), x[..., 0, :].shape))
    x[..., 0, :] = xk
    h2, h6 = 0.5 * h, h / 6.0
    mx, mn = np.maximum, np.minimum
    nr = -rate
    for k in range(n):
        c = tg[..., k, :]
        k1 = mn(mx(gain * (c - xk), nr), rate)
        k2 = mn(mx(gain * (c - (xk + h2 * k1)), nr), rate)
        k3 = mn(mx(gain * (c - (xk + h2 * k2)), nr), rate)
        k4 = mn(mx(gain * (c - (xk + h * k3)), nr), rate)
        xk = xk + h6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        x[..., k + 1, :] = xk
    return x


#: the most samples :func:`first_order_filter` runs in Python (one log's detection): a
#: larger batch imports scipy.signal once and runs its compiled loop
_PYTHON_FILTER_MAX = 20_000


def _compiled_filter(size: int) -> bool:
    """Whether a filter of ``size`` samples runs in scipy.signal (imported already, or a
    batch worth importing it for) rather than in Python."""
    return size > _PYTHON_FILTER_MAX or "scipy.signal" in sys.modules


def first_order_filter(b0: float, b1: float, a: float, x: np.ndarray, z0=None) -> np.ndarray:
    """The filter ``(b0 + b1 q^-1) / (1 - a q^-1)`` along the last axis of ``x``.

    Computed as :func:`scipy.signal.lfilter` ``([b0, b1], [1, -a], x, zi=z0)`` computes
    it (transposed direct form II: ``y = z + b0 x``, then ``z = b1 x - (-a) y``), so the
    numbers are the same to the last bit, without importing :mod:`scipy.signal` (most of
    a second). ``z0`` is the initial delay state, one per leading index (zero if None).
    """
    x = np.asarray(x, float)
    n = x.shape[-1]
    b0, b1, na = float(b0), float(b1), -float(a)
    if _compiled_filter(x.size):
        from scipy import signal     # a batch: SciPy's compiled loop (same numbers)

        zi = None if z0 is None else np.asarray(z0, float).reshape(x.shape[:-1] + (1,))
        if zi is None:
            return signal.lfilter([b0, b1], [1.0, -float(a)], x, axis=-1)
        return signal.lfilter([b0, b1], [1.0, -float(a)], x, axis=-1, zi=zi)[0]
    if x.ndim == 1:     # Python floats: the same IEEE arithmetic, faster per sample
        z = 0.0 if z0 is None else float(np.asarray(z0, float).reshape(-1)[0])
        out = []
        for xk in x.tolist():
            yk = z + b0 * xk
            out.append(yk)
            z = b1 * xk - na * yk
        return np.array(out, float).reshape(n)
    lead = x.shape[:-1]
    rows = int(np.prod(lead))
    if rows <= 8:       # a few sequences (one log): each in Python floats
        zs = (np.zeros(rows) if z0 is None
              else np.broadcast_to(np.asarray(z0, float).reshape(lead), lead).reshape(rows))
        flat = x.reshape(rows, n)
        return np.stack([first_order_filter(b0, b1, a, flat[i], zs[i:i + 1])
                         for i in range(rows)]).reshape(x.shape) if rows else x.copy()
    y = np.empty_like(x)
    z = (np.zeros(x.shape[:-1]) if z0 is None
         else np.array(np.broadcast_to(np.asarray(z0, float).reshape(x.shape[:-1]),
                                       x.shape[:-1])))
    for k in range(n):
        xk = x[..., k]
        yk = z + b0 * xk
        y[..., k] = yk
        z = b1 * xk - na * yk
    return y


def _fix_row(c, x, k, a, g, rate, h):
    """Redo one sequence in place from its first saturated step ``k``: exact scalar RK4
    steps while the rate limit binds, the linear recursion in between."""
    n = c.size
    h2, h6 = 0.5 * h, h / 6.0
    while k < n:
        while k < n:                                   # exact steps while saturated
            ck, xk = c[k], x[k]
            k1 = min(max(g * (ck - xk), -rate), rate)
            k2 = min(max(g * (ck - (xk + h2 * k1)), -rate), rate)
            k3 = min(max(g * (ck - (xk + h2 * k2)), -rate), rate)
            k4 = min(max(g * (ck - (xk + h * k3)), -rate), rate)
            x[k + 1] = xk + h6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            k += 1
            if k < n and abs(g * (c[k] - x[k])) <= rate * (1 + 1e-9):
                break
        if k >= n:
            return
        # the linear recursion (first_order_filter's arithmetic) up to the next sample
        # where the rate limit binds again, sample by sample: filtering the whole rest
        # at every saturation would cost the square of the run's length
        if _compiled_filter(0):   # compiled: the whole rest, then the next bind
            x[k + 1:] = first_order_filter(1.0 - a, 0.0, a, c[k:], a * x[k])
            sat = np.abs(g * (c[k:] - x[k:n])) > rate * (1 + 1e-9)
            if not sat.any():
                return
            k += int(np.argmax(sat))
            continue
        b0, lim = 1.0 - a, rate * (1 + 1e-9)
        z = a * float(x[k])
        while k < n:
            ck = float(c[k])
            if abs(g * (ck - float(x[k]))) > lim:
                break
            yk = z + b0 * ck
            x[k + 1] = yk
            z = 0.0 * ck + a * yk
            k += 1
        else:
            return


def actuator_replica(targets: np.ndarray, x0, laws: Sequence[ActuatorLaw], dt_s: float,
                     fast: bool = False) -> np.ndarray:
    """Positions of the surfaces driven by ``targets`` (..., n, S) deg, from ``x0`` (..., S).

    The range's step exactly: the target saturated to the travel, held over the step,
    ``x_dot = clip(gain (target - x), +-rate)`` integrated by classical RK4. Returns
    ``(..., n + 1, S)``: the position at the start of every step and after the last.

    ``fast``: for long runs. While ``|gain (target - x)|`` stays within the rate limit no
    RK4 stage saturates (each later stage is smaller), so the step is the linear
    recursion ``x+ = a x + (1 - a) target`` (``a`` the RK4 polynomial of ``gain dt``),
    run by :func:`first_order_filter`; where a sequence reaches the rate limit it is
    stepped exactly until the limit lets go, then filtered again.
    """
    tg = np.asarray(targets, float)
    lo = np.array([a.min_pos for a in laws])
    hi = np.array([a.max_pos for a in laws])
    rate = np.array([a.rate_limit for a in laws])
    gain = np.array([a.gain_per_s for a in laws])
    tg = np.clip(tg, lo, hi)
    h = float(dt_s)
    if not fast:
        return _replica_loop(tg, x0, lo, hi, rate, gain, h)
    shp = tg.shape
    S, n = shp[-1], shp[-2]
    T = tg.reshape(-1, n, S)
    X0 = np.broadcast_to(np.asarray(x0, float), shp[:-2] + (S,)).reshape(-1, S)
    x = np.empty((T.shape[0], n + 1, S))
    x[:, 0] = X0
    for j in range(S):
        gh = gain[j] * h
        a = 1 - gh + gh ** 2 / 2 - gh ** 3 / 6 + gh ** 4 / 24
        x[:, 1:, j] = first_order_filter(1.0 - a, 0.0, a, T[:, :, j], a * X0[:, j])
        sat = np.abs(gain[j] * (T[:, :, j] - x[:, :-1, j])) > rate[j] * (1 + 1e-9)
        for r in np.flatnonzero(sat.any(axis=1)):
            _fix_row(T[r, :, j], x[r, :, j], int(np.argmax(sat[r])), a, gain[j], rate[j], h)
    return x.reshape(shp[:-2] + (n + 1, S))


@dataclass(frozen=True)
class MonitorOptions:
    """Settings of the actuator monitors (none depends on a fault's size or sign).

    Attributes
    ----------
    windows : tuple of int
        GLR window lengths, sensor samples (geometric: large faults at once, slowly growing
        ones over up to 0.64 s at 100 Hz).
    guard_s : float
        The bias estimate uses samples at least this old (a fresh failure stays out of it).
    arm_s : float
        No alarm before this time (the bias estimate has no data yet).
    budget_share : float
        Share of the design's per-hour budget spent by the three position monitors
        together (the rest, less ``sensor_share``, goes to the effectiveness monitor).
    nuisance : bool
        Estimate per run what the stated tolerances leave unknown (actuator bandwidth,
        rate limit, load effect; position sensor scale factor, bias and delay, the
        tolerances the designer's knowledge states) and carry its uncertainty in the
        statistic, the noise taken at its stated upper bound
        (:mod:`toolbox.fdi.monitor.nuisance`); False: the bias alone, the actuator and
        sensor taken as nominal.
    sensor_share : float
        Share of the budget spent by the motion sensors' monitors
        (:mod:`toolbox.fdi.monitor.sensors`).
    """

    windows: Tuple[int, ...] = (1, 2, 4, 8, 16, 32, 64)
    guard_s: float = 1.0
    arm_s: float = 2.0
    budget_share: float = 0.75
    nuisance: bool = True
    sensor_share: float = 0.05

    def __post_init__(self):
        if not self.windows or any(int(w) != w or w < 1 for w in self.windows):
            raise InputError("GLR windows must be positive whole numbers of samples")
        if not (0 < self.budget_share <= 1):
            raise InputError(f"budget_share must be within (0, 1], got {self.budget_share}")
        if not (0 < self.sensor_share < 1 and self.budget_share + self.sensor_share < 1):
            raise InputError("sensor_share must be positive and leave a share to the "
                             "effectiveness monitor")
        if not (self.guard_s >= 0 and self.arm_s >= self.guard_s):
            raise InputError("guard_s must be non-negative and arm_s at least guard_s")


def glr_windows_threshold(false_alarms_per_hour: float, dt_s: float, n_windows: int) -> float:
    """GLR threshold ``h`` holding the Bonferroni bound ``K chi2_1.sf(2h) 3600 / dt`` to the
    budget (one channel, ``K`` window lengths)."""
    r = float(false_alarms_per_hour)
    if not (np.isfinite(r) and r > 0):
        raise InputError(f"false-alarm budget must be a positive rate per hour, got {r}")
    target = r * dt_s / (_HOUR_S * int(n_windows))
    return float(stats.chi2.isf(target, 1) / 2.0)


def glr_windows_statistic(z: np.ndarray, windows: Sequence[int], v=0.0) -> np.ndarray:
    """``g(k) = max_w (sum_{i=k-w+1..k} z_i)^2 / (2 (w + w^2 v))`` along the last axis.

    ``v`` (broadcast to ``z``): the variance, relative to the noise's, of an error common
    to the window's samples (the bias estimate's), so each term is ``chi2_1 / 2`` under
    no failure. Windows that do not fit at the start use what is there.
    """
    z = np.asarray(z, float)
    v = np.broadcast_to(np.asarray(v, float), z.shape)
    n = z.shape[-1]
    cs = np.concatenate([np.zeros(z.shape[:-1] + (1,)), np.cumsum(z, axis=-1)], axis=-1)
    g = np.zeros(z.shape)
    for w in windows:
        w = int(w)
        if w <= n:
            d = cs[..., w:] - cs[..., :-w]
            np.maximum(g[..., w - 1:], d * d / (2.0 * (w + w * w * v[..., w - 1:])),
                       out=g[..., w - 1:])
        # the first w-1 samples: the partial sums from the start
        m = min(w - 1, n)
        if m > 0:
            part = cs[..., 1:m + 1]
            ww = np.arange(1, m + 1)
            np.maximum(g[..., :m], part * part / (2.0 * (ww + ww * ww * v[..., :m])),
                       out=g[..., :m])
    return g


def episode_starts(above: np.ndarray) -> np.ndarray:
    """Indices where a run of True starts (1-D)."""
    a = np.asarray(above, bool)
    s = a.copy()
    s[1:] &= ~a[:-1]
    return np.flatnonzero(s)


@dataclass(frozen=True, eq=False)
class PositionResiduals:
    """The monitors' signals on a batch, at the position sensors' update instants.

    Attributes
    ----------
    time_s : (m,)  sample times
    y : (R, m, 3)  measured positions, deg
    nominal : (R, m, 3)  the replica, delayed as the sensor is, deg
    bias : (R, 3)  the bias estimate in force at each surface's first alarm (or the
        run's end), deg
    z : (R, m, 3)  whitened residuals (bias frozen after the first alarm)
    glr : (R, m, 3)  GLR statistic
    threshold : float
    first_alarm : (R, 3)  sample index of each surface's first alarm (-1: none)
    alarm_starts : list (runs) of list (surfaces) of sample indices of episode starts
    sigma : (3,)  noise sd, deg
    period, delay : the sensors' update period and delays, steps
    replica : (R, n + 1, 3)  the nominal actuators' positions at every step, deg
    correction : (R, m, 3) or None  the estimated deviation of each sample from the
        nominal replica (bias, scale, actuator and delay terms; frozen after the first
        alarm), deg; None when only the bias is estimated
    scale : (R, 3) or None  the scale term's coefficient at the first alarm (the sensor's
        scale factor and the load's loss of deflection), fraction
    unit : (R, 3, 2) or None  the unit's bandwidth and rate limit relative to nominal as
        estimated at the first alarm (first order, within the stated tolerances)
    """

    time_s: np.ndarray
    y: np.ndarray
    nominal: np.ndarray
    bias: np.ndarray
    z: np.ndarray
    glr: np.ndarray
    threshold: float
    first_alarm: np.ndarray
    alarm_starts: List[List[np.ndarray]]
    sigma: np.ndarray
    period: int
    delay: np.ndarray
    replica: np.ndarray
    correction: Optional[np.ndarray] = None
    scale: Optional[np.ndarray] = None
    unit: Optional[np.ndarray] = None


def _whiten(r, sigma, lam, guard, freeze=None):
    """z and the bias estimate of residuals ``r`` (R, m) of one surface."""
    R, m = r.shape
    cs = np.concatenate([np.zeros((R, 1)), np.cumsum(r, axis=1)], axis=1)
    k = np.arange(m)
    n_used = np.clip(k - guard + 1, 0, None)              # samples 0..k-guard
    b = cs[:, n_used] / (n_used + lam)
    var_b = np.broadcast_to(sigma ** 2 / (n_used + lam), (R, m)).copy()
    if freeze is not None:
        for i, f in enumerate(freeze):
            if f >= 0:
                b[i, f:] = b[i, f]
                var_b[i, f:] = var_b[i, f]
    return (r - b) / sigma, b, var_b / sigma ** 2


def position_residuals(measurements: np.ndarray, commands: np.ndarray, knowledge, x0,
                       laws: Sequence[ActuatorLaw], threshold: float,
                       opts: MonitorOptions = MonitorOptions()) -> PositionResiduals:
    """Residuals, statistics and alarms of the three position monitors on a batch.

    ``measurements`` (R, n, 16) as the range returns them, ``commands`` (R, n, 4),
    ``x0`` the surfaces' initial deflections (the trim the FCS is referenced to).
    """
    from toolbox.fdi.benchmark.knowledge import check_knowledge

    check_knowledge(knowledge, "the position monitors")
    dt = float(knowledge.dt_s)
    idx = [MEAS_NAMES.index(s) for s in SURFACE_CHANNELS]
    specs = [knowledge.sensors.spec(s) for s in SURFACE_CHANNELS]
    period = knowledge.sensors.period_steps(dt)[idx]
    if len(set(period.tolist())) != 1:
        raise InputError("the monitors need the three position sensors at one rate")
    per = int(period[0])
    delay = knowledge.sensors.delay_steps(dt)[idx]
    # a noise-free sensor leaves rounding only: whiten with a floor far above it
    sigma = np.maximum(np.array([s.noise_sd for s in specs]), SIGMA_FLOOR_DEG)
    bias_sd = np.array([s.bias_sd for s in specs])
    M = np.asarray(measurements, float)
    C = np.asarray(commands, float)
    R, n = M.shape[0], M.shape[1]
    x = actuator_replica(C[:, :, 1:4], x0, laws, dt, fast=True)  # (R, n+1, 3)
    ks = np.arange(0, n, per)                                   # update instants
    y = M[:, ks][:, :, idx]
    nom = np.empty_like(y)
    for j in range(3):
        nom[:, :, j] = x[:, np.clip(ks - delay[j], 0, None), j]
    r = y - nom
    m = ks.size
    guard = int(round(opts.guard_s / (dt * per)))
    if guard <= max(opts.windows):
        raise InputError(f"guard_s ({opts.guard_s:g} s) must be longer than the longest GLR window")
    arm = int(np.ceil(opts.arm_s / (dt * per) - 1e-9))
    z = np.empty_like(r)
    g = np.empty_like(r)
    bias = np.empty((R, 3))
    first = np.full((R, 3), -1)
    starts: List[List[np.ndarray]] = [[None] * 3 for _ in range(R)]
    corr = np.zeros_like(r) if opts.nuisance else None
    scale = np.zeros((R, 3)) if opts.nuisance else None
    unit = np.ones((R, 3, 2)) if opts.nuisance else None
    for j, s in enumerate(SURFACE_CHANNELS):
        if opts.nuisance:
            from toolbox.fdi.monitor.nuisance import Tolerances

            tol = Tolerances.from_knowledge(knowledge, s)
            sigma[j] = sigma[j] * (1.0 + tol.noise)      # the stated upper bound
            gj, zj, bs, fa, above, corr[:, :, j] = _nuisance_surface(
                C[:, :, 1 + j], x0[j], laws[j], dt, ks, int(delay[j]), tol, y[:, :, j],
                float(sigma[j]), float(bias_sd[j]), guard, arm, threshold, opts)
            z[:, :, j], g[:, :, j] = zj, gj
            first[:, j] = fa
            bias[:, j] = bs[:, 0]
            scale[:, j] = bs[:, 1]
            # the unit's bandwidth and rate limit as estimated at the alarm (first order,
            # within the stated tolerances)
            unit[:, j, 0] = 1.0 + np.clip(bs[:, 2], -1, 1) * tol.bandwidth
            unit[:, j, 1] = 1.0 + np.clip(bs[:, 4], -1, 1) * tol.rate
            for i in range(R):
                starts[i][j] = episode_starts(above[i])
            continue
        lam = (sigma[j] / bias_sd[j]) ** 2 if bias_sd[j] > 0 else np.inf
        lam = lam if np.isfinite(lam) else 1e300
        zj, bj, vj = _whiten(r[:, :, j], sigma[j], lam, guard)
        gj = glr_windows_statistic(zj, opts.windows, vj)
        above = gj > threshold
        above[:, :arm] = False
        hit = above.any(axis=1)
        fa = np.where(hit, np.argmax(above, axis=1), -1)
        if hit.any():       # freeze the bias at the first alarm, recompute after it
            zf, bf, vf = _whiten(r[:, :, j], sigma[j], lam, guard, freeze=fa)
            for i in np.flatnonzero(hit):
                zj[i], bj[i] = zf[i], bf[i]
                gj[i] = glr_windows_statistic(zf[i], opts.windows, vf[i])
            above = gj > threshold
            above[:, :arm] = False
        z[:, :, j], g[:, :, j] = zj, gj
        first[:, j] = fa
        bias[:, j] = bj[np.arange(R), np.where(fa >= 0, fa, m - 1)]
        for i in range(R):
            starts[i][j] = episode_starts(above[i])
    t = ks * dt
    return PositionResiduals(t, y, nom, bias, z, g, float(threshold), first, starts, sigma,
                             per, delay, x, corr, scale, unit)


def _nuisance_surface(targets, x0, law, dt, ks, delay, tol, y, sigma, bias_sd, guard, arm,
                      threshold, opts):
    """One surface's monitor with the nuisance regression
    (:mod:`toolbox.fdi.monitor.nuisance`): statistic, standardised residual, bias
    estimate, first alarm, alarm mask and the correction, estimates frozen at the first
    alarm."""
    from toolbox.fdi.monitor.nuisance import nuisance_glr, nuisance_regressors, prior_sd

    xs, phi = nuisance_regressors(targets, x0, law, dt, ks, delay, tol)
    r = y - xs
    prior = prior_sd(tol, bias_sd)
    g, th, _, z = nuisance_glr(r, phi, sigma, prior, guard, opts.windows)
    with np.errstate(invalid="ignore"):
        above = g > threshold
    above[:, :arm] = False
    hit = above.any(axis=1)
    fa = np.where(hit, np.argmax(above, axis=1), -1)
    if hit.any():                      # freeze the estimate at the first alarm
        rows = np.flatnonzero(hit)
        gf, thf, _, zf = nuisance_glr(r[rows], phi[rows], sigma, prior, guard, opts.windows,
                                      freeze=fa[rows])
        g[rows], th[rows], z[rows] = gf, thf, zf
        above = g > threshold
        above[:, :arm] = False
    m = r.shape[1]
    R = r.shape[0]
    at = np.where(fa >= 0, fa, m - 1)
    keep = np.flatnonzero(prior > 0)
    corr = np.einsum("rmi,rmi->rm", phi[..., keep], th)
    # every term's coefficient at the first alarm (0 for a term stated absent)
    bs = np.zeros((R, prior.size))
    bs[:, keep] = th[np.arange(R), at]
    return g, z, bs, fa, above, corr
