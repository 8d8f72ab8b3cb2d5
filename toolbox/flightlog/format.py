"""The flight log format: one row per sample, every column named with its unit.

A log is a CSV or Parquet file (or a pandas DataFrame in the same layout):

* ``time_s``: strictly increasing. Non-uniform sampling (an interval 1% off the median)
  is resampled to the median interval rounded to two significant digits, by linear
  interpolation (with a note); a gap over :data:`MAX_GAP_S` is refused.
* sensors (any subset): ``p_dps, q_dps, r_dps, phi_deg, theta_deg, psi_deg, alpha_deg,
  beta_deg, vt_fps, alt_ft, nx_g, ny_g, nz_g``;
* inputs, the commands to the actuators in the textbook's sign conventions:
  ``throttle`` (0..1), ``elevator_cmd_deg, aileron_cmd_deg, rudder_cmd_deg``;
* optional: ``thrust_cmd_lbf``, the thrust command itself for an aircraft whose engine
  is commanded in thrust (the range's): used instead of ``throttle`` when present;
* optional measured surface positions ``elevator_deg, aileron_deg, rudder_deg``;
* optional labels for scoring, constant over the log, empty in a fault-free one:
  ``fault_onset_s`` (s, on the log's own clock), ``fault_kind`` (``jam``, ``runaway``,
  ``float``, ``loe``, ``oscillatory``; ``bias``, ``drift``, ``stuck``, ``noise`` for a
  sensor), ``fault_target`` (``elevator``, ``aileron``, ``rudder``, or
  ``sensor:<signal>``), and the optional figures ``fault_size`` (the fault's size in
  the scoreboard's units) and ``fault_value`` (the true final position in deg, or the
  remaining effectiveness).

Any other column is kept aside as an extra, unless its name starts like one of the
format's signals (``alpha``, ``vt``, ``elevator``, ``fault`` ...) without being one: such
a column is misnamed or carries a unit the format does not use (``alpha_rad``,
``vt_kt``, plain ``p``), and the log is refused. Every refusal is a
:class:`~toolbox.errors.DataError` whose one-line message names the file and the
column or the row (a CSV's line number counts the header as line 1).
"""
from __future__ import annotations

import hashlib
import io
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from toolbox.errors import DataError
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")

__all__ = ["TIME_COLUMN", "SENSOR_COLUMNS", "INPUT_COLUMNS", "POSITION_COLUMNS",
           "LABEL_COLUMNS", "LABEL_FIGURES", "THRUST_COLUMN", "MAX_GAP_S", "LOG_SUFFIXES", "LogLabel",
           "FlightLog", "read_log", "read_logs", "log_paths", "write_log", "frame_fingerprint"]

TIME_COLUMN = "time_s"
#: log column -> measured signal (:data:`toolbox.flight.control.MEAS_NAMES`)
SENSOR_COLUMNS: Dict[str, str] = {
    "p_dps": "p", "q_dps": "q", "r_dps": "r", "phi_deg": "phi", "theta_deg": "theta",
    "psi_deg": "psi", "alpha_deg": "alpha", "beta_deg": "beta", "vt_fps": "vt",
    "alt_ft": "alt", "nx_g": "nx", "ny_g": "ny", "nz_g": "nz"}
INPUT_COLUMNS: Tuple[str, ...] = ("throttle", "elevator_cmd_deg", "aileron_cmd_deg",
                                  "rudder_cmd_deg")
#: measured surface positions -> measured signal
POSITION_COLUMNS: Dict[str, str] = {"elevator_deg": "elevator", "aileron_deg": "aileron",
                                    "rudder_deg": "rudder"}
LABEL_COLUMNS: Tuple[str, ...] = ("fault_onset_s", "fault_kind", "fault_target")
LABEL_FIGURES: Tuple[str, ...] = ("fault_size", "fault_value")
THRUST_COLUMN = "thrust_cmd_lbf"
NUMBER_COLUMNS: Tuple[str, ...] = ((TIME_COLUMN,) + tuple(SENSOR_COLUMNS) + INPUT_COLUMNS
                                   + (THRUST_COLUMN,) + tuple(POSITION_COLUMNS))
#: every column the format defines, in the order messages name missing ones
FORMAT_COLUMNS: Tuple[str, ...] = NUMBER_COLUMNS + LABEL_COLUMNS + LABEL_FIGURES
#: the largest interval between two samples a log may have
MAX_GAP_S = 0.1
LOG_SUFFIXES = (".csv", ".parquet", ".pq")
#: a column starting with one of these (then "_" or the end) is the format's or misnamed
_RESERVED = ("time", "p", "q", "r", "phi", "theta", "psi", "alpha", "beta", "vt", "alt",
             "nx", "ny", "nz", "throttle", "thrust", "elevator", "aileron", "rudder", "fault")
_UNIT_HINT = {"time": "time_s", "p": "p_dps", "q": "q_dps", "r": "r_dps", "phi": "phi_deg",
              "theta": "theta_deg", "psi": "psi_deg", "alpha": "alpha_deg",
              "beta": "beta_deg", "vt": "vt_fps", "alt": "alt_ft", "nx": "nx_g",
              "ny": "ny_g", "nz": "nz_g", "throttle": "throttle (0..1)",
              "thrust": "thrust_cmd_lbf",
              "elevator": "elevator_cmd_deg or elevator_deg",
              "aileron": "aileron_cmd_deg or aileron_deg",
              "rudder": "rudder_cmd_deg or rudder_deg",
              "fault": "fault_onset_s, fault_kind, fault_target, fault_size, fault_value"}
ACTUATOR_KINDS = ("jam", "runaway", "float", "loe", "oscillatory")
SENSOR_KINDS = ("bias", "drift", "stuck", "noise")
SURFACE_TARGETS = ("elevator", "aileron", "rudder")


@dataclass(frozen=True)
class LogLabel:
    """A log's fault label: ``onset_s`` None for a fault-free log."""

    onset_s: Optional[float] = None
    kind: Optional[str] = None
    target: Optional[str] = None
    size: Optional[float] = None
    value: Optional[float] = None

    @property
    def faulty(self) -> bool:
        return self.onset_s is not None

    @property
    def label(self) -> Optional[str]:
        """The benchmark's label (``elevator:jam``, ``sensor:alpha:drift``), None if
        fault-free."""
        return None if not self.faulty else f"{self.target}:{self.kind}"


@dataclass(frozen=True, eq=False)
class FlightLog:
    """One flight log, checked and on a uniform time grid starting at 0.

    Attributes
    ----------
    source : str
        The file (or ``"<DataFrame>"``) it came from.
    time_s : ndarray (n,)
        ``k * dt_s`` (the log's own clock minus ``t0_s``).
    t0_s, dt_s : float
        The log's first time stamp and its sample interval.
    signals : dict
        The format's number columns present (sensors, inputs, positions), log units.
    label : LogLabel or None
        None when the log carries no label columns (unlabelled).
    notes : tuple of str
        What was done to the log (resampling).
    fingerprint : str
        SHA-256 of the file's bytes (of the frame's CSV text for a DataFrame).
    extras : tuple of str
        The names of the columns kept aside.
    """

    source: str
    time_s: np.ndarray
    t0_s: float
    dt_s: float
    signals: Dict[str, np.ndarray]
    label: Optional[LogLabel]
    notes: Tuple[str, ...] = ()
    fingerprint: str = ""
    extras: Tuple[str, ...] = ()

    @property
    def steps(self) -> int:
        return int(self.time_s.size)

    @property
    def duration_s(self) -> float:
        return float(self.steps * self.dt_s)

    @property
    def columns(self) -> Tuple[str, ...]:
        return tuple(c for c in NUMBER_COLUMNS if c in self.signals)

    def missing(self, needed: Sequence[str]) -> Optional[str]:
        """The first of ``needed`` columns the log lacks (None when it has them all;
        ``thrust_cmd_lbf`` stands in for ``throttle``)."""
        for c in needed:
            if c == "throttle" and THRUST_COLUMN in self.signals:
                continue
            if c != TIME_COLUMN and c not in self.signals:
                return c
        return None

    def require(self, needed: Sequence[str], why: str = "") -> None:
        """Refuse a log without one of ``needed`` (DataError naming the first missing)."""
        c = self.missing(needed)
        if c is not None:
            raise DataError(f"log {self.source} has no {c} column" + (f" ({why})" if why else ""))

    def summary(self) -> Dict[str, object]:
        lab = self.label
        return {"source": self.source, "rows": self.steps, "dt_s": self.dt_s,
                "duration_s": self.duration_s, "t0_s": self.t0_s,
                "columns": list(self.columns), "fingerprint": self.fingerprint,
                "label": None if lab is None else lab.label,
                "notes": list(self.notes)}


# ---------------------------------------------------------------------------- reading
def _where(source: str, csv: bool, row: int) -> str:
    return f"log {source}, line {row + 2}" if csv else f"log {source}, row {row}"


def check_unique_columns(cols: Sequence[str], where: str) -> None:
    """A :class:`DataError` naming the first column of a header that appears twice (a log's,
    an inputs file's); ``where`` starts the message."""
    seen = {}
    for j, c in enumerate(cols):
        if c in seen:
            raise DataError(f"{where}: column {c} appears twice (columns {seen[c] + 1} and "
                            f"{j + 1})")
        seen[c] = j


def _check_names(cols: List[str], source: str) -> None:
    check_unique_columns(cols, f"log {source}")
    for c in cols:
        if c in FORMAT_COLUMNS:
            continue
        low = c.strip().lower()
        if low in FORMAT_COLUMNS:
            raise DataError(f"log {source}: column {c!r} is misnamed; the format's name is "
                            f"{low}")
        head = low.split("_")[0]
        if head in _RESERVED:
            raise DataError(f"log {source}: column {c!r} is not a column of the format (a "
                            f"misnamed column or a unit the format does not use); "
                            f"{head} is logged as {_UNIT_HINT[head]}")


def _numbers(frame: pd.DataFrame, col: str, source: str, csv: bool) -> np.ndarray:
    raw = frame[col]
    if raw.dtype.kind in "fiu":
        v = raw.to_numpy(float)
    elif raw.dtype.kind == "b":
        raise DataError(f"log {source}: column {col} holds true/false values, not numbers")
    else:
        v = pd.to_numeric(raw, errors="coerce").to_numpy(float)
    bad = ~np.isfinite(v)
    if bad.any():
        i = int(np.argmax(bad))
        cell = raw.iloc[i]
        what = ("empty" if (cell is None or (isinstance(cell, float) and np.isnan(cell))
                            or str(cell).strip() == "") else repr(cell) if
                not isinstance(cell, (int, float, np.floating)) else str(cell))
        raise DataError(f"{_where(source, csv, i)}: {col} is not a finite number ({what})")
    return v


def _text(frame: pd.DataFrame, col: str) -> np.ndarray:
    v = frame[col]
    return np.array(["" if (x is None or (isinstance(x, float) and np.isnan(x)))
                     else str(x).strip() for x in v], dtype=object)


def _constant(values, col: str, source: str, csv: bool):
    first = values[0]
    same = np.array([x == first or (_is_blank(x) and _is_blank(first)) for x in values])
    if not same.all():
        i = int(np.argmax(~same))
        raise DataError(f"{_where(source, csv, i)}: {col} changes within the log (labels are "
                        f"constant over a log)")
    return first


def _is_blank(x) -> bool:
    return x is None or (isinstance(x, float) and np.isnan(x)) or str(x).strip() == ""


def _labels(frame: pd.DataFrame, source: str, csv: bool) -> Optional[LogLabel]:
    present = [c for c in LABEL_COLUMNS if c in frame.columns]
    if not present:
        for c in LABEL_FIGURES:
            if c in frame.columns:
                raise DataError(f"log {source}: column {c} without the label columns "
                                f"{', '.join(LABEL_COLUMNS)}")
        return None
    for c in LABEL_COLUMNS:
        if c not in frame.columns:
            raise DataError(f"log {source}: label column {c} is missing (a labelled log has "
                            f"{', '.join(LABEL_COLUMNS)})")
    onset = _constant(list(frame["fault_onset_s"]), "fault_onset_s", source, csv)
    kind = _constant(list(_text(frame, "fault_kind")), "fault_kind", source, csv)
    target = _constant(list(_text(frame, "fault_target")), "fault_target", source, csv)
    figs = {}
    for c in LABEL_FIGURES:
        if c in frame.columns:
            figs[c] = _constant(list(frame[c]), c, source, csv)
    if _is_blank(onset):
        if kind or target:
            raise DataError(f"log {source}: fault_kind/fault_target are set but fault_onset_s "
                            f"is empty (a fault-free log leaves all three empty)")
        return LogLabel()
    try:
        onset = float(onset)
    except (TypeError, ValueError):
        raise DataError(f"log {source}: fault_onset_s is not a number ({onset!r})") from None
    if not np.isfinite(onset):
        raise DataError(f"log {source}: fault_onset_s is not a finite number ({onset})")
    if target in SURFACE_TARGETS:
        if kind not in ACTUATOR_KINDS:
            raise DataError(f"log {source}: fault_kind {kind!r} is not an actuator failure "
                            f"({', '.join(ACTUATOR_KINDS)})")
    elif target.startswith("sensor:") and target[7:] in set(SENSOR_COLUMNS.values()) | set(
            SURFACE_TARGETS):
        if kind not in SENSOR_KINDS:
            raise DataError(f"log {source}: fault_kind {kind!r} is not a sensor failure "
                            f"({', '.join(SENSOR_KINDS)})")
    else:
        raise DataError(f"log {source}: fault_target {target!r} is not elevator, aileron, "
                        f"rudder or sensor:<signal>")
    out = {}
    for c, v in figs.items():
        if _is_blank(v):
            out[c] = None
            continue
        try:
            out[c] = float(v)
        except (TypeError, ValueError):
            raise DataError(f"log {source}: {c} is not a number ({v!r})") from None
    return LogLabel(onset, kind, target, out.get("fault_size"), out.get("fault_value"))


def _grid(t: np.ndarray, source: str, csv: bool):
    if t.size < 2:
        raise DataError(f"log {source} has {t.size} row(s); a log needs at least two samples")
    d = np.diff(t)
    if (d <= 0).any():
        i = int(np.argmax(d <= 0)) + 1
        raise DataError(f"{_where(source, csv, i)}: time_s does not increase strictly "
                        f"({t[i - 1]:g} then {t[i]:g})")
    if (d > MAX_GAP_S + 1e-9).any():
        i = int(np.argmax(d > MAX_GAP_S + 1e-9)) + 1
        raise DataError(f"{_where(source, csv, i)}: a gap of {d[i - 1]:.3g} s in time_s "
                        f"(at most {MAX_GAP_S:g} s between samples)")
    dt = float(np.round(np.median(d), 6))
    if dt <= 0:
        dt = float(np.median(d))
    uniform = bool(np.all(np.abs(d - dt) <= 0.01 * dt))
    if not uniform:   # resample at the median interval to two significant digits
        dt = float(f"{np.median(d):.2g}")
    return dt, uniform


def _from_frame(frame: pd.DataFrame, source: str, csv: bool, fingerprint: str) -> FlightLog:
    cols = [str(c) for c in frame.columns]
    frame = frame.copy()
    frame.columns = cols
    _check_names(cols, source)
    if not len(frame):
        raise DataError(f"log {source} has no rows")
    if TIME_COLUMN not in cols:
        raise DataError(f"log {source} has no time_s column")
    number_cols = [c for c in NUMBER_COLUMNS if c in cols]
    vals = {c: _numbers(frame, c, source, csv) for c in number_cols}
    return _checked(cols, vals, frame, source, csv, fingerprint)


def _checked(cols: List[str], vals: Dict[str, np.ndarray], frame, source: str, csv: bool,
             fingerprint: str, plain: bool = False) -> FlightLog:
    """The log from its columns' names and number columns (and the frame or the plain
    CSV's label cells, for the labels; None: no label columns): the checks after the
    numbers are read."""
    if plain:
        _check_names(cols, source)
        if TIME_COLUMN not in cols:
            raise DataError(f"log {source} has no time_s column")
    vals = dict(vals)
    t = vals.pop(TIME_COLUMN)
    dt, uniform = _grid(t, source, csv)
    if "throttle" in vals:
        th = vals["throttle"]
        bad = (th < -1e-9) | (th > 1 + 1e-9)
        if bad.any():
            i = int(np.argmax(bad))
            raise DataError(f"{_where(source, csv, i)}: throttle {th[i]:g} is outside 0..1")
    label = _labels(frame, source, csv) if frame is not None else None
    notes = []
    t0 = float(t[0])
    if uniform:
        n = t.size
        grid = np.arange(n) * dt
    else:
        n = int(np.floor((t[-1] - t0) / dt + 1e-9)) + 1
        grid = np.arange(n) * dt
        d = np.diff(t)
        notes.append(f"log {source}: sampling not uniform (intervals {d.min():.4g}.."
                     f"{d.max():.4g} s); resampled to {dt:g} s by linear interpolation")
        vals = {c: np.interp(grid, t - t0, v) for c, v in vals.items()}
    if label is not None and label.faulty:
        onset = label.onset_s - t0
        if not (0 <= onset <= grid[-1] + dt):
            raise DataError(f"log {source}: fault_onset_s {label.onset_s:g} is outside the "
                            f"log's time ({t0:g}..{t[-1]:g} s)")
        label = LogLabel(onset, label.kind, label.target, label.size, label.value)
    extras = tuple(c for c in cols if c not in FORMAT_COLUMNS)
    return FlightLog(source, grid, t0, dt, vals, label, tuple(notes), fingerprint, extras)


def frame_fingerprint(frame: pd.DataFrame) -> str:
    """SHA-256 of a frame's CSV text (the fingerprint of a log given as a DataFrame)."""
    buf = io.StringIO()
    frame.to_csv(buf, index=False)
    return hashlib.sha256(buf.getvalue().encode()).hexdigest()


#: the characters of a plain decimal number (what :func:`_plain_csv` reads itself)
_NUMBER_CHARS = frozenset("0123456789+-.eE ")


def _plain_csv(data: bytes, name: str, fp: str) -> Optional[FlightLog]:
    """A plain CSV log read without pandas (whose import costs a detection a large part
    of a second), or None for pandas to read and refuse it as :func:`read_log` does.

    Plain: UTF-8 without quotes, a header of distinct non-empty names, every line with
    the header's number of fields, every number column of the format made of finite
    numbers only (NumPy's reader), each label column constant. Whatever is not plain -
    a blank or text cell, NaN, a ragged line, a label that changes - goes the pandas
    way, so every refusal keeps its one wording. The numbers and labels are the ones
    pandas reads (tested).
    """
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return None
    if text.startswith("\ufeff") or '"' in text or "\r" in text:
        return None
    lines = text.split("\n")
    while lines and lines[-1] == "":
        lines.pop()
    if len(lines) < 3 or any(not ln.strip() for ln in lines):
        return None
    header = [h.lstrip(" ") for h in lines[0].split(",")]
    w = len(header)
    if (len(set(header)) != w or any(not c.strip() for c in header)
            or any(ln.count(",") != w - 1 for ln in lines)):
        return None
    n = len(lines) - 1
    wanted = [j for j, c in enumerate(header) if c in NUMBER_COLUMNS]
    try:
        num = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, usecols=wanted,
                         dtype=float, ndmin=2, comments=None)
    except ValueError:
        return None
    if num.shape != (n, len(wanted)) or not np.isfinite(num).all():
        return None
    vals = {header[j]: num[:, i].copy() for i, j in enumerate(wanted)}
    labels = _plain_labels(header, lines[1:], n)
    if labels is False:
        return None
    return _checked(header, vals, labels, name, True, fp, plain=True)


class _LabelCells(dict):
    """A plain log's label columns as :func:`_labels` reads a frame's: column -> values."""

    @property
    def columns(self):
        return list(self)


def _plain_labels(header, body, n):
    """The label columns of a plain CSV as pandas types them (blank: NaN; a number: a
    float; else the text), each constant over the log; None without label columns,
    False where only pandas should read them (a label that changes, a number where a
    name belongs)."""
    present = [j for j, c in enumerate(header) if c in LABEL_COLUMNS + LABEL_FIGURES]
    if not present:
        return None
    out = _LabelCells()
    last = max(present)
    rows = [ln.split(",", last + 1) for ln in body]
    for j in present:
        c = header[j]
        first = rows[0][j]
        if any(r[j] != first for r in rows):
            return False
        text = first.strip()
        if not text:
            value = float("nan")
        elif set(text) <= _NUMBER_CHARS:
            if c in ("fault_kind", "fault_target"):
                return False
            try:
                value = float(text)
            except ValueError:
                return False
        else:
            value = text
        out[c] = [value] * n
    return out


def _is_frame(obj) -> bool:
    """Whether ``obj`` is a DataFrame (without importing pandas: no DataFrame exists
    before pandas is imported)."""
    return "pandas" in sys.modules and isinstance(obj, pd.DataFrame)


def read_log(log: Union[str, Path, pd.DataFrame], source: Optional[str] = None) -> FlightLog:
    """Read and check one log: a CSV or Parquet file, or a DataFrame in the same layout
    (``time_s`` as a column or as the index)."""
    if _is_frame(log):
        frame = log
        if TIME_COLUMN not in frame.columns and frame.index.name == TIME_COLUMN:
            frame = frame.reset_index()
        return _from_frame(frame, source or "<DataFrame>", False, frame_fingerprint(frame))
    p = Path(log)
    name = str(log)
    if p.is_dir():
        raise DataError(f"log {name} is a folder; give a file (folders are read by read_logs)")
    if not p.is_file():
        raise DataError(f"log {name} does not exist")
    data = p.read_bytes()
    if not data.strip():
        raise DataError(f"log {name} is empty")
    fp = hashlib.sha256(data).hexdigest()
    if p.suffix.lower() in (".parquet", ".pq"):
        try:
            frame = pd.read_parquet(io.BytesIO(data))
        except Exception as exc:   # pyarrow raises many kinds
            raise DataError(f"log {name} is not a readable Parquet file: "
                            f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
        if TIME_COLUMN not in frame.columns and frame.index.name == TIME_COLUMN:
            frame = frame.reset_index()
        return _from_frame(frame, name, False, fp)
    fast = _plain_csv(data, name, fp)
    if fast is not None:
        return fast
    try:
        frame = pd.read_csv(io.BytesIO(data), skipinitialspace=True, low_memory=False,
                            index_col=False)
    except pd.errors.EmptyDataError:
        raise DataError(f"log {name} is empty") from None
    except pd.errors.ParserError as exc:
        raise DataError(f"log {name} is not a readable CSV: {str(exc).splitlines()[-1]}") from None
    except UnicodeDecodeError:
        raise DataError(f"log {name} is not a text CSV file") from None
    return _from_frame(frame, name, True, fp)


def log_paths(paths: Sequence[Union[str, Path]]) -> List[Path]:
    """The log files named by ``paths`` (files, or folders whose ``*.csv`` / ``*.parquet``
    files are taken in name order)."""
    out: List[Path] = []
    if not paths:
        raise DataError("no log given")
    for p in map(Path, paths):
        if p.is_dir():
            files = sorted(f for f in p.iterdir() if f.is_file()
                           and f.suffix.lower() in LOG_SUFFIXES and not f.name.startswith("."))
            if not files:
                raise DataError(f"folder {p} has no logs (.csv or .parquet files)")
            out.extend(files)
        elif p.is_file():
            out.append(p)
        else:
            raise DataError(f"log {p} does not exist")
    return out


def read_logs(paths: Sequence[Union[str, Path, pd.DataFrame]]) -> List[FlightLog]:
    """Read every log of ``paths`` (files, folders or DataFrames)."""
    frames = [p for p in paths if _is_frame(p)]
    files = [p for p in paths if not _is_frame(p)]
    logs = [read_log(f, f"<DataFrame {i}>") for i, f in enumerate(frames)]
    if files:
        logs += [read_log(p) for p in log_paths(files)]
    if not logs:
        raise DataError("no log given")
    return logs


# ---------------------------------------------------------------------------- writing
def write_log(frame: pd.DataFrame, path: Union[str, Path], flag: str = "--save") -> Path:
    """Write a log frame (columns as above, ``time_s`` first) as CSV, or Parquet when the
    name ends in ``.parquet``/``.pq``, through the project's safe writer."""
    from toolbox.output import write_csv, write_file

    frame = frame.reset_index() if frame.index.name == TIME_COLUMN else frame
    if str(path).lower().endswith((".parquet", ".pq")):
        buf = io.BytesIO()
        frame.to_parquet(buf, index=False)
        data = buf.getvalue()
        return write_file(str(path), lambda fh: fh.write(data), flag=flag, binary=True)
    return write_csv(frame, str(path), flag, index=False)
