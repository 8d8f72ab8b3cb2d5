"""The hypothesis fits of :mod:`toolbox.fdi.isolation.hypotheses`: one bounded
least-squares fit per hypothesis through the nonlinear CasADi model (single shooting at
the measurement samples, sensitivities by the chain rule over one compiled-once sample
Function), screened from one start and refined from several, each scored by its evidence (Laplace approximation; the
criterion is described in :mod:`toolbox.fdi.isolation.hypotheses`).
"""
from __future__ import annotations

from functools import cached_property
from typing import Dict, List, Optional, Sequence, Tuple

import casadi as ca
import numpy as np

from models.f16.parameters import RAD2DEG
from toolbox.errors import InputError
from toolbox.fdi.isolation.hypotheses import (KINDS, SURFACES, Hypothesis, HypothesisFit, IsolationByFit,
                                    default_hypotheses)
from toolbox.lazy import lazy_module

sla = lazy_module("scipy.linalg")

__all__ = ["HypothesisBank"]


class HypothesisBank:
    """Isolation by fitting every hypothesis to a window of raw measurements.

    Parameters
    ----------
    plant : toolbox.fdi.residuals.plant.FDIPlant
        The designer's model at its operating point (nominal commands, noise levels,
        the six measured outputs at ``plant.sample_s``).
    hypotheses : sequence of Hypothesis, optional
        Default :func:`default_hypotheses`.
    before_s, after_s : float
        The window runs from ``before_s`` before the alarm to ``after_s`` after it; the
        onset is sought between the window's start and the alarm.
    meas_std : float, optional
        Measurement-noise standard deviation used in the fit (deg, deg/s); default the
        plant's. Raise it to cover model error when the true aircraft differs.
    bias_max : float
        Bound on a sensor bias (deg, deg/s).
    onset_starts : int
        Starting points of the onset in its range for the refined fits (the best is kept).
    refine : int
        Every hypothesis is first fitted from one start with few iterations; the best
        ``refine`` (by score) and the best of every other kind are then refitted from
        every start to convergence, and each refined lock of several surfaces is refitted
        without each of its surfaces (:meth:`_descend_locks`).
    step_s : float, optional
        RK4 step of the fit's model (a whole fraction of the sample time); default the
        plant's own step ``plant.dt_s``. A coarser step is not a small error: a lock or
        hard-over drives the surface at its rate limit, a kink in the dynamics where
        RK4's error is first order, and the onset falls between the coarser steps; at
        twice the plant's step, an elevator locked 11 deg from trim leaves a model error
        some hundred times the measurement noise, which the fit then absorbs with extra
        parameters (a second surface locked near trim, another fault kind) and the wrong
        hypothesis wins.
    compiled : bool
        Compile the fit's model to C (cached on disk; :mod:`toolbox.codegen`): about twice
        as fast to evaluate, but the first compilation takes minutes; worth it for campaigns.
    """

    def __init__(self, plant, hypotheses: Optional[Sequence[Hypothesis]] = None, *,
                 before_s: float = 0.8, after_s: float = 0.5, meas_std: Optional[float] = None,
                 bias_max: float = 10.0, onset_starts: int = 2, refine: int = 4,
                 step_s: Optional[float] = None,
                 compiled: bool = False):
        from toolbox.fdi.residuals.plant import RESIDUAL_OUTPUTS, _STATE_INDEX

        self.plant = plant
        self.model = plant.model
        self.hypotheses = tuple(hypotheses) if hypotheses is not None else default_hypotheses()
        if not self.hypotheses:
            raise InputError("give at least one hypothesis")
        names = [c.name for c in self.model.channels]
        for h in self.hypotheses:
            pool = RESIDUAL_OUTPUTS if h.kind == "bias" else SURFACES
            for t in h.targets:
                if t not in pool or (h.kind != "bias" and t not in names):
                    raise InputError(f"hypothesis {h.name!r}: {t!r} is not one of {', '.join(pool)}")
        for name, v in (("before_s", before_s), ("after_s", after_s)):
            if not v > 0:
                raise InputError(f"{name} must be positive, got {v}")
        if onset_starts < 1:
            raise InputError("onset_starts must be at least 1")
        self.outputs = tuple(RESIDUAL_OUTPUTS)
        self._state_index = tuple(_STATE_INDEX)
        self.sample_s = plant.sample_s
        if step_s is None:
            step_s = plant.dt_s
        ratio = self.sample_s / step_s if step_s > 0 else 0.0
        self.hold = int(round(ratio))
        if self.hold < 1 or abs(self.hold - ratio) > 1e-9:
            raise InputError(f"step_s {step_s} s must divide the sample time {self.sample_s} s")
        self.dt_s = self.sample_s / self.hold
        self.n_before = int(round(before_s / self.sample_s))
        self.n_after = int(round(after_s / self.sample_s))
        self.n_window = self.n_before + self.n_after
        self.meas_std = float(plant.noise.measurement_std if meas_std is None else meas_std)
        if not self.meas_std > 0:
            raise InputError("meas_std must be positive (the fit weighs residuals by it)")
        self.bias_max = float(bias_max)
        self.onset_starts = int(onset_starts)
        if int(refine) < 1:
            raise InputError("refine must be at least 1")
        self.refine = int(refine)
        self.compiled = bool(compiled)

    # ------------------------------------------------------------------ model parts
    @cached_property
    def _limits(self) -> Dict[str, Tuple[float, float]]:
        return {c.name: (c.min_pos, c.max_pos) for c in self.model.channels}

    @cached_property
    def _sample_function(self) -> ca.Function:
        """One measurement interval (``hold`` RK4 steps) of the plant under any
        hypothesis, with its Jacobian: ``(z, w, t0, tf, theta, flags) -> (z_next, dz_next/d[z, w,
        tf, theta])``. The fault acts from ``tf`` (activation ramping over one RK4 step)
        as the flags select (lock, loss of effectiveness, float: three each, one per
        surface); ``w`` is the input noise on the three surface commands, ``theta`` the
        stuck positions or effectiveness. Built and compiled once."""
        from toolbox.codegen import compile_function

        nz = self.model.nz
        z = ca.SX.sym("z", nz)
        u = ca.SX.sym("u", 4)
        w = ca.SX.sym("w", 3)
        t0 = ca.SX.sym("t0")
        tf = ca.SX.sym("tf")
        th = ca.SX.sym("theta", 3)
        flags = ca.SX.sym("flags", 9)
        lock, loe, flt = flags[0:3], flags[3:6], flags[6:9]
        dt = self.dt_s
        names = [c.name for c in self.model.channels]
        f = self.model.plant
        cmd = u + ca.vertcat(0, w)
        zk = z
        for i in range(self.hold):
            a = ca.fmin(ca.fmax((t0 + i * dt - tf) / dt + 1.0, 0.0), 1.0)
            over, value, eff = [0] * 4, [0] * 4, [1] * 4
            for k, s_name in enumerate(SURFACES):
                j = names.index(s_name)
                c = self.model.channels[j]
                float_pos = 0.0 if c.min_pos <= 0.0 <= c.max_pos else c.min_pos
                over[j] = a * (lock[k] + flt[k])
                value[j] = lock[k] * th[k] + flt[k] * float_pos
                eff[j] = 1 - a * loe[k] * (1 - th[k])
            fault = ca.vertcat(*over, *value, *eff)
            k1 = f(zk, cmd, fault)[0]
            k2 = f(zk + dt / 2 * k1, cmd, fault)[0]
            k3 = f(zk + dt / 2 * k2, cmd, fault)[0]
            k4 = f(zk + dt * k3, cmd, fault)[0]
            zk = zk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        J = ca.jacobian(zk, ca.vertcat(z, w, tf, th))
        fun = ca.Function("hypothesis_sample", [z, u, w, t0, tf, th, flags], [zk, J],
                          ["z", "u", "w", "t0", "tf", "theta", "flags"], ["z_next", "jac"])
        return compile_function(fun, enabled=self.compiled)

    def _trajectory(self, x: np.ndarray, data: dict, flags: np.ndarray):
        """Residuals ``r`` and their Jacobian over the whole decision vector for one
        hypothesis (single shooting; sensitivities by the chain rule over the samples)."""
        lay = self._layout
        nz, N = self.model.nz, self.n_window
        free = list(self._free_states)
        ny = len(self.outputs)
        nx = lay["n"]
        d0 = x[lay["d0"]]
        W = x[lay["w"]].reshape(N, 3)
        tf = float(x[lay["tf"]][0])
        th = x[lay["theta"]]
        bias = x[lay["bias"]]
        z = data["z_nom"].copy()
        z[free] += d0
        S = np.zeros((nz, nx))
        S[free, lay["d0"]] = np.eye(len(free))
        F = self._sample_function
        idx = list(self._state_index)
        r_y = np.empty((N, ny))
        J_y = np.empty((N, ny, nx))
        bflag = flags[9:]
        for j in range(N):
            t0 = data["ts"] + j * self.sample_s
            zn, Jj = F(z, data["u_nom"] + data["U"][j], W[j], t0, tf, th, flags[:9])
            Jj = np.asarray(Jj)
            Sn = Jj[:, :nz] @ S
            Sn[:, lay["w"].start + 3 * j:lay["w"].start + 3 * j + 3] += Jj[:, nz:nz + 3]
            Sn[:, lay["tf"]] += Jj[:, nz + 3:nz + 4]
            Sn[:, lay["theta"]] += Jj[:, nz + 4:nz + 7]
            z = np.asarray(zn).ravel()
            S = Sn
            t_meas = t0 + self.sample_s
            act = min(max((t_meas - tf) / self.sample_s + 1.0, 0.0), 1.0)
            ypred = z[idx] * RAD2DEG + bflag * bias * act
            r_y[j] = (data["Y"][j] - ypred) / self.meas_std
            Jy = -S[idx] * RAD2DEG
            Jy[:, lay["bias"]] -= np.diag(bflag * act)
            if 0.0 < (t_meas - tf) / self.sample_s + 1.0 < 1.0:
                Jy[:, lay["tf"].start] += bflag * bias / self.sample_s
            J_y[j] = Jy / self.meas_std
        sw = data["sw"]
        r_w = (W / sw).ravel()
        J_w = np.zeros((3 * N, nx))
        J_w[:, lay["w"]] = np.diag(np.tile(1.0 / sw, N))
        L0 = data["L0"]
        r_0 = L0 @ d0
        J_0 = np.zeros((len(free), nx))
        J_0[:, lay["d0"]] = L0
        r = np.r_[r_y.ravel(), r_w, r_0]
        J = np.vstack([J_y.reshape(N * ny, nx), J_w, J_0])
        return r, J

    @cached_property
    def _layout(self) -> Dict[str, slice]:
        """Where each block sits in the full decision vector."""
        nfree, N = len(self._free_states), self.n_window
        sizes = [("d0", nfree), ("w", 3 * N), ("tf", 1), ("theta", 3), ("bias", len(self.outputs))]
        out, k = {}, 0
        for name, n in sizes:
            out[name] = slice(k, k + n)
            k += n
        out["n"] = k
        return out

    @cached_property
    def _free_states(self) -> Tuple[int, ...]:
        """States estimated at the window's start: all but north and east position,
        which feed nothing the sensors see."""
        return tuple(range(2, self.model.nz))

    @cached_property
    def _nominal_states(self) -> np.ndarray:
        """States of the nominal model (noise-free, trim commands) at every RK4 step."""
        plant = self.plant
        cmd = np.tile(plant.op.u, (plant.n_steps, 1))
        return plant._sim.states(plant.op.z, cmd, None, plant.dt_s)[::plant.hold]

    def _commanded_state(self, U: np.ndarray, k0: int) -> np.ndarray:
        """The noise-free state at sample ``k0`` under the trim plus the known commands."""
        plant = self.plant
        cmd = plant.op.u + np.repeat(U[:k0], plant.hold, axis=0)
        return plant._sim.states(plant.op.z, cmd, None, plant.dt_s)[-1]

    # ------------------------------------------------------------------ priors
    def _prior_factor(self, ts: float) -> np.ndarray:
        """``L0`` with ``L0' L0 = P0^-1`` over the free states: the spread the input
        noise builds on the linearisation from 0 to ``ts`` (altitude kept loose; a floor
        keeps P0 invertible)."""
        sys = self.plant.linear
        n = sys.nstates
        m = sys.ninputs
        M = sla.expm(np.block([[sys.A, sys.B], [np.zeros((m, n + m))]]) * self.sample_s)
        Ad, Bd = M[:n, :n], M[:n, n:]
        G = Bd[:, 1:4] * self.plant.surface_std_deg
        Q = G @ G.T
        P = np.zeros((n, n))
        for _ in range(int(round(ts / self.sample_s))):
            P = Ad @ P @ Ad.T + Q
        free = list(self._free_states)
        P = P[np.ix_(free, free)]
        floor = np.full(len(free), 1e-10)
        floor[0] = 1e4              # altitude (ft): barely observable, loose
        P = P + np.diag(floor)
        Pinv = np.linalg.inv(P)
        Pinv = 0.5 * (Pinv + Pinv.T)
        return np.linalg.cholesky(Pinv).T

    # ------------------------------------------------------------------ fitting
    def window(self, alarm_s: float) -> Tuple[int, int]:
        """Sample indices ``[k0, k1)`` of the measurements the window uses."""
        k_alarm = int(round(alarm_s / self.sample_s)) - 1
        k0 = k_alarm - self.n_before + 1
        return k0, k0 + self.n_window

    def fit(self, Y: np.ndarray, alarm_s: float, commands: Optional[np.ndarray] = None,
            ambiguity_margin: float = 3.0) -> IsolationByFit:
        """Rank every hypothesis by its evidence on the window around ``alarm_s``.

        Parameters
        ----------
        Y : ndarray (n_samples, 6)
            Raw measured outputs of one run at the plant's sample times (deg, deg/s).
        alarm_s : float
            Alarm time, s (a sample time).
        commands : ndarray (n_samples, 4), optional
            Known command deviations from trim (thrust lbf, elevator, aileron, rudder
            deg), each held over its sample interval, as
            :meth:`toolbox.fdi.residuals.plant.FDIPlant.measurements` takes them: a manoeuvre
            or a test input the fit's model is fed.
        ambiguity_margin : float
            See :class:`toolbox.fdi.isolation.hypotheses.IsolationByFit`.
        """
        Y = np.asarray(Y, float)
        if Y.ndim != 2 or Y.shape[1] != len(self.outputs):
            raise InputError(f"measurements must be (n_samples, {len(self.outputs)}), got {Y.shape}")
        if commands is None:
            U = np.zeros((Y.shape[0], 4))
        else:
            U = np.asarray(commands, float)
            if U.shape != (Y.shape[0], 4) or not np.all(np.isfinite(U)):
                raise InputError(f"commands must be finite, ({Y.shape[0]}, 4) as the measurements, "
                                 f"got {np.shape(commands)}")
        k0, k1 = self.window(alarm_s)
        if k0 < 1 or k1 > Y.shape[0]:
            raise InputError(f"the window {self.n_before * self.sample_s:g} s before to "
                             f"{self.n_after * self.sample_s:g} s after the alarm at {alarm_s:g} s "
                             f"does not fit in the run's {Y.shape[0] * self.sample_s:g} s")
        if not np.all(np.isfinite(Y[k0:k1])):
            raise InputError("the measurements in the window are not finite")
        ts = k0 * self.sample_s                      # the window's start (state z0)
        z_nom = self._nominal_states[k0] if not U[:k0].any() else self._commanded_state(U, k0)
        L0 = self._prior_factor(ts)
        data = {"z_nom": np.asarray(z_nom, float), "u_nom": np.asarray(self.plant.op.u, float),
                "U": U[k0:k1], "ts": ts, "Y": Y[k0:k1], "L0": L0,
                "sw": np.full(3, max(self.plant.surface_std_deg, 1e-9))}
        n_y = Y[k0:k1].size
        from threadpoolctl import threadpool_limits

        data["stuck_guess"] = self._linear_guess(Y, float(alarm_s), U)

        # small dense problems: threaded BLAS only contends (measured 100x slower SVDs
        # on a loaded 2-core machine)
        with threadpool_limits(limits=1):
            # screen every hypothesis from one onset start, then refit the best few from
            # every start with tight tolerances
            # a lock is screened from trim and from the linearisation's estimate of the
            # stuck positions (the better kept): from trim alone, twenty evaluations leave
            # a large lock (an aileron at 13 deg and a rudder at -8) far from its optimum
            # and out of the refined few
            screen = [self._screen_one(h, data, ts, float(alarm_s), n_y) for h in self.hypotheses]
            # the best few, and the best of every other kind: a kind whose screening fit
            # stopped far from its optimum (a loss of effectiveness after twenty
            # evaluations) must not lose its place to nested variants of one lock
            screen.sort(key=lambda f: f.score)
            top = screen[:self.refine]
            for kind in KINDS:
                if not any(f.hypothesis.kind == kind for f in top):
                    top += [f for f in screen if f.hypothesis.kind == kind][:1]
            refined = {}
            for f in top:
                tries = [self._fit_one(f.hypothesis, data, ts, float(alarm_s), n_y,
                                       starts=self.onset_starts, nfev=60, x_start=f,
                                       theta_from=src, full=True)
                         for src in (("screen", "linear") if f.hypothesis.kind == "lock" else ("screen",))]
                g, x = min(tries, key=lambda gx: gx[0].cost)
                refined[f.hypothesis] = self._walk_onset(g, x, data, ts, float(alarm_s), n_y)
            self._descend_locks(refined, data, ts, float(alarm_s), n_y)
            fits = [f for f, _ in refined.values()]
            fits += [f for f in screen if f.hypothesis not in refined]
        fits.sort(key=lambda f: f.score)
        return IsolationByFit(tuple(fits), (ts + self.sample_s, ts + self.n_window * self.sample_s),
                              ambiguity_margin=float(ambiguity_margin))

    def _columns(self, h: Hypothesis) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Free columns of the decision vector under ``h``, their bounds and the flags."""
        lay = self._layout
        cols = list(range(lay["d0"].start, lay["w"].stop))
        lo = [-np.inf] * len(cols)
        hi = [np.inf] * len(cols)
        flags = np.zeros(9 + len(self.outputs))
        if h.kind != "none":
            cols.append(lay["tf"].start)
            lo.append(np.nan)                   # the onset's bounds depend on the window
            hi.append(np.nan)
        for t in h.targets:
            if h.kind == "bias":
                j = self.outputs.index(t)
                flags[9 + j] = 1.0
                cols.append(lay["bias"].start + j)
                lo.append(-self.bias_max)
                hi.append(self.bias_max)
                continue
            k = SURFACES.index(t)
            flags[{"lock": 0, "loe": 3, "float": 6}[h.kind] + k] = 1.0
            if h.kind == "lock":
                cols.append(lay["theta"].start + k)
                lo.append(self._limits[t][0])
                hi.append(self._limits[t][1])
            elif h.kind == "loe":
                cols.append(lay["theta"].start + k)
                lo.append(0.0)
                hi.append(1.0)
        return np.array(cols), np.array(lo, float), np.array(hi, float), flags

    @cached_property
    def _linear_outputs(self):
        return self.plant.residual_output_system()

    def _linear_guess(self, Y: np.ndarray, alarm_s: float, U: np.ndarray) -> np.ndarray:
        """Starting values from the linearisation: onset and stuck positions of all three
        surfaces by least squares on the open-loop residual, less the linear response to
        the known commands ``U`` (cheap; biased for large locks, which the actuators
        reach at their rate limit)."""
        from toolbox.fdi.isolation.identification import identify_with_unknown_onset, input_response

        r = np.asarray(Y, float) - self.plant.nominal
        if U.any():
            r = r - input_response(self._linear_outputs, U, self.sample_s)
        V = np.eye(r.shape[1]) * self.meas_std ** 2
        try:
            fit = identify_with_unknown_onset(
                self._linear_outputs, r, V, dt_s=self.sample_s, t0_s=self.sample_s,
                window=self.n_before, alarm_s=alarm_s, horizon_s=self.n_after * self.sample_s,
                inputs=[1, 2, 3])
        except (InputError, np.linalg.LinAlgError):
            fit = None
        if fit is None:
            return np.asarray(self.plant.op.u[1:4], float)
        return np.asarray(fit.stuck_position(self.plant.op.u), float)

    def _screen_one(self, h, data, ts, t_alarm, n_y) -> HypothesisFit:
        """The screening fit of ``h``: one onset start, few evaluations; a lock also from
        the linearisation's stuck positions (``data["stuck_guess"]``)."""
        fit = self._fit_one(h, data, ts, t_alarm, n_y, starts=1, nfev=20)
        if h.kind != "lock":
            return fit
        lin = self._fit_one(h, data, ts, t_alarm, n_y, starts=1, nfev=20, x_start=fit,
                            theta_from="linear")
        return lin if lin.cost < fit.cost else fit

    def _descend_locks(self, refined: dict, data, ts, t_alarm, n_y) -> None:
        """Each refined lock of several surfaces refitted without each of its surfaces in
        turn, from its own solution (``refined``: hypothesis -> (fit, decision vector),
        updated in place where the sub-lock's cost falls, and descended from again).

        A lock of the faulty surfaces plus a spare one (held where it already was) fits
        the data as well as the true lock and screens far better when the true lock's
        screening fit stops far from its optimum (an aileron and rudder lock screened at
        a cost above 150,000 while the triple lock with the elevator at its trim position
        reached 43; refitted from the triple's solution, the pair reaches 38): without
        this descent the true hypothesis is never refined, and no ranking criterion can
        choose it."""
        work = [h for h in refined if h.kind == "lock" and len(h.targets) > 1]
        bank = set(self.hypotheses)
        while work:
            h = work.pop(0)
            fit, x = refined[h]
            for drop in h.targets:
                sub = Hypothesis("lock", tuple(t for t in h.targets if t != drop))
                if sub not in bank:
                    continue
                g, y = self._fit_one(sub, data, ts, t_alarm, n_y, starts=0, nfev=60, x_init=x,
                                     tf_starts=[fit.onset_s], full=True)
                cur = refined.get(sub)
                if cur is not None and g.cost >= cur[0].cost - 1e-6:
                    continue
                refined[sub] = self._walk_onset(g, y, data, ts, t_alarm, n_y)
                if len(sub.targets) > 1 and sub not in work:
                    work.append(sub)

    def _walk_onset(self, fit: HypothesisFit, x: np.ndarray, data, ts, t_alarm, n_y,
                    max_moves: int = 10) -> Tuple[HypothesisFit, np.ndarray]:
        """The fit refitted from onsets one and two RK4 steps either side of its own,
        moved while the cost falls.

        The cost is smooth in the onset only within one RK4 step (the fault's activation
        ramps over one step) and has a kink at every step boundary, where the gradient
        method stops: a lock that slews at the rate limit from an onset two steps late
        leaves a residual far above the noise (an aileron and rudder lock: cost 1,600 at
        5.04 s against 60 at the true 5.02 s), and another hypothesis wins the ranking.
        Each move starts from the whole current solution (initial state, input noise,
        parameters); the first move that lowers the cost is taken. Returns the fit and
        its decision vector."""
        if fit.hypothesis.kind == "none":
            return fit, x
        for _ in range(max_moves):
            better = None
            for k in (-1, 1, -2, 2):
                t = fit.onset_s + k * self.dt_s
                if not ts < t < t_alarm:
                    continue
                g, y = self._fit_one(fit.hypothesis, data, ts, t_alarm, n_y, starts=0, nfev=40,
                                     x_init=x, tf_starts=[t], full=True)
                if g.cost < fit.cost - 1e-6:
                    better = (g, y)
                    break
            if better is None:
                return fit, x
            fit, x = better
        return fit, x

    def _fit_one(self, h, data, ts, t_alarm, n_y, *, starts: int, nfev: int,
                 x_start: Optional[HypothesisFit] = None, theta_from: str = "screen",
                 x_init: Optional[np.ndarray] = None, tf_starts: Optional[Sequence[float]] = None,
                 full: bool = False):
        """One hypothesis fitted from ``starts`` onsets; without ``x_start`` the stuck
        positions start at trim; with it, at the screened fit's values
        (``theta_from="screen"``) or the linearisation's estimate (``"linear"``).
        ``x_init`` (a whole decision vector) and ``tf_starts`` replace the starting
        point and the onsets; ``full`` returns ``(fit, decision vector)``."""
        lay = self._layout
        cols, lb, ub, flags = self._columns(h)
        if h.kind != "none":
            k = int(np.nonzero(cols == lay["tf"].start)[0][0])
            lb[k], ub[k] = ts, t_alarm
        if x_init is not None:
            return self._solve(h, data, n_y, cols, lb, ub, flags, np.array(x_init, float),
                               list(tf_starts), nfev, full)
        x_full = np.zeros(lay["n"])
        x_full[lay["tf"]] = ts
        names = [c.name for c in self.model.channels]
        guess = None if x_start is None else data.get("stuck_guess")
        if x_start is not None and theta_from == "screen" and h.kind == "lock":
            guess = np.array(self.plant.op.u[1:4], float)
            for t, v in zip(h.targets, x_start.params):
                guess[SURFACES.index(t)] = v
        for t in h.targets:
            if h.kind == "lock":
                kk = SURFACES.index(t)
                lo_t, hi_t = self._limits[t]
                g = self.plant.op.u[names.index(t)] if guess is None else guess[kk]
                x_full[lay["theta"].start + kk] = float(np.clip(g, lo_t + 1e-6, hi_t - 1e-6))
            elif h.kind == "loe":
                x_full[lay["theta"].start + SURFACES.index(t)] = 0.5
        tf_starts = [None] if h.kind == "none" else list(
            np.linspace(ts + 0.25 * (t_alarm - ts), t_alarm, starts))
        if x_start is not None and h.kind != "none":
            tf_starts.append(x_start.onset_s)
        return self._solve(h, data, n_y, cols, lb, ub, flags, x_full, tf_starts, nfev, full)

    def _solve(self, h, data, n_y, cols, lb, ub, flags, x_full, tf_starts, nfev, full):
        """Bounded least squares over the columns ``cols`` of ``x_full`` from each onset
        in ``tf_starts`` (None: no onset); the best fit (and its decision vector)."""
        from scipy.optimize import least_squares

        lay = self._layout
        cache = {}

        def evaluate(xr):
            key = xr.tobytes()
            if key not in cache:
                xf = x_full.copy()
                xf[cols] = xr
                r, J = self._trajectory(xf, data, flags)
                cache.clear()
                cache[key] = (r, J[:, cols])
            return cache[key]

        best = None
        for tf0 in tf_starts:
            x0 = x_full[cols].copy()
            if tf0 is not None:
                x0[cols == lay["tf"].start] = tf0
            x0 = np.clip(x0, np.where(np.isfinite(lb), lb + 1e-9, lb), np.where(np.isfinite(ub), ub - 1e-9, ub))
            sol = least_squares(lambda v: evaluate(v)[0], x0, jac=lambda v: evaluate(v)[1],
                                bounds=(lb, ub), method="trf", x_scale="jac",
                                xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=nfev)
            if best is None or sol.cost < best.cost:
                best = sol
        x = x_full.copy()
        x[cols] = best.x
        params = [x[c] for c in cols if c >= lay["theta"].start]
        std = self._param_std(best.jac, cols, lay)
        score = best.cost + self._occam(best.jac, cols, lb, ub, n_y)
        onset = float(x[lay["tf"].start]) if h.kind != "none" else float("nan")
        fit = HypothesisFit(h, float(best.cost), float(score), onset,
                            tuple(float(v) for v in params), tuple(std), bool(best.success))
        return (fit, x) if full else fit

    def _occam(self, J: np.ndarray, cols: np.ndarray, lb: np.ndarray, ub: np.ndarray,
               n_y: int) -> float:
        """Minus the log Occam factor of a fit (Laplace approximation of the evidence):
        ``1/2 log det(H_post) - 1/2 log det(H_prior)`` over every free column.

        ``H_post = J' J + P_u`` is the Gauss-Newton information at the optimum (the rows
        of ``J`` past the ``n_y`` measurement rows are the Gaussian priors of the initial
        state and the input noise); ``H_prior`` is the prior information alone. The
        onset and the hypothesis' parameters have uniform priors over their bounds, each
        represented for this volume by the Gaussian of the same variance,
        ``P_u = 12 / (hi - lo)^2``. Both matrices are positive definite, and the
        penalty is non-negative: it is what a hypothesis pays for every direction the
        data pin down more tightly than its prior did."""
        J = np.asarray(J, float)
        uni = cols >= self._layout["tf"].start
        P_u = np.zeros(len(cols))
        width = ub[uni] - lb[uni]
        P_u[uni] = 12.0 / width ** 2
        Jp = J[n_y:]
        H_post = J.T @ J + np.diag(P_u)
        H_prior = Jp.T @ Jp + np.diag(P_u)
        s_post, ld_post = np.linalg.slogdet(H_post)
        s_prior, ld_prior = np.linalg.slogdet(H_prior)
        if s_post <= 0 or s_prior <= 0:
            return float("inf")
        return 0.5 * float(ld_post - ld_prior)

    @staticmethod
    def _param_std(J: np.ndarray, cols: np.ndarray, lay) -> List[float]:
        """Standard deviations of the parameters from the Gauss-Newton information
        ``J' J`` at the optimum (Laplace approximation; the onset held at its optimum)."""
        J = np.asarray(J)
        is_param = cols >= lay["theta"].start
        if not is_param.any():
            return []
        keep = cols != lay["tf"].start
        info = J[:, keep].T @ J[:, keep]
        cov = np.linalg.pinv(info)
        pos = np.nonzero(is_param[keep])[0]
        var = np.diag(cov)[pos]
        return [float(np.sqrt(v)) if v > 0 else float("nan") for v in var]
