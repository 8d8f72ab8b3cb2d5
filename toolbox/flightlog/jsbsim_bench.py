"""The FDI scoreboard on JSBSim's F-16 (``faultcast fdi benchmark --truth jsbsim``).

Every design sees JSBSim's flights as flight logs (:mod:`toolbox.flightlog.format`) and
nothing else:

1. calibration: ``calibration_runs`` fault-free JSBSim flights of the campaign's scenario
   (seed ``campaign.seed +`` :data:`~toolbox.fdi.benchmark.runner.CALIBRATION_STREAM`,
   never a scored run; 240 flights of 30 s are 2 flight hours), each design calibrated on
   them through :func:`toolbox.flightlog.fdi.calibrate_logs` (the designer's knowledge at
   the logs' trimmed flight condition; fault-free logs only);
2. scoring: the campaign's runs flown on JSBSim with the campaign's drawn actuator
   failures (:func:`~toolbox.fdi.benchmark.campaign.draw_fault`), scored as labelled logs
   (:func:`toolbox.flightlog.fdi.score_logs`).

Blocks of runs spread over ``workers`` processes; the numbers do not depend on them (a
run's draws depend on the seed and its index, every run gets a fresh JSBSim executive).
"""
from __future__ import annotations

import pickle
import time
from typing import Dict, List, Optional, Sequence

import numpy as np
import pandas as pd

from toolbox.errors import InputError

__all__ = ["jsbsim_logs", "calibrate_on_jsbsim", "run_jsbsim_benchmark",
           "DEFAULT_CALIBRATION_RUNS"]

#: fault-free JSBSim flights the designs calibrate on (240 x 30 s = 2 flight hours)
DEFAULT_CALIBRATION_RUNS = 240


def jsbsim_logs(cfg, seed: int, indices: Sequence[int], failures=None, fcs: str = "jsbsim"):
    """JSBSim runs ``indices`` of ``cfg`` (seed ``seed``) as flight logs; ``failures``
    one tuple of actuator failures per run (default: none)."""
    from toolbox.flight.jsbsim_truth import fly_jsbsim
    from toolbox.flightlog.format import read_log

    out = []
    for b, i in enumerate(indices):
        f = () if failures is None else tuple(failures[b])
        run = fly_jsbsim(cfg, seed, int(i), failures=f, fcs=fcs)
        out.append(read_log(run.to_log(extras=False), f"jsbsim run {i} (seed {seed})"))
    return out


def _free_cfg(campaign):
    from dataclasses import replace

    return replace(campaign.rcfg, actuator_failures=(), sensor_failures=())


def calibrate_on_jsbsim(campaign, designs: Sequence[str], budget: float,
                        runs: int = DEFAULT_CALIBRATION_RUNS, workers: Optional[int] = 1,
                        progress: Optional[bool] = None, identify: bool = True):
    """Each design calibrated on ``runs`` fault-free JSBSim flights: ``{name:
    LogCalibration}`` and the flight hours they took (``identify``: as
    :func:`~toolbox.flightlog.fdi.calibrate_logs`)."""
    from toolbox.fdi.benchmark.runner import CALIBRATION_STREAM
    from toolbox.flightlog.fdi import calibrate_logs
    from toolbox.parallel import parallel_map

    if int(runs) < 1:
        raise InputError(f"calibration needs at least one flight, got {runs}")
    cfg = _free_cfg(campaign)
    seed = int(campaign.seed) + CALIBRATION_STREAM
    blocks = [list(range(i, min(i + 16, runs))) for i in range(0, int(runs), 16)]
    parts = parallel_map(_fly_job, [(cfg, seed, b, None) for b in blocks], workers=workers,
                         chunksize=1, desc="jsbsim calibration", progress=progress)
    logs = [l for p in parts for l in p]
    sev = str(getattr(campaign.rcfg.turbulence, "severity", "none"))
    cals = {n: calibrate_logs(logs, n, budget, sev, identify=identify) for n in designs}
    hours = sum(l.duration_s for l in logs) / 3600.0
    return cals, hours


def _fly_job(job):
    cfg, seed, indices, failures = job
    return jsbsim_logs(cfg, seed, indices, failures)


_CACHE: Dict[tuple, object] = {}


def _design(name, budget, knowledge, blob):
    from toolbox.fdi.benchmark.design import make_design

    key = (name, budget, hash(blob) if blob is not None else None, id(knowledge))
    d = _CACHE.get(key)
    if d is None:
        if blob is not None:
            d = pickle.loads(blob)
        else:
            d = make_design(name, budget)
            d.prepare(knowledge)
        if len(_CACHE) > 16:
            _CACHE.clear()
        _CACHE[key] = d
    return d


def _score_job(job):
    from toolbox.fdi.benchmark.campaign import draw_fault
    from toolbox.flightlog.fdi import score_logs

    campaign, indices, shipped = job
    t0 = time.perf_counter()
    draws = [draw_fault(campaign, i) for i in indices]
    logs = jsbsim_logs(_free_cfg(campaign), campaign.seed, indices,
                       [d.failures()[0] for d in draws])
    secs = {"_fly": time.perf_counter() - t0}
    rows = []
    for name, budget, knowledge, blob in shipped:
        d = _design(name, budget, knowledge, blob)
        t0 = time.perf_counter()
        for r, dr in zip(score_logs(logs, d, knowledge), draws):
            rows.append(dict(r, design=name, run=dr.index))
        secs[name] = time.perf_counter() - t0
    return rows, secs


def run_jsbsim_benchmark(campaign, designs: Sequence[str], *, false_alarms_per_hour: float = 0.01,
                         calibration_runs: int = DEFAULT_CALIBRATION_RUNS,
                         workers: Optional[int] = 1, block: int = 16,
                         progress: Optional[bool] = None, identify: bool = True):
    """Calibrate every design on fault-free JSBSim flights, score it on the campaign flown
    on JSBSim: the scoreboard's JSON and the scored rows."""
    from toolbox.fdi.benchmark.runner import resolve_designs
    from toolbox.flightlog.fdi import scoreboard_json
    from toolbox.parallel import parallel_map

    t_start = time.perf_counter()
    names = resolve_designs(designs)
    cals, cal_hours = calibrate_on_jsbsim(campaign, names, false_alarms_per_hour,
                                          calibration_runs, workers, progress, identify)
    shipped = []
    for n, c in cals.items():
        try:
            blob = pickle.dumps(c.design)
        except Exception:      # prepared again in each worker from the same knowledge
            if c.calibrated:
                raise InputError(f"design {n} calibrated but does not pickle") from None
            blob = None
        shipped.append((n, c.false_alarms_per_hour, c.knowledge, blob))
    if getattr(campaign, "sensor_faulted_runs", 0):
        raise InputError("sensor failures are not flown on JSBSim: a campaign without "
                         "sensor-faulted runs")
    runs = campaign.runs
    jobs = [(campaign, list(range(i, min(i + block, runs))), shipped)
            for i in range(0, runs, int(block))]
    parts = parallel_map(_score_job, jobs, workers=workers, chunksize=1, desc="jsbsim benchmark",
                         progress=progress, weights=[len(j[1]) for j in jobs], unit="run")
    rows = [r for p in parts for r in p[0]]
    scores = pd.DataFrame(rows)
    frames = {n: scores[scores["design"] == n] for n in names}
    kn = next(iter(cals.values())).knowledge
    js = scoreboard_json(frames, {n: c.design for n, c in cals.items()}, kn,
                         false_alarms_per_hour)
    fly_s = float(sum(p[1]["_fly"] for p in parts))
    js.update({"truth": "jsbsim", "fcs": "jsbsim", "calibration_runs": int(calibration_runs),
               "calibration_flight_hours": cal_hours,
               "calibrated_on_logs": {n: c.calibrated for n, c in cals.items()},
               "identification": {n: c.identification for n, c in cals.items()
                                  if c.identification is not None},
               "departures": int(scores[scores["design"] == names[0]]["recorded_s"].lt(
                   float(campaign.rcfg.duration_s) - 1e-9).sum()),
               "fly_s": fly_s, "fly_ms_per_run": 1e3 * fly_s / max(runs, 1),
               "diagnose_s": {n: float(sum(p[1].get(n, 0.0) for p in parts)) for n in names},
               "elapsed_s": time.perf_counter() - t_start,
               "campaign": {"name": campaign.name, "seed": campaign.seed,
                            "fault_free_runs": campaign.fault_free_runs,
                            "faulted_runs": campaign.faulted_runs,
                            "duration_s": float(campaign.rcfg.duration_s),
                            "vt_fps": float(campaign.rcfg.vt_fps),
                            "alt_ft": float(campaign.rcfg.alt_ft),
                            "turbulence": str(campaign.rcfg.turbulence.severity),
                            "kinds": list(campaign.kinds)}})
    return js, scores
