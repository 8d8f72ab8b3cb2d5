"""Running the benchmark: fly the campaign block by block, let every design diagnose
each block, score the verdicts.

A block of runs (``block`` consecutive run indices) is one task: it is flown with each
run's own failure (:func:`toolbox.flight.range.simulate_scenario_batch` with
``failures``), handed to every design (prepared once per process) and scored; only the
scores come back, so memory stays at one block's measurements per worker. Results do not
depend on ``workers`` or ``block``: a run's draws depend only on the seed and its index.
"""
from __future__ import annotations

import importlib
import sys
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from toolbox.errors import InputError
from toolbox.fdi.benchmark.campaign import BenchmarkCampaign, draw_fault
from toolbox.fdi.benchmark.design import DESIGNS, RunBatch, make_design
from toolbox.fdi.benchmark.scoring import score_verdict
from toolbox.flight.failures import SURFACES

__all__ = ["available_designs", "resolve_designs", "run_benchmark", "fly_block",
           "isolable_surfaces", "DEFAULT_SENSORS"]

DEFAULT_SENSORS = ("phi", "theta", "psi", "p", "q", "r")
#: largest number of simulation steps (runs x steps per run) flown side by side in a task
MAX_BLOCK_STEPS = 96_000


def _importable(name: str) -> Optional[str]:
    """None when design ``name``'s class imports, else the reason (one line)."""
    module, cls = DESIGNS[name].split(":")
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        return f"{module} does not import ({exc})"
    if not hasattr(mod, cls):
        return f"{module} has no {cls}"
    return None


_SAID_LEFT_OUT: set = set()


def left_out_designs() -> dict:
    """The registered designs whose classes do not import, with the reason."""
    out = {}
    for n in DESIGNS:
        why = _importable(n)
        if why is not None:
            out[n] = why
    return out


def available_designs() -> Tuple[str, ...]:
    """The registered designs whose classes import (the default ``--designs``); each
    one left out is said once on stderr with the reason (never dropped silently)."""
    gone = left_out_designs()
    for n, why in gone.items():
        if n not in _SAID_LEFT_OUT:
            _SAID_LEFT_OUT.add(n)
            print(f"faultcast: note: design {n!r} is left out of the scoreboard: {why}",
                  file=sys.stderr)
    return tuple(n for n in DESIGNS if n not in gone)


def resolve_designs(names: Optional[Sequence[str]]) -> Tuple[str, ...]:
    """Check requested design names (None: every available design)."""
    if names is None:
        out = available_designs()
        if not out:
            raise InputError("no design is available")
        return out
    names = tuple(n.strip() for n in names if n.strip())
    if not names:
        raise InputError("--designs names no design")
    for n in names:
        if n not in DESIGNS:
            raise InputError(f"unknown design {n!r}; choose from {', '.join(DESIGNS)}")
        why = _importable(n)
        if why is not None:
            raise InputError(f"design {n!r} is not available in this build: {why}")
    if len(set(names)) != len(names):
        raise InputError("a design is named twice in --designs")
    return names


_DESIGN_CACHE: Dict[tuple, object] = {}


def _prepared_design(name: str, budget: float, rcfg):
    key = (name, float(budget), rcfg)
    d = _DESIGN_CACHE.get(key)
    if d is None:
        if len(_DESIGN_CACHE) > 16:
            _DESIGN_CACHE.clear()
        d = make_design(name, budget)
        d.prepare(rcfg)
        _DESIGN_CACHE[key] = d
    return d


def _truth_rows(campaign: BenchmarkCampaign, draws, truth) -> List[dict]:
    from toolbox.flight.range import aircraft_model

    rcfg = campaign.rcfg
    ch = aircraft_model(rcfg.aero, rcfg.lef).channels
    surf = np.asarray(truth["surfaces"])
    rows = []
    for b, d in enumerate(draws):
        row = {"run": d.index, "faulty": d.faulty, "kind": d.kind, "surface": d.surface,
               "label": d.label, "onset_s": d.onset_s, "sign": d.sign,
               "parameter": d.parameter, "frequency_hz": d.frequency_hz,
               "size": np.nan, "true_value": np.nan,
               "departure_s": float(truth["departure_s"][b]),
               "fault_free_s": float(min(d.onset_s, rcfg.duration_s)) if d.faulty
               else float(rcfg.duration_s)}
        if d.faulty:
            j = SURFACES.index(d.surface)
            k_on = int(round(d.onset_s / rcfg.dt_s))
            pos0 = float(surf[b, max(k_on - 1, 0), 1 + j])
            final = float(surf[b, -1, 1 + j])
            c = ch[1 + j]
            if d.kind == "jam":
                row.update(size=abs(d.parameter), true_value=final)
            elif d.kind == "runaway":
                row.update(size=abs((c.max_pos if d.sign > 0 else c.min_pos) - pos0))
            elif d.kind == "float":
                row.update(size=abs(pos0), true_value=final)
            elif d.kind == "loe":
                row.update(size=1.0 - d.parameter, true_value=d.parameter)
            else:
                row.update(size=d.parameter)
        rows.append(row)
    return rows


def fly_block(campaign: BenchmarkCampaign, indices: Sequence[int]):
    """Fly consecutive runs ``indices`` of a campaign with their drawn faults: the
    designs' :class:`RunBatch`, the draws and the truth."""
    from toolbox.flight.range import simulate_scenario_batch

    indices = list(indices)
    draws = [draw_fault(campaign, i) for i in indices]
    meas, truth = simulate_scenario_batch(campaign.rcfg, campaign.seed, len(indices), workers=1,
                                          block=len(indices), progress=False,
                                          failures=[d.failures() for d in draws],
                                          first_index=indices[0], on_departure="hold")
    batch = RunBatch(campaign.rcfg, meas, np.asarray(truth["commands"]),
                     np.asarray(truth["time_s"]))
    return batch, draws, truth


def _block_job(job):
    campaign, names, budget, indices = job
    t0 = time.perf_counter()
    batch, draws, truth = fly_block(campaign, indices)
    base = _truth_rows(campaign, draws, truth)
    rows, secs = [], {"_fly": time.perf_counter() - t0}
    for name in names:
        d = _prepared_design(name, budget, campaign.rcfg)
        t0 = time.perf_counter()
        verdicts = d.diagnose(batch)
        secs[name] = time.perf_counter() - t0
        if len(verdicts) != len(draws):
            raise InputError(f"design {name!r} gave {len(verdicts)} verdicts for "
                             f"{len(draws)} runs")
        for r, v in zip(base, verdicts):
            s = score_verdict(r["onset_s"], r["label"], v, r["true_value"], r["kind"])
            rows.append(dict(r, design=name, **s))
    return rows, secs


def isolable_surfaces(rcfg, sensors: Sequence[str] = DEFAULT_SENSORS) -> Tuple[str, ...]:
    """Surfaces whose faults the analysis (:mod:`toolbox.fdi.analysis`, rank of the fault
    transfer matrices of the designer's linearisation at the campaign's trim) calls
    detectable and isolable from each other surface's with ``sensors``."""
    from toolbox.fdi.analysis import detectability_table, fault_model, isolability_matrix

    sys = _designer_linear(float(rcfg.vt_fps), float(rcfg.alt_ft))
    fm = fault_model(sys, tuple(sensors), faults=SURFACES)
    det = detectability_table(fm)
    iso, _ = isolability_matrix(fm)
    return tuple(s for s in SURFACES if bool(det.loc[s, "detectable"])
                 and all(bool(iso.loc[s, o]) and bool(iso.loc[o, s]) for o in SURFACES if o != s))


def _designer_linear(vt_fps: float, alt_ft: float):
    from toolbox.fdi.pipeline import FDIConfig, plant_for

    return plant_for(FDIConfig(vt_fps=vt_fps, alt_ft=alt_ft)).linear


def minimum_detectable(rcfg, budget: float, sensors: Sequence[str] = DEFAULT_SENSORS) -> Dict[str, float]:
    """The designer's minimum detectable step fault per surface (deg) at the budget."""
    from toolbox.fdi.analysis import fault_model
    from toolbox.fdi.mdf import minimum_detectable_faults

    sys = _designer_linear(float(rcfg.vt_fps), float(rcfg.alt_ft))
    m = minimum_detectable_faults(sys, fault_model(sys, tuple(sensors), faults=SURFACES),
                                  false_alarms_per_hour=budget)
    return {s: float(m.loc[s, "mdf_best_window"]) for s in SURFACES}


@dataclass(frozen=True, eq=False)
class BenchmarkRun:
    """The raw outcome of :func:`run_benchmark` (see :mod:`toolbox.fdi.benchmark.report`)."""

    campaign: BenchmarkCampaign
    designs: Tuple[str, ...]
    budget: float
    scores: pd.DataFrame
    elapsed_s: float
    design_seconds: Dict[str, float]
    isolable: Dict[str, Tuple[str, ...]]
    descriptions: Dict[str, str] = field(default_factory=dict)
    mdf_deg: Dict[str, float] = field(default_factory=dict)
    workers: int = 1
    #: seconds before the first block (designs prepared, analysis) and flying the runs
    setup_s: float = 0.0
    fly_s: float = 0.0

    def projected_wall_s(self, runs: int, workers: int) -> float:
        """The wall time ``runs`` runs would take on ``workers`` processes at this run's
        cost per run (flying plus every design), assuming perfect scaling over the
        workers, plus this run's set-up."""
        per_run = (self.fly_s + sum(self.design_seconds.values())) / max(self.campaign.runs, 1)
        return self.setup_s + per_run * runs / max(int(workers), 1)


def run_benchmark(campaign: BenchmarkCampaign, designs: Optional[Sequence[str]] = None, *,
                  false_alarms_per_hour: float = 0.01, workers: Optional[int] = 1,
                  block: int = 32, progress: Optional[bool] = None, executor=None) -> BenchmarkRun:
    """Fly ``campaign`` and score every design (see the module docstring).

    ``false_alarms_per_hour`` is the budget each design sets its thresholds for.
    """
    from toolbox.parallel import cap_workers, parallel_map

    t0 = time.perf_counter()
    if not (np.isfinite(false_alarms_per_hour) and false_alarms_per_hour > 0):
        raise InputError(f"the false-alarm budget must be a positive number of alarms per "
                         f"flight hour, got {false_alarms_per_hour}")
    if int(block) != block or block < 1:
        raise InputError(f"block must be a whole number >= 1, got {block}")
    names = resolve_designs(designs)
    # memory: about 1.5 kB per step and run in a block; long runs fly fewer side by side
    block = max(1, min(int(block), int(MAX_BLOCK_STEPS // max(campaign.rcfg.steps, 1))))
    first = {n: _prepared_design(n, false_alarms_per_hour, campaign.rcfg) for n in names}
    sensors = {n: tuple(getattr(d, "sensors", DEFAULT_SENSORS)) for n, d in first.items()}
    isolable = {n: isolable_surfaces(campaign.rcfg, s) for n, s in sensors.items()}
    mdf = minimum_detectable(campaign.rcfg, false_alarms_per_hour)
    setup_s = time.perf_counter() - t0
    runs = campaign.runs
    jobs = [(campaign, names, float(false_alarms_per_hour), list(range(i, min(i + block, runs))))
            for i in range(0, runs, int(block))]
    parts = parallel_map(_block_job, jobs, workers=workers, executor=executor, chunksize=1,
                         desc="benchmark", progress=progress, weights=[len(j[3]) for j in jobs],
                         unit="run")
    rows = [r for p in parts for r in p[0]]
    secs = {n: float(sum(p[1].get(n, 0.0) for p in parts)) for n in names}
    scores = pd.DataFrame(rows)
    nw = cap_workers(workers)[0] if executor is None else -1
    fly_s = float(sum(p[1]["_fly"] for p in parts))
    return BenchmarkRun(campaign, names, float(false_alarms_per_hour), scores,
                        time.perf_counter() - t0, secs, isolable,
                        {n: str(getattr(d, "description", "")) for n, d in first.items()}, mdf, nw,
                        setup_s, fly_s)
