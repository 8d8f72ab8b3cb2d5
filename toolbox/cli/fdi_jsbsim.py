"""``faultcast fdi benchmark --truth jsbsim``: the scoreboard on JSBSim's F-16
(:mod:`toolbox.flightlog.jsbsim_bench`)."""
from __future__ import annotations

from toolbox.cli import emit_json
from toolbox.errors import InputError


def cmd_benchmark_jsbsim(args) -> int:
    import json
    from pathlib import Path

    from toolbox.cli.fdi_bench import _names, campaign_from_args
    from toolbox.flight.jsbsim_truth import jsbsim_available
    from toolbox.flightlog.jsbsim_bench import DEFAULT_CALIBRATION_RUNS, run_jsbsim_benchmark
    from toolbox.output import write_csv, write_text

    why = jsbsim_available()
    if why is not None:
        raise InputError(f"--truth jsbsim: {why}")
    if args.out is not None and Path(args.out).exists() and not Path(args.out).is_dir():
        raise InputError(f"--out {args.out} is a file; give a folder")
    from argparse import Namespace
    from dataclasses import replace

    campaign = campaign_from_args(Namespace(**dict(vars(args), truth=None)))
    if getattr(campaign, "sensor_faulted_runs", 0):
        # sensor failures are not flown on JSBSim: the campaign's actuator runs only
        campaign = replace(campaign, sensor_faulted_runs=0)
    names = None if args.designs is None else _names(args.designs)
    cal_runs = getattr(args, "calibration_runs", None) or DEFAULT_CALIBRATION_RUNS
    progress = False if (args.json or args.no_progress) else None
    js, scores = run_jsbsim_benchmark(campaign, names, false_alarms_per_hour=args.false_alarms_per_hour,
                                      calibration_runs=cal_runs, workers=args.workers,
                                      progress=progress)
    if args.out is not None:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_csv(scores, str(out / "runs.csv"), index=False)
        write_text(json.dumps(js, indent=2) + "\n", str(out / "benchmark.json"))
        js["files"] = {"runs": str(out / "runs.csv"), "json": str(out / "benchmark.json")}
    if args.json:
        emit_json(js)
        return 0

    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    print(f"fdi benchmark on JSBSim's F-16 (its own FCS): {campaign.runs} runs "
          f"({campaign.fault_free_runs} fault-free, {campaign.faulted_runs} faulted), designs "
          f"calibrated on {js['calibration_runs']} fault-free JSBSim flights "
          f"({js['calibration_flight_hours']:.2f} h); {js['flight_hours']:.2f} fault-free "
          f"flight hours scored; {js['elapsed_s']:.0f} s")
    print(f"{'design':<14} {'FA/h':>8} {'FA/h up95':>9} {'det':>6} {'med s':>6} {'iso':>6}")
    for n, r in js["designs"].items():
        print(f"{n:<14} {f(r['false_alarms_per_hour'], '8.2f')} "
              f"{f(r['false_alarms_per_hour_upper95'], '9.2f')} {f(r['detection_rate'], '6.3f')} "
              f"{f(r['median_delay_s'], '6.2f')} {f(r['isolation_accuracy'], '6.3f')}")
    for k, v in js.get("files", {}).items():
        print(f"  wrote {v}")
    return 0
