"""``faultcast lppl`` and ``faultcast ews``: the market commands (LPPL crash-time fits, the
LPPLS confidence indicator, the early warning system).

::

    faultcast lppl fit (--index sp500|djia | --csv FILE --date-column C --value-column C)
                       --start YYYY-MM-DD --end YYYY-MM-DD [--method lppls|thesis] [--json]
    faultcast lppl indicator (--index ... | --csv ...) --start ... --end ...
                       [--window 250] [--smallest 50] [--outer-step 10] [--inner-step 10]
                       [--workers N] [--json]
    faultcast ews [--market sp500] [--start YYYY-MM] [--end YYYY-MM] [--weights ...]
                  [--evaluation in-sample|walk-forward] [--json]
"""
from __future__ import annotations

import argparse
import re
import sys

import pandas as pd

from toolbox.errors import InputError


def _date(text: str) -> pd.Timestamp:
    try:
        return pd.Timestamp(pd.to_datetime(text, format="%Y-%m-%d"))
    except (ValueError, TypeError):
        raise argparse.ArgumentTypeError(f"invalid date {text!r} (expected YYYY-MM-DD)")


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid integer {text!r}")
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {v}")
    return v


def _add_source(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--index", choices=["sp500", "djia"], help="a shipped daily index")
    src.add_argument("--csv", metavar="FILE", help="a CSV of daily closes")
    p.add_argument("--date-column", metavar="C", help="date column of --csv")
    p.add_argument("--value-column", metavar="C", help="value column of --csv")
    p.add_argument("--start", type=_date, required=True, metavar="YYYY-MM-DD", help="first date of the data")
    p.add_argument("--end", type=_date, required=True, metavar="YYYY-MM-DD", help="last date of the data")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _series(args) -> pd.Series:
    from toolbox.markets.data import load_csv, load_index

    if args.index:
        if args.date_column or args.value_column:
            raise InputError("--date-column and --value-column go with --csv, not --index")
        return load_index(args.index)
    if not args.date_column or not args.value_column:
        raise InputError("--csv needs --date-column and --value-column")
    return load_csv(args.csv, args.date_column, args.value_column)


def _fit(args) -> int:
    from toolbox.cli import emit_json
    from toolbox.markets.lppl import fit

    s = _series(args)
    res = fit(s, args.start, args.end, method=args.method)
    d = res.summary()
    if args.json:
        emit_json(d)
        return 0
    print(f"{args.method} fit of {d['n_obs']} closes, {res.start.date()}..{res.end.date()}")
    print(f"  tc = {d['tc']:.4f} ({d['tc_date']}), m = {d['m']:.4f}, omega = {d['omega']:.4f}")
    print(f"  A = {d['A']:.6g}, B = {d['B']:.6g}, C1 = {d['C1']:.6g}, C2 = {d['C2']:.6g}")
    if args.method == "thesis":
        pl = d["power_law"]
        print(f"  power law: A = {pl['A']:.6g}, B = {pl['B']:.6g}, tc = {pl['tc']:.4f} ({pl['tc_date']}),"
              f" z = {pl['z']:.4f}; omega_fft = {d['omega_fft']:.4f}; C = {d['C']:.6g}, phi = {d['phi']:.4f}")
    unit = "log-price^2" if args.method == "lppls" else "points^2"
    print(f"  sse = {d['sse']:.6g} {unit}, rmse = {d['rmse']:.6g}, qualified = {d['qualified']},"
          f" active bounds: {', '.join(d['active_bounds']) or 'none'}, {d['seconds']:.3f} s")
    return 0


def _indicator(args) -> int:
    from toolbox.cli import emit_json
    from toolbox.markets.lppl import IndicatorOptions, confidence_indicator

    s = _series(args)
    opts = IndicatorOptions(window=args.window, smallest=args.smallest, outer_step=args.outer_step,
                            inner_step=args.inner_step)
    ind = confidence_indicator(s, args.start, args.end, options=opts, workers=args.workers)
    tb = ind.table
    if args.json:
        emit_json({
            "window": args.window, "smallest": args.smallest, "outer_step": args.outer_step,
            "inner_step": args.inner_step, "n_fits": int(len(ind.fits)), "seconds": ind.seconds,
            "end_dates": [str(d.date()) for d in tb.index], "pos_conf": tb["pos_conf"].tolist(),
            "neg_conf": tb["neg_conf"].tolist(), "price": tb["price"].tolist(),
        })
        return 0
    print(f"LPPLS confidence indicator: {len(tb)} end dates, {len(ind.fits)} fits, {ind.seconds:.2f} s")
    print(tb.to_string(float_format=lambda v: f"{v:.3f}"))
    return 0


def _register_lppl(subparsers) -> None:
    from toolbox.cli import require_subcommand

    p = subparsers.add_parser("lppl", help="LPPL crash-time fits and the confidence indicator")
    sub = p.add_subparsers(dest="lppl_command", metavar="COMMAND", parser_class=type(p))
    p.set_defaults(func=require_subcommand(p))
    f = sub.add_parser("fit", help="fit the LPPL model to one window")
    _add_source(f)
    f.add_argument("--method", choices=["lppls", "thesis"], default="lppls",
                   help="lppls: Filimonov & Sornette 2013 on log prices (default); thesis: the source's 3 steps")
    f.set_defaults(func=_fit)
    i = sub.add_parser("indicator", help="the LPPLS confidence indicator over nested windows")
    _add_source(i)
    i.add_argument("--window", type=_positive_int, default=250, help="longest window (observations)")
    i.add_argument("--smallest", type=_positive_int, default=50, help="shortest window, excluded (observations)")
    i.add_argument("--outer-step", type=_positive_int, default=10, help="step between end dates (observations)")
    i.add_argument("--inner-step", type=_positive_int, default=10, help="step between window lengths")
    i.add_argument("--workers", type=_positive_int, default=None, help="local worker processes (default: all cores)")
    i.set_defaults(func=_indicator)

MARKETS = ("sp500",)


def _month(text: str) -> str:
    if not re.fullmatch(r"\d{4}-\d{2}", text or "") or not 1 <= int(text[5:]) <= 12:
        raise argparse.ArgumentTypeError(f"expected a month YYYY-MM, got {text!r}")
    return text


def _register_ews(subparsers) -> None:
    p = subparsers.add_parser(
        "ews", help="early warning system for stock-market crashes (signals approach, source ch. 6)",
        description="Signals of the US indicators in the shipped panel, their A/B/C/D grid and "
                    "metrics, and the composite warning index, in-sample or walk-forward.")
    p.add_argument("--market", choices=MARKETS, default="sp500", help="index (only sp500 is shipped)")
    p.add_argument("--start", type=_month, default="1981-01", help="first month YYYY-MM (default 1981-01)")
    p.add_argument("--end", type=_month, default="2005-12", help="last month YYYY-MM (default 2005-12)")
    p.add_argument("--horizon", type=int, default=12, help="months a signal looks ahead (default 12; KLR use 24)")
    p.add_argument("--weights", choices=("source", "nsr", "optimised"), default="source",
                   help="composite weights: share of crashes detected (source), 1/NSR, or the LP")
    p.add_argument("--evaluation", choices=("in-sample", "walk-forward"), default="in-sample",
                   help="choose thresholds/weights on the scored months (the source's) or expanding window")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_ews)


def _ews(args) -> int:
    from toolbox.markets.ews import CompositeOptions, EWSOptions, check_period, run_ews, specs_with_data, us_indicator_specs
    from toolbox.markets.macro import load_us_panel

    if not 1 <= args.horizon <= 60:
        raise InputError(f"--horizon must be 1..60 months, got {args.horizon}")
    if args.end <= args.start:
        raise InputError(f"--end {args.end} must be after --start {args.start}")
    opts = EWSOptions(horizon_months=args.horizon, evaluation=args.evaluation,
                      composite=CompositeOptions(weights=args.weights))
    panel = load_us_panel()
    check_period(panel, args.start, args.end, opts)
    try:
        specs, dropped = specs_with_data(panel, us_indicator_specs(), args.start, args.end)
    except ValueError as exc:
        raise InputError(f"bad --start/--end ({exc})") from None
    if not specs:
        raise InputError(f"no shipped indicator has data in {args.start}..{args.end}")
    res = run_ews(panel, specs, args.start, args.end, opts, progress=None if not args.json else False)
    if dropped:  # a note only once the run has succeeded (an error stays one line)
        print(f"faultcast ews: no data in {args.start}..{args.end} for: {', '.join(dropped)} (left out)",
              file=sys.stderr)
    if args.json:
        from toolbox.cli import emit_json
        emit_json(res.to_dict())
        return 0
    df = res.to_pandas()
    print(f"S&P 500 {res.start}..{res.end}: {len(res.crashes.months)} crash months "
          f"({res.crashes.definition.describe()}), {res.crashes.n_episodes} episodes; "
          f"horizon {args.horizon} months; {args.evaluation}")
    cols = ["threshold", "A", "B", "C", "D", "total_crashes", "crashes_detected", "a_ac", "b_bd", "nsr", "a_ab",
            "auroc", "weight"]
    print(df[cols].to_string(float_format=lambda v: f"{v:.3f}"))
    c = res.composite
    w = ", ".join(f"{k} {v:.3f}" for k, v in c.weights.items() if v > 0) or "none"
    print(f"composite ({c.weighting} weights: {w}; warning when I > {c.threshold:g}): "
          f"{c.metrics.crashes_detected} of {c.metrics.total_crashes} crashes detected, "
          f"{c.metrics.A} right signals, {c.metrics.B} false signals")
    return 0


def register(subparsers) -> None:
    _register_lppl(subparsers)
    _register_ews(subparsers)
