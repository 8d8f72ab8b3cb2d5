"""Linearisation of the F-16 by exact CasADi Jacobians, as python-control systems.

``linearize(op)`` returns a named :class:`control.StateSpace` in the model's units
(ft, rad, ft/s, rad/s; thrust lbf or throttle, surfaces deg). ``longitudinal`` and
``lateral`` cut out the classical subsystems and ``modes`` names the eigenvalues
(short period, phugoid, roll, spiral, Dutch roll) with frequency and damping.
"""
from __future__ import annotations

from typing import Dict, Tuple

import casadi as ca
import control as ct
import numpy as np
import pandas as pd

from models.f16 import NO_FAULT, F16Model
from toolbox.errors import InputError

LONGITUDINAL_STATES = ("vt", "alpha", "theta", "q")
LATERAL_STATES = ("beta", "phi", "p", "r")

_CACHE: Dict[Tuple[int, bool], Tuple[F16Model, ca.Function]] = {}


def _jacobian_function(model: F16Model, with_actuators: bool) -> ca.Function:
    key = (id(model), with_actuators)
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    if with_actuators:
        z = ca.SX.sym("z", model.nz)
        cmd = ca.SX.sym("cmd", 4)
        zdot, y, _ = model.plant(z, cmd, ca.DM(NO_FAULT))
        xs, us, f, h = z, cmd, zdot, y
    else:
        xs = ca.SX.sym("x", model.nx)
        us = ca.SX.sym("u", 4)
        f, h = model.dynamics(xs, us)
    fun = ca.Function("f16_jacobians", [xs, us],
                      [ca.jacobian(f, xs), ca.jacobian(f, us), ca.jacobian(h, xs),
                       ca.jacobian(h, us)], ["x", "u"], ["A", "B", "C", "D"])
    _CACHE[key] = (model, fun)
    return fun


def linearize(op=None, *, x=None, u=None, model: F16Model | None = None,
              with_actuators: bool = False, name: str = "f16") -> ct.StateSpace:
    """Linearise the model at an operating point (or at any ``x``, ``u``).

    Parameters
    ----------
    op : OperatingPoint, optional
        A trim result; alternatively give ``x``, ``u`` and ``model``.
    with_actuators : bool
        Include the actuator states (inputs are then the actuator commands).

    Returns
    -------
    control.StateSpace
        Continuous-time, with named states, inputs and outputs.
    """
    if op is not None:
        model = op.model
        x, u = op
    if model is None or x is None or u is None:
        raise InputError("linearize needs an operating point, or x, u and model")
    x = np.asarray(x, float).ravel()
    u = np.asarray(u, float).ravel()
    if x.size != model.nx or u.size != 4:
        raise InputError(f"x must have {model.nx} entries and u 4, got {x.size} and {u.size}")
    lay = model.layout
    states = list(lay.state_names)
    if with_actuators:
        xs = model.plant_state(x, u)
        # actuator positions <channel>_pos, then (hi-fi) the flap states lef_lag, lef
        states = list(model.plant_state_names)
        inputs = [f"{n}_cmd" for n in lay.input_names]
    else:
        xs = x
        inputs = list(lay.input_names)
    A, B, C, D = (np.asarray(m) for m in _jacobian_function(model, with_actuators)(xs, u))
    outputs = [f"{n}_out" if n in states else n for n in lay.output_names]
    return ct.ss(A, B, C, D, states=states, inputs=inputs, outputs=outputs, name=name)


def _subsystem(sys: ct.StateSpace, states, inputs, name) -> ct.StateSpace:
    sidx = [sys.state_labels.index(s) for s in states]
    iidx = [sys.input_labels.index(i) for i in inputs]
    oidx = [sys.output_labels.index(f"{s}_out") for s in states]
    A = sys.A[np.ix_(sidx, sidx)]
    B = sys.B[np.ix_(sidx, iidx)]
    C = sys.C[np.ix_(oidx, sidx)]
    D = sys.D[np.ix_(oidx, iidx)]
    return ct.ss(A, B, C, D, states=list(states), inputs=list(inputs),
                 outputs=[f"{s}_out" for s in states], name=name)


def longitudinal(sys: ct.StateSpace) -> ct.StateSpace:
    """The longitudinal subsystem: states vt, alpha, theta, q; inputs thrust (or throttle)
    and elevator."""
    first = sys.input_labels[0]
    return _subsystem(sys, LONGITUDINAL_STATES, (first, sys.input_labels[1]),
                      f"{sys.name}_longitudinal")


def lateral(sys: ct.StateSpace) -> ct.StateSpace:
    """The lateral-directional subsystem: states beta, phi, p, r; inputs aileron, rudder."""
    return _subsystem(sys, LATERAL_STATES, tuple(sys.input_labels[2:4]), f"{sys.name}_lateral")


def _mode_rows(eigs, names_complex, names_real, axis):
    eigs = np.asarray(eigs)
    cplx = sorted([e for e in eigs if e.imag > 1e-9], key=lambda e: -abs(e))
    real = sorted([e.real for e in eigs if abs(e.imag) <= 1e-9], key=lambda e: -abs(e))
    rows = []
    for i, e in enumerate(cplx):
        label = names_complex[i] if i < len(names_complex) else f"{axis} oscillatory {i + 1}"
        wn = abs(e)
        rows.append({"axis": axis, "mode": label, "real": e.real, "imag": e.imag,
                     "wn_rad_s": wn, "zeta": -e.real / wn, "period_s": 2 * np.pi / e.imag,
                     "time_constant_s": np.nan})
    for i, e in enumerate(real):
        label = names_real[i] if i < len(names_real) else f"{axis} real {i + 1}"
        rows.append({"axis": axis, "mode": label, "real": e, "imag": 0.0,
                     "wn_rad_s": abs(e), "zeta": np.sign(-e) if e else np.nan,
                     "period_s": np.nan,
                     "time_constant_s": -1.0 / e if e else np.inf})
    return rows


def _decoupled_rows(sys: ct.StateSpace):
    lon = np.linalg.eigvals(longitudinal(sys).A)
    lat = np.linalg.eigvals(lateral(sys).A)
    rows = _mode_rows(lon, ("short period", "phugoid"), ("short period (real)",
                                                          "short period (real) 2",
                                                          "phugoid (real)", "phugoid (real) 2"),
                      "longitudinal")
    lon_c = sum(1 for e in lon if e.imag > 1e-9)
    if lon_c == 1:  # only one oscillatory pair: decide by frequency
        for r in rows:
            if r["mode"] == "short period" and r["wn_rad_s"] < 0.5:
                r["mode"] = "phugoid"
        for r in rows:
            if r["axis"] == "longitudinal" and r["imag"] == 0.0:
                r["mode"] = ("short period (real)" if abs(r["real"]) > 0.5 else "phugoid (real)")
    rows += _mode_rows(lat, ("dutch roll",), ("roll", "spiral"), "lateral")
    return rows


def modes(sys: ct.StateSpace) -> pd.DataFrame:
    """Modal summary of a full linearisation (from :func:`linearize`).

    The eigenvalues are those of the full model (less the navigation states npos, epos
    and psi, which only integrate the motion), so coupling between the axes (engine
    momentum, a banked turn) is included. Each is named after the nearest eigenvalue of
    the classical decoupled subsystems: the longitudinal pair of higher frequency is the
    short period, the lower the phugoid (a pair split into real roots is listed as such);
    laterally the fastest real root is the roll mode, the slowest the spiral and the
    complex pair the Dutch roll. Roots with no decoupled counterpart are the altitude
    (density) mode, with the Stevens & Lewis engine the engine power lag, with the
    actuator states each actuator's lag ("elevator actuator", axis "actuator"), and in strongly
    coupled conditions (a steep turn) a "coupled oscillation".
    ``decoupled_real``/``decoupled_imag`` give the decoupled eigenvalue for comparison;
    a large gap means the axes are strongly coupled at this point.
    Frequencies in rad/s; time constants in s (negative means unstable).
    """
    from scipy.optimize import linear_sum_assignment

    labels = list(sys.state_labels)
    keep = [i for i, s in enumerate(labels) if s not in ("npos", "epos", "psi")]
    A = np.asarray(sys.A)
    full = np.linalg.eigvals(A[np.ix_(keep, keep)])
    full = full[full.imag >= -1e-9]           # one root per complex pair
    dec_rows = _decoupled_rows(sys)             # idem (upper half-plane)
    dec = np.array([complex(r["real"], r["imag"]) for r in dec_rows])
    cost = np.abs(full[:, None] - dec[None, :])
    ri, ci = linear_sum_assignment(cost)
    match = dict(zip(ri, ci))
    a_pow = A[labels.index("power"), labels.index("power")] if "power" in labels else None
    # actuator lags (with_actuators) do not couple back either: roots A[pos, pos]
    actuators = [(s[:-4], A[j, j]) for j, s in enumerate(labels) if s.endswith("_pos")]
    rows = []
    for i, lam in enumerate(full):
        if i in match:
            src = dec_rows[match[i]]
            dlam = dec[match[i]]
            mode, axis = src["mode"], src["axis"]
        else:
            dlam = complex(np.nan, np.nan)
            # the engine's power lag does not couple back: its root is A[power, power]
            act = next((k for k, (_, a) in enumerate(actuators)
                        if abs(lam - a) <= 1e-6 * max(1.0, abs(a))), None)
            if a_pow is not None and abs(lam - a_pow) <= 1e-6 * max(1.0, abs(a_pow)):
                mode, axis = "engine power", "engine"
            elif act is not None:
                mode, axis = f"{actuators.pop(act)[0]} actuator", "actuator"
            elif lam.imag > 1e-9:
                mode, axis = "coupled oscillation", "coupled"
            else:
                mode, axis = "altitude", "longitudinal"
        wn = abs(lam)
        oscill = lam.imag > 1e-9
        rows.append({"axis": axis, "mode": mode, "real": lam.real, "imag": max(lam.imag, 0.0),
                     "wn_rad_s": wn,
                     "zeta": (-lam.real / wn) if oscill else (np.sign(-lam.real) if lam.real else np.nan),
                     "period_s": 2 * np.pi / lam.imag if oscill else np.nan,
                     "time_constant_s": np.nan if oscill else (-1.0 / lam.real if lam.real else np.inf),
                     "decoupled_real": dlam.real, "decoupled_imag": dlam.imag})
    order = {"short period": 0, "phugoid": 1, "dutch roll": 2, "roll": 3, "spiral": 4}
    rows.sort(key=lambda r: (order.get(r["mode"], 5), r["mode"]))
    return pd.DataFrame(rows).set_index("mode")
