"""Air-data and accelerometer monitor of the ``monitor`` design: the angles of attack and
sideslip, the three accelerometers and the airspeed against the designer's force model.

The normal accelerometer reads the aerodynamic normal force, which depends on the
air-relative angle of attack the vane measures (a gust moves both alike), so the
residual is free of turbulence by construction. The designer's model gives the load
factor at the measured state and surface positions (``nz_model``); per block of
``block_s``, ``r = nz - nz_model``. The model's force mismatch (its offset and scale, at the
stated prior sd ``force_offset_g``, ``force_scale``), the sensors' biases, scale factors
and the delays' tolerance are estimated per run with their stated priors and carried in
the statistic (:func:`toolbox.fdi.monitor.nuisance.nuisance_glr`; regressors 1,
``nz_model - 1``, the model's load factor's derivative between blocks, and each block's
rate of change of the accelerometer and of the vane at the sample rate - the two units'
delays are drawn apart, and a gust or a doublet moves the vane within one block, where a
delay mismatch the blocks' derivative cannot see leaves a one-block spike); a
window-limited GLR holds the monitor's share of the budget.

Isolation. A step (``bias``) or a ramp (``drift``) is fitted to the residual about the
alarm. The vane, the accelerometer and the airspeed (through the dynamic pressure) all
move it; they differ in the point-mass kinematics (:meth:`AirDataMonitor.kinematic_references`),
which the residual's fitted size predicts for each (a vane reading high by ``c`` steps the
angle-of-attack reference by ``c``; an accelerometer's error integrates into it; an
airspeed error steps the airspeed reference): the hypothesis whose prediction fits the
references best names the sensor, each reference weighed by its spread over the healthy
stretch before the onset (gusts move the references, not the force residual). No
hypothesis gets a parameter of its own. A sensor is named only where its signature beats
"no sensor failed" (the references unmoved: the aircraft itself departs from the model,
as a surface's loss of effectiveness makes it) by a likelihood-ratio test at 1e-3;
otherwise the alarm is left to the effectiveness monitor's verdict.

The longitudinal axis (``nx - nx_model``, with the thrust's share of the model's x force
as a regressor at the stated mass-scale bound, and ``nx_floor_g`` added to its noise sd)
has no kinematic reference to weigh - the airspeed's integrated kinematics carry the
longitudinal gusts - so its alarm names the nx accelerometer, and only where the normal
and lateral checks stay silent (a vane's, the airspeed's or a surface's failure also
moves the x force). The monitor's share of the budget is split evenly over the three
axes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import casadi as ca
import numpy as np

from toolbox.errors import InputError
from toolbox.fdi.monitor.sensors import NominalSignals
from toolbox.flight.control import MEAS_NAMES

__all__ = ["AirDataOptions", "AirDataMonitor"]

_STATE_SIGNALS = ("alt", "phi", "theta", "psi", "vt", "alpha", "beta", "p", "q", "r")
_CHUNK = 4096
_G = 32.174
#: chi2_1.isf(1e-3): the evidence a sensor's signature must add over "no sensor failed"
SENSOR_LR = 10.83


@dataclass(frozen=True)
class AirDataOptions:
    """Settings of the air-data monitors (none depends on a failure's size).

    Attributes
    ----------
    block_s : float
        Block of the force residual, s.
    windows : tuple of int
        GLR windows, blocks. Short: the force residual carries a slowly varying part the
        per-run estimate (from blocks ``guard_s`` old) does not follow - the model's
        mismatch as the trim moves - which long windows add up (measured: windows up to
        3.2 s alarmed in 6 of 3,700 fault-free default runs, up to 0.4 s in none of
        those 6); a step is caught by one block, and a drift grows against the lagging
        estimate until a short window sees it.
    guard_s, arm_s : float
        Estimates use blocks at least ``guard_s`` old; no alarm before ``arm_s``.
    force_offset_g, force_scale : float
        Prior sd of the model's load-factor offset (g) and scale (fraction): the
        designer's statement of its force model's accuracy with the stated plant
        uncertainty.
    fit_s : float
        The kind's and the sensor's fits use this long after the onset.
    nx_floor_g : float
        The longitudinal force model's accuracy from block to block, g, added to the
        accelerometer's noise in the nx check's sd: the x force is a small difference of
        thrust and drag whose unmodelled dynamics (the engine, drag at the gusts'
        frequencies) the noise bound does not cover (fault-free flights show excursions
        of 5-10 mg over 0.4 s; an nx bias of the campaign is 66 mg or more).
    """

    block_s: float = 0.1
    windows: Tuple[int, ...] = (1, 2, 4)
    guard_s: float = 5.0
    arm_s: float = 6.0
    force_offset_g: float = 0.15
    force_scale: float = 0.15
    fit_s: float = 3.0
    nx_floor_g: float = 0.005

    def __post_init__(self):
        if not (self.block_s > 0 and self.fit_s > 0):
            raise InputError("blocks and fit_s must be positive")
        if not (self.guard_s > 0 and self.arm_s >= self.guard_s):
            raise InputError("guard_s must be positive and arm_s at least guard_s")


def _nz_function(model):
    """CasADi map (x, u) -> the model's load factors (ny, nz), the surfaces' shares
    (nz by the elevator, ny by the aileron and by the rudder: the model less the model
    with that surface at 0 deg), the longitudinal load factor nx and the thrust's share of
    it, compiled once."""
    x = ca.SX.sym("x", 12)
    u = ca.SX.sym("u", 4)
    y = model.dynamics(x, u)[1]

    def without(s):
        return model.dynamics(x, ca.vertcat(*[0.0 if i == s else u[i] for i in range(4)]))[1]

    f = ca.Function("airdata_nz", [x, u], [ca.vertcat(
        y[13], y[14], y[14] - without(1)[14], y[13] - without(2)[13], y[13] - without(3)[13],
        y[12], y[12] - without(0)[12])])
    from toolbox.codegen import compile_function

    return compile_function(f.map(_CHUNK), True)


class AirDataMonitor(NominalSignals):
    """The force and vertical monitors of one configuration (built once by the design).

    Parameters
    ----------
    knowledge : DesignerKnowledge
    model, op : the designer's model and its trim at the configuration's condition
    false_alarms_per_hour : float  this monitor's share of the budget
    """

    def __init__(self, knowledge, model, op, false_alarms_per_hour: float,
                 options: AirDataOptions = AirDataOptions()):
        from toolbox.fdi.monitor.residual import ActuatorLaw, glr_windows_threshold
        from toolbox.flight.sensors import TO_MODEL

        self.opts = options
        self.dt = float(knowledge.dt_s)
        self.sensors = knowledge.sensors
        self.to_model = TO_MODEL
        self.delay = knowledge.sensors.delay_steps(self.dt)
        self.period = knowledge.sensors.period_steps(self.dt)
        self.B = max(1, int(round(options.block_s / self.dt)))
        self.T = self.B * self.dt
        # the monitor's share split evenly over its three force axes (Bonferroni)
        self.th_force = glr_windows_threshold(float(false_alarms_per_hour) / len(self.AXES),
                                              self.T, len(options.windows))
        self.fun = _nz_function(model)
        c = model.channels[0]
        self.thrust_law = ActuatorLaw(c.min_pos, c.max_pos, c.rate_limit, c.gain_per_s or 1e6)
        self.thrust0 = float(op.u[0])
        #: the stated bound of the aircraft's mass scale (the thrust's share of nx)
        self.mass_tolerance = float(dict(knowledge.uncertainty_half_widths).get(
            "mass_scale", options.force_scale))
        # the load factor's sensitivity to alpha at trim (g per rad), for the noise and
        # the vane's estimate
        x0 = np.asarray(op.x, float)[:12].copy()
        u0 = np.asarray(op.u, float)
        d = 1e-3
        f1 = ca.Function("nz1", *self._one(model))
        sens = []
        for ax, ix in ((1, 7), (0, 8), (2, 7)):       # nz by alpha, ny by beta, nx by alpha
            xp, xm = x0.copy(), x0.copy()
            xp[ix] += d
            xm[ix] -= d
            sens.append(float((f1(xp, u0)[ax] - f1(xm, u0)[ax]) / (2 * d)))
        #: per axis (normal, lateral, longitudinal): the load factor's sensitivity to its
        #: angle, g/rad
        self.dn_dangle = tuple(sens)
        self.dnz_dalpha = sens[0]

    @staticmethod
    def _one(model):
        x = ca.SX.sym("x", 12)
        u = ca.SX.sym("u", 4)
        y = model.dynamics(x, u)[1]
        return [x, u], [ca.vertcat(y[13], y[14], y[12])]

    def _n_per_block(self, name, B):
        return max(1, B // int(self.period[MEAS_NAMES.index(name)]))

    # ------------------------------------------------------------------ residuals
    def force_residual(self, M, C):
        """Block residuals ``nz - nz_model``, ``ny - ny_model`` and ``nx - nx_model``
        (R, nb, 3) and their regressors (R, nb, 3, 6)."""
        from toolbox.fdi.monitor.residual import actuator_replica

        R, n = M.shape[0], M.shape[1]
        B = self.B
        nb = n // B
        X = np.zeros((R, n, 12))
        for i, k in enumerate(_STATE_SIGNALS):
            X[:, :, 2 + i] = self._sig(M, k)
        thr = actuator_replica(np.nan_to_num(C[:, :, :1], nan=self.thrust0),
                               np.array([self.thrust0]), [self.thrust_law], self.dt,
                               fast=True)[:, :-1, 0]
        U = np.stack([thr] + [self._sig(M, s) for s in ("elevator", "aileron", "rudder")],
                     axis=2)

        def bm(a):
            return a[:, :nb * B].reshape((R, nb, B) + a.shape[2:]).mean(axis=2)

        Xb, Ub = bm(X), bm(U)
        fx, fu = Xb.reshape(-1, 12), Ub.reshape(-1, 4)
        bad = ~(np.isfinite(fx).all(axis=1) & np.isfinite(fu).all(axis=1))
        fx = np.where(bad[:, None], 0.0, fx)
        fu = np.where(bad[:, None], 0.0, fu)
        fx[bad, 6] = 500.0                        # a harmless flight state, NaN after
        fu[bad, 0] = 3000.0
        N = fx.shape[0]
        out = np.empty((N, 7))
        for a in range(0, N, _CHUNK):
            b = min(N, a + _CHUNK)
            xs = np.zeros((12, _CHUNK))
            us = np.zeros((4, _CHUNK))
            xs[6] = 500.0
            us[0] = 3000.0
            xs[:, :b - a] = fx[a:b].T
            us[:, :b - a] = fu[a:b].T
            out[a:b] = np.asarray(self.fun(xs, us)).T[:b - a]
        out[bad] = np.nan
        def rate(a):
            # each block's mean rate of change at the sample rate: (last - before first) / T
            # (a gust or a doublet moves the vane within one block, which the blocks'
            # central difference does not see)
            ends = a[:, B - 1:nb * B:B]
            before = np.concatenate([a[:, :1], a[:, B - 1:(nb - 1) * B:B]], axis=1)
            return (ends - before) / self.T

        held = max(int(self.delay[MEAS_NAMES.index(k)]) for k in
                   _STATE_SIGNALS + ("nx", "ny", "nz", "elevator", "aileron", "rudder"))
        rs, phis = [], []
        for ax, (meas, lev, col) in enumerate((("nz", 1.0, 1), ("ny", 0.0, 0), ("nx", 0.0, 5))):
            nm = out[:, col].reshape(R, nb)
            acc, ang = self.AXES[ax]
            r = bm(self._sig(M, meas)) - nm
            # the run's last samples are held by the delay alignment: no residual there
            r[:, max(0, (n - held) // B - 1):] = np.nan
            der = np.zeros_like(nm)
            der[:, 1:-1] = (nm[:, 2:] - nm[:, :-2]) / (2 * self.T)
            rs.append(r)
            # delay regressors: the model's other inputs (blocks' derivative), the
            # accelerometer's and the vane's own (their units' delays are drawn apart)
            # the thrust's share (nx only): the true mass scales it apart from the
            # aerodynamic force
            thrust = out[:, 6].reshape(R, nb) if ax == 2 else np.zeros_like(nm)
            phis.append(np.stack([np.ones_like(nm), nm - lev, der, rate(self._sig(M, acc)),
                                  self.dn_dangle[ax] * rate(self._sig(M, ang)), thrust],
                                 axis=2))
        #: per axis, the surfaces' shares of the model's load factor (R, nb, 2 surfaces)
        self.last_shares = (np.stack([out[:, 2].reshape(R, nb)] * 2, axis=2),
                            np.stack([out[:, 3].reshape(R, nb), out[:, 4].reshape(R, nb)],
                                     axis=2), None)
        return np.stack(rs, axis=2), np.stack(phis, axis=2)

    #: per axis: the accelerometer and the angle it is checked against
    AXES = (("nz", "alpha"), ("ny", "beta"), ("nx", "alpha"))

    def force_sigma(self, ax: int = 0):
        """Upper bound of a force residual's noise sd per block, g."""
        acc, ang = self.AXES[ax]
        v = (self._sd(acc) ** 2 / self._n_per_block(acc, self.B)
             + (self.dn_dangle[ax] * self._sd(ang)) ** 2 / self._n_per_block(ang, self.B))
        if acc == "nx":
            v += self.opts.nx_floor_g ** 2
        return float(np.sqrt(v))

    def force_prior(self, ax: int = 0):
        """Prior sd of the force regressors' coefficients: offset (g), scale, the delays
        (s) of the model's other inputs, the accelerometer and the vane, and (nx) the
        thrust's share's scale."""
        o = self.opts
        acc, ang = self.AXES[ax]
        a, z = self.sensors.spec(ang), self.sensors.spec(acc)
        off = np.sqrt(o.force_offset_g ** 2 + z.bias_sd ** 2
                      + (self.dn_dangle[ax] * a.bias_sd * self.to_model[ang]) ** 2)
        i_a = MEAS_NAMES.index(ang)
        p = self._other_delay_tolerance_s()
        # the model's other inputs (rates, attitudes, surface positions) within their
        # units' delay tolerance; the accelerometer's and the vane's own, the vane's
        # sample-and-hold lag (half its period) included
        return np.array([off, o.force_scale + a.scale_tolerance + z.scale_tolerance,
                         p + self.dt, z.delay_tolerance_s + self.dt,
                         a.delay_tolerance_s + 0.5 * self.period[i_a] * self.dt + self.dt,
                         self.mass_tolerance if ax == 2 else 0.0])

    def _other_delay_tolerance_s(self) -> float:
        """The largest stated delay tolerance of the model's other inputs, s."""
        return max(self.sensors.spec(s).delay_tolerance_s
                   for s in ("p", "q", "r", "phi", "theta", "elevator", "aileron", "rudder"))

    def kinematic_references(self, M):
        """Per force block: ``rho_alpha``, ``rho_beta`` (rad) and ``rho_vt`` (ft/s), the
        measured angles and airspeed less their integrated kinematics (wind-free point mass,
        body axes, specific force ``g (nx, ny, -nz)``):
        ``alpha' = q - tan(beta) (p cos(alpha) + r sin(alpha)) + (a_z cos(alpha) - a_x sin(alpha)) / (V cos(beta))``,
        ``V' = a_x cos(alpha) cos(beta) + a_y sin(beta) + a_z sin(alpha) cos(beta)``,
        ``beta' = (p w - r u + a_y - sin(beta) V') / (V cos(beta))`` with
        ``a = f + g`` in body axes. Gusts move both (the vane reads the air-relative
        angle); a failure of the vane, the airspeed or the accelerometer moves each with a
        signature of its own."""
        R, n = M.shape[0], M.shape[1]
        B = self.B
        nb = n // B
        g = {k: self._sig(M, k) for k in ("p", "q", "r", "phi", "theta", "alpha", "beta",
                                           "vt", "nx", "ny", "nz")}
        al, be, V = g["alpha"], g["beta"], g["vt"]
        ph, th = g["phi"], g["theta"]
        ax = _G * g["nx"] - _G * np.sin(th)
        ay = _G * g["ny"] + _G * np.sin(ph) * np.cos(th)
        az = -_G * g["nz"] + _G * np.cos(ph) * np.cos(th)
        with np.errstate(invalid="ignore", divide="ignore"):
            ad = (g["q"] - np.tan(be) * (g["p"] * np.cos(al) + g["r"] * np.sin(al))
                  + (az * np.cos(al) - ax * np.sin(al)) / (V * np.cos(be)))
            vd = (ax * np.cos(al) * np.cos(be) + ay * np.sin(be)
                  + az * np.sin(al) * np.cos(be))
            u_, w_ = V * np.cos(al) * np.cos(be), V * np.sin(al) * np.cos(be)
            bd = (g["p"] * w_ - g["r"] * u_ + ay - np.sin(be) * vd) / (V * np.cos(be))

        def integ(a):
            ok = np.isfinite(a)
            return np.cumsum(np.where(ok, a, 0.0), axis=1) * self.dt

        def bm(a):
            return a[:, :nb * B].reshape(R, nb, B).mean(axis=2)

        return (bm(al - integ(ad)), bm(be - integ(bd)), bm(V - integ(vd)), bm(g["nz"]),
                bm(V))

    # ------------------------------------------------------------------ run
    def run(self, M, C):
        """Candidates ``[(time_s, signal, kind, estimate)]`` per run and the alarm
        episodes' starts."""
        from toolbox.fdi.monitor.nuisance import nuisance_glr
        from toolbox.fdi.monitor.residual import episode_starts

        o = self.opts
        M = np.asarray(M, float)
        R = M.shape[0]
        rf, pf = self.force_residual(M, C)
        ra, rb, rv, nzb, vb = self.kinematic_references(M)
        T = self.T
        guard = max(int(round(o.guard_s / T)), max(o.windows) + 11)
        arm = int(np.ceil(o.arm_s / T))
        out = [[] for _ in range(R)]
        starts = [[] for _ in range(R)]
        first = np.full((R, len(self.AXES)), np.inf)
        for ax in range(len(self.AXES)):
            r, ph = rf[:, :, ax], pf[:, :, ax]
            sig, prior = self.force_sigma(ax), self.force_prior(ax)
            g, th, _, _ = nuisance_glr(r, ph, sig, prior, guard, o.windows)
            above = g > self.th_force
            above[:, :arm] = False
            hit = above.any(axis=1)
            fa = np.where(hit, np.argmax(above, axis=1), -1)
            if hit.any():
                rows = np.flatnonzero(hit)
                gf, thf, _, _ = nuisance_glr(r[rows], ph[rows], sig, prior, guard, o.windows,
                                             freeze=fa[rows])
                g[rows], th[rows] = gf, thf
                above = g > self.th_force
                above[:, :arm] = False
            keep = np.flatnonzero(prior > 0)           # a term stated absent stays at 0
            corr = r - np.einsum("rmi,rmi->rm", ph[..., keep], th)
            for i in np.flatnonzero(hit):
                starts[i].extend(((episode_starts(above[i]) + 1) * T).tolist())
                first[i, ax] = (fa[i] + 1) * T
                if ax == 2 and np.min(first[i, :2]) <= first[i, ax] + o.fit_s:
                    # the longitudinal force moves with most failures the normal or lateral
                    # check sees (a vane's, the airspeed's, a surface's): its alarm names
                    # the accelerometer only where those stay silent
                    continue
                out[i].append(((fa[i] + 1) * T,) + self._force_kind(
                    ax, corr[i], int(fa[i]), ra[i] if ax == 0 else rb[i], rv[i], nzb[i], vb[i],
                    None if self.last_shares[ax] is None else self.last_shares[ax][i]))
        return [sorted(c) for c in out], starts

    def _force_kind(self, ax, r, alarm, ra, rv, nzb, vb, shares=None):
        """(signal, kind, estimate) of a force alarm: a step (``bias``) or a ramp
        (``drift``) fitted to the force residual, then the vane, the accelerometer or the
        airspeed, whichever's signature in the kinematic references (fixed by the force
        fit's size: no parameter more) fits them best, each reference weighed by its own
        spread over the healthy stretch before the onset."""
        o = self.opts
        T = self.T
        lo = max(0, alarm - int(round(o.fit_s / T)))
        hi = min(r.size, alarm + int(round(o.fit_s / T)) + 1)
        seg = np.nan_to_num(r[lo:hi])
        t = np.arange(seg.size) * T
        best = None
        for t0 in range(0, max(1, alarm - lo + 1)):
            after = np.arange(seg.size) >= t0
            shapes = [("bias", after * 1.0), ("drift", after * (t - t[t0]))]
            if shares is not None:
                # a surface's loss of effectiveness: the residual is minus the lost share
                # of the surface's load factor (the model's share at the measured position)
                for j in range(shares.shape[1]):
                    shapes.append((f"loe{j}", after * np.nan_to_num(shares[lo:hi, j])))
            for kind, x in shapes:
                xx = float(x @ x)
                if xx <= 0:
                    continue
                c = float(x @ seg) / xx
                ss = float(seg @ seg) - c * c * xx
                if best is None or ss < best[0]:
                    best = (ss, kind, c, lo + t0)
        if best is None:
            return self.AXES[ax][1], "bias", np.nan
        _, kind, c, k0 = best
        if ax == 2:       # the longitudinal accelerometer: no kinematic reference to weigh
            return "nx", kind, c
        if kind.startswith("loe"):
            surf = ("elevator", "elevator") if ax == 0 else ("aileron", "rudder")
            return surf[int(kind[3:])], "actuator", float(np.clip(1.0 + c, 0.0, 1.0))
        pre0 = max(0, k0 - int(round(o.fit_s / T)))
        k1 = min(r.size, k0 + int(round(o.fit_s / T)) + 1)
        tt = np.clip(np.arange(pre0, k1) - k0, 0, None) * T
        shape = np.ones_like(tt) * (tt > 0) if kind == "bias" else tt
        integ = tt if kind == "bias" else 0.5 * tt * tt          # its time integral
        V = float(np.nanmean(vb[pre0:k1])) if np.isfinite(vb[pre0:k1]).any() else 500.0
        nz = float(np.nanmean(nzb[pre0:k0 + 1])) if np.isfinite(nzb[pre0:k0 + 1]).any() else 1.0
        acc, ang = self.AXES[ax]
        k = self.dn_dangle[ax]
        sgn = 1.0 if ax == 0 else -1.0       # a_z = -g nz, a_y = +g ny
        zero = 0.0 * tt
        hyp = {
            # vane: reads high by c_a: the force residual -dn/dangle c_a, the angle's
            # reference steps (or ramps) by c_a
            ang: (-c / k * shape, zero),
            # accelerometer high by c: the angle's rate off by g c / V, its integral
            acc: (sgn * _G * c / V * integ, zero),
            # no sensor: the aircraft itself (a surface's loss of effectiveness)
            "actuator": (zero, zero),
        }
        if ax == 0:
            # airspeed high by c_v: the model's load 2 c_v / V times nz higher
            hyp["vt"] = (zero, -c * V / (2.0 * max(nz, 0.1)) * shape)
        out = {}
        for name, (pa, pv) in hyp.items():
            ss = 0.0
            for ref, pred in ((ra, pa), (rv, pv)):
                y = ref[pre0:k1]
                ok = np.isfinite(y)
                if ok.sum() < 3:
                    continue
                base = y[ok & (tt <= 0)]
                y0 = float(base.mean()) if base.size else float(y[ok][0])
                sd = float(base.std()) if base.size >= 5 else 1.0
                e = (y[ok] - y0 - pred[ok]) / max(sd, 1e-9)
                ss += float(e @ e)
            out[name] = ss
        name = min(out, key=out.get)
        # a sensor is named only where its signature earns it as a likelihood-ratio test
        # at 1e-3 would demand over the healthy-sensor hypothesis (no prediction at all)
        if name != "actuator" and out["actuator"] - out[name] < SENSOR_LR:
            name = "actuator"
        if name == ang:
            return ang, kind, -c / k / self.to_model[ang]
        if name == "vt":
            return "vt", kind, -c * V / (2.0 * max(nz, 0.1))
        if name == "actuator":
            return ("elevator" if ax == 0 else "rudder"), "actuator", np.nan
        return acc, kind, c
