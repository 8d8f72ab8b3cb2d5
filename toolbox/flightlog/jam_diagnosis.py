"""Why a design misses jams on JSBSim: the injected jam against JSBSim's FCS, and its
effect on the design's statistics against the calibrated thresholds.

``python -m toolbox.flightlog.jam_diagnosis [--calibration-runs N] [--runs N] [--seed S]
[--offset-deg D] [--calibration CAL] [--save CSV]`` calibrates ``augmented_kf`` on ``N`` fault-free JSBSim
flights of the benchmark's scenario (as :func:`toolbox.flightlog.jsbsim_bench.calibrate_on_jsbsim`
does: the model identified from the logs), then flies ``--runs`` jams of ``--offset-deg``
per surface (onsets drawn from the campaign's window, alternating signs, from a seed of
their own) and, for each, the same flight without the failure (the same seed: the same
turbulence and sensor draws). Per jam it prints:

* the injection: how far the held surface sits from the position JSBSim's FCS computes
  at each step of the faulted flight (the ``intended`` position: what the aerodynamics
  would read without the failure), its mean over the first second and its value 0.1 s
  and 1 s after onset; and the largest body-rate difference from the fault-free twin
  over that second (what the jam does to the aircraft);
* the statistics: each window's largest value in the 0.5 s and the 2 s after onset,
  the twin's over the same 2 s, and the calibrated thresholds and floors (the largest
  value of the calibration flights);
* the design's own prediction: the window statistic a 2-deg surface step adds by the
  model's signatures (``step_energy`` of the calibration's chosen candidate).

It flies no fault into the calibration and changes nothing: it measures.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from typing import Dict, List

import numpy as np

__all__ = ["jam_offsets", "diagnose_jams"]


def jam_offsets(run, surface_index: int, onset_s: float, horizon_s: float = 1.0) -> Dict:
    """How far a JSBSim run's held surface sits from the position JSBSim's FCS computed
    (:attr:`JSBSimRun.intended`, textbook deg) over ``horizon_s`` after onset: the mean
    absolute distance, and the signed distance 0.1 s and ``horizon_s`` after onset."""
    dt = float(run.config.dt_s)
    k0 = int(round(onset_s / dt))
    k1 = min(k0 + int(round(horizon_s / dt)), len(run.time_s))
    if k1 <= k0:
        return {"mean_abs_deg": np.nan, "at_0_1s_deg": np.nan, "at_end_deg": np.nan}
    d = run.positions[k0:k1, surface_index] - run.intended[k0:k1, surface_index]
    return {"mean_abs_deg": float(np.abs(d).mean()),
            "at_0_1s_deg": float(d[min(int(round(0.1 / dt)), d.size - 1)]),
            "at_end_deg": float(d[-1])}


def diagnose_jams(calibration_runs: int = 60, runs: int = 6, seed: int = 5,
                  offset_deg: float = 2.0, workers: int = 2, calibration=None) -> tuple:
    """``(rows, summary)``: one row per flown jam (see the module docstring) and the
    calibration's figures; ``calibration``: a calibration folder of ``augmented_kf``
    already written (``fdi calibrate --logs`` on fault-free JSBSim logs) instead of
    calibrating here."""
    from toolbox.fdi.benchmark.campaign import default_campaign
    from toolbox.flight.failures import SURFACES, ActuatorFailure
    from toolbox.flight.jsbsim_truth import fly_jsbsim
    from toolbox.flightlog.fdi import logs_batch
    from toolbox.flightlog.format import read_log
    from toolbox.flightlog.jsbsim_bench import calibrate_on_jsbsim

    base = default_campaign()
    if hasattr(base, "sensor_faulted_runs"):
        base = replace(base, sensor_faulted_runs=0)
    t0 = time.perf_counter()
    if calibration is not None:
        from toolbox.errors import InputError
        from toolbox.flightlog.fdi import load_calibration

        cal = load_calibration(str(calibration))
        if cal.design_name != "augmented_kf" or not cal.calibrated:
            raise InputError(f"--calibration {calibration}: a calibrated augmented_kf, not "
                             f"{'an uncalibrated ' if not cal.calibrated else ''}"
                             f"{cal.design_name}")
        calibration_runs = len(cal.logs)
        hours = sum(float(l.get("rows", 0)) for l in cal.logs) * cal.knowledge.dt_s / 3600.0
    else:
        cals, hours = calibrate_on_jsbsim(base, ["augmented_kf"], 0.01, int(calibration_runs),
                                          workers=workers, progress=False)
        cal = cals["augmented_kf"]
    d, kn = cal.design, cal.knowledge
    thr, floors = tuple(d.thresholds), tuple(d.floors)
    chosen = [c for c in d.calibration.candidates
              if c["disturbance_scale"] == d.calibration.disturbance_scale
              and c["manoeuvre_scale"] == d.calibration.manoeuvre_scale][0]
    summary = {"calibration_runs": int(calibration_runs), "calibration_hours": hours,
               "calibration_s": time.perf_counter() - t0,
               "windows_s": [N * d.view.dt_s for N in d.windows], "thresholds": list(thr),
               "floors": list(floors), "short_window_dof": d.window_dof,
               "mean_statistic": chosen["mean_statistic"],
               "step_energy_2deg": chosen["step_energy"],
               "tails": [{"shape": t.shape, "scale": t.scale, "base_level": t.base_level}
                         for t in d.tails]}
    cfg = replace(base.rcfg, actuator_failures=(), sensor_failures=())
    rng = np.random.default_rng(int(seed))
    dt = float(cfg.dt_s)
    rows: List[Dict] = []
    for j, s in enumerate(SURFACES):
        for i in range(int(runs)):
            onset = round(float(rng.uniform(*base.onset_s)) / dt) * dt
            sign = 1.0 if i % 2 else -1.0
            f = ActuatorFailure("jam", (s,), onset_s=onset, offset_deg=offset_deg * sign)
            index = 1000 + 100 * j + i
            faulted = fly_jsbsim(cfg, int(seed), index, failures=(f,))
            twin = fly_jsbsim(cfg, int(seed), index, failures=())
            row = dict(surface=s, onset_s=onset, offset_deg=offset_deg * sign,
                       **{f"offset_{k}": v for k, v in jam_offsets(faulted, j, onset).items()})
            k0 = int(round(onset / dt))
            n = min(len(faulted.time_s), len(twin.time_s), k0 + 100)
            row["max_rate_change_dps"] = float(np.degrees(np.abs(
                faulted.truth[k0:n, :3] - twin.truth[k0:n, :3])).max()) if n > k0 else np.nan
            logs = [read_log(r.to_log(extras=False), f"jam diagnosis {s} {i}")
                    for r in (faulted, twin)]
            sts, _ = d.statistics(logs_batch(logs, kn))
            for w, (st, N) in enumerate(zip(sts, d.windows)):
                name = f"{N * dt:g}s"
                for span, lab in ((50, "0.5s"), (200, "2s")):
                    seg = st[0, k0:k0 + span]
                    row[f"stat_{name}_max_{lab}"] = (float(np.nanmax(seg))
                                                      if np.isfinite(seg).any() else np.nan)
                seg = st[1, k0:k0 + 200]
                row[f"twin_{name}_max_2s"] = (float(np.nanmax(seg))
                                              if np.isfinite(seg).any() else np.nan)
                row[f"threshold_{name}"] = thr[w]
                row[f"floor_{name}"] = floors[w]
            rows.append(row)
    return rows, summary


def main(argv=None) -> int:
    from toolbox.errors import InputError
    from toolbox.flight.jsbsim_truth import jsbsim_available

    p = argparse.ArgumentParser(prog="python -m toolbox.flightlog.jam_diagnosis",
                                description=__doc__.split("\n")[0])
    p.add_argument("--calibration-runs", type=int, default=60)
    p.add_argument("--runs", type=int, default=6, help="jams per surface")
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--offset-deg", type=float, default=2.0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--calibration", default=None,
                   help="a calibration folder of augmented_kf instead of calibrating")
    p.add_argument("--save", default=None, help="the rows as CSV")
    a = p.parse_args(argv)
    why = jsbsim_available()
    if why is not None:
        print(f"jam_diagnosis: {why}", file=sys.stderr)
        return 2
    try:
        rows, sm = diagnose_jams(a.calibration_runs, a.runs, a.seed, a.offset_deg, a.workers,
                                a.calibration)
    except InputError as exc:
        print(f"jam_diagnosis: {exc}", file=sys.stderr)
        return 2
    import pandas as pd

    df = pd.DataFrame(rows)
    print(f"augmented_kf calibrated on {sm['calibration_runs']} fault-free JSBSim flights "
          f"({sm['calibration_hours']:.2f} h, {sm['calibration_s']:.0f} s)")
    for w, name in enumerate(sm["windows_s"]):
        t = sm["tails"][w]
        print(f"  window {name:g} s: threshold {sm['thresholds'][w]:.4g}, calibration flights' "
              f"largest {sm['floors'][w]:.4g} (tail shape {t['shape']:.3f}, scale "
              f"{t['scale']:.4g}, base {t['base_level']:.4g})")
    print(f"  short window: {sm['short_window_dof']} dof, fault-free mean "
          f"{sm['mean_statistic']:.4g}; a 2-deg surface step adds {sm['step_energy_2deg']:.3g} "
          "by the model's own signatures")
    with pd.option_context("display.width", 250, "display.max_columns", 40):
        print(df.round(2).to_string(index=False))
    for w, name in enumerate(sm["windows_s"]):
        c = f"stat_{name:g}s_max_2s"
        print(f"  window {name:g} s, within 2 s of onset: above the threshold "
              f"{int((df[c] > sm['thresholds'][w]).sum())} of {len(df)}, above the calibration "
              f"flights' largest {int((df[c] > sm['floors'][w]).sum())} of {len(df)}")
    print(f"  jams whose surface sat on average under {abs(a.offset_deg):g} deg from JSBSim's "
          f"FCS position over their first second: "
          f"{int((df['offset_mean_abs_deg'] < abs(a.offset_deg)).sum())} of {len(df)}")
    if a.save:
        from toolbox.output import write_csv

        write_csv(df, a.save, "--save")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
