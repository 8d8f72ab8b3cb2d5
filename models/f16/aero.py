"""Lo-fi aerodynamic coefficients of the Stevens & Lewis F-16.

Interpolation: piecewise linear in every table argument, with linear extrapolation from
the end segments, exactly as the textbook's look-up routines do (so the model matches
the book's check case to round-off). CasADi's ``linear`` interpolant gives exact first
derivatives almost everywhere; they jump only at the breakpoints, which IPOPT tolerates
in practice because trim solutions do not sit on a breakpoint (and where one does the
one-sided derivatives still point the Newton step the right way). The odd-in-beta tables
(Cl, Cn) are mirrored onto beta in [-30, 30] so the look-up is linear, and smooth,
through beta = 0 (no ``abs``/``sign`` kink in the wings-level trim).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from models.f16 import tables as T


def _interp2(name: str, second_grid: np.ndarray, *data: np.ndarray) -> ca.Function:
    """One bilinear look-up over (alpha, second) returning ``len(data)`` tables at once
    (tables on the same grid share the index search and weights)."""
    # data[k][second, alpha]; CasADi: output index fastest, then alpha, then second
    stacked = np.stack([np.asarray(d, float) for d in data], axis=-1)  # (second, alpha, m)
    return ca.interpolant(name, "linear", [T.ALPHA_DEG, second_grid], stacked.ravel())


def _odd_mirror(data: np.ndarray) -> np.ndarray:
    return np.vstack([-data[:0:-1], data])


BETA_MIRRORED_DEG = np.concatenate([-T.BETA_POS_DEG[:0:-1], T.BETA_POS_DEG])
#: (alpha, el) -> (CX, Cm)
CX_CM_TABLE = _interp2("cx_cm", T.EL_DEG, T.CX, T.CM)
#: (alpha, beta) -> (Cl, Cn), mirrored onto beta in [-30, 30]
CL_CN_TABLE = _interp2("cl_cn", BETA_MIRRORED_DEG, _odd_mirror(T.CL), _odd_mirror(T.CN))
#: (alpha, beta) -> (dlda, dldr, dnda, dndr)
CONTROL_TABLE = _interp2("control_derivatives", T.BETA_DEG, T.DLDA, T.DLDR, T.DNDA, T.DNDR)
#: alpha -> (CZ, CXq, CYr, CYp, CZq, Clr, Clp, Cmq, Cnr, Cnp)
ALPHA_TABLE = ca.interpolant("cz_damp", "linear", [T.ALPHA_DEG],
                             np.vstack([T.CZ, T.DAMP]).T.ravel())

# single-table views (for inspection and tests)
_a = ca.SX.sym("alpha_deg")
_b = ca.SX.sym("second")
CX_TABLE = ca.Function("cx", [ca.vertcat(_a, _b)], [CX_CM_TABLE(ca.vertcat(_a, _b))[0]])
CM_TABLE = ca.Function("cm", [ca.vertcat(_a, _b)], [CX_CM_TABLE(ca.vertcat(_a, _b))[1]])
CL_TABLE = ca.Function("cl", [ca.vertcat(_a, _b)], [CL_CN_TABLE(ca.vertcat(_a, _b))[0]])
CN_TABLE = ca.Function("cn", [ca.vertcat(_a, _b)], [CL_CN_TABLE(ca.vertcat(_a, _b))[1]])
CZ_TABLE = ca.Function("cz", [_a], [ALPHA_TABLE(_a)[0]])
DAMP_TABLE = ca.Function("damp", [_a], [ALPHA_TABLE(_a)[1:]])
del _a, _b


def coefficients(alpha_deg, beta_deg, el_deg, ail_deg, rud_deg, lookup=None):
    """Static coefficients and damping derivatives.

    Returns ``(cx, cy, cz, cl, cm, cn, damp)`` where ``damp`` is the 9-vector
    (CXq, CYr, CYp, CZq, Clr, Clp, Cmq, Cnr, Cnp) at ``alpha_deg``.

    ``lookup(table, args)``, when given, evaluates each table look-up instead of
    ``table(args)`` (a builder can put a symbol in its place, e.g. to differentiate the
    model with each table's gradient taken once).
    """
    look = lookup if lookup is not None else (lambda table, arg: table(arg))
    dail = ail_deg / 20.0
    drud = rud_deg / 30.0
    ab = ca.vertcat(alpha_deg, beta_deg)
    cx_cm = look(CX_CM_TABLE, ca.vertcat(alpha_deg, el_deg))
    cl_cn = look(CL_CN_TABLE, ab)
    ctrl = look(CONTROL_TABLE, ab)
    a1 = look(ALPHA_TABLE, alpha_deg)
    cx = cx_cm[0]
    cy = -0.02 * beta_deg + 0.021 * dail + 0.086 * drud
    cz = a1[0] * (1.0 - (beta_deg / 57.3) ** 2) - 0.19 * (el_deg / 25.0)
    cl = cl_cn[0] + ctrl[0] * dail + ctrl[1] * drud
    cm = cx_cm[1]
    cn = cl_cn[1] + ctrl[2] * dail + ctrl[3] * drud
    return cx, cy, cz, cl, cm, cn, a1[1:]
