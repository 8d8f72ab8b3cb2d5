"""Extended Kalman filter on the nonlinear CasADi F-16 model: innovations as residuals.

The filter runs at the residual sample time ``sample_s`` (0.1 s) on the plant state
``z = [x; actuator positions]`` with the commands known:

* prediction: ``substeps`` classical RK4 steps over the sample (no fault), one CasADi
  Function returning ``z(k+1)``, ``Phi = dz(k+1)/dz(k)`` and ``Gamma = dz(k+1)/dcmd`` by
  algorithmic differentiation of each substep, chained (and the predicted measurement
  with its Jacobian in the same call; built once per model and settings, compiled to C with
  :func:`toolbox.codegen.compile_function` when asked); ``P- = Phi P Phi' + Gamma Qw Gamma'``
  with ``Qw`` the covariance of the command noise, held over the sample as in
  :class:`toolbox.fdi.residuals.plant.FDIPlant` (so it is exact, not a white-noise
  approximation, to first order);
* measurement: the chosen outputs in display units (deg, deg/s, ft/s, ft, g, actuator
  positions) and their Jacobian, white noise ``R``;
* update in Joseph form; the innovations ``e(k) = y(k) - h(z(k|k-1))`` with
  ``S(k) = H P- H' + R`` are the residuals, ``S(k)^-1/2 e(k)`` the whitened ones.

The north and east positions feed nothing and are never measured: they are propagated but
carry no covariance. Near trim the filter is the steady-state filter of
:mod:`toolbox.fdi.residuals.kalman` (the default initial covariance is that filter's steady posterior);
away from trim it re-linearises at every sample.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Tuple

import casadi as ca
import numpy as np

from models.f16 import NO_FAULT, OUTPUT_NAMES
from models.f16.parameters import RAD2DEG
from toolbox.errors import InputError

__all__ = ["ExtendedKalman", "EKFResult", "get_ekf_functions"]

_ANG = ("phi", "theta", "psi", "alpha", "beta", "p", "q", "r")
_CACHE: Dict[Tuple, Tuple[ca.Function, ca.Function]] = {}


def _measurement_map(model, sensors):
    names = list(model.layout.state_names) + [f"{model.channels[i].name}_pos" for i in model.lagged]
    rows = []
    for s in sensors:
        if s.endswith("_pos"):
            if s not in names:
                raise InputError(f"unknown sensor {s!r}")
            rows.append(("z", names.index(s), 1.0))
        elif s in OUTPUT_NAMES[:15] and s not in ("npos", "epos"):
            rows.append(("y", OUTPUT_NAMES.index(s), RAD2DEG if s in _ANG else 1.0))
        else:
            raise InputError(f"unknown sensor {s!r}")
    return rows


def _plant_jacobian_tables_once(model, zs, cs, flt):
    """``(zdot, dzdot/dz, dzdot/dcmd)`` of a lo-fi model's plant with each table's value
    and gradient computed once: the model is built with a symbol in place of each
    look-up (value ``v`` and gradient ``G`` symbols, ``v + G (a - a_hat)``),
    differentiated in plain scalar code, then the symbols are replaced by the table's
    value, its gradient and its argument. The chain rule through the tables as CasADi's
    own differentiation applies it, without re-evaluating a table's gradient for every
    derivative direction (same numbers to rounding; tested). None for a model this does
    not cover (hi-fi aerodynamics, the engine model)."""
    from models.f16.eom import derivatives

    if model.aero != "lofi" or model.engine != "thrust" or not model.with_actuators:
        return None
    looked = []

    def lookup(table, arg):
        a = ca.SX(arg)
        no = table.size1_out(0)
        v, G, ah = ca.SX.sym("v", no), ca.SX.sym("G", no, a.numel()), ca.SX.sym("ah", a.numel())
        looked.append((table, a, v, G, ah))
        return v + ca.mtimes(G, a - ah)

    x, xa = zs[:model.nx], zs[model.nx:]
    xa_dot, surf = model.actuators(xa, cs, flt)
    xdot, _ = derivatives(x, surf, model.params, model.engine, lookup=lookup)
    f = ca.vertcat(xdot, xa_dot)
    old, new = [], []
    for table, a, v, G, ah in looked:
        jac = table.jacobian()
        old += [v, ca.vec(G), ah]
        new += [table(a), ca.vec(jac(a, ca.SX(ca.Sparsity(v.numel(), 1)))), a]
    return tuple(ca.substitute([f, ca.jacobian(f, zs), ca.jacobian(f, cs)],
                               [ca.vertcat(*old)], [ca.vertcat(*new)]))


def _rk4_substep(model, h, flt, tables_once: bool) -> ca.Function:
    """One RK4 substep and its Jacobians ``(z, cmd) -> (z+, dz+/dz, dz+/dcmd)``."""
    zs = ca.SX.sym("z", model.nz)
    cs = ca.SX.sym("cmd", 4)
    fj = _plant_jacobian_tables_once(model, zs, cs, flt) if tables_once else None
    if fj is None:                     # CasADi's differentiation of the whole substep
        k1 = model.plant(zs, cs, flt)[0]
        k2 = model.plant(zs + h / 2 * k1, cs, flt)[0]
        k3 = model.plant(zs + h / 2 * k2, cs, flt)[0]
        k4 = model.plant(zs + h * k3, cs, flt)[0]
        zn = zs + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function("f16_ekf_substep", [zs, cs],
                           [zn, ca.jacobian(zn, zs), ca.jacobian(zn, cs)])
    # the same chain rule stage by stage: dk_i = A_i (I + c_i dk_(i-1)), B_i likewise
    J = ca.Function("f16_plant_jac", [zs, cs], list(fj))
    I = ca.SX.eye(model.nz)
    f1, A1, B1 = J(zs, cs)
    f2, A2, B2 = J(zs + h / 2 * f1, cs)
    f3, A3, B3 = J(zs + h / 2 * f2, cs)
    f4, A4, B4 = J(zs + h * f3, cs)
    zn = zs + h / 6 * (f1 + 2 * f2 + 2 * f3 + f4)
    d2z, d2c = ca.mtimes(A2, I + h / 2 * A1), ca.mtimes(A2, h / 2 * B1) + B2
    d3z, d3c = ca.mtimes(A3, I + h / 2 * d2z), ca.mtimes(A3, h / 2 * d2c) + B3
    d4z, d4c = ca.mtimes(A4, I + h * d3z), ca.mtimes(A4, h * d3c) + B4
    Az = I + h / 6 * (A1 + 2 * d2z + 2 * d3z + d4z)
    Bc = h / 6 * (B1 + 2 * d2c + 2 * d3c + d4c)
    return ca.Function("f16_ekf_substep", [zs, cs], [zn, ca.densify(Az), ca.densify(Bc)])


def get_ekf_functions(model, sensors: Sequence[str], sample_s: float, substeps: int,
                      compiled: bool = False, tables_once: bool = True):
    """The EKF's prediction and measurement Functions (cached per model and settings).

    ``tables_once``: the substep's Jacobians with each table's gradient taken once
    (:func:`_plant_jacobian_tables_once`, lo-fi models; about three times cheaper), else
    CasADi's differentiation of the whole substep (the same numbers to rounding)."""
    key = (id(model), tuple(sensors), float(sample_s), int(substeps), bool(compiled),
           bool(tables_once))
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is model:
        return hit[1], hit[2]
    rows = _measurement_map(model, sensors)
    flt = ca.DM(NO_FAULT)
    h = sample_s / substeps
    # one RK4 substep and its Jacobians as scalar (SX) code; the sample chains them
    # (chain rule: the same Phi and Gamma as differentiating the whole sample, cheaper)
    sub = _rk4_substep(model, h, flt, tables_once)
    zs = ca.SX.sym("z", model.nz)
    cs = ca.SX.sym("cmd", 4)
    y = model.plant(zs, cs, flt)[1]
    hs = ca.vertcat(*[(y[i] if src == "y" else zs[i]) * sc for src, i, sc in rows])
    meas = ca.Function("f16_ekf_measure", [zs, cs], [hs, ca.jacobian(hs, zs)], ["z", "cmd"],
                       ["y", "H"])
    z = ca.MX.sym("z", model.nz)
    cmd = ca.MX.sym("cmd", 4)
    zk, Phi, Gam = z, ca.MX.eye(model.nz), ca.MX(model.nz, 4)
    for _ in range(int(substeps)):
        zk, A, B = sub(zk, cmd)
        Phi = ca.mtimes(A, Phi)
        Gam = ca.mtimes(A, Gam) + B
    yk, Hk = meas(zk, cmd)
    # the prediction and the predicted measurement in one call
    pred = ca.Function("f16_ekf_predict", [z, cmd], [zk, Phi, Gam, yk, Hk], ["z", "cmd"],
                       ["z_next", "Phi", "Gamma", "y", "H"])
    if compiled:
        from toolbox.codegen import LOOP_FLAGS, compile_function

        pred = compile_function(pred, flags=LOOP_FLAGS)  # once a sample of every run: worth -O3
        meas = compile_function(meas)
    _CACHE[key] = (model, pred, meas)
    return pred, meas


@dataclass(frozen=True, eq=False)
class EKFResult:
    """Innovations of one EKF run.

    Attributes
    ----------
    innovations, normalized : ndarray ``(n, p)``
        ``e(k)`` and ``S(k)^-1/2 e(k)`` (lower Cholesky factor).
    S : ndarray ``(n, p, p)``
    z_prior : ndarray ``(n, nz)``
        ``z(k|k-1)``.
    nis : ndarray ``(n,)``
        Normalised innovation squared ``e' S^-1 e`` (chi-square(p) when consistent).
    dt_s : float
    """

    innovations: np.ndarray
    normalized: np.ndarray
    S: np.ndarray
    z_prior: np.ndarray
    nis: np.ndarray
    dt_s: float


class ExtendedKalman:
    """EKF for the F-16 plant at the residual sample rate.

    Parameters
    ----------
    op : OperatingPoint
        The trim the run starts from (initial state, default initial covariance).
    sensors : sequence of str
        Measured outputs (as in :func:`toolbox.fdi.analysis.diagnosability.fault_model`).
    noise : NoiseModel, optional
        Command noise (surface std calibrated by the plant's rule when not given) and its
        sample time; default :class:`toolbox.fdi.residuals.plant.NoiseModel()`.
    sensor_std : sequence of float, optional
        Measurement-noise std per sensor (default ``noise.measurement_std`` for the
        angle and rate sensors, :data:`toolbox.fdi.analysis.diagnosability.DEFAULT_SENSOR_STD` otherwise).
    substeps : int
        RK4 steps per sample (10: the plant's 0.01 s step).
    compiled : bool
        Compile the prediction and measurement Functions to C.
    tables_once : bool
        The substeps' Jacobians with each table's gradient taken once (see
        :func:`get_ekf_functions`; the same numbers to rounding, cheaper).
    """

    def __init__(self, op, sensors: Sequence[str] = ("phi", "theta", "psi", "p", "q", "r"),
                 noise=None, sensor_std: Optional[Sequence[float]] = None, substeps: int = 10,
                 compiled: bool = False, tables_once: bool = True):
        from toolbox.fdi.analysis.diagnosability import DEFAULT_SENSOR_STD, fault_model
        from toolbox.fdi.analysis.mdf import kalman_for
        from toolbox.fdi.residuals.plant import NoiseModel
        from toolbox.flight.linearize import linearize

        self.op = op
        self.model = op.model
        self.sensors = tuple(sensors)
        _measurement_map(self.model, self.sensors)        # names checked before anything else
        self.noise = noise if noise is not None else NoiseModel()
        if int(substeps) != substeps or substeps < 1:
            raise InputError(f"substeps must be a positive whole number, got {substeps}")
        self.dt_s = float(self.noise.sample_s)
        if sensor_std is None:
            sensor_std = [self.noise.measurement_std if s in _ANG else DEFAULT_SENSOR_STD[s]
                          for s in self.sensors]
        sensor_std = np.asarray(sensor_std, float)
        if sensor_std.shape != (len(self.sensors),) or not np.all(sensor_std > 0):
            raise InputError("sensor_std needs one positive value per sensor")
        self.R = np.diag(sensor_std ** 2)
        self.tables_once = bool(tables_once)
        self._pred, _ = get_ekf_functions(self.model, self.sensors, self.dt_s,
                                          int(substeps), compiled, self.tables_once)
        self.substeps = int(substeps)
        self.compiled = bool(compiled)
        sys = linearize(op, with_actuators=True)
        fm = fault_model(sys, self.sensors, faults=("elevator",),
                         sensor_std=dict(zip(self.sensors, sensor_std)))
        ff = kalman_for(sys, fm, self.noise)
        #: the steady-state filter at the trim (the baseline), and its fault model's states
        self.steady = ff.kalman
        self.steady_To = ff.T_o
        self.input_std = ff.input_std
        self.Qw = np.diag(self.input_std ** 2)
        names = list(sys.state_labels)
        self.keep = np.array([i for i, n in enumerate(names) if n not in ("npos", "epos")])
        # the steady filter's *posterior* covariance at t = 0: one prediction makes it the
        # steady prior of the first measurement (kept coordinates)
        k = ff.kalman
        Ppost = k.P - k.P @ k.C.T @ np.linalg.solve(k.S, k.C @ k.P)
        self.P0 = ff.T_o @ (0.5 * (Ppost + Ppost.T)) @ ff.T_o.T

    def batch_step(self):
        """The compiled sample of :meth:`run_batch` (:mod:`toolbox.fdi.residuals.ekf_batch`), built
        on first use and cached per model and settings: call it once before handing the
        filter to worker processes so that they inherit it instead of building it."""
        from .ekf_batch import get_ekf_step

        interp, _ = get_ekf_functions(self.model, self.sensors, self.dt_s, self.substeps, False,
                                      self.tables_once)
        return get_ekf_step(interp, self.model.nz, self.keep, len(self.sensors), self.compiled)

    def run_batch(self, y: np.ndarray, commands: np.ndarray, z0: Optional[np.ndarray] = None,
                  P0: Optional[np.ndarray] = None):
        """:meth:`run` on a batch of runs in one compiled call
        (:mod:`toolbox.fdi.residuals.ekf_batch`): ``y`` (B, n, p), ``commands`` (B, n, 4), ``z0``
        (nz,) or (B, nz). Returns ``(normalized (B, n, p), lost (B,))``: the whitened
        innovations and whether the filter lost itself in the run (``S`` not positive
        definite or a state not finite; its innovations are then not finite from there).
        The same numbers as :meth:`run` to rounding."""
        from toolbox.fdi.residuals.ekf_batch import get_ekf_step

        Y = np.asarray(y, float)
        p = len(self.sensors)
        if Y.ndim != 3 or Y.shape[2] != p:
            raise InputError(f"y must have shape (runs, n, {p}), got {Y.shape}")
        U = np.asarray(commands, float)
        if U.shape != Y.shape[:2] + (4,):
            raise InputError(f"commands must have shape {Y.shape[:2] + (4,)}, got {U.shape}")
        if not (np.all(np.isfinite(Y)) and np.all(np.isfinite(U))):
            raise InputError("measurements and commands must be finite")
        z = np.asarray(self.op.z if z0 is None else z0, float)
        Z0 = np.array(np.broadcast_to(z, (Y.shape[0], self.model.nz)))
        interp, _ = get_ekf_functions(self.model, self.sensors, self.dt_s, self.substeps, False,
                                      self.tables_once)
        step = get_ekf_step(interp, self.model.nz, self.keep, p, self.compiled)
        _, w, _, _, _, lost = step.run(Y, U, Z0, self.P0 if P0 is None else P0, self.R,
                                       self.Qw)
        return w, lost

    def run(self, y: np.ndarray, commands: Optional[np.ndarray] = None,
            z0: Optional[np.ndarray] = None, P0: Optional[np.ndarray] = None) -> EKFResult:
        """Filter measurements ``y`` ``(n, p)`` (absolute, display units) taken at the ends
        of the samples; ``commands`` ``(n, 4)`` are the known commands held over each
        sample (default: the trim's), ``z0`` the state at the start (default the trim)."""
        Y = np.asarray(y, float)
        p = len(self.sensors)
        if Y.ndim != 2 or Y.shape[1] != p:
            raise InputError(f"y must have shape (n, {p}), got {Y.shape}")
        n = Y.shape[0]
        U = (np.tile(self.op.u, (n, 1)) if commands is None else np.asarray(commands, float))
        if U.shape != (n, 4):
            raise InputError(f"commands must have shape ({n}, 4), got {U.shape}")
        if not (np.all(np.isfinite(Y)) and np.all(np.isfinite(U))):
            raise InputError("measurements and commands must be finite")
        z = np.asarray(self.op.z if z0 is None else z0, float).copy()
        kp = self.keep
        P = np.array(self.P0 if P0 is None else P0, float)
        nk = kp.size
        E = np.empty((n, p))
        Z = np.empty((n, p))
        SS = np.empty((n, p, p))
        ZP = np.empty((n, z.size))
        nis = np.empty(n)
        I = np.eye(nk)
        for k in range(n):
            zn, Phi, Gam, yh, H = self._pred(z, U[k])
            z = np.asarray(zn).ravel()
            Phi = np.asarray(Phi)[np.ix_(kp, kp)]
            Gam = np.asarray(Gam)[kp]
            P = Phi @ P @ Phi.T + Gam @ self.Qw @ Gam.T
            H = np.asarray(H)[:, kp]
            e = Y[k] - np.asarray(yh).ravel()
            S = H @ P @ H.T + self.R
            S = 0.5 * (S + S.T)
            Lc = np.linalg.cholesky(S)
            K = np.linalg.solve(S, H @ P).T
            ZP[k] = z
            E[k] = e
            SS[k] = S
            w = np.linalg.solve(Lc, e)
            Z[k] = w
            nis[k] = w @ w
            z[kp] = z[kp] + K @ e
            A = I - K @ H
            P = A @ P @ A.T + K @ self.R @ K.T
        return EKFResult(E, Z, SS, ZP, nis, self.dt_s)


def simulate_measurements(op, offsets: np.ndarray, rng: np.random.Generator,
                          sensors: Sequence[str] = ("phi", "theta", "psi", "p", "q", "r"),
                          noise=None, dt_s: float = 0.01, faults=()):
    """Measurements of the nonlinear plant for known command offsets.

    ``offsets`` ``(n, 4)`` are added to the trim command over each residual sample, on
    top of the command noise (drawn per sample, held, as in ``FDIPlant``); ``faults`` are
    :class:`~toolbox.fdi.thesis.faults.ActuatorFault` acting on the plant (the filter does not
    know them). Returns ``(y (n, p) at the ends of the samples, commands (n, 4) known to
    the filter)``.
    """
    from toolbox.fdi.thesis.faults import fault_input

    from toolbox.fdi.analysis.diagnosability import DEFAULT_SENSOR_STD
    from toolbox.fdi.analysis.mdf import calibrated_surface_std
    from toolbox.fdi.residuals.plant import NoiseModel
    from toolbox.flight.linearize import linearize
    from toolbox.flight.simulate import get_simulator

    noise = noise if noise is not None else NoiseModel()
    off = np.asarray(offsets, float)
    n = off.shape[0]
    hold = int(round(noise.sample_s / dt_s))
    s = calibrated_surface_std(linearize(op, with_actuators=True), noise)
    std = np.array([noise.thrust_std_lbf, s, s, s])
    known = op.u + off
    cmd = known + rng.standard_normal((n, 4)) * std
    sim = get_simulator(op.model, "rk4")
    t = np.arange(n * hold) * dt_s
    flt_steps = fault_input(tuple(faults), t, op.model.channels)
    Z = sim.states(op.z, np.repeat(cmd, hold, axis=0), flt_steps, dt_s)[hold::hold]
    rows = _measurement_map(op.model, sensors)
    # outputs at the sample ends (accelerations see a loss of effectiveness there)
    t_end = (np.arange(n) + 1) * hold * dt_s
    Yall, _ = sim.outputs(Z, cmd, fault_input(tuple(faults), t_end, op.model.channels))
    cols = []
    for (src, i, sc), sname in zip(rows, sensors):
        cols.append((Yall[:, i] if src == "y" else Z[:, i]) * sc)
    meas_std = np.array([noise.measurement_std if sname in _ANG else DEFAULT_SENSOR_STD[sname]
                         for sname in sensors])
    Y = np.column_stack(cols) + rng.standard_normal((n, len(sensors))) * meas_std
    return Y, known
