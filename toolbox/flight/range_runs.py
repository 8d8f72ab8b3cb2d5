"""Many runs of a range scenario, summarised one row per run, streamed to disk.

:func:`fly_runs` flies runs ``0..N-1`` of a campaign seed block by block (each block
vectorised by :func:`toolbox.flight.range.simulate_scenario_batch`) and keeps only each
run's summary (:func:`toolbox.flight.range.batch_summary`). With a
:class:`toolbox.parallel.ChunkStore` every finished block's rows are written at once, so
an interrupted run continues where it stopped and gives exactly the numbers of an
uninterrupted one; local processes, a ``dask.distributed`` executor and one process all
give the same rows.
"""
from __future__ import annotations

from typing import Optional, Sequence

import pandas as pd

from toolbox.errors import DataError, InputError

__all__ = ["summary_block", "fly_runs", "runs_fingerprint", "RUNS_BLOCK"]

#: runs flown side by side in one task
RUNS_BLOCK = 8


def summary_block(job) -> pd.DataFrame:
    """The summary rows of runs ``indices`` of ``(cfg, seed, indices)`` (picklable)."""
    from toolbox.flight.range import batch_summary, simulate_scenario_batch

    cfg, seed, indices = job
    indices = list(indices)
    meas, truth = simulate_scenario_batch(cfg, int(seed), len(indices), workers=1,
                                          block=len(indices), progress=False,
                                          first_index=indices[0])
    df = batch_summary(cfg, meas, truth, int(seed)).reset_index(drop=True)
    df.insert(0, "run", indices)
    return df


def runs_fingerprint(cfg, seed: int, runs: int, block: int = RUNS_BLOCK) -> str:
    """What a stored set of runs is of: the scenario's configuration, seed, runs, block."""
    from toolbox.parallel import fingerprint

    return fingerprint(("fly runs", cfg, int(seed), int(runs), int(block)))


def _check(path, indices: Sequence[int], seed: int, frame: pd.DataFrame) -> None:
    if "run" not in frame.columns or "seed" not in frame.columns:
        raise DataError(f"{path} is not a block of fly runs (no run/seed columns)")
    if frame["run"].tolist() != list(indices) or not (frame["seed"] == int(seed)).all():
        raise DataError(f"{path} holds other runs than this block (run indices or seed "
                        f"differ); remove it to fly that block again, or start anew")


def fly_runs(cfg, seed: int, runs: int, *, workers: Optional[int] = 1, executor=None,
             store=None, progress: Optional[bool] = None,
             block: int = RUNS_BLOCK) -> pd.DataFrame:
    """One summary row per run (index ``run``) of runs ``0..runs-1`` of campaign ``seed``.

    ``store`` (a :class:`toolbox.parallel.ChunkStore` made with :func:`runs_fingerprint`
    and one chunk per block) keeps every finished block and skips those already there.
    """
    from toolbox.flight.range import _cached_prepared
    from toolbox.parallel import chunked, map_chunks

    if int(runs) < 1:
        raise InputError("a batch needs at least one run")
    _cached_prepared(cfg)      # validate (and fail) before spreading work
    blocks = chunked(list(range(int(runs))), int(block))
    jobs = [(cfg, int(seed), b) for b in blocks]
    frames = map_chunks(summary_block, jobs, store=store, executor=executor, workers=workers,
                        desc="range", progress=progress, weights=[len(b) for b in blocks],
                        unit="run")
    if store is not None:
        for i, (b, f) in enumerate(zip(blocks, frames)):
            _check(store._chunk_path(i), b, seed, f)
    return pd.concat(frames, ignore_index=True).set_index("run")


def n_blocks(runs: int, block: int = RUNS_BLOCK) -> int:
    return -(-int(runs) // int(block))
