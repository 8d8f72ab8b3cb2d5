"""Study reports: what a study in ``studies/`` returns, and how reports are rendered.

A study module exposes ``TITLE`` and ``run(out_dir, quick=False, progress=None)``
returning a :class:`StudyReport`. The blocks are rendered in order into Markdown and
HTML by ``faultcast reproduce`` (:mod:`toolbox.report.reproduce`).

Conventions a study follows so that the report picks its results up:

- ``report.table(caption, frame)``: any :class:`pandas.DataFrame` (a Series is taken
  as a one-column frame). The index is shown unless it is the default unnamed
  ``0..n-1`` range. Missing values (NaN, None, NA) are shown as an em dash. Put the
  source's numbers in their own columns beside ours (e.g. ``source`` and ``ours``).
- ``report.figure(caption, path)``: ``path`` names a PNG the study wrote, relative to
  its ``out_dir`` (an absolute path inside ``out_dir`` works too). The PNG is embedded
  in the HTML and linked from the Markdown. ``report.savefig(caption, fig, out_dir,
  filename)`` saves a Matplotlib figure, after checking that every plot in it has
  both axis labels, and adds the block.
- Where we differ from the source: either ``report.difference(markdown)`` or a
  ``report.text(...)`` block whose first line is a Markdown heading that starts with
  "Where we differ" (for instance ``"### Where we differ: detection times"``). Those
  blocks are gathered into the report's "Where we differ from the source" section
  (with the study's title) instead of being shown inline.
- Headings inside text blocks are demoted so that they nest under the study's heading;
  write them at any level.
"""
from __future__ import annotations

import datetime as _dt
import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, List, Optional, Sequence, Tuple, Union

import numpy as np
import pandas as pd

from toolbox.errors import InputError
from toolbox.report.markup import first_heading, table_html


@dataclass(frozen=True)
class Text:
    """A paragraph (or several) of Markdown."""
    markdown: str


@dataclass(frozen=True)
class Table:
    """A table with its caption; ``frame`` is written with its index unless that is
    the default unnamed ``0..n-1`` range."""
    caption: str
    frame: pd.DataFrame


@dataclass(frozen=True)
class Figure:
    """A PNG written by the study; ``path`` is relative to the study's ``out_dir``."""
    caption: str
    path: str


@dataclass(frozen=True)
class Difference:
    """Markdown explaining where and why a result differs from the source's.

    Rendered in the report's "Where we differ from the source" section."""
    markdown: str


Block = Union[Text, Table, Figure, Difference]

#: a Text block whose first line is a heading starting with this (case-insensitive)
#: counts as a :class:`Difference`
DIFFERENCE_HEADING = "where we differ"


def is_difference(block: Block) -> bool:
    """Whether ``block`` belongs in the "Where we differ from the source" section."""
    if isinstance(block, Difference):
        return True
    if not isinstance(block, Text):
        return False
    head = first_heading(block.markdown)
    return head is not None and head.strip().lower().startswith(DIFFERENCE_HEADING)


@dataclass
class StudyReport:
    """A study's results, in reading order."""
    name: str
    title: str
    blocks: List[Block] = field(default_factory=list)

    def text(self, markdown: str) -> "StudyReport":
        self.blocks.append(Text(markdown))
        return self

    def table(self, caption: str, frame: pd.DataFrame) -> "StudyReport":
        self.blocks.append(Table(caption, frame))
        return self

    def figure(self, caption: str, path: Union[str, Path]) -> "StudyReport":
        self.blocks.append(Figure(caption, str(path)))
        return self

    def difference(self, markdown: str) -> "StudyReport":
        """Explain where (and why) we differ from the source; gathered into the
        report's "Where we differ from the source" section."""
        self.blocks.append(Difference(markdown))
        return self

    def savefig(self, caption: str, fig: Any, out_dir: Union[str, Path], filename: str,
                dpi: int = 110) -> "StudyReport":
        """Save a Matplotlib figure as ``out_dir/filename`` (PNG) and add it.

        Raises :class:`~toolbox.errors.InputError` if a plot in the figure lacks an
        axis label (labels should carry units) or ``filename`` is not a ``.png``
        inside ``out_dir``.
        """
        check_axis_labels(fig, caption)
        rel = Path(filename)
        if rel.is_absolute() or ".." in rel.parts or rel.suffix.lower() != ".png":
            raise InputError(f"figure file name must be a relative .png path inside out_dir, got {filename!r}")
        target = Path(out_dir) / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        from toolbox.output import write_file

        write_file(str(target), lambda fh: fig.savefig(fh, dpi=dpi, format="png", bbox_inches="tight"),
                   flag="figure", binary=True)
        return self.figure(caption, rel.as_posix())

    @property
    def tables(self) -> List[Table]:
        return [b for b in self.blocks if isinstance(b, Table)]

    @property
    def figures(self) -> List[Figure]:
        return [b for b in self.blocks if isinstance(b, Figure)]

    @property
    def differences(self) -> List[Block]:
        return [b for b in self.blocks if is_difference(b)]


def check_axis_labels(fig: Any, what: str = "figure") -> None:
    """Raise :class:`InputError` unless every visible plot of ``fig`` has an x and a
    y label (colour bars and axes switched off are not checked)."""
    for i, ax in enumerate(getattr(fig, "axes", [])):
        if not ax.get_visible() or not getattr(ax, "axison", True):
            continue
        if getattr(ax, "_colorbar", None) is not None or ax.get_label() == "<colorbar>":
            continue
        if getattr(ax, "name", "") != "rectilinear":
            continue
        missing = [n for n, lab in (("x", ax.get_xlabel()), ("y", ax.get_ylabel())) if not lab.strip()]
        if missing:
            title = ax.get_title() or f"axes {i}"
            raise InputError(f"{what}: plot {title!r} has no {' or '.join(missing)} axis label "
                             f"(label the axes, with units)")


# --------------------------------------------------------------------------------
# Values and tables


MISSING = "\u2014"  # em dash


def _is_missing(v: Any) -> bool:
    if v is None:
        return True
    try:
        res = pd.isna(v)
    except (TypeError, ValueError):
        return False
    return bool(res) if isinstance(res, (bool,)) or getattr(res, "ndim", 1) == 0 else False


def format_value(v: Any) -> str:
    """A table cell as text: missing -> em dash, floats with at most 4 decimals
    (4 significant digits below 1, scientific notation when very large or small),
    integers as they are, booleans as yes/no, dates as ISO dates."""
    if _is_missing(v):
        return MISSING
    if isinstance(v, str):
        return v
    if isinstance(v, (bool, np.bool_)):
        return "yes" if bool(v) else "no"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        x = float(v)
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        if x == 0:
            return "0"
        ax = abs(x)
        if ax >= 1e9 or ax < 1e-4:
            s = f"{x:.4e}"
            mant, exp = s.split("e")
            mant = mant.rstrip("0").rstrip(".")
            return f"{mant}e{int(exp)}"
        s = f"{x:.4f}" if ax >= 1 else f"{x:.4g}"
        if "." in s and "e" not in s:
            s = s.rstrip("0").rstrip(".")
        return "0" if s in ("-0", "") else s
    if isinstance(v, numbers.Complex):
        return str(v)
    if isinstance(v, pd.Timestamp) or isinstance(v, _dt.datetime):
        ts = pd.Timestamp(v)
        return ts.strftime("%Y-%m-%d") if ts == ts.normalize() else ts.isoformat(sep=" ")
    if isinstance(v, _dt.date):
        return v.isoformat()
    if isinstance(v, (tuple, list)):
        return ", ".join(format_value(x) for x in v)
    return str(v)


def _as_frame(frame: Any) -> pd.DataFrame:
    if isinstance(frame, pd.DataFrame):
        return frame
    if isinstance(frame, pd.Series):
        return frame.to_frame()
    raise InputError(f"a table must be a pandas DataFrame, got {type(frame).__name__}")


def _shows_index(frame: pd.DataFrame) -> bool:
    idx = frame.index
    if any(n is not None for n in idx.names):
        return True
    if isinstance(idx, pd.RangeIndex) and idx.start == 0 and idx.step == 1:
        return False
    return True


def _label(v: Any) -> str:
    if isinstance(v, tuple):
        parts = [format_value(x) for x in v if not _is_missing(x) and str(x) != ""]
        return " / ".join(parts)
    return "" if v is None else format_value(v)


def table_cells(frame: Any, max_rows: Optional[int] = None
                ) -> Tuple[List[str], List[List[str]], List[bool], int]:
    """``(header, rows, numeric, n_hidden)``: the table as strings, whether each
    column is numeric (right aligned), and how many rows were left out."""
    frame = _as_frame(frame)
    header: List[str] = []
    numeric: List[bool] = []
    cols: List[List[str]] = []
    n = len(frame)
    keep = n if max_rows is None else min(n, int(max_rows))
    sub = frame.iloc[:keep]
    if _shows_index(frame):
        idx = sub.index
        names = list(frame.index.names)
        for level, name in enumerate(names):
            header.append("" if name is None else _label(name))
            values = idx.get_level_values(level)
            cols.append([format_value(v) for v in values])
            numeric.append(pd.api.types.is_numeric_dtype(values.dtype) and not pd.api.types.is_bool_dtype(values.dtype))
    for j, col in enumerate(frame.columns):
        header.append(_label(col))
        series = sub.iloc[:, j]
        cols.append([format_value(v) for v in series.tolist()])
        dt = frame.dtypes.iloc[j]
        numeric.append(pd.api.types.is_numeric_dtype(dt) and not pd.api.types.is_bool_dtype(dt))
    rows = [list(r) for r in zip(*cols)] if cols else [[] for _ in range(keep)]
    return header, rows, numeric, n - keep


def _md_cell(s: str) -> str:
    return s.replace("\\", "\\\\").replace("|", "\\|").replace("\r", " ").replace("\n", " ").strip()


def frame_to_markdown(frame: Any, max_rows: Optional[int] = None) -> str:
    """A pipe table (GitHub Markdown) of ``frame``, written by
    :meth:`pandas.DataFrame.to_markdown` (tabulate's ``pipe`` format).

    Numeric columns are right aligned, missing values are shown as an em dash, and the
    index is a column unless it is the default unnamed ``0..n-1`` range."""
    header, rows, numeric, hidden = table_cells(frame, max_rows)
    if not header:
        return f"*(empty table, {len(rows)} rows)*"
    cells = pd.DataFrame([[_md_cell(c) for c in r] for r in rows],
                         columns=range(len(header)), dtype=object)
    text = cells.to_markdown(index=False, headers=[_md_cell(h) for h in header], tablefmt="pipe",
                             colalign=["right" if n else "left" for n in numeric],
                             disable_numparse=True)
    if hidden:
        text += f"\n\n*({hidden} more rows not shown)*"
    return text


def frame_to_html(frame: Any, caption: Optional[str] = None, max_rows: Optional[int] = None) -> str:
    """An HTML ``<table>`` of ``frame`` (same cells as :func:`frame_to_markdown`), from
    the report's jinja2 table template (cells escaped by jinja2)."""
    header, rows, numeric, hidden = table_cells(frame, max_rows)
    return table_html(header, rows, numeric, hidden, caption)


def flatten(obj: Any, prefix: str = "") -> List[Tuple[str, Any]]:
    """``[(dotted key, value)]`` of a nested dict (lists of scalars kept as lists)."""
    rows: List[Tuple[str, Any]] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, dict):
                rows.extend(flatten(v, key))
            else:
                rows.append((key, v))
    else:
        rows.append((prefix or "value", obj))
    return rows


def mapping_frame(obj: Any, key: str = "figure", value: str = "value") -> pd.DataFrame:
    """A two-column frame of a (nested) dict, for printing benchmark figures."""
    rows = flatten(obj)
    return pd.DataFrame({key: [k for k, _ in rows],
                         value: pd.Series([v if not isinstance(v, (list, tuple)) or len(v) <= 12
                                           else f"{len(v)} values" for _, v in rows], dtype=object)})


__all__ = [
    "Text", "Table", "Figure", "Difference", "Block", "StudyReport", "is_difference",
    "check_axis_labels", "format_value", "table_cells", "frame_to_markdown",
    "frame_to_html", "flatten", "mapping_frame", "DIFFERENCE_HEADING", "MISSING",
]


def study_main(run: Any, prog: str, description: str, argv: Optional[Sequence[str]] = None) -> int:
    """The command line of a study script: ``python -m studies.NAME --out DIR [--quick]``."""
    import argparse

    ap = argparse.ArgumentParser(prog=prog, description=description)
    ap.add_argument("--out", required=True, help="output folder (CSV and PNG)")
    ap.add_argument("--quick", action="store_true", help="fewer runs, coarser grids")
    a = ap.parse_args(argv)
    rep = run(Path(a.out), a.quick)
    print(f"{rep.title}: wrote {a.out} ({len(rep.tables)} tables, {len(rep.figures)} figures)")
    return 0
