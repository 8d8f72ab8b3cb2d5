"""Isolation after an actuator monitor's alarm: which failure moved the surface, and its size.

Each hypothesis is the range's failure law (:mod:`toolbox.flight.failures`) replayed through
the same actuator replica the monitor uses (:func:`~toolbox.fdi.monitor.residual.actuator_replica`):
healthy up to an onset step ``t0`` (the replica follows the command), then the actuator
is driven by the failure's target, from the position it had at ``t0``:

* ``jam``: the surface sticks at a position ``p`` (fitted): the target runs from the
  position at ``t0`` to ``p`` at the actuator's rate limit and stays (``p`` equal to the
  position at ``t0`` is the jam where it stood; the benchmark's jams stick a stated
  distance from it);
* ``float``: the target is 0 deg (zero hinge moment), reached at the rate limit;
* ``runaway``: the target ramps from the position at ``t0`` towards a limit at a rate
  (direction +1 or -1; rates on a log grid up to a hard-over, which is driven at the
  actuator's rate limit);
* ``oscillatory``: a sinusoid of fitted amplitude, frequency and phase added to the
  command ("liquid") or replacing it about the position at ``t0`` ("solid");
* ``none``: no failure of this surface (the replica as it is);
* ``sensor_bias``, ``sensor_drift``, ``sensor_stuck``: the position sensor fails, not the
  surface (a step, a ramp on top of the replica, or a reading that holds one value with
  no noise).

The onset is a parameter of every hypothesis: a coarse grid over the ``lookback_s``
before the alarm, refined step by step around each hypothesis's best. The oscillation's
frequency comes from a least-squares scan over a log grid (linearised actuator), then a
bounded nonlinear least-squares polish through the exact replica (rate limits
included). Hypotheses are compared on the bias-corrected position samples from
``lookback_s`` before the alarm to ``window_s`` after it by ``BIC = SS / sigma^2 + k ln n``
(the sensor's noise sd ``sigma`` is known; ``k`` counts the fitted parameters, the onset
included). Two corrections keep the richer hypotheses honest: the oscillation's scan over
frequencies and onsets adds ``2 ln(cells / 0.01)`` (a scan of noise alone finds some
sinusoid; this is the scan statistic's Bonferroni bound at 1 %), and a jam's position,
which nests the float (a jam at 0 deg), must pass a likelihood-ratio test at 1e-3
(``chi2_1.isf(1e-3) = 10.8``) rather than ``ln n`` alone. Nothing here is tuned on a failure's size, sign or position: the grids span
the actuator's whole travel and rate range.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.fdi.monitor.residual import ActuatorLaw, actuator_replica, first_order_filter
from toolbox.lazy import lazy_module

optimize = lazy_module("scipy.optimize")
stats = lazy_module("scipy.stats")

__all__ = ["IsolationOptions", "HypothesisFit", "isolate_surface", "KINDS"]

#: the chi-square (1 degree of freedom) quantile exceeded with probability 1e-3,
#: ``scipy.stats.chi2.isf(1e-3, 1)`` (a test checks it), as a number: importing SciPy's
#: statistics for it would cost a detection most of a second
CHI2_1DOF_AT_1E3 = 10.827566170662733

KINDS = ("jam", "float", "runaway", "oscillatory", "none", "sensor_bias", "sensor_drift",
         "sensor_stuck")
#: false-detection level of the oscillation's scan over frequencies and onsets
SCAN_LEVEL = 0.01


@dataclass(frozen=True)
class IsolationOptions:
    """Settings of the hypothesis fits (none depends on a failure's size or sign).

    Attributes
    ----------
    lookback_s, window_s : float
        Data used: from ``lookback_s`` before the alarm to ``window_s`` after it; the
        onset is searched over the lookback.
    fine_s, coarse_step : float, int
        Onsets are tried at every step over the last ``fine_s`` before the alarm and every
        ``coarse_step`` steps before that, then at every step about each hypothesis's best.
    runaway_rates_dps : tuple of float
        Runaway ramp rates tried (deg/s; then refined between neighbours); ``inf`` is the
        hard-over (target at the limit). The direction is the way the surface left the
        replica.
    osc_freqs_hz, osc_onsets : (lo, hi, count), int
        Log grid of oscillation frequencies; onsets tried for the sinusoid's scan.
    close_bic : float
        A runner-up within this BIC of the best is reported.
    sensor_faults : bool
        Also fit failures of the position sensor itself (bias, drift, stuck).
    """

    lookback_s: float = 1.2
    window_s: float = 1.0
    fine_s: float = 0.3
    coarse_step: int = 5
    runaway_rates_dps: Tuple[float, ...] = (0.5, 2.0, 8.0, 32.0, np.inf)
    osc_freqs_hz: Tuple[float, float, int] = (0.2, 20.0, 50)
    osc_onsets: int = 20
    close_bic: float = 10.0
    sensor_faults: bool = True

    def __post_init__(self):
        if not (self.lookback_s > 0 and self.window_s > 0):
            raise InputError("lookback_s and window_s must be positive")
        if int(self.coarse_step) != self.coarse_step or self.coarse_step < 1:
            raise InputError("coarse_step must be a positive whole number")


@dataclass(frozen=True)
class HypothesisFit:
    """The best fit of one hypothesis: kind, BIC, onset (s), parameter, its interval,
    and the fitted parameters by name."""

    kind: str
    bic: float
    ss: float
    onset_s: float
    estimate: Optional[float]
    interval: Optional[Tuple[float, float]]
    params: Dict[str, float]


def _lin_coeffs(law: ActuatorLaw, dt: float) -> Tuple[float, float]:
    """The replica's RK4 step for the unsaturated lag: ``x+ = a x + (1 - a) c``."""
    gh = law.gain_per_s * dt
    a = 1 - gh + gh ** 2 / 2 - gh ** 3 / 6 + gh ** 4 / 24
    return a, 1 - a


def simulate_paths(targets, x_start, law: ActuatorLaw, dt: float, gain=None, rate=None):
    """Paths ``(N, L + 1)`` of one actuator from ``x_start`` for targets ``(N, L)`` (saturated
    to the travel here): the range's step, through the law's unit or per row through
    units of bandwidth ``gain`` and rate limit ``rate`` ``(N,)``. One compiled call for all
    rows (the replica bank's loop); without a compiler the replica's numpy loop."""
    from toolbox.fdi.monitor.nuisance import _bank_loop

    T = np.clip(np.asarray(targets, float), law.min_pos, law.max_pos)
    N = T.shape[0]
    g = np.full(N, law.gain_per_s) if gain is None else np.broadcast_to(gain, (N,))
    r = np.full(N, law.rate_limit) if rate is None else np.broadcast_to(rate, (N,))
    loop = _bank_loop(1)
    if loop is None:
        if gain is None and rate is None:
            return actuator_replica(T[:, :, None], x_start, [law], dt)[:, :, 0]
        from dataclasses import replace

        return np.stack([actuator_replica(T[i:i + 1, :, None], x_start, [replace(
            law, gain_per_s=float(g[i]), rate_limit=float(r[i]))], dt)[0, :, 0]
            for i in range(N)])
    P = np.c_[g, r, np.full(N, float(dt))]
    X, _ = loop(np.full((N, 1), float(x_start)), T[:, :, None], P, keep_states=True)
    return X[:, :, 0]


class _Problem:
    """One surface of one run around one alarm: data, replica, candidate targets."""

    def __init__(self, yc, samp_steps, delay, cmd, x_nom, law, dt, sigma, k0, k1):
        self.law, self.dt, self.sigma = law, dt, sigma
        self.k0, self.k1 = k0, k1                   # step range simulated: k0 .. k1
        self.cmd = cmd[k0:k1]
        self.x_start = x_nom[k0]
        self.x_nom = x_nom[k0:k1 + 1]
        # samples with data only (a run cut after a departure holds NaN from its cut)
        sel = (samp_steps - delay > k0) & (samp_steps - delay <= k1) & np.isfinite(yc)
        self.y = yc[sel]
        self.kx = samp_steps[sel] - delay - k0      # replica index of every sample
        self.n = int(self.y.size)
        self.steps = np.arange(k1 - k0)

    def ss(self, x):
        """Sums of squares of candidate replica paths ``x`` (N, L + 1)."""
        e = self.y - x[:, self.kx]
        return np.einsum("ij,ij->i", e, e)

    def simulate(self, targets, gain=None, rate=None):
        """Replica paths from ``x_start`` for targets (N, L), through the law's unit or
        per row through units of bandwidth ``gain`` (N,) and rate limit ``rate`` (N,)."""
        return simulate_paths(targets, self.x_start, self.law, self.dt, gain, rate)

    def targets(self, t0s, make):
        """Targets (N, L): the command before each onset, ``make(t0, since_s, mem)`` after."""
        T = np.tile(self.cmd, (len(t0s), 1))
        for i, t0 in enumerate(t0s):
            since = (self.steps[t0:] - t0) * self.dt
            T[i, t0:] = make(t0, since, self.x_nom[t0])
        return T


def _onset_grid(lo, hi, coarse, fine_steps):
    """Onset candidates: every step over the last ``fine_steps`` before ``hi`` (where the
    onsets of abrupt failures are), every ``coarse`` steps before that."""
    split = max(lo, hi - fine_steps)
    return np.unique(np.r_[np.arange(lo, split, coarse), np.arange(split, hi + 1)])


def _scan_all(pb: _Problem, makers, lo, hi, coarse):
    """Best onset of each parameter-free hypothesis in ``makers`` (list of target makers):
    the onset grid, then every step around each one's best not tried yet (at most two
    replica batches). Returns [(ss, t0, path)] in the order of ``makers``."""
    grid = _onset_grid(lo, hi, coarse, pb.fine_steps)
    T = np.concatenate([pb.targets(grid, mk) for mk in makers])
    X = pb.simulate(T)
    s = pb.ss(X).reshape(len(makers), grid.size)
    X = X.reshape(len(makers), grid.size, -1)
    best = []
    fines = []
    for i in range(len(makers)):
        j = int(np.argmin(s[i]))
        best.append((float(s[i, j]), int(grid[j]), X[i, j]))
        t0 = int(grid[j])
        near = np.arange(max(lo, t0 - coarse + 1), min(hi, t0 + coarse - 1) + 1)
        fines.append(near[~np.isin(near, grid)])
    if sum(f.size for f in fines):
        T = np.concatenate([pb.targets(f, mk) for f, mk in zip(fines, makers) if f.size])
        Xf = pb.simulate(T)
        sf = pb.ss(Xf)
        k = 0
        for i, f in enumerate(fines):
            if not f.size:
                continue
            j = int(np.argmin(sf[k:k + f.size]))
            if sf[k + j] < best[i][0]:
                best[i] = (float(sf[k + j]), int(f[j]), Xf[k + j])
            k += f.size
    return best


def _osc_linear(pb: _Problem, t0s, freqs, base_paths):
    """Least squares of a filtered sinusoid on top of each onset's base path.

    The replica's linear response to a sinusoid switched on at ``t0`` is its response to
    the one switched on at step 0, delayed by ``t0`` (a time-invariant filter), so the
    basis is filtered once per frequency and shifted for every onset.
    ``base_paths`` (len(t0s), L + 1). Returns (ss, t0 index, f index, (c_sin, c_cos)).
    """
    a, b = _lin_coeffs(pb.law, pb.dt)
    L = pb.steps.size
    ph = 2 * np.pi * freqs[:, None] * pb.steps[None, :] * pb.dt
    Z = np.zeros((freqs.size, 1))
    fs0 = first_order_filter(0.0, b, a, np.c_[Z, np.sin(ph)][:, :L + 1])
    fc0 = first_order_filter(0.0, b, a, np.c_[Z, np.cos(ph)][:, :L + 1])
    idx = pb.kx[None, :] - np.asarray(t0s)[:, None]            # (n_on, n)
    ok = idx >= 0
    idx = np.where(ok, idx, 0)
    fs = fs0[:, idx] * ok                                        # (n_f, n_on, n)
    fc = fc0[:, idx] * ok
    e = pb.y[None, :] - base_paths[:, pb.kx]                     # (n_on, n)
    s11 = np.einsum("fon,fon->fo", fs, fs)
    s22 = np.einsum("fon,fon->fo", fc, fc)
    s12 = np.einsum("fon,fon->fo", fs, fc)
    r1 = np.einsum("fon,on->fo", fs, e)
    r2 = np.einsum("fon,on->fo", fc, e)
    det = s11 * s22 - s12 ** 2
    good = det > 1e-12 * np.maximum(s11 * s22, 1e-300)
    dd = np.where(good, det, 1.0)
    c1 = np.where(good, (s22 * r1 - s12 * r2) / dd, 0.0)
    c2 = np.where(good, (s11 * r2 - s12 * r1) / dd, 0.0)
    ss = np.einsum("on,on->o", e, e)[None, :] - c1 * r1 - c2 * r2
    jf, it = np.unravel_index(int(np.argmin(ss)), ss.shape)
    return float(ss[jf, it]), int(it), int(jf), (float(c1[jf, it]), float(c2[jf, it]))


def _osc_polish(pb: _Problem, t0, mode, amp, freq, phase, rounds: int = 3,
                f_min: float = 0.02):
    """Refine (amplitude, frequency, phase) through the exact replica (rate limits
    included): a shrinking 5 x 5 x 5 grid about the best, one replica batch a round."""
    mem = pb.x_nom[t0]
    since = (pb.steps[t0:] - t0) * pb.dt
    base = pb.cmd[t0:] if mode == "add" else np.full(since.size, mem)
    # an oscillation within the travel: a larger amplitude only saturates
    a_max = pb.law.max_pos - pb.law.min_pos
    p = np.array([min(max(amp, 1e-3), a_max), freq, phase])
    span = np.array([0.5, 0.08, 0.6])          # relative (amplitude, frequency), absolute phase
    u = np.linspace(-1.0, 1.0, 5)
    best_ss = np.inf
    for _ in range(rounds):
        A = np.minimum(p[0] * np.exp(span[0] * u), a_max)
        F = np.clip(p[1] * np.exp(span[1] * u), f_min, 25.0)
        P = p[2] + span[2] * u
        G = np.array(np.meshgrid(A, F, P, indexing="ij")).reshape(3, -1).T
        T = np.tile(pb.cmd, (G.shape[0], 1))
        T[:, t0:] = base[None, :] + G[:, :1] * np.sin(2 * np.pi * G[:, 1:2] * since[None, :]
                                                     + G[:, 2:3])
        ss = pb.ss(pb.simulate(T))
        i = int(np.argmin(ss))
        if ss[i] < best_ss:
            best_ss, p = float(ss[i]), G[i]
        span = span / 2.5
    return best_ss, p


def _runaway_units(pb: _Problem, d, rate, t0, ss, unit_range, lo, hi, coarse):
    """The runaway of direction ``d`` and ramp ``rate`` (``inf``: hard-over) through units
    across ``unit_range`` (3 bandwidths x 5 rate limits, the ends included) at onsets
    about ``t0``: the best ``(ss, t0)``, or the given one when no unit does better."""
    law = pb.law
    lim = law.max_pos if d > 0 else law.min_pos
    (g_lo, g_hi), (r_lo, r_hi) = unit_range
    G, Rr = np.meshgrid(np.linspace(g_lo, g_hi, 3), np.linspace(r_lo, r_hi, 5), indexing="ij")
    G, Rr = G.ravel(), Rr.ravel()
    t0s = np.arange(max(lo, t0 - coarse), min(hi, t0 + coarse) + 1)
    if np.isinf(rate):
        mk = lambda t0_, s, m: np.full(s.size, lim)
    else:
        mk = lambda t0_, s, m: np.clip(m + d * rate * s, law.min_pos, law.max_pos)
    T = pb.targets(t0s, mk)                                     # (n_on, L)
    TT = np.repeat(T, G.size, axis=0)
    sf = pb.ss(pb.simulate(TT, np.tile(G, t0s.size), np.tile(Rr, t0s.size)))
    k = int(np.argmin(sf))
    if sf[k] < ss:
        return float(sf[k]), int(t0s[k // G.size])
    return ss, t0


def _sensor_hypotheses(pb: _Problem, lo, hi, add, s2, bias_sd):
    """Failures of the position sensor itself (the surface healthy, the replica right):
    after the onset the reading is the replica plus a bias ``b`` (``sensor_bias``), plus
    a drift ``d (t - t0)`` (``sensor_drift``), or holds one value exactly (``stuck``: no
    noise at all). Least squares in closed form for every onset step."""
    e = pb.y - pb.x_nom[pb.kx]                         # residual against the replica
    t0s = np.arange(lo, hi + 1)
    after = pb.kx[None, :] > t0s[:, None]              # (n_on, n)
    na = after.sum(axis=1)
    ok = na >= 2
    ee = e[None, :] * after
    tot = float(e @ e)
    # bias: b = mean of e after t0
    sb = ee.sum(axis=1)
    ss_b = tot - np.where(ok, sb ** 2 / np.maximum(na, 1), 0.0)
    i = int(np.argmin(np.where(ok, ss_b, np.inf)))
    b = float(sb[i] / max(na[i], 1))
    half = 1.96 * math.sqrt(s2 / max(int(na[i]), 1) + bias_sd ** 2)
    add("sensor_bias", float(ss_b[i]), 2, int(t0s[i]), b, (b - half, b + half), {"bias_deg": b})
    # drift: e = d (t - t0) after t0
    tau = np.clip(pb.kx[None, :] - t0s[:, None], 0, None) * pb.dt * after
    stt = np.einsum("ij,ij->i", tau, tau)
    ste = tau @ e
    ss_d = tot - np.where(stt > 0, ste ** 2 / np.where(stt > 0, stt, 1.0), 0.0)
    i = int(np.argmin(np.where(ok, ss_d, np.inf)))
    d = float(ste[i] / stt[i]) if stt[i] > 0 else 0.0
    add("sensor_drift", float(ss_d[i]), 2, int(t0s[i]), d, None, {"drift_dps": d})
    # stuck: the trailing samples all equal (to the bit) from some sample k on
    y = pb.y
    changed = np.flatnonzero(np.r_[True, y[1:] != y[:-1]])
    k = int(changed[-1])                               # start of the trailing constant run
    if pb.n - k >= 3:
        before = e[:k]
        add("sensor_stuck", float(before @ before), 1, int(pb.kx[k]), float(y[k]), None,
            {"value_deg": float(y[k])})


def isolate_surface(yc: np.ndarray, samp_steps: np.ndarray, delay: int, cmd: np.ndarray,
                    x_nom: np.ndarray, law: ActuatorLaw, dt_s: float, sigma: float,
                    bias_sd: float, alarm_step: int,
                    opts: IsolationOptions = IsolationOptions(),
                    end_step: Optional[int] = None,
                    unit_range: Optional[Tuple[Tuple[float, float], Tuple[float, float]]] = None
                    ) -> List[HypothesisFit]:
    """Fit every hypothesis to one surface around an alarm; best (lowest BIC) first.

    Parameters
    ----------
    yc : (m,) bias-corrected position samples, deg, at simulation steps ``samp_steps``
    delay : the sensor's delay, steps
    cmd : (n,) the FCS's command of the surface, deg
    x_nom : (n + 1,) the replica driven by the command
    law : the surface's actuator law
    sigma, bias_sd : the sensor's noise sd and the bias estimate's sd, deg
    alarm_step : the simulation step of the alarm
    end_step : optional, the last step with data (a record held after it is ignored)
    unit_range : optional ``((gain_lo, gain_hi), (rate_lo, rate_hi))``, 1/s and deg/s: the
        bandwidths and rate limits the stated tolerances allow the unit. A runaway drives
        the actuator at its rate limit over most of the travel, where the run's
        manoeuvres seldom took it before the failure, so the runaway is also fitted
        through units across this range (two more parameters).
    """
    dt = float(dt_s)
    n = cmd.size
    back = int(round(opts.lookback_s / dt))
    k0 = max(0, alarm_step - delay - back - 1)
    k1 = min(n, alarm_step + int(round(opts.window_s / dt)))
    if end_step is not None:
        k1 = max(min(k1, int(end_step)), min(n, alarm_step + 5))
    pb = _Problem(yc, samp_steps, delay, cmd, x_nom, law, dt, sigma, k0, k1)
    pb.fine_steps = int(round(opts.fine_s / dt))
    if pb.n < 4:
        raise InputError("too few samples around the alarm to isolate")
    lo_t, hi_t = 0, max(0, alarm_step - delay - k0)
    lnn = np.log(pb.n)
    s2 = sigma ** 2
    fits: List[HypothesisFit] = []

    def add(kind, ss, k, t0, est, interval, params, penalty=0.0):
        fits.append(HypothesisFit(kind, ss / s2 + k * lnn + penalty, ss, (k0 + t0) * dt, est,
                                  interval, params))

    ss0 = float(pb.ss(pb.x_nom[None, :])[0])
    add("none", ss0, 0, hi_t, None, None, {})
    # jam: from the position at onset to where it sticks, at the rate limit (the
    # position it sticks at from the last third of the samples, where it has settled)
    p_j = float(pb.y[-max(2, pb.n // 3):].mean())
    R_lim = law.rate_limit

    def jam_maker(p):
        return lambda t0, s, m: m + np.sign(p - m) * np.minimum(R_lim * s, abs(p - m))

    makers = [jam_maker(p_j),                                 # jam
              lambda t0, s, m: np.zeros(s.size)]              # float
    runs = []
    # a runaway goes the way the surface left the replica (at the window's end)
    tail = pb.y[-max(2, pb.n // 3):] - pb.x_nom[pb.kx[-max(2, pb.n // 3):]]
    for d in ((1.0,) if tail.mean() >= 0 else (-1.0,)):
        lim = law.max_pos if d > 0 else law.min_pos
        for rate in opts.runaway_rates_dps:
            runs.append((d, rate))
            if np.isinf(rate):
                makers.append(lambda t0, s, m, lim=lim: np.full(s.size, lim))
            else:
                makers.append(lambda t0, s, m, d=d, rate=rate:
                              np.clip(m + d * rate * s, law.min_pos, law.max_pos))
    scans = _scan_all(pb, makers, lo_t, hi_t, opts.coarse_step)
    # jam: the position re-estimated from the samples where the fitted path has settled
    ss, t0, path = scans[0]
    settled = (pb.kx > t0) & (np.abs(path[pb.kx] - p_j) < 0.02)
    yj = pb.y[settled] if settled.sum() >= 2 else pb.y[-2:]
    est = float(yj.mean())
    if abs(est - p_j) > 1e-9:
        path = pb.simulate(pb.targets([t0], jam_maker(est)))[0]
        ss_ref = float(pb.ss(path[None, :])[0])
        if ss_ref < ss:
            ss = ss_ref
        else:
            est = p_j
    half = 1.96 * math.sqrt(s2 / yj.size + bias_sd ** 2)
    # a float is the jam that sticks at 0 deg: the jam's position parameter must earn its
    # place as a likelihood-ratio test at 1e-3 would demand, not only by ln n
    extra = max(0.0, CHI2_1DOF_AT_1E3 - lnn)
    add("jam", ss, 2, t0, est, (est - half, est + half),
        {"position_deg": est, "offset_deg": est - float(pb.x_nom[t0])}, extra)
    # float: where it settles (the last quarter of the samples after the onset)
    ss, t0, _ = scans[1]
    after = pb.kx > t0
    ya = pb.y[after] if after.any() else pb.y[-1:]
    tail = ya[-max(1, ya.size // 4):]
    est_f = float(tail.mean())
    half = 1.96 * math.sqrt(s2 / tail.size + bias_sd ** 2)
    add("float", ss, 1, t0, est_f, (est_f - half, est_f + half), {"position_deg": est_f})
    # runaway: the best direction and rate, the rate refined between its grid neighbours
    i = int(np.argmin([sc[0] for sc in scans[2:]]))
    (ss, t0, _), (d, rate) = scans[2 + i], runs[i]
    if np.isfinite(rate):
        # a ramp: its rate from the slope of the samples after the lag's transient
        t_after = (pb.kx - t0) * dt
        late = t_after > 0.15
        if late.sum() >= 5:
            slope = np.polyfit(t_after[late], pb.y[late], 1)[0]
            # no slower than the slowest rate tried: a slower ramp is a jam over the window
            r_hat = max(abs(float(slope)), min(opts.runaway_rates_dps))
        else:
            r_hat = rate
        fine = np.r_[np.maximum(r_hat * 2.0 ** (np.arange(-4, 5) / 32.0),
                                min(opts.runaway_rates_dps)), rate]
        t0s = _onset_grid(lo_t, hi_t, opts.coarse_step, pb.fine_steps)
        mk = [(lambda t0_, s, m, r=r: np.clip(m + d * r * s, law.min_pos, law.max_pos))
              for r in fine]
        T = np.concatenate([pb.targets(t0s, f) for f in mk])
        sf = pb.ss(pb.simulate(T))
        k = int(np.argmin(sf))
        if sf[k] < ss:
            ss, rate, t0 = float(sf[k]), float(fine[k // t0s.size]), int(t0s[k % t0s.size])
    k_run = 2 if np.isinf(rate) else 3
    if unit_range is not None:
        ss, t0 = _runaway_units(pb, d, rate, t0, ss, unit_range, lo_t, hi_t, opts.coarse_step)
        k_run += 2
    add("runaway", ss, k_run, t0, d, None, {"direction": d, "rate_dps": float(rate)})
    # oscillatory: added to the command, or replacing it about the onset position
    lo_f, hi_f, nf = opts.osc_freqs_hz
    freqs = np.geomspace(lo_f, hi_f, int(nf))
    # an oscillation shows itself by reversing: slower than half a cycle over the data
    # after the alarm (the window, or less where the run was cut) it is a ramp or a
    # hard-over to the data, which the simpler hypotheses describe
    span_s = max(float(pb.kx.max() - hi_t) * dt, dt)
    f_min = 0.5 / min(opts.window_s, span_s)
    freqs = freqs[freqs >= f_min] if (freqs >= f_min).any() else freqs[-1:]
    grid = _onset_grid(lo_t, hi_t, opts.coarse_step, pb.fine_steps)
    grid = grid[::max(1, grid.size // opts.osc_onsets)]   # the sinusoid's fit is not sharp
    lin = []
    for mode in ("add", "replace"):
        if mode == "add":
            base = np.tile(pb.x_nom, (grid.size, 1))
        else:
            base = pb.simulate(pb.targets(grid, lambda t0, s, m: np.full(s.size, m)))
        lin.append(_osc_linear(pb, grid, freqs, base) + (mode,))
    ss, it, jf, (c1, c2), mode = min(lin, key=lambda b: b[0])   # polish the better mode
    amp = float(np.hypot(c1, c2))
    phase = float(np.arctan2(c2, c1))
    ss, p = _osc_polish(pb, int(grid[it]), mode, amp, float(freqs[jf]), phase,
                        f_min=float(freqs[0]))
    best = (ss, int(grid[it]), mode, p)
    ss, t0, mode, p = best
    A = float(abs(p[0]))
    # the frequency and onset were scanned: a scan of noise alone finds some sinusoid, so
    # the cells count in the penalty as for a scan statistic at SCAN_LEVEL (Bonferroni:
    # P(max of the cells' chi2_2 > 2x) <= cells e^-x), on top of the parameters' ln n
    add("oscillatory", ss, 4, t0, A, None,
        {"amplitude_deg": A, "frequency_hz": float(p[1]), "mode_add": float(mode == "add")},
        2.0 * np.log(freqs.size * grid.size / SCAN_LEVEL))
    if opts.sensor_faults:
        _sensor_hypotheses(pb, lo_t, hi_t, add, s2, bias_sd)
    fits.sort(key=lambda f: f.bic)
    return fits
