"""Sensor tests of the augmented filter design: the gyros against the attitudes' rates.

The filter's innovations mix a gyro's failure with what its disturbance and bias states
take up, so a gyro's bias, drift or scale factor leaves little that names it. The Euler
kinematics give each body rate exactly from the attitude and its rates, whatever the
aircraft, its gusts or its manoeuvres do::

    p = phi' - sin(theta) psi'
    q = cos(phi) theta' + sin(phi) cos(theta) psi'
    r = -sin(phi) theta' + cos(phi) cos(theta) psi'

:func:`kinematic_residuals` forms, on blocks of :attr:`SensorTestOptions.block_s`, the
block-mean gyro less the body rate from the block-mean attitudes' differences (each
signal first moved back by its stated delay). A window's sum of these residuals is the
gyro's integral less the attitude's change: the attitude's noise enters at the window's
two ends only. What a healthy unit leaves in it - its bias, its scale factor within
tolerance, the delays' tolerance - is estimated per run by ridge least squares on the
blocks up to a gap before the window (regressors: 1, the gyro's rate, the rate's
derivative; priors the stated tolerances), and subtracted.

Statistics per gyro and block (:func:`window_residuals`): the window sums (two windows,
:attr:`SensorTestOptions.windows_s`) and a scale-factor sum (the residual times the
gyro's rate over the longer window, over the rate's root sum of squares), each divided
by its fault-free spread at that block of the run (every run flies the same pilot
script; measured on the calibration flights, :func:`fault_free_profile`). The test's
statistic is the largest square over gyros and sums; its threshold comes from the tail
of the statistic on the fault-free calibration flights
(:func:`toolbox.fdi.augmented.tail.fit_tail`) at the test's share of the design's
budget, never below the calibration flights' largest statistic (:class:`SensorTests`).
The profiles are cross-fitted (each half of the calibration flights divided by the
other half's profile for the tail fit), as the matched tests' are.

Isolation (:meth:`SensorTests.name_fault`): the gyro whose statistic is largest at the
alarm; its kind by least squares on the integrated residual from each candidate onset
up to :attr:`SensorTestOptions.after_s` after the alarm: a bias (a ramp of the
integral), a drift (a parabola) or a scale factor (the gyro's integrated rate), the
smallest residual sum of squares; a noise increase where the gyro's second differences
are :attr:`SensorTestOptions.noise_ratio` times the stated noise's (median, so a
manoeuvre's jerk does not count).

:func:`stuck_units` extends the stuck-unit test to every motion sensor the design reads
(the air data and the accelerometers beside the filter's signals).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from toolbox.errors import InputError

__all__ = ["SensorTestOptions", "SensorTests", "kinematic_residuals", "window_residuals",
           "fault_free_profile", "stuck_units", "GYROS", "ATTITUDES", "READ_SIGNALS"]

GYROS = ("p", "q", "r")
ATTITUDES = ("phi", "theta", "psi")
#: the motion sensors the design reads (no surface position)
READ_SIGNALS = ("p", "q", "r", "phi", "theta", "psi", "alpha", "beta", "vt", "alt",
                "nx", "ny", "nz")


@dataclass(frozen=True)
class SensorTestOptions:
    """The gyro kinematic test's settings (see the module docstring)."""

    #: block length (s)
    block_s: float = 0.1
    #: the window sums' lengths (s)
    windows_s: Tuple[float, ...] = (0.5, 2.0)
    #: the per-run nuisance estimate uses blocks ending this long before a window
    gap_s: float = 0.5
    #: no statistic before this much of the run has been flown (the estimate's data)
    start_s: float = 3.0
    #: the test's share of the design's false-alarm budget
    share: float = 0.1
    #: prior sd of the unit's scale error and of the delays' mismatch (s); the bias's is
    #: the specification's
    scale_sd: float = 0.005
    delay_sd_s: float = 0.015
    #: the isolation's data: from this long before the alarm to ``after_s`` after it (the
    #: kind is named that long after the alarm: a bias, a drift and a scale factor need
    #: a second or two of the fault to differ)
    fit_before_s: float = 3.0
    after_s: float = 2.0
    #: a gyro whose second differences are this many times the stated noise's is noisy
    noise_ratio: float = 3.0
    #: a drift or a scale factor is named only where its fit leaves at most this share
    #: of the bias fit's residual sum of squares
    other_kind_rss: float = 0.8
    #: the fault-free profile: the largest spread within this many blocks either side
    profile_width: int = 3

    def __post_init__(self):
        if not (self.block_s > 0 and all(w >= self.block_s for w in self.windows_s)
                and self.windows_s):
            raise InputError("SensorTestOptions: windows must be at least one block long")
        if not 0.0 < self.share < 1.0:
            raise InputError(f"SensorTestOptions.share must lie in (0, 1), got {self.share}")


def _index(names: Sequence[str]):
    from toolbox.flight.control import MEAS_NAMES

    return [MEAS_NAMES.index(s) for s in names]


def _aligned(raw: np.ndarray, delays: np.ndarray) -> np.ndarray:
    """Each signal moved back by its stated delay (whole steps; the last samples held)."""
    out = np.empty_like(raw)
    n = raw.shape[1]
    for c, d in enumerate(np.asarray(delays, int)):
        d = int(min(max(d, 0), n - 1))
        out[:, :n - d, c] = raw[:, d:, c]
        out[:, n - d:, c] = raw[:, -1:, c]
    return out


def kinematic_residuals(measurements: np.ndarray, delays_steps: np.ndarray, block: int):
    """The block means the gyros' kinematic residuals are made of.

    ``measurements`` (runs, n, 16) model units in ``MEAS_NAMES`` order; ``delays_steps``
    (16,) each signal's stated delay; ``block`` steps a block. Returns ``(g, a_mid, a)``:
    ``g`` (runs, nb - 1, 3) the gyros' mean over two neighbouring blocks (rad/s),
    ``a_mid`` the attitudes' (phi, theta, psi unwrapped) mean over the same two blocks,
    ``a`` (runs, nb, 3) the attitudes' block means (their differences are the Euler
    rates between block centres). NaN where a block holds a missing sample."""
    M = np.asarray(measurements, float)
    ig, ia = _index(GYROS), _index(ATTITUDES)
    d = np.asarray(delays_steps, int)
    sig = _aligned(M[:, :, ig + ia], d[ig + ia])
    runs, n = sig.shape[:2]
    nb = n // block
    B = sig[:, :nb * block].reshape(runs, nb, block, 6).mean(axis=2)
    gy = B[:, :, :3]
    att = B[:, :, 3:].copy()
    att[:, :, 2] = np.unwrap(np.nan_to_num(att[:, :, 2]), axis=1) + np.where(
        np.isfinite(att[:, :, 2]), 0.0, np.nan)
    gm = 0.5 * (gy[:, 1:] + gy[:, :-1])
    am = 0.5 * (att[:, 1:] + att[:, :-1])
    return gm, am, att


def body_rates(att_mid: np.ndarray, att_rate: np.ndarray) -> np.ndarray:
    """The body rates (p, q, r) from the Euler angles and their rates (last axis)."""
    phi, th = att_mid[..., 0], att_mid[..., 1]
    dphi, dth, dpsi = att_rate[..., 0], att_rate[..., 1], att_rate[..., 2]
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(th), np.cos(th)
    return np.stack([dphi - st * dpsi, cp * dth + sp * ct * dpsi,
                     -sp * dth + cp * ct * dpsi], axis=-1)


def _ridge_cumulative(e: np.ndarray, X: np.ndarray, prior_var: np.ndarray, noise_var: float):
    """Ridge estimates of ``e ~ X beta`` from the first ``j`` blocks, for every ``j``:
    ``(runs, nb + 1, 3, p)`` (index ``j``: blocks ``0 .. j - 1``)."""
    ok = np.isfinite(e) & np.all(np.isfinite(X), axis=-1)
    e0 = np.where(ok, e, 0.0)
    X0 = np.where(ok[..., None], X, 0.0)
    XX = np.einsum("rbci,rbcj->rbcij", X0, X0) / noise_var
    Xe = np.einsum("rbci,rbc->rbci", X0, e0) / noise_var
    z = np.zeros(XX.shape[:1] + (1,) + XX.shape[2:])
    CXX = np.concatenate([z, np.cumsum(XX, axis=1)], axis=1)
    CXe = np.concatenate([z[..., 0], np.cumsum(Xe, axis=1)], axis=1)
    CXX = CXX + np.diag(1.0 / np.asarray(prior_var, float))
    return np.linalg.solve(CXX, CXe[..., None])[..., 0]


def window_residuals(measurements: np.ndarray, delays_steps: np.ndarray, dt_s: float,
                     bias_sd: np.ndarray, options: SensorTestOptions = SensorTestOptions()):
    """The test's sums before division by their fault-free spread.

    Returns ``(sums, (e, X, beta), rate)``: ``sums`` (runs, nb, 3, len(windows) + 1): per
    block and gyro, each window's sum of the residual less the unit's estimate (rad) and
    the scale-factor sum over the longest window (rad/s); NaN until :attr:`start_s` and
    where data are missing. ``e`` (runs, nb, 3) the residuals, ``X`` (runs, nb, 3, 3) the
    unit's regressors, ``beta`` (runs, nb + 1, 3, 3) the estimate from the blocks before
    each; ``rate`` (runs, nb, 3) the gyros' block rates (for the isolation)."""
    o = options
    block = max(1, int(round(o.block_s / dt_s)))
    Tb = block * dt_s
    gm, am, att = kinematic_residuals(measurements, delays_steps, block)
    kin = body_rates(am, (att[:, 1:] - att[:, :-1]) / Tb)
    e = gm - kin                                             # (runs, nb - 1, 3)
    runs, nb1 = e.shape[:2]
    dg = np.zeros_like(gm)
    dg[:, 1:] = (gm[:, 1:] - gm[:, :-1]) / Tb
    X = np.stack([np.ones_like(gm), gm, dg], axis=-1)        # bias, scale, delay
    prior = np.array([float(np.max(bias_sd)) ** 2, o.scale_sd ** 2, o.delay_sd_s ** 2])
    # the residual's block noise: the attitudes' block means differenced (an order)
    beta = _ridge_cumulative(e, X, prior, noise_var=(0.3 * np.pi / 180.0) ** 2)
    W = [max(1, int(round(w / o.block_s))) for w in o.windows_s]
    G = max(0, int(round(o.gap_s / o.block_s)))
    Wl = max(W)
    out = np.full((runs, nb1, 3, len(W) + 1), np.nan)
    start = max(int(round(o.start_s / o.block_s)), Wl + G + 1)
    bidx = np.arange(nb1)
    for j, w in enumerate(W + [Wl]):
        ref = np.clip(bidx - w - G + 1, 0, nb1)              # blocks before the window, gap
        B = beta[:, ref]                                     # (runs, nb1, 3, p)
        # the sum over the window of e - X beta (beta fixed for the window)
        c_e = np.concatenate([np.zeros((runs, 1, 3)), np.cumsum(np.nan_to_num(e), axis=1)], 1)
        c_X = np.concatenate([np.zeros((runs, 1, 3, 3)), np.cumsum(np.nan_to_num(X), axis=1)], 1)
        lo = np.clip(bidx - w + 1, 0, nb1)
        hi = bidx + 1
        if j < len(W):
            se = c_e[:, hi] - c_e[:, lo]
            sX = c_X[:, hi] - c_X[:, lo]
            out[:, :, :, j] = (se - np.einsum("rbcp,rbcp->rbc", sX, B)) * Tb
        else:
            ge = np.nan_to_num(gm * e)
            gX = np.nan_to_num(gm[..., None] * X)
            gg = np.nan_to_num(gm ** 2)
            c_ge = np.concatenate([np.zeros((runs, 1, 3)), np.cumsum(ge, axis=1)], 1)
            c_gX = np.concatenate([np.zeros((runs, 1, 3, 3)), np.cumsum(gX, axis=1)], 1)
            c_gg = np.concatenate([np.zeros((runs, 1, 3)), np.cumsum(gg, axis=1)], 1)
            num = (c_ge[:, hi] - c_ge[:, lo]) - np.einsum(
                "rbcp,rbcp->rbc", c_gX[:, hi] - c_gX[:, lo], B)
            den = np.sqrt(np.maximum(c_gg[:, hi] - c_gg[:, lo], 0.0)) + (
                1.0 * np.pi / 180.0) * np.sqrt(w)
            out[:, :, :, j] = num / den
    bad = ~np.isfinite(e)
    lost = np.cumsum(bad.any(axis=2), axis=1) > 0
    out[lost] = np.nan
    out[:, :start] = np.nan
    return out, (e, X, beta), gm


def fault_free_profile(sums: Sequence[np.ndarray], width: int = 3) -> np.ndarray:
    """Per block, gyro and sum, the fault-free spread: half the 16-84 % range over the
    flights, the largest within ``width`` blocks either side, never below half its median
    along the run. ``sums`` a list of ``(nb, 3, k)`` arrays (or one stacked array)."""
    S = np.asarray(sums, float)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: NaN
        lo, hi = np.nanpercentile(S, [16.0, 84.0], axis=0)
    sp = 0.5 * (hi - lo)
    nb = sp.shape[0]
    out = np.array(sp)
    for s in range(1, int(width) + 1):
        out[s:] = np.fmax(out[s:], sp[:-s])
        out[:-s] = np.fmax(out[:-s], sp[s:])
    med = np.nanmedian(out, axis=0)
    out = np.fmax(out, 0.5 * med[None])
    out[~np.isfinite(out)] = np.inf
    return out[:nb]


def stuck_units(raw: np.ndarray, fresh: np.ndarray, n_valid: np.ndarray, repeats: int):
    """:func:`toolbox.fdi.augmented.glr.stuck_onsets` on any set of signals: ``raw``
    (runs, n, k), ``fresh`` (n, k)."""
    from toolbox.fdi.augmented.glr import stuck_onsets

    return stuck_onsets(raw, fresh, n_valid, repeats)


class SensorTests:
    """The gyro kinematic test of a design (see the module docstring): built from the
    designer's knowledge, calibrated on fault-free flights only."""

    def __init__(self, knowledge, budget_per_h: float,
                 options: SensorTestOptions = SensorTestOptions()):
        from toolbox.flight.control import MEAS_NAMES
        from toolbox.flight.sensors import TO_MODEL

        self.options = options
        self.budget_per_h = float(budget_per_h) * options.share
        self.dt_s = float(knowledge.dt_s)
        specs = dict(knowledge.sensors.specs)
        self.delays = np.array([int(round(specs[s].delay_s / self.dt_s)) if s in specs else 0
                                for s in MEAS_NAMES])
        self.bias_sd = np.array([specs[s].bias_sd * TO_MODEL[s] for s in GYROS])
        #: each signal's noise sd at its stated upper bound (model units)
        self.noise_upper = {s: specs[s].noise_sd * (1.0 + specs[s].noise_tolerance) * TO_MODEL[s]
                            for s in MEAS_NAMES if s in specs}
        self.period = {s: max(1, int(round(1.0 / (specs[s].rate_hz * self.dt_s))))
                       for s in MEAS_NAMES if s in specs}
        self.block = max(1, int(round(options.block_s / self.dt_s)))
        self.gap_blocks = max(int(round(w / options.block_s)) for w in options.windows_s)
        self.profile = None
        self.tail = None
        self.floor = None

    # ------------------------------------------------------------------ statistic
    def sums(self, measurements: np.ndarray):
        return window_residuals(measurements, self.delays, self.dt_s, self.bias_sd, self.options)

    def statistic(self, measurements: np.ndarray, profile: Optional[np.ndarray] = None):
        """``(stat, z, resid, rate)``: the test's statistic (runs, nb) (the largest
        square of the sums over their profile), the normalised sums (runs, nb, 3, k)."""
        prof = self.profile if profile is None else profile
        if prof is None:
            raise InputError("the sensor tests are not calibrated")
        s, resid, rate = self.sums(measurements)
        nb = min(s.shape[1], prof.shape[0])
        z = s[:, :nb] / prof[None, :nb]
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: NaN
            stat = np.nanmax((z ** 2).reshape(z.shape[0], nb, -1), axis=2)
        stat[~np.isfinite(z).any(axis=(2, 3))] = np.nan
        return stat, z, resid, rate

    @property
    def threshold(self) -> float:
        if self.tail is None:
            raise InputError("the sensor tests are not calibrated")
        return max(self.tail.level_at(self.budget_per_h), self.floor)

    def calibrate(self, batches) -> None:
        """Profiles and tail from fault-free batches (:class:`RunBatch` list)."""
        from toolbox.fdi.augmented.tail import fit_tail

        sums = []
        for b in batches:
            M = np.asarray(b.measurements, float)
            for a in range(0, M.shape[0], 128):
                s, _, _ = self.sums(M[a:a + 128])
                sums.extend(list(s))
        if len(sums) < 4:
            raise InputError("the sensor tests need at least four fault-free flights")
        if not any(np.isfinite(x).any() for x in sums):
            raise InputError("the sensor tests' signals are missing from every flight")
        halves = (sums[0::2], sums[1::2])
        pa, pb = (fault_free_profile(h, self.options.profile_width) for h in halves)
        stats_ = []
        for h, p in ((halves[0], pb), (halves[1], pa)):
            for s in h:
                z = s / p
                with np.errstate(all="ignore"), warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: NaN
                    st = np.nanmax((z ** 2).reshape(z.shape[0], -1), axis=1)
                st[~np.isfinite(z).any(axis=(1, 2))] = np.nan
                stats_.append(st)
        self.profile = 0.5 * (pa + pb)
        self.tail = fit_tail(stats_, self.options.block_s, gap=self.gap_blocks,
                             base_episodes=min(200, max(30, len(stats_) // 4)))
        self.floor = float(max(np.nanmax(s) for s in stats_))

    # ------------------------------------------------------------------ alarms
    def alarms(self, measurements: np.ndarray, n_valid: np.ndarray):
        """Per run the first alarm step (-1: none) and the evidence for naming it."""
        from toolbox.fdi.augmented.tail import alarm_starts

        stat, z, resid, rate = self.statistic(measurements)
        thr = self.threshold
        first = np.full(stat.shape[0], -1)
        for i in range(stat.shape[0]):
            st = alarm_starts(np.nan_to_num(stat[i], nan=-np.inf) > thr, self.gap_blocks)
            if st.size:
                k = (int(st[0]) + 2) * self.block - 1       # the residual's last sample
                if k < int(n_valid[i]):
                    first[i] = k
        return first, (stat, z, resid, rate)

    def noise_ratio(self, measurements: np.ndarray, run: int, k_alarm: int, name: str) -> float:
        """The signal's noise sd over its stated upper bound, from its fresh samples' second
        differences (their median: a manoeuvre's jerk does not count) from 0.5 s before
        the alarm to :attr:`SensorTestOptions.after_s` after it; NaN with too few."""
        from toolbox.flight.control import MEAS_NAMES

        if name not in self.noise_upper or not self.noise_upper[name] > 0:
            return float("nan")
        P = self.period[name]
        k0 = max(0, int(k_alarm) - int(round(0.5 / self.dt_s)))
        k0 -= k0 % P
        k1 = min(measurements.shape[1], int(k_alarm) + int(round(self.options.after_s / self.dt_s)))
        v = np.asarray(measurements[run, k0:k1:P, MEAS_NAMES.index(name)], float)
        v = v[np.isfinite(v)]
        if v.size < 8:
            return float("nan")
        d2 = np.abs(v[2:] - 2 * v[1:-1] + v[:-2])
        return float(np.median(d2) / (0.6745 * np.sqrt(6.0)) / self.noise_upper[name])

    def name_fault(self, measurements: np.ndarray, evidence, run: int, k_alarm: int):
        """``(label, estimate)`` of run ``run``'s alarm at step ``k_alarm``: the gyro and
        the kind (module docstring); the estimate in display units (deg/s, deg/s per s,
        the gain's error, the noise factor)."""
        from toolbox.flight.control import MEAS_NAMES

        o = self.options
        stat, z, resid, rate = evidence
        b = int(k_alarm) // self.block - 1
        b = min(max(b, 0), z.shape[1] - 1)
        zz = np.nan_to_num(z[run, b] ** 2, nan=-1.0)
        c = int(np.unravel_index(np.argmax(zz), zz.shape)[0])
        name = GYROS[c]
        ratio = self.noise_ratio(measurements, run, k_alarm, name)
        if ratio > o.noise_ratio:
            return f"sensor:{name}:noise", float(ratio)
        # bias / drift / scale on the integrated residual from candidate onsets
        Tb = self.block * self.dt_s
        ka_b = b
        j0 = max(0, ka_b - int(round(o.fit_before_s / o.block_s)))
        j1 = min(resid[0].shape[1], ka_b + 1 + int(round(o.after_s / o.block_s)))
        e_all, X_all, beta = resid
        jb = max(0, j0 - max(0, int(round(o.gap_s / o.block_s))))
        e = np.nan_to_num(e_all[run, j0:j1, c] - X_all[run, j0:j1, c] @ beta[run, jb, c])
        g = np.nan_to_num(rate[run, j0:j1, c])
        L = e.size
        if L < 4:
            return f"sensor:{name}:bias", float("nan")
        R = np.cumsum(e) * Tb
        Gi = np.cumsum(g) * Tb
        t = np.arange(L) * Tb
        best = (np.inf, "bias", np.nan)
        fits = {}
        for j in range(0, L - 2):
            s = np.clip(t - t[j], 0.0, None)
            cands = (("bias", s, 1.0 / np.pi * 180.0),
                     ("drift", 0.5 * s ** 2, 1.0 / np.pi * 180.0),
                     ("scale", np.where(t >= t[j], Gi - Gi[j], 0.0), 1.0))
            for kind, x, unit in cands:
                A = np.stack([np.ones(L), x], axis=1)
                coef, *_ = np.linalg.lstsq(A, R, rcond=None)
                rss = float(np.sum((R - A @ coef) ** 2))
                if rss < fits.get(kind, (np.inf,))[0]:
                    fits[kind] = (rss, abs(coef[1]) * unit)
        # the bias unless another kind fits clearly better (a smooth rate's integral is
        # near a ramp: there a scale factor and a bias look alike)
        kind = min(fits, key=lambda k: fits[k][0])
        if kind != "bias" and fits[kind][0] > o.other_kind_rss * fits["bias"][0]:
            kind = "bias"
        return f"sensor:{name}:{kind}", float(fits[kind][1])


# ---------------------------------------------------------------------- innovations
@dataclass(frozen=True)
class InnovationTestOptions:
    """The per-signal innovation test's settings (:class:`InnovationTests`)."""

    #: the signals it watches (the vanes and accelerometers: no kinematic check)
    signals: Tuple[str, ...] = ("alpha", "beta", "ny", "nz")
    #: the window (s) of the innovations' sum, and the grid the statistic is kept on (s)
    window_s: float = 3.0
    every_s: float = 0.1
    start_s: float = 4.0
    #: the test's share of the design's budget
    share: float = 0.05
    #: a drift: the window sum ``window_s + drift_after_s`` after the alarm (a window
    #: that holds none of the alarm's samples) still at least this share of it
    drift_persist: float = 0.7
    drift_after_s: float = 1.0
    profile_width: int = 3


class InnovationTests:
    """One signal's whitened innovations summed over a long window: a vane's or an
    accelerometer's slow failure, which the filter's bias and disturbance states take up
    bit by bit, keeps the innovations of its own signal on one side. Per signal, the
    window sum over the root of its fresh samples' count, divided by its fault-free
    spread at that point of the run (:func:`fault_free_profile`, cross-fitted); the
    statistic is the largest square over the signals, its threshold from its tail on
    the fault-free calibration flights at the test's share of the budget. The alarm
    names the signal with the largest normalised sum; a drift where the sum is still
    :attr:`InnovationTestOptions.drift_persist` of its alarm value a window and
    :attr:`~InnovationTestOptions.drift_after_s` later, else a bias."""

    def __init__(self, filter_signals: Sequence[str], fresh: np.ndarray, dt_s: float,
                 budget_per_h: float, options: InnovationTestOptions = InnovationTestOptions()):
        self.options = options
        self.cols = [list(filter_signals).index(s) for s in options.signals]
        self.fresh = np.asarray(fresh, bool)[:, self.cols]
        self.dt_s = float(dt_s)
        self.budget_per_h = float(budget_per_h) * options.share
        self.W = max(1, int(round(options.window_s / dt_s)))
        self.every = max(1, int(round(options.every_s / dt_s)))
        self.profile = self.tail = self.floor = None

    def sums(self, whitened: np.ndarray) -> np.ndarray:
        """``(runs, n_grid, k)``: the window sums at every :attr:`every_s` (NaN before
        :attr:`start_s` and once a run is lost)."""
        z = np.asarray(whitened, float)[:, :, self.cols]
        lost = ~np.isfinite(z).all(axis=2)
        z = np.nan_to_num(z)
        n = z.shape[1]
        c = np.concatenate([np.zeros((z.shape[0], 1, z.shape[2])), np.cumsum(z, axis=1)], 1)
        f = np.concatenate([np.zeros((1, z.shape[2])), np.cumsum(self.fresh[:n], axis=0)], 0)
        k = np.arange(self.every - 1, n, self.every)
        lo = np.maximum(k + 1 - self.W, 0)
        s = (c[:, k + 1] - c[:, lo]) / np.sqrt(np.maximum(f[k + 1] - f[lo], 1.0))[None]
        s[:, k < int(round(self.options.start_s / self.dt_s))] = np.nan
        s[lost[:, k]] = np.nan
        return s

    def _stat(self, s, prof):
        z = s / prof[None, :s.shape[1]]
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: NaN
            st = np.nanmax(z ** 2, axis=2)
        st[~np.isfinite(z).any(axis=2)] = np.nan
        return st, z

    def calibrate(self, whitened_runs: Sequence[np.ndarray]) -> None:
        """Profiles and tail from the fault-free flights' whitened innovations (a list of
        ``(runs, n, 9)`` arrays)."""
        from toolbox.fdi.augmented.tail import fit_tail

        S = np.concatenate([self.sums(w) for w in whitened_runs])
        if S.shape[0] < 4:
            raise InputError("the innovation test needs at least four fault-free flights")
        if not np.isfinite(S).any():
            raise InputError("the innovation test's signals are missing from every flight")
        a, b = S[0::2], S[1::2]
        pa, pb = (fault_free_profile(h, self.options.profile_width) for h in (a, b))
        st = list(self._stat(a, pb)[0]) + list(self._stat(b, pa)[0])
        self.profile = 0.5 * (pa + pb)
        gap = max(1, self.W // self.every)
        self.tail = fit_tail(st, self.every * self.dt_s, gap=gap,
                             base_episodes=min(200, max(30, len(st) // 4)))
        self.floor = float(max(np.nanmax(x) for x in st))

    @property
    def threshold(self) -> float:
        if self.tail is None:
            raise InputError("the innovation test is not calibrated")
        return max(self.tail.level_at(self.budget_per_h), self.floor)

    def alarms(self, whitened: np.ndarray, n_valid: np.ndarray):
        """Per run the first alarm step (-1: none) and ``(labels, estimates)``."""
        from toolbox.fdi.augmented.tail import alarm_starts

        st, z = self._stat(self.sums(whitened), self.profile)
        thr = self.threshold
        gap = max(1, self.W // self.every)
        o = self.options
        lag = max(1, int(round((o.window_s + o.drift_after_s) / o.every_s)))
        first = np.full(st.shape[0], -1)
        labels = [None] * st.shape[0]
        for i in range(st.shape[0]):
            a = alarm_starts(np.nan_to_num(st[i], nan=-np.inf) > thr, gap)
            if not a.size:
                continue
            j = int(a[0])
            k = (j + 1) * self.every - 1
            if k >= int(n_valid[i]):
                continue
            c = int(np.nanargmax(np.nan_to_num(z[i, j] ** 2, nan=-1.0)))
            later = z[i, min(j + lag, z.shape[1] - 1), c]
            persist = np.isfinite(later) and later * z[i, j, c] > 0 and \
                abs(later) >= self.options.drift_persist * abs(z[i, j, c])
            first[i] = k
            labels[i] = f"sensor:{self.options.signals[c]}:{'drift' if persist else 'bias'}"
        return first, labels
