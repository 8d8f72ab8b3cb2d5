"""The F-16 model object: equations built once as CasADi Functions with named ports.

``F16Model(params, engine)`` holds

- ``dynamics``: (x, u) -> (xdot, y), the bare aircraft;
- ``actuators``: the actuator block (on by default; ``actuators=False`` feeds commands
  straight to the aircraft), with fault inputs on every channel;
- ``plant``: (z, cmd, fault) -> (zdot, y, surfaces), aircraft plus actuators, where
  ``z = [x; actuator positions]`` and ``fault = [override(4), value(4), effectiveness(4)]``:
  on a channel with override 1 the actuator is driven to ``value`` instead of the command
  (lock-in-place, float, hard-over), and the surface acts with ``effectiveness`` times its
  position (loss of effectiveness).

The model is fixed once built; build another for other parameters.

Aerodynamics: ``aero="lofi"`` (default) is the Stevens & Lewis textbook model, unchanged;
``aero="hifi"`` is the NASA TP-1538 data (:mod:`models.f16.hifi`), the "true aircraft"
with its leading-edge flap:

- ``dynamics`` sets the flap by its steady law
  ``lef = 1.38 alpha_deg - 9.05 qbar/ps + 1.45`` (clipped to 0..25 deg), the trim's
  setting; ``dynamics_lef`` takes the flap as a third input instead;
- ``plant`` carries two more states after the actuator positions,
  ``z = [x; actuator positions; lef_lag; lef]`` (deg; names in
  :attr:`F16Model.plant_state_names`, the flap's index :attr:`F16Model.lef_index`):
  with ``lef="dynamic"`` the lead-lag ``1.38 (2 s + 7.25)/(s + 7.25)`` on alpha and the
  flap actuator ``1/(0.136 s + 1)`` (25 deg/s, 0..25 deg) move them; with ``lef="hold"``
  their derivatives are zero, so the flap stays where ``z`` starts (``plant_state`` puts
  it at the steady law of the trim point).

Ports and port layouts of ``dynamics``, ``actuators`` and ``plant`` are those of the lo-fi
model; only ``nz`` grows by 2.

Leaving the aerodynamic data: the hi-fi tables are held at their edges (never
extrapolated); :attr:`F16Model.data_limits` (a CasADi Function) and
:meth:`F16Model.envelope_violation` / :meth:`F16Model.check_envelope` tell when a state
is outside the data, naming the variable and the limit.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Optional, Tuple

import casadi as ca
import numpy as np

from models.f16 import hifi
from models.f16.atmosphere import air_data
from models.f16.eom import derivatives
from models.f16.parameters import (NLPLANT_ACTUATORS, RAD2DEG, THROTTLE_CHANNEL,
                                   ActuatorChannel, F16Parameters)
from toolbox.errors import InputError

ENGINES = ("thrust", "stevens-lewis")
AERO_MODELS = ("lofi", "hifi")
LEF_MODES = ("dynamic", "hold")
#: the hi-fi plant's flap states, after the actuator positions: the lead-lag's lag state
#: (deg of alpha; equals alpha_deg in steady state) and the flap deflection
LEF_STATE_NAMES = ("lef_lag", "lef")
LEF_STATE_UNITS = ("deg", "deg")

#: the lo-fi tables' range (the textbook's; its look-ups extrapolate linearly beyond):
#: (variable, "lower"/"upper", bound, unit, what)
LOFI_DATA_LIMITS = (
    ("alpha", "lower", -10.0, "deg", "the lo-fi tables"),
    ("alpha", "upper", 45.0, "deg", "the lo-fi tables"),
    ("beta", "lower", -30.0, "deg", "the lo-fi tables"),
    ("beta", "upper", 30.0, "deg", "the lo-fi tables"),
)

STATE_NAMES = ("npos", "epos", "alt", "phi", "theta", "psi", "vt", "alpha", "beta",
               "p", "q", "r")
STATE_UNITS = ("ft", "ft", "ft", "rad", "rad", "rad", "ft/s", "rad", "rad",
               "rad/s", "rad/s", "rad/s")
OUTPUT_NAMES = STATE_NAMES + ("nx", "ny", "nz", "mach", "qbar", "ps")
OUTPUT_UNITS = STATE_UNITS + ("g", "g", "g", "-", "psf", "psf")
SURFACES = ("elevator", "aileron", "rudder")

#: the fault input's layout: override flags, override values, effectiveness, per channel
N_CHANNELS = 4
N_FAULT = 3 * N_CHANNELS
NO_FAULT = np.r_[np.zeros(N_CHANNELS), np.zeros(N_CHANNELS), np.ones(N_CHANNELS)]


@dataclass(frozen=True)
class ModelLayout:
    state_names: Tuple[str, ...]
    state_units: Tuple[str, ...]
    input_names: Tuple[str, ...]
    input_units: Tuple[str, ...]
    output_names: Tuple[str, ...]
    output_units: Tuple[str, ...]


class F16Model:
    """The Stevens & Lewis F-16 (lo-fi or hi-fi aerodynamics) with an actuator block.

    Parameters
    ----------
    params : F16Parameters, optional
        Mass, inertia, geometry, centre of gravity, engine momentum.
    engine : {"thrust", "stevens-lewis"}
        ``"thrust"``: thrust in lbf is the first control (nlplant, the source's setting);
        ``"stevens-lewis"``: throttle in [0, 1] with the book's engine tables and power lag
        (adds the power state, percent).
    actuators : bool
        Include the actuator dynamics in :attr:`plant` (default True).
    aero : {"lofi", "hifi"}
        Aerodynamic data: the textbook's lo-fi tables (default) or the NASA TP-1538
        hi-fi tables with the leading-edge flap.
    lef : {"dynamic", "hold"}
        Hi-fi only: the flap in :attr:`plant` follows its dynamic law (default) or holds
        its initial value (the trim's, from :meth:`plant_state`).

    Attributes
    ----------
    dynamics : casadi.Function
        ``(x, u) -> (xdot, y)``; hi-fi: flap at its steady law.
    dynamics_lef : casadi.Function or None
        Hi-fi: ``(x, u, lef_deg) -> (xdot, y)`` with the flap given.
    lef_steady : casadi.Function or None
        Hi-fi: ``x -> lef_deg``, the steady flap law (clipped to 0..25 deg).
    plant : casadi.Function
        ``(z, cmd, fault) -> (zdot, y, surfaces)``.
    plant_state_names, plant_state_units : tuple of str
        The layout of ``z``: states, ``<channel>_pos`` per lagged actuator, then (hi-fi)
        ``lef_lag``, ``lef``.
    lef_index : int or None
        Index of the flap deflection (deg) in ``z`` (hi-fi); ``lef_index - 1`` is the
        lead-lag state.
    data_limits : casadi.Function
        ``(x, u) -> excess``: per entry of :attr:`data_limit_names`, how far (deg) the
        point is outside the aerodynamic data (positive: outside).
    alpha_range_deg, beta_range_deg : tuple of float
        The range inside every table: lo-fi alpha -10..45, hi-fi alpha -20..45 (the flap
        tables end at 45), beta -30..30 deg.
    """

    def __init__(self, params: F16Parameters | None = None, engine: str = "thrust",
                 actuators: bool = True, aero: str = "lofi", lef: str = "dynamic"):
        if engine not in ENGINES:
            raise InputError(f"unknown engine {engine!r}; choose one of {', '.join(ENGINES)}")
        if aero not in AERO_MODELS:
            raise InputError(f"unknown aerodynamic model {aero!r}; choose one of "
                             f"{', '.join(AERO_MODELS)}")
        if lef not in LEF_MODES:
            raise InputError(f"unknown leading-edge-flap mode {lef!r}; choose one of "
                             f"{', '.join(LEF_MODES)}")
        if aero == "lofi" and lef != "dynamic":
            raise InputError("the leading-edge flap (lef) is part of the hi-fi model; "
                             "use aero='hifi' with lef='hold'")
        self.params = params if params is not None else F16Parameters()
        self.engine = engine
        self.aero = aero
        self.lef_mode = lef if aero == "hifi" else None
        self.with_actuators = bool(actuators)
        first = THROTTLE_CHANNEL if engine == "stevens-lewis" else NLPLANT_ACTUATORS[0]
        self.channels: Tuple[ActuatorChannel, ...] = (first,) + NLPLANT_ACTUATORS[1:]
        if not self.with_actuators:
            self.channels = tuple(ActuatorChannel(c.name, c.unit, -np.inf, np.inf, np.inf, None)
                                  for c in self.channels)
        nx = 13 if engine == "stevens-lewis" else 12
        snames = STATE_NAMES + (("power",) if nx == 13 else ())
        sunits = STATE_UNITS + (("percent",) if nx == 13 else ())
        first_unit = "-" if engine == "stevens-lewis" else "lbf"
        self.layout = ModelLayout(snames, sunits, (first.name,) + SURFACES,
                                  (first_unit, "deg", "deg", "deg"), OUTPUT_NAMES, OUTPUT_UNITS)
        self.nx = nx
        self.nu = 4
        self.ny = len(OUTPUT_NAMES)
        hi = aero == "hifi"

        x = ca.SX.sym("x", nx)
        u = ca.SX.sym("u", 4)
        xdot, y = derivatives(x, u, self.params, engine, aero)
        self.dynamics = ca.Function("f16_dynamics", [x, u], [xdot, y], ["x", "u"], ["xdot", "y"])
        self.dynamics_lef = self.lef_steady = None
        if hi:
            lef_in = ca.SX.sym("lef_deg")
            xdot_l, y_l = derivatives(x, u, self.params, engine, aero, lef_deg=lef_in)
            self.dynamics_lef = ca.Function("f16_dynamics_lef", [x, u, lef_in], [xdot_l, y_l],
                                            ["x", "u", "lef_deg"], ["xdot", "y"])
            _, qbar, ps, _ = air_data(x[6], x[2])
            self.lef_steady = ca.Function(
                "f16_lef_steady", [x], [hifi.lef_steady_deg(x[7] * RAD2DEG, qbar, ps)],
                ["x"], ["lef_deg"])

        # actuator block
        self.lagged = tuple(i for i, c in enumerate(self.channels) if c.gain_per_s is not None)
        self.na = len(self.lagged)
        xa = ca.SX.sym("xa", self.na)
        cmd = ca.SX.sym("cmd", 4)
        flt = ca.SX.sym("fault", N_FAULT)
        xa_dot, surf = [], []
        k = 0
        for i, c in enumerate(self.channels):
            o, v, e = flt[i], flt[N_CHANNELS + i], flt[2 * N_CHANNELS + i]
            target = (1 - o) * ca.fmin(ca.fmax(cmd[i], c.min_pos), c.max_pos) + o * v
            if c.gain_per_s is None:
                surf.append(e * target)
            else:
                rate = c.gain_per_s * (target - xa[k])
                xa_dot.append(ca.fmin(ca.fmax(rate, -c.rate_limit), c.rate_limit))
                surf.append(e * xa[k])
                k += 1
        surf = ca.vertcat(*surf)
        xa_dot = ca.vertcat(*xa_dot) if xa_dot else ca.SX(0, 1)
        self.actuators = ca.Function("f16_actuators", [xa, cmd, flt], [xa_dot, surf],
                                     ["xa", "cmd", "fault"], ["xa_dot", "surfaces"])
        self.plant_state_names = snames + tuple(f"{self.channels[i].name}_pos"
                                                for i in self.lagged)
        self.plant_state_units = sunits + tuple(self.channels[i].unit for i in self.lagged)
        if hi:
            zl = ca.SX.sym("z_lef", len(LEF_STATE_NAMES))
            z = ca.vertcat(x, xa, zl)
            xdot_p, y_p = derivatives(x, surf, self.params, engine, aero, lef_deg=zl[1])
            if lef == "dynamic":
                lag_dot, lef_dot = hifi.lef_dynamics(x[7] * RAD2DEG, y_p[16], y_p[17],
                                                     zl[0], zl[1])
                zl_dot = ca.vertcat(lag_dot, lef_dot)
            else:
                zl_dot = ca.SX.zeros(len(LEF_STATE_NAMES))
            zdot = ca.vertcat(xdot_p, xa_dot, zl_dot)
            self.plant_state_names += LEF_STATE_NAMES
            self.plant_state_units += LEF_STATE_UNITS
            self.lef_index = nx + self.na + 1
        else:
            z = ca.vertcat(x, xa)
            xdot_p, y_p = derivatives(x, surf, self.params, engine)
            zdot = ca.vertcat(xdot_p, xa_dot)
            self.lef_index = None
        self.nz = z.shape[0]
        self.plant = ca.Function("f16_plant", [z, cmd, flt], [zdot, y_p, surf],
                                 ["z", "cmd", "fault"], ["zdot", "y", "surfaces"])

        # where the aerodynamic data end
        limits = hifi.DATA_LIMITS if hi else LOFI_DATA_LIMITS
        value = {"alpha": x[7] * RAD2DEG, "beta": x[8] * RAD2DEG, "elevator": u[1]}
        excess = [value[var] - bound if sense == "upper" else bound - value[var]
                  for var, sense, bound, _, _ in limits]
        self._limits = limits
        lows = [b for var, sense, b, _, _ in limits if var == "alpha" and sense == "lower"]
        highs = [b for var, sense, b, _, _ in limits if var == "alpha" and sense == "upper"]
        #: alpha and beta ranges (deg) inside every aerodynamic table (trim bounds)
        self.alpha_range_deg = (max(lows), min(highs))
        self.beta_range_deg = (max(b for var, sense, b, _, _ in limits
                                   if var == "beta" and sense == "lower"),
                               min(b for var, sense, b, _, _ in limits
                                   if var == "beta" and sense == "upper"))
        self.data_limit_names = tuple(
            f"{var} {'above' if sense == 'upper' else 'below'} {bound:g} {unit}"
            for var, sense, bound, unit, _ in limits)
        self.data_limits = ca.Function("f16_data_limits", [x, u], [ca.vertcat(*excess)],
                                       ["x", "u"], ["excess"])

    # ------------------------------------------------------------------ helpers
    def actuator_state(self, u) -> np.ndarray:
        """Actuator positions in equilibrium with the control vector ``u``."""
        u = np.asarray(u, float).ravel()
        return np.array([u[i] for i in self.lagged])

    def lef_deg(self, x) -> float:
        """The steady leading-edge-flap deflection (deg) at state ``x`` (hi-fi only)."""
        if self.lef_steady is None:
            raise InputError("the lo-fi model has no leading-edge flap; use aero='hifi'")
        x = np.asarray(x, float).ravel()
        if x.size != self.nx:
            raise InputError(f"x must have {self.nx} entries, got {x.size}")
        return float(self.lef_steady(x))

    def lef_state(self, x) -> np.ndarray:
        """The flap states ``[lef_lag, lef]`` (deg) in equilibrium at ``x`` (hi-fi), else
        an empty array."""
        if self.aero != "hifi":
            return np.zeros(0)
        x = np.asarray(x, float).ravel()
        return np.array([x[7] * RAD2DEG, self.lef_deg(x)])

    def plant_state(self, x, u) -> np.ndarray:
        """``z = [x; actuator positions; (hi-fi) lef_lag, lef]`` at equilibrium with ``u``."""
        x = np.asarray(x, float).ravel()
        return np.r_[x, self.actuator_state(u), self.lef_state(x)]

    def xdot(self, x, u) -> np.ndarray:
        """Numerical state derivative of the bare aircraft."""
        return np.asarray(self.dynamics(x, u)[0]).ravel()

    def outputs(self, x, u) -> np.ndarray:
        """Numerical 18 outputs of the bare aircraft."""
        return np.asarray(self.dynamics(x, u)[1]).ravel()

    def envelope_violation(self, x, u=None, time_s=None) -> Optional[str]:
        """Where a state (or a trajectory) leaves the aerodynamic data, or None.

        Parameters
        ----------
        x : array (nx,) or (n, m >= nx)
            States; plant states ``z`` are accepted (their first ``nx`` entries are used).
        u : array (4,) or (n, 4), optional
            Controls or effective surfaces (the plant's ``surfaces``); without them the
            elevator limits are not checked.
        time_s : array (n,), optional
            Sample times, to name the time (s) of the first sample outside.

        Returns
        -------
        str or None
            A message naming the first sample outside the data, the variable, its value
            and the limit; None when every sample is inside.
        """
        X = np.atleast_2d(np.asarray(x, float))
        if X.shape[1] < self.nx:
            raise InputError(f"x must have at least {self.nx} entries per sample, got "
                             f"{X.shape[1]}")
        X = X[:, :self.nx]
        n = X.shape[0]
        if u is None:
            U = np.zeros((n, 4))
            skip = {k for k, lim in enumerate(self._limits) if lim[0] == "elevator"}
        else:
            U = np.atleast_2d(np.asarray(u, float))
            if U.shape[1] != 4 or U.shape[0] not in (1, n):
                raise InputError(f"u must be (4,) or ({n}, 4), got {U.shape}")
            U = np.broadcast_to(U, (n, 4))
            skip = set()
        # the same bounds as :attr:`data_limits`, evaluated in numpy (a run's whole
        # trajectory at once; building a CasADi map per call cost more than the run)
        value = {"alpha": X[:, 7] * RAD2DEG, "beta": X[:, 8] * RAD2DEG, "elevator": U[:, 1]}
        E = np.array([value[var] - bound if sense == "upper" else bound - value[var]
                      for var, sense, bound, _, _ in self._limits]).reshape(-1, n)
        for k in skip:
            E[k] = -np.inf
        bad = np.argwhere(E.T > 1e-9)
        if not bad.size:
            return None
        i, k = bad[0]
        var, sense, bound, unit, what = self._limits[k]
        val = {"alpha": X[i, 7] * RAD2DEG, "beta": X[i, 8] * RAD2DEG, "elevator": U[i, 1]}[var]
        where = f" at sample {i}" if n > 1 else ""
        if time_s is not None:
            where = f" at t = {float(np.asarray(time_s, float).ravel()[i]):.6g} s"
        return (f"{var} = {val:.4g} {unit}{where} is {'above' if sense == 'upper' else 'below'} "
                f"{bound:g} {unit}, the {'upper' if sense == 'upper' else 'lower'} end of "
                f"{what} ({self.aero} aerodynamics; "
                f"{'the model holds the coefficients at the table edge' if self.aero == 'hifi' else 'the tables extrapolate linearly'})")

    def check_envelope(self, x, u=None) -> None:
        """Raise :class:`~toolbox.errors.InputError` when :meth:`envelope_violation` finds
        a sample outside the aerodynamic data."""
        msg = self.envelope_violation(x, u)
        if msg is not None:
            raise InputError(f"outside the aerodynamic data: {msg}")

    def __repr__(self) -> str:
        aero = (f", aero='hifi', lef={self.lef_mode!r}" if self.aero == "hifi" else "")
        return (f"F16Model(engine={self.engine!r}, xcg={self.params.xcg}, "
                f"heng={self.params.heng_slugft2_s}, actuators={self.with_actuators}{aero})")


@lru_cache(maxsize=16)
def get_model(params: F16Parameters | None = None, engine: str = "thrust",
              actuators: bool = True, aero: str = "lofi", lef: str = "dynamic") -> F16Model:
    """A shared, cached model for these settings (models are immutable once built)."""
    return F16Model(params, engine, actuators, aero, lef)
