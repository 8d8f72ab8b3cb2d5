"""``faultcast lppl`` and ``faultcast ews``: the market commands (LPPL crash-time fits, the
LPPLS confidence indicator, the early warning system).

::

    faultcast lppl fit (--index sp500|djia | --input FILE --date-column C --value-column C)
                       --start YYYY-MM-DD --end YYYY-MM-DD [--method lppls|thesis] [--json]
    faultcast lppl indicator (--index ... | --input ...) --start ... --end ...
                       [--window-min 60] [--window-max 250] [--window-step 10] [--day-step 10]
                       [--workers N | --scheduler ADDRESS] [--out DIR | --resume DIR]
                       [--filter sornette2015|lppls|legacy] [--json]
    faultcast lppl backtest (--index djia|sp500 | --input ...) [--start ...] [--end ...]
                       [--horizon 60 250] [--evaluation walk-forward|in-sample] [--quick]
                       [--filter PRESET] [--json]
    faultcast lppl scan CSV|FOLDER|sp500|djia ... [--window-min ...] [--filter PRESET] [--json]

The window grid is ``--window-min/--window-max/--window-step`` (observations, both ends
included) in every command; ``--csv`` (now ``--input``) and the indicator's ``--window``,
``--smallest``, ``--inner-step`` and ``--outer-step`` are kept as old names::

    faultcast ews [--market sp500] [--start YYYY-MM] [--end YYYY-MM] [--weights ...]
                  [--evaluation in-sample|walk-forward] [--json]
"""
from __future__ import annotations

import argparse
import re
import sys

import pandas as pd

from toolbox.cli import add_renamed, whole_number
from toolbox.errors import InputError


def _date(text: str) -> pd.Timestamp:
    try:
        return pd.Timestamp(pd.to_datetime(text, format="%Y-%m-%d"))
    except (ValueError, TypeError):
        raise argparse.ArgumentTypeError(f"invalid date {text!r} (expected YYYY-MM-DD)")


def _add_source(p: argparse.ArgumentParser, dates_required: bool = True) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--index", choices=["sp500", "djia"], help="a shipped daily index")
    add_renamed(src, "--input", "--csv", metavar="FILE", default=None,
                help="a CSV of daily closes")
    p.add_argument("--date-column", metavar="C", help="date column of --input")
    p.add_argument("--value-column", metavar="C", help="value column of --input")
    p.add_argument("--date-format", metavar="FMT",
                   help="layout of --input dates when not YYYY-MM-DD (strptime, e.g. %%d/%%m/%%Y)")
    req = " (default: the whole series)" if not dates_required else ""
    p.add_argument("--start", type=_date, required=dates_required, metavar="YYYY-MM-DD",
                   help="first date of the data" + req)
    p.add_argument("--end", type=_date, required=dates_required, metavar="YYYY-MM-DD",
                   help="last date of the data" + req)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _series(args) -> pd.Series:
    from toolbox.markets.data import load_csv, load_index

    if args.index:
        if args.date_column or args.value_column or args.date_format:
            raise InputError("--date-column, --value-column and --date-format go with --input, not --index")
        return load_index(args.index)
    if args.input is None:
        raise InputError("give --index NAME or --input FILE")
    if not args.date_column or not args.value_column:
        raise InputError("--input needs --date-column and --value-column")
    return load_csv(args.input, args.date_column, args.value_column, date_format=args.date_format)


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


def _add_filter(p: argparse.ArgumentParser) -> None:
    from toolbox.markets.lppl.common import DEFAULT_FILTER, FILTER_PRESETS

    # checked by _engine (an unknown name: one line, exit 2, like every bad input)
    p.add_argument("--filter", default=DEFAULT_FILTER, metavar="PRESET",
                   help=f"qualification filters, searched in their box: {', '.join(FILTER_PRESETS)} "
                        f"(default {DEFAULT_FILTER}; see docs/lppl_filters.md)")


def _engine(args):
    """The engine options of ``--filter`` (an InputError for an unknown preset)."""
    from toolbox.markets.lppl.engine import EngineOptions

    return EngineOptions.preset(args.filter)


def _edge_keys(ind) -> dict:
    from toolbox.markets.lppl.backtest import fit_edge_counts

    return {"filter": ind.options.engine.filters.name, **fit_edge_counts(ind.fits)}


def _add_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=whole_number(1), default=None,
                   help="local worker processes (default: all cores; capped at the cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the chunks on a dask.distributed scheduler")
    p.add_argument("--chunk-days", type=whole_number(1), default=20, help="end dates per chunk (one task)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--out", metavar="DIR", help="write each finished chunk (Parquet) and the configuration here")
    g.add_argument("--resume", metavar="DIR", help="continue an interrupted --out DIR (same settings)")


def _run_kwargs(args) -> dict:
    if args.out is not None and not str(args.out).strip() or args.resume is not None and not str(args.resume).strip():
        raise InputError("--out/--resume need a folder name")
    if args.scheduler is not None and args.workers is not None:
        raise InputError("--workers and --scheduler exclude each other")
    return {"out": args.out, "resume": args.resume, "workers": args.workers, "scheduler": args.scheduler,
            "progress": None if not args.json else False}


def _indicator(args) -> int:
    from toolbox.cli import emit_json
    from toolbox.markets.lppl import prepare_window
    from toolbox.markets.lppl.scale import MultiScaleOptions, multiscale_indicator

    s = _series(args)
    _check_windows(args)
    win = prepare_window(s, args.start, args.end, min_obs=20)
    opts = MultiScaleOptions(window_min=args.window_min, window_max=args.window_max, window_step=args.window_step,
                             day_step=args.day_step, chunk_days=args.chunk_days, engine=_engine(args))
    data = pd.Series(win.price, index=win.dates, name=s.name)
    ind = multiscale_indicator(data, None, None, opts, **_run_kwargs(args))
    tb = ind.table
    if args.json:
        emit_json({
            "window_min": args.window_min, "window_max": args.window_max, "window_step": args.window_step,
            "day_step": args.day_step, "n_fits": int(len(ind.fits)), "fits_computed": ind.fits_computed,
            "seconds": ind.seconds, "recorded_runs": list(ind.runs), "end_dates": [str(d.date()) for d in tb.index],
            "pos_conf": tb["pos_conf"].tolist(), "neg_conf": tb["neg_conf"].tolist(), "price": tb["price"].tolist(),
            **_edge_keys(ind),
        })
        return 0
    print(f"LPPLS confidence indicator ({args.filter} filters): {len(tb)} end dates, {len(ind.fits)} fits "
          f"({ind.fits_computed} computed now), {ind.seconds:.2f} s")
    print(tb.to_string(float_format=lambda v: f"{v:.3f}"))
    return 0


def _horizon(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid horizon {text!r} (trading days, a whole number)")
    if v < 1:
        raise argparse.ArgumentTypeError(f"horizon must be at least 1 trading day, got {v}")
    return v


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid number {text!r}")
    if not 0 < v < 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1), got {v}")
    return v


def _check_windows(args) -> None:
    """The window grid flags checked under their own names."""
    if args.window_min < 20:
        raise InputError(f"--window-min must be at least 20 observations, got {args.window_min}")
    if args.window_max < args.window_min:
        raise InputError(f"--window-max ({args.window_max}) must be at least --window-min ({args.window_min})")


def _ms_options(args):
    from toolbox.markets.lppl.scale import MultiScaleOptions

    _check_windows(args)
    ws, ds = args.window_step, args.day_step
    if args.quick:
        ws, ds = ws if ws != 5 else 25, ds if ds != 1 else 20
    return MultiScaleOptions(window_min=args.window_min, window_max=args.window_max, window_step=ws, day_step=ds,
                             chunk_days=args.chunk_days, engine=_engine(args))


def _backtest(args) -> int:
    from toolbox.cli import emit_json
    from toolbox.markets.crashes import CrashRule
    from toolbox.markets.lppl.backtest import BacktestOptions, run_backtest

    s = _series(args)
    if args.start is not None and args.end is not None and not args.start < args.end:
        raise InputError(f"--start {args.start.date()} must be before --end {args.end.date()}")
    bt = BacktestOptions(horizons=tuple(args.horizon), crash=CrashRule(kind=args.crash_kind, drop=args.crash_drop,
                                                                       max_days=args.crash_days))
    d = run_backtest(s, args.start, args.end, _ms_options(args), bt, args.evaluation, **_run_kwargs(args))
    if args.json:
        emit_json(d)
        return 0
    print(f"LPPLS backtest {d['first_day']}..{d['last_day']}: {d['fits']} fits in {d['seconds']:.1f} s "
          f"({d['filter']} filters); {d['n_crashes']} crashes ({d['crash_definition']}; "
          f"{d['crash_types']['run_up_top']} run-up tops); {d['evaluation']} thresholds")
    rows = []
    for rule, rv in d["by_alarm_rule"].items():
        for crashes, cv in [("all", rv), *rv["by_crash_type"].items()]:
            for h, v in cv["by_horizon"].items():
                for name, r in [("lppls", v), *v["baselines"].items()]:
                    n_al = r["alarms"] if isinstance(r["alarms"], int) else len(r["alarms"])
                    rows.append({"alarm_rule": rule, "crashes": crashes, "horizon_days": int(h), "signal": name,
                                 "alarms": n_al, "hit_rate": r["hit_rate"], "precision": r["precision"],
                                 "false_alarms_per_year": r["false_alarms_per_year"], "auroc": r["auroc"],
                                 "lead_time_days_median": r["lead_time_days_median"]})
    print(pd.DataFrame(rows).to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    return 0


def _scan(args) -> int:
    from pathlib import Path

    from toolbox.cli import emit_json
    from toolbox.markets.data import load_csv, load_index
    from toolbox.markets.lppl.scale import MultiScaleOptions, multiscale_indicator

    eng = _engine(args)  # an unknown preset fails before any file is read
    named = []
    for item in args.paths:
        if item in ("sp500", "djia"):
            named.append((item, load_index(item)))
            continue
        p = Path(item)
        files = sorted(p.glob("*.csv")) if p.is_dir() else [p]
        if p.is_dir() and not files:
            raise InputError(f"{p}: no .csv files in the folder")
        for f in files:
            named.append((f.stem, _load_any(f, args, load_csv)))
    _check_windows(args)
    opts = MultiScaleOptions(window_min=args.window_min, window_max=args.window_max, window_step=args.window_step,
                             day_step=1, engine=eng)
    rows = []
    edge = {"qualified_on_search_edge": 0}
    for name, s in named:
        if s.size < opts.window_max:
            raise InputError(f"{name}: {s.size} observations, fewer than the longest window ({opts.window_max}); "
                             "use a smaller --window-max")
        ind = _scan_one(args, name, s, opts, named)
        r = ind.table.iloc[-1]
        edge["qualified_on_search_edge"] += _edge_keys(ind)["qualified_on_search_edge"]
        rows.append({"name": name, "date": str(ind.table.index[-1].date()), "close": float(r["price"]),
                     "pos_conf": float(r["pos_conf"]), "neg_conf": float(r["neg_conf"]), "n_fits": int(r["n_fits"])})
    df = pd.DataFrame(rows).sort_values(["pos_conf", "neg_conf"], ascending=False, kind="stable")
    df.insert(0, "rank", range(1, len(df) + 1))
    if args.json:
        emit_json({"ranking": df.to_dict(orient="records"), "windows": [opts.window_min, opts.window_max,
                                                                        opts.window_step],
                   "filter": args.filter, **edge})
        return 0
    print(f"bubble state on each series' last day (DS LPPLS confidence, windows {opts.window_min}.."
          f"{opts.window_max} step {opts.window_step}), ranked by positive-bubble confidence")
    print(df.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    return 0


def _scan_one(args, name, s, opts, named):
    """One series' indicator on its last day: in its own results folder inside
    ``--out``/``--resume`` DIR (resumed when there), on the ``--scheduler`` when given."""
    from toolbox.markets.lppl.scale import multiscale_indicator

    st = getattr(args, "_scan_state", None)
    if st is None:
        st = args._scan_state = {"folder": _scan_folder(args), "client": None}
        if args.scheduler is not None:
            from toolbox.parallel import connect_scheduler

            st["client"] = connect_scheduler(args.scheduler)
    folder, client = st["folder"], st["client"]
    kw = {}
    k = next(i for i, (_, x) in enumerate(named) if x is s)
    if folder is not None:
        sub = folder / f"{k:03d}_{re.sub(r'[^A-Za-z0-9_.-]+', '_', name)}"
        kw = {"resume": sub} if (sub / "config.json").is_file() else {"out": sub}
    try:
        return multiscale_indicator(s, s.index[-1], None, opts, workers=None if client else args.workers,
                                    client=client, progress=None if not args.json else False, **kw)
    except KeyboardInterrupt as exc:
        if folder is not None:
            exc.hint = (f"{k} of {len(named)} series are done in {folder}; continue with the same "
                        f"command and --resume {folder}")
        raise


_scan_command = _scan


def _scan(args) -> int:  # noqa: F811 - the command above, then its folder and client released
    """``lppl scan`` (:func:`_scan_command`), then its folder's lock and scheduler client
    released."""
    try:
        return _scan_command(args)
    finally:
        st = getattr(args, "_scan_state", None) or {}
        if st.get("client") is not None:
            st["client"].close()
        if st.get("folder") is not None:
            from toolbox.output import unlock_folder

            unlock_folder(st["folder"])


def _scan_folder(args):
    """The folder of ``scan --out DIR`` (new or empty) or ``--resume DIR``, locked; one
    indicator results folder per series inside it."""
    from pathlib import Path

    from toolbox.output import lock_folder
    from toolbox.parallel import check_new_folder

    if args.out is not None and args.resume is not None:
        raise InputError("give --out DIR for a new scan or --resume DIR to continue one, not both")
    if args.scheduler is not None and args.workers != 1:
        raise InputError("--workers and --scheduler exclude each other")
    if args.resume is not None:
        d = Path(args.resume)
        if not str(args.resume).strip() or not d.is_dir():
            raise InputError(f"--resume {args.resume}: no such folder (start with --out DIR)")
        lock_folder(d, "--resume")
        return d
    if args.out is None:
        return None
    check_new_folder(args.out, "--out", " (an earlier scan: continue it with --resume)")
    d = Path(args.out)
    lock_folder(d, "--out")
    return d


def _load_any(path, args, load_csv):
    """A scan input: the given columns, else date/close-like names, else the first two."""
    from toolbox.errors import DataError
    from toolbox.markets.data import csv_header, delimiter_hint

    if not path.is_file():
        raise DataError(f"{path}: no such file")
    if args.date_column and args.value_column:
        return load_csv(path, args.date_column, args.value_column, name=path.stem, date_format=args.date_format)
    header = csv_header(path)
    if not header:
        raise DataError(f"{path}: empty file (no header line)")
    if len(header) < 2 and not (args.date_column and args.value_column):
        raise DataError(f"{path}: a scan needs a date and a value column"
                        + (delimiter_hint(header) or f"; the header has one column, {header[0]!r}"))
    low = {h.strip().lower(): h for h in header}
    dc = args.date_column or next((low[k] for k in ("date", "day", "time") if k in low), header[0] if header else "")
    vc = args.value_column or next((low[k] for k in ("close", "adj close", "adj_close", "price", "value")
                                    if k in low), header[1] if len(header) > 1 else "")
    return load_csv(path, dc, vc, name=path.stem, date_format=args.date_format)


def _add_windows(p, scan: bool = False, indicator: bool = False) -> None:
    """The window grid, the same flags in every command (the indicator keeps the lppls
    package's names ``--window``, ``--smallest`` (excluded), ``--inner-step`` and
    ``--outer-step`` as old names)."""
    count = whole_number(1)
    if indicator:
        add_renamed(p, "--window-min", "--smallest", old_convert=lambda v: v + 1, type=count, default=60,
                    metavar="N", help="shortest window, observations, included",
                    was="--smallest N, excluded, is --window-min N+1")
        add_renamed(p, "--window-max", "--window", type=count, default=250, metavar="N",
                    help="longest window, observations")
        add_renamed(p, "--window-step", "--inner-step", type=count, default=10, metavar="N",
                    help="step between window lengths")
        add_renamed(p, "--day-step", "--outer-step", type=count, default=10, metavar="N",
                    help="step between end dates (observations)")
        return
    p.add_argument("--window-min", type=count, default=125, help="shortest window (trading days)")
    p.add_argument("--window-max", type=count, default=750, help="longest window (trading days)")
    p.add_argument("--window-step", type=count, default=5, help="step between window lengths")
    if not scan:
        p.add_argument("--day-step", type=count, default=1, help="step between end dates (trading days)")
        p.add_argument("--quick", action="store_true",
                       help="coarser defaults: window step 25 and day step 20 (unless given)")


def _register_lppl(subparsers) -> None:
    from toolbox.cli import require_subcommand

    p = subparsers.add_parser("lppl", help="LPPL crash-time fits, the confidence indicator and its backtest")
    sub = p.add_subparsers(dest="lppl_command", metavar="COMMAND", parser_class=type(p))
    p.set_defaults(func=require_subcommand(p))
    f = sub.add_parser("fit", help="fit the LPPL model to one window")
    _add_source(f)
    f.add_argument("--method", choices=["lppls", "thesis"], default="lppls",
                   help="lppls: Filimonov & Sornette 2013 on log prices (default); thesis: the source's 3 steps")
    f.set_defaults(func=_fit)
    i = sub.add_parser("indicator", help="the LPPLS confidence indicator over nested windows")
    _add_source(i)
    _add_windows(i, indicator=True)
    _add_filter(i)
    _add_run(i)
    i.set_defaults(func=_indicator)
    b = sub.add_parser("backtest", help="score the multi-scale LPPLS confidence as a crash early warning")
    _add_source(b, dates_required=False)
    _add_windows(b)
    b.add_argument("--horizon", type=_horizon, nargs="+", default=[60, 250],
                   help="trading days a warning looks ahead (several allowed)")
    b.add_argument("--evaluation", choices=("walk-forward", "in-sample"), default="walk-forward",
                   help="thresholds from past data only, or chosen on the scored period")
    b.add_argument("--crash-kind", choices=("peak", "epsilon"), default="peak",
                   help="peak: a fall within --crash-days; epsilon: Johansen-Sornette epsilon-drawdowns")
    b.add_argument("--crash-drop", type=_fraction, default=0.15, help="smallest fall counted as a crash")
    b.add_argument("--crash-days", type=whole_number(1), default=60, help="longest peak-to-trough (trading days)")
    _add_filter(b)
    _add_run(b)
    b.set_defaults(func=_backtest)
    sc = sub.add_parser("scan", help="rank many series by today's LPPLS bubble state")
    sc.add_argument("paths", nargs="+", metavar="CSV|FOLDER|sp500|djia", help="CSV files, folders of CSVs, or shipped names")
    sc.add_argument("--date-column", metavar="C", help="date column (default: date/day, else the first)")
    sc.add_argument("--value-column", metavar="C", help="value column (default: close/price, else the second)")
    sc.add_argument("--date-format", metavar="FMT", help="layout of the dates when not YYYY-MM-DD")
    _add_windows(sc, scan=True)
    sc.add_argument("--workers", type=whole_number(1), default=1, help="local worker processes")
    sc.add_argument("--scheduler", metavar="ADDRESS", help="run the fits on a dask.distributed scheduler")
    sg = sc.add_mutually_exclusive_group()
    sg.add_argument("--out", metavar="DIR", help="keep each series' fits here as they finish (Parquet)")
    sg.add_argument("--resume", metavar="DIR", help="continue an interrupted --out DIR (same settings)")
    sc.add_argument("--json", action="store_true", help="print one JSON object")
    _add_filter(sc)
    sc.set_defaults(func=_scan)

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
