"""Running the benchmark: fly the campaign block by block, let every design diagnose
each block, score the verdicts.

Every design is prepared from the designer's knowledge of the campaign's flight
(:meth:`toolbox.fdi.benchmark.knowledge.DesignerKnowledge.from_range`: the nominal specification,
never a run's draws). A design that calibrates (``needs_calibration``) is calibrated
once, before scoring, on :attr:`BenchmarkCampaign.calibration_runs` fault-free flights
of the campaign's aircraft drawn from their own stream (``seed +``
:data:`CALIBRATION_STREAM`: never a scored run), and shipped to the workers calibrated.

A block of runs (``block`` consecutive run indices) is one task: it is flown with each
run's own failure (:func:`toolbox.flight.range.simulate_scenario_batch` with
``failures``), cut where a run left the aerodynamic data (its measurements and commands
NaN from there, :meth:`RunBatch.from_simulation`), handed to every design (prepared once
per process) and scored; only the scores come back, so memory stays at one block's
measurements per worker. Results do not depend on ``workers`` or ``block``: a run's
draws depend only on the seed and its index.
"""
from __future__ import annotations

import functools
import importlib
import sys
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from toolbox.errors import InputError
from toolbox.fdi.benchmark.campaign import BenchmarkCampaign, draw_fault
from toolbox.fdi.benchmark.costs import StageClock
from toolbox.fdi.benchmark.design import DESIGNS, RunBatch, make_design
from toolbox.fdi.benchmark.overlap import late_design
from toolbox.fdi.benchmark.setup_analysis import (DEFAULT_SENSORS, MDF_SENSORS,  # noqa: F401
                                                isolable_sensor_faults, isolable_surfaces,
                                                minimum_detectable,
                                                minimum_detectable_sensor_faults)
from toolbox.fdi.benchmark.knowledge import DesignerKnowledge, FaultFreeFlights
from toolbox.fdi.benchmark.scoring import score_verdict
from toolbox.flight.failures import SURFACES

__all__ = ["available_designs", "resolve_designs", "run_benchmark", "fly_block",
           "benchmark_fingerprint", "n_blocks",
           "isolable_surfaces", "DEFAULT_SENSORS", "calibration_flights", "CALIBRATION_STREAM"]

#: added to the campaign seed for the calibration flights (a stream apart from the scored
#: runs' and the faults')
CALIBRATION_STREAM = 2_000_003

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
#: calibrated designs by tag, pickled: put here by the parent process (and by
#: :func:`_install_shipped` in each local worker, once), looked up by the blocks' tags
_SHIPPED: Dict[str, bytes] = {}


def _install_shipped(blobs: Dict[str, bytes]) -> None:
    """A local worker's initializer: the calibrated designs, once per worker (not with
    every block of runs)."""
    _SHIPPED.update(blobs)


def _ship(blob: bytes) -> str:
    import hashlib

    tag = hashlib.sha256(blob).hexdigest()
    if len(_SHIPPED) > 8:
        _SHIPPED.clear()
    _SHIPPED[tag] = blob
    return tag


def _prepared_design(name: str, budget: float, knowledge: DesignerKnowledge, shipped=None):
    """The design prepared for ``knowledge`` (cached per process); ``shipped``: the
    calibrated design to use instead of preparing - its pickle, its tag (a key of
    :data:`_SHIPPED`) or both ``(tag, pickle)``."""
    import pickle

    tag, blob = None, None
    if isinstance(shipped, tuple):
        tag, blob = shipped
    elif isinstance(shipped, str):
        tag = shipped
    elif shipped is not None:
        tag, blob = str(hash(shipped)), shipped
    key = (name, float(budget), knowledge, tag)
    d = _DESIGN_CACHE.get(key)
    if d is None:
        if len(_DESIGN_CACHE) > 16:
            _DESIGN_CACHE.clear()
        if tag is not None:
            blob = _SHIPPED.get(tag) if blob is None else blob
            if blob is None:
                raise InputError(f"design {name!r}: its calibrated state did not reach this "
                                 "worker")
            d = pickle.loads(blob)
        else:
            d = make_design(name, budget)
            d.prepare(knowledge)
        _DESIGN_CACHE[key] = d
    return d


def calibration_flights(campaign: BenchmarkCampaign, runs: Optional[int] = None, *,
                        workers: Optional[int] = 1, progress: Optional[bool] = None,
                        executor=None) -> FaultFreeFlights:
    """Fault-free flights of the campaign's aircraft for the designs that calibrate:
    ``runs`` (default :attr:`BenchmarkCampaign.calibration_runs`) runs of the campaign's
    flight from the seed ``campaign.seed + CALIBRATION_STREAM`` (none of them a scored
    run), each labelled fault free and checked so by
    :meth:`FaultFreeFlights.from_labelled`."""
    from toolbox.flight.range import simulate_scenario_batch

    runs = int(campaign.calibration_runs if runs is None else runs)
    if runs < 1:
        raise InputError(f"calibration needs at least one flight, got {runs}")
    kn = DesignerKnowledge.from_range(campaign.rcfg)
    block = max(1, min(32, int(MAX_BLOCK_STEPS // max(campaign.rcfg.steps, 1))))
    meas, truth = simulate_scenario_batch(campaign.rcfg, int(campaign.seed) + CALIBRATION_STREAM,
                                          runs, workers=workers, executor=executor, block=block,
                                          progress=progress, failures=[((), ())] * runs,
                                          on_departure="hold")
    batch = RunBatch.from_simulation(kn, meas, truth)
    return FaultFreeFlights.from_labelled([batch], [None] * runs)


def _truth_rows(campaign: BenchmarkCampaign, draws, truth) -> List[dict]:
    from toolbox.flight.range import aircraft_model

    rcfg = campaign.rcfg
    ch = aircraft_model(rcfg.aero, rcfg.lef).channels
    surf = np.asarray(truth["surfaces"])
    rows = []
    for b, d in enumerate(draws):
        dep = float(truth["departure_s"][b])
        # the fault-free time a design saw: up to the onset, and never past a departure
        end = min(float(rcfg.duration_s), dep) if np.isfinite(dep) else float(rcfg.duration_s)
        row = {"run": d.index, "faulty": d.faulty, "sensor_fault": bool(d.sensor),
               "kind": d.kind, "surface": d.surface,
               "label": d.label, "onset_s": d.onset_s, "sign": d.sign,
               "parameter": d.parameter, "frequency_hz": d.frequency_hz,
               "size": np.nan, "true_value": np.nan, "departure_s": dep,
               "fault_free_s": float(min(d.onset_s, end)) if d.faulty else end}
        if d.faulty and d.sensor:
            row.update(_sensor_size(d, truth, b, rcfg.dt_s))
        elif d.faulty:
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


def _sensor_size(d, truth, b: int, dt_s: float) -> dict:
    """A sensor failure's size (see :mod:`toolbox.fdi.benchmark.campaign`) and the value
    an estimate is scored against (a bias in display units)."""
    if d.kind == "stuck":
        from toolbox.flight.control import MEAS_NAMES, MEAS_Y_INDEX
        from toolbox.flight.sensors import TO_MODEL

        j = MEAS_NAMES.index(d.surface)
        if j < len(MEAS_Y_INDEX):
            x = np.asarray(truth["outputs"][b, :, MEAS_Y_INDEX[j]])
        else:
            x = np.asarray(truth["surfaces"][b, :, 1 + j - len(MEAS_Y_INDEX)])
        k = int(round(d.onset_s / dt_s))
        x = x[max(k - 1, 0):] / TO_MODEL[d.surface]
        return {"size": float(np.max(np.abs(x - x[0]))) if x.size else np.nan}
    if d.kind == "bias":
        return {"size": abs(d.parameter), "true_value": d.sign * d.parameter}
    return {"size": abs(d.parameter)}


def fly_block(campaign: BenchmarkCampaign, indices: Sequence[int]):
    """Fly consecutive runs ``indices`` of a campaign with their drawn faults: the
    designs' :class:`RunBatch` (the designer's knowledge, the measurements and commands
    cut where a run left the data), the draws and the truth."""
    from toolbox.flight.range import simulate_scenario_batch

    indices = list(indices)
    draws = [draw_fault(campaign, i) for i in indices]
    meas, truth = simulate_scenario_batch(campaign.rcfg, campaign.seed, len(indices), workers=1,
                                          block=len(indices), progress=False,
                                          failures=[d.failures() for d in draws],
                                          first_index=indices[0], on_departure="hold")
    batch = RunBatch.from_simulation(_knowledge(campaign.rcfg), meas, truth)
    return batch, draws, truth


_KNOWLEDGE: Dict[object, DesignerKnowledge] = {}


def _knowledge(rcfg) -> DesignerKnowledge:
    k = _KNOWLEDGE.get(rcfg)
    if k is None:
        if len(_KNOWLEDGE) > 8:
            _KNOWLEDGE.clear()
        k = _KNOWLEDGE[rcfg] = DesignerKnowledge.from_range(rcfg)
    return k


def _block_job(job):
    """Fly one block, let every design diagnose it, score: ``(rows, secs)`` with
    ``secs`` the block's wall seconds flying (``_fly``) and per design, and
    ``secs["_stages"]``: the per-stage ``(wall, cpu)`` seconds
    (:mod:`toolbox.fdi.benchmark.costs`)."""
    from toolbox.flight.range import fly_seconds

    campaign, names, budget, indices, shipped = job
    clock = StageClock()
    fly_seconds(reset=True)
    t0 = time.perf_counter()
    with clock("fly:all"):
        batch, draws, truth = fly_block(campaign, indices)
        base = _truth_rows(campaign, draws, truth)
    rows, secs = [], {"_fly": time.perf_counter() - t0}
    flown = fly_seconds(reset=True)
    for k, (w, c) in flown.items():
        clock.add("fly:" + k, w, c)
    # what flying cost beyond the range's stages: the record handed to the designs and
    # the truth's rows
    clock.add("fly:record", clock.wall.pop("fly:all") - sum(w for w, _ in flown.values()),
              clock.cpu.pop("fly:all") - sum(c for _, c in flown.values()))
    late = tuple(n for n in names if _is_late(shipped.get(n)) and late_design(shipped[n]) is None)
    ready = [n for n in names if n not in late]
    rows = _diagnose_designs(ready, budget, batch, base, shipped, clock, secs)
    if late:
        # run beside the calibration (toolbox.fdi.benchmark.overlap): the calibrated
        # designs see this record once they arrive
        from toolbox.fdi.benchmark.overlap import Deferred

        secs["_stages"] = clock.as_dicts()
        return Deferred(rows, secs, batch, base, late)
    secs["_stages"] = clock.as_dicts()
    return rows, secs


#: per-row cost columns of a stored block (its flying and each design's diagnose time,
#: spread over the block's rows so that sums give the totals)
_COST_COLUMNS = ("cost_fly_s", "cost_diagnose_s")


def _is_late(entry) -> bool:
    from toolbox.fdi.benchmark.overlap import LATE

    return isinstance(entry, tuple) and len(entry) == 3 and entry[0] == LATE


def _diagnose_designs(names, budget, batch, base, shipped, clock, secs) -> List[dict]:
    """Every design of ``names`` diagnoses the block's record; the scored rows (grouped by
    design in ``names`` order), each design's wall seconds into ``secs``."""
    rows = []
    for name in names:
        entry = shipped.get(name)
        if _is_late(entry):
            entry = late_design(entry)
            if entry is None:
                raise InputError(f"design {name!r}: its calibrated state did not reach "
                                 "this worker")
        d = _prepared_design(name, budget, batch.knowledge, entry)
        t0 = time.perf_counter()
        with clock("diagnose:" + name):
            verdicts = d.diagnose(batch)
        secs[name] = time.perf_counter() - t0
        if len(verdicts) != len(base):
            raise InputError(f"design {name!r} gave {len(verdicts)} verdicts for "
                             f"{len(base)} runs")
        with clock("score"):
            for r, v in zip(base, verdicts):
                s = score_verdict(r["onset_s"], r["label"], v, r["true_value"],
                                  "sensor_" + r["kind"] if r["sensor_fault"] else r["kind"])
                rows.append(dict(r, design=name, **s))
    return rows


def _frame(rows, secs, n_runs: int) -> pd.DataFrame:
    """A block's scored rows as one frame (for a chunk store), its costs spread over
    them."""
    df = pd.DataFrame(rows)
    n = max(n_runs, 1)
    df["cost_fly_s"] = secs["_fly"] / max(len(df), 1)
    df["cost_diagnose_s"] = [secs[d] / n for d in df["design"]]
    wall, cpu = secs["_stages"]
    for k in sorted(wall):
        df[_STAGE_COLUMN + "wall:" + k] = wall[k] / max(len(df), 1)
        df[_STAGE_COLUMN + "cpu:" + k] = cpu[k] / max(len(df), 1)
    return df


def _block_frame(job) -> pd.DataFrame:
    """:func:`_block_job` as one frame (for a chunk store): the scored rows with the
    block's costs spread over them."""
    rows, secs = _block_job(job)
    return _frame(rows, secs, len(job[3]))


#: a stored block's per-stage costs, spread over its rows: ``stage_s:wall:<stage>`` and
#: ``stage_s:cpu:<stage>`` (a store written without them gives no stage breakdown)
_STAGE_COLUMN = "stage_s:"


def _stored_stages(scores: pd.DataFrame) -> Tuple[Dict[str, float], Dict[str, float]]:
    wall, cpu = {}, {}
    for col in scores.columns:
        if col.startswith(_STAGE_COLUMN):
            kind, stage = col[len(_STAGE_COLUMN):].split(":", 1)
            (wall if kind == "wall" else cpu)[stage] = float(scores[col].fillna(0.0).sum())
    return wall, cpu


def benchmark_fingerprint(campaign: BenchmarkCampaign, names, budget: float, block: int) -> str:
    """What a stored benchmark run computes (to check a resume): the campaign, the
    designs, the budget and the blocks."""
    from toolbox.parallel import fingerprint

    block = max(1, min(int(block), int(MAX_BLOCK_STEPS // max(campaign.rcfg.steps, 1))))
    return fingerprint(("fdi benchmark", repr(campaign), tuple(names), float(budget), block))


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
    #: per design: the signals it reads and the sensor faults the analysis calls isolable
    sensors: Dict[str, Tuple[str, ...]] = field(default_factory=dict)
    sensor_isolable: Dict[str, Tuple[str, ...]] = field(default_factory=dict)
    #: the minimum detectable sensor bias per signal, display units
    mdf_sensor: Dict[str, float] = field(default_factory=dict)
    uses_surface_positions: Dict[str, bool] = field(default_factory=dict)
    #: wall and CPU seconds per stage, summed over the set-up and every block
    #: (:mod:`toolbox.fdi.benchmark.costs`: ``setup:prepare:<design>``,
    #: ``setup:calibration_flights``, ``setup:calibrate:<design>``, ``setup:analysis``,
    #: ``fly:inputs``, ``fly:simulate``, ``fly:checks``, ``fly:record``,
    #: ``diagnose:<design>``, ``score``)
    stage_seconds: Dict[str, float] = field(default_factory=dict)
    stage_cpu_s: Dict[str, float] = field(default_factory=dict)
    #: what a block of runs sends to a worker (pickled bytes) and each calibrated
    #: design's pickle (sent once per local worker)
    block_job_bytes: int = 0
    shipped_bytes: Dict[str, int] = field(default_factory=dict)
    #: whether the calibration ran as a task beside the blocks
    #: (:mod:`toolbox.fdi.benchmark.overlap`)
    calibration_overlapped: bool = False

    def projected_wall_s(self, runs: int, workers: int) -> float:
        """The wall time ``runs`` runs would take on ``workers`` processes at this run's
        cost per run (flying plus every design), assuming perfect scaling over the
        workers, plus this run's set-up."""
        per_run = (self.fly_s + sum(self.design_seconds.values())) / max(self.campaign.runs, 1)
        return self.setup_s + per_run * runs / max(int(workers), 1)

    def projected_cpu_wall_s(self, runs: int, workers: int) -> float:
        """The same projection from the CPU seconds of every stage
        (:func:`toolbox.fdi.benchmark.costs.projected_wall_s`): the wall time on
        ``workers`` otherwise idle cores of a local pool (the calibration beside the
        blocks when more than one), whatever the load this run shared its cores with."""
        from toolbox.fdi.benchmark.costs import projected_wall_s

        return projected_wall_s(self.stage_cpu_s, self.campaign.runs, runs, workers,
                                overlapped=int(workers) > 1)


def _from_frames(frames, names, clock):
    """The scores, per-design seconds and flying seconds of stored blocks."""
    scores = pd.concat(frames, ignore_index=True)
    secs = {n: float(scores.loc[scores["design"] == n, "cost_diagnose_s"].sum())
            for n in names}
    fly_s = float(scores["cost_fly_s"].sum())
    clock.merge(*_stored_stages(scores))
    scores = scores.drop(columns=list(_COST_COLUMNS) + [
        c for c in scores.columns if c.startswith(_STAGE_COLUMN)])
    return scores, secs, fly_s


def _from_parts(parts, names, clock):
    """The same from the blocks' ``(rows, secs)``."""
    rows = [r for p in parts for r in p[0]]
    secs = {n: float(sum(p[1].get(n, 0.0) for p in parts)) for n in names}
    for p in parts:
        clock.merge(*p[1]["_stages"])
    return pd.DataFrame(rows), secs, float(sum(p[1]["_fly"] for p in parts))


def n_blocks(campaign: BenchmarkCampaign, block: int = 32) -> int:
    """How many blocks (tasks, stored chunks) :func:`run_benchmark` flies."""
    block = max(1, min(int(block), int(MAX_BLOCK_STEPS // max(campaign.rcfg.steps, 1))))
    return -(-campaign.runs // block)


def run_benchmark(campaign: BenchmarkCampaign, designs: Optional[Sequence[str]] = None, *,
                  false_alarms_per_hour: float = 0.01, workers: Optional[int] = 1,
                  block: int = 32, progress: Optional[bool] = None, executor=None,
                  store=None) -> BenchmarkRun:
    """Fly ``campaign`` and score every design (see the module docstring).

    ``false_alarms_per_hour`` is the budget each design sets its thresholds for.
    ``executor``: where the blocks run (e.g. a dask client's executor); ``store``: a
    :class:`toolbox.parallel.ChunkStore` that keeps every finished block on disk (blocks
    already there are not flown again: an interrupted run resumes; the store's
    fingerprint must be :func:`benchmark_fingerprint`'s). The scores are the same either
    way, whatever the workers.
    """
    from toolbox.parallel import cap_workers, map_chunks, parallel_map

    t0 = time.perf_counter()
    if not (np.isfinite(false_alarms_per_hour) and false_alarms_per_hour > 0):
        raise InputError(f"the false-alarm budget must be a positive number of alarms per "
                         f"flight hour, got {false_alarms_per_hour}")
    if int(block) != block or block < 1:
        raise InputError(f"block must be a whole number >= 1, got {block}")
    names = resolve_designs(designs)
    # memory: about 1.5 kB per step and run in a block; long runs fly fewer side by side
    block = max(1, min(int(block), int(MAX_BLOCK_STEPS // max(campaign.rcfg.steps, 1))))
    clock = StageClock()
    with clock("setup:knowledge"):
        kn = _knowledge(campaign.rcfg)
    with clock("setup:range"):
        from toolbox.flight.range import _cached_prepared

        # trimmed and compiled here once: local worker processes inherit it
        _cached_prepared(campaign.rcfg)
    first = {}
    for n in names:
        with clock("setup:prepare:" + n):
            first[n] = _prepared_design(n, false_alarms_per_hour, kn)
    shipped: Dict[str, bytes] = {}
    calibrating = [n for n, d in first.items() if getattr(d, "needs_calibration", False)]
    nw_local = cap_workers(workers)[0] if executor is None else 0
    # on a local pool the calibration runs as a task beside the blocks
    # (toolbox.fdi.benchmark.overlap); serially here otherwise
    overlap = bool(calibrating) and executor is None and nw_local > 1 and campaign.runs > 0
    if calibrating and not overlap:
        import pickle

        # flown once, shared by every design that calibrates
        with clock("setup:calibration_flights"):
            flights = calibration_flights(campaign, workers=workers, executor=executor,
                                          progress=progress)
        for n in calibrating:
            with clock("setup:calibrate:" + n):
                _DESIGN_CACHE.pop((n, float(false_alarms_per_hour), kn, None), None)
                first[n].calibrate(flights)
                shipped[n] = pickle.dumps(first[n])
        del flights
    with clock("setup:analysis"):
        sensors = {n: tuple(getattr(d, "sensors", DEFAULT_SENSORS)) for n, d in first.items()}
        isolable = {n: isolable_surfaces(campaign.rcfg, s) for n, s in sensors.items()}
        s_isolable = {n: isolable_sensor_faults(campaign.rcfg, s) for n, s in sensors.items()}
        mdf = minimum_detectable(campaign.rcfg, false_alarms_per_hour)
        mdf_s = minimum_detectable_sensor_faults(campaign.rcfg, false_alarms_per_hour)
    setup_s = time.perf_counter() - t0
    runs = campaign.runs
    # the calibrated designs travel once: to local workers by their initializer (each
    # block names them by tag), to an executor's workers with every block
    tags = {n: _ship(b) for n, b in shipped.items()}
    per_block = ({n: (tags[n], shipped[n]) for n in shipped} if executor is not None
                 else tags)
    folder = None
    if overlap:
        from toolbox.fdi.benchmark.overlap import LATE, make_folder

        folder = make_folder()
        per_block = {n: (LATE, folder, n) for n in calibrating}
    init = (functools.partial(_install_shipped, {tags[n]: shipped[n] for n in shipped})
            if shipped and executor is None else None)
    jobs = [(campaign, names, float(false_alarms_per_hour), list(range(i, min(i + block, runs))),
             per_block) for i in range(0, runs, int(block))]
    if store is not None and (store.manifest.get("n_chunks") != len(jobs) or store.manifest.get(
            "fingerprint") != benchmark_fingerprint(campaign, names, false_alarms_per_hour,
                                                    block)):
        raise InputError(f"{store.path} holds a different benchmark run than this one")
    if overlap:
        try:
            from toolbox.fdi.benchmark.overlap import run_benchmark_blocks

            scores, secs, fly_s = run_benchmark_blocks(campaign, names, calibrating,
                                                       float(false_alarms_per_hour), jobs,
                                                       store, nw_local, init, progress, folder,
                                                       clock, shipped)
        finally:
            from toolbox.fdi.benchmark.overlap import drop_folder

            drop_folder(folder)
    elif store is not None:
        frames = map_chunks(_block_frame, jobs, store=store, executor=executor, workers=workers,
                            desc="benchmark", progress=progress,
                            weights=[len(j[3]) for j in jobs], unit="run", initializer=init)
        scores, secs, fly_s = _from_frames(frames, names, clock)
    else:
        parts = parallel_map(_block_job, jobs, workers=workers, executor=executor, chunksize=1,
                             desc="benchmark", progress=progress,
                             weights=[len(j[3]) for j in jobs], unit="run", initializer=init)
        scores, secs, fly_s = _from_parts(parts, names, clock)
    nw = cap_workers(workers)[0] if executor is None else -1
    wall, cpu = clock.as_dicts()
    import pickle

    job_bytes = len(pickle.dumps(jobs[0])) if jobs else 0
    return BenchmarkRun(campaign, names, float(false_alarms_per_hour), scores,
                        time.perf_counter() - t0, secs, isolable,
                        {n: str(getattr(d, "description", "")) for n, d in first.items()}, mdf, nw,
                        setup_s, fly_s, sensors, s_isolable, mdf_s,
                        {n: bool(getattr(d, "uses_surface_positions", False))
                         for n, d in first.items()}, wall, cpu, job_bytes,
                        {n: len(b) for n, b in shipped.items()}, overlap)
