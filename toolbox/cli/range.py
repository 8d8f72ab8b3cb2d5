"""``faultcast fly SCENARIO``: fly a range scenario and save every signal (CSV or Parquet)."""
from __future__ import annotations

from pathlib import Path

from toolbox.cli import add_renamed, emit_json, whole_number
from toolbox.errors import InputError
from toolbox.output import (check_figure_path, check_output_path, check_table_path,
                            summaries_off_stdout, write_table)


def _writable(path: str, what: str) -> Path:
    """``path`` checked before flying (:func:`toolbox.output.check_output_path`; a
    figure's format too), returned as given (the file reported is the file written)."""
    if what == "--plot":
        check_figure_path(path, what)
    else:
        check_output_path(path, what)
    return Path(path)


def _runs_only_flags(cmd):
    """``--resume`` and ``--scheduler`` go with ``--runs N`` (N > 1)."""
    import functools

    @functools.wraps(cmd)
    def run(args):
        if args.runs == 1 and (getattr(args, "resume", None) is not None
                               or getattr(args, "scheduler", None) is not None):
            raise InputError("--resume and --scheduler go with --runs N (N > 1)")
        if args.runs > 1 and args.plot is not None:
            raise InputError("--plot draws one run; leave it out with --runs")
        return cmd(args)

    return run


@summaries_off_stdout     # with --save /dev/stdout the summary goes to stderr
@_runs_only_flags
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
    if getattr(args, "truth", "range") == "jsbsim":
        return _fly_jsbsim(args, cfg, seed, out, png)
    if getattr(args, "fcs", None) is not None:
        raise InputError("--fcs chooses the FCS flying JSBSim's F-16; add --truth jsbsim")
    if args.runs > 1:
        return _fly_batch(args, cfg, seed, out, png)
    res = fly(cfg, seed)
    df = res.to_pandas()
    from toolbox.flightlog.convert import range_log_frame
    from toolbox.flightlog.format import write_log

    write_log(range_log_frame(res), str(out), "--save")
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


def _fly_jsbsim(args, cfg, seed, out, png) -> int:
    from toolbox.flight.jsbsim_truth import fly_jsbsim
    from toolbox.flightlog.format import write_log

    if png is not None:
        raise InputError("--plot draws range runs; leave it out with --truth jsbsim")
    if args.runs > 1:
        raise InputError("--runs flies range campaigns; with --truth jsbsim fly one run")
    run = fly_jsbsim(cfg, seed, fcs=args.fcs or "jsbsim")
    write_log(run.to_log(), str(out), "--save")
    adapter = run.total_s - run.jsbsim_s
    summary = {"scenario": cfg.name, "seed": seed, "truth": "jsbsim", "fcs": args.fcs or "jsbsim",
               "duration_s": float(run.time_s.size * cfg.dt_s), "steps": int(run.time_s.size),
               "departure_s": run.departure_s, "out": str(out), "trim": run.trim,
               "jsbsim_step_s": run.step_s, "jsbsim_load_trim_s": run.load_s + run.trim_s,
               "total_s": run.total_s, "adapter_s": adapter,
               "adapter_share_of_stepping": adapter / run.step_s if run.step_s > 0 else None,
               "actuator_failures": [f.kind + ":" + "+".join(f.surfaces)
                                     for f in run.failures]}
    if args.json:
        emit_json(summary)
        return 0
    who = "its own FCS" if summary["fcs"] == "jsbsim" else "faultcast's FCS"
    print(f"flew {cfg.name!r} (seed {seed}) on JSBSim's F-16 with {who}: "
          f"{summary['duration_s']:g} s" + (f", left the aerodynamic data at "
                                            f"{run.departure_s:.2f} s" if run.departure_s else ""))
    print(f"  JSBSim stepping {run.step_s:.3f} s (load and trim {run.load_s + run.trim_s:.3f} s); "
          f"the run in all {run.total_s:.3f} s: the adapter adds {adapter:.3f} s "
          f"({100 * summary['adapter_share_of_stepping']:.0f}% of the stepping)")
    print(f"  wrote {out}")
    return 0


def _parts_folder(out: str):
    """Where ``fly --runs`` keeps finished blocks (beside a regular ``--save`` file)."""
    if str(out).startswith(("/dev/", "/proc/")):
        return None
    return f"{out}.parts"


def _fly_batch(args, cfg, seed, out, png) -> int:
    import shutil

    from toolbox.flight.range_runs import fly_runs, n_blocks, runs_fingerprint
    from toolbox.parallel import ChunkStore, connect_scheduler

    out = str(out)
    resume = getattr(args, "resume", None)
    scheduler = getattr(args, "scheduler", None)
    if scheduler is not None and args.workers != 1:
        raise InputError("--workers sets local processes; with --scheduler the cluster's "
                         "workers fly the runs (give one of the two)")
    fp, n = runs_fingerprint(cfg, seed, args.runs), n_blocks(args.runs)
    auto = _parts_folder(out)
    parts = resume if resume is not None else auto
    store = None
    if resume is not None:
        if str(resume).strip() == "":
            raise InputError("--resume needs a folder name (got an empty one)")
        manifest = ChunkStore.read_manifest(resume)
        if manifest.get("kind") != "fly runs":
            raise InputError(f"--resume {resume} holds no 'fly --runs' run")
        store = ChunkStore.open(resume, fp, n)
    elif parts is not None:
        from pathlib import Path

        if Path(parts).is_dir() and (Path(parts) / ChunkStore.MANIFEST).is_file():
            raise InputError(f"{parts} holds the finished blocks of an interrupted run; "
                             f"continue it with --resume {parts} (or remove the folder)")
        ChunkStore.check_new(parts, "--out")
    client = executor = None
    try:
        if scheduler is not None:
            client = connect_scheduler(scheduler)
            executor = client.get_executor()
        if store is None and parts is not None:
            store = ChunkStore.create(parts, {"scenario": str(args.scenario), "seed": int(seed),
                                              "runs": int(args.runs), "out": out}, fp, n,
                                      kind="fly runs")
        df = fly_runs(cfg, seed, args.runs, workers=None if executor else args.workers,
                      executor=executor, store=store,
                      progress=False if args.json else None)
    except KeyboardInterrupt as exc:
        if store is not None:
            exc.hint = (f"{len(store.done())} of {n} blocks of runs are stored in {store.path}; "
                        f"continue with the same command and --resume {store.path}")
        raise
    finally:
        if client is not None:
            client.close()
    write_table(df, out)
    if store is not None:
        store.mark_complete()
        store.close()
        if auto is not None and str(store.path) == str(auto):
            shutil.rmtree(store.path, ignore_errors=True)   # the table holds it all now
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
                help="the run as a flight log (docs/flight_logs.md; .csv or .parquet), every "
                     "other signal as extra columns prefixed range_; with --runs one row per "
                     "run (required)")
    p.add_argument("--plot", default=None, help="PNG of the run")
    p.add_argument("--seed", type=whole_number(0), default=None,
                   help="campaign seed (default: the scenario's seed, else 0)")
    p.add_argument("--runs", type=whole_number(1), default=1,
                   help="fly runs 0..N-1 of the campaign seed; --save then gets one row per run "
                        "(finished blocks are kept in FILE.parts until it is written)")
    p.add_argument("--workers", type=whole_number(1), default=1, help="worker processes for --runs")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="with --runs: continue the interrupted run whose finished blocks are "
                        "in DIR (FILE.parts; same scenario, seed and runs)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="with --runs: fly on a dask.distributed scheduler (tcp://HOST:PORT) "
                        "instead of local processes; same numbers")
    p.add_argument("--truth", choices=("range", "jsbsim"), default="range",
                   help="the true aircraft: faultcast's range, or JSBSim's F-16 (the jsbsim "
                        "extra; docs/jsbsim.md)")
    p.add_argument("--fcs", choices=("jsbsim", "faultcast"), default=None,
                   help="with --truth jsbsim: the FCS flying it (jsbsim: its own, the default; "
                        "faultcast: faultcast's control law and actuators writing its surfaces)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=cmd_fly)
