"""Scoring: a design's verdicts against what happened, and the scoreboard's figures.

Per run (:func:`score_verdict`): alarm episodes starting before the onset (or anywhere
in a fault-free run) are false alarms; the first alarm at or after the onset is the
detection (delay from the onset); the isolation is right when the verdict's label is
the fault's (surface and kind, or sensor and kind), ``surface_correct`` when only the
place is right (the surface, or the sensor). Estimates are scored where the isolation is
right: a jam's or float's position (deg, against the surface's true final position), a
loss of effectiveness (against the true remaining effectiveness) and a sensor bias
(display units).

Per design (:func:`summarise`): ``false_alarms_per_hour`` over the fault-free time (the
fault-free runs and the time before onset of the faulted ones) with its one-sided
Poisson 95% upper bound (exact; 0 alarms in 30 h give 2.996 / 30 = 0.0999 per hour, 1
alarm needs 47.4 h to stay under 0.1); ``detection_rate``, ``median_delay_s``, ``p95_delay_s`` over the faulted
runs; ``isolation_accuracy`` (and its one-sided Clopper-Pearson 95% lower bound) over the detected
faulted runs whose surface the structural/analytic analysis calls isolable with the
design's sensors; ``estimate_error_median`` is the median jam/float position error in
deg (``loe_error_median`` the effectiveness error). These are over the actuator faults;
the same figures over the sensor faults carry the prefix ``sensor_``
(``sensor_detection_rate``, ``sensor_isolation_accuracy`` over the detected sensor
faults of signals the analysis calls isolable with the design's sensors, ...). Given the
signals a design reads (``sensors_read``), the sensor figures are over the faults of
those signals: a failed unit that a design never reads neither reaches it nor can be
seen by it. ``sensor_faulted_runs_unread`` counts the others and
``sensor_detection_rate_all_signals`` is the detection rate over every sensor fault,
both reported beside.
:func:`confusion` counts true labels against isolated ones, :func:`look_alikes` the
runs where a sensor fault was named an actuator fault or the reverse (a q-gyro bias and
an elevator offset move the pitch axis alike).
"""
from __future__ import annotations

from typing import Dict, Iterable, Optional

import numpy as np

from toolbox.fdi.thesis.summaries import clopper_pearson, poisson_interval
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")

#: two-sided level whose ends are the one-sided 95% bounds
_ONE_SIDED_95 = 0.90

__all__ = ["score_verdict", "summarise", "summarise_by", "detection_by_size", "targets",
           "TARGETS", "TARGET_KINDS", "SIZE_UNITS", "confusion", "look_alikes", "place"]

#: the targets on the default benchmark
TARGETS = {"false_alarms_per_hour_upper95": 0.1, "min_flight_hours": 30.0,
           "detection_rate": 0.99, "median_delay_s": 0.3, "p95_delay_s": 1.0,
           "isolation_accuracy": 0.98, "jam_position_error_deg": 0.5,
           "loe_error": 0.05, "elapsed_s": 600.0, "min_size_deg": 2.0,
           "sensor_detection_rate": 0.95, "sensor_isolation_accuracy": 0.90}
#: the kinds the detection targets speak of (at least 2 deg from the command)
TARGET_KINDS = ("jam", "runaway", "float")
SIZE_UNITS = {"jam": "deg", "runaway": "deg", "float": "deg", "loe": "1 - effectiveness",
              "oscillatory": "deg", "sensor:bias": "display units",
              "sensor:drift": "display units per s", "sensor:stuck": "display units moved",
              "sensor:noise": "noise sd factor", "sensor:scale": "|gain - 1|"}


def place(label: Optional[str]) -> Optional[str]:
    """Where a label puts the fault: the surface(s) (``elevator``) or the sensor
    (``sensor:q``)."""
    return None if label is None else label.rsplit(":", 1)[0]


def score_verdict(onset_s: float, label: Optional[str], verdict, true_value: float = np.nan,
                  kind: Optional[str] = None) -> Dict[str, object]:
    """One run's score (see the module docstring); ``onset_s`` NaN for a fault-free run."""
    starts = np.asarray(verdict.alarm_starts_s, float)
    faulty = label is not None and np.isfinite(onset_s)
    if faulty:
        before = starts < onset_s - 1e-9
        after = starts[~before]
        fa = int(before.sum())
        detected = bool(after.size)
        delay = float(after.min() - onset_s) if detected else np.nan
    else:
        fa, detected, delay = int(starts.size), False, np.nan
    iso = verdict.isolated
    correct = bool(faulty and detected and iso == label)
    surf_ok = bool(faulty and detected and iso is not None and place(iso) == place(label))
    est = np.nan if verdict.estimate is None else float(verdict.estimate)
    err = np.nan
    if correct and np.isfinite(est) and np.isfinite(true_value) and kind in (
            "jam", "float", "loe", "sensor_bias"):
        err = abs(est - float(true_value))
    return {"false_alarms": fa, "detected": detected, "delay_s": delay,
            "isolated": iso, "isolation_correct": correct, "surface_correct": surf_ok,
            "estimate": est, "estimate_error": err}


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _sensor_rows(df: pd.DataFrame) -> pd.Series:
    if "sensor_fault" in df:
        return df["sensor_fault"].fillna(False).astype(bool)
    return pd.Series(False, index=df.index)


def _fault_figures(f: pd.DataFrame, iso_set) -> Dict[str, object]:
    """Detection, delay, isolation and estimate figures of faulted runs ``f``; isolation
    over the detected runs whose place (surface or signal) is in ``iso_set``."""
    if not len(f):
        return {k: None for k in ("detection_rate", "median_delay_s", "p95_delay_s",
                                  "isolation_accuracy", "isolation_accuracy_lower95",
                                  "estimate_error_median")}
    k = int(f["detected"].sum())
    d = f["delay_s"].dropna()
    out = {"faulted_runs": int(len(f)), "detection_rate": k / len(f),
           "detection_rate_lower95": clopper_pearson(k, len(f), _ONE_SIDED_95)[0],
           "median_delay_s": _num(d.median()) if len(d) else None,
           "p95_delay_s": _num(d.quantile(0.95)) if len(d) else None}
    iso_set = set(f["surface"]) if iso_set is None else set(iso_set)
    g = f[f["detected"] & f["surface"].isin(iso_set)]
    n, c = int(len(g)), int(g["isolation_correct"].sum()) if len(g) else 0
    out.update({"isolation_runs": n,
                "isolation_accuracy": c / n if n else None,
                "isolation_accuracy_lower95": (clopper_pearson(c, n, _ONE_SIDED_95)[0]
                                               if n else None),
                "surface_accuracy": float(g["surface_correct"].mean()) if n else None})
    pos = f[f["kind"].isin(("jam", "float", "bias"))]["estimate_error"].dropna()
    loe = f[f["kind"] == "loe"]["estimate_error"].dropna()
    out.update({"estimate_error_median": _num(pos.median()) if len(pos) else None,
                "estimate_error_runs": int(len(pos)),
                "loe_error_median": _num(loe.median()) if len(loe) else None})
    return out


def summarise(df: pd.DataFrame, isolable: Optional[Iterable[str]] = None,
              sensor_isolable: Optional[Iterable[str]] = None,
              sensors_read: Optional[Iterable[str]] = None) -> Dict[str, object]:
    """The scoreboard row of one design's scored runs (columns of :func:`score_verdict`
    plus ``faulty``, ``sensor_fault``, ``kind``, ``surface``, ``fault_free_s``): the false
    alarms over all runs, the actuator faults' figures, and the sensor faults' with the
    prefix ``sensor_`` (over the faults of ``sensors_read`` when given: see the module
    docstring)."""
    hours = float(df["fault_free_s"].sum()) / 3600.0
    fa = int(df["false_alarms"].sum())
    hi = poisson_interval(fa, hours, _ONE_SIDED_95)[1] if hours > 0 else np.nan
    sens = _sensor_rows(df)
    f = df[df["faulty"] & ~sens]
    out = {"flight_hours": hours, "false_alarms": fa,
           "false_alarms_per_hour": fa / hours if hours > 0 else None,
           "false_alarms_per_hour_upper95": _num(hi), "faulted_runs": int(len(f))}
    out.update(_fault_figures(f, isolable))
    fs = df[df["faulty"] & sens]
    if len(fs):
        out["sensor_detection_rate_all_signals"] = float(fs["detected"].mean())
    if sensors_read is not None:
        read = fs["surface"].isin(set(sensors_read))
        out["sensor_faulted_runs_unread"] = int((~read).sum())
        fs = fs[read]
    out["sensor_faulted_runs"] = int(len(fs))
    for k, v in _fault_figures(fs, sensor_isolable if sensor_isolable is not None else ()).items():
        if k not in ("faulted_runs", "loe_error_median"):
            out["sensor_" + k] = v
    return out


def summarise_by(df: pd.DataFrame, column: str = "kind",
                 isolable: Optional[Iterable[str]] = None,
                 sensor_isolable: Optional[Iterable[str]] = None,
                 sensors: Optional[bool] = False) -> Dict[str, Dict[str, object]]:
    """The faulted runs' figures (:func:`summarise`'s, false alarms left to the
    whole-campaign row) per value of ``column``: actuator faults (``sensors=False``,
    keys the column's values), sensor faults (``True``; kinds keyed ``sensor:<kind>``,
    column ``surface`` keyed by the signal) or both (``None``)."""
    sens = _sensor_rows(df)
    out = {}
    for is_s in ((False, True) if sensors is None else (bool(sensors),)):
        f = df[df["faulty"] & (sens if is_s else ~sens)]
        for key, g in f.groupby(column, sort=True):
            name = f"sensor:{key}" if is_s and column == "kind" else str(key)
            out[name] = _fault_figures(g, sensor_isolable if is_s else isolable)
    return out


def _label_kind(df: pd.DataFrame) -> pd.Series:
    """The kind key of each run: ``jam`` ... for actuator faults, ``sensor:<kind>``."""
    return np.where(_sensor_rows(df), "sensor:" + df["kind"].astype(str), df["kind"].astype(str))


def confusion(df: pd.DataFrame) -> pd.DataFrame:
    """Detected faulted runs: true label (rows) against the isolated label (columns,
    ``none`` when the design named none)."""
    f = df[df["faulty"] & df["detected"]]
    if not len(f):
        return pd.DataFrame()
    iso = f["isolated"].where(f["isolated"].notna(), "none")
    return pd.crosstab(f["label"], iso, rownames=["true"], colnames=["isolated"])


def look_alikes(df: pd.DataFrame) -> list:
    """The detected runs whose sensor fault was named an actuator fault, or the reverse:
    ``[{"true", "isolated", "runs"}]``, most frequent first."""
    f = df[df["faulty"] & df["detected"] & df["isolated"].notna()]
    if not len(f):
        return []
    true_s = f["label"].str.startswith("sensor:")
    iso_s = f["isolated"].astype(str).str.startswith("sensor:")
    g = f[true_s != iso_s]
    rows = [{"true": str(a), "isolated": str(b), "runs": int(n)}
            for (a, b), n in g.groupby(["label", "isolated"]).size().items()]
    return sorted(rows, key=lambda r: (-r["runs"], r["true"], r["isolated"]))


def detection_by_size(df: pd.DataFrame, bins: int = 5) -> pd.DataFrame:
    """Detection probability against fault size, per kind: equal-count bins of the size
    (at most ``bins``), with the two-sided Clopper-Pearson 95% interval. One row per kind
    and bin."""
    rows = []
    f = df[df["faulty"] & np.isfinite(df["size"])]
    f = f.assign(kind=_label_kind(f)) if len(f) else f
    for kind, g in f.groupby("kind", sort=True):
        q = np.unique(np.quantile(g["size"], np.linspace(0, 1, bins + 1)))
        if q.size < 2:
            q = np.array([g["size"].min(), g["size"].max() + 1e-9])
        idx = np.clip(np.searchsorted(q, g["size"], side="right") - 1, 0, q.size - 2)
        for b in range(q.size - 1):
            h = g[idx == b]
            if not len(h):
                continue
            k = int(h["detected"].sum())
            lo, hi = clopper_pearson(k, len(h))
            rows.append({"kind": kind, "unit": SIZE_UNITS.get(kind, ""), "size_low": float(q[b]),
                         "size_high": float(q[b + 1]), "size_median": float(h["size"].median()),
                         "runs": int(len(h)), "detected": k, "detection_probability": k / len(h),
                         "lower95": lo, "upper95": hi})
    return pd.DataFrame(rows)


def targets(df: pd.DataFrame, isolable: Optional[Iterable[str]] = None,
            elapsed_s: Optional[float] = None,
            sensor_isolable: Optional[Iterable[str]] = None,
            sensors_read: Optional[Iterable[str]] = None) -> Dict[str, object]:
    """Which of the targets one design meets on these runs: ``{name: {"value",
    "target", "met"}}``. The detection targets use jams, runaways and floats of at least
    2 deg (size) only; the isolation target the runs :func:`summarise` uses; the sensor
    targets every sensor-faulted run of the campaign (whose sizes start at twice the
    minimum detectable, :mod:`toolbox.fdi.benchmark.campaign`) on the signals in
    ``sensors_read`` (all when None)."""
    T = TARGETS
    s = summarise(df, isolable, sensor_isolable, sensors_read)
    act = df[df["faulty"] & ~_sensor_rows(df)]
    sub = act[act["kind"].isin(TARGET_KINDS) & (act["size"] >= T["min_size_deg"])]
    d = sub["delay_s"].dropna()
    rate = float(sub["detected"].mean()) if len(sub) else None
    med = _num(d.median()) if len(d) else None
    p95 = _num(d.quantile(0.95)) if len(d) else None

    def row(value, target, le=True):
        met = None if value is None else bool(value <= target if le else value >= target)
        return {"value": value, "target": target, "met": met}

    out = {"false_alarms_per_hour_upper95": row(s["false_alarms_per_hour_upper95"],
                                                T["false_alarms_per_hour_upper95"]),
           "flight_hours": row(s["flight_hours"], T["min_flight_hours"], le=False),
           "detection_rate_2deg": row(rate, T["detection_rate"], le=False),
           "median_delay_s_2deg": row(med, T["median_delay_s"]),
           "p95_delay_s_2deg": row(p95, T["p95_delay_s"]),
           "isolation_accuracy": row(s.get("isolation_accuracy"), T["isolation_accuracy"], le=False),
           "jam_position_error_deg": row(_jam_err(df), T["jam_position_error_deg"]),
           "loe_error": row(s.get("loe_error_median"), T["loe_error"]),
           "sensor_detection_rate": row(s.get("sensor_detection_rate"),
                                        T["sensor_detection_rate"], le=False),
           "sensor_isolation_accuracy": row(s.get("sensor_isolation_accuracy"),
                                            T["sensor_isolation_accuracy"], le=False)}
    if elapsed_s is not None:
        out["elapsed_s"] = row(float(elapsed_s), T["elapsed_s"])
    out["target_runs_2deg"] = int(len(sub))
    out["all_met"] = all(v["met"] is True for v in out.values() if isinstance(v, dict))
    return out


def _jam_err(df):
    e = df[df["faulty"] & ~_sensor_rows(df) & (df["kind"] == "jam")]["estimate_error"].dropna()
    return _num(e.median()) if len(e) else None
