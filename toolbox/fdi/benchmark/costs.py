"""Where the benchmark's time goes: per-stage wall and CPU seconds, and projections.

A :class:`StageClock` adds up, per stage name, the wall time and this process's CPU
time spent in it (``with clock("fly:simulate"): ...``). The runner keeps one per block
of runs (flying split into the runs' inputs, the compiled simulation and the record
handed to the designs; every design's ``diagnose``; scoring) and one for the set-up
(each design's ``prepare`` and ``calibrate``, the calibration flights, the analysis);
:class:`toolbox.fdi.benchmark.runner.BenchmarkRun` carries their sums
(``stage_seconds``, ``stage_cpu_s``).

CPU seconds are what a run costs on a machine shared with other work (its wall time
stretches with the load, its CPU time much less): :func:`projected_wall_s` projects the
wall time of a campaign of ``runs`` runs on ``workers`` otherwise idle cores from them,
the set-up run once in the parent process and the runs spread evenly over the workers
(the calibration, on a local pool of more than one worker, as one task among them).
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Dict, Iterator, Mapping, Tuple

__all__ = ["StageClock", "projected_wall_s", "per_run_ms", "SETUP_PREFIX", "RUN_PREFIXES",
           "OVERLAPPED_PREFIXES", "is_overlapped"]

#: stage names of the set-up (once per benchmark, in the parent process)
SETUP_PREFIX = "setup:"
#: stage names paid per run (in the workers)
RUN_PREFIXES = ("fly:", "diagnose:", "score")


class StageClock:
    """Wall and CPU seconds per stage (see the module docstring)."""

    def __init__(self):
        self.wall: Dict[str, float] = {}
        self.cpu: Dict[str, float] = {}

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        w0, c0 = time.perf_counter(), time.process_time()
        try:
            yield
        finally:
            self.add(stage, time.perf_counter() - w0, time.process_time() - c0)

    def add(self, stage: str, wall_s: float, cpu_s: float) -> None:
        self.wall[stage] = self.wall.get(stage, 0.0) + float(wall_s)
        self.cpu[stage] = self.cpu.get(stage, 0.0) + float(cpu_s)

    def merge(self, wall: Mapping[str, float], cpu: Mapping[str, float]) -> None:
        for k, v in wall.items():
            self.add(k, v, cpu.get(k, 0.0))

    def as_dicts(self) -> Tuple[Dict[str, float], Dict[str, float]]:
        return dict(self.wall), dict(self.cpu)


def _is_run_stage(name: str) -> bool:
    return name.startswith(RUN_PREFIXES)


def per_run_ms(seconds: Mapping[str, float], runs: int) -> Dict[str, float]:
    """The per-run stages' milliseconds per run."""
    n = max(int(runs), 1)
    return {k: 1e3 * v / n for k, v in seconds.items() if _is_run_stage(k)}


#: set-up stages a local pool of more than one worker runs beside the blocks
#: (:mod:`toolbox.fdi.benchmark.overlap`)
OVERLAPPED_PREFIXES = ("setup:calibration_flights", "setup:calibrate:")


def is_overlapped(name: str) -> bool:
    """Whether the runner runs this set-up stage beside the blocks on a local pool."""
    return name.startswith(OVERLAPPED_PREFIXES)


def projected_wall_s(seconds: Mapping[str, float], runs_done: int, runs: int,
                     workers: int, overlapped: bool = False) -> float:
    """The wall time of ``runs`` runs on ``workers`` idle cores from per-stage seconds
    measured over ``runs_done`` runs: the set-up stages once, the per-run stages scaled
    to ``runs`` and spread evenly over the workers (perfect scaling assumed). With
    ``overlapped`` (a local pool of ``workers`` > 1), the calibration's stages
    (:data:`OVERLAPPED_PREFIXES`) run as one task beside the blocks: the pool's work is
    spread over the workers, but never finishes before that one task."""
    w = max(int(workers), 1)
    over = overlapped and w > 1
    side = sum(v for k, v in seconds.items() if over and is_overlapped(k))
    setup = sum(v for k, v in seconds.items()
                if k.startswith(SETUP_PREFIX) and not (over and is_overlapped(k)))
    per_run = sum(v for k, v in seconds.items() if _is_run_stage(k)) / max(int(runs_done), 1)
    pool = per_run * int(runs)
    return setup + max(side, (pool + side) / w)
