"""Summaries of fault-detection campaigns (the tidy frames of :func:`toolbox.fdi.thesis.campaign.run_campaign`):
detection rates and delays, isolation accuracy and confusion matrices, false alarms per
flight hour, with exact binomial (Clopper-Pearson) and Poisson intervals; signatures and
isolation from a campaign's characteristics; the JSON summary the command line prints.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.fdi.thesis.campaign import NO_FAULT
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")
stats = lazy_module("scipy.stats")

__all__ = ["clopper_pearson", "poisson_interval", "detection_summary", "isolation_summary", "confusion_matrix", "false_alarm_summary", "signatures_from_campaign", "isolate_campaign", "summary_json"]


# --------------------------------------------------------------------------- intervals
def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> Tuple[float, float]:
    """Exact binomial confidence interval for a proportion ``k / n``."""
    if n <= 0:
        return (float("nan"), float("nan"))
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.isf(a / 2, k + 1, n - k))
    return lo, hi


def poisson_interval(k: int, exposure: float, confidence: float = 0.95) -> Tuple[float, float]:
    """Exact (Garwood) confidence interval for a Poisson rate ``k / exposure``."""
    if exposure <= 0:
        return (float("nan"), float("nan"))
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(stats.chi2.ppf(a / 2, 2 * k)) / 2
    hi = float(stats.chi2.isf(a / 2, 2 * k + 2)) / 2
    return lo / exposure, hi / exposure


# --------------------------------------------------------------------------- summaries
def _faulty(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["fault_code"] != NO_FAULT]


def detection_summary(df: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Per fault code and type: runs, detection rate (exact CI), median / max delay, early alarms.

    A run counts as detected if it alarms at or after the onset (``detected``); delays
    are over detected runs.
    """
    f = _faulty(df)
    if f.empty:
        raise InputError("no faulty runs in the campaign")
    rows = []
    for (code, ftype), g in f.groupby(["fault_code", "fault_type"], sort=True):
        n, k = len(g), int(g["detected"].sum())
        d = g.loc[g["detected"].astype(bool), "delay_s"]
        lo, hi = clopper_pearson(k, n, confidence)
        rows.append({"fault_code": code, "fault_type": ftype, "runs": n, "detected": k,
                     "detection_rate": k / n, "rate_lo": lo, "rate_hi": hi,
                     "median_delay_s": float(d.median()) if len(d) else float("nan"),
                     "max_delay_s": float(d.max()) if len(d) else float("nan"),
                     "early_alarm_rate": float(g["early_alarm"].mean()) if "early_alarm" in g else float("nan")})
    return pd.DataFrame(rows)


def isolation_summary(df: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Per fault code and type: isolation accuracy over all runs and over detected runs."""
    f = _faulty(df)
    if "isolated_as" not in f or f.empty:
        raise InputError("no isolated faulty runs in the campaign")
    rows = []
    for (code, ftype), g in f.groupby(["fault_code", "fault_type"], sort=True):
        ok = g["isolated_as"] == code
        det = g["detected"].astype(bool)
        n, k = len(g), int(ok.sum())
        lo, hi = clopper_pearson(k, n, confidence)
        nd = int(det.sum())
        rows.append({"fault_code": code, "fault_type": ftype, "runs": n, "correct": k,
                     "isolation_accuracy": k / n, "accuracy_lo": lo, "accuracy_hi": hi,
                     "accuracy_given_detection": (int((ok & det).sum()) / nd) if nd else float("nan")})
    return pd.DataFrame(rows)


def confusion_matrix(df: pd.DataFrame, fault_type: Optional[str] = None) -> pd.DataFrame:
    """Counts of true code (rows) against isolated code (columns), faulty runs only."""
    f = _faulty(df)
    if fault_type is not None:
        f = f[f["fault_type"] == fault_type]
    if f.empty:
        raise InputError(f"no faulty runs{'' if fault_type is None else ' of type ' + fault_type}")
    return pd.crosstab(f["fault_code"], f["isolated_as"], rownames=["true"], colnames=["isolated"])


def false_alarm_summary(df: pd.DataFrame, confidence: float = 0.95,
                        include_pre_onset: bool = False) -> Dict[str, float]:
    """False alarms of the fault-free runs (optionally also before onsets of faulty runs).

    Returns
    -------
    dict
        ``runs``, ``flight_hours`` (fault-free time under test), ``alarm_episodes``,
        ``false_alarms_per_hour`` with its exact Poisson interval (``fa_per_hour_lo``,
        ``fa_per_hour_hi``); ``runs_with_alarm`` and its fraction; the per-test check on
        non-overlapping windows: ``disjoint_windows``, ``disjoint_exceed``,
        ``disjoint_exceed_fraction`` with its Clopper-Pearson interval beside ``pf``
        (independent tests when the residual is white, so the interval should hold
        ``pf``); ``exceed_fraction``, the fraction of all tests (every sample) above
        the threshold (its expectation is ``pf`` for a white residual, but the tests
        overlap, so no binomial interval is given); ``nominal_per_hour_disjoint =
        pf * 3600 / window_s``, the alarm rate ``pf`` implies for tests once per window
        length, and ``nominal_exceed_per_hour = pf * 3600 / dt_s``, the expected number
        of exceeding samples per hour (an upper bound of the episode rate when testing
        every sample; episodes fall between the two nominal figures).
    """
    g = df[df["fault_code"] == NO_FAULT] if not include_pre_onset else df
    if g.empty:
        raise InputError("no fault-free runs in the campaign")
    hours = float(g["fault_free_time_s"].sum()) / 3600.0
    k = int(g["alarm_episodes"].sum())
    lo, hi = poisson_interval(k, hours, confidence)
    nd, kd = int(g["n_disjoint"].sum()), int(g["n_disjoint_exceed"].sum())
    dlo, dhi = clopper_pearson(kd, nd, confidence)
    pf = float(g["pf"].iloc[0])
    window_s = float(g["window_s"].iloc[0])
    nruns = len(g)
    dt_s = float(g["dt_s"].iloc[0]) if "dt_s" in g else float("nan")
    nt = int(g["n_tests"].sum()) if "n_tests" in g else 0
    ne = int(g["n_exceed"].sum()) if "n_exceed" in g else 0
    with_alarm = int((g["alarm_episodes"] > 0).sum())
    return {"runs": nruns, "flight_hours": hours, "alarm_episodes": k,
            "false_alarms_per_hour": k / hours if hours > 0 else float("nan"),
            "fa_per_hour_lo": lo, "fa_per_hour_hi": hi,
            "runs_with_alarm": with_alarm, "runs_with_alarm_fraction": with_alarm / nruns,
            "disjoint_windows": nd, "disjoint_exceed": kd,
            "disjoint_exceed_fraction": kd / nd if nd else float("nan"),
            "disjoint_lo": dlo, "disjoint_hi": dhi, "pf": pf,
            "exceed_fraction": ne / nt if nt else float("nan"),
            "nominal_per_hour_disjoint": pf * 3600.0 / window_s if window_s > 0 else float("nan"),
            "nominal_exceed_per_hour": pf * 3600.0 / dt_s if dt_s > 0 else float("nan")}


def signatures_from_campaign(df: pd.DataFrame, rule: str = "majority",
                             fault_type: Optional[str] = None) -> Dict[str, np.ndarray]:
    """Majority (or "any") signature per fault code from the ``r_all`` column."""
    from toolbox.fdi.isolation.signatures import signatures_from_runs

    f = _faulty(df)
    if fault_type is not None:
        f = f[f["fault_type"] == fault_type]
    if f.empty or "r_all" not in f or (f["r_all"] == "").any():
        raise InputError("faulty runs with residual characteristics (r_all) are needed")
    per = {code: np.array([[int(c) for c in s] for s in g["r_all"]])
           for code, g in f.groupby("fault_code", sort=True)}
    return signatures_from_runs(per, rule)


def isolate_campaign(df: pd.DataFrame, isolator, min_margin: Optional[float] = None) -> pd.DataFrame:
    """A copy of ``df`` with ``isolated_as``, ``isolation_margin`` and ``f*_hat`` from ``isolator``."""
    if "r_all" not in df or (df["r_all"] == "").any():
        raise InputError("every run needs residual characteristics (r_all) to be isolated")
    R = np.array([[int(c) for c in s] for s in df["r_all"]])
    res = isolator.isolate(R, full=True, min_margin=min_margin)
    out = df.copy()
    out["isolated_as"] = list(np.atleast_1d(res.code))
    out["isolation_margin"] = np.atleast_1d(res.margin)
    for i in range(res.f_hat.shape[-1]):
        out[f"f{i + 1}_hat"] = np.atleast_2d(res.f_hat)[:, i]
    return out


def summary_json(df: pd.DataFrame) -> Dict[str, Any]:
    """The ``faultcast fdi study --json`` object.

    ``{"faults": {key: {"type", "detection_rate", "median_delay_s", "max_delay_s",
    "isolation_accuracy"}}, "false_alarms_per_hour", "runs"}``, ``key`` the fault code,
    or ``"code/type"`` when a code appears with several types. NaN becomes None.
    """
    def num(x):
        if x is None or (isinstance(x, float) and not np.isfinite(x)):
            return None
        return round(float(x), 9)  # 0.09999999999999964 -> 0.1

    det = detection_summary(df)
    iso = isolation_summary(df).set_index(["fault_code", "fault_type"]) if "isolated_as" in df else None
    multi = det.groupby("fault_code")["fault_type"].nunique().max() > 1
    faults = {}
    for _, r in det.iterrows():
        key = f"{r.fault_code}/{r.fault_type}" if multi else r.fault_code
        acc = float(iso.loc[(r.fault_code, r.fault_type), "isolation_accuracy"]) if iso is not None else None
        faults[key] = {"type": r.fault_type, "detection_rate": num(r.detection_rate),
                       "median_delay_s": num(r.median_delay_s), "max_delay_s": num(r.max_delay_s),
                       "isolation_accuracy": num(acc)}
    fa = false_alarm_summary(df)["false_alarms_per_hour"] if (df["fault_code"] == NO_FAULT).any() else None
    return {"faults": faults, "false_alarms_per_hour": num(fa), "runs": int(len(df))}
