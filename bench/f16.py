"""F-16 benchmark: RK4 throughput (single run and batch), trim time, and the flight test
range's closed loop (lo-fi, and hi-fi when the hi-fi model is present).

``python -m bench.f16 [--json] [--quick]``. Figures are medians over repeats; on a
shared machine compare ratios rather than single numbers. The closed-loop batches
are also given per CPU-second of the process (``time.process_time``: the work runs in
it, single-threaded), which other jobs on the machine disturb much less than the wall
clock: ``*_steps_per_cpu_s`` beside the wall-clock ``*_steps_per_s_per_core``.
"""
from __future__ import annotations

import os
import time

import numpy as np


def _median_time(fn, repeats: int) -> float:
    return _median_times(fn, repeats)[0]


def _median_times(fn, repeats: int):
    """Median wall-clock and CPU (this process) seconds of ``fn()`` over ``repeats``."""
    ts, cs = [], []
    for _ in range(repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    return float(np.median(ts)), float(np.median(cs))


def measure(quick: bool = False) -> dict:
    from models.f16 import NO_FAULT
    from toolbox.flight.simulate import get_simulator, simulate
    from toolbox.flight.trim import trim

    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    sim = get_simulator()
    build_s = time.perf_counter() - t0
    op = trim(500.0, 15000.0)
    trim_s = _median_time(lambda: trim(500.0, 15000.0), 5 if quick else 21)
    dt, dur = 0.01, 30.0
    n = int(round(dur / dt))
    single_s = _median_time(lambda: simulate(op, dur, dt), 3 if quick else 11)
    states_only_s = _median_time(
        lambda: sim.states(op.z, np.tile(op.u, (n, 1)), None, dt), 3 if quick else 11)
    from toolbox.flight.simulate import Simulator

    interp = Simulator(op.model, compiled=False)
    interpreted_s = _median_time(
        lambda: interp.states(op.z, np.tile(op.u, (n, 1)), None, dt), 3 if quick else 5)
    runs = 100 if quick else 1000
    block = 100
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 0.05, (block, n, 4))
    cmd = op.u + noise
    flt = np.broadcast_to(NO_FAULT, (block, n, 12))
    sim.states_batch(op.z, cmd[:2], flt[:2], dt)  # warm-up
    c0 = time.process_time()
    t0 = time.perf_counter()
    for _ in range(runs // block):
        sim.states_batch(op.z, cmd, flt, dt)
    batch_s = time.perf_counter() - t0
    batch_cpu = time.process_time() - c0
    closed = measure_closed_loop(quick)
    if hifi_available():
        closed.update(measure_closed_loop(quick, aero="hifi"))
    return {
        **closed,
        "single_run_s": single_s,
        "single_run_states_only_s": states_only_s,
        "interpreted_single_run_states_only_s": interpreted_s,
        "single_run_steps_per_s": n / single_s,
        "batch_runs": runs,
        "batch_s": batch_s,
        "batch_steps_per_s_per_core": runs * n / batch_s,
        "batch_steps_per_cpu_s": runs * n / batch_cpu,
        "trim_s": trim_s,
        "compiled": bool(sim.compiled),
        "build_s": build_s,
        "dt_s": dt,
        "duration_s": dur,
        # the machine's 1-minute load average before and after (2 cores: above ~1, other
        # jobs share the cores and the wall-clock figures drop)
        "load_avg_1min_start": load0,
        "load_avg_1min_end": os.getloadavg()[0],
    }


def hifi_available() -> bool:
    from toolbox.errors import InputError
    from toolbox.flight.range import aircraft_model

    try:
        aircraft_model("hifi")
    except InputError:
        return False
    return True


def measure_closed_loop(quick: bool = False, aero: str = "lofi") -> dict:
    """The range's closed loop (true aircraft, FCS designed on the same aerodynamics,
    sensors, moderate turbulence, the default uncertainty; hi-fi with its dynamic
    leading-edge flap): one 30 s run end to end, and a batch in steps/s/core.

    ``*_closed_loop_batch_*`` and ``*_records_batch_*`` time the compiled flight alone,
    on inputs built beforehand; ``*_closed_loop_end_to_end_*`` time what a campaign
    does for each run (build its inputs - turbulence, uncertainty, sensor draws - fly it
    and keep its record; :func:`toolbox.flight.range.simulate_scenario_batch`), with
    ``*_inputs_share_of_end_to_end`` the share the inputs take."""
    from toolbox.flight.range import RangeConfig, fly, prepare
    from toolbox.flight.turbulence import Turbulence

    cfg = RangeConfig(duration_s=30.0, aero=aero, design_aero=aero,
                      turbulence=Turbulence("moderate"))
    t0 = time.perf_counter()
    prep = prepare(cfg)
    prep_s = time.perf_counter() - t0
    single_s = _median_time(lambda: fly(cfg, 1, prepared=prep), 3 if quick else 11)
    block = 32 if quick else 64
    parts = [prep.run_inputs(0, i) for i in range(block)]
    X0 = np.stack([p[0] for p in parts])
    U = np.stack([p[1] for p in parts])
    P = np.stack([p[2] for p in parts])
    sim = prep.sim
    sim.run_batch(X0[:2], U[:2], P[:2])            # warm-up
    n = U.shape[1]
    reps = 1 if quick else 5
    sim.run_batch(X0, U, P)
    # the batch as before: the 4 light records and every state kept
    batch_s, batch_cpu = _median_times(lambda: sim.run_batch(X0, U, P), reps)
    # the range's campaign batch: the full records, the states not kept
    rec_s, rec_cpu = _median_times(
        lambda: sim.run_batch(X0, U, P, full=True, keep_states=False), reps)
    states_s = _median_time(lambda: sim.run(X0[0], U[0], P[0], full=False), 3 if quick else 11)
    # end to end as a campaign flies it: each run's inputs (turbulence, uncertainty and
    # sensor draws), the flight and the record, blocks of 8 runs in this process
    from toolbox.flight.range import simulate_scenario_batch

    inputs_s, _ = _median_times(lambda: [prep.run_inputs(0, i) for i in range(block)], reps)
    simulate_scenario_batch(cfg, 0, 2, workers=1, block=2, progress=False)   # warm-up
    e2e_s, e2e_cpu = _median_times(
        lambda: simulate_scenario_batch(cfg, 0, block, workers=1, block=8, progress=False), reps)
    return {f"{aero}_closed_loop_single_run_s": single_s,
            f"{aero}_closed_loop_end_to_end_steps_per_s_per_core": block * n / e2e_s,
            f"{aero}_closed_loop_end_to_end_steps_per_cpu_s": block * n / e2e_cpu,
            f"{aero}_closed_loop_inputs_share_of_end_to_end": inputs_s / e2e_s,
            f"{aero}_closed_loop_single_run_steps_only_s": states_s,
            f"{aero}_closed_loop_batch_runs": block,
            f"{aero}_closed_loop_batch_steps_per_s_per_core": block * n / batch_s,
            f"{aero}_closed_loop_batch_steps_per_cpu_s": block * n / batch_cpu,
            f"{aero}_closed_loop_records_batch_steps_per_s_per_core": block * n / rec_s,
            f"{aero}_closed_loop_records_batch_steps_per_cpu_s": block * n / rec_cpu,
            f"{aero}_closed_loop_prepare_s": prep_s,
            "closed_loop_compiled": bool(sim.compiled)}


def describe(r: dict) -> None:
    print(f"F-16 lo-fi, RK4 dt {r['dt_s']} s, actuators on, compiled C: {r['compiled']}")
    print(f"  single 30 s run (with outputs): {r['single_run_s'] * 1e3:8.2f} ms "
          f"({r['single_run_steps_per_s']:.3g} steps/s; target 15 ms)")
    print(f"  single 30 s run (states only):  {r['single_run_states_only_s'] * 1e3:8.2f} ms; "
          f"interpreted (no C compiler): {r['interpreted_single_run_states_only_s'] * 1e3:.2f} ms")
    print(f"  batch of {r['batch_runs']} runs, one core: {r['batch_s']:.2f} s = "
          f"{r['batch_steps_per_s_per_core']:.3g} steps/s/core (target 3e5), "
          f"{r['batch_steps_per_cpu_s']:.3g} per CPU-second")
    print(f"  wings-level trim: {r['trim_s'] * 1e3:.1f} ms (target 50 ms)")
    for aero in ("hifi", "lofi"):
        k = f"{aero}_closed_loop_batch_steps_per_s_per_core"
        if k in r:
            print(f"F-16 {aero} closed loop (FCS, sensors, moderate turbulence, uncertainty), "
                  f"compiled C: {r['closed_loop_compiled']}")
            print(f"  single 30 s run (inputs, run, record): "
                  f"{r[f'{aero}_closed_loop_single_run_s'] * 1e3:8.2f} ms; run only "
                  f"{r[f'{aero}_closed_loop_single_run_steps_only_s'] * 1e3:.2f} ms")
            print(f"  batch of {r[f'{aero}_closed_loop_batch_runs']} runs, one core: "
                  f"{r[k]:.3g} steps/s/core (target 3e5), "
                  f"{r[f'{aero}_closed_loop_batch_steps_per_cpu_s']:.3g} steps per CPU-second; "
                  f"beside the lo-fi open loop {r['batch_steps_per_s_per_core']:.3g}")
            print(f"  end to end (inputs, flight and record, as a campaign): "
                  f"{r[f'{aero}_closed_loop_end_to_end_steps_per_s_per_core']:.3g} steps/s/core, "
                  f"{r[f'{aero}_closed_loop_end_to_end_steps_per_cpu_s']:.3g} per CPU-second "
                  f"(the inputs {r[f'{aero}_closed_loop_inputs_share_of_end_to_end']:.0%} of it)")
            print(f"  the range's campaign batch (all 45 records, states not kept): "
                  f"{r[f'{aero}_closed_loop_records_batch_steps_per_s_per_core']:.3g} "
                  f"steps/s/core, "
                  f"{r[f'{aero}_closed_loop_records_batch_steps_per_cpu_s']:.3g} per CPU-second")
    print(f"  build + compile (cached): {r['build_s']:.2f} s")
    print(f"machine load (1-minute average) {r['load_avg_1min_start']:.2f} at the start, "
          f"{r['load_avg_1min_end']:.2f} at the end")


def main(argv=None) -> int:
    from bench import bench_main

    return bench_main(measure, describe, "python -m bench.f16", __doc__, argv)


if __name__ == "__main__":
    raise SystemExit(main())
