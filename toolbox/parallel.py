"""Running many independent jobs: seeds that do not depend on the number of workers,
chunked maps over local processes or any :class:`concurrent.futures.Executor` (a
``dask.distributed`` client's executor works as well), results streamed to disk as each
chunk finishes, and resuming an interrupted run.

The pieces, from low to high level:

:func:`run_rng`
    The random generator of run ``index`` of a campaign; depends only on
    ``(seed, index)``.
:func:`cap_workers`, :func:`available_cores`
    Local worker counts never exceed the cores this process may use.
:func:`map_chunks`
    Apply ``fn(chunk)`` to every chunk of work, in parallel, results in chunk order.
    With a :class:`ChunkStore` every finished chunk (a DataFrame) is written to disk at
    once, chunks already on disk are not run again, and the returned frames are always
    the ones read back from disk (so a resumed run gives exactly what an uninterrupted
    one gives). On an exception or an interrupt (SIGINT/SIGTERM, see
    :mod:`toolbox.interrupt`) queued chunks are cancelled and the local worker
    processes terminated at once; what finished stays on disk.
:func:`parallel_map`
    The per-item convenience on top (items grouped into chunks, results per item).
:class:`ChunkStore`
    A folder ``DIR`` holding ``manifest.json`` (what is computed: the caller's
    configuration, the seed, a fingerprint of the work list, the number of chunks,
    whether the run completed) and ``chunks/chunk-NNNNNN.parquet``, one file per
    finished chunk, each written to a temporary name and renamed when complete and
    stamped with the store's fingerprint and its index (checked when read back: a chunk
    of another run or a damaged file is a one-line :class:`~toolbox.errors.DataError`
    naming it). An open store holds a lock on its folder (one run at a time).
:func:`connect_scheduler`
    A ``dask.distributed`` client on a scheduler address, probed first so that an
    address where no dask scheduler answers fails in seconds (:mod:`toolbox.scheduler`).

Typical streaming use (the F-16 campaign and the LPPL indicator follow it)::

    chunks = chunked(work_items, 50)
    fp = fingerprint(work_items)
    store = (ChunkStore.open(d, fp, len(chunks)) if resume
             else ChunkStore.create(d, config, fp, len(chunks)))
    frames = map_chunks(fn, chunks, store=store, workers=2, weights=[len(c) for c in chunks])
    store.mark_complete()
    result = pd.concat(frames)

``fn`` must be a picklable module-level function (or a ``functools.partial`` of one)
returning a DataFrame when a store is used; each chunk's result must depend only on
the chunk (draw random numbers from :func:`run_rng`), never on the worker.
"""
from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import os
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence

import numpy as np

from toolbox import interrupt
from toolbox.errors import DataError, InputError
from toolbox.progress import Progress
from toolbox.scheduler import SCHEDULER_TIMEOUT_S, connect_scheduler

__all__ = ["run_rng", "available_cores", "default_workers", "cap_workers", "chunked",
           "fingerprint", "ChunkStore", "map_chunks", "parallel_map", "make_executor",
           "connect_scheduler", "SCHEDULER_TIMEOUT_S", "check_new_folder",
           "read_stamped_parquet"]


def run_rng(seed: int, index: int) -> np.random.Generator:
    """The random generator of run ``index`` in a campaign seeded with ``seed``.

    It depends only on ``(seed, index)``, never on which worker runs it or in which
    order, so a campaign gives the same numbers for any number of workers.
    """
    if seed is None or int(seed) < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, else the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def default_workers() -> int:
    return available_cores()


def cap_workers(requested: Optional[int]) -> tuple:
    """``(workers, note)``: local worker processes capped at the cores; ``note`` is a
    one-line explanation when the request was higher (else None)."""
    cores = available_cores()
    if requested is None:
        return cores, None
    if int(requested) != requested or int(requested) < 1:
        raise InputError(f"workers must be a whole number >= 1, got {requested}")
    n = int(requested)
    if n > cores:
        return cores, (f"more than the {cores} cores; using {cores} worker processes "
                       f"(results do not depend on it)")
    return n, None


def chunked(items: Sequence[Any], size: int) -> List[list]:
    """Consecutive chunks of ``size`` items (the last may be shorter)."""
    if int(size) < 1:
        raise InputError(f"chunk size must be at least 1, got {size}")
    items = list(items)
    return [items[i:i + int(size)] for i in range(0, len(items), int(size))]


def fingerprint(obj: Any) -> str:
    """A stable short hash of a (repr-able) work description, to check a resume."""
    return hashlib.sha256(repr(obj).encode()).hexdigest()[:20]


# --------------------------------------------------------------------------- store
def _visible(p: Path) -> list:
    """The entries of a results folder that count (its lock file does not)."""
    from toolbox.output import LOCK_NAME

    return [q for q in p.iterdir() if q.name != LOCK_NAME]


def check_new_folder(path, flag: str = "--out", resume_hint: str = "") -> None:
    """Refuse (before any work) a folder that cannot take a new run's results: a file,
    a folder that is not empty (``resume_hint`` says how to continue an earlier run
    found there), a missing or read-only parent."""
    p = Path(path)
    if str(path).strip() == "":
        raise InputError(f"{flag} needs a folder name (got an empty one)")
    if p.exists() and not p.is_dir():
        raise InputError(f"{flag} {path} is a file; give a folder")
    if p.is_dir():
        from toolbox.output import refuse_if_busy

        refuse_if_busy(p, flag)
        if _visible(p):
            raise InputError(f"{flag} {path} is not empty{resume_hint}; give a new folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise InputError(f"{flag} {path} is not writable")
        return
    parent = p.parent if str(p.parent) != "" else Path(".")
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{flag} {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {path}: cannot create it, {parent} is not writable")


class ChunkStore:
    """Finished chunks of a long computation, one Parquet file each, in a folder.

    Use :meth:`create` for a new run and :meth:`open` to resume one. ``config`` is any
    JSON-serialisable description (flags, seed) kept in ``manifest.json``.

    While a store is open its folder is locked (:func:`toolbox.output.lock_folder`): a
    second process creating or resuming it is refused. Every chunk file carries the
    store's fingerprint and its index in its Parquet metadata, and is checked when read:
    a chunk of another run (other settings or seed) copied in, a truncated or unreadable
    one is a :class:`~toolbox.errors.DataError` naming the file.
    """

    MANIFEST = "manifest.json"

    def __init__(self, path: Path, manifest: Dict[str, Any]):
        self.path = Path(path)
        self.manifest = manifest

    # ---- construction
    @classmethod
    def check_new(cls, path, flag: str = "output folder") -> None:
        """Refuse (before any work) a folder that cannot hold a new store."""
        p = Path(path)
        hint = ""
        if p.is_dir() and (p / cls.MANIFEST).exists():
            hint = " (an earlier run: continue it with --resume)"
        check_new_folder(path, flag, hint)

    @classmethod
    def create(cls, path, config: Dict[str, Any], fingerprint: str, n_chunks: int,
               kind: str = "chunks") -> "ChunkStore":
        """A new store in ``path`` (created and locked; refused if it holds anything)."""
        from toolbox.output import lock_folder, unlock_folder

        p = Path(path)
        cls.check_new(path)
        lock_folder(p, "output folder")
        try:
            cls.check_new(path)          # again under the lock: another run may have begun
            (p / "chunks").mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            unlock_folder(p)
            raise InputError(f"cannot create output folder {path}: {exc.strerror or exc}") from None
        except BaseException:
            unlock_folder(p)
            raise
        manifest = {"kind": kind, "fingerprint": fingerprint, "n_chunks": int(n_chunks),
                    "complete": False, "config": config}
        store = cls(p, manifest)
        store._write_manifest()
        return store

    @classmethod
    def read_manifest(cls, path) -> Dict[str, Any]:
        """The manifest of an existing store (to rebuild its configuration), checked."""
        p = Path(path)
        f = p / cls.MANIFEST
        if not f.is_file():
            raise InputError(f"{path} holds no interrupted run (no {cls.MANIFEST})")
        try:
            m = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise DataError(f"{f} is unreadable (truncated or not JSON: "
                            f"{' '.join(str(exc).split())})") from None
        if not isinstance(m, dict):
            raise DataError(f"{f} is not a run manifest (a JSON object expected)")
        checks = {"fingerprint": str, "n_chunks": int, "complete": bool, "config": dict,
                  "kind": str}
        for k, t in checks.items():
            v = m.get(k)
            if not isinstance(v, t) or (t is int and isinstance(v, bool)):
                raise DataError(f"{f}: {k} is {v!r}, not a {t.__name__}; the manifest is "
                                f"damaged (start a new folder)")
        if m["n_chunks"] < 0:
            raise DataError(f"{f}: n_chunks is {m['n_chunks']}; the manifest is damaged")
        return m

    @classmethod
    def open(cls, path, fingerprint: str, n_chunks: int) -> "ChunkStore":
        """An existing store, locked and checked to hold the same work (fingerprint,
        chunks)."""
        from toolbox.output import lock_folder, unlock_folder

        manifest = cls.read_manifest(path)
        if manifest.get("fingerprint") != fingerprint or manifest.get("n_chunks") != n_chunks:
            raise InputError(f"{path} holds a different computation than this one; resume "
                             f"with the same settings or start a new folder")
        lock_folder(path, "--resume")
        try:
            manifest = cls.read_manifest(path)   # as it is now that we hold the folder
        except BaseException:
            unlock_folder(path)
            raise
        return cls(Path(path), manifest)

    def close(self) -> None:
        """Release the folder's lock (also released when the process ends)."""
        from toolbox.output import unlock_folder

        unlock_folder(self.path)

    # ---- contents
    @property
    def config(self) -> Dict[str, Any]:
        return self.manifest.get("config", {})

    @property
    def complete(self) -> bool:
        return bool(self.manifest.get("complete"))

    def _chunk_path(self, i: int) -> Path:
        return self.path / "chunks" / f"chunk-{int(i):06d}.parquet"

    def done(self) -> set:
        """Indices of the chunks on disk."""
        out = set()
        for f in (self.path / "chunks").glob("chunk-*.parquet"):
            try:
                out.add(int(f.stem.split("-")[1]))
            except (IndexError, ValueError):
                continue
        return {i for i in out if i < self.manifest["n_chunks"]}

    def _stamp(self, i: int) -> Dict[str, Any]:
        return {"fingerprint": self.manifest["fingerprint"], "chunk": int(i),
                "n_chunks": int(self.manifest["n_chunks"])}

    def write(self, i: int, frame) -> None:
        """Store chunk ``i`` (a DataFrame) atomically, stamped with this store's
        fingerprint and the chunk's index."""
        import pandas as pd

        from toolbox.output import write_parquet

        if not isinstance(frame, pd.DataFrame):
            raise InputError(f"a stored chunk must be a DataFrame, got {type(frame).__name__}")
        write_parquet(frame, str(self._chunk_path(i)), flag="chunk", index=True,
                      metadata=self._stamp(i))

    def read(self, i: int):
        """Chunk ``i``, checked to be this store's (:class:`DataError` naming the file
        otherwise)."""
        f = self._chunk_path(i)
        frame, meta = read_stamped_parquet(f)
        want = self._stamp(i)
        if meta is None:
            raise DataError(f"{f} was not written by this run (no run stamp); remove it to "
                            f"compute that chunk again, or start a new folder")
        for k in ("fingerprint", "chunk", "n_chunks"):
            if meta.get(k) != want[k]:
                raise DataError(f"{f} belongs to another run ({k} {meta.get(k)!r}, this run's "
                                f"{want[k]!r}: other settings or seed); remove it to compute "
                                f"that chunk again, or start a new folder")
        return frame

    def mark_complete(self, **extra) -> None:
        """Record that every chunk finished (and any summary given)."""
        self.manifest["complete"] = True
        self.manifest.update(extra)
        self._write_manifest()

    def _write_manifest(self) -> None:
        from toolbox.output import write_text

        write_text(json.dumps(self.manifest, indent=1, sort_keys=True, default=str) + "\n",
                   str(self.path / self.MANIFEST), flag="manifest")


def read_stamped_parquet(path):
    """``(frame, stamp)`` of a Parquet file written with
    :func:`toolbox.output.write_parquet` (``stamp``: its ``faultcast`` metadata, or None);
    a truncated or unreadable file is a :class:`DataError` naming it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    f = Path(path)
    try:
        table = pq.read_table(f)
        frame = table.to_pandas()
    except FileNotFoundError:
        raise DataError(f"{f} is missing") from None
    except (OSError, ValueError, pa.ArrowException) as exc:
        raise DataError(f"{f} is unreadable (truncated or not Parquet: "
                        f"{' '.join(str(exc).split())[:160]}); remove it to compute it again") from None
    raw = (table.schema.metadata or {}).get(b"faultcast")
    if raw is None:
        return frame, None
    try:
        meta = json.loads(raw.decode())
    except ValueError:
        raise DataError(f"{f}: its run stamp is damaged; remove it to compute it again") from None
    return frame, meta if isinstance(meta, dict) else None


# --------------------------------------------------------------------------- executors
def _worker_init(parent_pid: Optional[int] = None, init: Optional[Callable[[], None]] = None) -> None:
    interrupt.worker_init()
    from toolbox import progress

    progress.suppress()
    if parent_pid is not None:
        interrupt.exit_with_parent(parent_pid)
    if init is not None:
        init()


def make_executor(workers: int, initializer: Optional[Callable[[], None]] = None
                  ) -> cf.ProcessPoolExecutor:
    """A local process pool whose workers leave SIGINT to the parent, draw no progress
    bars of their own and end when the parent process ends, however it ends (SIGKILL
    included: :func:`toolbox.interrupt.exit_with_parent`). ``initializer`` (picklable)
    runs in each worker after that."""
    return cf.ProcessPoolExecutor(max_workers=int(workers), initializer=_worker_init,
                                  initargs=(os.getpid(), initializer))


def _stop_pool(ex: cf.ProcessPoolExecutor) -> None:
    """Cancel queued work and terminate the pool's processes now."""
    procs = list((getattr(ex, "_processes", None) or {}).values())
    for p in procs:
        try:
            p.terminate()
        except Exception:  # pragma: no cover - already gone
            pass
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        try:
            p.join(timeout=1.0)
            if p.is_alive():
                p.kill()
        except Exception:  # pragma: no cover
            pass


def _as_completed(futs):
    try:
        return cf.as_completed(futs)
    except TypeError:  # futures of another kind: wait in order
        return iter(futs)


def map_chunks(fn: Callable[[Any], Any], chunks: Sequence[Any], *,
               store: Optional[ChunkStore] = None, executor: Optional[cf.Executor] = None,
               workers: Optional[int] = None, desc: str = "",
               progress: Optional[bool] = None,
               weights: Optional[Sequence[int]] = None, unit: str = "it",
               initializer: Optional[Callable[[], None]] = None) -> List[Any]:
    """Apply ``fn`` to every chunk and return the results in chunk order.

    Parameters
    ----------
    fn : callable
        Picklable function of one chunk (with ``store``: returning a DataFrame).
    chunks : sequence
        The chunks of work (each submitted as one task).
    store : ChunkStore, optional
        Stream results to disk: chunks already stored are skipped, each finished chunk
        is written at once, and every returned frame is the one read back from disk.
    executor : concurrent.futures.Executor, optional
        Where to run (e.g. ``distributed.Client(address).get_executor()``). ``None``:
        in this process when ``workers`` is 1, else a local process pool of
        ``workers`` processes (capped at the cores and at the number of chunks).
    workers : int, optional
        Local processes (default: the cores).
    desc, progress : str, bool or None
        Progress bar label; ``None`` draws it only on a terminal.
    weights : sequence of int, optional
        Units of each chunk for the progress bar (e.g. runs per chunk; default 1).
    unit : str
        Name of a unit on the bar ("run", "fit").
    initializer : callable, optional
        Picklable; run once in each local worker process before its first chunk (e.g.
        to hand every worker a large object once instead of with every chunk). Not run
        for an ``executor`` nor in this process.

    Notes
    -----
    On any exception, ``KeyboardInterrupt`` or :class:`toolbox.errors.Interrupted`, queued
    chunks are cancelled and a local pool's processes terminated before it propagates.
    """
    chunks = list(chunks)
    n = len(chunks)
    w = [1] * n if weights is None else [int(x) for x in weights]
    if len(w) != n:
        raise InputError(f"{len(w)} weights for {n} chunks")
    results: List[Any] = [None] * n
    todo = list(range(n))
    if store is not None:
        done = store.done()
        todo = [i for i in todo if i not in done]
    nw, _ = cap_workers(workers)
    nw = max(1, min(nw, len(todo) or 1))

    def finish(i, res):
        if store is not None:
            store.write(i, res)
            res = None          # read back below, so resumed and fresh runs agree
        results[i] = res

    with Progress(sum(w), desc, progress, unit=unit) as bar:
        pending = set(todo)
        bar.update(sum(w[i] for i in range(n) if i not in pending))
        if executor is None and nw == 1:
            for i in todo:
                interrupt.check()
                finish(i, fn(chunks[i]))
                bar.update(w[i])
        elif todo:
            own = executor is None
            ex = make_executor(nw, initializer) if own else executor
            futs: Dict[Any, int] = {}
            try:
                futs = {ex.submit(fn, chunks[i]): i for i in todo}
                for fut in _as_completed(list(futs)):
                    interrupt.check()
                    i = futs[fut]
                    finish(i, fut.result())
                    bar.update(w[i])
            except BaseException:
                for f in futs:
                    f.cancel()
                if own:
                    _stop_pool(ex)
                    own = False
                raise
            finally:
                if own:
                    ex.shutdown(wait=True)
    if store is not None:
        results = [store.read(i) for i in range(n)]
    return results


def parallel_map(fn: Callable[[Any], Any], items: Sequence[Any], *,
                 executor: Optional[cf.Executor] = None, workers: Optional[int] = None,
                 chunksize: Optional[int] = None, desc: str = "",
                 progress: Optional[bool] = None, weights: Optional[Sequence[int]] = None,
                 unit: str = "it", initializer: Optional[Callable[[], None]] = None
                 ) -> List[Any]:
    """Apply ``fn`` to every item, in parallel, and return the results in item order.

    Parameters
    ----------
    fn : callable
        A picklable (module-level) function of one item.
    items : sequence
        The work items.
    executor : concurrent.futures.Executor, optional
        Where to run (see :func:`map_chunks`).
    workers : int, optional
        Number of local processes (default: the number of cores; capped at the cores).
    chunksize : int, optional
        Items per submitted task (default: about four tasks per worker).
    weights, unit : sequence of int, str, optional
        Units of each item on the progress bar (e.g. runs per block) and their name.
    initializer : callable, optional
        Run once in each local worker process (see :func:`map_chunks`).
    """
    items = list(items)
    n = len(items)
    if workers is not None and int(workers) < 1:
        raise InputError(f"workers must be at least 1, got {workers}")
    nw, _ = cap_workers(workers)
    if chunksize is None:
        chunksize = max(1, -(-n // (4 * nw))) if n else 1
    chunks = chunked(items, int(chunksize)) if n else []
    iw = [1] * n if weights is None else [int(x) for x in weights]
    if len(iw) != n:
        raise InputError(f"{len(iw)} weights for {n} items")
    cw, k = [], 0
    for c in chunks:
        cw.append(sum(iw[k:k + len(c)]))
        k += len(c)
    parts = map_chunks(partial_apply(fn), chunks, executor=executor, workers=nw, desc=desc,
                       progress=progress, weights=cw, unit=unit, initializer=initializer)
    return [r for part in parts for r in part]


class partial_apply:
    """``fn`` applied to each item of a chunk (picklable)."""

    def __init__(self, fn: Callable[[Any], Any]):
        self.fn = fn

    def __call__(self, chunk: Iterable[Any]) -> List[Any]:
        out = []
        for it in chunk:
            out.append(self.fn(it))
        return out
