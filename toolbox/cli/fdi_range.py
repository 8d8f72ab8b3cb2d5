"""``faultcast fdi detect|study --scenario FILE``: the designer's detectors on the flight
test range (:mod:`toolbox.fdi.thesis.range_runs`)."""
from __future__ import annotations

from toolbox.cli import emit_json, explicit_dests
from toolbox.cli.fdi import config_from_args
from toolbox.errors import InputError
from toolbox.output import check_table_path, write_table


def scenario_frame(args, runs: int):
    """Detection on ``runs`` seeds of ``--scenario`` (the range)."""
    from toolbox.flight.scenario import load_scenario
    from toolbox.fdi.thesis.range_runs import detect_on_range

    if getattr(args, "fault", None) is not None:
        raise InputError("--scenario sets the failures: leave out --fault")
    clash = [f"--{d.replace('_', '-')}" for d in ("vt", "alt", "duration", "onset", "type", "magnitude")
             if d in explicit_dests(args)]
    if clash:
        raise InputError(f"--scenario sets the flight condition, length and failures: leave out "
                         f"{', '.join(clash)}")
    if args.residual == "open-loop":
        raise InputError("--residual open-loop has no meaning on the closed-loop range; "
                         "use kalman or ekf")
    if args.isolation != "signatures":
        raise InputError("--isolation fit is not available on the range yet")
    rcfg, scen_seed = load_scenario(args.scenario)
    cfg = config_from_args(args)
    seed = scen_seed if args.seed is None else args.seed
    df = detect_on_range(rcfg, cfg, seed, runs, residual=args.residual,
                         workers=getattr(args, "workers", None) or 1,
                         progress=False if args.json else None)
    return rcfg, seed, df


def scenario_detect(args) -> int:
    import numpy as np

    rcfg, seed, df = scenario_frame(args, 1)
    row = df.iloc[0]
    res = {"scenario": rcfg.name, "seed": int(seed), "residual": args.residual,
           "decision": args.decision, "false_alarms_per_hour": args.false_alarms_per_hour,
           "threshold": float(row["threshold"]),
           "onset_s": None if not np.isfinite(row["onset_s"]) else float(row["onset_s"]),
           "detected": bool(row["detected"]),
           "detection_time_s": None if not np.isfinite(row["detection_time_s"]) else float(row["detection_time_s"]),
           "delay_s": None if not np.isfinite(row["delay_s"]) else float(row["delay_s"]),
           "early_alarm": bool(row["early_alarm"]),
           "false_alarm_episodes": int(row["false_alarm_episodes"]),
           "vt_fps": rcfg.vt_fps, "alt_ft": rcfg.alt_ft}
    if args.json:
        emit_json(res)
        return 0
    print(f"fdi detect on the range: {rcfg.name!r}, seed {seed}, {args.residual} residual, "
          f"{args.decision} threshold {res['threshold']:.4g}")
    if res["onset_s"] is not None:
        print(f"  failure from {res['onset_s']:g} s: " + (
            f"detected at {res['detection_time_s']:.2f} s (delay {res['delay_s']:.2f} s)"
            if res["detected"] else "not detected"))
    print(f"  {res['false_alarm_episodes']} false alarm(s)"
          + (" before the failure" if res["onset_s"] is not None else ""))
    return 0


def scenario_study(args) -> int:
    from toolbox.fdi.thesis.range_runs import range_summary

    if args.resume is not None or args.out is not None or args.scheduler is not None:
        raise InputError("--out, --resume and --scheduler are not available with --scenario yet")
    if args.runs is None:
        raise InputError("--runs is required")
    if args.save is not None:
        check_table_path(args.save)
    rcfg, seed, df = scenario_frame(args, int(args.runs))
    if args.save is not None:
        write_table(df.set_index("run"), args.save)
    js = dict(range_summary(df), scenario=rcfg.name, seed=int(seed), residual=args.residual,
              decision=args.decision, threshold=float(df["threshold"].iloc[0]))
    if args.json:
        emit_json(js)
        return 0
    print(f"fdi study on the range: {rcfg.name!r}, {js['runs']} runs from seed {seed}, "
          f"{args.residual} residual, {args.decision} threshold {js['threshold']:.4g}")
    if "detection_rate" in js:
        print(f"  detected {100 * js['detection_rate']:.0f}% (95% lower bound "
              f"{100 * js['detection_rate_lower95']:.0f}%), median delay {js['median_delay_s']}")
    print(f"  false alarms: {js['false_alarms']} in {js['fault_free_hours']:.3f} fault-free "
          f"flight hours ({js['false_alarms_per_hour']:.3g} per hour, 95% upper bound "
          f"{js['false_alarms_per_hour_upper95']:.3g})")
    return 0
