"""FDI benchmark: the fault-free campaign that certifies a false-alarm rate.

Fault-free 30 s runs of the F-16 at the source's operating point, each simulated (RK4
at 0.01 s with input noise), filtered (Kalman innovations) and tested (windowed
chi-square, isolation after any alarm) through :func:`toolbox.fdi.thesis.pipeline.run_fdi_campaign` on
2 worker processes. Full mode runs 10,000 runs (target: within 3 minutes on
2 cores); ``--quick`` runs 300 and extrapolates the time for 10,000 (said so in the
output). Calibration is timed separately: a campaign needs it once.

Then the FDI scoreboard (``faultcast fdi benchmark``): the default benchmark campaign
(:mod:`toolbox.fdi.benchmark`, 4,880 runs, every available design) on 2 workers, timed
against a target of 5 minutes; its scoreboard joins the figures. ``--quick`` flies 16
runs of it in one process three times and projects the full campaign's wall time on 2
workers from the cost per run (perfect scaling assumed; said so), quoting the medians;
the EKF baseline's filter is timed batched against the per-run loop it replaced.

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
    from toolbox.fdi.thesis.campaign import fault_free_specs
    from toolbox.fdi.thesis.summaries import false_alarm_summary
    from toolbox.fdi.thesis.pipeline import FDIConfig, calibrate, plant_for, run_fdi_campaign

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
        **measure_benchmark(quick),
    }


BENCHMARK_TARGET_S = 300.0
BENCHMARK_QUICK_RUNS = 16
#: quick mode: the projection repeated, the medians quoted (the machine is shared)
BENCHMARK_REPEATS = 3


def _ekf_costs(res, repeats: int) -> dict:
    """The EKF baseline's filter per run: batched in one compiled call against the
    per-run loop with CasADi's whole-substep differentiation (the implementation it
    replaces), on one block of the campaign; medians of ``repeats``."""
    import statistics

    import numpy as np

    from toolbox.fdi.benchmark.runner import _knowledge, _prepared_design, fly_block
    from toolbox.fdi.residuals.ekf import ExtendedKalman
    from toolbox.flight.range import select_measurements

    c = res.campaign
    d = _prepared_design("ekf", res.budget, _knowledge(c.rcfg))
    batch, _, _ = fly_block(c, list(range(min(8, c.runs))))
    e = d.every
    Y = select_measurements(batch.measurements, ("phi", "theta", "psi", "p", "q", "r"), every=e)
    cmd = np.asarray(batch.commands, float)
    n = min(cmd.shape[1] // e, Y.shape[1], int(np.min(batch.valid_samples(e))))
    U = cmd[:, :n * e].reshape(cmd.shape[0], n, e, 4).mean(axis=2)
    Y = Y[:, :n]
    old = ExtendedKalman(d.plant.op, d.ekf.sensors, noise=d.cfg.noise, compiled=True,
                         tables_once=False)
    batched, loop = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        d.ekf.run_batch(Y, U)
        batched.append((time.perf_counter() - t0) / Y.shape[0])
        t0 = time.perf_counter()
        for i in range(Y.shape[0]):
            old.run(Y[i], U[i])
        loop.append((time.perf_counter() - t0) / Y.shape[0])
    b, lp = statistics.median(batched), statistics.median(loop)
    return {"ekf_batched_s_per_run": b, "ekf_loop_s_per_run": lp, "ekf_speedup": lp / b,
            "ekf_samples_per_run": int(n)}


def _transfer_bytes(res) -> dict:
    """What one block of runs sends to a local worker (pickled) and what the calibrated
    designs weigh (sent once per worker)."""
    return {"benchmark_block_job_bytes": int(res.block_job_bytes),
            "benchmark_calibrated_design_bytes": int(sum(res.shipped_bytes.values()))}


def measure_benchmark(quick: bool = False) -> dict:
    """The default FDI benchmark's wall time and scoreboard (see the module docstring)."""
    import os
    import statistics

    from toolbox.fdi.benchmark.campaign import default_campaign
    from toolbox.fdi.benchmark.costs import SETUP_PREFIX, per_run_ms, projected_wall_s
    from toolbox.fdi.benchmark.report import benchmark_json
    from toolbox.fdi.benchmark.runner import run_benchmark

    full = default_campaign()
    c = full.scaled(BENCHMARK_QUICK_RUNS) if quick else full
    reps = BENCHMARK_REPEATS if quick else 1
    runs_, walls, per_design, fly = [], [], {}, []
    stage_ms: dict = {}
    for _ in range(reps):     # designs are prepared once per process: repeats cost runs only
        res = run_benchmark(c, None, workers=1 if quick else WORKERS, progress=False)
        runs_.append(res)
        walls.append(res.elapsed_s if not quick else res.projected_wall_s(full.runs, WORKERS))
        for n, v in res.design_seconds.items():
            per_design.setdefault(n, []).append(v / c.runs)
        fly.append(res.fly_s / c.runs)
        for k, v in per_run_ms(res.stage_cpu_s, c.runs).items():
            stage_ms.setdefault(k, []).append(v)
    res = runs_[0]
    js = benchmark_json(res)
    wall = statistics.median(walls)
    # the set-up as the first repeat paid it (designs prepared; later repeats reuse them)
    setup_cpu = {k: v for k, v in res.stage_cpu_s.items() if k.startswith(SETUP_PREFIX)}
    run_ms = {k: statistics.median(v) for k, v in stage_ms.items()}
    # on a local pool of WORKERS > 1 the calibration runs beside the blocks
    cpu_wall = projected_wall_s({**setup_cpu, **{k: v * c.runs / 1e3 for k, v in run_ms.items()}},
                                c.runs, full.runs, WORKERS, overlapped=WORKERS > 1)
    out = {"benchmark_runs": c.runs, "benchmark_wall_s": res.elapsed_s,
           "benchmark_full_runs": full.runs, "benchmark_wall_full_s": wall,
           "benchmark_wall_full_s_repeats": walls, "benchmark_repeats": reps,
           "benchmark_wall_extrapolated": bool(quick), "benchmark_target_s": BENCHMARK_TARGET_S,
           "benchmark_meets_target": wall <= BENCHMARK_TARGET_S,
           "benchmark_workers": WORKERS, "benchmark_load_1min": os.getloadavg()[0],
           "benchmark_design_s_per_run": {n: statistics.median(v)
                                          for n, v in per_design.items()},
           "benchmark_fly_s_per_run": statistics.median(fly),
           "benchmark_setup_s": res.setup_s,
           # where the time goes, in CPU time (the machine is shared; see the docstring)
           "benchmark_stage_cpu_ms_per_run": run_ms,
           "benchmark_per_run_cpu_ms": sum(run_ms.values()),
           "benchmark_setup_stage_cpu_s": setup_cpu,
           "benchmark_setup_cpu_s": sum(setup_cpu.values()),
           "benchmark_wall_full_cpu_s": cpu_wall,
           "benchmark_meets_target_cpu": cpu_wall <= BENCHMARK_TARGET_S,
           **_transfer_bytes(res),
           "scoreboard": {"flight_hours": js["flight_hours"], "runs": js["runs"],
                          "designs": {n: {k: d[k] for k in (
                              "false_alarms_per_hour", "false_alarms_per_hour_upper95",
                              "detection_rate", "median_delay_s", "p95_delay_s",
                              "isolation_accuracy", "isolation_accuracy_lower95",
                              "estimate_error_median")} for n, d in js["designs"].items()},
                          "targets_met": js["targets_met"]}}
    if "ekf" in res.designs:
        out.update(_ekf_costs(res, reps))
    return out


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
    ext = (" (projected from the quick run's cost per run)" if r["benchmark_wall_extrapolated"]
           else "")
    print(f"FDI benchmark (default campaign, {r['benchmark_full_runs']} runs, {r['benchmark_workers']} "
          f"workers): {r['benchmark_wall_full_s']:.0f} s{ext}; target {r['benchmark_target_s']:.0f} s "
          f"({'met' if r['benchmark_meets_target'] else 'NOT met'}); load {r['benchmark_load_1min']:.2f}")
    med = f"medians of {r['benchmark_repeats']} repeats" if r["benchmark_repeats"] > 1 else "one run"
    print(f"  per run ({med}): flying {r['benchmark_fly_s_per_run']:.3f} s; diagnose: "
          + ", ".join(f"{n} {v:.3f}" for n, v in r["benchmark_design_s_per_run"].items())
          + (f"; projections {', '.join(f'{w:.0f}' for w in r['benchmark_wall_full_s_repeats'])} s"
             if r["benchmark_repeats"] > 1 else ""))
    sm = r["benchmark_stage_cpu_ms_per_run"]
    print(f"  CPU per run {r['benchmark_per_run_cpu_ms']:.1f} ms ({med}): "
          + ", ".join(f"{k} {v:.1f}" for k, v in sm.items()))
    print(f"  set-up CPU {r['benchmark_setup_cpu_s']:.1f} s: "
          + ", ".join(f"{k[len('setup:'):]} {v:.1f}" for k, v in
                      r["benchmark_setup_stage_cpu_s"].items() if v >= 0.05))
    print(f"  projected from CPU time on {r['benchmark_workers']} idle cores: "
          f"{r['benchmark_wall_full_cpu_s']:.0f} s for {r['benchmark_full_runs']} runs; target "
          f"{r['benchmark_target_s']:.0f} s ({'met' if r['benchmark_meets_target_cpu'] else 'NOT met'})")
    print(f"  sent to a worker: {r['benchmark_block_job_bytes']} bytes per block of runs, "
          f"{r['benchmark_calibrated_design_bytes'] / 1e6:.1f} MB of calibrated designs once")
    if "ekf_speedup" in r:
        print(f"  EKF filter per run ({r['ekf_samples_per_run']} samples): batched in one compiled "
              f"call {r['ekf_batched_s_per_run'] * 1e3:.0f} ms, the per-run loop it replaces "
              f"{r['ekf_loop_s_per_run'] * 1e3:.0f} ms ({r['ekf_speedup']:.1f}x; median)")
    sb = r["scoreboard"]
    print(f"  scoreboard over {sb['flight_hours']:.2f} fault-free flight hours, {sb['runs']} runs:")
    for n, d in sb["designs"].items():
        def f(v, fmt=".3g"):
            return "-" if v is None else format(v, fmt)
        print(f"    {n:<8} FA/h {f(d['false_alarms_per_hour'])} (up95 {f(d['false_alarms_per_hour_upper95'])}), "
              f"detected {f(d['detection_rate'])}, delay median {f(d['median_delay_s'])} s p95 "
              f"{f(d['p95_delay_s'])} s, isolation {f(d['isolation_accuracy'])} (lo95 "
              f"{f(d['isolation_accuracy_lower95'])}), estimate error {f(d['estimate_error_median'])}; "
              f"targets {'met' if sb['targets_met'][n] else 'missed'}")


def main(argv=None) -> int:
    from bench import bench_main

    return bench_main(measure, describe, "python -m bench.fdi", __doc__, argv)


if __name__ == "__main__":
    raise SystemExit(main())
