"""``faultcast fdi calibrate --logs``, ``fdi detect --log`` and ``fdi benchmark --logs``:
the detectors on recorded flights (:mod:`toolbox.flightlog.fdi`; the format in
docs/flight_logs.md)."""
from __future__ import annotations

import sys

from toolbox.cli import emit_json
from toolbox.errors import InputError


def register_calibrate_command(fsub) -> None:
    """Add ``calibrate`` to the ``fdi`` subcommand group."""
    from toolbox.cli.flight import _finite
    from toolbox.flightlog.fdi import DEFAULT_LOG_DESIGN

    p = fsub.add_parser("calibrate", help="prepare a design on fault-free flight logs and "
                                          "write a calibration folder")
    p.add_argument("--logs", nargs="+", required=True, metavar="PATH",
                   help="fault-free logs: files (.csv, .parquet) or folders of them")
    p.add_argument("--design", default=None, metavar="NAME",
                   help=f"the design (default {DEFAULT_LOG_DESIGN}: the shipped design that "
                        "reads no surface position and scores best on the range)")
    p.add_argument("--false-alarms-per-hour", type=_finite, default=0.01,
                   help="the budget the design sets its thresholds for (> 0)")
    p.add_argument("--turbulence", choices=("none", "light", "moderate", "severe"),
                   default="moderate", help="the turbulence level the logs were flown in "
                                            "(stated: a log does not say it)")
    p.add_argument("--nominal-model", action="store_true",
                   help="keep the designer's model: no trim and control effectiveness "
                        "identified from the logs (for the designs that use them)")
    p.add_argument("--out", required=True, metavar="CAL", help="the calibration folder (new)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_calibrate)


def add_detect_log_flags(p) -> None:
    """``--log`` and ``--calibration`` on ``fdi detect``."""
    p.add_argument("--log", default=None, metavar="FILE",
                   help="detect on this flight log (with --calibration) instead of simulating")
    p.add_argument("--calibration", default=None, metavar="CAL",
                   help="the folder 'fdi calibrate' wrote (with --log or --logs)")


def _check_budget(x: float) -> None:
    import math

    if not (math.isfinite(x) and x > 0):
        raise InputError(f"--false-alarms-per-hour must be positive, got {x:g}")


def cmd_calibrate(args) -> int:
    from pathlib import Path

    from toolbox.flightlog.fdi import calibrate_logs, save_calibration
    from toolbox.flightlog.format import read_logs

    _check_budget(args.false_alarms_per_hour)
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"--out {args.out} exists and is not an empty folder; give a new one")
    if not out.parent.is_dir():
        raise InputError(f"--out {args.out}: folder {out.parent} does not exist")
    logs = read_logs(args.logs)
    cal = calibrate_logs(logs, args.design, args.false_alarms_per_hour, args.turbulence,
                         identify=not args.nominal_model)
    files = save_calibration(cal, args.out)
    js = dict(cal.settings(), out=str(args.out), files=files)
    if args.json:
        emit_json(js)
        return 0
    kn = cal.knowledge
    for l in logs:
        for note in l.notes:
            print(f"note: {note}", file=sys.stderr)
    hours = sum(l.duration_s for l in logs) / 3600.0
    print(f"fdi calibrate: design {cal.design_name} on {len(logs)} fault-free log(s), "
          f"{hours:.3f} flight hours at {kn.dt_s:g} s; trimmed at {kn.vt_fps:.1f} ft/s, "
          f"{kn.alt_ft:.0f} ft (alpha {cal.trim['alpha_deg']:.3f} deg, elevator "
          f"{cal.trim['elevator_deg']:.3f} deg, thrust {cal.trim['thrust_lbf']:.0f} lbf)"
          + ("; calibrated on the logs" if cal.calibrated else "") + f"; {cal.seconds:.1f} s")
    if cal.identification:
        ctl = {(r["input"], r["row"]): r for r in cal.identification["control"]}
        print("  identified from the logs (trim above), control power identified/nominal: "
              + ", ".join(f"{s} {ctl[(s, row)]['ratio']:.3f}" for s, row in
                          (("elevator", "dq/dt"), ("aileron", "dp/dt"), ("rudder", "dr/dt"))))
    print(f"  wrote {args.out}")
    return 0


def cmd_detect_log(args) -> int:
    from toolbox.flightlog.fdi import detect_log, load_calibration
    from toolbox.flightlog.format import read_log
    from toolbox.output import check_output_path, write_csv

    if args.calibration is None:
        raise InputError("--log needs --calibration CAL (the folder 'fdi calibrate' wrote)")
    for flag in ("fault", "scenario"):
        if getattr(args, flag, None) is not None:
            raise InputError(f"--log detects on a recorded flight: leave out --{flag}")
    # the per-sample table: --out CSV (or --save FILE where the flag goes by that name)
    out = getattr(args, "save", None) or getattr(args, "out", None)
    if out is not None:
        check_output_path(out)
    log = read_log(args.log)
    cal = load_calibration(args.calibration, log)
    res, frame = detect_log(log, cal, frame=out is not None)
    if out is not None:
        write_csv(frame, out, index=False)
        res["out"] = str(out)
    if args.json:
        emit_json(res)
        return 0
    for note in res["notes"]:
        print(f"note: {note}", file=sys.stderr)
    print(f"fdi detect: {res['log']} ({res['duration_s']:g} s) with design {res['design']} "
          f"at {res['false_alarms_per_hour_budget']:g} false alarms per hour")
    if res["alarms"]:
        print(f"  {res['alarms']} alarm(s), first at {res['first_alarm_s']:.2f} s: "
              + ", ".join(f"{t:.2f}" for t in res["alarm_starts_s"][:10])
              + (" ..." if res["alarms"] > 10 else ""))
        iso = res["isolated"] or "not isolated"
        est = res["estimate"]
        ivl = res["interval"]
        print(f"  isolated: {iso}" + (f", estimate {est:.3g}" if est is not None else "")
              + (f" [{ivl[0]:.3g}, {ivl[1]:.3g}]" if ivl else "")
              + (f" (runner-up {res['runner_up']})" if res["runner_up"] else ""))
    else:
        print("  no alarm")
    if "score" in res:
        sc = res["score"]
        print(f"  label {res['label']}: " + (f"detected after {sc['delay_s']:.2f} s"
                                              if sc["detected"] else "not detected")
              + f", {sc['false_alarms']} false alarm(s) before the onset")
    if out is not None:
        print(f"  wrote {out}", file=sys.stderr if str(out).startswith("/dev/") else sys.stdout)
    return 0


def cmd_benchmark_logs(args) -> int:
    from toolbox.flightlog.fdi import benchmark_logs, load_calibration
    from toolbox.flightlog.format import read_logs

    if args.calibration is None:
        raise InputError("--logs needs --calibration CAL (the folder 'fdi calibrate' wrote)")
    for flag, default in (("scenario", None), ("runs", None), ("designs", None)):
        if getattr(args, flag, default) is not None:
            raise InputError(f"--logs scores recorded flights: leave out --{flag}")
    logs = read_logs(args.logs)
    cal = load_calibration(args.calibration)
    js, _ = benchmark_logs(logs, cal)
    if args.json:
        emit_json(js)
        return 0
    row = js["designs"][cal.design_name]

    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    print(f"fdi benchmark on {js['runs']} logs ({js['flight_hours']:.3f} fault-free flight "
          f"hours), design {cal.design_name}:")
    print(f"  false alarms {f(row['false_alarms_per_hour'], '.3g')} per hour (95% upper "
          f"{f(row['false_alarms_per_hour_upper95'], '.3g')}); detected "
          f"{f(row['detection_rate'], '.3f')}, median delay {f(row['median_delay_s'], '.2f')} s;"
          f" isolation {f(row['isolation_accuracy'], '.3f')}")
    return 0
