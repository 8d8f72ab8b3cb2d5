"""``faultcast fly SCENARIO``: fly a range scenario and save every signal (CSV or Parquet)."""
from __future__ import annotations

from pathlib import Path

from toolbox.cli import add_renamed, emit_json, whole_number
from toolbox.errors import InputError
from toolbox.output import check_table_path, write_table


def _writable(path: str, what: str) -> Path:
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{what} {path} is a folder; give a file name")
    if not p.parent.exists():
        raise InputError(f"{what} {path}: folder {p.parent} does not exist")
    return p


def cmd_fly(args) -> int:
    from toolbox.flight.range import fly
    from toolbox.flight.scenario import load_scenario

    if args.save is None:
        raise InputError("fly: --save FILE is required (every signal, or one row per run with "
                         "--runs; .csv or .parquet)")
    check_table_path(args.save)
    out = args.save
    png = _writable(args.plot, "--plot") if args.plot else None
    cfg, seed = load_scenario(args.scenario)
    if args.seed is not None:
        seed = args.seed
    if args.runs > 1:
        return _fly_batch(args, cfg, seed, out, png)
    res = fly(cfg, seed)
    df = res.to_pandas()
    write_table(df, args.save)
    if png is not None:
        import matplotlib.pyplot as plt

        fig = res.plot(png)
        plt.close(fig)
    dev_alt = float((df["alt_ft"] - df["pilot_alt_ft"]).abs().max())
    dpsi = (df["psi_deg"] - df["pilot_psi_deg"] + 180.0) % 360.0 - 180.0
    summary = {"scenario": cfg.name, "seed": seed, "aero": cfg.aero,
               "design_aero": cfg.design_aero, "duration_s": cfg.duration_s,
               "steps": cfg.steps, "save": str(out), "plot": str(png) if png else None,
               "max_alt_error_ft": dev_alt, "max_heading_error_deg": float(dpsi.abs().max()),
               "final_alt_ft": float(df["alt_ft"].iloc[-1]),
               "final_vt_fps": float(df["vt_fps"].iloc[-1]),
               "actuator_failures": [f.kind + ":" + "+".join(f.surfaces)
                                     for f in cfg.actuator_failures],
               "sensor_failures": [f.kind + ":" + f.signal for f in cfg.sensor_failures]}
    if args.json:
        emit_json(summary)
        return 0
    print(f"flew {cfg.name!r} (seed {seed}, {cfg.aero} aircraft, FCS on the {cfg.design_aero} "
          f"model): {cfg.duration_s:g} s, {cfg.steps} steps")
    print(f"  largest altitude error {dev_alt:.1f} ft, heading error "
          f"{summary['max_heading_error_deg']:.2f} deg; final {summary['final_alt_ft']:.0f} ft, "
          f"{summary['final_vt_fps']:.1f} ft/s")
    print(f"  wrote {out} ({len(df.columns)} columns)" + (f" and {png}" if png else ""))
    return 0


def _fly_batch(args, cfg, seed, out, png) -> int:
    from toolbox.flight.range import batch_summary, simulate_scenario_batch

    if png is not None:
        raise InputError("--plot draws one run; leave it out with --runs")
    meas, truth = simulate_scenario_batch(cfg, seed, args.runs, workers=args.workers)
    df = batch_summary(cfg, meas, truth, seed)
    write_table(df, args.save)
    summary = {"scenario": cfg.name, "seed": seed, "runs": args.runs, "save": str(out),
               "worst_alt_error_ft": float(df.max_alt_error_ft.max()),
               "worst_heading_error_deg": float(df.max_heading_error_deg.max()),
               "worst_vt_error_fps": float(df.max_vt_error_fps.max())}
    if args.json:
        emit_json(summary)
        return 0
    print(f"flew {cfg.name!r} {args.runs} times (seed {seed}): worst altitude error "
          f"{summary['worst_alt_error_ft']:.1f} ft, heading {summary['worst_heading_error_deg']:.2f}"
          f" deg, airspeed {summary['worst_vt_error_fps']:.1f} ft/s; wrote {out} (one row per run)")
    return 0


def register(sub) -> None:
    p = sub.add_parser("fly", help="fly a range scenario (closed loop, turbulence, failures)",
                       description="Fly a TOML scenario on the flight test range: the true "
                                   "aircraft under the gain-scheduled FCS through its "
                                   "manoeuvres, turbulence, sensors and failures. SCENARIO "
                                   "is a file or the name of a shipped scenario.")
    p.add_argument("scenario", help="scenario file (TOML) or shipped scenario name")
    add_renamed(p, "--save", "--out", metavar="FILE", default=None,
                help="table of every signal (.csv or .parquet; required)")
    p.add_argument("--plot", default=None, help="PNG of the run")
    p.add_argument("--seed", type=whole_number(0), default=None,
                   help="campaign seed (default: the scenario's seed, else 0)")
    p.add_argument("--runs", type=whole_number(1), default=1,
                   help="fly runs 0..N-1 of the campaign seed; --save then gets one row per run")
    p.add_argument("--workers", type=whole_number(1), default=1, help="worker processes for --runs")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=cmd_fly)
