"""Rendering a :class:`~toolbox.report.runner.ReproduceResult`: the report as a list of
sections shared by both renderers, then GitHub Markdown (:func:`render_markdown`) and one
self-contained HTML page from the jinja2 template ``templates/report.html.j2``
(:func:`render_html`, figures embedded as PNG data URIs).
"""
from __future__ import annotations

import base64
from pathlib import Path
from typing import Any, Dict, List, Tuple
from urllib.parse import quote

import pandas as pd

from toolbox.report.document import (Figure, Table, Text, frame_to_html, frame_to_markdown,
                                     is_difference, mapping_frame)
from toolbox.report.markup import (TEMPLATES, inline_markdown_to_html, markdown_to_html,
                                   shift_headings)
from toolbox.report.provenance import git_commit, software_versions, project_root, provenance_markdown
from toolbox.report.runner import (FAILED, NOT_AVAILABLE, NOT_RUN, OK, ReproduceResult,
                                   StudyOutcome, figure_ok, one_line, exception_reason,
                                   resolve_figure, short_name)

#: most rows of one table shown in the report (the study's CSV has them all)
MAX_ROWS = 500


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
                     "note": one_line(s.reason, 160)})
    return pd.DataFrame(rows)


def _bench_summary(result: ReproduceResult) -> pd.DataFrame:
    return pd.DataFrame([{"benchmark": b.module, "status": "FAILED" if b.failed else b.status,
                          "time (s)": round(b.elapsed_s, 1) if b.status != NOT_RUN else float("nan"),
                          "note": one_line(b.reason, 160)} for b in result.benchmarks])


#: the targets on 2 cores for reproducing the source (its chapters' studies): a quick run
#: within 3 minutes, a full run within 20
TARGET_S = {True: 180.0, False: 1200.0}

#: the studies that go beyond the source (the FDI scoreboard, the LPPLS backtest over the
#: whole histories): timed apart from the source's own chapters
BEYOND_SOURCE = ("studies.lppl_backtest", "studies.fdi_benchmark", "studies.jsbsim_fdi")


def _time_note(result: ReproduceResult) -> str:
    """The run's time against its target. With studies beyond the source in the run, the
    target is the source's studies' and the parts are listed; else the whole run's."""
    target = TARGET_S[bool(result.quick)]
    if result.only:
        return ""
    kind = "quick" if result.quick else "full"
    ran = [s for s in result.studies if s.status != NOT_RUN]
    beyond = [s for s in ran if s.module in BEYOND_SOURCE]
    if not beyond:
        return "" if result.elapsed_s <= target else f" (over the {target / 60:.0f}-minute target of a {kind} run)"
    src = sum(s.elapsed_s for s in ran if s.module not in BEYOND_SOURCE)
    bey = sum(s.elapsed_s for s in beyond)
    ben = sum(b.elapsed_s for b in result.benchmarks if b.status != NOT_RUN)
    verdict = "within" if src <= target else "over"
    whole = "within" if result.elapsed_s <= target else "over"
    return (f" (the source's studies {src:.0f} s, {verdict} the {target / 60:.0f}-minute target of a {kind} run; "
            f"the studies beyond the source {bey:.0f} s; the benchmarks {ben:.0f} s; the whole run "
            f"{result.elapsed_s:.0f} s, {whole} that target)")


def _header_lines(result: ReproduceResult) -> List[str]:
    root = project_root()
    commit = git_commit(root)
    lines = [f"- faultcast version: {result.version}" + (f" (git {commit})" if commit else ""),
             f"- date: {result.started_utc} (UTC)",
             f"- mode: {'quick (fewer Monte Carlo runs, coarser grids)' if result.quick else 'full'}",
             f"- total time: {result.elapsed_s:.1f} s" + _time_note(result),
             f"- software: {software_versions()}"]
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
                if figure_ok(b, s.out_dir):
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
                        + " Speed figures are medians measured on the machine that ran the report."))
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
                out.append(f"**{caption}**\n\n*(table could not be rendered: {exception_reason(exc)})*")
        elif kind == "figure":
            s, fig = payload
            path = resolve_figure(fig, s.out_dir)
            link = _md_path(path, result.out_dir)
            out.append(f"![{fig.caption}]({link})\n\n*Figure: {fig.caption}* ([PNG]({link}))")
    return "\n\n".join(out).rstrip() + "\n"


def render_html(result: ReproduceResult) -> str:
    """The report as one self-contained HTML page (figures embedded as data URIs), from
    the jinja2 template ``templates/report.html.j2``."""
    blocks: List[Dict[str, Any]] = []
    toc: List[Dict[str, Any]] = []
    n_fig = 0
    for kind, payload in _sections(result):
        if kind in ("h1", "h2", "h3"):
            anchor, title = payload
            blocks.append({"kind": "heading", "level": int(kind[1]), "anchor": anchor,
                           "html": inline_markdown_to_html(title)})
            if kind == "h2":
                toc.append({"anchor": anchor, "html": inline_markdown_to_html(title)})
        elif kind == "md":
            blocks.append({"kind": "html", "html": markdown_to_html(payload)})
        elif kind == "note":
            blocks.append({"kind": "note", "html": inline_markdown_to_html(payload)})
        elif kind == "fail":
            who, text = payload
            tb = ""
            if getattr(who, "traceback", ""):
                tb = "\n".join(who.traceback.strip().splitlines()[-12:])
            blocks.append({"kind": "fail", "html": inline_markdown_to_html(text), "traceback": tb})
        elif kind == "table":
            caption, frame = payload
            try:
                html = frame_to_html(frame, caption, MAX_ROWS)
            except Exception as exc:  # one odd table must not lose the report
                html = None
                blocks.append({"kind": "note", "html": f"{caption}: table could not be rendered "
                                                       f"({exception_reason(exc)})"})
            if html is not None:
                blocks.append({"kind": "table", "html": html})
        elif kind == "figure":
            s, fig = payload
            data = resolve_figure(fig, s.out_dir).read_bytes()
            n_fig += 1
            blocks.append({"kind": "figure", "id": f"fig-{s.name}-{n_fig}",
                           "uri": "data:image/png;base64," + base64.b64encode(data).decode("ascii"),
                           "alt": fig.caption, "caption": inline_markdown_to_html(fig.caption)})
    # the table of contents goes after the header list (the first two items)
    blocks.insert(2, {"kind": "nav", "entries": toc})
    return TEMPLATES.get_template("report.html.j2").render(
        mode="quick" if result.quick else "full", blocks=blocks)


__all__ = ["MAX_ROWS", "TARGET_S", "render_markdown", "render_html"]
