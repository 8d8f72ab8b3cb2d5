"""The multi-scale DS LPPLS confidence indicator at every trading day, at scale.

At each end date ``t2`` the LPPLS model is fitted (by the batched
:mod:`~toolbox.markets.lppl.engine`) on every window length of
:meth:`MultiScaleOptions.lengths` (125..750 trading days in steps of 5 by default: 126
fits a day); the positive-bubble confidence is the share of those fits that qualify
(:class:`~toolbox.markets.lppl.common.Filters`, a named preset: by default condition 1 of
Sornette et al. 2015, tc in [t2 - 0.05 dt, t2 + 0.1 dt], m in [0.01, 1.2], omega in
[2, 25], at least 2.5 oscillations, damping at least 0.8, relative error at most 5%, a
trend, and the optimum inside the search box) with ``B < 0``, the negative-bubble
confidence the share with ``B > 0`` (Sornette et al. 2015; Zhang et al. 2016). The
search box contains the filter with a margin (by default tc in [t2 - 0.2 dt, t2 + 0.5 dt],
m in [0.001, 2], omega in [1, 50]), so an implausible optimum lands outside the filter
or on the box's edge and is rejected instead of being pinned to the box and accepted.

End dates are cut into chunks processed by the pure, picklable :func:`fit_chunk`, so
local processes (:mod:`concurrent.futures`) or a ``dask.distributed`` scheduler run the
same tasks and give the same numbers. With ``out`` every finished chunk is written at
once as Parquet beside ``config.json`` (the options, the data's fingerprint and the
seed); ``resume`` continues such a folder and gives exactly the numbers of an
uninterrupted run. SIGINT/SIGTERM stop the run between end dates, polish batches or
chunks; queued chunks are cancelled and worker processes ended.
"""
from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np
import pandas as pd

from toolbox.errors import DataError, FitError, InputError
from toolbox.markets.lppl.common import (Filters, LpplsBounds, _interrupts, _stop, decimal_year, prepare_window,
                                        stop_requested)
from toolbox.markets.lppl.engine import FIT_COLUMNS, EngineOptions, Interrupted, fit_end_dates
from toolbox.markets.lppl.warm import chunk_ends

__all__ = ["MultiScaleOptions", "MultiScaleIndicator", "multiscale_indicator", "fit_chunk", "ChunkTask", "chunk_ends",
           "confidence_table", "stop_requested"]

SEED = 0  #: the engine draws no random numbers; recorded beside the results for the contract


@dataclass(frozen=True)
class MultiScaleOptions:
    """Window lengths (observations, inclusive ``window_min..window_max`` in steps of
    ``window_step``), the step between end dates (``day_step`` trading days, anchored at
    the last date), end dates per chunk, and the engine's options."""
    window_min: int = 125
    window_max: int = 750
    window_step: int = 5
    day_step: int = 1
    chunk_days: int = 20
    engine: EngineOptions = field(default_factory=EngineOptions)

    def check(self) -> None:
        for nm in ("window_min", "window_max", "window_step", "day_step", "chunk_days"):
            v = getattr(self, nm)
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise InputError(f"{nm} must be a positive integer, got {v!r}")
        if self.window_min < 20:
            raise InputError(f"window_min must be at least 20 observations, got {self.window_min}")
        if self.window_max < self.window_min:
            raise InputError(f"window_max ({self.window_max}) must be at least window_min ({self.window_min})")
        self.engine.check()

    def lengths(self) -> List[int]:
        return list(range(self.window_max, self.window_min - 1, -self.window_step))

    def to_dict(self) -> Dict[str, object]:
        return json.loads(json.dumps(asdict(self)))

    @classmethod
    def from_dict(cls, d: Dict[str, object]) -> "MultiScaleOptions":
        e = dict(d["engine"])
        b = e.pop("bounds")
        f = e.pop("filters")
        eng = EngineOptions(bounds=LpplsBounds(**{k: tuple(v) if isinstance(v, list) else v for k, v in b.items()}),
                            filters=Filters(**{k: tuple(v) if isinstance(v, list) else v for k, v in f.items()}),
                            **e)
        return cls(**{k: v for k, v in d.items() if k != "engine"}, engine=eng)


@dataclass(frozen=True)
class ChunkTask:
    """One chunk: the prices it needs and the end dates (positions in them) to fit."""
    index: int
    dates: np.ndarray          # datetime64[ns]
    price: np.ndarray
    ends: np.ndarray           # positions into dates/price
    lengths: tuple
    engine: EngineOptions

    @property
    def n_fits(self) -> int:
        return len(self.ends) * len(self.lengths)


def fit_chunk(task: ChunkTask) -> pd.DataFrame:
    """All fits of one chunk (pure: the same task gives the same frame anywhere)."""
    dates = pd.DatetimeIndex(task.dates)
    t = decimal_year(dates)
    rows = fit_end_dates(dates, task.price, t, task.ends, task.lengths, task.engine, should_stop=stop_requested)
    df = pd.DataFrame(rows, columns=list(FIT_COLUMNS))
    df["end"] = pd.to_datetime(df["end"])
    df["start"] = pd.to_datetime(df["start"])
    return df


def confidence_table(fits: pd.DataFrame, price: pd.Series) -> pd.DataFrame:
    """Per end date: the number of fits and the positive / negative bubble confidence."""
    q = fits["qualified"].astype(bool)
    g = pd.DataFrame({"end": fits["end"], "pos": q & (fits["B"] < 0), "neg": q & (fits["B"] > 0)}).groupby("end")
    tb = pd.DataFrame({"price": price.reindex(g.size().index).to_numpy(), "n_fits": g.size(),
                       "pos_conf": g["pos"].mean(), "neg_conf": g["neg"].mean()})
    tb.index.name = "end"
    return tb


@dataclass(frozen=True)
class MultiScaleIndicator:
    """Fits (one row per end date and length), the confidence table, timing."""
    fits: pd.DataFrame
    table: pd.DataFrame
    seconds: float
    fits_computed: int
    options: MultiScaleOptions
    #: the runs recorded in the results folder (this one last): fits computed, seconds,
    #: workers, the kernels' build (``simd``, ``scalar`` or ``numpy``; None on dask, where
    #: each worker picks its own), whether it finished; empty without a folder
    runs: tuple = ()

    @property
    def recorded_fits(self) -> int:
        """Fits computed over the recorded runs of the folder (its whole history)."""
        return int(sum(r["fits_computed"] for r in self.runs))

    @property
    def recorded_seconds(self) -> float:
        """Wall-clock seconds of those runs."""
        return float(sum(r["seconds"] for r in self.runs))

    def to_pandas(self) -> pd.DataFrame:
        return self.table

    def plot(self, series: Optional[pd.Series] = None, ax=None, crashes: Sequence[pd.Timestamp] = ()):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(10, 4))
        tb = self.table
        if series is not None:
            s = series.loc[tb.index[0]:tb.index[-1]]
            ax.semilogy(s.index, s.to_numpy(), color="k", lw=0.6, label="close")
            ax.set_ylabel("index level (points, log scale)")
            for i, c in enumerate(crashes):
                ax.axvline(c, color="tab:blue", lw=0.6, ls="--", label="crash peak" if i == 0 else None)
            ax2 = ax.twinx()
        else:
            ax2 = ax
        ax2.fill_between(tb.index, 0, tb["pos_conf"], color="tab:red", alpha=0.6, lw=0, label="positive bubble")
        ax2.fill_between(tb.index, 0, -tb["neg_conf"], color="tab:green", alpha=0.6, lw=0, label="negative bubble")
        ax2.set_ylabel("DS LPPLS confidence (share of qualified fits)")
        ax.set_xlabel("end date")
        ax2.set_xlabel("end date")  # the twin shares the x axis (same label, drawn once)
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = (ax2.get_legend_handles_labels() if ax2 is not ax else ([], []))
        ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=7)
        return ax


def _fingerprint(series: pd.Series) -> Dict[str, object]:
    h = hashlib.sha256(np.ascontiguousarray(series.to_numpy(float)).tobytes())
    h.update(np.ascontiguousarray(series.index.asi8).tobytes())
    return {"name": str(series.name), "first": str(series.index[0].date()), "last": str(series.index[-1].date()),
            "n_obs": int(series.size), "sha256": h.hexdigest()}


def _end_positions(n_total: int, p0: int, p1: int, opts: MultiScaleOptions, dates) -> np.ndarray:
    first_full = opts.window_max - 1
    if p1 < opts.window_min - 1:
        raise FitError(f"{p1 + 1} observations up to {dates[p1].date()}, fewer than the smallest window "
                       f"of {opts.window_min}")
    if p1 < first_full:
        raise FitError(f"{p1 + 1} observations up to {dates[p1].date()}, fewer than the longest window of "
                       f"{opts.window_max} (choose a later end or a shorter window_max)")
    lo = max(p0, first_full)
    return np.arange(p1, lo - 1, -opts.day_step)[::-1]


def _chunk_path(out: Path, i: int) -> Path:
    return out / f"fits_{i:05d}.parquet"


def _write_parquet(df: pd.DataFrame, path: Path, stamp: Optional[Dict[str, object]] = None) -> None:
    from toolbox.output import write_parquet

    write_parquet(df, str(path), flag=path.name, index=False, metadata=stamp)


def _config_hash(config: Dict[str, object]) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:20]


def _read_config(path: Path, flag: str) -> Dict[str, object]:
    cfg = path / "config.json"
    if not cfg.is_file():
        raise InputError(f"{flag} {path}: no config.json there (not a results folder)")
    try:
        old = json.loads(cfg.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DataError(f"{cfg} is unreadable (truncated or not JSON: {' '.join(str(exc).split())}); "
                        f"start a new folder") from None
    if not isinstance(old, dict) or not isinstance(old.get("options"), dict):
        raise DataError(f"{cfg} is not an indicator configuration; start a new folder")
    return old


def check_results_folder(path) -> None:
    """Check an indicator results folder as a resume would read it (``config.json``,
    every chunk file readable and stamped with that configuration, ``runs.json``):
    :class:`DataError` naming the first damaged or foreign file."""
    from toolbox.parallel import read_stamped_parquet

    path = Path(path)
    config = _read_config(path, "results folder")
    want = _config_hash(config)
    for f in sorted(path.glob("fits_*.parquet")):
        _, stamp = read_stamped_parquet(f)
        if not stamp or stamp.get("config") != want:
            raise DataError(f"{f} belongs to another run (other settings or data) or was not "
                            f"written by this version; remove it to compute it again")
    _read_runs(path)


def _prepare_out(out: Optional[Path], resume: Optional[Path], config: Dict[str, object]) -> Optional[Path]:
    """The results folder, locked for this run (:func:`toolbox.output.lock_folder`): a
    second run on the same folder is refused while this one runs."""
    from toolbox.output import lock_folder, unlock_folder, write_text
    from toolbox.parallel import check_new_folder

    if resume is not None:
        resume = Path(resume)
        _read_config(resume, "--resume")
        lock_folder(resume, "--resume")
        try:
            old = _read_config(resume, "--resume")
            if old != config:
                diff = sorted(k for k in set(old) | set(config) if old.get(k) != config.get(k))
                raise InputError(f"--resume {resume}: the folder was written with other settings "
                                 f"({', '.join(diff)})")
        except BaseException:
            unlock_folder(resume)
            raise
        return resume
    if out is None:
        return None
    out = Path(out)

    def check():
        if out.is_dir():
            from toolbox.output import refuse_if_busy

            refuse_if_busy(out, "--out")
        if out.is_dir() and ((out / "config.json").is_file() or any(out.glob("fits_*.parquet"))):
            raise InputError(f"--out {out} already holds results; use --resume {out} to continue them "
                             f"(with the same settings)")
        check_new_folder(out, "--out")

    check()
    lock_folder(out, "--out")
    try:
        check()                      # again under the lock: another run may have begun
        write_text(json.dumps(config, indent=1, sort_keys=True), str(out / "config.json"), flag="config.json")
    except BaseException:
        unlock_folder(out)
        raise
    return out


def _check_chunk(path: Path, df: pd.DataFrame, stamp, want_stamp: Dict[str, object], ends_dates, lengths) -> None:
    """A stored chunk must be this run's: its stamp (configuration hash, chunk index)
    and its content (the chunk's end dates, every window length)."""
    if not stamp:
        raise DataError(f"{path} was not written by this run (no run stamp); remove it to compute it again")
    for k in ("config", "chunk", "n_chunks"):
        if stamp.get(k) != want_stamp[k]:
            raise DataError(f"{path} belongs to another run ({k} {stamp.get(k)!r}, this run's "
                            f"{want_stamp[k]!r}: other settings or data); remove it to compute it again")
    missing = [c for c in FIT_COLUMNS if c not in df.columns]
    if missing:
        raise DataError(f"{path} lacks the column(s) {', '.join(missing)}; remove it to compute it again")
    got_ends = pd.DatetimeIndex(pd.to_datetime(df["end"])).unique().sort_values()
    if len(df) != len(ends_dates) * len(lengths) or not got_ends.equals(pd.DatetimeIndex(ends_dates)):
        raise DataError(f"{path} holds other end dates than its chunk of this run; remove it to compute it again")


def multiscale_indicator(series: pd.Series, start=None, end=None, options: Optional[MultiScaleOptions] = None,
                         out=None, resume=None, workers: Optional[int] = None, scheduler: Optional[str] = None,
                         client=None, progress: Optional[bool] = None) -> MultiScaleIndicator:
    """The DS LPPLS confidence at every ``day_step``-th trading day of ``[start, end]``.

    History before ``start`` feeds the windows; the first end date is the first with
    ``window_max`` observations.

    Parameters
    ----------
    series : pandas.Series
        Prices with a DatetimeIndex.
    options : MultiScaleOptions
    out, resume : path, optional
        Write each chunk as it finishes (``out``, a new or empty folder) or continue a
        folder written before (``resume``, same settings and data).
    workers : int, optional
        Local processes (default: the cores; capped at the cores with a note on stderr).
    scheduler : str, optional
        Address of a ``dask.distributed`` scheduler (``client`` passes an open Client).
    progress : bool, optional
        Progress bar counting fits (default: when stderr is a terminal).

    Raises
    ------
    InputError, DataError, FitError
        Bad options or prices, too little history, a resume folder of other settings.
    """

    opts = options or MultiScaleOptions()
    opts.check()
    win = prepare_window(series, None, end, min_obs=1)
    dates, price = win.dates, win.price
    if not (np.diff(dates.asi8) > 0).all():
        raise DataError("dates must be increasing")
    p1 = dates.size - 1
    p0 = 0 if start is None else int(dates.searchsorted(pd.Timestamp(start)))
    if p0 > p1:
        raise InputError(f"start {pd.Timestamp(start).date()} is after the last date {dates[-1].date()}")
    ends = _end_positions(dates.size, p0, p1, opts, dates)
    lengths = tuple(opts.lengths())
    # the settings a folder is checked against: the options (engine, box and filters
    # included), the preset and box by name, the data, the period and the columns
    config = {"options": opts.to_dict(), "filter": opts.engine.filters.name,
              "search_box": opts.engine.bounds.describe(),
              "data": _fingerprint(pd.Series(price, index=dates, name=series.name)),
              "start": str(dates[p0].date()), "end": str(dates[p1].date()), "seed": SEED,
              "columns": list(FIT_COLUMNS)}
    folder = _prepare_out(out, resume, config)
    chunks = chunk_ends(ends, opts.chunk_days, dates, opts.engine.cold_days)
    # the history of the longest window, and with warm starts that of the block's cold
    # day too (a block of n calendar days holds at most n trading days)
    lo_pad = opts.window_max - 1 + max(0, int(opts.engine.cold_days))

    def task(i):
        ch = chunks[i]
        a = max(0, int(ch[0]) - lo_pad)
        return ChunkTask(i, dates[a:int(ch[-1]) + 1].to_numpy(), price[a:int(ch[-1]) + 1], ch - a, lengths,
                         opts.engine)

    results: Dict[int, pd.DataFrame] = {}
    chash = _config_hash(config)

    def stamp(i):
        return {"config": chash, "chunk": int(i), "n_chunks": len(chunks)}

    if folder is not None:
        from toolbox.parallel import read_stamped_parquet

        try:
            for i in range(len(chunks)):
                p = _chunk_path(folder, i)
                if p.is_file():
                    df, st = read_stamped_parquet(p)
                    _check_chunk(p, df, st, stamp(i), dates[chunks[i]], lengths)
                    results[i] = df
            _read_runs(folder)
        except BaseException:
            _release(folder)
            raise
    todo = [i for i in range(len(chunks)) if i not in results]
    total = int(ends.size) * len(lengths)
    n_fit = sum(len(chunks[i]) * len(lengths) for i in todo)

    def done(i, df, bar):
        results[i] = df
        if folder is not None:
            _write_parquet(df, _chunk_path(folder, i), stamp(i))
        bar.update(len(df))

    t0 = time.perf_counter()
    preloaded = set(results)
    info = {"workers": None}
    finished = False
    try:
        _compute(todo, task, done, total, n_fit, progress, scheduler, client, workers, info)
        finished = True
    except KeyboardInterrupt as exc:
        if folder is not None:
            flag = "--resume" if resume is not None else "--out"
            exc.hint = (f"{len(results)} of {len(chunks)} chunks are stored in {folder}; continue with "
                        f"the same command and --resume {folder}"
                        + (f" instead of --out {folder}" if flag == "--out" else ""))
        raise
    finally:
        seconds = time.perf_counter() - t0
        if folder is not None and todo and info["workers"] is not None:
            now = sum(len(results[i]) for i in results if i not in preloaded)
            build = None if info["workers"] == "dask" else _kernel_build(opts.engine.kernel)
            _record_run(folder, {"fits_computed": int(now), "seconds": round(seconds, 3), "workers": info["workers"],
                                 "kernel_build": build,
                                 "finished": finished, "ended_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
        if folder is not None and not finished:
            _release(folder)
    fits = pd.concat([results[i] for i in range(len(chunks))], ignore_index=True)
    table = confidence_table(fits, pd.Series(price, index=dates))
    if folder is not None:
        try:
            _write_parquet(table.reset_index(), folder / "indicator.parquet", {"config": chash})
            runs = _read_runs(folder)
        finally:
            _release(folder)
    else:
        runs = ()
    return MultiScaleIndicator(fits=fits, table=table, seconds=seconds, fits_computed=n_fit, options=opts, runs=runs)


#: the record of the runs that wrote a results folder (one JSON object a run)
RUNS_FILE = "runs.json"


def _kernel_build(kernel: str) -> str:
    """Which build of the engine's kernels local workers run (``numpy`` when asked)."""
    from toolbox.markets.lppl import native

    return "numpy" if kernel == "numpy" else native.build()


def _release(folder: Path) -> None:
    from toolbox.output import unlock_folder

    unlock_folder(folder)


#: what each record of runs.json holds
_RUN_KEYS = {"fits_computed": int, "seconds": (int, float)}


def _read_runs(folder: Path) -> tuple:
    """The folder's run record; a damaged one is a :class:`DataError` naming it."""
    p = folder / RUNS_FILE
    if not p.is_file():
        return ()
    try:
        runs = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DataError(f"{p} is unreadable (truncated or not JSON: {' '.join(str(exc).split())}); "
                        f"remove it (it only records the runs)") from None
    ok = isinstance(runs, list) and all(
        isinstance(r, dict) and all(isinstance(r.get(k), t) and not isinstance(r.get(k), bool)
                                    for k, t in _RUN_KEYS.items()) for r in runs)
    if not ok:
        raise DataError(f"{p} is not a run record (a list of runs with fits_computed and seconds); "
                        f"remove it (it only records the runs)")
    return tuple(runs)


def _record_run(folder: Path, rec: Dict[str, object]) -> None:
    """Append ``rec`` to the folder's run record (:func:`toolbox.output.write_text`: the
    whole file written aside, then renamed)."""
    from toolbox.output import write_text

    try:
        write_text(json.dumps(list(_read_runs(folder)) + [rec], indent=1), str(folder / RUNS_FILE), flag="runs.json")
    except (OSError, DataError):  # OutputError included: a courtesy, the results are already written
        pass


def _compute(todo, task, done, total, n_fit, progress, scheduler, client, workers, info):
    """Fit the chunks ``todo`` locally or on dask (``info["workers"]`` says where)."""
    from toolbox.progress import Progress

    with _interrupts() as got, Progress(total, "LPPLS fits", progress) as bar:
        bar.update(total - n_fit)
        if scheduler is not None or client is not None:
            info["workers"] = "dask"
            _run_dask(todo, task, done, bar, scheduler, client, got)
        else:
            nw = _workers(workers, len(todo))
            info["workers"] = nw
            if nw == 1:
                for i in todo:
                    try:
                        df = fit_chunk(task(i))
                    except Interrupted:
                        _stop(got)
                    done(i, df, bar)
                    if stop_requested():
                        _stop(got)
            else:
                _run_pool(todo, task, done, bar, nw, got)


def _workers(workers: Optional[int], n_tasks: int) -> int:
    cores = max(1, os.cpu_count() or 1)
    if workers is None:
        nw = cores
    else:
        if int(workers) < 1:
            raise InputError(f"workers must be at least 1, got {workers}")
        nw = int(workers)
        if nw > cores:
            print(f"note: {nw} workers requested, {cores} cores: using {cores}", file=sys.stderr)
            nw = cores
    return max(1, min(nw, n_tasks))


def _run_pool(todo, task, done, bar, nw, got):
    from toolbox.parallel import make_executor

    ex = make_executor(nw)
    futs = {}
    try:
        pending = list(todo)
        while pending and len(futs) < 2 * nw:  # a bounded queue: cancelling loses little
            i = pending.pop(0)
            futs[ex.submit(fit_chunk, task(i))] = i
        while futs:
            fin, _ = cf.wait(list(futs), timeout=0.2, return_when=cf.FIRST_COMPLETED)
            if stop_requested():
                _stop(got)
            for f in fin:
                i = futs.pop(f)
                done(i, f.result(), bar)
                if pending:
                    j = pending.pop(0)
                    futs[ex.submit(fit_chunk, task(j))] = j
    finally:
        for f in futs:
            f.cancel()
        procs = list(getattr(ex, "_processes", {}).values())
        if stop_requested():
            for p in procs:
                p.terminate()
        ex.shutdown(wait=True, cancel_futures=True)


def _run_dask(todo, task, done, bar, scheduler, client, got):
    try:
        import distributed
    except ImportError:  # pragma: no cover
        raise InputError("--scheduler needs the 'distributed' package") from None
    own = client is None
    if own:
        from toolbox.parallel import connect_scheduler

        def poll():
            if stop_requested():
                _stop(got)

        client = connect_scheduler(scheduler, poll=poll)
    futs = {}
    try:
        futs = {client.submit(fit_chunk, task(i), pure=False, key=f"lppl-chunk-{i}-{time.time_ns()}"): i
                for i in todo}
        ac = distributed.as_completed(list(futs))
        while not ac.is_empty():
            if stop_requested():
                _stop(got)
            batch = ac.next_batch(block=False) if ac.has_ready() else []
            if not batch:
                time.sleep(0.05)
                continue
            for f in batch:
                done(futs[f], f.result(), bar)
    finally:
        if stop_requested() and futs:
            client.cancel(list(futs))
        if own:
            client.close()
