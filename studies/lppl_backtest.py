"""Does LPPL forecast? The multi-scale DS LPPLS confidence over the DJIA (1885-2023) and
S&P 500 (1950-2018) histories, scored like an early-warning system.

The indicator is computed by the batched engine on a day grid (every ``day_step``
trading days, windows ``125..750`` in steps of ``window_step``); the crash list, the
alarm rule, the thresholds (in-sample and walk-forward) and the baselines are those of
:mod:`toolbox.markets.lppl.backtest`. The S&P 500 indicator, sampled monthly, then joins
the EWS of source ch. 6 as one more indicator. Results are cached under
``out_dir/indicator_*`` (Parquet chunks), so a rerun resumes.

Run ``python -m studies.lppl_backtest --out DIR [--quick] [--cache DIR] [--index djia|sp500]
[--day-step N]``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from toolbox.markets.crashes import find_daily_crashes
from toolbox.markets.data import load_index
from toolbox.markets.lppl.backtest import (BacktestOptions, crash_warnings, lppl_indicator_spec,
                                           monthly_lppl_indicator, run_backtest)
from toolbox.markets.lppl.backtest import RUN_UP_CRITERION
from toolbox.markets.lppl.common import FILTER_SOURCES
from toolbox.markets.lppl.engine import EngineOptions
from toolbox.markets.lppl.scale import MultiScaleOptions, multiscale_indicator
from toolbox.report.document import StudyReport
from studies import lppl_claims

TITLE = "Does LPPL forecast? The multi-scale LPPLS confidence scored as a crash early warning"

#: (window_step, day_step) of the indicator runs; the full study runs the DS grid of the
#: literature (windows 125..750 in steps of 5, every trading day), and the EWS reads the
#: S&P 500 run (same day grid) instead of a run of its own
SETTINGS = {"quick": {"window_step": 125, "day_step": 250, "ews_day_step": 63},
            "full": {"window_step": 5, "day_step": 1, "ews_day_step": 1}}
#: the last month of the 2016 paper's data (the overlap of its years with ours ends there)
PAPER_END = "2014-08-31"
INDICES = {"djia": "DJIA", "sp500": "S&P 500"}

#: what the 2016 paper states (Q. Zhang, D. Sornette, M. Balcilar, R. Gupta, Z. Ozdemir,
#: I. Yetkiner, "LPPLS bubble indicators over two centuries of the S&P 500 index",
#: Physica A 458 (2016); its abstract), compared against only
PAPER = [
    ("data", "monthly S&P 500, August 1791 - August 2014"),
    ("positive and negative bubbles", "the DS LPPLS approach successfully diagnoses both"),
    ("End-of-Bubble signals", "efficient signals for all of the well-documented bubbles"),
    ("against exponential fits and the GSADF test", "more accurate, with significantly fewer false "
                                                     "negatives and false positives"),
]


def _indicator(key: str, out_dir: Path, opts: MultiScaleOptions, progress, start=None, end=None, tag=""):
    s = load_index(key)
    folder = Path(out_dir) / f"indicator_{key}{tag}_w{opts.window_step}_d{opts.day_step}"
    kw = {"resume": folder} if (folder / "config.json").is_file() else {"out": folder}
    ind = multiscale_indicator(s, start, end, opts, progress=progress, **kw)
    return s, ind


def _iv(pair) -> str:
    lo, hi = pair
    return "n/a" if lo is None or hi is None else f"{lo:.2f}..{hi:.2f}"


def _rows(name, d):
    rows = []
    for h, v in d["by_horizon"].items():
        for sig, r in [("LPPLS confidence", v), *v["baselines"].items()]:
            n_al = r["alarms"] if isinstance(r["alarms"], int) else len(r["alarms"])
            row = {"index": name, "filter": d["filter"], "evaluation": v["evaluation"], "horizon (days)": int(h),
                   "signal": sig,
                   "alarms": n_al, "hit rate": r["hit_rate"], "precision": r["precision"],
                   "false alarms / year": r["false_alarms_per_year"], "AUROC": r["auroc"],
                   "median lead (days)": r["lead_time_days_median"]}
            if sig == "random":
                iv = r["interval_90"]
                row["90% interval (hit rate; precision)"] = f"{_iv(iv['hit_rate'])}; {_iv(iv['precision'])}"
            rows.append(row)
    return rows


def run(out_dir: Path, quick: bool = False, progress=None, cache_dir=None, indices=None,
        day_step=None) -> StudyReport:
    """The study; the indicator runs are written (chunk by chunk) under ``cache_dir`` when
    given, else under ``out_dir``, and a rerun resumes them. ``indices``: some of the keys
    of :data:`INDICES` (default all; the EWS section needs ``sp500`` and is left out
    without it). ``day_step``: fit every ``day_step``-th trading day instead of the
    setting's (the EWS reads the same run)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chosen = _chosen(indices)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs_dir = Path(cache_dir) if cache_dir is not None else out_dir
    runs_dir.mkdir(parents=True, exist_ok=True)
    cfg = dict(SETTINGS["quick" if quick else "full"])
    if day_step is not None:
        if int(day_step) < 1:
            from toolbox.errors import InputError
            raise InputError(f"day_step must be a positive integer, got {day_step}")
        cfg["day_step"] = cfg["ews_day_step"] = int(day_step)
    opts = MultiScaleOptions(window_step=cfg["window_step"], day_step=cfg["day_step"])
    opts_legacy = MultiScaleOptions(window_step=cfg["window_step"], day_step=cfg["day_step"],
                                    engine=EngineOptions.preset("legacy"))
    bt = BacktestOptions()
    rep = StudyReport("lppl_backtest", TITLE)
    rep.text(
        f"**Indicator.** At each end date the LPPLS model is fitted on windows of {opts.window_min}.."
        f"{opts.window_max} trading days in steps of {opts.window_step} ({len(opts.lengths())} fits a day; the "
        "DS LPPLS grid of the literature uses steps of 5, 126 fits), every "
        f"{opts.day_step} trading days (the literature: every day), in a search box wider than the filters "
        f"({opts.engine.bounds.describe()}; a tc before t2 uses |tc - t|, as the literature). A fit qualifies "
        f"under the default filter preset `sornette2015` ({FILTER_SOURCES['sornette2015']}), when the power law "
        "carries a trend and when its optimum is not on the search box's edge; the positive-bubble confidence "
        "is the share of qualified fits with B < 0. Beside it: the `lppls` package's filter on the same fits "
        f"({FILTER_SOURCES['lppls']}), and the `legacy` filter on its own box ({FILTER_SOURCES['legacy']}); "
        "the legacy tables are the study's earlier figures. The batched engine screens a (tc, m, omega) grid for all lengths of an end date at once "
        "(shared moment sums), polishes the two best local minima of each window by a batched bounded "
        "Newton method on the same cost (exact derivatives from moment sums) and restarts each window from "
        "the optima of its neighbouring lengths; IPOPT polishes the rare windows where Newton does not "
        "converge.\n\n"
        f"**Crashes** ({bt.crash.describe()}); the lists ship as data/crashes_djia.csv and "
        "data/crashes_sp500.csv. **Alarms**: upward crossings of the threshold, at least "
        f"{bt.min_gap} trading days apart; a hit when a crash peak follows within the horizon. **Thresholds** "
        "maximise F1 of precision and hit rate, chosen on the scored period (in-sample) or, every "
        f"{bt.refit_days} trading days, on the days whose outcome was known then (walk-forward). "
        "**Baselines** under the same rule: random alarms at the LPPLS rate (median of "
        f"{bt.n_random} draws, 90% interval), price above its 250-day average (trailing return), 21-day "
        "realised volatility.")
    tables, overlap, inds, deepest = [], [], {}, {}
    claims, answers, edges, types = [], [], [], {}
    fig, axes = plt.subplots(len(chosen), 1, figsize=(11, 3.6 * len(chosen)))
    timing = []
    for ax, (key, name) in zip(np.atleast_1d(axes), chosen.items()):

        s, ind = _indicator(key, runs_dir, opts, progress, tag="_" + opts.engine.filters.name)
        _, leg = _indicator(key, runs_dir, opts_legacy, progress, tag="_legacy")
        inds[key] = (s, ind)
        variants = {"sornette2015": ind, "lppls": lppl_claims.requalified(ind, "lppls"), "legacy": leg}
        timing.append((name, len(ind.fits), ind.fits_computed, ind.seconds, ind.recorded_fits, ind.recorded_seconds,
                       ", ".join(str(r["workers"]) for r in ind.runs)))
        ind.table.to_csv(out_dir / f"indicator_{key}.csv")
        crashes = find_daily_crashes(s.loc[:ind.table.index[-1]], bt.crash)
        crashes = crashes[crashes["peak_date"] >= ind.table.index[0]]
        crashes.to_csv(out_dir / f"crashes_{key}.csv", index=False)
        ind.plot(s, ax=ax, crashes=list(crashes["peak_date"]))
        ax.set_title(f"{name}: DS LPPLS confidence ({len(ind.fits):,} fits) with the crash peaks "
                     f"({len(crashes)} crashes)")
        for preset, v in variants.items():
            for ev in ("in-sample", "walk-forward"):
                dv = run_backtest(s, indicator=v, options=bt, evaluation=ev, breakdown=ev == "walk-forward")
                tables.extend(_rows(name, dv))
            claims.extend(lppl_claims.type_rows(name, dv))  # walk-forward
            answers.extend(lppl_claims.run_up_rows(name, dv))
            edges.append(lppl_claims.edge_row(name, dv, v))
            if preset == "sornette2015":
                d = dv
                n_types = dv["crash_types"]
        warn = _warnings(s.loc[:ind.table.index[-1]].index, crashes, d)  # d: walk-forward, default preset
        warn.to_csv(out_dir / f"crash_warnings_{key}.csv")
        deepest[name] = warn.sort_values("depth", ascending=False).head(12)
        types[name] = n_types
        # the years the 2016 paper's data share with ours (up to August 2014)
        cut = _until(ind, PAPER_END)
        if cut is not None:
            d = run_backtest(s, indicator=cut, options=bt, evaluation="walk-forward", breakdown=False)
            overlap.extend(_rows(f"{name} to {PAPER_END[:7]}", d))

    fig.tight_layout()
    rep.savefig("The positive (red, up) and negative (green, down) bubble confidence over both histories, "
                "crash peaks dashed", fig, out_dir, "lppl_indicator_histories.png")
    plt.close(fig)
    tab = pd.DataFrame(tables)
    tab.to_csv(out_dir / "backtest.csv", index=False)
    for name in chosen.values():
        for preset in lppl_claims.PRESETS:
            sub = tab[(tab["index"] == name) & (tab["filter"] == preset)].drop(columns=["index", "filter"])
            piv = sub.set_index(["horizon (days)", "signal", "evaluation"]).unstack("evaluation")
            piv.columns = [f"{a}, {b}" for a, b in piv.columns]
            order = ("alarms", "hit rate", "precision", "false alarms / year", "AUROC", "median lead (days)")
            keep = [c for c in piv.columns if c.split(",")[0] in order]
            what = {"sornette2015": "the default filters (sornette2015)",
                    "lppls": "the lppls package's filter on the same fits",
                    "legacy": "the legacy filter and box (the earlier figures)"}[preset]
            rep.table(f"{name} backtest, {what}: the LPPLS confidence beside the baselines, in-sample beside "
                      "walk-forward (alarms by upward crossing, every crash)",
                      piv[sorted(keep, key=lambda c: (order.index(c.split(",")[0]), c))].round(3))
    _claim_section(rep, out_dir, claims, answers, edges, types)
    for name, w in deepest.items():
        rep.table(f"{name}: the deepest crashes of the scored period - did the walk-forward LPPLS alarm warn of "
                  "each within the horizon, and how many trading days before the peak (the earliest alarm)? "
                  f"(every crash: crash_warnings_*.csv)", w.round(3))
    rnd = tab[tab["signal"] == "random"][["index", "evaluation", "horizon (days)",
                                           "90% interval (hit rate; precision)"]]
    rep.table("Random alarms at the LPPLS rate: 90% Monte Carlo interval", rnd.set_index(["index", "evaluation",
                                                                                          "horizon (days)"]))
    rate = [(n, f, c, sec, rf, rs, rf / rs if rs > 0 and rf else float("nan"), w)
             for n, f, c, sec, rf, rs, w in timing]
    rep.table("Indicator runs: fits computed in this run (cached chunks are resumed) and over every run recorded in "
              "the results folder (runs.json: the whole history's computing time, wall clock)",
              pd.DataFrame(rate, columns=["index", "fits", "computed now", "seconds now", "fits computed (recorded runs)",
                                          "seconds (recorded runs)", "fits/s (recorded runs, all workers)",
                                          "workers per run"]).set_index("index"))
    if "sp500" in inds:
        rep.text(_ews_section(rep, out_dir, runs_dir, cfg, progress, inds["sp500"][1]))
    lppl = pd.DataFrame(overlap) if overlap else tab.iloc[:0]
    lppl = lppl[(lppl["signal"] == "LPPLS confidence") & (lppl["evaluation"] == "walk-forward")] if len(lppl) else lppl
    ours = "; ".join(f"{r['index']} h={r['horizon (days)']}: hit rate {r['hit rate']:.2f}, precision "
                     f"{r['precision']:.2f}, AUROC {r['AUROC']:.2f}" for _, r in lppl.iterrows())
    claims = pd.DataFrame(PAPER, columns=["claim", "the 2016 paper"]).set_index("claim")
    claims["what we measure (walk-forward, daily crashes)"] = [
        f"DJIA 1885-2023 and S&P 500 1950-2018 daily; the figures in this column are scored on the years shared "
        f"with the paper only (to {PAPER_END[:7]})",
        "both confidences are computed; only the positive one is scored against crashes",
        ours or "no alarm scored",
        "baselines here: random alarms, trailing return, realised volatility (no GSADF)",
    ]
    rep.table("The 2016 paper's claims beside what we measure. Note: the paper often cited as "
              "'Zhang, Zhang & Sornette' is by Q. Zhang, D. Sornette, M. Balcilar, R. Gupta, Z. Ozdemir and "
              "I. Yetkiner (Physica A 2016); its claims are qualitative, on monthly data with its own "
              "bubble list, so they are set beside our figures, not tested by them", claims)
    return rep


def _chosen(indices) -> dict:
    """The indices to run (keys of :data:`INDICES`, in its order); an unknown key is an
    InputError."""
    from toolbox.errors import InputError

    if indices is None:
        return dict(INDICES)
    keys = [str(k) for k in indices]
    bad = [k for k in keys if k not in INDICES]
    if bad or not keys:
        raise InputError(f"unknown index {', '.join(bad) or '(none given)'}; choose from {', '.join(INDICES)}")
    return {k: v for k, v in INDICES.items() if k in keys}


def _claim_section(rep, out_dir, claims, answers, edges, types) -> None:
    """The end-of-bubble claim by crash type and alarm rule, the run-up-top answer and the
    box-pinned fits (:mod:`studies.lppl_claims`)."""
    counts = "; ".join(f"{n}: {t['run_up_top']} run-up tops, {t['mid_drawdown']} mid-drawdown falls"
                       for n, t in types.items())
    rep.text("**The claim as it is made.** LPPLS diagnoses the end of a bubble: a crash that ends a run-up, not "
             "the second leg of a decline. Each crash peak is labelled (" + RUN_UP_CRITERION + "; " + counts +
             ") and the indicator is scored on each set and on both together, with the baselines on the same "
             "sets. Alarms are counted two ways: an upward crossing of the threshold (a signal already high "
             "when the horizon opens raises none), and the signal above the threshold at any time in the "
             "horizon (alarm days: the days above it, one per 20 trading days). Walk-forward thresholds, "
             "chosen for each set and rule.")
    pd.DataFrame(claims).to_csv(out_dir / "backtest_by_crash_type.csv", index=False)
    for name in INDICES.values():
        if any(r["index"] == name for r in claims):
            rep.table(f"{name}: walk-forward scores by alarm rule and crash set, for each filter preset",
                      lppl_claims.pivot(claims, name))
    ans = pd.DataFrame(answers)
    ans.to_csv(out_dir / "run_up_tops.csv", index=False)
    rep.table("Run-up tops alone (walk-forward): the share warned of with its exact 95% binomial interval over "
              "the crashes scored, random alarms at the same rate, and the AUROC beside the baselines'",
              ans.set_index(["index", "filter", "alarm rule", "horizon (days)"]).round(3))
    rep.text("**The run-up-top answer** (default filters, the above-the-threshold rule): "
             + lppl_claims.run_up_statement(answers))
    ed = pd.DataFrame(edges).set_index(["index", "filter"])
    ed.to_csv(out_dir / "box_pinned_fits.csv")
    rep.table("Fits pinned to the search box: the legacy box lies inside its filter, so its optima on the box's "
              "edge were accepted; the wide box contains the filters, and an optimum on its edge never qualifies",
              ed.round(3))


def _warnings(dates, crashes, d) -> pd.DataFrame:
    """Per crash (index: peak date, depth): warned and lead days at every horizon."""
    parts = []
    for h, v in d["by_horizon"].items():
        cw = crash_warnings(dates, crashes, v["alarms"], int(h), v["scored_from"], dates[-1])
        cw = cw.set_index(["peak_date", "depth"])[["warned", "lead_days"]]
        cw["warned"] = cw["warned"].map({True: "yes", False: "no"})
        cw.columns = [f"warned ({h} days)", f"lead ({h} days)"]
        parts.append(cw)
    out = pd.concat(parts, axis=1).reset_index()
    for c in out.columns:
        if c.startswith("warned"):
            out[c] = out[c].fillna("not scored")  # the crash's horizon starts before that horizon's scoring
    out["peak_date"] = pd.to_datetime(out["peak_date"]).dt.date  # (an empty frame has no dates)
    return out.set_index("peak_date")


def _until(ind, end):
    """The indicator cut at ``end`` (None when too little of it is left to score)."""
    from dataclasses import replace

    tb = ind.table.loc[:pd.Timestamp(end)]
    if len(tb) < 3 or len(tb) == len(ind.table):
        return None if len(tb) < 3 else ind
    fits = ind.fits[pd.to_datetime(ind.fits["end"]) <= pd.Timestamp(end)]
    return replace(ind, table=tb, fits=fits)


def _ews_section(rep, out_dir, runs_dir, cfg, progress, sp500_ind) -> str:
    """The S&P 500 LPPLS confidence as one more monthly EWS indicator."""
    from toolbox.markets.ews import CompositeOptions, EWSOptions, run_ews, specs_with_data, us_indicator_specs
    from toolbox.markets.macro import load_us_panel

    opts = MultiScaleOptions(window_step=cfg["window_step"], day_step=cfg["ews_day_step"])
    if cfg["ews_day_step"] == cfg["day_step"]:  # the S&P 500 run has every day the EWS needs
        ind = sp500_ind
    else:
        _, ind = _indicator("sp500", runs_dir, opts, progress, start="1980-06-01", end="2006-12-31",
                            tag="_ews_" + opts.engine.filters.name)
    panel = load_us_panel().copy()
    panel["lppl_pos_conf"] = monthly_lppl_indicator(ind.table).reindex(panel.index)
    base, _ = specs_with_data(panel, us_indicator_specs(), "1981-01", "2005-12")
    rows = []
    for ev in ("in-sample", "walk-forward"):
        for label, specs in (("macro indicators", base), ("macro + LPPLS", base + (lppl_indicator_spec(),))):
            o = EWSOptions(evaluation=ev, composite=CompositeOptions(weights="nsr"))
            res = run_ews(panel, specs, "1981-01", "2005-12", o, progress=False)
            m = res.composite.metrics
            li = res.indicator("lppls_confidence").metrics if "LPPLS" in label else None
            rows.append({"evaluation": ev, "indicators": label, "crashes detected": f"{m.crashes_detected}/"
                         f"{m.total_crashes}", "A": m.A, "B": m.B, "NSR": m.nsr, "AUROC": m.auroc,
                         "LPPLS alone: NSR": li.nsr if li else np.nan, "LPPLS alone: AUROC": li.auroc if li else np.nan,
                         "LPPLS weight": res.composite.weights.get("lppls_confidence", np.nan)})
    df = pd.DataFrame(rows).set_index(["evaluation", "indicators"])
    df.to_csv(out_dir / "ews_with_lppl.csv")
    rep.table("EWS (source ch. 6, S&P 500 1981-2005, 12-month horizon, 1/NSR weights) with and without the "
              "monthly LPPLS confidence (the month's highest daily value, KLR threshold)", df.round(3))
    return ("**LPPLS in the EWS.** The monthly LPPLS indicator enters the composite only when its noise-to-"
            "signal ratio is below one on the data used to choose it; the table says whether it changes the "
            "composite's detections and false signals.")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.lppl_backtest", description=TITLE)
    ap.add_argument("--out", type=Path, required=True, help="output folder (indicator chunks are cached there)")
    ap.add_argument("--quick", action="store_true", help="coarse windows and day grid")
    ap.add_argument("--cache", type=Path, default=None,
                    help="folder of the indicator runs (default: the output folder); a rerun resumes them")
    ap.add_argument("--index", action="append", choices=list(INDICES), default=None,
                    help="run only this index (repeatable; default both)")
    ap.add_argument("--day-step", type=int, default=None, metavar="N",
                    help="fit every N-th trading day (default: every day; 250 with --quick)")
    args = ap.parse_args(argv)
    rep = run(args.out, args.quick, cache_dir=args.cache, indices=args.index, day_step=args.day_step)
    for b in rep.blocks:
        if hasattr(b, "frame"):
            print(f"\n## {b.caption}\n{b.frame.to_string()}")
        elif hasattr(b, "markdown"):
            print("\n" + b.markdown)
    return 0


if __name__ == "__main__":
    from toolbox.cli import guarded

    sys.exit(guarded(main))
