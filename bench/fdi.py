"""FDI benchmark: the fault-free campaign that certifies a false-alarm rate.

Fault-free 30 s runs of the F-16 at the source's operating point, each simulated (RK4
at 0.01 s with input noise), filtered (Kalman innovations) and tested (windowed
chi-square, isolation after any alarm) through :func:`toolbox.fdi.pipeline.run_fdi_campaign` on
2 worker processes. Full mode runs 10,000 runs (the issue's target: within 3 minutes on
2 cores); ``--quick`` runs 300 and extrapolates the time for 10,000 (said so in the
output). Calibration is timed separately: a campaign needs it once.

``python -m bench.fdi [--json] [--quick]``. The machine is shared: compare ratios.
"""
from __future__ import annotations

import time

TARGET_RUNS = 10_000
TARGET_S = 180.0
QUICK_RUNS = 300
WORKERS = 2
SEED = 5001


def measure(quick: bool = False) -> dict:
    from toolbox.fdi.campaign import fault_free_specs
    from toolbox.fdi.summaries import false_alarm_summary
    from toolbox.fdi.pipeline import FDIConfig, calibrate, plant_for, run_fdi_campaign

    cfg = FDIConfig()
    t0 = time.perf_counter()
    plant_for(cfg)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    cal = calibrate(cfg)
    calibrate_s = time.perf_counter() - t0
    n = QUICK_RUNS if quick else TARGET_RUNS
    specs = fault_free_specs(SEED, n, cfg.duration_s, "kalman")
    t0 = time.perf_counter()
    df = run_fdi_campaign(cfg, cal, specs, workers=WORKERS, progress=False)
    campaign_s = time.perf_counter() - t0
    rate = n / campaign_s
    fa = false_alarm_summary(df)
    return {
        "runs": n,
        "workers": WORKERS,
        "campaign_s": campaign_s,
        "runs_per_s": rate,
        "time_for_10000_runs_s": campaign_s if n == TARGET_RUNS else TARGET_RUNS / rate,
        "time_for_10000_extrapolated": n != TARGET_RUNS,
        "target_s": TARGET_S,
        "meets_target": (TARGET_RUNS / rate) <= TARGET_S,
        "calibrate_s": calibrate_s,
        "plant_build_s": build_s,
        "residual": "kalman",
        "duration_s": cfg.duration_s,
        "false_alarms_per_hour": fa["false_alarms_per_hour"],
        "fa_per_hour_lo": fa["fa_per_hour_lo"],
        "fa_per_hour_hi": fa["fa_per_hour_hi"],
        "disjoint_exceed_fraction": fa["disjoint_exceed_fraction"],
        "disjoint_lo": fa["disjoint_lo"],
        "disjoint_hi": fa["disjoint_hi"],
        "pf": fa["pf"],
        "flight_hours": fa["flight_hours"],
    }


def describe(r: dict) -> None:
    ext = " (extrapolated from the quick run)" if r["time_for_10000_extrapolated"] else ""
    print(f"F-16 fault-free campaign, {r['residual']} innovations, {r['duration_s']:g} s runs, "
          f"{r['workers']} workers")
    print(f"  {r['runs']} runs in {r['campaign_s']:.1f} s = {r['runs_per_s']:.1f} runs/s")
    print(f"  10,000 runs: {r['time_for_10000_runs_s']:.1f} s{ext}; target {r['target_s']:.0f} s "
          f"({'met' if r['meets_target'] else 'NOT met'})")
    print(f"  calibration (once per campaign): {r['calibrate_s']:.1f} s; plant build "
          f"{r['plant_build_s']:.2f} s")
    print(f"  false alarms: {r['false_alarms_per_hour']:.1f} per flight hour "
          f"(95% {r['fa_per_hour_lo']:.1f}..{r['fa_per_hour_hi']:.1f}) over "
          f"{r['flight_hours']:.1f} h; non-overlapping windows above the threshold "
          f"{r['disjoint_exceed_fraction']:.2e} (95% {r['disjoint_lo']:.2e}..{r['disjoint_hi']:.2e}, "
          f"Pf {r['pf']:g})")


def main(argv=None) -> int:
    from bench import bench_main

    return bench_main(measure, describe, "python -m bench.fdi", __doc__, argv)


if __name__ == "__main__":
    raise SystemExit(main())
