"""Running the studies and benchmarks: what became of each (:class:`StudyOutcome`,
:class:`BenchOutcome`, :class:`ReproduceResult`) and how one is run (:func:`run_study`,
:func:`run_bench`). A study's own faults come back as failed outcomes, never as
exceptions (except ``KeyboardInterrupt``).
"""
from __future__ import annotations

import importlib
import inspect
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple, Union

import pandas as pd

from toolbox.report.document import Difference, Figure, StudyReport, Table, Text

#: titles shown for studies that cannot be imported (a study's own TITLE wins)
STUDY_TITLES: Dict[str, str] = {
    "studies.f16_envelope": "F-16 trim and linearisation envelope",
    "studies.fdi_detection": "Fault detection (source ch. 3)",
    "studies.fdi_isolation": "Fault isolation (source ch. 4)",
    "studies.lppl_forecast": "LPPL crash-time forecasts (source ch. 5)",
    "studies.ews": "Early-warning system (source ch. 6)",
    "studies.lppl_backtest": "Does LPPL forecast? The LPPLS confidence scored as a crash early warning",
    "studies.fdi_benchmark": "The FDI scoreboard on the flight test range",
    "studies.jsbsim_fdi": "The detectors on JSBSim's F-16, calibrated on its fault-free flights",
}


OK, FAILED, NOT_AVAILABLE, NOT_RUN = "ok", "failed", "not available", "not run"

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class StudyOutcome:
    """What became of one study."""
    module: str
    name: str
    title: str
    status: str
    elapsed_s: float = 0.0
    reason: str = ""
    traceback: str = ""
    report: Optional[StudyReport] = None
    out_dir: Optional[Path] = None

    @property
    def failed(self) -> bool:
        return self.status in (FAILED, NOT_AVAILABLE)

    def to_dict(self) -> Dict[str, Any]:
        rep = self.report
        return {"module": self.module, "name": self.name, "title": self.title,
                "status": self.status, "elapsed_s": round(self.elapsed_s, 3),
                "reason": self.reason,
                "tables": len(rep.tables) if rep else 0,
                "figures": len(rep.figures) if rep else 0,
                "out_dir": str(self.out_dir) if self.out_dir else None}


@dataclass(frozen=True)
class BenchOutcome:
    """What became of one benchmark."""
    module: str
    status: str
    elapsed_s: float = 0.0
    figures: Dict[str, Any] = field(default_factory=dict)
    reason: str = ""
    traceback: str = ""

    @property
    def failed(self) -> bool:
        return self.status == FAILED

    def to_dict(self) -> Dict[str, Any]:
        return {"module": self.module, "status": self.status,
                "elapsed_s": round(self.elapsed_s, 3), "reason": self.reason,
                "figures": self.figures}


@dataclass(frozen=True)
class ReproduceResult:
    """The outcome of :func:`reproduce`."""
    out_dir: Path
    report_md: Path
    report_html: Path
    quick: bool
    started_utc: str
    elapsed_s: float
    version: str
    studies: Tuple[StudyOutcome, ...]
    benchmarks: Tuple[BenchOutcome, ...]
    only: Tuple[str, ...] = ()
    #: the run was stopped by SIGINT or SIGTERM before every selected study had run
    interrupted: bool = False
    #: where the previous complete report was kept (when this run's report went beside
    #: it because the run was interrupted or a study failed), else ``None``
    kept_previous: Optional[Path] = None

    @property
    def failed(self) -> List[str]:
        """Names of the studies (and benchmarks) that failed or were not available."""
        return ([s.module for s in self.studies if s.failed]
                + [b.module for b in self.benchmarks if b.failed])

    @property
    def ok(self) -> bool:
        return not self.failed

    def failure_message(self) -> str:
        """One line naming what failed (empty when nothing did)."""
        parts = []
        for s in self.studies:
            if s.failed:
                parts.append(f"{s.module} ({one_line(s.reason, 120)})")
        for b in self.benchmarks:
            if b.failed:
                parts.append(f"{b.module} ({one_line(b.reason, 120)})")
        if not parts:
            return ""
        n_st = sum(s.failed for s in self.studies)
        n_run = sum(s.status != NOT_RUN for s in self.studies)
        head = f"{n_st} of {n_run} studies failed" if n_st else "a benchmark failed"
        kept = (f" (the previous complete report is kept as {self.kept_previous})"
                if self.kept_previous else "")
        return f"{head}: " + "; ".join(parts) + f"; report written to {self.report_html}{kept}"

    def to_dict(self) -> Dict[str, Any]:
        return {"out_dir": str(self.out_dir), "report_md": str(self.report_md),
                "report_html": str(self.report_html), "quick": self.quick,
                "started_utc": self.started_utc, "elapsed_s": round(self.elapsed_s, 3),
                "version": self.version, "only": list(self.only), "ok": self.ok,
                "failed": self.failed, "interrupted": self.interrupted,
                "kept_previous": str(self.kept_previous) if self.kept_previous else None,
                "studies": [s.to_dict() for s in self.studies],
                "benchmarks": [b.to_dict() for b in self.benchmarks]}

    def to_pandas(self) -> pd.DataFrame:
        """One row per study and benchmark: status, time, reason."""
        rows = [{"name": s.module, "title": s.title, "status": s.status,
                 "time_s": s.elapsed_s, "reason": s.reason} for s in self.studies]
        rows += [{"name": b.module, "title": "benchmark", "status": b.status,
                  "time_s": b.elapsed_s, "reason": b.reason} for b in self.benchmarks]
        return pd.DataFrame(rows)


# --------------------------------------------------------------------------------
# Running


def short_name(module: str) -> str:
    """``studies.fdi_detection`` -> ``fdi_detection``."""
    return module.rsplit(".", 1)[-1]


def one_line(text: str, limit: int = 200) -> str:
    """``text`` on one line, cut to ``limit`` characters (with "...")."""
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _study_traceback() -> str:
    """The current exception's traceback without this module's own frames."""
    etype, exc, tb = sys.exc_info()
    while tb is not None and tb.tb_frame.f_code.co_filename == __file__:
        tb = tb.tb_next
    return "".join(traceback.format_exception(etype, exc, tb))


def exception_reason(exc: BaseException) -> str:
    """``"TypeName: message"`` of an exception (the type alone when it has no message)."""
    msg = str(exc).strip()
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


def _import(module: str) -> Tuple[Optional[Any], str, str, str]:
    """``(module or None, status, reason, traceback)``."""
    try:
        return importlib.import_module(module), OK, "", ""
    except ModuleNotFoundError as exc:
        missing = exc.name or ""
        if missing and (module == missing or module.startswith(missing + ".")):
            return None, NOT_AVAILABLE, f"module {module} not found", ""
        return None, FAILED, f"import failed: {exception_reason(exc)}", traceback.format_exc()
    except Exception as exc:  # a broken module must not stop the report
        return None, FAILED, f"import failed: {exception_reason(exc)}", traceback.format_exc()


def resolve_figure(fig: Figure, study_dir: Path) -> Path:
    """The file a figure block names (its path is relative to the study's folder)."""
    p = Path(fig.path)
    return p if p.is_absolute() else study_dir / p


def figure_ok(fig: Figure, study_dir: Optional[Path]) -> bool:
    """Whether the figure's file is a PNG inside ``study_dir``."""
    if study_dir is None:
        return False
    path = resolve_figure(fig, study_dir)
    try:
        path.resolve().relative_to(study_dir.resolve())
        with open(path, "rb") as fh:
            return fh.read(8) == PNG_SIGNATURE
    except (OSError, ValueError):
        return False


def check_study_report(rep: Any, study_dir: Path) -> List[str]:
    """The problems that keep a study's report from being rendered as it says."""
    if not isinstance(rep, StudyReport):
        return [f"run() returned {type(rep).__name__}, not a StudyReport"]
    problems = []
    root = study_dir.resolve()
    for k, b in enumerate(rep.blocks, 1):
        if isinstance(b, Figure):
            path = resolve_figure(b, study_dir)
            try:
                path.resolve().relative_to(root)
            except ValueError:
                problems.append(f"figure {b.caption!r}: {b.path} is outside the study's folder")
                continue
            if not path.is_file():
                problems.append(f"figure {b.caption!r}: file {b.path} was not written")
                continue
            with open(path, "rb") as fh:
                if fh.read(8) != PNG_SIGNATURE:
                    problems.append(f"figure {b.caption!r}: {b.path} is not a PNG")
        elif isinstance(b, Table):
            if not isinstance(b.frame, (pd.DataFrame, pd.Series)):
                problems.append(f"table {b.caption!r}: not a DataFrame but {type(b.frame).__name__}")
        elif not isinstance(b, (Text, Difference)):
            problems.append(f"block {k}: unknown block type {type(b).__name__}")
    return problems


def _close_figures() -> None:
    """Free the figures a study left open (they would pile up over the studies)."""
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close("all")


def run_study(module: str, out_root: Union[str, Path], quick: bool = False,
              progress: Optional[bool] = None, cache_root: Optional[Union[str, Path]] = None) -> StudyOutcome:
    """Import ``module`` and run it with ``out_dir = out_root / short_name(module)``
    (and ``cache_dir = cache_root / short_name(module)`` when both the study's ``run``
    takes a ``cache_dir`` and ``cache_root`` is given: long runs kept between reproductions).

    Never raises for a study's own faults (except ``KeyboardInterrupt``): they come
    back as a failed :class:`StudyOutcome` with the reason and the traceback."""
    name = short_name(module)
    study_dir = Path(out_root) / name
    t0 = time.perf_counter()
    mod, status, reason, tb = _import(module)
    default_title = STUDY_TITLES.get(module, name)
    if mod is None:
        return StudyOutcome(module, name, default_title, status, time.perf_counter() - t0, reason, tb)
    title = str(getattr(mod, "TITLE", default_title))
    fn = getattr(mod, "run", None)
    if not callable(fn):
        return StudyOutcome(module, name, title, FAILED, time.perf_counter() - t0,
                            "module has no run(out_dir, quick=False, progress=None)")
    try:
        study_dir.mkdir(parents=True, exist_ok=True)
        kwargs: Dict[str, Any] = {"quick": bool(quick)}
        try:
            params = inspect.signature(fn).parameters
            if "progress" in params or any(p.kind == p.VAR_KEYWORD for p in params.values()):
                kwargs["progress"] = progress
            if cache_root is not None and "cache_dir" in params:
                kwargs["cache_dir"] = Path(cache_root) / name
        except (TypeError, ValueError):
            kwargs["progress"] = progress
        rep = fn(study_dir, **kwargs)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # SystemExit from a study is a failure too
        return StudyOutcome(module, name, title, FAILED, time.perf_counter() - t0,
                            exception_reason(exc), _study_traceback(), None, study_dir)
    finally:
        _close_figures()
    elapsed = time.perf_counter() - t0
    problems = check_study_report(rep, study_dir)
    if problems:
        keep = rep if isinstance(rep, StudyReport) else None
        return StudyOutcome(module, name, title, FAILED, elapsed, "; ".join(problems), "",
                            keep, study_dir)
    if rep.title and not getattr(mod, "TITLE", None):
        title = rep.title
    return StudyOutcome(module, name, title, OK, elapsed, "", "", rep, study_dir)


def run_bench(module: str, quick: bool = False) -> BenchOutcome:
    """Import ``module`` and call its ``measure(quick)``; faults come back as failed."""
    t0 = time.perf_counter()
    mod, status, reason, tb = _import(module)
    if mod is None:
        return BenchOutcome(module, status, time.perf_counter() - t0, {}, reason, tb)
    fn = getattr(mod, "measure", None)
    if not callable(fn):
        return BenchOutcome(module, FAILED, time.perf_counter() - t0, {}, "module has no measure(quick=False)")
    try:
        figures = fn(quick=bool(quick))
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        return BenchOutcome(module, FAILED, time.perf_counter() - t0, {}, exception_reason(exc), _study_traceback())
    elapsed = time.perf_counter() - t0
    if not isinstance(figures, dict):
        return BenchOutcome(module, FAILED, elapsed, {}, f"measure() returned {type(figures).__name__}, not a dict")
    return BenchOutcome(module, OK, elapsed, figures)


__all__ = ["STUDY_TITLES", "OK", "FAILED", "NOT_AVAILABLE", "NOT_RUN", "PNG_SIGNATURE",
           "StudyOutcome", "BenchOutcome", "ReproduceResult", "short_name", "check_study_report",
           "run_study", "run_bench", "resolve_figure", "figure_ok", "one_line", "exception_reason"]
