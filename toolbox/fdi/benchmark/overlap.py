"""Calibration beside the scored runs: the designs that calibrate are calibrated in a
worker of the benchmark's own pool while the other workers already fly and score blocks.

On a local pool of more than one worker, :func:`toolbox.fdi.benchmark.runner.run_benchmark`
does not calibrate in the parent process while the workers wait. The first task
(:func:`calibrate_job`) flies the calibration flights (the same flights, from the same
stream, as the serial path flies) and calibrates every design that calibrates; the block
tasks start at the same time. A block whose calibrated designs have not yet arrived is
flown and scored by every other design, and its record (measurements and commands, about
0.5 MB per 30 s run) comes back with the rows so far (:class:`Deferred`); once the
calibration is done, the parent writes each calibrated design to a file the workers
read (once per worker), and every deferred block is sent back for the calibrated designs
only (:func:`finish_job`): nothing is flown or prepared twice. At most
:data:`MAX_DEFERRED` records wait in the parent; further blocks are held back until the
calibration arrives. The rows, their order and every score are the same as the serial
path's: the same calibrated designs see the same records.
"""
from __future__ import annotations

import concurrent.futures as cf
import os
import pickle
import shutil
import tempfile
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Sequence

__all__ = ["calibrate_job", "finish_job", "Deferred", "run_overlapped", "late_design",
           "run_benchmark_blocks", "MAX_DEFERRED"]

#: block records held in the parent at most while the calibration runs
MAX_DEFERRED = 16
#: a shipped entry of this form names the folder a calibrated design will be written to
LATE = "late"
_LATE_BLOBS: Dict[str, bytes] = {}


@dataclass
class Deferred:
    """A block flown and scored by the designs that were ready: its rows and costs so
    far, and what the calibrated designs still need (the record and the truth's rows)."""

    rows: list
    secs: dict
    batch: Any
    base: list
    late: tuple


def calibrate_job(job):
    """In a worker: the calibration flights and every calibrating design calibrated on
    them; returns ``({name: pickle}, (wall, cpu))`` with the stages' seconds."""
    from toolbox.fdi.benchmark.costs import StageClock
    from toolbox.fdi.benchmark.runner import (_DESIGN_CACHE, _knowledge, _prepared_design,
                                              calibration_flights)

    campaign, names, budget = job
    kn = _knowledge(campaign.rcfg)
    clock = StageClock()
    with clock("setup:calibration_flights"):
        flights = calibration_flights(campaign, workers=1, progress=False)
    blobs = {}
    for n in names:
        with clock("setup:calibrate:" + n):
            d = _prepared_design(n, budget, kn)
            _DESIGN_CACHE.pop((n, float(budget), kn, None), None)   # calibrated from here
            d.calibrate(flights)
            blobs[n] = pickle.dumps(d)
    return blobs, clock.as_dicts()


def late_design(entry) -> Optional[tuple]:
    """A block's ``(tag, pickle)`` for a design shipped late (``(LATE, folder, name)``),
    None while its file is not there yet."""
    _, folder, name = entry
    path = os.path.join(folder, name + ".pkl")
    blob = _LATE_BLOBS.get(path)
    if blob is None:
        if not os.path.exists(path):
            return None
        with open(path, "rb") as f:
            blob = f.read()
        if len(_LATE_BLOBS) > 8:
            _LATE_BLOBS.clear()
        _LATE_BLOBS[path] = blob
    return path, blob


def finish_job(job):
    """In a worker: a deferred block's calibrated designs (the record as flown)."""
    from toolbox.fdi.benchmark.costs import StageClock
    from toolbox.fdi.benchmark.runner import _diagnose_designs

    campaign, names, budget, batch, base, shipped = job
    clock = StageClock()
    secs: Dict[str, Any] = {}
    rows = _diagnose_designs(names, budget, batch, base, shipped, clock, secs)
    secs["_stages"] = clock.as_dicts()
    return rows, secs


def _merge(names: Sequence[str], first, second):
    """One block's ``(rows, secs)`` from its two parts, rows grouped by design in
    ``names`` order (as one task gives them)."""
    rows = first[0] + second[0]
    order = {n: i for i, n in enumerate(names)}
    rows = sorted(rows, key=lambda r: order[r["design"]])       # stable: runs keep order
    secs = dict(first[1])
    for k, v in second[1].items():
        if k != "_stages":
            secs[k] = secs.get(k, 0.0) + v
    w1, c1 = first[1]["_stages"]
    w2, c2 = second[1]["_stages"]
    wall, cpu = dict(w1), dict(c1)
    for k, v in w2.items():
        wall[k] = wall.get(k, 0.0) + v
        cpu[k] = cpu.get(k, 0.0) + c2.get(k, 0.0)
    secs["_stages"] = (wall, cpu)
    return rows, secs


def run_overlapped(block_fn: Callable, jobs: List[tuple], todo: Sequence[int],
                   names: Sequence[str], calibrating: Sequence[str], cal_job: tuple,
                   workers: int, initializer, finish: Callable[[int, tuple], None],
                   weights: Sequence[int], progress, folder: str) -> Dict[str, bytes]:
    """Run the calibration task and the block tasks ``todo`` of ``jobs`` on one local pool
    of ``workers`` (see the module docstring); ``finish(i, (rows, secs))`` takes each
    block once complete. Returns the calibrated designs' pickles and puts the
    calibration's stage seconds under the key ``"_stages"``."""
    from toolbox import interrupt
    from toolbox.parallel import _stop_pool, make_executor
    from toolbox.progress import Progress

    ex = make_executor(workers, initializer)
    blobs: Optional[Dict[str, bytes]] = None
    stages = None
    queue = list(todo)
    waiting: List[tuple] = []            # (index, Deferred) until the calibration is in
    partial: Dict[int, tuple] = {}       # a deferred block's rows and costs so far
    futs: Dict[Any, tuple] = {}
    ok = False
    try:
        with Progress(sum(weights[i] for i in todo), "benchmark", progress, unit="run") as bar:
            futs[ex.submit(calibrate_job, cal_job)] = ("calibrate", -1)

            def top_up():
                # keep every worker busy, but no more records waiting than MAX_DEFERRED
                while queue and sum(1 for k, _ in futs.values() if k != "calibrate") < workers + 1:
                    if blobs is None and len(waiting) >= MAX_DEFERRED:
                        return
                    i = queue.pop(0)
                    futs[ex.submit(block_fn, jobs[i])] = ("block", i)

            top_up()
            while futs:
                done, _ = cf.wait(list(futs), return_when=cf.FIRST_COMPLETED)
                for f in done:
                    interrupt.check()
                    kind, i = futs.pop(f)
                    res = f.result()
                    if kind == "calibrate":
                        blobs, stages = res
                        for n, b in blobs.items():
                            tmp = os.path.join(folder, n + ".pkl.part")
                            with open(tmp, "wb") as fh:
                                fh.write(b)
                            os.replace(tmp, os.path.join(folder, n + ".pkl"))
                        for j, dfr in waiting:
                            futs[ex.submit(finish_job, _finish_args(jobs[j], dfr))] = ("finish", j)
                        waiting = []
                    elif kind == "block" and isinstance(res, Deferred):
                        partial[i] = (res.rows, res.secs)
                        if blobs is None:
                            waiting.append((i, res))
                        else:
                            futs[ex.submit(finish_job, _finish_args(jobs[i], res))] = ("finish", i)
                    else:
                        if kind == "finish":
                            res = _merge(names, partial.pop(i), res)
                        finish(i, res)
                        bar.update(weights[i])
                top_up()
        ok = True
    finally:
        if ok:
            ex.shutdown(wait=True)
        else:
            _stop_pool(ex)
    blobs = dict(blobs or {})
    blobs["_stages"] = stages
    return blobs


def _finish_args(job, d: Deferred):
    campaign, names, budget, indices, shipped = job
    return (campaign, d.late, budget, d.batch, d.base, shipped)


def run_benchmark_blocks(campaign, names, calibrating, budget, jobs, store, workers, init,
                         progress, folder, clock, shipped):
    """The blocks with the calibration beside them (:mod:`toolbox.fdi.benchmark.overlap`);
    the calibrated designs' pickles into ``shipped``, the calibration's stages into
    ``clock``."""
    from toolbox.fdi.benchmark.runner import _block_job, _frame, _from_frames, _from_parts

    todo = list(range(len(jobs)))
    if store is not None:
        done = store.done()
        todo = [i for i in todo if i not in done]
    results: Dict[int, tuple] = {}

    def finish(i, res):
        if store is not None:
            store.write(i, _frame(res[0], res[1], len(jobs[i][3])))
        else:
            results[i] = res

    blobs = run_overlapped(_block_job, jobs, todo, names, calibrating,
                           (campaign, tuple(calibrating), budget), workers, init, finish,
                           [len(j[3]) for j in jobs], progress, folder)
    stages = blobs.pop("_stages")
    if stages is not None:
        clock.merge(*stages)
    shipped.update(blobs)
    if store is not None:
        return _from_frames([store.read(i) for i in range(len(jobs))], names, clock)
    return _from_parts([results[i] for i in range(len(jobs))], names, clock)


def make_folder() -> str:
    """A fresh folder for the calibrated designs' files (removed by :func:`drop_folder`)."""
    return tempfile.mkdtemp(prefix="faultcast-calibrated-")


def drop_folder(folder: str) -> None:
    shutil.rmtree(folder, ignore_errors=True)
