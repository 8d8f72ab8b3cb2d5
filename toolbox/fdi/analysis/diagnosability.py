"""Diagnosability analysis before simulating: which faults a sensor set can detect and
tell apart, at one flight condition, analytically and structurally.

The linear fault model is the CasADi linearisation with actuators (deviations from trim,
states ``x``, commands ``u``)::

    x' = A x + B (u + f_a),      y = C x + D (u + f_a) + f_s

* an *actuator fault* ``f_a[j]`` is an additive signal on the command of channel ``j``
  (thrust lbf, surfaces deg): it enters through column ``j`` of ``B``. A jam, runaway or
  float is, seen from the aircraft, exactly such a signal (the actuator is driven to a
  target other than the command), and a measured surface position sees it;
* a *sensor fault* ``f_s[k]`` is an additive signal on measured output ``k`` (a bias).

Outputs are in display units: angles deg, rates deg/s, ``vt`` ft/s, ``alt`` ft,
``nx, ny, nz`` g, actuator positions deg (thrust lbf).

Analytic criteria (normal rank of the fault transfer matrices ``G_f(s) = C (sI - A)^-1 B_f + D_f``)
    The normal rank is evaluated at ``n_points`` random complex frequencies (seeded), on the
    transfer matrix with rows scaled by the sensors' noise standard deviations and columns
    normalised to unit length; singular values below ``rtol`` times the largest count as
    zero, and the rank is the largest over the points (a generic point attains the normal
    rank; equivalently ``rank R(s) - n`` of the Rosenbrock matrix
    ``R(s) = [[A - sI, B_f], [C, D_f]]`` away from the eigenvalues of ``A``, since
    ``R`` has the Schur complement ``-G_f(s)``. Numerically the Rosenbrock form is badly
    scaled here: with thrust in lbf its smallest singular values for an isolable pair sit
    near 1e-11 of the largest, while the normalised transfer matrix separates rank
    deficiency (about 1e-13) from isolability (above 1e-2 on the F-16) clearly).

    * fault ``i`` is detectable  <=>  ``rank G_fi = 1`` (its column is not identically zero);
    * fault ``i`` is isolable from fault ``j``  <=>  ``rank [G_fi G_fj] > rank G_fj``
      (some effect of ``f_i`` cannot be produced by any signal ``f_j``); for two detectable
      single faults this is ``rank [G_fi G_fj] = 2 = rank G_fi + rank G_fj`` and symmetric.

    ``sigma_ratio`` in the tables is the second singular value over the first of the
    normalised pair, at the best point: the margin of the rank decision.

Structural criteria (``faultdiagnosistoolbox``)
    One equation per state (``dx_i = sum_j A_ij x_j + sum_j B_ij u_j``, entries above a
    relative tolerance), a differential constraint ``dx_i = d/dt x_i`` per state, one
    equation per sensor (``y_k = sum_j C_kj x_j + f_k``); actuator fault ``j`` appears in
    the equations where command ``j`` does. Structural detectability and isolability come
    from the Dulmage-Mendelsohn decomposition (mixed causality) and ignore the values of
    the coefficients: they can call a pair isolable that the analytic rank does not (a
    cancellation the structure cannot see, e.g. ``theta' = q`` making theta and q carry
    the same information), never the reverse on a correct model structure.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from models.f16.parameters import RAD2DEG
from toolbox.errors import InputError

__all__ = ["DEFAULT_SENSORS", "DEFAULT_SENSOR_STD", "sensor_choices", "FaultModel",
           "fault_model", "normal_rank", "detectability_table", "isolability_matrix",
           "structural_model", "structural_analysis", "sensor_placement", "actuator_faults",
           "range_sensor_std"]

#: the source's six residual outputs
DEFAULT_SENSORS = ("phi", "theta", "psi", "p", "q", "r")
_ANGLES = ("phi", "theta", "psi", "alpha", "beta")
_RATES = ("p", "q", "r")
_OUTPUTS = _ANGLES + _RATES + ("vt", "alt", "nx", "ny", "nz")
#: default white measurement-noise standard deviation per sensor, in display units
DEFAULT_SENSOR_STD: Dict[str, float] = {
    **{s: 0.01 for s in _ANGLES}, **{s: 0.01 for s in _RATES}, "vt": 0.1, "alt": 1.0,
    "nx": 1e-3, "ny": 1e-3, "nz": 1e-3, "elevator_pos": 0.01, "aileron_pos": 0.01,
    "rudder_pos": 0.01, "thrust_pos": 1.0,
}
SENSOR_FAULT_SUFFIX = "_sensor"


def range_sensor_std(suite=None, sensors: Optional[Sequence[str]] = None) -> Dict[str, float]:
    """The white-noise standard deviation per sensor (analysis names, display units) of
    a range sensor suite's specification (default: the range's default sensors)."""
    from toolbox.flight.sensors import SensorSuite

    suite = suite if suite is not None else SensorSuite()
    names = sensors if sensors is not None else [k for k in DEFAULT_SENSOR_STD if k != "thrust_pos"]
    out = {}
    for s in names:
        sig = s[:-len("_pos")] if s.endswith("_pos") else s
        try:
            out[s] = float(max(suite.spec(sig).noise_sd, 1e-9))
        except KeyError:
            continue
    return out


def _unit(name: str) -> str:
    if name in _ANGLES:
        return "deg"
    if name in _RATES:
        return "deg/s"
    return {"vt": "ft/s", "alt": "ft", "nx": "g", "ny": "g", "nz": "g",
            "thrust_pos": "lbf"}.get(name, "deg")


def sensor_choices(sys) -> Tuple[str, ...]:
    """Sensors this linearisation offers: the outputs and the actuator positions."""
    pos = tuple(s for s in sys.state_labels if s.endswith("_pos"))
    return _OUTPUTS + pos


def actuator_faults(sys) -> Tuple[str, ...]:
    """Actuator fault names: the command channels (``thrust``, ``elevator``, ...)."""
    return tuple(i[:-4] if i.endswith("_cmd") else i for i in sys.input_labels)


@dataclass(frozen=True, eq=False)
class FaultModel:
    """A linear model with fault inputs (continuous time, deviations from trim).

    ``x' = A x + Bu u + Bf f``, ``y = C x + Du u + Df f``; names and units alongside.
    """

    A: np.ndarray
    Bu: np.ndarray
    Bf: np.ndarray
    C: np.ndarray
    Du: np.ndarray
    Df: np.ndarray
    states: Tuple[str, ...]
    inputs: Tuple[str, ...]
    sensors: Tuple[str, ...]
    sensor_units: Tuple[str, ...]
    faults: Tuple[str, ...]
    fault_units: Tuple[str, ...]
    sensor_std: Tuple[float, ...]

    def fault_index(self, names: Iterable[str]) -> List[int]:
        out = []
        for n in names:
            if n not in self.faults:
                raise InputError(f"unknown fault {n!r}; this model has {', '.join(self.faults)}")
            out.append(self.faults.index(n))
        return out

    def transfer(self, s: complex, cols: Optional[Sequence[int]] = None) -> np.ndarray:
        """``G_f(s)`` for the fault columns ``cols`` (all by default)."""
        cols = list(range(len(self.faults))) if cols is None else list(cols)
        n = self.A.shape[0]
        X = np.linalg.solve(s * np.eye(n) - self.A, self.Bf[:, cols])
        return self.C @ X + self.Df[:, cols]


def fault_model(sys, sensors: Sequence[str] = DEFAULT_SENSORS,
                faults: Optional[Sequence[str]] = None,
                sensor_std: Optional[Mapping[str, float]] = None) -> FaultModel:
    """The fault model of a linearisation (``linearize(op, with_actuators=True)``).

    Parameters
    ----------
    sys : control.StateSpace
        Actuator-augmented linearisation.
    sensors : sequence of str
        Measured signals, from :func:`sensor_choices`.
    faults : sequence of str, optional
        Fault names: actuator channels (``thrust``, ``elevator``, ``aileron``, ``rudder``)
        and ``<sensor>_sensor`` for a fault of a measured signal. Default: all actuator
        faults and a fault on every sensor.
    sensor_std : mapping, optional
        Measurement-noise standard deviations overriding :data:`DEFAULT_SENSOR_STD`.
    """
    sensors = tuple(sensors)
    if not sensors:
        raise InputError("the sensor set is empty: nothing is measured")
    choices = sensor_choices(sys)
    bad = [s for s in sensors if s not in choices]
    if bad:
        raise InputError(f"unknown sensor(s) {', '.join(bad)}; choose from {', '.join(choices)}")
    if len(set(sensors)) != len(sensors):
        raise InputError("a sensor is listed twice")
    act = actuator_faults(sys)
    if faults is None:
        faults = act + tuple(s + SENSOR_FAULT_SUFFIX for s in sensors)
    faults = tuple(faults)
    if not faults:
        raise InputError("the fault set is empty")
    std_map = dict(DEFAULT_SENSOR_STD)
    if sensor_std:
        std_map.update(sensor_std)
    A = np.asarray(sys.A, float)
    B = np.asarray(sys.B, float)
    C_all = np.asarray(sys.C, float)
    D_all = np.asarray(sys.D, float)
    states = tuple(sys.state_labels)
    outs = list(sys.output_labels)
    n, m = A.shape[0], B.shape[1]
    C = np.zeros((len(sensors), n))
    D = np.zeros((len(sensors), m))
    for k, s in enumerate(sensors):
        if s.endswith("_pos"):
            C[k, states.index(s)] = 1.0
            continue
        row = outs.index(f"{s}_out") if f"{s}_out" in outs else outs.index(s)
        scale = RAD2DEG if (s in _ANGLES or s in _RATES) else 1.0
        C[k] = C_all[row] * scale
        D[k] = D_all[row] * scale
    Bf = np.zeros((n, len(faults)))
    Df = np.zeros((len(sensors), len(faults)))
    units = []
    for j, f in enumerate(faults):
        if f in act:
            i = act.index(f)
            Bf[:, j] = B[:, i]
            Df[:, j] = D[:, i]
            units.append("lbf" if f == "thrust" else ("-" if f == "throttle" else "deg"))
        elif f.endswith(SENSOR_FAULT_SUFFIX) and f[:-len(SENSOR_FAULT_SUFFIX)] in sensors:
            k = sensors.index(f[:-len(SENSOR_FAULT_SUFFIX)])
            Df[k, j] = 1.0
            units.append(_unit(sensors[k]))
        else:
            raise InputError(f"unknown fault {f!r}: choose actuator faults ({', '.join(act)}) "
                             f"or <sensor>{SENSOR_FAULT_SUFFIX} for a measured sensor")
    std = []
    for s in sensors:
        v = float(std_map.get(s, 0.01))
        if not v > 0:
            raise InputError(f"sensor noise of {s} must be positive, got {v}")
        std.append(v)
    return FaultModel(A, B, Bf, C, D, Df, states, tuple(sys.input_labels), sensors,
                      tuple(_unit(s) for s in sensors), faults, tuple(units), tuple(std))


def _points(n_points: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    w = np.exp(rng.uniform(np.log(0.05), np.log(30.0), n_points))
    sig = rng.uniform(-0.5, 0.5, n_points)
    return sig + 1j * w


def normal_rank(fm: FaultModel, cols: Sequence[int], n_points: int = 4, seed: int = 0,
                rtol: float = 1e-7) -> Tuple[int, np.ndarray]:
    """Normal rank of ``G_f`` restricted to fault columns ``cols`` (see the module docstring).

    Returns ``(rank, singular values at the point of largest rank, normalised)``.
    """
    cols = list(cols)
    if not cols:
        return 0, np.zeros(0)
    w = 1.0 / np.asarray(fm.sensor_std)
    wC = fm.C * w[:, None]
    wD = fm.Df[:, cols] * w[:, None]
    cnorm = np.linalg.norm(wC, 2)
    n = fm.A.shape[0]
    best, best_sv = -1, None
    for s in _points(n_points, seed):
        X = np.linalg.solve(s * np.eye(n) - fm.A, fm.Bf[:, cols])
        G = wC @ X + wD
        nrm = np.linalg.norm(G, axis=0)
        # a column that vanishes up to round-off (relative to the terms it is made of) is zero
        ref = cnorm * np.linalg.norm(X, axis=0) + np.linalg.norm(wD, axis=0)
        live = nrm > 1e-12 * ref
        sv = np.zeros(len(cols))
        r = 0
        if live.any():
            sv_live = np.linalg.svd(G[:, live] / nrm[live], compute_uv=False)
            sv[:sv_live.size] = sv_live
            r = int((sv_live > rtol * sv_live[0]).sum())
        if r > best:
            best, best_sv = r, sv
    return best, best_sv


def detectability_table(fm: FaultModel, **kw) -> pd.DataFrame:
    """One row per fault: ``detectable`` (analytic), ``rank`` and the unit of the fault."""
    rows = []
    for j, f in enumerate(fm.faults):
        r, _ = normal_rank(fm, [j], **kw)
        rows.append({"fault": f, "unit": fm.fault_units[j], "rank": r, "detectable": r >= 1})
    return pd.DataFrame(rows).set_index("fault")


def isolability_matrix(fm: FaultModel, **kw) -> Tuple[pd.DataFrame, pd.DataFrame]:
    """``(isolable, sigma_ratio)``: ``isolable.loc[i, j]`` is True when fault ``i`` can be
    isolated from fault ``j`` (``rank [G_i G_j] > rank G_j``; False on the diagonal);
    ``sigma_ratio`` the pair's normalised second singular value (margin of the decision)."""
    nf = len(fm.faults)
    single = [normal_rank(fm, [j], **kw)[0] for j in range(nf)]
    iso = np.zeros((nf, nf), dtype=bool)
    ratio = np.full((nf, nf), np.nan)
    for i, j in itertools.combinations(range(nf), 2):
        r, sv = normal_rank(fm, [i, j], **kw)
        ratio[i, j] = ratio[j, i] = (sv[1] / sv[0]) if sv is not None and sv.size > 1 and sv[0] > 0 else 0.0
        iso[i, j] = r > single[j]
        iso[j, i] = r > single[i]
    idx = pd.Index(fm.faults, name="fault")
    return (pd.DataFrame(iso, index=idx, columns=list(fm.faults)),
            pd.DataFrame(ratio, index=idx, columns=list(fm.faults)))


# ------------------------------------------------------------------ structural
def structural_model(fm: FaultModel, rtol: float = 1e-9):
    """A ``faultdiagnosistoolbox.DiagnosisModel`` of the linear fault model's structure."""
    try:
        import faultdiagnosistoolbox as fdt
    except ImportError as exc:  # a declared dependency; say so plainly if it is missing
        raise InputError("the structural analysis needs faultdiagnosistoolbox "
                         "(pip install faultdiagnosistoolbox)") from exc

    A, B = np.abs(fm.A), np.abs(fm.Bu)
    n = A.shape[0]
    # an entry counts when it matters at the scale of the whole matrix (drops round-off
    # such as terms in the trim's 1e-17 sideslip)
    tol_a = rtol * max(A.max(), 1.0)
    tol_b = rtol * max(B.max(), 1.0)
    tol_c = rtol * max(np.abs(fm.C).max(), 1.0)
    xs = list(fm.states)
    dxs = [f"d{s}" for s in xs]
    inputs = [f"{u}" for u in fm.inputs]
    ys = [f"y_{s}" for s in fm.sensors]
    rels = []
    fault_cols = {f: j for j, f in enumerate(fm.faults)}
    for i in range(n):
        vars_i = [dxs[i]] + [xs[j] for j in range(n) if A[i, j] > tol_a]
        vars_i += [inputs[j] for j in range(B.shape[1]) if B[i, j] > tol_b]
        vars_i += [f for f, j in fault_cols.items() if np.abs(fm.Bf[i, j]) > tol_b]
        rels.append(vars_i)
    for i in range(n):
        rels.append(fdt.DiffConstraint(dxs[i], xs[i]))
    for k in range(len(fm.sensors)):
        vars_k = [ys[k]] + [xs[j] for j in range(n) if abs(fm.C[k, j]) > tol_c]
        vars_k += [f for f, j in fault_cols.items() if abs(fm.Df[k, j]) > 0]
        rels.append(vars_k)
    model = fdt.DiagnosisModel({"type": "VarStruc", "x": xs + dxs, "f": list(fm.faults),
                                "z": inputs + ys, "rels": rels}, name="f16 linearisation")
    return model


@dataclass(frozen=True, eq=False)
class StructuralResult:
    """Structural detectability and isolability, the number of MSO sets and the distinct
    fault signatures the MSO sets achieve (one row per signature: 1 where a residual built
    from that MSO set would react to the fault; ``count`` MSO sets share it)."""

    detectable: pd.Series
    isolable: pd.DataFrame
    redundancy: int
    n_mso: Optional[int]
    signatures: Optional[pd.DataFrame] = None


def structural_analysis(fm: FaultModel, mso: bool = True, max_redundancy_for_mso: int = 10) -> StructuralResult:
    """Structural analysis with ``faultdiagnosistoolbox`` (mixed causality).

    ``isolable.loc[i, j]`` is True when fault ``i`` is structurally isolable from ``j``
    (toolbox's isolability matrix ``im`` holds 1 where *not* isolable). MSO sets are
    counted when the structural redundancy is at most ``max_redundancy_for_mso``.
    """
    model = structural_model(fm)
    df, _ = model.DetectabilityAnalysis()
    det = pd.Series([f in df for f in fm.faults], index=pd.Index(fm.faults, name="fault"),
                    name="detectable")
    im = np.asarray(model.IsolabilityAnalysis(), dtype=int)
    iso = pd.DataFrame(im == 0, index=pd.Index(fm.faults, name="fault"), columns=list(fm.faults))
    red = int(model.Redundancy())
    n_mso, sig = None, None
    if mso and red <= max_redundancy_for_mso:
        msos = model.MSO()
        n_mso = len(msos)
        fsm = pd.DataFrame(np.asarray(model.FSM(msos), dtype=int), columns=list(fm.faults))
        sig = (fsm.groupby(list(fm.faults)).size().rename("count").reset_index()
               .sort_values("count", ascending=False).reset_index(drop=True))
    return StructuralResult(det, iso, red, n_mso, sig)


# ------------------------------------------------------------------ sensor placement
def _fully_isolable(sys, sensors, faults, **kw) -> bool:
    fm = fault_model(sys, sensors, faults)
    iso, _ = isolability_matrix(fm, **kw)
    det = detectability_table(fm, **kw)["detectable"]
    off = ~np.eye(len(faults), dtype=bool)
    return bool(det.all() and iso.values[off].all())


def placement_inputs(sys, sensors: Sequence[str], candidates: Optional[Sequence[str]] = None,
                     costs: Optional[Mapping[str, float]] = None) -> Tuple[List[str], Dict[str, float]]:
    """The placement's candidate sensors and costs, checked.

    Raises
    ------
    InputError
        A candidate that is not a sensor of ``sys``; a cost for a name that is not one of
        the candidates (a misspelt or already measured sensor would be silently ignored),
        or a cost that is negative or not finite. Messages name the choices.
    """
    choices = sensor_choices(sys)
    if candidates is None:
        candidates = [c for c in choices if c not in sensors]
    bad = [c for c in candidates if c not in choices]
    if bad:
        raise InputError(f"unknown candidate sensor(s) {', '.join(bad)}; choose from {', '.join(choices)}")
    candidates = [c for c in candidates if c not in sensors]
    costs = dict(costs or {})
    unknown = [c for c in costs if c not in choices]
    if unknown:
        raise InputError(f"cost for unknown sensor(s) {', '.join(unknown)}; the sensors are "
                         f"{', '.join(choices)}")
    measured = [c for c in costs if c not in candidates]
    if measured:
        raise InputError(f"cost for {', '.join(measured)}, which the placement does not consider "
                         f"(already measured or not a candidate); the candidates are "
                         f"{', '.join(candidates) or 'none'}")
    for c, v in costs.items():
        if not (np.isfinite(v) and v >= 0):
            raise InputError(f"cost of sensor {c} must be non-negative, got {v}")
    return candidates, costs


def sensor_placement(sys, sensors: Sequence[str] = DEFAULT_SENSORS,
                     faults: Optional[Sequence[str]] = None,
                     candidates: Optional[Sequence[str]] = None,
                     costs: Optional[Mapping[str, float]] = None, max_added: int = 2,
                     **kw) -> pd.DataFrame:
    """Cheapest sensor additions that make ``faults`` detectable and pairwise isolable.

    Exhaustive over subsets of ``candidates`` (default: every sensor not yet in
    ``sensors``) of up to ``max_added`` sensors, in order of size; the new sensors are
    taken as fault-free (add ``<s>_sensor`` to ``faults`` to require otherwise). ``costs``
    maps a sensor to its cost (default 1 each).

    Returns
    -------
    DataFrame
        One row per *minimal-cost* solution: ``added`` (tuple), ``cost``, ``isolable``
        (True); empty with attribute ``attrs['already']`` True when nothing needs adding.
    """
    act = actuator_faults(sys)
    faults = tuple(act if faults is None else faults)
    candidates, costs = placement_inputs(sys, sensors, candidates, costs)
    cost = {c: float(costs.get(c, 1.0)) for c in candidates}
    rows = []
    if _fully_isolable(sys, sensors, faults, **kw):
        out = pd.DataFrame(columns=["added", "cost", "isolable"])
        out.attrs["already"] = True
        return out
    best = np.inf
    for k in range(1, int(max_added) + 1):
        for sub in itertools.combinations(candidates, k):
            c = sum(cost[s] for s in sub)
            if c > best + 1e-12:
                continue
            if _fully_isolable(sys, tuple(sensors) + sub, faults, **kw):
                rows.append({"added": sub, "cost": c, "isolable": True})
                best = min(best, c)
    out = pd.DataFrame(rows, columns=["added", "cost", "isolable"])
    if len(out):
        out = out[out["cost"] <= best + 1e-12].sort_values(["cost", "added"]).reset_index(drop=True)
    out.attrs["already"] = False
    return out


# ------------------------------------------------------------------ one call
@dataclass(frozen=True, eq=False)
class AnalysisResult:
    """Everything :func:`analyse` finds at one flight condition for one sensor set.

    Attributes
    ----------
    detectability : DataFrame
        Per fault: ``unit``, ``detectable`` (analytic), ``structurally_detectable`` and, when
        computed, ``mdf_steady`` / ``mdf_best_window`` (minimum detectable step fault).
    isolability : DataFrame
        Analytic: ``[i, j]`` True when fault ``i`` is isolable from fault ``j``.
    sigma_ratio : DataFrame
        Margin of each pair's rank decision (0: exactly not isolable).
    structural_isolability : DataFrame
        The same relation from the structure (faultdiagnosistoolbox).
    not_isolable_pairs : list of (str, str)
        Pairs the analytic criterion cannot tell apart.
    placement : DataFrame or None
        Cheapest sensor additions making the actuator faults isolable.
    signatures : DataFrame or None
        Distinct fault signatures of the MSO sets (see :class:`StructuralResult`).
    """

    condition: dict
    sensors: Tuple[str, ...]
    faults: Tuple[str, ...]
    detectability: pd.DataFrame
    isolability: pd.DataFrame
    sigma_ratio: pd.DataFrame
    structural_isolability: pd.DataFrame
    structural_redundancy: int
    n_mso: Optional[int]
    placement: Optional[pd.DataFrame]
    mdf_settings: dict
    signatures: Optional[pd.DataFrame] = None

    @property
    def not_isolable_pairs(self) -> List[Tuple[str, str]]:
        iso = self.isolability
        return [(a, b) for i, a in enumerate(self.faults) for b in self.faults[i + 1:]
                if not (iso.loc[a, b] and iso.loc[b, a])]

    @property
    def structurally_not_isolable_pairs(self) -> List[Tuple[str, str]]:
        iso = self.structural_isolability
        return [(a, b) for i, a in enumerate(self.faults) for b in self.faults[i + 1:]
                if not (iso.loc[a, b] and iso.loc[b, a])]

    def to_dict(self) -> dict:
        """A JSON-ready summary."""
        det = self.detectability.reset_index()
        out = {"condition": self.condition, "sensors": list(self.sensors),
               "faults": list(self.faults),
               "detectability": det.to_dict(orient="records"),
               "isolability": {a: {b: bool(self.isolability.loc[a, b]) for b in self.faults
                                   if b != a} for a in self.faults},
               "not_isolable_pairs": [list(p) for p in self.not_isolable_pairs],
               "structural": {"isolability": {a: {b: bool(self.structural_isolability.loc[a, b])
                                                  for b in self.faults if b != a}
                                              for a in self.faults},
                              "not_isolable_pairs": [list(p) for p in
                                                     self.structurally_not_isolable_pairs],
                              "redundancy": self.structural_redundancy, "n_mso": self.n_mso,
                              "signatures": (None if self.signatures is None else
                                             [{"faults": [f for f in self.faults if r[f]],
                                               "mso_sets": int(r["count"])}
                                              for _, r in self.signatures.iterrows()])},
               "minimum_detectable_fault_settings": self.mdf_settings}
        if self.placement is not None:
            out["placement"] = {"already_isolable": bool(self.placement.attrs.get("already", False)),
                                "solutions": [{"added": list(r.added), "cost": float(r.cost)}
                                              for r in self.placement.itertuples()]}
        return out


def analyse(op, sensors: Sequence[str] = DEFAULT_SENSORS, faults: Optional[Sequence[str]] = None, *,
            sensor_std: Optional[Mapping[str, float]] = None, false_alarms_per_hour: float = 0.1,
            window: int = 5, tests_per_s: Optional[float] = None,
            detection_probability: float = 0.99, noise=None, mdf: bool = True,
            placement: bool = True, candidates: Optional[Sequence[str]] = None,
            costs: Optional[Mapping[str, float]] = None, max_added: int = 2,
            mso: bool = True) -> AnalysisResult:
    """Detectability, isolability (analytic and structural), minimum detectable faults and
    sensor placement at the operating point ``op`` (a trim) for a sensor set.

    ``placement`` searches additions that make the *actuator* faults among ``faults``
    pairwise isolable (see :func:`sensor_placement`).
    """
    from toolbox.flight.linearize import linearize

    sys = linearize(op, with_actuators=True)
    fm = fault_model(sys, sensors, faults, sensor_std)
    if placement:                  # checked before the analysis, not after it
        placement_inputs(sys, fm.sensors, candidates, costs)
    det = detectability_table(fm)
    iso, ratio = isolability_matrix(fm)
    st = structural_analysis(fm, mso=mso)
    det["structurally_detectable"] = st.detectable
    settings = {}
    if mdf:
        from toolbox.fdi.analysis.mdf import minimum_detectable_faults

        m = minimum_detectable_faults(sys, fm, false_alarms_per_hour=false_alarms_per_hour,
                                      window=window, tests_per_s=tests_per_s,
                                      detection_probability=detection_probability, noise=noise)
        det["mdf_steady"] = m["mdf_steady"]
        det["mdf_best_window"] = m["mdf_best_window"]
        settings = dict(m.attrs)
        settings["threshold"] = float(m["threshold"].iloc[0])
        settings["dof"] = int(m["dof"].iloc[0])
    place = None
    if placement:
        act = [f for f in fm.faults if f in actuator_faults(sys)]
        if len(act) >= 1:
            place = sensor_placement(sys, fm.sensors, act, candidates, costs, max_added)
    cond = dict(op.condition.__dict__) if hasattr(op, "condition") else {}
    return AnalysisResult(cond, fm.sensors, fm.faults, det, iso, ratio, st.isolable,
                          st.redundancy, st.n_mso, place, settings, st.signatures)
