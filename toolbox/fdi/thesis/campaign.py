"""Study harness for fault-detection campaigns: many runs over seeds, fault codes, fault
types, onsets and magnitudes, in parallel on any :class:`concurrent.futures.Executor`,
gathered into a tidy :class:`pandas.DataFrame`, with the summaries the studies report.

Contract with a model
    A *run function* is a picklable, module-level function ``run_fn(spec: RunSpec)``
    returning a :class:`RunOutcome` (or a mapping with its fields). It must draw every
    random number from ``toolbox.parallel.run_rng(spec.seed, spec.index)`` so that a run
    depends only on its spec, never on the worker or the number of workers.
    :func:`outcome_from_detection` fills a :class:`RunOutcome` from a
    :class:`toolbox.fdi.decision.detection.DetectionResult`.

A complete synthetic example (a stable linear 3-actuator system with input noise,
Kalman innovations or open-loop residuals, chi-square detection and residual
characteristics) is :func:`toolbox.fdi.thesis.synthetic.synthetic_run`; the tests use it, and a
real model plugs in the same way:

1. once per flight condition (cached at module level, so every worker builds it once):
   the linear model -> :func:`toolbox.fdi.residuals.kalman.observable_subsystem` ->
   :func:`toolbox.fdi.residuals.kalman.design_kalman`; fault-free calibration runs with a seed of
   their own -> ``V`` (:func:`toolbox.fdi.decision.detection.estimate_covariance`, or the filter's
   ``S``) and :func:`toolbox.fdi.isolation.signatures.thresholds_from_fault_free`;
2. per run: simulate with ``run_rng(spec.seed, spec.index)``, form the residual
   ``(n_steps, p)``, call :func:`toolbox.fdi.decision.detection.chi2_detect` and
   :func:`toolbox.fdi.isolation.signatures.characteristics`, return :func:`outcome_from_detection`;
3. :func:`run_campaign` over training specs, :func:`toolbox.fdi.thesis.summaries.signatures_from_campaign`,
   :func:`toolbox.fdi.isolation.signatures.build_isolator`, then :func:`run_campaign` over held-out
   specs, :func:`toolbox.fdi.thesis.summaries.isolate_campaign` and the summaries (:mod:`toolbox.fdi.thesis.summaries`).
"""
from __future__ import annotations

import concurrent.futures as cf
import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from toolbox.errors import InputError
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")

__all__ = [
    "FAULT_TYPES", "RunSpec", "RunOutcome", "make_specs", "fault_free_specs", "outcome_from_detection", "run_campaign", "campaign_chunks", "check_specs",
]

#: Actuator fault types (lock-in-place, float, hard-over, loss of effectiveness).
FAULT_TYPES = ("lock", "float", "hardover", "loe")
NO_FAULT = "none"


# --------------------------------------------------------------------------- specs
@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign.

    Attributes
    ----------
    index : int
        Seed index: the run's random numbers come from ``run_rng(seed, index)``.
    seed : int
        Campaign seed.
    fault_code : str
        ``"none"`` or a code (``"F1".."F7"``).
    fault_type : str
        ``"none"`` or one of :data:`FAULT_TYPES` (sensor fault types may be used by
        models that define them).
    onset_s : float
        Fault onset (s).
    magnitude : float
        Type-specific size (e.g. the stuck position as a fraction of the limit for
        lock-in-place, the remaining gain for loss of effectiveness); NaN: the model's
        default.
    duration_s : float
        Length of the run (s).
    residual : str
        Residual generator name (e.g. ``"kalman"``, ``"open-loop"``).
    extra : tuple of (str, value) pairs
        Model-specific options (hashable), read with :meth:`option`.
    """

    index: int
    seed: int
    fault_code: str = NO_FAULT
    fault_type: str = NO_FAULT
    onset_s: float = 5.0
    magnitude: float = float("nan")
    duration_s: float = 30.0
    residual: str = "kalman"
    extra: Tuple[Tuple[str, Any], ...] = ()

    def __post_init__(self):
        if int(self.index) != self.index or self.index < 0:
            raise InputError(f"run index must be a non-negative integer, got {self.index}")
        if int(self.seed) != self.seed or self.seed < 0:
            raise InputError(f"seed must be a non-negative integer, got {self.seed}")
        if not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise InputError(f"duration_s must be positive, got {self.duration_s}")
        if (self.fault_code == NO_FAULT) != (self.fault_type == NO_FAULT):
            raise InputError(f"fault_code {self.fault_code!r} and fault_type {self.fault_type!r}: "
                             f"both or neither must be 'none'")
        if self.fault_code != NO_FAULT:
            if not np.isfinite(self.onset_s) or self.onset_s < 0:
                raise InputError(f"onset_s must be finite and >= 0, got {self.onset_s}")
            if self.onset_s >= self.duration_s:
                raise InputError(f"fault onset {self.onset_s} s is not before the end of the run "
                                 f"({self.duration_s} s)")

    @property
    def faulty(self) -> bool:
        return self.fault_code != NO_FAULT

    def option(self, name: str, default: Any = None) -> Any:
        """Value of a model-specific option from :attr:`extra`."""
        for k, v in self.extra:
            if k == name:
                return v
        return default


def _whole(value, name: str, lo: int) -> int:
    """A whole number >= ``lo`` (2.0 is 2; 2.5, True and "2" are refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{name} must be a whole number, got {value!r}")
    if not (np.isfinite(value) and float(value).is_integer()):
        raise InputError(f"{name} must be a whole number, got {value!r}")
    if int(value) < lo:
        raise InputError(f"{name} must be at least {lo}, got {int(value)}")
    return int(value)


def _names(values, name: str) -> List[str]:
    if isinstance(values, str):
        return [values]
    try:
        out = list(values)
    except TypeError:
        raise InputError(f"{name} must be a string or a sequence of strings, got {values!r}") from None
    if not out or not all(isinstance(v, str) for v in out):
        raise InputError(f"{name} must be a non-empty sequence of strings, got {values!r}")
    return out


def _numbers(values, name: str) -> List[float]:
    if np.isscalar(values):
        return [float(values)]
    out = [float(v) for v in values]
    if not out:
        raise InputError(f"{name} must not be empty")
    return out


def make_specs(seed: int, n_runs: int, fault_codes: Sequence[str], fault_types: Sequence[str] = ("lock",),
               onsets_s: Sequence[float] = (5.0,), magnitudes: Sequence[float] = (float("nan"),),
               duration_s: float = 30.0, residual: str = "kalman", start_index: int = 0,
               extra: Tuple[Tuple[str, Any], ...] = ()) -> List[RunSpec]:
    """Full grid codes x types x onsets x magnitudes, ``n_runs`` seeds each.

    Indices are consecutive from ``start_index`` in grid order (seed varies fastest), so
    the same arguments always give the same runs. A single string is one code (type,
    ...): ``fault_codes="F1"`` is ``["F1"]``.
    """
    n_runs = _whole(n_runs, "n_runs", 1)
    fault_codes, fault_types = _names(fault_codes, "fault_codes"), _names(fault_types, "fault_types")
    onsets_s, magnitudes = _numbers(onsets_s, "onsets_s"), _numbers(magnitudes, "magnitudes")
    specs, i = [], _whole(start_index, "start_index", 0)
    for code in fault_codes:
        for ftype in fault_types:
            for onset in onsets_s:
                for mag in magnitudes:
                    for _ in range(int(n_runs)):
                        specs.append(RunSpec(i, int(seed), code, ftype, float(onset), float(mag),
                                             float(duration_s), residual, tuple(extra)))
                        i += 1
    return specs


def fault_free_specs(seed: int, n_runs: int, duration_s: float = 30.0, residual: str = "kalman",
                     start_index: int = 0, extra: Tuple[Tuple[str, Any], ...] = ()) -> List[RunSpec]:
    """``n_runs`` fault-free runs with consecutive indices from ``start_index``."""
    n_runs = _whole(n_runs, "n_runs", 1)
    start_index = _whole(start_index, "start_index", 0)
    return [RunSpec(int(start_index) + i, int(seed), NO_FAULT, NO_FAULT, float("nan"), float("nan"),
                    float(duration_s), residual, tuple(extra)) for i in range(int(n_runs))]


# --------------------------------------------------------------------------- outcomes
@dataclass(frozen=True)
class RunOutcome:
    """What a run function reports (one DataFrame row with its spec).

    Attributes
    ----------
    detected : bool
        An alarm at or after the fault onset (fault-free runs: any alarm).
    detection_time_s : float
        Time of that first alarm (NaN if none).
    early_alarm : bool
        An alarm before the onset (a false alarm in a faulty run).
    alarm_episodes : int
        Alarm episodes (up-crossings) during the fault-free part of the run.
    fault_free_time_s : float
        Length of the fault-free part under test (for false alarms per hour).
    n_disjoint : int
        Non-overlapping full windows in the fault-free part.
    n_disjoint_exceed : int
        Of those, how many exceed the threshold.
    n_tests, n_exceed : int
        Tests (samples with a full window) in the fault-free part, and how many exceed.
    threshold, dof, window_s, pf, dt_s : float, int, float, float, float
        The test's settings.
    isolated_as : str
        Isolated code ("" when not isolated).
    r_all : str
        Residual characteristics as a 0/1 string ("" when not computed).
    values : tuple of (str, float)
        Further named figures (e.g. f_hat, identified stuck position).
    """

    detected: bool
    detection_time_s: float
    early_alarm: bool = False
    alarm_episodes: int = 0
    fault_free_time_s: float = 0.0
    n_disjoint: int = 0
    n_disjoint_exceed: int = 0
    n_tests: int = 0
    n_exceed: int = 0
    threshold: float = float("nan")
    dof: int = 0
    window_s: float = float("nan")
    pf: float = float("nan")
    dt_s: float = float("nan")
    isolated_as: str = ""
    r_all: str = ""
    values: Tuple[Tuple[str, float], ...] = ()


def outcome_from_detection(det, onset_s: Optional[float], *, r_all: Optional[Sequence[int]] = None,
                           isolated_as: str = "", values: Mapping[str, float] = ()) -> RunOutcome:
    """A :class:`RunOutcome` from a single-run :class:`~toolbox.fdi.decision.detection.DetectionResult`.

    ``onset_s`` None or NaN means a fault-free run: the whole armed run is fault-free
    time. Otherwise only the armed samples before the onset are; ``detected`` and
    ``detection_time_s`` refer to the first alarm at or after the onset.
    """
    from toolbox.fdi.decision.detection import count_alarm_episodes, first_crossing

    stat = np.asarray(det.statistic)
    if stat.ndim != 1:
        raise InputError("outcome_from_detection takes a single-run detection result")
    n = stat.size
    dt, t0 = det.dt_s, det.t0_s
    arm = max(0, int(math.ceil((det.arm_time_s - t0) / dt - 1e-9)))
    faulty = onset_s is not None and np.isfinite(onset_s)
    k_on = min(n, max(0, int(math.ceil((onset_s - t0) / dt - 1e-9)))) if faulty else n
    # fault-free part: samples arm .. k_on-1 (only full windows count as tests)
    first_test = max(arm, det.window - 1)
    ff = stat[:k_on]
    episodes = int(count_alarm_episodes(ff, det.threshold, first_test)) if k_on > first_test else 0
    ends = np.arange(det.window - 1, k_on, det.window)       # disjoint windows [e-N+1, e]
    ends = ends[ends - det.window + 1 >= arm]
    n_dis = int(ends.size)
    n_dis_ex = int((stat[ends] > det.threshold).sum()) if n_dis else 0
    ff_time = max(0, k_on - first_test) * dt
    n_tests = max(0, k_on - first_test)
    n_exceed = int((np.nan_to_num(stat[first_test:k_on], nan=-np.inf) > det.threshold).sum()) if n_tests else 0
    if faulty:
        idx = int(first_crossing(stat, det.threshold, max(k_on, arm)))
        early = episodes > 0
    else:
        idx = int(det.detection_index)
        early = False
    detected = idx >= 0
    tdet = t0 + dt * idx if detected else float("nan")
    ra = "" if r_all is None else "".join(str(int(v)) for v in np.ravel(r_all))
    return RunOutcome(bool(detected), float(tdet), bool(early), episodes, float(ff_time), n_dis,
                      n_dis_ex, n_tests, n_exceed, float(det.threshold), int(det.dof),
                      float(det.window_s), float(det.pf), float(dt), str(isolated_as), ra, tuple((str(k), float(v)) for k, v in dict(values).items()))


def _row(spec: RunSpec, out: Union[RunOutcome, Mapping[str, Any]]) -> Dict[str, Any]:
    if isinstance(out, RunOutcome):
        d = asdict(out)
    elif isinstance(out, Mapping):
        d = dict(out)
    else:
        raise InputError(f"run function returned {type(out).__name__}; expected RunOutcome or a mapping")
    for key in ("detected", "detection_time_s"):
        if key not in d:
            raise InputError(f"run function result lacks {key!r}")
    vals = d.pop("values", ()) or ()
    row = {f.name: getattr(spec, f.name) for f in fields(RunSpec) if f.name != "extra"}
    row.update({f"opt_{k}": v for k, v in spec.extra})
    row.update(d)
    row.update({k: v for k, v in vals})
    return row


def _apply(job):
    fn, spec = job
    return _row(spec, fn(spec))


class _Task:
    """One task of a campaign: a group of specs -> a DataFrame of their rows (picklable)."""

    def __init__(self, run_fn, batched: bool):
        self.run_fn = run_fn
        self.batched = batched

    def __call__(self, specs) -> pd.DataFrame:
        specs = tuple(specs)
        if self.batched:
            outs = list(self.run_fn(specs))
            if len(outs) != len(specs):
                raise InputError(f"batch run function returned {len(outs)} outcomes for "
                                 f"{len(specs)} specs")
        else:
            outs = [self.run_fn(s) for s in specs]
        return pd.DataFrame([_row(s, o) for s, o in zip(specs, outs)])


def campaign_chunks(specs: Sequence[RunSpec], batch_size: Optional[int] = None,
                    chunksize: Optional[int] = None, workers: Optional[int] = None) -> List[list]:
    """The tasks a campaign is split into (lists of specs, in order).

    With ``batch_size`` each task is ``chunksize`` batches (default one); otherwise
    ``chunksize`` specs (default about four tasks per worker).
    """
    from toolbox.parallel import cap_workers, chunked

    n = len(specs)
    if batch_size is not None:
        if int(batch_size) != batch_size or int(batch_size) < 1:
            raise InputError(f"batch_size must be a positive integer, got {batch_size}")
        size = int(batch_size) * (1 if chunksize is None else int(chunksize))
    else:
        nw, _ = cap_workers(workers)
        size = int(chunksize) if chunksize is not None else max(1, -(-n // (4 * nw)))
    return chunked(specs, size)


def check_specs(specs: Sequence[RunSpec]) -> List[RunSpec]:
    """Specs validated for a campaign (RunSpec instances, distinct indices)."""
    specs = list(specs)
    if not specs:
        raise InputError("no runs given")
    for s in specs:
        if not isinstance(s, RunSpec):
            raise InputError(f"specs must be RunSpec instances, got {type(s).__name__}")
    idx = [s.index for s in specs]
    if len(set(idx)) != len(idx):
        raise InputError("run indices must be distinct (same index = same random draws)")
    return specs


def _check_stored_chunk(path, specs: Sequence[RunSpec], frame: pd.DataFrame) -> None:
    """A chunk read back from a store must hold exactly its specs' runs (run indices and
    seeds, in order): a chunk of another campaign is refused naming the file."""
    from toolbox.errors import DataError

    for col in ("index", "seed"):
        if col not in frame.columns:
            raise DataError(f"{path} has no {col} column; it is not a chunk of this run")
    want_i = [s.index for s in specs]
    want_s = [s.seed for s in specs]
    if frame["index"].tolist() != want_i or frame["seed"].tolist() != want_s:
        raise DataError(f"{path} holds other runs than this chunk of the campaign (run indices "
                        f"or seed differ); remove it to compute it again, or start a new folder")


def run_campaign(run_fn: Callable[[RunSpec], Any], specs: Sequence[RunSpec], *,
                 executor: Optional[cf.Executor] = None, workers: Optional[int] = None,
                 chunksize: Optional[int] = None, desc: str = "campaign",
                 progress: Optional[bool] = None, batch_size: Optional[int] = None,
                 store=None) -> pd.DataFrame:
    """Run every spec through ``run_fn`` (in parallel) and return one row per run.

    Parameters
    ----------
    run_fn : callable
        Picklable module-level function ``RunSpec -> RunOutcome | mapping``; with
        ``batch_size``, a function ``tuple[RunSpec, ...] -> sequence of outcomes`` (one
        per spec, in order), for models that simulate many runs at once. Each run must
        still depend only on its own spec (draws from ``run_rng(spec.seed, spec.index)``),
        so results do not depend on how runs are batched.
    specs : sequence of RunSpec
        Runs (indices must be distinct for distinct random draws).
    executor, workers, progress
        As in :func:`toolbox.parallel.map_chunks`; the progress bar counts runs.
    chunksize : int, optional
        Specs per task; with ``batch_size``, batches per task (default one).
    batch_size : int, optional
        Number of specs passed to ``run_fn`` at once (batch mode).
    store : toolbox.parallel.ChunkStore, optional
        Stream every finished task's rows to disk, skip tasks already there (resume);
        build it with :func:`campaign_chunks` and :func:`toolbox.parallel.fingerprint`
        of the specs so that a resume checks it continues the same campaign.

    Returns
    -------
    DataFrame
        Spec columns, outcome columns and a ``delay_s`` column (detection time minus
        onset), sorted by ``index``.
    """
    from toolbox.parallel import map_chunks

    specs = check_specs(specs)
    chunks = campaign_chunks(specs, batch_size, chunksize, workers)
    frames = map_chunks(_Task(run_fn, batch_size is not None), chunks, store=store,
                        executor=executor, workers=workers, desc=desc, progress=progress,
                        weights=[len(c) for c in chunks], unit="run")
    if store is not None:
        for i, (c, f) in enumerate(zip(chunks, frames)):
            _check_stored_chunk(store._chunk_path(i), c, f)
    df = pd.concat(frames, ignore_index=True).sort_values("index", kind="stable")
    df = df.reset_index(drop=True)
    df["delay_s"] = np.where(df["fault_code"] != NO_FAULT, df["detection_time_s"] - df["onset_s"], np.nan)
    return df
