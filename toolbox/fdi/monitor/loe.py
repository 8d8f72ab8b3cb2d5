"""Loss-of-effectiveness monitor: the aircraft's angular response against the nominal
aerodynamic model driven by the measured surface positions.

A loss of effectiveness leaves the surface where the actuator puts it (its position
sensor reads the real deflection) but the surface produces only ``e`` times its moment.
The true aircraft's moments and inertias are off nominal too (the range scales the
total moment about each axis and the inertias by up to +-10 %, and moves the centre of
gravity), so an absolute comparison cannot tell ``e = 0.9`` from a heavier aircraft. The
regression instead lets a scale per axis absorb those, and estimates the surface's
share of the moment relative to the rest:

    dw_a  ~  theta_0 * R_a  +  sum_s theta_s * D_{s,a}  +  c_a  (+ theta_nz nz, pitch)

with ``w_a`` the measured rate about axis ``a`` (p, q, r), ``D_{s,a}`` the nominal
model's angular acceleration due to surface ``s`` (the model at the measured deflection
less the model with that surface at 0 deg), ``R_a`` the nominal acceleration of
everything else (measured attitude, air data and rates), ``c_a`` a constant (sensor
biases, trim mismatch) and, about the pitch axis, the measured normal load factor (a
centre-of-gravity shift moves the pitching moment by the lift's lever arm). The
effectiveness of surface ``s`` on its own axis (elevator: pitch, aileron: roll, rudder:
yaw) is ``e_s = theta_s / theta_0`` (the common scale cancels).

Equation error, discretely: every signal is shifted by its sensor's delay and averaged
over blocks of ``block_s``; ``dw`` is the change of the block means from one block to the
next and the regressors the trapezoid of their block-mean values times the block length.

Test: every ``stride_s``, for every candidate onset ``tau`` from ``min_post_s`` to
``window_s`` before the test, the regression over all the data so far with the
surface's coefficient split at ``tau`` (the common scale and every other coefficient
fitted on the whole history, so a few seconds after the onset suffice); from the
cumulative sums of the regression's cross products each (test, onset) pair costs one
small solve. ``se`` is the least-squares standard error carried through the ratio
(delta method). Onsets closer than ``min_post_s`` are not tried: over shorter stretches
the plant mismatch during manoeuvres biases the ratio (measured: most fault-free runs
alarm with 0.5 s, none of 256 with 5 s).

Decision: surface ``s`` alarms when the upper confidence bound ``e_s + z se`` of some onset
falls below ``1 - margin`` in ``persist_tests`` consecutive tests: ``z`` holds the per-test probability from the budget share
(normal law of the estimate, tests every ``stride_s``, Bonferroni over the onsets), and
the margin covers the estimate's bias from the plant mismatch, which no law gives: it is
a stated design choice (losses smaller than the margin are not flagged), and the
false-alarm rate it achieves is measured by Monte Carlo on fault-free range runs. A
surface's alarm latches (one episode per surface and run: a loss of effectiveness
persists). After an alarm the effectiveness comes from a change-point regression over the
whole run up to ``estimate_s`` after the alarm (the common scale from all of it, the
surface's coefficient split at the onset that fits best).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List

import casadi as ca
import numpy as np

from toolbox.errors import InputError
from toolbox.flight.control import MEAS_NAMES
from toolbox.lazy import lazy_module

stats = lazy_module("scipy.stats")

__all__ = ["LOEOptions", "LOEResult", "LOEMonitor"]

#: surface index (elevator, aileron, rudder) -> its axis (p 0, q 1, r 2)
AXIS_OF = (1, 0, 2)
_STATE_SIGNALS = ("alt", "phi", "theta", "psi", "vt", "alpha", "beta", "p", "q", "r")
_CHUNK = 4096


@dataclass(frozen=True)
class LOEOptions:
    """Settings of the effectiveness monitor (none depends on a failure's size).

    Attributes
    ----------
    block_s, stride_s : float
        Averaging block and test interval, s.
    window_s, min_post_s : float
        Onsets tried: from ``min_post_s`` to ``window_s`` before the test, every
        ``stride_s``.
    margin : float
        Losses smaller than this are not flagged (covers the plant mismatch's bias).
    estimate_s : float
        Data after the alarm used for the reported effectiveness.
    min_scale : float
        Windows whose fitted common scale ``theta_0`` is below this are not tested
        (the axis was not excited enough to identify it).
    persist_tests : int
        Consecutive tests whose bound must fall below ``1 - margin`` for an alarm (a loss
        of effectiveness persists; a single test's estimate can swing on one block of a
        sensor whose delay is off its nominal value by a step, seen on the range's drawn
        sensor units).
    """

    block_s: float = 0.1
    window_s: float = 10.0
    min_post_s: float = 5.0
    stride_s: float = 0.5
    margin: float = 0.25
    estimate_s: float = 30.0
    min_scale: float = 0.3
    persist_tests: int = 2

    def __post_init__(self):
        for k in ("block_s", "window_s", "min_post_s", "stride_s", "estimate_s"):
            if not getattr(self, k) > 0:
                raise InputError(f"{k} must be positive")
        if self.min_post_s > self.window_s:
            raise InputError("min_post_s must not exceed window_s")
        if not (0 < self.margin < 1):
            raise InputError(f"margin must be within (0, 1), got {self.margin}")
        if int(self.persist_tests) != self.persist_tests or self.persist_tests < 1:
            raise InputError(f"persist_tests must be a whole number >= 1, got {self.persist_tests}")


@dataclass(frozen=True, eq=False)
class LOEResult:
    """Per run: alarm episode starts (s), first alarm (s, inf if none), the surface it
    names, the estimated effectiveness and its 95 % interval; per test: the estimates."""

    alarm_starts_s: List[List[float]]
    first_alarm_s: np.ndarray
    surface: np.ndarray
    effectiveness: np.ndarray
    interval: np.ndarray
    test_time_s: np.ndarray
    estimates: np.ndarray
    upper: np.ndarray


def _regressor_function(model):
    """CasADi map: (x, u) -> nominal angular accelerations and each surface's share."""
    x = ca.SX.sym("x", 12)
    u = ca.SX.sym("u", 4)

    def wd(uu):
        return model.dynamics(x, uu)[0][9:12]

    full = wd(u)
    outs = [full]
    for s in (1, 2, 3):
        outs.append(full - wd(ca.vertcat(*[0.0 if i == s else u[i] for i in range(4)])))
    f = ca.Function("loe_regressors", [x, u], [ca.vertcat(*outs)])
    from toolbox.codegen import compile_function

    return compile_function(f.map(_CHUNK), True)


class LOEMonitor:
    """The effectiveness monitor of one configuration (built once by the design).

    Parameters
    ----------
    rcfg : DesignerKnowledge  (its ``dt_s`` and nominal ``sensors``)
    model : F16Model  the designer's model
    op : OperatingPoint  its trim at the configuration's flight condition
    false_alarms_per_hour : float  this monitor's share of the budget
    """

    def __init__(self, rcfg, model, op, false_alarms_per_hour: float,
                 options: LOEOptions = LOEOptions()):
        from toolbox.fdi.monitor.residual import ActuatorLaw

        self.opts = options
        self.dt = float(rcfg.dt_s)
        self.rcfg = rcfg
        self.B = int(round(options.block_s / self.dt))
        if self.B < 1:
            raise InputError("block_s must be at least one simulation step")
        self.T = self.B * self.dt
        self.W = int(round(options.window_s / self.T))
        self.S = max(1, int(round(options.stride_s / self.T)))
        self.fun = _regressor_function(model)
        c = model.channels[0]
        self.thrust_law = ActuatorLaw(c.min_pos, c.max_pos, c.rate_limit, c.gain_per_s or 1e6)
        self.thrust0 = float(op.u[0])
        self.delay = {k: int(round(rcfg.sensors.spec(k).delay_s / self.dt)) for k in MEAS_NAMES}
        self.J0 = max(1, int(round(options.min_post_s / (self.S * self.T))))
        self.J1 = max(self.J0, self.W // self.S)
        n_onsets = self.J1 - self.J0 + 1
        per_test = false_alarms_per_hour / 3.0 * (self.S * self.T) / 3600.0 / n_onsets
        self.z = float(stats.norm.isf(per_test))

    # ------------------------------------------------------------------ regressors
    def _signal(self, M, name):
        a = M[:, :, MEAS_NAMES.index(name)]
        d = self.delay[name]
        if d:
            a = np.concatenate([a[:, d:], np.repeat(a[:, -1:], d, axis=1)], axis=1)
        return a

    def regression(self, M, C):
        """Per run and block boundary: the response ``y`` (R, nb-1, 3) and regressors
        ``A`` (R, nb-1, 3 axes, k)."""
        from toolbox.fdi.monitor.residual import actuator_replica

        R, n = M.shape[0], M.shape[1]
        B = self.B
        nb = n // B
        X = np.zeros((R, n, 12))
        for i, k in enumerate(_STATE_SIGNALS):
            X[:, :, 2 + i] = self._signal(M, k)
        thr = actuator_replica(C[:, :, :1], np.array([self.thrust0]), [self.thrust_law],
                               self.dt, fast=True)[:, :-1, 0]
        U = np.stack([thr, self._signal(M, "elevator"), self._signal(M, "aileron"),
                      self._signal(M, "rudder")], axis=2)

        def bm(a):
            return a[:, :nb * B].reshape((R, nb, B) + a.shape[2:]).mean(axis=2)

        Xb, Ub = bm(X), bm(U)
        nz = bm(self._signal(M, "nz"))
        flat_x = Xb.reshape(-1, 12)
        flat_u = Ub.reshape(-1, 4)
        N = flat_x.shape[0]
        out = np.empty((N, 12))
        for a in range(0, N, _CHUNK):
            b = min(N, a + _CHUNK)
            xs = np.zeros((12, _CHUNK)); us = np.zeros((4, _CHUNK))
            xs[:, :b - a] = flat_x[a:b].T
            us[:, :b - a] = flat_u[a:b].T
            xs[6, b - a:] = 500.0                     # padding: a harmless flight state
            us[0, b - a:] = 3000.0
            out[a:b] = np.asarray(self.fun(xs, us)).T[:b - a]
        out = out.reshape(R, nb, 12)
        Wn = out[:, :, :3]
        D = out[:, :, 3:].reshape(R, nb, 3, 3)                 # (.., surface, axis)
        rest = Wn - D.sum(axis=2)
        T = self.T

        def trap(a):
            return T * 0.5 * (a[:, 1:] + a[:, :-1])

        w = Xb[:, :, 9:12]
        y = w[:, 1:] - w[:, :-1]
        k = 6
        A = np.zeros((R, nb - 1, 3, k))
        A[..., 0] = trap(rest)
        A[..., 1:4] = np.moveaxis(trap(D), 2, 3)                # (.., axis, surface)
        A[..., 4] = 1.0
        A[:, :, 1, 5] = trap(nz)
        A[:, :, 0, 5] = 0.0
        A[:, :, 2, 5] = 0.0
        return y, A

    # ------------------------------------------------------------------ windows
    def _split_tests(self, cs, ends, s):
        """Change-point tests of surface ``s`` from the regression's cumulative cross
        products ``cs`` (R, m + 1, 3, k + 1, k + 1): at every test (data up to block
        ``t``) and onset ``tau = t - j stride`` (``min_post_s .. window_s`` before), the
        fit over all the data up to ``t`` with the surface's coefficient split at
        ``tau`` (the common scale and every other coefficient from all of it); the
        effectiveness after ``tau`` is ``(theta_s + theta_after) / theta_0``, its se by the
        delta method. Returns ``(e, se)``, (R, tests, onsets), NaN where untestable."""
        a = AXIS_OF[s]
        keep = [0, 1, 2, 3, 4] + ([5] if a == 1 else [])
        k = len(keep)
        col = 1 + s
        ic = keep.index(col)
        kk = cs.shape[-1] - 1
        R = cs.shape[0]
        js = np.arange(self.J0, self.J1 + 1)
        taus = ends[:, None] - self.S * js[None, :]                     # (nt, J)
        valid = taus >= 1
        taus = np.clip(taus, 0, None)
        c_all = cs[:, ends, a]                                          # (R, nt, kk+1, kk+1)
        c_post = c_all[:, :, None] - cs[:, taus, a]                     # (R, nt, J, ..)
        c_all = np.broadcast_to(c_all[:, :, None], c_post.shape)
        ix = np.array(keep)
        A = np.zeros(c_post.shape[:3] + (k + 1, k + 1))
        A[..., :k, :k] = c_all[..., ix[:, None], ix[None, :]]
        A[..., :k, k] = c_post[..., col, ix]
        A[..., k, :k] = c_post[..., col, ix]
        A[..., k, k] = c_post[..., col, col]
        b = np.zeros(c_post.shape[:3] + (k + 1,))
        b[..., :k] = c_all[..., ix, kk]
        b[..., k] = c_post[..., col, kk]
        yy = c_all[..., kk, kk]
        jit = 1e-10 * np.trace(A, axis1=-2, axis2=-1)[..., None, None] * np.eye(k + 1)
        inv = np.linalg.inv(A + jit)
        th = np.einsum("...ij,...j->...i", inv, b)
        n = np.broadcast_to(ends[None, :, None], th.shape[:3])
        rss = np.maximum(yy - np.einsum("...i,...i->...", th, b), 0.0)
        s2 = rss / np.maximum(n - (k + 1), 1)
        t0 = th[..., 0]
        g = np.zeros(th.shape)
        with np.errstate(divide="ignore", invalid="ignore"):
            e = (th[..., ic] + th[..., k]) / t0
            g[..., ic] = 1.0 / t0
            g[..., k] = 1.0 / t0
            g[..., 0] = -e / t0
            var = s2 * np.einsum("...i,...ij,...j->...", g, inv, g)
        ok = valid[None] & (t0 > self.opts.min_scale) & np.isfinite(e)
        return np.where(ok, e, np.nan), np.where(ok, np.sqrt(np.maximum(var, 0.0)), np.nan)

    def run(self, M, C) -> LOEResult:
        """Tests, alarms and estimates on a batch (measurements, commands)."""
        M = np.asarray(M, float)
        C = np.asarray(C, float)
        y, A = self.regression(M, C)
        R, m = y.shape[0], y.shape[1]
        W, S = self.W, self.S
        if m <= self.J0 * S:     # runs shorter than the shortest test: nothing to test
            empty = np.zeros((R, 0, 3))
            return LOEResult([[] for _ in range(R)], np.full(R, np.inf), np.zeros(R, int),
                             np.full(R, np.nan), np.full((R, 2), np.nan), np.zeros(0),
                             empty, empty)
        Z = np.concatenate([A, y[..., None]], axis=-1)          # (R, m, 3, k+1)
        P = np.einsum("rmai,rmaj->rmaij", Z, Z)
        cs = np.concatenate([np.zeros((R, 1) + P.shape[2:]), np.cumsum(P, axis=1)], axis=1)
        ends = np.arange(self.J0 * S, m + 1, S)                  # tests after block e-1
        est = np.full((R, ends.size, 3), np.nan)
        se = np.full_like(est, np.nan)
        for s in range(3):
            e, sd = self._split_tests(cs, ends, s)                # (R, nt, onsets)
            up = np.nan_to_num(e + self.z * sd, nan=np.inf)
            j = np.argmin(up, axis=2)
            pick = np.take_along_axis
            est[:, :, s] = pick(e, j[..., None], axis=2)[..., 0]
            se[:, :, s] = pick(sd, j[..., None], axis=2)[..., 0]
        upper = est + self.z * se
        # the time of a test: the end of its window (the block boundary after it)
        t_test = (ends + 1) * self.T
        above = np.nan_to_num(upper, nan=np.inf) < 1.0 - self.opts.margin
        for _ in range(int(self.opts.persist_tests) - 1):   # held over consecutive tests
            above = above & np.concatenate([np.zeros_like(above[:, :1]), above[:, :-1]], axis=1)
        starts, first, surf = [], np.full(R, np.inf), np.zeros(R, int)
        eff = np.full(R, np.nan)
        itv = np.full((R, 2), np.nan)
        for i in range(R):
            st = []
            for s in range(3):       # a loss of effectiveness persists: one episode each
                if above[i, :, s].any():
                    st.append(float(t_test[np.argmax(above[i, :, s])]))
            starts.append(sorted(st))
            if above[i].any():
                hit = np.flatnonzero(above[i].any(axis=1))[0]
                ss = int(np.nanargmin(np.where(above[i, hit], upper[i, hit], np.inf)))
                first[i], surf[i] = t_test[hit], ss
                eff[i], itv[i] = self._estimate(Z[i], ends[hit], ss)
        return LOEResult(starts, first, surf, eff, itv, t_test, est, upper)

    def _estimate(self, Zi, end, s):
        """Effectiveness of surface ``s`` after the alarm of the window ending at block
        ``end``: a change-point regression over the run up to ``estimate_s`` after the
        alarm, the surface's coefficient split at an onset ``tau`` (searched over the
        alarmed window, by the residual sum of squares) and the common scale fitted on
        all of it; ``e = theta_after / theta_0``."""
        m = Zi.shape[0]
        b0 = min(m, end + int(round(self.opts.estimate_s / self.T)))
        a = AXIS_OF[s]
        keep = [0, 1, 2, 3, 4] + ([5] if a == 1 else [])
        Z = Zi[:b0, a][:, keep + [Zi.shape[-1] - 1]]
        X, y = Z[:, :-1], Z[:, -1]
        norms = np.linalg.norm(X, axis=0)
        used = [0] + [c for c in range(1, X.shape[1]) if norms[c] > 1e-9 * norms.max()]
        if 1 + s not in used:
            return np.nan, (np.nan, np.nan)
        col = used.index(1 + s)
        X = X[:, used]
        best = None
        for tau in range(max(1, end - self.W), max(2, end)):
            post = np.zeros(b0, bool)
            post[tau:] = True
            Xs = np.c_[X, np.where(post, X[:, col], 0.0)]
            Xs[post, col] = 0.0
            th, res, rank, _ = np.linalg.lstsq(Xs, y, rcond=None)
            if rank < Xs.shape[1]:
                continue
            rss = float(res[0]) if res.size else float(np.sum((y - Xs @ th) ** 2))
            if best is None or rss < best[0]:
                best = (rss, tau, th, Xs)
        if best is None:
            return np.nan, (np.nan, np.nan)
        rss, tau, th, Xs = best
        k = Xs.shape[1]
        s2 = rss / max(b0 - k, 1)
        inv = np.linalg.inv(Xs.T @ Xs)
        t0, tp = th[0], th[-1]
        e = tp / t0
        var = s2 * (inv[-1, -1] - 2 * e * inv[0, -1] + e * e * inv[0, 0]) / (t0 * t0)
        sd = float(np.sqrt(max(var, 0.0)))
        return float(np.clip(e, 0.0, 1.0)), (float(e - 1.96 * sd), float(e + 1.96 * sd))
