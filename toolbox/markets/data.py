"""Loaders for daily index closes: the shipped S&P 500 and DJIA series, or a user CSV.

Every loader returns a :class:`pandas.Series` of positive finite floats with a sorted,
duplicate-free :class:`pandas.DatetimeIndex`. Malformed files raise
:class:`toolbox.errors.DataError` naming the offending row (1-based data row, the
header being row 0) or column.
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import List, Optional, Union

import numpy as np
import pandas as pd

from toolbox.errors import DataError, InputError

#: the folder holding the shipped CSVs (works from the repo and after ``pip install -e .``)
def _data_dir() -> Path:
    """The shipped data: ``data/`` beside the packages (a checkout or an editable install),
    else where a wheel installs it (``<prefix>/share/faultcast/data``)."""
    import sys

    here = Path(__file__).resolve().parents[2] / "data"
    if here.is_dir():
        return here
    return Path(sys.prefix) / "share" / "faultcast" / "data"


DATA_DIR = _data_dir()

#: shipped indices: name -> (file, description)
INDICES = {
    "sp500": ("sp500_daily.csv", "S&P 500 daily close, 1950-01-03..2018-12-07 (openintro)"),
    "djia": ("djia_daily.csv", "Dow Jones Industrial Average daily close, 1885-02-16..2023-11-21 (stevedata)"),
}


def csv_header(path: Union[str, Path]) -> List[str]:
    """The column names on a CSV file's header line.

    Raises
    ------
    DataError
        The file is not text (does not decode as UTF-8, or holds NUL bytes).
    """
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            return next(csv.reader(fh), [])
    except (UnicodeDecodeError, csv.Error) as exc:
        raise DataError(f"{path}: not a text CSV file ({exc})") from None


def delimiter_hint(columns) -> str:
    """A note for a header read as one column that holds another separator (``;``, tab,
    ``|``): the file is not comma separated. Empty otherwise."""
    columns = list(columns)
    if len(columns) != 1:
        return ""
    for sep, name in ((";", "semicolons"), ("\t", "tabs"), ("|", "vertical bars")):
        if sep in str(columns[0]):
            return (f"; the header reads as one column {columns[0]!r}: the file looks separated by {name}, "
                    "and CSV files here are comma separated")
    return ""


def load_csv(path: Union[str, Path], date_column: str = "date", value_column: str = "close",
             name: Optional[str] = None, date_format: Optional[str] = None) -> pd.Series:
    """Load a daily series from a CSV file.

    Parameters
    ----------
    path : str or Path
        The CSV file (comma separated, one header line; another separator is refused
        with a message that says so).
    date_column, value_column : str
        Names of the date column and of the value column (prices, positive and finite).
        Dates are ``YYYY-MM-DD``; a time or a time zone after the day (``1985-01-02
        16:00:00``, ``1985-01-02T00:00:00+05:00``) is ignored: the day as written is
        the date. Other layouts (``02/01/1985``) are refused unless ``date_format``
        (a :func:`~datetime.datetime.strptime` format, e.g. ``"%d/%m/%Y"``) is given.
    name : str, optional
        Name of the returned series (default: ``value_column``).

    Returns
    -------
    pandas.Series
        Values indexed by a sorted, unique DatetimeIndex named ``"date"``.

    Raises
    ------
    DataError
        File missing or unreadable, a column missing, a date that does not parse, a
        value that is not a positive finite number, dates not increasing or repeated.
        The message names the row (data rows counted from 1).
    """
    path = Path(path)
    if path.is_dir():
        raise DataError(f"{path} is a folder, not a CSV file")
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False)
    except Exception as exc:  # parser errors, encoding errors, empty file
        raise DataError(f"{path}: cannot read as CSV ({exc})") from exc
    for col, what in ((date_column, "date"), (value_column, "value")):
        if col not in raw.columns:
            raise DataError(f"{path}: {what} column {col!r} not found (columns: {', '.join(map(str, raw.columns))})"
                            + delimiter_hint(raw.columns))
    if len(raw) == 0:
        raise DataError(f"{path}: no data rows")
    dates = _parse_days(raw[date_column], date_format, path, date_column)
    values = pd.to_numeric(raw[value_column].str.strip(), errors="coerce").to_numpy(dtype=float)
    badv = np.flatnonzero(~(np.isfinite(values) & (values > 0)))
    if badv.size:
        i = int(badv[0])
        raise DataError(f"{path}: row {i + 1}: value {raw[value_column].iloc[i]!r} in column {value_column!r}"
                        " is not a positive finite number")
    dv = dates.to_numpy()
    if dv.size > 1:
        step = np.diff(dv)
        dup = np.flatnonzero(step == np.timedelta64(0))
        back = np.flatnonzero(step < np.timedelta64(0))
        if dup.size and (not back.size or dup[0] < back[0]):
            i = int(dup[0]) + 1
            raise DataError(f"{path}: row {i + 1}: duplicate date {dates.iloc[i].date()} (same as row {i})")
        if back.size:
            i = int(back[0]) + 1
            raise DataError(f"{path}: row {i + 1}: date {dates.iloc[i].date()} is before the previous row's "
                            f"{dates.iloc[i - 1].date()} (dates must be sorted, increasing)")
    index = pd.DatetimeIndex(dv, name="date")
    return pd.Series(values, index=index, name=name or value_column)


_ISO_DAY = r"(\d{4}-\d{2}-\d{2})(?:[ T].*)?"


def _parse_days(col: pd.Series, date_format: Optional[str], path, date_column: str) -> pd.Series:
    """Dates of a CSV column as days (times and time zones dropped, the day as written)."""
    txt = col.str.strip()
    if date_format is None:
        day = txt.str.fullmatch(_ISO_DAY)
        bad = np.flatnonzero(~day.fillna(False).to_numpy(bool))
        if bad.size:
            i = int(bad[0])
            raise DataError(f"{path}: row {i + 1}: date {col.iloc[i]!r} in column {date_column!r}: dates must be "
                            "YYYY-MM-DD (or give the layout with --date-format, e.g. %d/%m/%Y)")
        dates = pd.to_datetime(txt.str.extract(_ISO_DAY, expand=False), errors="coerce", format="%Y-%m-%d")
    else:
        dates = pd.to_datetime(txt, errors="coerce", format=date_format)
        if getattr(dates.dt, "tz", None) is not None:
            dates = dates.dt.tz_localize(None)
        dates = dates.dt.normalize()
    bad = np.flatnonzero(dates.isna().to_numpy())
    if bad.size:
        i = int(bad[0])
        raise DataError(f"{path}: row {i + 1}: date {col.iloc[i]!r} in column {date_column!r} does not parse"
                        + (f" with --date-format {date_format}" if date_format else ""))
    return dates


def load_index(name: str) -> pd.Series:
    """Load a shipped index: ``"sp500"`` or ``"djia"`` (daily closes, see data/README.md).

    Raises
    ------
    InputError
        Unknown index name.
    DataError
        The shipped file is missing (regenerate with ``python data/make_market_data.py``).
    """
    key = str(name).lower()
    if key not in INDICES:
        raise InputError(f"unknown index {name!r}; choose one of {', '.join(INDICES)}")
    fname, _ = INDICES[key]
    path = DATA_DIR / fname
    if not path.is_file():
        raise DataError(f"{path}: shipped data file missing; run `python data/make_market_data.py`")
    return load_csv(path, "date", "close", name=key)


def window(series: pd.Series, start=None, end=None) -> pd.Series:
    """The part of ``series`` between ``start`` and ``end`` (inclusive dates).

    Raises
    ------
    InputError
        ``start`` not before ``end``, or the window outside the data's dates.
    """
    s = pd.Timestamp(start) if start is not None else series.index[0]
    e = pd.Timestamp(end) if end is not None else series.index[-1]
    if not s < e:
        raise InputError(f"start {s.date()} must be before end {e.date()}")
    first, last = series.index[0], series.index[-1]
    if e < first or s > last:
        raise InputError(f"window {s.date()}..{e.date()} is outside the data ({first.date()}..{last.date()})")
    if s < first:
        raise InputError(f"start {s.date()} is before the first date of the data ({first.date()})")
    if e > last:
        raise InputError(f"end {e.date()} is after the last date of the data ({last.date()})")
    return series.loc[s:e]
