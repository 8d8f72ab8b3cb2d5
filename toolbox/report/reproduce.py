"""Reproduce the source: run every study and benchmark, write one report.

:func:`reproduce` runs the study modules of :data:`STUDY_MODULES` in order (each
``studies.NAME`` writes under ``out_dir/NAME``), then the benchmarks of
:data:`BENCH_MODULES` (``measure(quick)``), and writes ``out_dir/report.md`` and
``out_dir/report.html`` (figures embedded in the HTML as PNG data URIs, linked from
the Markdown).

A study that raises, returns something other than a
:class:`~toolbox.report.document.StudyReport`, names a figure it did not write, or cannot be
imported is marked as failed in the report, with the reason; the other studies'
sections are written all the same. The conventions a study follows are described in
:mod:`toolbox.report.document`.
"""
from __future__ import annotations

import base64
import contextlib
import datetime as _dt
import hashlib
import html as _html
import importlib
import inspect
import platform
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, TextIO, Tuple, Union
from urllib.parse import quote

import pandas as pd

from toolbox.errors import InputError
from toolbox.report.document import (Difference, Figure, StudyReport, Table, Text, frame_to_html,
                            frame_to_markdown, inline_markdown_to_html, is_difference,
                            mapping_frame, markdown_to_html, shift_headings)

#: the study modules, in the order of the source's chapters
STUDY_MODULES: Tuple[str, ...] = (
    "studies.f16_envelope",
    "studies.fdi_detection",
    "studies.fdi_isolation",
    "studies.lppl_forecast",
    "studies.ews",
)

#: titles shown for studies that cannot be imported (a study's own TITLE wins)
STUDY_TITLES: Dict[str, str] = {
    "studies.f16_envelope": "F-16 trim and linearisation envelope",
    "studies.fdi_detection": "Fault detection (source ch. 3)",
    "studies.fdi_isolation": "Fault isolation (source ch. 4)",
    "studies.lppl_forecast": "LPPL crash-time forecasts (source ch. 5)",
    "studies.ews": "Early-warning system (source ch. 6)",
}

#: the benchmark modules; each exposes ``measure(quick=False) -> dict``
BENCH_MODULES: Tuple[str, ...] = ("bench.f16", "bench.fdi", "bench.lppl")

#: files read for the data provenance section, relative to the project root
PROVENANCE_FILES: Tuple[str, ...] = ("data/README.md", "data/README_macro.md")

#: most rows of one table shown in the report (the study's CSV has them all)
MAX_ROWS = 500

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
                parts.append(f"{s.module} ({_one_line(s.reason, 120)})")
        for b in self.benchmarks:
            if b.failed:
                parts.append(f"{b.module} ({_one_line(b.reason, 120)})")
        if not parts:
            return ""
        n_st = sum(s.failed for s in self.studies)
        n_run = sum(s.status != NOT_RUN for s in self.studies)
        head = f"{n_st} of {n_run} studies failed" if n_st else "a benchmark failed"
        return f"{head}: " + "; ".join(parts) + f"; report written to {self.report_html}"

    def to_dict(self) -> Dict[str, Any]:
        return {"out_dir": str(self.out_dir), "report_md": str(self.report_md),
                "report_html": str(self.report_html), "quick": self.quick,
                "started_utc": self.started_utc, "elapsed_s": round(self.elapsed_s, 3),
                "version": self.version, "only": list(self.only), "ok": self.ok,
                "failed": self.failed,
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


def _one_line(text: str, limit: int = 200) -> str:
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _study_traceback() -> str:
    """The current exception's traceback without this module's own frames."""
    etype, exc, tb = sys.exc_info()
    while tb is not None and tb.tb_frame.f_code.co_filename == __file__:
        tb = tb.tb_next
    return "".join(traceback.format_exception(etype, exc, tb))


def _reason(exc: BaseException) -> str:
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
        return None, FAILED, f"import failed: {_reason(exc)}", traceback.format_exc()
    except Exception as exc:  # a broken module must not stop the report
        return None, FAILED, f"import failed: {_reason(exc)}", traceback.format_exc()


def _resolve_figure(fig: Figure, study_dir: Path) -> Path:
    p = Path(fig.path)
    return p if p.is_absolute() else study_dir / p


def _figure_ok(fig: Figure, study_dir: Optional[Path]) -> bool:
    if study_dir is None:
        return False
    path = _resolve_figure(fig, study_dir)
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
            path = _resolve_figure(b, study_dir)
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
              progress: Optional[bool] = None) -> StudyOutcome:
    """Import ``module`` and run it with ``out_dir = out_root / short_name(module)``.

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
        except (TypeError, ValueError):
            kwargs["progress"] = progress
        rep = fn(study_dir, **kwargs)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # SystemExit from a study is a failure too
        return StudyOutcome(module, name, title, FAILED, time.perf_counter() - t0,
                            _reason(exc), _study_traceback(), None, study_dir)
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
        return BenchOutcome(module, FAILED, time.perf_counter() - t0, {}, _reason(exc), _study_traceback())
    elapsed = time.perf_counter() - t0
    if not isinstance(figures, dict):
        return BenchOutcome(module, FAILED, elapsed, {}, f"measure() returned {type(figures).__name__}, not a dict")
    return BenchOutcome(module, OK, elapsed, figures)


def _select(only: Optional[Sequence[str]], studies: Sequence[str], benches: Sequence[str]
            ) -> Tuple[List[str], List[str]]:
    if not only:
        return list(studies), list(benches)
    want_s: List[str] = []
    want_b: List[str] = []
    for raw in only:
        key = str(raw).strip()
        hits_s = [m for m in studies if key in (m, short_name(m))]
        hits_b = [m for m in benches if key in (m, "bench." + key)] if key != "bench" else list(benches)
        if not hits_s and not hits_b:
            valid = ", ".join([short_name(m) for m in studies] + list(benches) + ["bench"])
            raise InputError(f"--only {key!r} is not a study or benchmark (choose from {valid})")
        want_s += [m for m in hits_s if m not in want_s]
        want_b += [m for m in hits_b if m not in want_b]
    return [m for m in studies if m in want_s], [m for m in benches if m in want_b]


def prepare_out_dir(out_dir: Union[str, Path]) -> Path:
    """Create ``out_dir`` (and parents); :class:`InputError` if it is a file or cannot
    be created. Files already in it are left alone except the ones the report writes."""
    out = Path(out_dir).expanduser()
    if str(out_dir).strip() == "":
        raise InputError("--out must name a folder")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise InputError(f"--out {out}: {parent} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder {out}: {exc.strerror or exc}") from None
    return out


def reproduce(out_dir: Union[str, Path], quick: bool = False, *,
              only: Optional[Sequence[str]] = None,
              studies: Optional[Sequence[str]] = None,
              benches: Optional[Sequence[str]] = None,
              progress: Optional[bool] = None,
              log: Optional[TextIO] = None,
              quiet_stdout: bool = False) -> ReproduceResult:
    """Run the studies and benchmarks and write ``out_dir/report.md`` and ``.html``.

    Parameters
    ----------
    out_dir : path
        Output folder (created if needed); study ``studies.NAME`` writes under
        ``out_dir/NAME``. Nothing outside ``out_dir`` is written.
    quick : bool
        Passed to every study's ``run`` and benchmark's ``measure``.
    only : sequence of str, optional
        Run only these studies (short or module names) / benchmarks (``bench.NAME``,
        or ``bench`` for all); the others are listed as "not run".
    studies, benches : sequence of str, optional
        Module names (default: :data:`STUDY_MODULES`, :data:`BENCH_MODULES`, read at
        call time).
    progress : bool or None
        Passed to the studies for their progress bars (``None``: only on a terminal).
    log : text stream
        Where the one-line progress messages go (default ``sys.stderr``).
    quiet_stdout : bool
        Send whatever studies print on stdout to ``log`` instead (for ``--json``).

    Returns
    -------
    ReproduceResult
        Written even when studies fail; see :attr:`ReproduceResult.failed`.
    """
    log = sys.stderr if log is None else log
    studies = list(STUDY_MODULES if studies is None else studies)
    benches = list(BENCH_MODULES if benches is None else benches)
    sel_s, sel_b = _select(only, studies, benches)
    out = prepare_out_dir(out_dir)
    started = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0)
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        log.write(msg + "\n")
        log.flush()

    redirect = contextlib.redirect_stdout(log) if quiet_stdout else contextlib.nullcontext()
    outcomes: List[StudyOutcome] = []
    bench_out: List[BenchOutcome] = []
    interrupted = False
    mode = "quick" if quick else "full"
    with redirect:
        for k, module in enumerate(sel_s, 1):
            say(f"reproduce [{k}/{len(sel_s)}] {module} ({mode}) ...")
            try:
                res = run_study(module, out, quick=quick, progress=progress)
            except KeyboardInterrupt:
                res = StudyOutcome(module, short_name(module),
                                   STUDY_TITLES.get(module, short_name(module)), FAILED, 0.0,
                                   "interrupted")
                interrupted = True
            outcomes.append(res)
            tail = f": {_one_line(res.reason, 160)}" if res.reason else ""
            say(f"reproduce [{k}/{len(sel_s)}] {module}: {res.status.upper() if res.failed else res.status}"
                f" in {res.elapsed_s:.1f} s{tail}")
            if interrupted:
                break
        if not interrupted:
            for k, module in enumerate(sel_b, 1):
                say(f"reproduce [bench {k}/{len(sel_b)}] {module} ({mode}) ...")
                try:
                    b = run_bench(module, quick=quick)
                except KeyboardInterrupt:
                    b = BenchOutcome(module, FAILED, 0.0, {}, "interrupted")
                    interrupted = True
                bench_out.append(b)
                tail = f": {_one_line(b.reason, 160)}" if b.reason else ""
                say(f"reproduce [bench {k}/{len(sel_b)}] {module}: {b.status} in {b.elapsed_s:.1f} s{tail}")
                if interrupted:
                    break
    done_s = {o.module for o in outcomes}
    for module in studies:
        if module not in done_s:
            why = "interrupted" if interrupted and module in sel_s else "not selected"
            outcomes.append(StudyOutcome(module, short_name(module),
                                         STUDY_TITLES.get(module, short_name(module)), NOT_RUN,
                                         reason=why))
    order = {m: i for i, m in enumerate(studies)}
    outcomes.sort(key=lambda o: order.get(o.module, len(order)))
    done_b = {b.module for b in bench_out}
    for module in benches:
        if module not in done_b:
            bench_out.append(BenchOutcome(module, NOT_RUN,
                                          reason="interrupted" if interrupted and module in sel_b else "not selected"))
    border = {m: i for i, m in enumerate(benches)}
    bench_out.sort(key=lambda b: border.get(b.module, len(border)))

    from toolbox import __version__
    result = ReproduceResult(out, out / "report.md", out / "report.html", bool(quick),
                             started.isoformat().replace("+00:00", "Z"),
                             time.perf_counter() - t0, __version__, tuple(outcomes),
                             tuple(bench_out), tuple(only or ()))
    write_report(result)
    if interrupted:
        raise KeyboardInterrupt
    return result


# --------------------------------------------------------------------------------
# Provenance


def project_root() -> Path:
    """The folder holding ``toolbox/`` (and ``data/`` in a source checkout)."""
    return Path(__file__).resolve().parents[2]


def _git_commit(root: Path) -> str:
    if not (root / ".git").exists():
        return ""
    try:
        res = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return ""
    if res.returncode != 0:
        return ""
    return res.stdout.strip() + (", with uncommitted changes" if dirty.stdout.strip() else "")


def _versions() -> str:
    from importlib import metadata

    parts = [f"Python {platform.python_version()}"]
    for dist in ("casadi", "numpy", "scipy", "pandas", "matplotlib", "control"):
        try:
            parts.append(f"{dist} {metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            continue
    return ", ".join(parts)


def provenance_markdown(root: Optional[Path] = None) -> str:
    """The data provenance section's body: the data READMEs and a list of the data
    files with their size and SHA-256."""
    root = project_root() if root is None else Path(root)
    parts: List[str] = []
    found = False
    for rel in PROVENANCE_FILES:
        path = root / rel
        if path.is_file():
            found = True
            parts.append(f"### From `{rel}`\n")
            parts.append(shift_headings(path.read_text(encoding="utf-8", errors="replace"), 4))
            parts.append("")
    if not found:
        parts.append("No data description was found (looked for "
                     + ", ".join(f"`{r}`" for r in PROVENANCE_FILES) + f" under `{root}`).")
        parts.append("")
    data_dir = root / "data"
    files = sorted(p for p in data_dir.rglob("*") if p.is_file() and not p.name.startswith(".")) \
        if data_dir.is_dir() else []
    if files:
        rows = []
        for p in files:
            h = hashlib.sha256()
            with open(p, "rb") as fh:
                for chunk in iter(lambda: fh.read(1 << 20), b""):
                    h.update(chunk)
            rows.append({"file": p.relative_to(root).as_posix(), "bytes": p.stat().st_size,
                         "sha256 (first 16)": h.hexdigest()[:16]})
        parts.append("### Data files\n")
        parts.append(frame_to_markdown(pd.DataFrame(rows)))
    return "\n".join(parts).strip() + "\n"


# --------------------------------------------------------------------------------
# Rendering


def _status_label(s: str) -> str:
    return {OK: "ok", FAILED: "FAILED", NOT_AVAILABLE: "FAILED (not available)", NOT_RUN: "not run"}.get(s, s)


def _summary_frame(result: ReproduceResult) -> pd.DataFrame:
    rows = []
    for s in result.studies:
        rep = s.report
        rows.append({"study": s.module, "title": s.title, "status": _status_label(s.status),
                     "time (s)": round(s.elapsed_s, 1) if s.status != NOT_RUN else float("nan"),
                     "tables": len(rep.tables) if rep else 0,
                     "figures": len(rep.figures) if rep else 0,
                     "note": _one_line(s.reason, 160)})
    return pd.DataFrame(rows)


def _bench_summary(result: ReproduceResult) -> pd.DataFrame:
    return pd.DataFrame([{"benchmark": b.module, "status": "FAILED" if b.failed else b.status,
                          "time (s)": round(b.elapsed_s, 1) if b.status != NOT_RUN else float("nan"),
                          "note": _one_line(b.reason, 160)} for b in result.benchmarks])


#: the issue's targets on 2 cores: a quick run within 3 minutes, a full run within 20
TARGET_S = {True: 180.0, False: 1200.0}


def _time_note(result: ReproduceResult) -> str:
    target = TARGET_S[bool(result.quick)]
    if result.only or result.elapsed_s <= target:
        return ""
    return f" (over the {target / 60:.0f}-minute target of a {'quick' if result.quick else 'full'} run)"


def _header_lines(result: ReproduceResult) -> List[str]:
    root = project_root()
    commit = _git_commit(root)
    lines = [f"- faultcast version: {result.version}" + (f" (git {commit})" if commit else ""),
             f"- date: {result.started_utc} (UTC)",
             f"- mode: {'quick (fewer Monte Carlo runs, coarser grids)' if result.quick else 'full'}",
             f"- total time: {result.elapsed_s:.1f} s" + _time_note(result),
             f"- software: {_versions()}"]
    if result.only:
        lines.append(f"- partial run: only {', '.join(result.only)}")
    failed = result.failed
    ran = "all selected studies ran" if result.only else "all studies ran"
    lines.append(f"- result: {ran if not failed else 'FAILED: ' + ', '.join(failed)}")
    return lines


def _sections(result: ReproduceResult):
    """The report as a list of ``(kind, payload)`` shared by both renderers."""
    items: List[Tuple[str, Any]] = []
    items.append(("h1", ("top", "faultcast: reproducing \u201cFault Detection and Forecast in "
                                "Dynamical Systems\u201d (NUS, 2009)")))
    items.append(("md", "\n".join(_header_lines(result))))
    items.append(("h2", ("summary", "Summary")))
    items.append(("table", ("Studies: status, time, tables and figures", _summary_frame(result))))
    any_diff = False
    for s in result.studies:
        items.append(("h2", (f"study-{s.name}", f"{s.title} (`{s.module}`)")))
        if s.status == NOT_RUN:
            items.append(("note", f"Not run ({s.reason})."))
            continue
        if s.failed:
            label = "Study not available" if s.status == NOT_AVAILABLE else "Study failed"
            items.append(("fail", (s, f"**{label}** (counted as a failure): {s.reason}")))
        if s.report is None:
            continue
        diff = [b for b in s.report.blocks if is_difference(b)]
        any_diff = any_diff or bool(diff)
        for b in s.report.blocks:
            if is_difference(b):
                continue
            if isinstance(b, Text):
                items.append(("md", shift_headings(b.markdown, 3)))
            elif isinstance(b, Table):
                if isinstance(b.frame, (pd.DataFrame, pd.Series)):
                    items.append(("table", (b.caption, b.frame)))
                else:
                    items.append(("note", f"Table not shown ({b.caption}): not a DataFrame."))
            elif isinstance(b, Figure):
                if _figure_ok(b, s.out_dir):
                    items.append(("figure", (s, b)))
                else:
                    items.append(("note", f"Figure not shown ({b.caption}): {b.path} is missing or not a PNG."))
        if diff:
            items.append(("note", f"Where this study differs from the source: see "
                                  f"[Where we differ from the source](#diff-{s.name})."))
    items.append(("h2", ("differences", "Where we differ from the source")))
    if not any_diff:
        items.append(("note", "No study reported a difference from the source."))
    for s in result.studies:
        if s.report is None:
            continue
        diff = [b for b in s.report.blocks if is_difference(b)]
        if diff:
            items.append(("h3", (f"diff-{s.name}", s.title)))
            for b in diff:
                items.append(("md", shift_headings(b.markdown, 4)))
    items.append(("h2", ("benchmarks", "Benchmark figures")))
    items.append(("md", "Each benchmark's `measure(quick)` figures"
                        + (" (quick mode: small sizes, fewer repeats)." if result.quick else ".")
                        + " Speed figures are medians measured on this machine."))
    items.append(("table", ("Benchmarks: status and time", _bench_summary(result))))
    for b in result.benchmarks:
        if b.status == OK:
            items.append(("h3", (f"bench-{short_name(b.module)}", f"`{b.module}`")))
            items.append(("table", (f"Figures of `{b.module}`", mapping_frame(b.figures))))
        elif b.failed:
            items.append(("h3", (f"bench-{short_name(b.module)}", f"`{b.module}`")))
            items.append(("fail", (b, f"**Benchmark failed**: {b.reason}")))
    items.append(("h2", ("provenance", "Data provenance")))
    items.append(("md", provenance_markdown()))
    return items


def _md_path(path: Path, base: Path) -> str:
    try:
        rel = path.resolve().relative_to(base.resolve()).as_posix()
    except ValueError:
        rel = path.resolve().as_posix()
    return quote(rel)


def render_markdown(result: ReproduceResult) -> str:
    """The report in GitHub Markdown (figures linked relative to ``out_dir``)."""
    out: List[str] = []
    for kind, payload in _sections(result):
        if kind in ("h1", "h2", "h3"):
            anchor, title = payload
            level = int(kind[1])
            out.append(f'<a id="{anchor}"></a>\n\n' + "#" * level + " " + title)
        elif kind == "md":
            out.append(payload)
        elif kind == "note":
            out.append(f"*{payload}*")
        elif kind == "fail":
            who, text = payload
            block = [f"> {text}"]
            if getattr(who, "traceback", ""):
                tb = "\n".join(who.traceback.strip().splitlines()[-12:])
                block.append("\n<details><summary>traceback</summary>\n\n```\n" + tb + "\n```\n</details>")
            if isinstance(who, StudyOutcome) and who.out_dir is not None:
                block.append(f"\nWhatever it wrote is in `{_md_path(who.out_dir, result.out_dir)}/`.")
            out.append("\n".join(block))
        elif kind == "table":
            caption, frame = payload
            try:
                out.append(f"**{caption}**\n\n" + frame_to_markdown(frame, MAX_ROWS))
            except Exception as exc:  # one odd table must not lose the report
                out.append(f"**{caption}**\n\n*(table could not be rendered: {_reason(exc)})*")
        elif kind == "figure":
            s, fig = payload
            path = _resolve_figure(fig, s.out_dir)
            link = _md_path(path, result.out_dir)
            out.append(f"![{fig.caption}]({link})\n\n*Figure: {fig.caption}* ([PNG]({link}))")
    return "\n\n".join(out).rstrip() + "\n"


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:70rem;margin:2rem auto;padding:0 1rem;color:#222;line-height:1.45}
h1{font-size:1.6rem}h2{border-bottom:1px solid #ccc;padding-bottom:.2rem;margin-top:2.2rem}
table{border-collapse:collapse;margin:.6rem 0 1.2rem;font-size:.9rem}
caption{caption-side:top;text-align:left;font-weight:600;padding:.3rem 0}
th,td{border:1px solid #ccc;padding:.25rem .55rem}th{background:#f3f3f3}
td.num,th.num{text-align:right;font-variant-numeric:tabular-nums}
figure{margin:1rem 0 1.6rem}figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-style:italic;margin-top:.3rem}
.fail{background:#fdecea;border-left:4px solid #c0392b;padding:.5rem .8rem}
.note{color:#555;font-style:italic}pre{background:#f6f6f6;padding:.6rem;overflow:auto;font-size:.8rem}
code{background:#f3f3f3;padding:0 .2rem}nav ul{columns:2}
"""


def render_html(result: ReproduceResult) -> str:
    """The report as one self-contained HTML page (figures embedded as data URIs)."""
    esc = _html.escape
    body: List[str] = []
    toc: List[str] = []
    n_fig = 0
    for kind, payload in _sections(result):
        if kind in ("h1", "h2", "h3"):
            anchor, title = payload
            body.append(f'<{kind} id="{esc(anchor)}">{inline_markdown_to_html(title)}</{kind}>')
            if kind == "h2":
                toc.append(f'<li><a href="#{esc(anchor)}">{inline_markdown_to_html(title)}</a></li>')
        elif kind == "md":
            body.append(markdown_to_html(payload))
        elif kind == "note":
            body.append(f'<p class="note">{inline_markdown_to_html(payload)}</p>')
        elif kind == "fail":
            who, text = payload
            extra = ""
            if getattr(who, "traceback", ""):
                tb = "\n".join(who.traceback.strip().splitlines()[-12:])
                extra = f"<details><summary>traceback</summary><pre>{esc(tb)}</pre></details>"
            body.append(f'<div class="fail">{inline_markdown_to_html(text)}{extra}</div>')
        elif kind == "table":
            caption, frame = payload
            try:
                body.append(frame_to_html(frame, caption, MAX_ROWS))
            except Exception as exc:  # one odd table must not lose the report
                body.append(f'<p class="note">{esc(caption)}: table could not be rendered '
                            f'({esc(_reason(exc))})</p>')
        elif kind == "figure":
            s, fig = payload
            data = _resolve_figure(fig, s.out_dir).read_bytes()
            uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
            n_fig += 1
            body.append(f'<figure id="fig-{s.name}-{n_fig}"><img src="{uri}" alt="{esc(fig.caption)}">'
                        f"<figcaption>{inline_markdown_to_html(fig.caption)}</figcaption></figure>")
    # the table of contents goes after the header list (the first two items)
    nav = '<nav><h2 id="contents">Contents</h2><ul>' + "".join(toc) + "</ul></nav>"
    body.insert(2, nav)
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>faultcast reproduction report ({'quick' if result.quick else 'full'})</title>"
            f"<style>{_CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def write_report(result: ReproduceResult) -> Tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` (each first to a temporary file in
    ``out_dir``, then renamed, so a crash never leaves half a report)."""
    written = []
    for path, text in ((result.report_md, render_markdown(result)),
                       (result.report_html, render_html(result))):
        tmp = path.with_name(f".{path.name}.tmp")
        try:
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(path)
        except OSError as exc:
            raise InputError(f"cannot write {path}: {exc.strerror or exc}") from None
        written.append(path)
    return written[0], written[1]


__all__ = ["STUDY_MODULES", "BENCH_MODULES", "PROVENANCE_FILES", "StudyOutcome",
           "BenchOutcome", "ReproduceResult", "reproduce", "run_study", "run_bench",
           "check_study_report", "prepare_out_dir", "provenance_markdown",
           "render_markdown", "render_html", "write_report", "short_name"]
