"""Trimming: steady flight conditions as nonlinear programs solved by IPOPT.

The unknowns are the attitude and body rates, alpha, beta, the controls (and the engine
power with the Stevens & Lewis engine). The constraints are the flight condition:

* force and moment equilibrium: vt_dot = alpha_dot = beta_dot = p_dot = q_dot = r_dot = 0;
* flight path: alt_dot = vt sin(gamma);
* steady flight (wings level, climb, coordinated turn): phi_dot = theta_dot = 0,
  psi_dot = turn rate, and no lateral specific force (ny = 0, coordination);
* pull-up (instantaneous, wings level): p = r = 0, q = pull-up rate, phi = 0.

Beta, aileron and rudder are unknowns in every trim, wings level included: the hi-fi
tables (``F16Model(aero="hifi")``) are slightly asymmetric at beta = 0, so their
wings-level trim has a small sideslip (and aileron, rudder) that a beta = 0 trim would
miss. With the hi-fi model the leading-edge flap sits at its steady law
(``lef = 1.38 alpha_deg - 9.05 qbar/ps + 1.45``, 0..25 deg) and is reported as
``lef_deg``.

Controls are bounded by the actuator limits and alpha, beta by the aerodynamic tables'
range (:attr:`~models.f16.F16Model.alpha_range_deg`: lo-fi -10..45 deg, hi-fi
-20..45 deg); the system is square, so IPOPT solves it as a feasibility problem. When it cannot
be met, a second, bounded least-squares NLP finds the closest point, and the bounds that
bind there are named in the :class:`~toolbox.errors.TrimError`. Both solvers are built
once per model and reused.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Dict, Iterator, Optional, Tuple

import casadi as ca
import numpy as np

from models.f16 import F16Model, get_model
from models.f16.parameters import RAD2DEG
from toolbox import interrupt
from toolbox.errors import InputError, TrimError

#: the lo-fi tables' range (the bounds of a model come from its ``alpha_range_deg``)
ALPHA_RANGE_DEG = (-10.0, 45.0)
BETA_RANGE_DEG = (-30.0, 30.0)
XDOT_TOL = 1e-8

_IPOPT = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
          "ipopt.tol": 1e-12, "ipopt.constr_viol_tol": 1e-12, "ipopt.max_iter": 200}


@dataclass(frozen=True)
class FlightCondition:
    """What to trim for.

    Parameters
    ----------
    vt_fps : float
        True airspeed, ft/s.
    alt_ft : float
        Altitude, ft.
    gamma_deg : float
        Flight-path angle (climb positive), deg.
    turn_rate_dps : float
        Steady coordinated turn rate (psi_dot), deg/s.
    pull_up_dps : float
        Pull-up pitch rate q, deg/s (instantaneous, wings level). Exclusive with a turn.
    """

    vt_fps: float = 500.0
    alt_ft: float = 15000.0
    gamma_deg: float = 0.0
    turn_rate_dps: float = 0.0
    pull_up_dps: float = 0.0

    def __post_init__(self):
        for name in ("vt_fps", "alt_ft", "gamma_deg", "turn_rate_dps", "pull_up_dps"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise InputError(f"{name} must be a finite number, got {v}")
        if self.vt_fps <= 0:
            raise InputError(f"vt_fps must be positive, got {self.vt_fps}")
        if not (0.0 <= self.alt_ft <= 50000.0):
            raise InputError(f"alt_ft must be within 0..50,000 ft (the model's atmosphere and "
                             f"engine tables), got {self.alt_ft}")
        if abs(self.gamma_deg) >= 90:
            raise InputError(f"gamma_deg must be within (-90, 90), got {self.gamma_deg}")
        if self.turn_rate_dps and self.pull_up_dps:
            raise InputError("a trim is either a coordinated turn or a pull-up, not both")

    @property
    def kind(self) -> str:
        if self.pull_up_dps:
            return "pull-up"
        if self.turn_rate_dps:
            return "coordinated turn"
        if self.gamma_deg:
            return "steady climb" if self.gamma_deg > 0 else "steady descent"
        return "wings level"


@dataclass(frozen=True)
class OperatingPoint:
    """A trimmed operating point; unpacks as ``x0, u0 = op``.

    Attributes
    ----------
    x : ndarray
        State (model units: ft, rad, ft/s, rad/s; power in percent).
    u : ndarray
        Controls (thrust lbf or throttle, elevator, aileron, rudder deg).
    y : ndarray
        The 18 outputs.
    xdot_norm : float
        Euclidean norm of the constrained state derivatives at the solution.
    """

    model: F16Model = field(repr=False)
    condition: FlightCondition
    x: np.ndarray
    u: np.ndarray
    y: np.ndarray
    xdot: np.ndarray
    xdot_norm: float
    solver_stats: Dict[str, object] = field(repr=False, default_factory=dict)
    solve_time_s: float = 0.0

    def __iter__(self) -> Iterator[np.ndarray]:
        yield self.x
        yield self.u

    @property
    def z(self) -> np.ndarray:
        """Plant state: aircraft state and actuator positions in equilibrium."""
        return self.model.plant_state(self.x, self.u)

    @property
    def lef_deg(self) -> Optional[float]:
        """The leading-edge flap at trim (deg; its steady law), None for the lo-fi model."""
        if getattr(self.model, "aero", "lofi") != "hifi":
            return None
        return self.model.lef_deg(self.x)

    def summary(self) -> Dict[str, float]:
        """Named values in display units (deg, deg/s); ``lef_deg`` is None for the lo-fi
        model."""
        x, u, y = self.x, self.u, self.y
        d = {
            "vt_fps": x[6], "alt_ft": x[2], "alpha_deg": x[7] * RAD2DEG,
            "beta_deg": x[8] * RAD2DEG, "theta_deg": x[4] * RAD2DEG, "phi_deg": x[3] * RAD2DEG,
            "p_dps": x[9] * RAD2DEG, "q_dps": x[10] * RAD2DEG, "r_dps": x[11] * RAD2DEG,
            "elevator_deg": u[1], "aileron_deg": u[2], "rudder_deg": u[3],
            "nx_g": y[12], "ny_g": y[13], "nz_g": y[14], "mach": y[15], "qbar_psf": y[16],
            "ps_psf": y[17], "xdot_norm": self.xdot_norm, "lef_deg": self.lef_deg,
        }
        if self.model.engine == "thrust":
            d["thrust_lbf"] = u[0]
            d["throttle"] = None
        else:
            d["throttle"] = u[0]
            d["power_percent"] = x[12]
            from models.f16 import engine
            d["thrust_lbf"] = float(ca.DM(engine.thrust(x[12], x[2], y[15])))
        return {k: (float(v) if v is not None else None) for k, v in d.items()}

    def to_pandas(self):
        import pandas as pd

        return pd.Series(self.summary(), name=self.condition.kind)


class _TrimProblem:
    """Decision vector w = [alpha, beta, phi, theta, p, q, r, u0, el, ail, rud, (power)];
    parameters c = [vt, alt, gamma, turn_rate, pull_up, pull_up_flag] (rad, rad/s)."""

    def __init__(self, model: F16Model):
        self.model = model
        sl = model.engine == "stevens-lewis"
        nw = 12 if sl else 11
        w = ca.SX.sym("w", nw)
        c = ca.SX.sym("c", 6)
        vt, alt, gamma, turn, pull, is_pull = (c[i] for i in range(6))
        alpha, beta, phi, theta, p, q, r = (w[i] for i in range(7))
        u = w[7:11]
        xs = [0, 0, alt, phi, theta, 0, vt, alpha, beta, p, q, r] + ([w[11]] if sl else [])
        x = ca.vertcat(*xs)
        xdot, y = model.dynamics(x, u)
        eq = [xdot[6], xdot[7], xdot[8], xdot[9], xdot[10], xdot[11],
              xdot[2] - vt * ca.sin(gamma)]
        steady = [xdot[3], xdot[4], xdot[5] - turn, y[13]]
        pullup = [p, r, q - pull, phi]
        eq += [ca.if_else(is_pull, a, b) for a, b in zip(pullup, steady)]
        if sl:
            eq.append(xdot[12])
        g = ca.vertcat(*eq)
        # scaling: accelerations ~ g, angular accelerations ~ 1 rad/s^2
        self.g_fun = ca.Function("trim_residual", [w, c], [g, x, xdot, y], ["w", "c"],
                                 ["g", "x", "xdot", "y"])
        # a tiny regulariser keeps IPOPT's Hessian well posed on the square system
        reg = 1e-10 * ca.sumsqr(w[1:7])
        self.feas = ca.nlpsol("trim", "ipopt", {"x": w, "p": c, "f": reg, "g": g}, _IPOPT)
        self.lsq = ca.nlpsol("trim_lsq", "ipopt", {"x": w, "p": c, "f": ca.sumsqr(g)},
                             dict(_IPOPT, **{"ipopt.tol": 1e-14}))
        ch = model.channels
        deg = 1.0 / RAD2DEG
        big = 10.0
        a_lo, a_hi = getattr(model, "alpha_range_deg", ALPHA_RANGE_DEG)
        b_lo, b_hi = getattr(model, "beta_range_deg", BETA_RANGE_DEG)
        lbw = [a_lo * deg, b_lo * deg, -np.pi / 2 + 1e-3,
               -np.pi / 2 + 1e-3, -big, -big, -big] + [c_.min_pos for c_ in ch]
        ubw = [a_hi * deg, b_hi * deg, np.pi / 2 - 1e-3,
               np.pi / 2 - 1e-3, big, big, big] + [c_.max_pos for c_ in ch]
        names = [f"alpha (table range {a_lo:g}..{a_hi:g} deg)",
                 f"beta (table range {b_lo:g}..{b_hi:g} deg)",
                 "phi", "theta", "p", "q", "r"] + [
            f"{c_.name} ({c_.min_pos:g}..{c_.max_pos:g} {c_.unit})" for c_ in ch]
        if sl:
            lbw.append(0.0)
            ubw.append(100.0)
            names.append("engine power (0..100 percent)")
        if sl:
            names[7] = "throttle (0..1)"
        self.lbw = np.array(lbw, float)
        self.ubw = np.array(ubw, float)
        self.names = names
        self.nw = nw
        self.ng = g.shape[0]

    def relaxed_bounds(self) -> Tuple[np.ndarray, np.ndarray]:
        """Bounds with the table range and the control limits opened up (diagnosis)."""
        lo, hi = self.lbw.copy(), self.ubw.copy()
        lo[:2], hi[:2] = -np.radians(85.0), np.radians(85.0)
        lo[7:11] = [-1e6, -180.0, -180.0, -180.0]
        hi[7:11] = [1e6, 180.0, 180.0, 180.0]
        if self.model.engine == "stevens-lewis":
            lo[7], hi[7] = -5.0, 5.0
            lo[11], hi[11] = -1000.0, 1000.0
        return lo, hi

    def guesses(self, cond: FlightCondition) -> Iterator[np.ndarray]:
        sl = self.model.engine == "stevens-lewis"
        for alpha_deg, u0 in ((5.0, 0.2 if sl else 3000.0), (15.0, 0.5 if sl else 8000.0),
                              (1.0, 0.8 if sl else 14000.0), (30.0, 0.9 if sl else 15000.0)):
            a = alpha_deg / RAD2DEG
            gam = np.radians(cond.gamma_deg)
            w0 = [a, 0, 0, a + gam, 0, np.radians(cond.pull_up_dps), 0, u0, -2.0, 0, 0]
            if sl:
                w0.append(min(100.0, 64.94 * u0 if u0 <= 0.77 else 217.38 * u0 - 117.38))
            yield np.clip(np.array(w0), self.lbw, self.ubw)


_PROBLEMS: Dict[int, _TrimProblem] = {}


def _problem(model: F16Model) -> _TrimProblem:
    key = id(model)
    prob = _PROBLEMS.get(key)
    if prob is None or prob.model is not model:
        prob = _PROBLEMS[key] = _TrimProblem(model)
    return prob


def trim(vt_fps: float = 500.0, alt_ft: float = 15000.0, *, gamma_deg: float = 0.0,
         turn_rate_dps: float = 0.0, pull_up_dps: float = 0.0,
         model: Optional[F16Model] = None) -> OperatingPoint:
    """Trim the F-16 at a flight condition.

    Parameters
    ----------
    vt_fps, alt_ft : float
        Airspeed (ft/s) and altitude (ft).
    gamma_deg : float
        Flight-path angle, deg (steady climb or descent).
    turn_rate_dps : float
        Coordinated turn rate, deg/s.
    pull_up_dps : float
        Pull-up pitch rate, deg/s.
    model : F16Model, optional
        Default: the source's model (thrust control, xcg 0.30, lo-fi). With
        ``F16Model(aero="hifi")`` the flap is at its steady law.

    Returns
    -------
    OperatingPoint

    Raises
    ------
    TrimError
        When the condition cannot be trimmed; the message names the binding limit(s).
    """
    cond = FlightCondition(float(vt_fps), float(alt_ft), float(gamma_deg),
                           float(turn_rate_dps), float(pull_up_dps))
    model = model if model is not None else get_model()
    prob = _problem(model)
    c = np.array([cond.vt_fps, cond.alt_ft, np.radians(cond.gamma_deg),
                  np.radians(cond.turn_rate_dps), np.radians(cond.pull_up_dps),
                  1.0 if cond.pull_up_dps else 0.0])
    zeros = np.zeros(prob.ng)
    t0 = time.perf_counter()
    best = None
    for w0 in prob.guesses(cond):
        sol = prob.feas(x0=w0, p=c, lbx=prob.lbw, ubx=prob.ubw, lbg=zeros, ubg=zeros)
        interrupt.check()   # CasADi swallows a Ctrl-C during the solve
        w = np.asarray(sol["x"]).ravel()
        gval = np.asarray(prob.g_fun(w, c)[0]).ravel()
        norm = float(np.linalg.norm(gval))
        if best is None or norm < best[1]:
            best = (w, norm, dict(prob.feas.stats()))
        if norm < XDOT_TOL:
            break
    w, norm, stats = best
    if norm >= XDOT_TOL:
        _diagnose(prob, cond, c)
    elapsed = time.perf_counter() - t0
    _, x, xdot, y = (np.asarray(v).ravel() for v in prob.g_fun(w, c))
    x = x.copy()
    x[5] = 0.0
    return OperatingPoint(model, cond, x, w[7:11].copy(), y, xdot, norm,
                          {k: stats.get(k) for k in ("return_status", "iter_count", "success")},
                          elapsed)


def _diagnose(prob: _TrimProblem, cond: FlightCondition, c: np.ndarray) -> None:
    """Raise a TrimError that names the limits the condition would need to exceed.

    First the same equations are solved with the control and table limits relaxed: if
    that trims, the limits its solution violates are the binding ones (with the values
    needed). Otherwise the closest point within the limits (bounded least squares) is
    reported with the bounds active there.
    """
    what = (f"{cond.kind} at vt {cond.vt_fps:g} ft/s, alt {cond.alt_ft:g} ft"
            + (f", gamma {cond.gamma_deg:g} deg" if cond.gamma_deg else "")
            + (f", turn rate {cond.turn_rate_dps:g} deg/s" if cond.turn_rate_dps else "")
            + (f", pull-up {cond.pull_up_dps:g} deg/s" if cond.pull_up_dps else ""))
    zeros = np.zeros(prob.ng)
    lo, hi = prob.relaxed_bounds()
    for w0 in prob.guesses(cond):
        sol = prob.feas(x0=w0, p=c, lbx=lo, ubx=hi, lbg=zeros, ubg=zeros)
        interrupt.check()   # CasADi swallows a Ctrl-C during the solve
        w = np.asarray(sol["x"]).ravel()
        if np.linalg.norm(np.asarray(prob.g_fun(w, c)[0]).ravel()) < XDOT_TOL:
            viol = []
            for i, name in enumerate(prob.names):
                val = w[i] * (RAD2DEG if i < 7 else 1.0)
                unit = (" deg" if i < 2 else
                        f" {prob.model.channels[i - 7].unit}"
                        if 7 <= i < 11 and prob.model.channels[i - 7].unit != "-" else
                        " percent" if i == 11 else "")
                if w[i] < prob.lbw[i] - 1e-9:
                    viol.append(f"{name} would need {val:.4g}{unit}, below its lower limit")
                elif w[i] > prob.ubw[i] + 1e-9:
                    viol.append(f"{name} would need {val:.4g}{unit}, above its upper limit")
            if viol:
                raise TrimError(f"cannot trim {what}: binding limit: {'; '.join(viol)}")
    best = None
    for w0 in prob.guesses(cond):
        sol = prob.lsq(x0=w0, p=c, lbx=prob.lbw, ubx=prob.ubw)
        interrupt.check()   # CasADi swallows a Ctrl-C during the solve
        w = np.asarray(sol["x"]).ravel()
        r = float(np.linalg.norm(np.asarray(prob.g_fun(w, c)[0]).ravel()))
        if best is None or r < best[1]:
            best = (w, r)
    w, r = best
    span = prob.ubw - prob.lbw
    tol = 1e-4 * np.where(np.isfinite(span), span, 1.0)
    binding = []
    for i, name in enumerate(prob.names):
        if w[i] - prob.lbw[i] <= tol[i]:
            binding.append(f"{name} at its lower limit")
        elif prob.ubw[i] - w[i] <= tol[i]:
            binding.append(f"{name} at its upper limit")
    if binding:
        raise TrimError(f"cannot trim {what}: closest point has {'; '.join(binding)} "
                        f"(residual norm {r:.3g})")
    raise TrimError(f"cannot trim {what}: no equilibrium found within the limits "
                    f"(closest residual norm {r:.3g})")
