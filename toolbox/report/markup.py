"""Markup of the reports: Markdown parsed and rendered by markdown-it-py, HTML written by
jinja2 templates (``toolbox/report/templates``).

One CommonMark parser with GitHub pipe tables serves the whole report: the text blocks
and the data READMEs are rendered to HTML by :func:`markdown_to_html`, captions and
headings by :func:`inline_markdown_to_html`, and the same parser finds the headings that
:func:`shift_headings` demotes and that :func:`first_heading` reads. Raw HTML in the
Markdown is escaped, not passed through, and links to ``javascript:`` and the like are
not made (markdown-it's link validation). :data:`TEMPLATES` loads the page and table
templates, with autoescaping on: text put into them is escaped by jinja2.
"""
from __future__ import annotations

from typing import List, Optional, Sequence, Tuple

import jinja2
from markdown_it import MarkdownIt
from markupsafe import Markup

#: the parser: CommonMark, pipe tables, raw HTML off, HTML5 void tags (``<hr>``)
MARKDOWN = MarkdownIt("commonmark", {"html": False, "xhtmlOut": False}).enable("table")


#: the report's HTML templates (``report.html.j2``, ``table.html.j2``), autoescaped
TEMPLATES = jinja2.Environment(loader=jinja2.PackageLoader("toolbox.report", "templates"),
                               autoescape=True, trim_blocks=True, lstrip_blocks=True,
                               undefined=jinja2.StrictUndefined, keep_trailing_newline=True)


def markdown_to_html(markdown: str) -> Markup:
    """Block Markdown (CommonMark with pipe tables) to HTML."""
    return Markup(MARKDOWN.render(str(markdown)))


def inline_markdown_to_html(text: str) -> Markup:
    """Inline Markdown (code, links, emphasis) to HTML; everything else escaped."""
    return Markup(MARKDOWN.renderInline(str(text)))


def table_html(header: Sequence[str], rows: Sequence[Sequence[str]], numeric: Sequence[bool],
               hidden: int = 0, caption: Optional[str] = None) -> Markup:
    """An HTML ``<table>`` of cells that are already text (see
    :func:`toolbox.report.document.table_cells`); numeric columns get the class ``num``,
    the others ``txt``; ``caption`` is inline Markdown."""
    cap = None if caption is None else inline_markdown_to_html(caption)
    html = TEMPLATES.get_template("table.html.j2").module.table(
        header=list(header), rows=[list(r) for r in rows], numeric=list(numeric),
        hidden=int(hidden), caption=cap)
    return Markup(str(html).strip())


def _atx_headings(text: str) -> List[Tuple[int, int, str]]:
    """``[(line index, level, heading text)]`` of the top-level ``#`` headings."""
    tokens = MARKDOWN.parse(text)
    out = []
    for k, tok in enumerate(tokens):
        if (tok.type == "heading_open" and tok.level == 0 and tok.markup.startswith("#")
                and tok.map is not None):
            out.append((tok.map[0], int(tok.tag[1]), tokens[k + 1].content))
    return out


def shift_headings(markdown: str, min_level: int) -> str:
    """Demote the ``#`` headings of ``markdown`` so that the highest is ``min_level``.

    Code blocks are left alone (the parser knows what is code); headings already deep
    enough are unchanged; no heading goes below level 6."""
    lines = str(markdown).splitlines()
    heads = _atx_headings("\n".join(lines))
    if not heads or min(level for _, level, _ in heads) >= min_level:
        return "\n".join(lines)
    shift = min_level - min(level for _, level, _ in heads)
    for idx, level, text in heads:
        lines[idx] = "#" * min(6, level + shift) + " " + text
    return "\n".join(lines)


def first_heading(markdown: str) -> Optional[str]:
    """The text of the heading ``markdown`` opens with, or ``None`` when its first block
    is not a heading."""
    tokens = MARKDOWN.parse(str(markdown))
    if len(tokens) > 1 and tokens[0].type == "heading_open":
        return tokens[1].content
    return None


__all__ = ["MARKDOWN", "TEMPLATES", "markdown_to_html", "inline_markdown_to_html",
           "table_html", "shift_headings", "first_heading"]
