"""``faultcast fdi detect`` and ``faultcast fdi study``: F-16 actuator-fault detection
and isolation from the command line (source ch. 3-4).

``detect`` simulates one run (a fault code and type, or none), applies the windowed
chi-square test to the chosen residual and isolates the fault from the residual
characteristics after the alarm. ``study`` runs a campaign over fault codes, types,
onsets and magnitudes plus fault-free runs, in parallel, and prints the detection rate,
median and maximum delay and isolation accuracy per code and type, and the false alarms
per flight hour.

Both calibrate first (fault-free covariance, isolation thresholds and ``A+``, from seeds
of their own; about 2-5 s), once per flight condition and process.
"""
from __future__ import annotations

import argparse
import functools

from toolbox.cli import add_renamed, emit_json, require_subcommand, whole_number
from toolbox.cli.fdi_resume import apply_study_resume, study_settings
from toolbox.cli.flight import _finite, add_flight_condition, check_condition_flags
from toolbox.cli.workers import add_worker_flags, executor_from_flags
from toolbox.output import check_table_path, write_table
from toolbox.errors import InputError

FAULT_CHOICES = ("F1", "F2", "F3", "F4", "F5", "F6", "F7", "none")
TYPE_CHOICES = ("lock", "float", "hardover", "loe")
RESIDUAL_CHOICES = ("open-loop", "kalman", "ekf")
#: keys of ``fdi detect --json`` that come first (more follow them)
DETECT_KEYS = ("fault", "type", "detected", "detection_time_s", "threshold", "dof",
               "isolated_as", "f_hat")


def _fault_code(text: str) -> str:
    t = text.strip()
    if t.lower() == "none":
        return "none"
    if t.upper() in FAULT_CHOICES:
        return t.upper()
    raise argparse.ArgumentTypeError(f"unknown fault code {text!r} (choose from "
                                     f"{', '.join(FAULT_CHOICES)})")


def _fault_type(text: str) -> str:
    t = text.strip().lower()
    if t in TYPE_CHOICES:
        return t
    raise argparse.ArgumentTypeError(f"unknown fault type {text!r} (choose from "
                                     f"{', '.join(TYPE_CHOICES)})")


_nonneg_int = whole_number(0)
_pos_int = whole_number(1)
#: the most runs one study may ask for (per grid cell, and in total)
MAX_RUNS = 1_000_000
_runs_int = whole_number(1, MAX_RUNS, " runs")
_free_runs_int = whole_number(0, MAX_RUNS, " runs")
_workers_int = whole_number(1, 4096, " workers")


# ------------------------------------------------------------------ configuration
def _check_duration(duration_s: float) -> None:
    if not duration_s > 0:
        raise InputError(f"--duration must be positive, got {duration_s:g} s")
    n = duration_s / 0.1
    if abs(n - round(n)) > 1e-6:
        raise InputError(f"--duration {duration_s:g} s must be a whole number of 0.1 s "
                         f"residual samples")


def config_from_args(args):
    """An :class:`toolbox.fdi.thesis.pipeline.FDIConfig` from the flags (validated, no simulation yet)."""
    from toolbox.fdi.thesis.pipeline import FDIConfig
    from toolbox.fdi.residuals.plant import NoiseModel

    _check_duration(args.duration)
    if not (0 < args.pf < 1):
        raise InputError(f"--pf must be in (0, 1), got {args.pf:g}")
    if args.false_alarms_per_hour is not None and not args.false_alarms_per_hour > 0:
        raise InputError(f"--false-alarms-per-hour must be positive, got {args.false_alarms_per_hour:g}")
    if args.decision != "chi2" and args.false_alarms_per_hour is None:
        raise InputError(f"--decision {args.decision} needs --false-alarms-per-hour")
    if args.noise_std is not None and args.noise_std < 0:
        raise InputError(f"--noise-std must be >= 0, got {args.noise_std:g}")
    if args.meas_std < 0:
        raise InputError(f"--meas-std must be >= 0, got {args.meas_std:g}")
    check_condition_flags(args)
    noise = NoiseModel(surface_std_deg=args.noise_std, measurement_std=args.meas_std)
    cfg = FDIConfig(vt_fps=float(args.vt), alt_ft=float(args.alt), xcg=float(args.xcg),
                     engine=args.engine, gamma_deg=float(args.gamma),
                     turn_rate_dps=float(args.turn_rate), pull_up_dps=float(args.pull_up),
                     heng_slugft2_s=float(args.heng), duration_s=float(args.duration),
                     noise=noise, window=int(args.window), pf=float(args.pf),
                     negative_bank=bool(args.negative_bank), decision=args.decision,
                     false_alarms_per_hour=args.false_alarms_per_hour,
                     isolation=args.isolation, aero=getattr(args, "aero", "lofi"),
                     lef=getattr(args, "lef", "dynamic"))
    if cfg.false_alarms_per_hour is not None:   # a budget the thresholds cannot meet: now
        from toolbox.fdi.decision.rules import Decision

        Decision(cfg.decision, float(cfg.false_alarms_per_hour), cfg.sample_s, int(cfg.window))
    return cfg


@functools.lru_cache(maxsize=4)
def cached_calibration(cfg):
    """:func:`toolbox.fdi.thesis.pipeline.calibrate` once per configuration and process."""
    from toolbox.fdi.thesis.pipeline import calibrate

    return calibrate(cfg)


def _magnitude(ftype: str, mag) -> float:
    if mag is None:
        return float("nan")
    m = float(mag)
    if ftype == "float":
        raise InputError("--magnitude has no meaning for a float fault (the surface floats to 0)")
    if ftype == "loe" and not (0 <= m < 1):
        raise InputError(f"--magnitude of a loss of effectiveness is the remaining gain in "
                         f"[0, 1), got {m:g}")
    if ftype == "hardover" and m not in (1.0, -1.0):
        raise InputError(f"--magnitude of a hard-over is the direction +1 or -1, got {m:g}")
    if ftype == "lock" and not (-1 <= m <= 1):
        raise InputError(f"--magnitude of a lock is the stuck position as a fraction of the "
                         f"limit in [-1, 1], got {m:g}")
    return m


# ------------------------------------------------------------------ detect
def _detect_spec(args):
    from toolbox.fdi.thesis.campaign import RunSpec
    from toolbox.fdi.thesis.pipeline import spec_faults

    if args.fault == "none":
        if args.magnitude is not None:
            raise InputError("--magnitude needs a fault: --fault none injects nothing")
        ftype, onset, mag = "none", float("nan"), float("nan")
    else:
        ftype = args.type
        onset = float(args.onset)
        if onset < 0:
            raise InputError(f"--onset must be >= 0, got {onset:g} s")
        if onset >= args.duration:
            raise InputError(f"--onset {onset:g} s is not before the end of the "
                             f"{args.duration:g} s run")
        mag = _magnitude(ftype, args.magnitude)
    spec = RunSpec(0, int(args.seed), args.fault, ftype, onset, mag, float(args.duration),
                   args.residual)
    spec_faults(spec)   # validates the fault before any simulation
    return spec


def detect_result(args) -> dict:
    """Run ``fdi detect``; returns the JSON object (and the per-sample frame in ``_frame``)."""
    from toolbox.fdi.thesis.pipeline import detect_residuals, plant_for, run_batch, simulate_runs
    from toolbox.fdi.residuals.plant import RESIDUAL_OUTPUTS

    cfg = config_from_args(args)
    spec = _detect_spec(args)
    cal = cached_calibration(cfg)
    fits: list = []
    out = run_batch(cfg, cal, [spec], fits=fits)[0]
    vals = dict(out.values)
    faulty = spec.faulty
    res = {
        "fault": spec.fault_code,
        "type": spec.fault_type,
        "detected": bool(out.detected),
        "detection_time_s": out.detection_time_s,
        "threshold": out.threshold,
        "dof": out.dof,
        "isolated_as": out.isolated_as,
        "f_hat": [vals.get("f1_hat"), vals.get("f2_hat"), vals.get("f3_hat")],
        "onset_s": spec.onset_s if faulty else None,
        "delay_s": round(out.detection_time_s - spec.onset_s, 9) if (faulty and out.detected) else None,
        "early_alarm": bool(out.early_alarm),
        "false_alarm_episodes": int(out.alarm_episodes),
        "isolation_margin": vals.get("margin"),
        "isolation_time_s": vals.get("isolation_time_s"),
        "departure_s": vals.get("departure_s"),
        "residual": spec.residual,
        "seed": spec.seed,
        "window_s": out.window_s,
        "pf": out.pf,
        "decision": cfg.decision,
        "false_alarms_per_hour": cfg.false_alarms_per_hour,
        "isolation": cfg.isolation,
        "aero": cfg.aero,
        "surface_noise_std_deg": cal.surface_std_deg,
        "vt_fps": cfg.vt_fps,
        "alt_ft": cfg.alt_ft,
        "gamma_deg": cfg.gamma_deg,
        "turn_rate_dps": cfg.turn_rate_dps,
        "pull_up_dps": cfg.pull_up_dps,
    }
    if fits:
        fit = fits[0]
        res["hypothesis"] = None if fit["hypothesis"] is None else \
            {k: fit[k] for k in ("hypothesis", "params", "params_std", "onset_s", "runner_up",
                                 "log_likelihood_ratio", "ambiguous", "plausible",
                                 "ambiguity_margin", "glr_vs_none")}
    if args.save is not None:
        import pandas as pd

        Y, R_open, _ = simulate_runs(cfg, [spec])
        r = R_open[0] if spec.residual == "open-loop" else \
            plant_for(cfg).innovations(Y).innovations[0]
        det = detect_residuals(cfg, r, cal.V(spec.residual))
        frame = pd.DataFrame(r, columns=[f"{n}_residual" for n in RESIDUAL_OUTPUTS])
        frame.insert(0, "time_s", plant_for(cfg).time_s)
        frame["I_k"] = det.statistic
        frame["threshold"] = det.threshold
        frame = frame.set_index("time_s")
        res["_frame"] = frame
    return res


def _condition_text(vt, alt, gamma, turn, pull) -> str:
    text = f"vt {vt:g} ft/s, alt {alt:g} ft"
    for v, label in ((gamma, "gamma {:g} deg"), (turn, "turn {:g} deg/s"), (pull, "pull-up {:g} deg/s")):
        if v:
            text += ", " + label.format(v)
    return text


def cmd_detect(args) -> int:
    if getattr(args, "log", None) is not None:
        from toolbox.cli.fdi_logs import cmd_detect_log

        return cmd_detect_log(args)
    if getattr(args, "calibration", None) is not None:
        raise InputError("--calibration goes with --log FILE")
    if args.scenario is not None:
        if args.save is not None:
            raise InputError("--save (residuals per sample) is not available with --scenario; "
                             "use 'faultcast fly' for the flight itself")
        from toolbox.cli.fdi_range import scenario_detect

        return scenario_detect(args)
    if args.residual == "ekf":
        raise InputError("--residual ekf runs on the range: give --scenario FILE")
    if args.seed is None:
        args.seed = 0
    if args.fault is None:
        raise InputError("--fault is required (F1..F7 or none), or --scenario FILE")
    if args.save is not None:
        check_table_path(args.save)
    res = detect_result(args)
    frame = res.pop("_frame", None)
    if frame is not None:
        write_table(frame, args.save)
        res["save"] = str(args.save)
    if args.json:
        emit_json(res)
        return 0
    what = "no fault" if res["fault"] == "none" else \
        f"{res['fault']} {res['type']} from {res['onset_s']:g} s"
    print(f"fdi detect: {what}, {res['residual']} residual, seed {res['seed']}, "
          f"{_condition_text(res['vt_fps'], res['alt_ft'], res['gamma_deg'], res['turn_rate_dps'], res['pull_up_dps'])}")
    print(f"  chi-square test: window {res['window_s']:g} s, {res['dof']} dof, Pf {res['pf']:g}, "
          f"threshold {res['threshold']:.4g}")
    if res["detected"]:
        extra = f" (delay {res['delay_s']:.2f} s)" if res["delay_s"] is not None else \
            " (a false alarm: no fault was injected)"
        print(f"  detected at {res['detection_time_s']:.2f} s{extra}")
    else:
        print("  not detected")
    if res["early_alarm"]:
        print(f"  {res['false_alarm_episodes']} false alarm(s) before the onset")
    fit = res.get("hypothesis")
    if fit:
        params = ", ".join(f"{v:.3f} +- {1.96 * sd:.3f}" for v, sd in zip(fit["params"], fit["params_std"]))
        print(f"  isolated as {res['isolated_as']}: {fit['hypothesis']}"
              + (f" ({params})" if params else "")
              + f", onset {fit['onset_s']:.2f} s; runner-up {fit['runner_up']} "
              f"(log Bayes factor {fit['log_likelihood_ratio']:.1f})")
        if fit["ambiguous"]:
            print(f"  ambiguous: {', '.join(fit['plausible'])} are within "
                  f"{fit['ambiguity_margin']:g} nats of the best evidence")
    elif res.get("isolation") == "fit":
        print(f"  isolated as {res['isolated_as']} (no alarm with room for the fit's window)")
    else:
        f = ", ".join("nan" if v is None else f"{v:.3f}" for v in res["f_hat"])
        print(f"  isolated as {res['isolated_as']} (f_hat = [{f}], margin "
              f"{res['isolation_margin']:.3f})")
    if res.get("save"):
        print(f"  wrote residuals and I(k) to {res['save']}")
    return 0


# with --out /dev/stdout the CSV is stdout: the summary lines go to stderr
from toolbox.output import summaries_off_stdout as _off_stdout  # noqa: E402

cmd_detect = _off_stdout(cmd_detect)


# ------------------------------------------------------------------ study
def study_specs(args):
    """The campaign's run specifications (fault runs, then fault-free runs)."""
    from toolbox.fdi.thesis.campaign import fault_free_specs, make_specs
    from toolbox.fdi.thesis.pipeline import spec_faults

    # repeated values name the same runs: keep each once, in the order given
    if "none" in args.faults:
        raise InputError("--faults takes fault codes (F1..F7); fault-free runs are set with "
                         "--free-runs N")
    codes = list(dict.fromkeys(args.faults))
    args.type = list(dict.fromkeys(args.type))
    args.onset = list(dict.fromkeys(args.onset))
    if args.magnitude:
        args.magnitude = list(dict.fromkeys(args.magnitude))
    if not codes and args.free_runs == 0:
        raise InputError("nothing to run: give fault codes or fault-free runs")
    onsets = [float(o) for o in args.onset]
    for o in onsets:
        if o < 0:
            raise InputError(f"--onset must be >= 0, got {o:g} s")
        if o >= args.duration:
            raise InputError(f"--onset {o:g} s is not before the end of the {args.duration:g} s run")
    n_mag = len(args.magnitude) if args.magnitude else 1
    n_free = args.runs if args.free_runs is None else args.free_runs
    total = args.runs * len(codes) * len(args.type) * len(onsets) * n_mag + n_free
    if total > MAX_RUNS:
        raise InputError(f"{total:,} runs is too many for one study (at most {MAX_RUNS:,}); "
                         f"fewer --runs or fewer codes, types, onsets and magnitudes")
    specs = []
    if codes:
        for t in args.type:
            mags = [float("nan")] if not args.magnitude else \
                [_magnitude(t, m) for m in args.magnitude]
            specs += make_specs(args.seed, args.runs, codes, (t,), onsets, mags,
                                duration_s=args.duration, residual=args.residual,
                                start_index=len(specs))
    if n_free:
        specs += fault_free_specs(args.seed, n_free, args.duration, args.residual,
                                  start_index=len(specs))
    for s in specs[:: max(1, len(specs) // 50)]:
        spec_faults(s)
    return specs


def study_frame(args, store_dir=None, resume=False):
    from toolbox.fdi.thesis.pipeline import campaign_store, run_fdi_campaign

    cfg = config_from_args(args)
    specs = study_specs(args)
    store = None

    def open_store():
        return campaign_store(store_dir, cfg, specs,
                              {"settings": study_settings(args), "seed": args.seed},
                              resume=resume)

    if store_dir is not None:
        if resume:
            store = open_store()              # checked to hold this very campaign
        else:
            from toolbox.parallel import ChunkStore

            ChunkStore.check_new(store_dir)   # before any work; created once calibrated
    executor, workers, client = executor_from_flags(args)
    try:
        progress = None if not args.no_progress and not args.json else False
        cal = cached_calibration(cfg)
        if store_dir is not None and store is None:
            store = open_store()
        df = run_fdi_campaign(cfg, cal, specs, workers=workers, executor=executor,
                              progress=progress, store=store)
    except KeyboardInterrupt as exc:
        if store is not None:
            n = len(store.done())
            exc.hint = (f"{n} of {store.manifest['n_chunks']} batches are stored in "
                        f"{store.path}; continue with: faultcast fdi study --resume "
                        f"{store.path}")
        raise
    finally:
        if client is not None:
            client.close()
    return df, store


def cmd_study(args) -> int:
    if args.scenario is not None:
        from toolbox.cli.fdi_range import scenario_study

        return scenario_study(args)
    if args.residual == "ekf":
        raise InputError("--residual ekf runs on the range: give --scenario FILE")
    if args.resume is not None and args.out is not None:
        raise InputError("give --out DIR for a new run or --resume DIR to continue one, not both")
    if args.resume is not None:
        apply_study_resume(args)
    elif args.runs is None:
        raise InputError("--runs is required (or --resume DIR to continue a run)")
    if args.seed is None:
        args.seed = 0
    if args.save is not None:
        check_table_path(args.save)
    if args.out is not None and str(args.out).strip() == "":
        raise InputError("--out needs a folder name (got an empty one)")
    from toolbox.fdi.thesis.campaign import NO_FAULT
    from toolbox.fdi.thesis.summaries import false_alarm_summary, summary_json

    store_dir = args.resume if args.resume is not None else args.out
    df, store = study_frame(args, store_dir, resume=args.resume is not None)
    js = summary_json(df)
    if store is not None:
        store.mark_complete(summary=js)
    if args.save is not None:
        write_table(df.set_index("index"), args.save)
    if args.json:
        emit_json(js)
        return 0
    print(f"fdi study: {js['runs']} runs, {args.residual} residual, seed {args.seed}, "
          f"{_condition_text(args.vt, args.alt, args.gamma, args.turn_rate, args.pull_up)}")
    if js["faults"]:
        print(f"  {'fault':12s} {'type':9s} {'detected':>9s} {'median s':>9s} {'max s':>7s} "
              f"{'isolated':>9s}")

        def fmt(v, spec):
            width = spec.rstrip("%f").split(".")[0]
            return format("-", f">{width}") if v is None else format(v, spec)

        for key, r in js["faults"].items():
            print(f"  {key:12s} {r['type']:9s} {fmt(r['detection_rate'], '9.1%')} "
                  f"{fmt(r['median_delay_s'], '9.2f')} {fmt(r['max_delay_s'], '7.2f')} "
                  f"{fmt(r['isolation_accuracy'], '9.1%')}")
    if (df["fault_code"] == NO_FAULT).any():
        fa = false_alarm_summary(df)
        print(f"  false alarms: {fa['false_alarms_per_hour']:.1f} per flight hour "
              f"(95% {fa['fa_per_hour_lo']:.1f}..{fa['fa_per_hour_hi']:.1f}) over "
              f"{fa['flight_hours']:.2f} h of {fa['runs']} fault-free runs; share of "
              f"non-overlapping windows above the threshold: "
              f"{fa['disjoint_exceed_fraction']:.2e} (nominal: Pf = {fa['pf']:g})")
    if store is not None:
        print(f"  runs stored in {store.path} (Parquet, one file per batch)")
    if args.save is not None:
        print(f"  wrote one row per run to {args.save}")
    return 0


cmd_study = _off_stdout(cmd_study)


# ------------------------------------------------------------------ parser
def _common(p: argparse.ArgumentParser, several_magnitudes: bool) -> None:
    add_flight_condition(p)
    g = p.add_argument_group("simulation and test")
    g.add_argument("--duration", type=_finite, default=30.0, help="run length, s")
    g.add_argument("--residual", choices=RESIDUAL_CHOICES, default="kalman",
                   help="residual generator: Kalman innovations (default; white, so Pf holds), "
                        "the source's open-loop plant-minus-model, or (with --scenario) the "
                        "extended Kalman filter on the nonlinear model")
    g.add_argument("--scenario", default=None, metavar="FILE",
                   help="fly this range scenario (TOML, or a shipped one by name) and run the "
                        "detector on what its flight control system saw; the scenario sets the "
                        "flight condition, length and failures")
    g.add_argument("--window", type=_pos_int, default=5,
                   help="chi-square window, samples of 0.1 s (5: the source's 30 dof)")
    g.add_argument("--pf", type=_finite, default=0.001, help="false-alarm probability per test")
    g.add_argument("--decision", choices=("chi2", "cusum", "glr"), default="chi2",
                   help="decision rule on the residual (cusum and glr need --false-alarms-per-hour)")
    g.add_argument("--false-alarms-per-hour", type=_finite, default=None, metavar="RATE",
                   help="false-alarm budget per flight hour; sets the threshold from the "
                        "residual's law (replaces --pf)")
    g.add_argument("--noise-std", type=_finite, default=None,
                   help="surface-command noise std, deg (default: calibrated to the source's "
                        "+-2 deg phi band at 3 sigma at the end of the run)")
    g.add_argument("--meas-std", type=_finite, default=0.01,
                   help="measurement noise std on each output, deg or deg/s")
    g.add_argument("--seed", type=_nonneg_int, default=None,
                   help="random seed (default 0; with --scenario, the scenario's seed)")
    g.add_argument("--isolation", choices=("signatures", "fit"), default="signatures",
                   help="signatures: the source's residual signatures and A+; fit: one "
                        "bounded fit per fault hypothesis through the nonlinear model "
                        "(no training on faults; a few seconds per alarm)")
    g.add_argument("--negative-bank", action="store_true",
                   help="also train isolation signatures on negative stuck positions (isolates "
                        "locks below zero and hard-overs to the lower limit)")
    g.add_argument("--magnitude", type=_finite, default=None,
                   **({"nargs": "+"} if several_magnitudes else {}),
                   help="lock: stuck position as a fraction of the limit (0.9); hardover: "
                        "direction +1/-1; loe: remaining gain (0.5)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def register(sub) -> None:
    fdi = sub.add_parser("fdi", help="F-16 actuator fault detection and isolation")
    fsub = fdi.add_subparsers(dest="fdi_command", parser_class=type(fdi), metavar="COMMAND")

    fdi.set_defaults(func=require_subcommand(fdi))

    p = fsub.add_parser("detect", help="simulate one run, detect and isolate its fault")
    p.add_argument("--fault", type=_fault_code, default=None, metavar="F1..F7|none",
                   help="fault code of the source's Table 3, or none (required unless --scenario)")
    p.add_argument("--type", type=_fault_type, default="lock", metavar="|".join(TYPE_CHOICES),
                   help="actuator fault type (lock)")
    p.add_argument("--onset", type=_finite, default=5.0, help="fault onset, s (5)")
    add_renamed(p, "--save", "--out", default=None, metavar="FILE",
                help="also write the residuals and I(k) per sample to this table (.csv or "
                     ".parquet)")
    _common(p, several_magnitudes=False)
    from toolbox.cli.fdi_logs import add_detect_log_flags, register_calibrate_command

    add_detect_log_flags(p)
    p.set_defaults(func=cmd_detect)
    register_calibrate_command(fsub)

    p = fsub.add_parser("study", help="campaign over fault codes and types plus fault-free runs")
    p.add_argument("--runs", type=_runs_int, default=None,
                   help="runs (seeds) per fault code, type, onset and magnitude (required "
                        "unless --resume)")
    p.add_argument("--free-runs", type=_free_runs_int, default=None,
                   help="fault-free runs for the false-alarm rate (default: --runs)")
    p.add_argument("--faults", type=_fault_code, nargs="+", default=list(FAULT_CHOICES[:-1]),
                   metavar="CODE", help="fault codes (default F1..F7)")
    p.add_argument("--type", type=_fault_type, nargs="+", default=["lock"],
                   metavar="TYPE", help="fault types (default lock); several give keys CODE/TYPE")
    p.add_argument("--onset", type=_finite, nargs="+", default=[5.0],
                   help="fault onsets, s (5)")
    add_worker_flags(p, workers_type=_workers_int,
                     workers_help="local worker processes (default: all cores, never more); "
                                  "results do not depend on it",
                     scheduler_help="run on a dask.distributed cluster (e.g. tcp://host:8786) "
                                    "instead of local processes; same numbers")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="stream the runs to this new folder as each batch finishes (Parquet, "
                        "with the settings and seed); an interrupted run continues with "
                        "--resume DIR")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the interrupted run stored in DIR (its settings are used)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_renamed(p, "--save", "--csv", default=None, metavar="FILE",
                help="also write one row per run to this table (.csv or .parquet)")
    _common(p, several_magnitudes=True)
    p.set_defaults(func=cmd_study)

    from toolbox.cli.fdi_design import register_design_commands

    register_design_commands(fsub)

    from toolbox.cli.fdi_bench import register_bench_command

    register_bench_command(fsub)
