"""The end-of-bubble claim asked the way it is made: the LPPLS backtest by crash type
(run-up tops against mid-drawdown falls) and alarm rule, for each qualification preset,
with the share of fits pinned to the search box (a part of :mod:`studies.lppl_backtest`)."""
from __future__ import annotations

from dataclasses import replace
from typing import Dict, List

import numpy as np
import pandas as pd

from toolbox.markets.lppl.backtest import CRASH_TYPES, fit_edge_counts
from toolbox.markets.lppl.common import filter_preset
from toolbox.markets.lppl.scale import confidence_table

#: the presets the study sets side by side: the default, the lppls package's (the same
#: fits as the default, qualified by its filter) and the filter used before (its own box)
PRESETS = ("sornette2015", "lppls", "legacy")
CRASH_SETS = ("all",) + CRASH_TYPES


def requalified(ind, preset: str):
    """The indicator ``ind`` with its fits qualified by another preset searched in the
    same box (no refit: the fits are the same, only the verdicts change)."""
    f = filter_preset(preset)
    fits = ind.fits.assign(qualified=f.qualify(ind.fits))
    table = confidence_table(fits, ind.table["price"])
    eng = replace(ind.options.engine, filters=f)
    return replace(ind, fits=fits, table=table, options=replace(ind.options, engine=eng))


def _sets(d) -> Dict[str, dict]:
    return {"all": d, **d["by_crash_type"]}


def type_rows(name: str, d: dict) -> List[dict]:
    """Rows of the LPPLS confidence and its baselines per alarm rule, crash set and horizon."""
    rows = []
    for rule, rv in d["by_alarm_rule"].items():
        for cs, cv in _sets(rv).items():
            for h, v in cv["by_horizon"].items():
                for sig, r in [("LPPLS confidence", v), *v["baselines"].items()]:
                    n_al = r["alarms"] if isinstance(r["alarms"], int) else len(r["alarms"])
                    rows.append({"index": name, "filter": d["filter"], "alarm rule": rule, "crashes": cs,
                                 "horizon (days)": int(h), "signal": sig, "crashes scored": v["crashes_scored"],
                                 "alarms": n_al, "hit rate": r["hit_rate"], "precision": r["precision"],
                                 "false alarms / year": r["false_alarms_per_year"], "AUROC": r["auroc"],
                                 "median lead (days)": r["lead_time_days_median"],
                                 "90% interval of the hit rate (random)": _iv90(r) if sig == "random" else ""})
    return rows


def _iv90(r) -> str:
    """The random alarms' 90% Monte Carlo interval of the hit rate, as text."""
    lo, hi = (r.get("interval_90") or {}).get("hit_rate", (None, None))
    return "n/a" if lo is None or hi is None else f"{lo:.2f}..{hi:.2f}"


def edge_row(name: str, d: dict, ind) -> dict:
    """How many fits sit on the search box's edge, and how many qualified ones do."""
    e = fit_edge_counts(ind.fits)
    return {"index": name, "filter": d["filter"], "search box": d["search_box"], "fits": int(len(ind.fits)),
            "share of fits on the box's edge": e["share_on_search_edge"], "qualified fits": e["qualified_fits"],
            "qualified fits on the edge": e["qualified_on_search_edge"],
            "share of qualified fits on the edge": e["share_qualified_on_search_edge"]}


def _exact_interval(k: int, n: int, level: float = 0.95):
    from scipy.stats import binomtest

    if n == 0:
        return (float("nan"), float("nan"))
    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="exact")
    return (float(ci.low), float(ci.high))


def run_up_rows(name: str, d: dict) -> List[dict]:
    """The run-up-top answer: per alarm rule and horizon the share of run-up tops warned
    of (walk-forward thresholds), its exact 95% binomial interval over the crashes scored,
    the random alarms' 90% interval at the same alarm rate, and the AUROC beside the
    trailing-return baseline's."""
    rows = []
    for rule, rv in d["by_alarm_rule"].items():
        for h, v in rv["by_crash_type"]["run_up_top"]["by_horizon"].items():
            n, k = int(v["crashes_scored"]), int(v["crashes_detected"])
            lo, hi = _exact_interval(k, n)
            rnd = v["baselines"]["random"]["interval_90"]["hit_rate"]
            rows.append({"index": name, "filter": d["filter"], "alarm rule": rule, "horizon (days)": int(h),
                         "run-up tops warned": f"{k}/{n}", "hit rate": v["hit_rate"],
                         "95% interval (exact)": "n/a" if n == 0 else f"{lo:.2f}..{hi:.2f}",
                         "random alarms, 90% interval": "n/a" if rnd[0] is None else f"{rnd[0]:.2f}..{rnd[1]:.2f}",
                         "precision": v["precision"], "AUROC": v["auroc"],
                         "AUROC, trailing return": v["baselines"]["trailing_return"]["auroc"],
                         "AUROC, realised volatility": v["baselines"]["realised_volatility"]["auroc"]})
    return rows


def run_up_statement(rows: List[dict]) -> str:
    """One sentence per index on the run-up-top answer of the default preset (walk-forward,
    the above-the-threshold rule, the longest horizon), from the table's own numbers."""
    df = pd.DataFrame(rows)
    if not len(df):
        return "No run-up top was scored."
    out = []
    for name, g in df[(df["filter"] == PRESETS[0]) & (df["alarm rule"] == "above")].groupby("index", sort=False):
        r = g.sort_values("horizon (days)").iloc[-1]
        out.append(f"{name} (horizon {r['horizon (days)']} trading days): {r['run-up tops warned']} run-up tops "
                   f"warned of, hit rate {r['hit rate']:.2f} (95% interval {r['95% interval (exact)']}; random "
                   f"alarms at the same rate {r['random alarms, 90% interval']}), precision {r['precision']:.2f}, "
                   f"AUROC {r['AUROC']:.2f} against {r['AUROC, trailing return']:.2f} for the trailing return.")
    return " ".join(out)


def pivot(rows: List[dict], index_name: str) -> pd.DataFrame:
    """The crash-type table of one index: rule, crash set, horizon and signal by filter."""
    df = pd.DataFrame(rows)
    df = df[df["index"] == index_name].drop(columns="index")
    keep = ["hit rate", "precision", "false alarms / year", "AUROC", "median lead (days)"]
    piv = df.set_index(["alarm rule", "crashes", "horizon (days)", "signal", "filter"])[keep].unstack("filter")
    piv.columns = [f"{a}, {b}" for a, b in piv.columns]
    order = {c: i for i, c in enumerate(CRASH_SETS)}
    piv = piv.sort_index(level=["alarm rule", "crashes"], key=lambda ix: ix.map(lambda v: order.get(v, v))
                         if ix.name == "crashes" else ix)
    cols = [f"{k}, {p}" for k in keep for p in PRESETS if f"{k}, {p}" in piv.columns]
    return piv[cols].astype(float).round(3).replace({np.nan: None})
