"""Sensor monitors of the ``monitor`` design: failures of the motion sensors themselves.

Three tests, each from the nominal sensor specification only (noise, bias, scale factor,
rate and delay with their stated tolerances), none trained on a failure:

``stuck`` (every signal read)
    A healthy sensor's output carries white noise of stated, non-zero sd, so two of its
    updates are never bit-identical; a stuck sensor is not updated. The test alarms when
    ``stuck_updates`` consecutive updates repeat the same value exactly (an event of
    probability zero for a healthy unit: no budget is spent on it).

``noise`` (rate gyros)
    The second difference of a gyro's samples is, without failure, ``N(0, 6 sigma^2)``
    noise plus the rate's own curvature (small at the gyros' 100 Hz). Every third one is
    taken (independent), and the median of their absolute values over ``noise_window``
    of them is tested against the binomial tail of the stated noise's upper bound
    (``noise_sd (1 + noise_tolerance)``): the median ignores the few samples where a
    manoeuvre's jerk adds curvature. Budget: Bonferroni over the tests per hour.

``kinematic`` (rate gyros p, q, r)
    The body rates follow from the attitude's rates (the Euler kinematics, exact for
    any aircraft, turbulence and manoeuvre):
    ``p = phi' - psi' sin(theta)``, ``q = theta' cos(phi) + psi' cos(theta) sin(phi)``,
    ``r = -theta' sin(phi) + psi' cos(theta) cos(phi)``. On blocks of ``block_s`` the
    block-mean gyro is compared with the rates from the differences of the attitude
    (each signal shifted by its nominal delay). What the tolerances leave unknown per
    run - the gyro's bias, its scale factor, the delays' tolerance and the attitude's
    sample-and-hold - is estimated online with its stated prior and carried in the
    statistic, exactly as the position monitors do (:func:`toolbox.fdi.monitor.nuisance.nuisance_glr`,
    regressors: 1, the rate, the rate's derivative); the window-limited GLR holds its
    share of the budget (Bonferroni over the windows). The noise sd of a block residual
    is the stated upper bound of the gyro's and of the attitude differences' (the
    attitude's noise enters a window's sum only at its two ends, so the statistic is
    conservative for long windows).

After a kinematic alarm, the failure's kind is chosen by BIC among a step (``bias``), a
ramp (``drift``) and a gain change (``scale``: the residual proportional to the rate),
each with its onset, fitted to the residual corrected by the estimate frozen at the
alarm; ``stuck`` and ``noise`` alarms name their kind directly (a stuck or noisy gyro also
upsets the kinematics, so their evidence is preferred when they alarm on the same
signal).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.flight.control import MEAS_NAMES
from toolbox.lazy import lazy_module

stats = lazy_module("scipy.stats")

__all__ = ["SensorMonitorOptions", "SensorAlarms", "SensorMonitor", "stuck_alarms",
           "GYROS", "STUCK_SIGNALS"]

GYROS = ("p", "q", "r")
#: signals whose stuck output is tested (every motion sensor the design reads)
STUCK_SIGNALS = ("p", "q", "r", "phi", "theta", "psi", "alpha", "beta", "vt", "alt",
                 "nx", "ny", "nz", "elevator", "aileron", "rudder")
_HOUR_S = 3600.0


@dataclass(frozen=True)
class SensorMonitorOptions:
    """Settings of the sensor monitors (none depends on a failure's size).

    Attributes
    ----------
    stuck_updates : int
        Consecutive bit-identical updates that make a stuck sensor.
    noise_window : int
        Independent second differences per noise test (every third sample).
    block_s : float
        Block of the kinematic residual, s.
    windows : tuple of int
        GLR windows of the kinematic test, blocks.
    guard_s, arm_s : float
        The kinematic estimate uses blocks at least ``guard_s`` old; no alarm before
        ``arm_s``.
    fit_back_s, fit_after_s : float
        The kind's fit: from ``fit_back_s`` before the kinematic alarm to ``fit_after_s``
        after it.
    prefer_s : float
        Alarms within this of the first are weighed together: the most specific test's
        names the signal and kind.
    """

    stuck_updates: int = 5
    noise_window: int = 24
    block_s: float = 0.1
    windows: Tuple[int, ...] = (1, 2, 4, 8, 16, 32)
    guard_s: float = 5.0
    arm_s: float = 6.0
    fit_back_s: float = 3.0
    fit_after_s: float = 3.0
    prefer_s: float = 1.0

    def __post_init__(self):
        if int(self.stuck_updates) != self.stuck_updates or self.stuck_updates < 2:
            raise InputError("stuck_updates must be a whole number >= 2")
        if int(self.noise_window) != self.noise_window or self.noise_window < 4:
            raise InputError("noise_window must be a whole number >= 4")
        if not (self.block_s > 0 and self.guard_s > 0 and self.arm_s >= self.guard_s):
            raise InputError("block_s and guard_s must be positive and arm_s at least guard_s")


@dataclass(frozen=True, eq=False)
class SensorAlarms:
    """Per run: the first sensor alarm (s, inf if none), the signal and kind it names
    (None if none), the kind's estimate (display units; NaN if none) and every alarm
    episode's start (s)."""

    first_alarm_s: np.ndarray
    signal: List[Optional[str]]
    kind: List[Optional[str]]
    estimate: np.ndarray
    alarm_starts_s: List[List[float]]


def stuck_alarms(M: np.ndarray, period: Sequence[int], updates: int) -> np.ndarray:
    """Per run and signal of ``M`` (R, n, S): the first step (int, -1: none) at which the
    signal has repeated one value exactly over ``updates`` consecutive updates of its
    sensor (updates every ``period[s]`` steps)."""
    R, n, S = M.shape
    out = np.full((R, S), -1)
    for s in range(S):
        per = max(1, int(period[s]))
        y = M[:, ::per, s]
        if y.shape[1] < updates:
            continue
        with np.errstate(invalid="ignore"):
            same = y[:, 1:] == y[:, :-1]                 # NaN never equal: no data, no alarm
        # runs of `updates - 1` consecutive equalities
        c = np.cumsum(np.c_[np.zeros((R, 1)), same], axis=1)
        k = updates - 1
        full = (c[:, k:] - c[:, :-k]) >= k               # ends at update index j + k
        hit = full.any(axis=1)
        first = np.argmax(full, axis=1) + k
        out[:, s] = np.where(hit, first * per, -1)
    return out


class NominalSignals:
    """What the sensor and air-data monitors share: the measured signals aligned by their
    sensors' nominal delays, and the stated bounds of their noise. A subclass sets
    ``delay`` (samples per measured signal), ``sensors`` (the nominal suite) and
    ``to_model`` (the factor from a signal's sensor units to model units)."""

    def _sig(self, M, name):
        """A signal shifted back by its sensor's nominal delay (the last value held)."""
        a = M[:, :, MEAS_NAMES.index(name)]
        d = int(self.delay[MEAS_NAMES.index(name)])
        if d:
            a = np.concatenate([a[:, d:], np.repeat(a[:, -1:], d, axis=1)], axis=1)
        return a

    def _sd(self, name):
        """The stated upper bound of a signal's noise sd, model units."""
        s = self.sensors.spec(name)
        return s.noise_sd * (1.0 + s.noise_tolerance) * self.to_model[name]


class SensorMonitor(NominalSignals):
    """The sensor monitors of one configuration (built once by the design).

    Parameters
    ----------
    knowledge : DesignerKnowledge  its ``dt_s`` and nominal ``sensors``
    false_alarms_per_hour : float  this monitor's share of the budget (split evenly over
        the gyros' noise and kinematic tests)
    signals : the measured signals the design reads (stuck tests on these)
    """

    def __init__(self, knowledge, false_alarms_per_hour: float,
                 options: SensorMonitorOptions = SensorMonitorOptions(),
                 signals: Sequence[str] = STUCK_SIGNALS):
        from toolbox.fdi.monitor.residual import glr_windows_threshold
        from toolbox.flight.sensors import TO_MODEL

        r = float(false_alarms_per_hour)
        if not (np.isfinite(r) and r > 0):
            raise InputError(f"false-alarm budget must be a positive rate per hour, got {r}")
        self.opts = options
        self.dt = float(knowledge.dt_s)
        self.sensors = knowledge.sensors
        self.signals = tuple(s for s in signals if s in MEAS_NAMES)
        self.period = knowledge.sensors.period_steps(self.dt)
        self.delay = knowledge.sensors.delay_steps(self.dt)
        self.to_model = TO_MODEL
        per_test = r / (2.0 * len(GYROS))              # noise and kinematic, per gyro
        # noise: tests every noise_window independent samples (every third update)
        per_g = int(self.period[MEAS_NAMES.index("p")])
        self.noise_test_s = 3 * per_g * self.dt * options.noise_window
        p_test = per_test * self.noise_test_s / _HOUR_S
        W = int(options.noise_window)
        # the median exceeds x when at least m of W samples do: the largest per-sample
        # exceedance probability q whose binomial tail holds p_test
        m = W // 2 + 1
        lo, hi = 1e-12, 0.5
        for _ in range(80):
            q = 0.5 * (lo + hi)
            if stats.binom.sf(m - 1, W, q) > p_test:
                hi = q
            else:
                lo = q
        self.noise_z = float(stats.norm.isf(lo / 2.0))   # |N(0,1)| exceeds it with prob lo
        self.B = max(1, int(round(options.block_s / self.dt)))
        self.T = self.B * self.dt
        self.kin_threshold = glr_windows_threshold(per_test, self.T, len(options.windows))

    # ------------------------------------------------------------------ signals
    # ------------------------------------------------------------------ noise
    def noise_tests(self, M):
        """Per run and gyro: the first step of a noise alarm (-1: none)."""
        R, n = M.shape[0], M.shape[1]
        W = int(self.opts.noise_window)
        out = np.full((R, len(GYROS)), -1)
        for g, name in enumerate(GYROS):
            j = MEAS_NAMES.index(name)
            per = int(self.period[j])
            y = M[:, ::per, j]
            d2 = (y[:, 2:] - 2.0 * y[:, 1:-1] + y[:, :-2])[:, ::3]
            nt = d2.shape[1] // W
            if nt < 1:
                continue
            a = np.abs(d2[:, :nt * W]).reshape(R, nt, W)
            with np.errstate(invalid="ignore"):
                med = np.median(a, axis=2)
                above = med > self.noise_z * np.sqrt(6.0) * self._sd(name)
            above &= np.isfinite(med)
            # held over two consecutive windows: a noisier sensor stays noisy, a
            # manoeuvre's curvature passes (one fault-free default run in 3,700 had one
            # window above the bound during the roll doublet)
            above[:, 1:] &= above[:, :-1]
            above[:, 0] = False
            hit = above.any(axis=1)
            k = np.argmax(above, axis=1)
            # the step at the end of the first window above the bound
            out[:, g] = np.where(hit, ((k + 1) * W * 3 + 2) * per, -1)
        return out

    # ------------------------------------------------------------------ kinematics
    def kinematic_residuals(self, M):
        """Block residuals ``e`` (R, nb, 3) of the gyros against the attitude's rates and
        the regressors ``phi`` (R, nb, 3, 3): 1, the block-mean rate, its derivative."""
        R, n = M.shape[0], M.shape[1]
        B, T = self.B, self.T
        nb = n // B - 1
        att = {k: self._sig(M, k) for k in ("phi", "theta", "psi")}
        with np.errstate(invalid="ignore"):
            psi = att["psi"]
            ok = np.isfinite(psi)
            un = np.where(ok, psi, 0.0)
            un = np.unwrap(un, axis=1)
            att["psi"] = np.where(ok, un, np.nan)
        # attitude means over blocks centred at the block boundaries kB (k = 1 .. nb)
        h = B // 2

        def centred(a):
            c = np.concatenate([np.zeros((R, 1)), np.cumsum(a, axis=1)], axis=1)
            k = np.arange(1, nb + 2) * B
            lo, hi = np.clip(k - h, 0, n), np.clip(k - h + B, 0, n)
            return (c[:, hi] - c[:, lo]) / np.maximum(hi - lo, 1)

        A = {k: centred(v) for k, v in att.items()}               # (R, nb + 1)
        dA = {k: np.diff(v, axis=1) / T for k, v in A.items()}    # over block k .. k + 1
        mid = {k: 0.5 * (v[:, 1:] + v[:, :-1]) for k, v in A.items()}
        ph, th = mid["phi"], mid["theta"]
        fd, td, sd = dA["phi"], dA["theta"], dA["psi"]
        kin = np.stack([fd - sd * np.sin(th),
                        td * np.cos(ph) + sd * np.cos(th) * np.sin(ph),
                        -td * np.sin(ph) + sd * np.cos(th) * np.cos(ph)], axis=2)
        gy = np.stack([self._sig(M, g) for g in GYROS], axis=2)
        gm = gy[:, B:(nb + 1) * B].reshape(R, nb, B, 3).mean(axis=2)   # blocks 1 .. nb
        e = gm - kin
        # the last samples of a run are held by the delay alignment (each signal by its
        # own delay): the blocks that reach them carry no information
        held = max(int(self.delay[MEAS_NAMES.index(k)]) for k in GYROS + ("phi", "theta", "psi"))
        e[:, max(0, (n - held - h) // B - 1):] = np.nan
        der = np.zeros_like(gm)
        der[:, 1:-1] = (gm[:, 2:] - gm[:, :-2]) / (2 * T)
        phi = np.stack([np.ones_like(gm), gm, der], axis=3)
        return e, phi

    def _kin_sigma(self, g, parts: bool = False):
        """Upper bound of a block residual's noise sd for gyro ``g`` (model units); with
        ``parts``: the gyro's (white) and the attitude differences' (telescoping over a
        window) apart."""
        B, T = self.B, self.T

        def var_rate(name):
            j = MEAS_NAMES.index(name)
            n_att = max(1, B // int(self.period[j]))
            return 2.0 * self._sd(name) ** 2 / n_att / T ** 2

        j = MEAS_NAMES.index(GYROS[g])
        v_g = self._sd(GYROS[g]) ** 2 / max(1, B // int(self.period[j]))
        if g == 0:
            v = var_rate("phi") + var_rate("psi")
        else:
            v = var_rate("theta") + var_rate("psi")
        if parts:
            return float(np.sqrt(v_g)), float(np.sqrt(v))
        return float(np.sqrt(v_g + v))

    def _kin_prior(self, g):
        """Prior sd of the kinematic regressors' coefficients: the gyro's bias, its scale
        factor, the delay mismatch (the tolerances of the gyro's and the attitude's
        delays and the attitude's sample-and-hold), s."""
        s = self.sensors.spec(GYROS[g])
        a = self.sensors.spec("theta")
        hold = 0.5 * (int(self.period[MEAS_NAMES.index("theta")]) - 1) * self.dt
        return np.array([s.bias_sd * self.to_model[GYROS[g]], s.scale_tolerance,
                         s.delay_tolerance_s + a.delay_tolerance_s + hold + self.dt])

    # ------------------------------------------------------------------ run
    def run(self, M, extra=None, extra_starts=None) -> SensorAlarms:
        """Every test on a batch of measurements ``(R, n, 16)``; ``extra`` per run: more
        candidates ``(time_s, signal, kind, estimate)`` (the air-data monitor's, the least
        specific), ``extra_starts`` their episode starts."""
        from toolbox.fdi.monitor.nuisance import nuisance_glr
        from toolbox.fdi.monitor.residual import episode_starts

        M = np.asarray(M, float)
        R, n = M.shape[0], M.shape[1]
        o = self.opts
        idx = [MEAS_NAMES.index(s) for s in self.signals]
        stuck = stuck_alarms(M[:, :, idx], self.period[idx], o.stuck_updates)
        noise = self.noise_tests(M)
        e, phi = self.kinematic_residuals(M)
        nb = e.shape[1]
        guard = max(int(round(o.guard_s / self.T)), max(o.windows) + 11)
        arm = int(np.ceil(o.arm_s / self.T))
        kin_first = np.full((R, 3), -1)
        kin_starts = [[np.zeros(0, int)] * 3 for _ in range(R)]
        kin_th = np.zeros((R, 3, 3))
        for g in range(3):
            sig, ends = self._kin_sigma(g, parts=True)
            prior = self._kin_prior(g)
            gg, th, _, _ = nuisance_glr(e[:, :, g], phi[:, :, g], sig, prior, guard, o.windows,
                                        sigma_ends=ends)
            above = gg > self.kin_threshold
            above[:, :arm] = False
            hit = above.any(axis=1)
            fa = np.where(hit, np.argmax(above, axis=1), -1)
            if hit.any():
                rows = np.flatnonzero(hit)
                gf, thf, _, _ = nuisance_glr(e[rows, :, g], phi[rows, :, g], sig, prior, guard,
                                             o.windows, freeze=fa[rows], sigma_ends=ends)
                gg[rows], th[rows] = gf, thf
                above = gg > self.kin_threshold
                above[:, :arm] = False
            kin_first[:, g] = fa
            at = np.where(fa >= 0, fa, nb - 1)
            keep = np.flatnonzero(prior > 0)           # a term stated absent stays at 0
            kin_th[:, g, keep] = th[np.arange(R), at]
            for i in np.flatnonzero(hit):
                kin_starts[i][g] = episode_starts(above[i])
        # block b's residual covers steps (b + 1) B .. (b + 2) B: its alarm at the end
        t_blk = (np.arange(nb) + 2) * self.T
        first = np.full(R, np.inf)
        sigs: List[Optional[str]] = [None] * R
        kinds: List[Optional[str]] = [None] * R
        est = np.full(R, np.nan)
        starts: List[List[float]] = [[] for _ in range(R)]
        for i in range(R):
            cand = []                                   # (time, priority, signal, kind, g)
            for s, name in enumerate(self.signals):
                if stuck[i, s] >= 0:
                    t = stuck[i, s] * self.dt
                    cand.append((t, 0, name, "stuck", -1))
            for g, name in enumerate(GYROS):
                if noise[i, g] >= 0:
                    cand.append((noise[i, g] * self.dt, 1, name, "noise", g))
                if kin_first[i, g] >= 0:
                    cand.append((t_blk[kin_first[i, g]], 2, name, "kinematic", g))
                    starts[i].extend(t_blk[kin_starts[i][g]].tolist())
            if extra is not None:
                for t, name, kind, v in extra[i]:
                    cand.append((float(t), 3, name, kind, -1, v))
                starts[i].extend(extra_starts[i])
            if not cand:
                continue
            starts[i].extend(c[0] for c in cand if c[3] != "kinematic" and c[1] < 3)
            t0 = min(c[0] for c in cand)
            # the most specific test alarming within prefer_s of the first names the
            # signal and kind: direct evidence (stuck, noise) over the gyros' kinematics,
            # these over the air-data monitor (which many failures upset)
            near = [c for c in cand if c[0] <= t0 + o.prefer_s]
            c = min(near, key=lambda c: (c[1], c[0]))
            first[i], sigs[i] = t0, c[2]
            if c[3] == "kinematic":
                kinds[i], est[i] = self._kind(e[i, :, c[4]], phi[i, :, c[4]],
                                              kin_th[i, c[4]], int(kin_first[i, c[4]]), c[4])
            elif c[1] == 3:
                kinds[i], est[i] = c[3], c[5]
            else:
                kinds[i] = c[3]
            starts[i] = sorted(set(round(float(s), 6) for s in starts[i]))
        return SensorAlarms(first, sigs, kinds, est, starts)

    def _kind(self, e, phi, th, alarm, g):
        """Bias, drift or scale by BIC on the corrected residual around the alarm; the
        estimate (display units: deg/s, deg/s per s, gain - 1)."""
        o = self.opts
        T = self.T
        lo = max(0, alarm - int(round(o.fit_back_s / T)))
        hi = min(e.size, alarm + int(round(o.fit_after_s / T)) + 1)
        r = (e - phi @ th)[lo:hi]
        rate = phi[lo:hi, 1]
        ok = np.isfinite(r) & np.isfinite(rate)
        r, rate = np.where(ok, r, 0.0), np.where(ok, rate, 0.0)
        n = int(ok.sum())
        if n < 4:
            return "bias", np.nan
        s2 = self._kin_sigma(g) ** 2
        t = np.arange(r.size) * T
        best = None
        for t0 in range(0, min(r.size - 2, alarm - lo + 1)):
            after = (np.arange(r.size) >= t0) & ok
            for kind, x in (("bias", after * 1.0), ("drift", after * (t - t[t0])),
                            ("scale", after * rate)):
                xx = float(x @ x)
                if xx <= 0:
                    continue
                c = float(x @ r) / xx
                ss = float(r @ r) - c * c * xx
                if best is None or ss < best[0]:
                    best = (ss, kind, c)
        if best is None:
            return "bias", np.nan
        _, kind, c = best
        unit = self.to_model[GYROS[g]]
        return kind, (c if kind == "scale" else c / unit)
