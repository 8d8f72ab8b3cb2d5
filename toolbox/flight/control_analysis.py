"""Loop analysis of the flight control system (:mod:`toolbox.flight.control`): margins at
each actuator and the closed-loop modes, from the linearised plant and the linearised
CasADi control law, in discrete time with the sensors' delays."""
from __future__ import annotations

from typing import Dict, Optional, Sequence, Tuple

import casadi as ca
import numpy as np

from models.f16 import NO_FAULT
from toolbox.errors import InputError
from toolbox.flight.control import (DEG, ct, MEAS_NAMES, MEAS_Y_INDEX, N_XC, FCSDesign,
                                    fcs_function, get_design, reference_vector)
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")


#: mode configurations analysed: full autopilot, and the stability augmentation alone
ANALYSIS_CONFIGS = {"autopilot": (1.0, 1.0, 1.0, 1.0), "sas": (0.0, 0.0, 0.0, 0.0)}
_CHANNEL_LABELS = ("thrust", "elevator", "aileron", "rudder")


def _discrete_loop(op, design: FCSDesign, modes, dt_s: float, delay_steps):
    """Open-loop matrices from plant commands to FCS commands (discrete, ZOH)."""
    from scipy.signal import cont2discrete

    model = op.model
    z = ca.SX.sym("z", model.nz)
    u = ca.SX.sym("u", 4)
    zdot, y, surf = model.plant(z, u, ca.DM(NO_FAULT))
    meas = ca.vertcat(*[y[i] for i in MEAS_Y_INDEX], surf[1], surf[2], surf[3])
    jac = ca.Function("plant_jacobians", [z, u], [ca.jacobian(zdot, z), ca.jacobian(zdot, u),
                                      ca.jacobian(meas, z), ca.jacobian(meas, u)])
    z0 = model.plant_state(op.x, op.u)
    A, B, Cm, Dm = (np.asarray(v) for v in jac(z0, op.u))
    keep = [i for i in range(model.nz) if i not in (0, 1)]  # npos, epos act on nothing
    A, B, Cm = A[np.ix_(keep, keep)], B[keep], Cm[:, keep]
    if np.abs(Dm).max() > 1e-12:
        raise InputError("the loop analysis assumes no direct feedthrough to the sensors")
    Ad, Bd, _, _, _ = cont2discrete((A, B, np.zeros((1, A.shape[0])), np.zeros((1, 4))), dt_s)
    fcs = fcs_function()
    m = ca.SX.sym("m", len(MEAS_NAMES))
    xc = ca.SX.sym("xc", N_XC)
    y0 = np.asarray(model.plant(z0, op.u, NO_FAULT)[1]).ravel()
    pilot0 = np.array([1.0, 0.0, 0.0, 0.0, op.x[2], 0.0, op.x[5] / DEG, op.x[6], 0.0])
    uc, xn = fcs(m, pilot0, np.asarray(modes, float), xc, design.schedule_vector(),
                 reference_vector(op), dt_s)
    cj = ca.Function("fcs_jacobians", [m, xc], [ca.jacobian(xn, xc), ca.jacobian(xn, m),
                                     ca.jacobian(uc, xc), ca.jacobian(uc, m)])
    m0 = np.r_[y0[list(MEAS_Y_INDEX)], op.u[1:4]]
    Ac, Bc, Cc, Dc = (np.asarray(v) for v in cj(m0, np.zeros(N_XC)))
    # sensor delays: a shift register per delayed signal
    nm = len(MEAS_NAMES)
    d = [int(v) for v in delay_steps]
    nd = sum(d)
    nzs = A.shape[0]
    n = nzs + nd + N_XC
    Aol = np.zeros((n, n))
    Bol = np.zeros((n, 4))
    Aol[:nzs, :nzs] = Ad
    Bol[:nzs] = Bd
    Md = np.zeros((nm, n))          # delayed measurements as a function of the state
    k = nzs
    for i in range(nm):
        if d[i] == 0:
            Md[i, :nzs] = Cm[i]
            continue
        Aol[k, :nzs] = Cm[i]
        for j in range(1, d[i]):
            Aol[k + j, k + j - 1] = 1.0
        Md[i, k + d[i] - 1] = 1.0
        k += d[i]
    ic = nzs + nd
    Aol[ic:, :] += Bc @ Md
    Aol[ic:, ic:] += Ac
    Col = Dc @ Md
    Col[:, ic:] += Cc
    return Aol, Bol, Col, nzs


def _frd(A, b, c, dt_s, n=500):
    """Frequency response of a discrete SISO loop (state space) as a control.FRD."""
    w = np.geomspace(1e-3, np.pi / dt_s * 0.999, n)
    zs = np.exp(1j * w * dt_s)
    eye = np.eye(A.shape[0])
    resp = np.array([c @ np.linalg.solve(zk * eye - A, b) for zk in zs])
    return ct.frd(resp, w)


def loop_analysis(op, design: Optional[FCSDesign] = None, *, dt_s: float = 0.01,
                  delay_steps: Optional[Sequence[int]] = None,
                  configs: Optional[Dict[str, Sequence[float]]] = None
                  ) -> Tuple[pd.DataFrame, pd.DataFrame]:
    """Margins at each actuator and closed-loop modes of the FCS at an operating point.

    The plant (with actuators) is discretised with a zero-order hold at ``dt_s``; the
    control law is the linearisation of :func:`fcs_function` itself; each measured signal
    is delayed by ``delay_steps`` samples (the sensors' delays). Each loop is broken at
    one actuator command with the others closed, and
    :func:`control.stability_margins` gives its gain margin (dB), phase margin (deg) and
    crossover frequencies (rad/s).

    Returns
    -------
    margins : DataFrame
        One row per configuration and channel.
    modes : DataFrame
        Closed-loop eigenvalues (as continuous-time equivalents ``log(z)/dt``) with
        natural frequency, damping and the state with the largest share of the mode.
    """
    design = design if design is not None else get_design(op.model)
    configs = configs if configs is not None else ANALYSIS_CONFIGS
    delay_steps = list(delay_steps) if delay_steps is not None else [0] * len(MEAS_NAMES)
    if len(delay_steps) != len(MEAS_NAMES):
        raise InputError(f"delay_steps needs {len(MEAS_NAMES)} entries")
    names = (list(getattr(op.model, "plant_state_names", ())) or (
        list(op.model.layout.state_names) + [f"{op.model.channels[i].name}_pos"
                                             for i in op.model.lagged]))[2:]
    rows, mrows = [], []
    for cname, modes in configs.items():
        Aol, Bol, Col, nzs = _discrete_loop(op, design, modes, dt_s, delay_steps)
        for i, ch in enumerate(_CHANNEL_LABELS):
            if not np.any(np.abs(Col[i]) > 0):
                continue
            S = np.eye(4)
            S[i, i] = 0.0
            L = _frd(Aol + Bol @ S @ Col, Bol[:, i], -Col[i], dt_s)
            gm, pm, _, wpc, wgc, _ = ct.stability_margins(L)
            rows.append({"vt_fps": float(op.x[6]), "alt_ft": float(op.x[2]),
                         "qbar_psf": float(op.y[16]), "config": cname, "channel": ch,
                         "gain_margin_db": 20 * np.log10(gm) if gm > 0 else -np.inf,
                         "phase_margin_deg": float(pm), "phase_crossover_rad_s": float(wpc),
                         "gain_crossover_rad_s": float(wgc)})
        Acl = Aol + Bol @ Col
        lam, vec = np.linalg.eig(Acl)
        for j, zj in enumerate(lam):
            if zj.imag < -1e-12 or abs(zj) < 1e-12:
                continue  # one root per pair; pure delays
            s = np.log(zj) / dt_s
            share = np.abs(vec[:nzs, j])
            dom = names[int(np.argmax(share))] if share.size else ""
            wn = abs(s)
            mrows.append({"vt_fps": float(op.x[6]), "alt_ft": float(op.x[2]),
                          "config": cname, "real": s.real, "imag": s.imag, "wn_rad_s": wn,
                          "zeta": -s.real / wn if wn > 0 else np.nan,
                          "stable": bool(abs(zj) < 1.0 + 1e-9), "dominant_state": dom})
    return pd.DataFrame(rows), pd.DataFrame(mrows).sort_values(["config", "wn_rad_s"])


def design_report(design: Optional[FCSDesign] = None, *, dt_s: float = 0.01,
                  delay_steps: Optional[Sequence[int]] = None
                  ) -> Tuple[pd.DataFrame, pd.DataFrame]:
    """:func:`loop_analysis` at every design point, concatenated."""
    from toolbox.flight.trim import trim

    design = design if design is not None else get_design()
    ms, md = [], []
    for p in design.points:
        op = trim(p.vt_fps, p.alt_ft, model=design.model)
        a, b = loop_analysis(op, design, dt_s=dt_s, delay_steps=delay_steps)
        ms.append(a)
        md.append(b)
    return pd.concat(ms, ignore_index=True), pd.concat(md, ignore_index=True)
