"""High-fidelity aerodynamics of the F-16: the NASA TP-1538 wind-tunnel tables.

The 49 tables ship in ``models/f16/hifi_data`` (see its README for provenance) and are
read from those files with numpy; nothing is typed in here. The coefficient totals follow
NASA TP-1538 (pp. 37-40) as formed by the University of Minnesota ``nlplant`` (hifi), with
the TP's damping increment ``dCZq_lef`` in the pitch-rate term of ``CZ_T`` (some copies of
nlplant use ``dCZ_lef`` there, a typo).

Interpolation is multilinear on the tables' own grids (CasADi ``linear`` interpolants).
Tables on the same grid share one look-up (one index search and one set of weights):

* alpha1 x beta x elevator(DH1): CX, CZ, CM;  alpha1 x beta x elevator(DH2): CN, CL;
* alpha1 x beta: CY, the elevator-0 slices of CX, CZ, CM, CN, CL (0 is a node of both
  elevator grids, so the slice is exact), the rudder-30 and aileron-20 tables;
* alpha2 x beta: the six flap-0 tables and the three aileron-20 flap-0 tables;
* alpha1: the nine damping derivatives, dCNbeta, dCLbeta, dCm;  alpha2: the nine damping
  increments with the flap;  elevator(DH1): eta_el.

Outside the data (stated behaviour, never an extrapolation)
-------------------------------------------------------------
Every table argument is *clamped* to its grid before the look-up, i.e. a coefficient is
held at the table edge: alpha to -20..90 deg (ALPHA1), alpha to -20..45 deg for the
leading-edge-flap tables (ALPHA2; nlplant also holds these at 45 deg), beta to -30..30 deg
(also in the linear ``dCNbeta beta`` and ``dCLbeta beta`` terms, so the whole coefficient is
held), elevator to -25..25 deg, and the flap deflection to its travel 0..25 deg. The hold
keeps the CasADi graph defined (a solver or an integrator may step outside briefly); a
state that *stays* outside is an error: :data:`DATA_LIMITS` lists the limits and
:meth:`models.f16.F16Model.envelope_violation` / ``F16Model.data_limits`` report them so a
simulator can stop with an error naming the variable and limit.

Units: alpha, beta, surfaces and flap in deg; p, q, r in rad/s; vt in ft/s; xcg in
fractions of the mean aerodynamic chord.
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Dict, Tuple

import casadi as ca
import numpy as np

from toolbox.errors import DataError

#: the folder of the shipped tables
HIFI_DATA_DIR = Path(__file__).resolve().with_name("hifi_data")

#: the breakpoint files and their lengths (REFERENCE: TP-1538 grids, deg)
GRID_SIZES = {"ALPHA1": 20, "ALPHA2": 14, "BETA1": 19, "DH1": 5, "DH2": 3}

#: coefficient name -> file stem (the grids are read from the stem, first varies fastest)
TABLE_FILES: Dict[str, str] = {
    # basic, (alpha, beta, elevator) or (alpha, beta)
    "CX": "CX0120_ALPHA1_BETA1_DH1_201", "CZ": "CZ0120_ALPHA1_BETA1_DH1_301",
    "CM": "CM0120_ALPHA1_BETA1_DH1_101", "CY": "CY0320_ALPHA1_BETA1_401",
    "CN": "CN0120_ALPHA1_BETA1_DH2_501", "CL": "CL0120_ALPHA1_BETA1_DH2_601",
    # leading-edge flap at 0 (alpha2, beta)
    "CX_lef": "CX0820_ALPHA2_BETA1_202", "CZ_lef": "CZ0820_ALPHA2_BETA1_302",
    "CM_lef": "CM0820_ALPHA2_BETA1_102", "CY_lef": "CY0820_ALPHA2_BETA1_402",
    "CN_lef": "CN0820_ALPHA2_BETA1_502", "CL_lef": "CL0820_ALPHA2_BETA1_602",
    # damping (alpha1)
    "CXq": "CX1120_ALPHA1_204", "CZq": "CZ1120_ALPHA1_304", "CMq": "CM1120_ALPHA1_104",
    "CYp": "CY1220_ALPHA1_408", "CYr": "CY1320_ALPHA1_406", "CNr": "CN1320_ALPHA1_506",
    "CNp": "CN1220_ALPHA1_508", "CLp": "CL1220_ALPHA1_608", "CLr": "CL1320_ALPHA1_606",
    # damping increments with the flap (alpha2)
    "dCXq_lef": "CX1420_ALPHA2_205", "dCYr_lef": "CY1620_ALPHA2_407",
    "dCYp_lef": "CY1520_ALPHA2_409", "dCZq_lef": "CZ1420_ALPHA2_305",
    "dCLr_lef": "CL1620_ALPHA2_607", "dCLp_lef": "CL1520_ALPHA2_609",
    "dCMq_lef": "CM1420_ALPHA2_105", "dCNr_lef": "CN1620_ALPHA2_507",
    "dCNp_lef": "CN1520_ALPHA2_509",
    # rudder at 30 deg, aileron at 20 deg (alpha1, beta); aileron with the flap (alpha2, beta)
    "CY_r30": "CY0720_ALPHA1_BETA1_405", "CN_r30": "CN0720_ALPHA1_BETA1_503",
    "CL_r30": "CL0720_ALPHA1_BETA1_603", "CY_a20": "CY0620_ALPHA1_BETA1_403",
    "CN_a20": "CN0620_ALPHA1_BETA1_504", "CL_a20": "CL0620_ALPHA1_BETA1_604",
    "CY_a20_lef": "CY0920_ALPHA2_BETA1_404", "CN_a20_lef": "CN0920_ALPHA2_BETA1_505",
    "CL_a20_lef": "CL0920_ALPHA2_BETA1_605",
    # others
    "dCNbeta": "CN9999_ALPHA1_brett", "dCLbeta": "CL9999_ALPHA1_brett",
    "dCm": "CM9999_ALPHA1_brett", "eta_el": "ETA_DH1_brett",
    # shipped with the set, not used by the totals (as in nlplant)
    "CM1020": "CM1020_ALPHA1_103",
}

#: reference geometry of the totals (TP-1538 / nlplant): span, chord, reference cg
B_FT = 30.0
CBAR_FT = 11.32
XCG_REF = 0.35
#: normalisation of the aileron and rudder increments (tables at 20 deg aileron, 30 deg
#: rudder; nlplant scales the aileron by its 21.5 deg limit)
AIL_NORM_DEG = 21.5
RUD_NORM_DEG = 30.0
#: leading-edge flap travel, deg
LEF_MAX_DEG = 25.0

#: the data's range, (variable, "lower"/"upper", bound, unit, what); the totals hold
#: every coefficient at these edges
DATA_LIMITS: Tuple[Tuple[str, str, float, str, str], ...] = (
    ("alpha", "lower", -20.0, "deg", "the ALPHA1 and ALPHA2 tables"),
    ("alpha", "upper", 90.0, "deg", "the ALPHA1 tables"),
    ("alpha", "upper", 45.0, "deg", "the leading-edge-flap (ALPHA2) tables"),
    ("beta", "lower", -30.0, "deg", "the BETA1 tables"),
    ("beta", "upper", 30.0, "deg", "the BETA1 tables"),
    ("elevator", "lower", -25.0, "deg", "the DH1 and DH2 tables"),
    ("elevator", "upper", 25.0, "deg", "the DH1 and DH2 tables"),
)


def _grids_of(stem: str) -> Tuple[str, ...]:
    return tuple(tok for tok in stem.split("_") if tok in GRID_SIZES)


def load_table(name: str) -> np.ndarray:
    """One table (or grid) from its shipped file.

    Parameters
    ----------
    name : str
        A coefficient name of :data:`TABLE_FILES` (``"CX"``, ``"dCZq_lef"``, ...) or a grid
        name of :data:`GRID_SIZES` (``"ALPHA1"``, ...).

    Returns
    -------
    ndarray
        A grid as a 1-D array; a table shaped by its grids, indexed
        ``[i_alpha, i_beta, i_elevator]`` (the file's first grid varies fastest, so the
        file is read in Fortran order).

    Raises
    ------
    DataError
        When the file is missing or does not hold the number of values its grids need.
    """
    if name in GRID_SIZES:
        stem, shape = name, (GRID_SIZES[name],)
    elif name in TABLE_FILES:
        stem = TABLE_FILES[name]
        shape = tuple(GRID_SIZES[g] for g in _grids_of(stem))
    else:
        raise DataError(f"unknown hi-fi table {name!r}; choose one of "
                        f"{', '.join(list(GRID_SIZES) + list(TABLE_FILES))}")
    path = HIFI_DATA_DIR / f"{stem}.dat"
    if not path.is_file():
        raise DataError(f"hi-fi table file {path} is missing")
    try:
        values = np.array(path.read_text().split(), dtype=float)
    except ValueError as exc:
        raise DataError(f"hi-fi table file {path} holds a non-number: {exc}") from None
    if values.size != int(np.prod(shape)):
        raise DataError(f"hi-fi table file {path} holds {values.size} values; its grids "
                        f"{' x '.join(map(str, shape))} need {int(np.prod(shape))}")
    if not np.all(np.isfinite(values)):
        raise DataError(f"hi-fi table file {path} holds a non-finite value")
    return values.reshape(shape, order="F")


def _stacked(grids, tables) -> np.ndarray:
    """Values for a multi-output CasADi interpolant: the output index fastest, then the
    grids in order (first fastest)."""
    arr = np.stack([np.asarray(t, float) for t in tables], axis=0)  # (m, n1, n2, ...)
    return arr.ravel(order="F")


def _on_grid(table: np.ndarray, axes, grids, full) -> np.ndarray:
    """A table given on ``axes`` (a subset of grids per axis) resampled onto the ``full``
    grids: linear along each axis, held at the ends, constant along absent axes."""
    t = np.asarray(table, float).reshape([grids[a].size for a in axes])
    for k, name in enumerate(axes):
        target = [f for f in full if f[:2] == name[:2] or
                  (name.startswith("ALPHA") and f.startswith("ALPHA")) or
                  (name.startswith("DH") and f.startswith("DH"))][0]
        if name != target:
            t = np.apply_along_axis(lambda col: np.interp(grids[target], grids[name], col), k, t)
    shape = []
    for f in full:
        shape.append(grids[f].size if any(f[:2] == a[:2] for a in axes) else 1)
    t = t.reshape(shape)
    return np.broadcast_to(t, [grids[f].size for f in full]).copy()


class HifiTables:
    """The shipped tables and their shared look-ups (built once, see :func:`tables`).

    Attributes
    ----------
    grids : dict
        ``ALPHA1, ALPHA2, BETA1, DH1, DH2`` breakpoints, deg.
    raw : dict
        Every table of :data:`TABLE_FILES`, shaped ``[i_alpha, i_beta, i_elevator]``.
    """

    #: outputs of the shared look-ups, in order
    AB_DH1 = ("CX", "CZ", "CM")
    AB_DH2 = ("CN", "CL")
    A1B = ("CY", "CX0", "CZ0", "CM0", "CN0", "CL0", "CY_r30", "CN_r30", "CL_r30",
           "CY_a20", "CN_a20", "CL_a20")
    A2B = ("CX_lef", "CZ_lef", "CM_lef", "CY_lef", "CN_lef", "CL_lef", "CY_a20_lef",
           "CN_a20_lef", "CL_a20_lef")
    A1 = ("CXq", "CZq", "CMq", "CYp", "CYr", "CNr", "CNp", "CLp", "CLr", "dCNbeta",
          "dCLbeta", "dCm")
    A2 = ("dCXq_lef", "dCZq_lef", "dCMq_lef", "dCYp_lef", "dCYr_lef", "dCNr_lef",
          "dCNp_lef", "dCLp_lef", "dCLr_lef")

    def __init__(self):
        g = {k: load_table(k) for k in GRID_SIZES}
        for k, v in g.items():
            if np.any(np.diff(v) <= 0):
                raise DataError(f"hi-fi grid {k} is not strictly increasing")
        self.grids = g
        self.raw = {k: load_table(k) for k in TABLE_FILES}
        r = self.raw
        i0_dh1 = int(np.flatnonzero(g["DH1"] == 0.0)[0])
        i0_dh2 = int(np.flatnonzero(g["DH2"] == 0.0)[0])
        slices = {"CX0": r["CX"][:, :, i0_dh1], "CZ0": r["CZ"][:, :, i0_dh1],
                  "CM0": r["CM"][:, :, i0_dh1], "CN0": r["CN"][:, :, i0_dh2],
                  "CL0": r["CL"][:, :, i0_dh2]}
        src = dict(r, **slices)

        def make(name, grid_names, outputs):
            grids = [g[k] for k in grid_names]
            return ca.interpolant(name, "linear", grids,
                                  _stacked(grids, [src[o] for o in outputs]))

        self.ab_dh1 = make("hifi_ab_dh1", ("ALPHA1", "BETA1", "DH1"), self.AB_DH1)
        self.ab_dh2 = make("hifi_ab_dh2", ("ALPHA1", "BETA1", "DH2"), self.AB_DH2)
        self.a1b = make("hifi_a1b", ("ALPHA1", "BETA1"), self.A1B)
        self.a2b = make("hifi_a2b", ("ALPHA2", "BETA1"), self.A2B)
        self.a1 = make("hifi_a1", ("ALPHA1",), self.A1)
        self.a2 = make("hifi_a2", ("ALPHA2",), self.A2)
        self.eta = make("hifi_eta_el", ("DH1",), ("eta_el",))
        # the tables on two grids, (ALPHA1, BETA1, DH1) for those with an elevator
        # argument and (ALPHA1, BETA1) for the rest: the other grids' breakpoints are
        # subsets of these and the tables are multilinear between them (and held constant
        # beyond ALPHA2's 45 deg), so the resampled tables interpolate to the same values;
        # two look-ups per evaluation instead of seven
        self.el_names = self.AB_DH1 + self.AB_DH2 + ("eta_el",)
        self.ab_names = self.A1B + self.A2B + self.A1 + self.A2
        self.combined_names = self.el_names + self.ab_names
        axes = {"CX": ("ALPHA1", "BETA1", "DH1"), "CZ": ("ALPHA1", "BETA1", "DH1"),
                "CM": ("ALPHA1", "BETA1", "DH1"), "CN": ("ALPHA1", "BETA1", "DH2"),
                "CL": ("ALPHA1", "BETA1", "DH2"), "eta_el": ("DH1",)}
        axes.update({n: ("ALPHA1", "BETA1") for n in self.A1B})
        axes.update({n: ("ALPHA2", "BETA1") for n in self.A2B})
        axes.update({n: ("ALPHA1",) for n in self.A1})
        axes.update({n: ("ALPHA2",) for n in self.A2})
        full = ("ALPHA1", "BETA1", "DH1")
        self.combined_el = ca.interpolant(
            "hifi_all_el", "linear", [g[k] for k in full],
            _stacked([g[k] for k in full],
                     [_on_grid(src[n], axes[n], g, full) for n in self.el_names]))
        full2 = ("ALPHA1", "BETA1")
        self.combined_ab = ca.interpolant(
            "hifi_all_ab", "linear", [g[k] for k in full2],
            _stacked([g[k] for k in full2],
                     [_on_grid(src[n], axes[n], g, full2) for n in self.ab_names]))
        self.alpha1_range = (float(g["ALPHA1"][0]), float(g["ALPHA1"][-1]))
        self.alpha2_range = (float(g["ALPHA2"][0]), float(g["ALPHA2"][-1]))
        self.beta_range = (float(g["BETA1"][0]), float(g["BETA1"][-1]))
        el_lo = max(g["DH1"][0], g["DH2"][0])
        el_hi = min(g["DH1"][-1], g["DH2"][-1])
        self.elevator_range = (float(el_lo), float(el_hi))

    def _clamped(self, alpha_deg, beta_deg, el_deg):
        """The look-ups' arguments held at the grids' edges: alpha on ALPHA1 and on
        ALPHA2, beta, elevator."""
        def clip(v, r):
            return ca.fmin(ca.fmax(v, r[0]), r[1])

        return (clip(alpha_deg, self.alpha1_range), clip(alpha_deg, self.alpha2_range),
                clip(beta_deg, self.beta_range), clip(el_deg, self.elevator_range))

    def lookup(self, alpha_deg, beta_deg, el_deg) -> Dict[str, object]:
        """All table values at a point, arguments clamped to the grids (held at the edge).

        Returns a dict keyed by the names of the shared look-ups (``CX`` ... ``eta_el``;
        ``CX0`` etc. are the elevator-0 values), plus ``beta_held`` (the clamped beta).
        """
        a1, _, b, el = self._clamped(alpha_deg, beta_deg, el_deg)
        out: Dict[str, object] = {}
        for fun, names, arg in ((self.combined_el, self.el_names, ca.vertcat(a1, b, el)),
                                (self.combined_ab, self.ab_names, ca.vertcat(a1, b))):
            v = fun(arg)
            for k, n in enumerate(names):
                out[n] = v[k]
        out["beta_held"] = b
        return out

    def lookup_separately(self, alpha_deg, beta_deg, el_deg) -> Dict[str, object]:
        """:meth:`lookup` through the seven look-ups on the tables' own grids (the check
        that the combined table gives the same values)."""
        a1, a2, b, el = self._clamped(alpha_deg, beta_deg, el_deg)
        out: Dict[str, object] = {}
        for fun, names, arg in ((self.ab_dh1, self.AB_DH1, ca.vertcat(a1, b, el)),
                                (self.ab_dh2, self.AB_DH2, ca.vertcat(a1, b, el)),
                                (self.a1b, self.A1B, ca.vertcat(a1, b)),
                                (self.a2b, self.A2B, ca.vertcat(a2, b)),
                                (self.a1, self.A1, a1), (self.a2, self.A2, a2),
                                (self.eta, ("eta_el",), el)):
            v = fun(arg)
            for k, n in enumerate(names):
                out[n] = v[k]
        out["beta_held"] = b
        return out


@lru_cache(maxsize=1)
def tables() -> HifiTables:
    """The hi-fi tables, read from the shipped files once per process."""
    return HifiTables()


def totals(alpha_deg, beta_deg, el_deg, ail_deg, rud_deg, lef_deg, p_rad_s, q_rad_s,
           r_rad_s, vt_fps, xcg, *, b_ft: float = B_FT, cbar_ft: float = CBAR_FT,
           xcg_ref: float = XCG_REF):
    """Total body-axis force and moment coefficients of the hi-fi model (TP-1538).

    Parameters
    ----------
    alpha_deg, beta_deg : float or casadi expression
        Angle of attack and sideslip, deg.
    el_deg, ail_deg, rud_deg : float or casadi expression
        Elevator, aileron, rudder, deg.
    lef_deg : float or casadi expression
        Leading-edge flap deflection, deg (held to its travel 0..25 deg).
    p_rad_s, q_rad_s, r_rad_s : float or casadi expression
        Body rates, rad/s.
    vt_fps : float or casadi expression
        True airspeed, ft/s.
    xcg : float or casadi expression
        Centre of gravity, fraction of the mean chord.
    b_ft, cbar_ft, xcg_ref : float
        Span, mean chord and reference centre of gravity of the data.

    Returns
    -------
    tuple
        ``(CX_T, CY_T, CZ_T, CL_T, CM_T, CN_T)`` (CL is the rolling moment).
    """
    t = tables().lookup(alpha_deg, beta_deg, el_deg)
    beta = t["beta_held"]
    lef = ca.fmin(ca.fmax(lef_deg, 0.0), LEF_MAX_DEG)
    dlef = 1.0 - lef / LEF_MAX_DEG
    dail = ail_deg / AIL_NORM_DEG
    drud = rud_deg / RUD_NORM_DEG
    c2v = cbar_ft / (2.0 * vt_fps)
    b2v = b_ft / (2.0 * vt_fps)
    p, q, r = p_rad_s, q_rad_s, r_rad_s

    # increments (nlplant's forms)
    dcx_lef = t["CX_lef"] - t["CX0"]
    dcz_lef = t["CZ_lef"] - t["CZ0"]
    dcm_lef = t["CM_lef"] - t["CM0"]
    dcy_lef = t["CY_lef"] - t["CY"]
    dcn_lef = t["CN_lef"] - t["CN0"]
    dcl_lef = t["CL_lef"] - t["CL0"]
    dcy_r30 = t["CY_r30"] - t["CY"]
    dcn_r30 = t["CN_r30"] - t["CN0"]
    dcl_r30 = t["CL_r30"] - t["CL0"]
    dcy_a20 = t["CY_a20"] - t["CY"]
    dcn_a20 = t["CN_a20"] - t["CN0"]
    dcl_a20 = t["CL_a20"] - t["CL0"]
    dcy_a20_lef = t["CY_a20_lef"] - t["CY_lef"] - dcy_a20
    dcn_a20_lef = t["CN_a20_lef"] - t["CN_lef"] - dcn_a20
    dcl_a20_lef = t["CL_a20_lef"] - t["CL_lef"] - dcl_a20

    cx_t = t["CX"] + dcx_lef * dlef + c2v * (t["CXq"] + t["dCXq_lef"] * dlef) * q
    cz_t = t["CZ"] + dcz_lef * dlef + c2v * (t["CZq"] + t["dCZq_lef"] * dlef) * q
    dcm_ds = 0.0  # deep-stall increment: 0 in nlplant
    cm_t = (t["CM"] * t["eta_el"] + cz_t * (xcg_ref - xcg) + dcm_lef * dlef
            + c2v * (t["CMq"] + t["dCMq_lef"] * dlef) * q + t["dCm"] + dcm_ds)
    cy_t = (t["CY"] + dcy_lef * dlef + (dcy_a20 + dcy_a20_lef * dlef) * dail
            + dcy_r30 * drud
            + b2v * ((t["CYr"] + t["dCYr_lef"] * dlef) * r + (t["CYp"] + t["dCYp_lef"] * dlef) * p))
    cn_t = (t["CN"] + dcn_lef * dlef - cy_t * (xcg_ref - xcg) * cbar_ft / b_ft
            + (dcn_a20 + dcn_a20_lef * dlef) * dail + dcn_r30 * drud
            + b2v * ((t["CNr"] + t["dCNr_lef"] * dlef) * r + (t["CNp"] + t["dCNp_lef"] * dlef) * p)
            + t["dCNbeta"] * beta)
    cl_t = (t["CL"] + dcl_lef * dlef + (dcl_a20 + dcl_a20_lef * dlef) * dail
            + dcl_r30 * drud
            + b2v * ((t["CLr"] + t["dCLr_lef"] * dlef) * r + (t["CLp"] + t["dCLp_lef"] * dlef) * p)
            + t["dCLbeta"] * beta)
    return cx_t, cy_t, cz_t, cl_t, cm_t, cn_t


#: the names of :func:`coefficient_function`'s ports
COEFFICIENT_INPUTS = ("alpha_deg", "beta_deg", "elevator_deg", "aileron_deg", "rudder_deg",
                      "lef_deg", "p_rad_s", "q_rad_s", "r_rad_s", "vt_fps", "xcg")
COEFFICIENT_OUTPUTS = ("CX_T", "CY_T", "CZ_T", "CL_T", "CM_T", "CN_T")


@lru_cache(maxsize=1)
def coefficient_function() -> ca.Function:
    """The totals as one CasADi Function with named scalar ports
    (:data:`COEFFICIENT_INPUTS` -> :data:`COEFFICIENT_OUTPUTS`), default geometry."""
    args = [ca.SX.sym(n) for n in COEFFICIENT_INPUTS]
    return ca.Function("f16_hifi_coefficients", args, list(totals(*args)),
                       list(COEFFICIENT_INPUTS), list(COEFFICIENT_OUTPUTS))


# ---------------------------------------------------------------- leading-edge flap
#: the flap law (Minnesota F-16 model; Stevens & Lewis 2nd ed.), deg
LEF_ALPHA_GAIN = 1.38
LEF_QBAR_PS_GAIN_DEG = 9.05
LEF_BIAS_DEG = 1.45
#: lead-lag 1.38 (2 s + 7.25) / (s + 7.25) on alpha: the pole, 1/s
LEF_LEADLAG_POLE_PER_S = 7.25
#: flap actuator: time constant, rate limit
LEF_TAU_S = 0.136
LEF_RATE_LIMIT_DPS = 25.0


def lef_steady_deg(alpha_deg, qbar_psf, ps_psf):
    """The steady leading-edge-flap law, clipped to the travel 0..25 deg:
    ``1.38 alpha_deg - 9.05 qbar/ps + 1.45``."""
    cmd = LEF_ALPHA_GAIN * alpha_deg - LEF_QBAR_PS_GAIN_DEG * qbar_psf / ps_psf + LEF_BIAS_DEG
    return ca.fmin(ca.fmax(cmd, 0.0), LEF_MAX_DEG)


def lef_dynamics(alpha_deg, qbar_psf, ps_psf, lag_deg, lef_deg):
    """Derivatives of the flap states for the dynamic law.

    The lead-lag ``1.38 (2 s + 7.25)/(s + 7.25)`` is realised as ``1.38 (2 alpha - lag)``
    with the lag state ``lag_dot = 7.25 (alpha - lag)`` (deg; ``lag = alpha`` in steady
    state). The command is saturated to 0..25 deg, then the actuator ``1/(0.136 s + 1)``
    with its 25 deg/s rate limit moves the flap.

    Returns
    -------
    tuple
        ``(lag_dot_dps, lef_dot_dps)``.
    """
    cmd = (LEF_ALPHA_GAIN * (2.0 * alpha_deg - lag_deg)
           - LEF_QBAR_PS_GAIN_DEG * qbar_psf / ps_psf + LEF_BIAS_DEG)
    cmd = ca.fmin(ca.fmax(cmd, 0.0), LEF_MAX_DEG)
    lag_dot = LEF_LEADLAG_POLE_PER_S * (alpha_deg - lag_deg)
    rate = (cmd - lef_deg) / LEF_TAU_S
    lef_dot = ca.fmin(ca.fmax(rate, -LEF_RATE_LIMIT_DPS), LEF_RATE_LIMIT_DPS)
    return lag_dot, lef_dot
