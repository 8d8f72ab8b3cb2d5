"""Reproduce the source: run every study and benchmark, write one report.

:func:`reproduce` runs the study modules of :data:`STUDY_MODULES` in order (each
``studies.NAME`` writes under ``NAME/``), then the benchmarks of :data:`BENCH_MODULES`
(``measure(quick)``), and writes ``report.md`` and ``report.html`` (figures embedded in
the HTML as PNG data URIs, linked from the Markdown).

Nothing is lost: a run works in a fresh hidden folder inside ``out_dir`` and moves its
study folders and report into ``out_dir`` only at the end, each replacing the previous
run's as a whole (study folders never mix files of two runs). When the run was
interrupted or a study failed while ``out_dir`` holds a complete report of an earlier
run, that report stays where it is and the new one is put beside it in
``interrupted-<UTC time>/`` or ``failed-<UTC time>/``. SIGINT and SIGTERM stop a run
within about a second, also inside CasADi solves (:mod:`toolbox.report.interrupt`); the
report of what ran is still written.

A study that raises, returns something other than a
:class:`~toolbox.report.document.StudyReport`, names a figure it did not write, or cannot be
imported is marked as failed in the report, with the reason; the other studies'
sections are written all the same. The conventions a study follows are described in
:mod:`toolbox.report.document`; running is :mod:`toolbox.report.runner`, rendering
:mod:`toolbox.report.render`.
"""
from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, List, Optional, Sequence, TextIO, Tuple, Union

from toolbox.errors import InputError
from toolbox.report.interrupt import InterruptGuard
from toolbox.report.render import render_html, render_markdown
from toolbox.report.runner import (FAILED, NOT_RUN, STUDY_TITLES, BenchOutcome, ReproduceResult,
                                   StudyOutcome, one_line, run_bench, run_study, short_name)

#: the study modules, in the order of the source's chapters
STUDY_MODULES: Tuple[str, ...] = (
    "studies.f16_envelope",
    "studies.fdi_detection",
    "studies.fdi_isolation",
    "studies.lppl_forecast",
    "studies.ews",
    "studies.lppl_backtest",
    "studies.fdi_benchmark",
    "studies.jsbsim_fdi",
)

#: the benchmark modules; each exposes ``measure(quick=False) -> dict``
BENCH_MODULES: Tuple[str, ...] = ("bench.f16", "bench.fdi", "bench.lppl")

#: the files of a report, written last
REPORT_FILES: Tuple[str, ...] = ("report.md", "report.html")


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


def _run_all(sel_s: Sequence[str], sel_b: Sequence[str], stage: Path, quick: bool,
             progress: Optional[bool], say: Callable[[str], None], guard: InterruptGuard,
             cache: Optional[Path] = None) -> Tuple[List[StudyOutcome], List[BenchOutcome], bool]:
    """Run the selected studies, then benchmarks, into ``stage``; stop at an interrupt."""
    outcomes: List[StudyOutcome] = []
    bench_out: List[BenchOutcome] = []
    mode = "quick" if quick else "full"
    current: Tuple[str, str] = ("", "")
    try:
        for k, module in enumerate(sel_s, 1):
            current = ("study", module)
            say(f"reproduce [{k}/{len(sel_s)}] {module} ({mode}) ...")
            res = run_study(module, stage, quick=quick, progress=progress, cache_root=cache)
            outcomes.append(res)
            current = ("", "")
            tail = f": {one_line(res.reason, 160)}" if res.reason else ""
            say(f"reproduce [{k}/{len(sel_s)}] {module}: {res.status.upper() if res.failed else res.status}"
                f" in {res.elapsed_s:.1f} s{tail}")
        for k, module in enumerate(sel_b, 1):
            current = ("bench", module)
            say(f"reproduce [bench {k}/{len(sel_b)}] {module} ({mode}) ...")
            b = run_bench(module, quick=quick)
            bench_out.append(b)
            current = ("", "")
            tail = f": {one_line(b.reason, 160)}" if b.reason else ""
            say(f"reproduce [bench {k}/{len(sel_b)}] {module}: {b.status} in {b.elapsed_s:.1f} s{tail}")
    except KeyboardInterrupt:
        guard.acknowledge()
        kind, module = current
        if kind == "study" and module not in {o.module for o in outcomes}:
            study_dir = stage / short_name(module)
            outcomes.append(StudyOutcome(module, short_name(module),
                                         STUDY_TITLES.get(module, short_name(module)), FAILED, 0.0,
                                         "interrupted", "", None,
                                         study_dir if study_dir.is_dir() else None))
        elif kind == "bench" and module not in {b.module for b in bench_out}:
            bench_out.append(BenchOutcome(module, FAILED, 0.0, {}, "interrupted"))
        say("reproduce: interrupted; writing the report of what ran")
        return outcomes, bench_out, True
    return outcomes, bench_out, False


def _fill_not_run(outcomes: List[StudyOutcome], bench_out: List[BenchOutcome],
                  studies: Sequence[str], benches: Sequence[str], sel_s: Sequence[str],
                  sel_b: Sequence[str], interrupted: bool
                  ) -> Tuple[Tuple[StudyOutcome, ...], Tuple[BenchOutcome, ...]]:
    """Every study and benchmark, in their order; those that did not run say why."""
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
    return tuple(outcomes), tuple(bench_out)


def report_is_complete(report_md: Path) -> bool:
    """Whether ``report_md`` is a report of a run in which every selected study ran and
    none failed (its header's result line says so)."""
    try:
        text = report_md.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False
    for line in text.splitlines():
        if line.startswith("- result: "):
            return line.startswith(("- result: all studies ran", "- result: all selected studies ran"))
    return False


def _beside(out: Path, kind: str, started: _dt.datetime) -> Path:
    """A new folder name ``out/KIND-YYYYmmddTHHMMSSZ`` (``-2``, ``-3``... if taken)."""
    base = f"{kind}-{started.strftime('%Y%m%dT%H%M%SZ')}"
    dest = out / base
    k = 2
    while dest.exists():
        dest = out / f"{base}-{k}"
        k += 1
    return dest


def _moved(result: ReproduceResult, root: Path, kept: Optional[Path]) -> ReproduceResult:
    """``result`` with its paths under ``root`` instead of the staging folder."""
    studies = tuple(dataclasses.replace(s, out_dir=root / s.name) if s.out_dir is not None else s
                    for s in result.studies)
    return dataclasses.replace(result, out_dir=root, report_md=root / "report.md",
                               report_html=root / "report.html", studies=studies,
                               kept_previous=kept)


def _swap_in(stage: Path, out: Path, replace_names: Sequence[str]) -> None:
    """Move everything in ``stage`` into ``out``, each entry replacing the one of the same
    name as a whole (the old ones, and those named in ``replace_names`` that this run did
    not write, are removed); the report files go last."""
    old = Path(tempfile.mkdtemp(prefix=".reproduce-", suffix=".old", dir=out))
    try:
        new = [p.name for p in stage.iterdir() if p.name not in REPORT_FILES]
        new += [n for n in REPORT_FILES if (stage / n).exists()]
        for name in list(dict.fromkeys(list(replace_names) + new)):
            target = out / name
            if target.exists() or target.is_symlink():
                target.rename(old / name)
            if (stage / name).exists():
                (stage / name).rename(target)
    finally:
        shutil.rmtree(old, ignore_errors=True)
    shutil.rmtree(stage, ignore_errors=True)


def _settle(staged: ReproduceResult, out: Path, started: _dt.datetime,
            studies_run: Sequence[str]) -> ReproduceResult:
    """Put the staged run in place, or beside a complete earlier report it must not
    replace (when the run was interrupted or a study failed)."""
    stage = staged.out_dir
    prev = out / "report.md"
    if prev.is_file() and report_is_complete(prev) and (staged.interrupted or not staged.ok):
        dest = _beside(out, "interrupted" if staged.interrupted else "failed", started)
        stage.rename(dest)
        return _moved(staged, dest, out / "report.html")
    _swap_in(stage, out, [short_name(m) for m in studies_run])
    return _moved(staged, out, None)


def _set_aside(stage: Path, out: Path, started: _dt.datetime) -> None:
    """After an unexpected error: keep what the run wrote as ``out/incomplete-...``."""
    if not stage.exists():
        return
    if any(stage.iterdir()):
        with contextlib.suppress(OSError):
            stage.rename(_beside(out, "incomplete", started))
            return
    shutil.rmtree(stage, ignore_errors=True)


def reproduce(out_dir: Union[str, Path], quick: bool = False, *,
              only: Optional[Sequence[str]] = None,
              studies: Optional[Sequence[str]] = None,
              benches: Optional[Sequence[str]] = None,
              progress: Optional[bool] = None,
              log: Optional[TextIO] = None,
              quiet_stdout: bool = False,
              cache: Optional[Union[str, Path]] = None) -> ReproduceResult:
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
    cache : path, optional
        A folder kept between runs for the studies' long, resumable computations (the
        LPPLS indicator histories): a rerun, or a run after an interrupt, continues them
        instead of starting again. Nothing else is written there.

    Returns
    -------
    ReproduceResult
        Written even when studies fail; see :attr:`ReproduceResult.failed`. Its
        ``out_dir`` is where this run's report is (``out_dir`` itself, or the
        ``interrupted-*`` / ``failed-*`` folder beside a complete earlier report).

    Raises
    ------
    toolbox.errors.Interrupted
        After SIGINT or SIGTERM (a ``KeyboardInterrupt``), once the report of what ran
        is written; its ``result`` is the :class:`ReproduceResult` and its ``hint``
        says where the report is.
    """
    log = sys.stderr if log is None else log
    studies = list(STUDY_MODULES if studies is None else studies)
    benches = list(BENCH_MODULES if benches is None else benches)
    sel_s, sel_b = _select(only, studies, benches)
    if cache is not None:  # before the output folder: a bad cache leaves nothing behind
        if str(cache).strip() == "":
            raise InputError("--cache needs a folder name (got an empty one)")
        cache = Path(cache)
        if cache.exists() and not cache.is_dir():
            raise InputError(f"--cache {cache} is a file; give a folder")
        try:
            cache.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create the cache folder {cache}: {exc.strerror or exc}") from None
        check_cache(cache)
    out = prepare_out_dir(out_dir)
    started = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0)
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        log.write(msg + "\n")
        log.flush()

    redirect = contextlib.redirect_stdout(log) if quiet_stdout else contextlib.nullcontext()
    try:
        stage = Path(tempfile.mkdtemp(prefix=".reproduce-", suffix=".partial", dir=out))
    except OSError as exc:
        raise InputError(f"cannot write in the output folder {out}: {exc.strerror or exc}") from None
    guard = InterruptGuard()
    try:
        with guard:
            with redirect:
                outcomes, bench_out, interrupted = _run_all(sel_s, sel_b, stage, quick, progress,
                                                            say, guard, cache)
            with guard.hold():
                all_s, all_b = _fill_not_run(outcomes, bench_out, studies, benches, sel_s, sel_b,
                                             interrupted)
                from toolbox import __version__
                staged = ReproduceResult(stage, stage / "report.md", stage / "report.html",
                                         bool(quick), started.isoformat().replace("+00:00", "Z"),
                                         time.perf_counter() - t0, __version__, all_s, all_b,
                                         tuple(only or ()), interrupted)
                write_report(staged)
                result = _settle(staged, out, started, sel_s)
    except BaseException:
        _set_aside(stage, out, started)
        raise
    if result.kept_previous is not None:
        say(f"reproduce: the complete report already in {out} is kept; this run's report "
            f"is {result.report_html}")
    if interrupted or guard.signalled:
        exc = guard.exception()
        exc.result = result  # type: ignore[attr-defined]
        exc.hint = (f"the report of what ran is {result.report_html}"  # type: ignore[attr-defined]
                    + (f" (the complete report {result.kept_previous} is kept)"
                       if result.kept_previous is not None else ""))
        raise exc
    return result


def check_cache(cache: Path) -> None:
    """Check every resumable run kept in the cache folder before any study runs: a
    damaged or foreign file (a truncated chunk or ``config.json``, a chunk of other
    settings) is a :class:`~toolbox.errors.DataError` naming it (exit status 2), not a
    study failing after the others have run."""
    from toolbox.markets.lppl.scale import check_results_folder

    for cfg in sorted(Path(cache).rglob("config.json")):
        check_results_folder(cfg.parent)


def write_report(result: ReproduceResult) -> Tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` into ``result.out_dir`` through
    :mod:`toolbox.output` (each written aside, then renamed, so a crash never leaves half
    a report)."""
    from toolbox.errors import OutputError
    from toolbox.output import write_text

    written = []
    for path, text in ((result.report_md, render_markdown(result)),
                       (result.report_html, render_html(result))):
        try:
            write_text(text, str(path), flag="report")
        except OutputError:
            raise
        except OSError as exc:
            raise InputError(f"cannot write {path}: {exc.strerror or exc}") from None
        written.append(path)
    return written[0], written[1]


__all__ = ["STUDY_MODULES", "BENCH_MODULES", "REPORT_FILES", "reproduce", "prepare_out_dir",
           "write_report", "report_is_complete", "check_cache"]
