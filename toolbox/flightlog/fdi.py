"""Detectors on flight logs: calibrate on fault-free logs, detect on any log, score
labelled logs.

* :func:`logs_knowledge`: the designer's knowledge for a set of logs - the nominal
  specification (the designer's lo-fi model, the nominal actuators and sensors) at the
  flight condition the logs give: the designer's model trimmed at the logs' mean
  airspeed and altitude, their initial heading, their sample interval and length. The
  turbulence level is stated by the user (logs do not say it).
* :func:`logs_batch`: logs as the design contract's
  :class:`~toolbox.fdi.benchmark.design.RunBatch` (model units, NaN for a signal a log
  lacks; logs shorter than the batch are cut with ``valid_steps``).
* :func:`calibrate_logs`: for a design that uses an identified model
  (``uses_model_correction``), first identifies the trim and a linear model of the
  logs' aircraft (:func:`toolbox.flightlog.identify.identify_logs`) and adds it to the
  knowledge (``model_correction``), its unexplained disturbance and measurement parts
  matched to the design's own filter on the logs
  (:func:`~toolbox.flightlog.identify.match_noise`); prepares the design from that knowledge and, if it
  calibrates,
  calibrates it on the logs as :class:`~toolbox.fdi.benchmark.knowledge.FaultFreeFlights` (a
  labelled faulted log is refused); :func:`save_calibration` writes the folder
  (``calibration.json``: settings, the trim, the columns, the identification's figures,
  every log's fingerprint;
  ``knowledge.pkl``: the designer's knowledge; ``design.pkl``: the prepared design whole
  - its arrays, its CasADi Functions by CasADi's serialisation, python-control models
  as their matrices (a cached one left to be computed again) - so loading prepares
  nothing; both checked against their SHA-256 on loading); :func:`load_calibration`
  reads it back (re-preparing, from the stored knowledge, only a design that did not
  pickle).
* :func:`detect_log` and :func:`benchmark_logs`: verdicts on a log, the scoreboard on
  labelled logs.

A calibration folder holds a pickled Python object: load only folders you wrote.
"""
from __future__ import annotations

import functools
import hashlib
import json
import pickle
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from toolbox.errors import DataError, InputError
from toolbox.flightlog.convert import log_commands, log_measurements
from toolbox.flightlog.format import (INPUT_COLUMNS, POSITION_COLUMNS, SENSOR_COLUMNS,
                                      FlightLog)
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")

__all__ = ["DEFAULT_LOG_DESIGN", "design_columns", "logs_knowledge", "logs_batch",
           "LogCalibration", "calibrate_logs", "save_calibration", "load_calibration",
           "detect_log", "benchmark_logs", "CALIBRATION_FILE"]

#: the default design on logs: the shipped design that reads no surface position and
#: scores best on the range
DEFAULT_LOG_DESIGN = "augmented_kf"
CALIBRATION_FILE = "calibration.json"
# the layout of a calibration folder and of the objects pickled in it; a folder of
# another format is refused on loading rather than half read
CALIBRATION_FORMAT = 4
DESIGN_FILE = "design.pkl"
KNOWLEDGE_FILE = "knowledge.pkl"
#: the residual sample the designs decide on (a log's length is cut to whole samples)
SAMPLE_S = 0.1

#: the analysis' sensor names -> log columns
_SENSOR_TO_COLUMN = {v: k for k, v in SENSOR_COLUMNS.items()}
_SENSOR_TO_COLUMN.update({f"{v}_pos": k for k, v in POSITION_COLUMNS.items()})


def design_columns(design) -> Tuple[str, ...]:
    """The log columns a design needs: its sensors (in the format's order) and the four
    actuator commands."""
    cols = []
    for s in design.sensors:
        if s not in _SENSOR_TO_COLUMN:
            raise InputError(f"design {design.name!r} reads {s!r}, which no log column holds")
        cols.append(_SENSOR_TO_COLUMN[s])
    order = list(SENSOR_COLUMNS) + list(INPUT_COLUMNS) + list(POSITION_COLUMNS)
    return tuple(c for c in order if c in cols or c in INPUT_COLUMNS)


def _mean(logs: Sequence[FlightLog], col: str, default: float) -> float:
    vals = [float(np.mean(l.signals[col])) for l in logs if col in l.signals]
    return float(np.mean(vals)) if vals else float(default)


def logs_knowledge(logs: Sequence[FlightLog], turbulence: str = "moderate"):
    """The designer's knowledge for ``logs`` (see the module docstring)."""
    from toolbox.fdi.benchmark.knowledge import DesignerKnowledge
    from toolbox.flight.range import RangeConfig
    from toolbox.flight.sensors import SensorSuite
    from toolbox.flight.turbulence import Turbulence

    dts = sorted({round(l.dt_s, 9) for l in logs})
    if len(dts) > 1:
        raise DataError(f"logs of different sample intervals ({', '.join(f'{d:g}' for d in dts)}"
                        " s): calibrate on logs of one rate")
    dt = float(dts[0])
    if dt > 0.02 + 1e-12:
        raise DataError(f"log {logs[0].source}: sample interval {dt:g} s; the designs need "
                        "at least 50 samples per second (dt_s <= 0.02)")
    per = SAMPLE_S / dt
    if abs(per - round(per)) > 1e-6:
        raise DataError(f"log {logs[0].source}: sample interval {dt:g} s does not divide the "
                        f"designs' {SAMPLE_S:g} s residual sample")
    longest = max(l.steps for l in logs) * dt
    duration = np.floor(longest / SAMPLE_S + 1e-9) * SAMPLE_S
    if duration < 1.0:
        raise DataError(f"logs of {longest:.2f} s: the designs need at least 1 s")
    vt = _mean(logs, "vt_fps", 500.0)
    alt = _mean(logs, "alt_ft", 15000.0)
    psi0 = [float(l.signals["psi_deg"][0]) for l in logs if "psi_deg" in l.signals]
    heading = float(np.mean(psi0)) if psi0 else 0.0
    heading = (heading + 360.0) % 360.0 if heading < -360 or heading > 360 else heading
    rate = 1.0 / dt
    suite = SensorSuite()
    over = {n: {"rate_hz": rate} for n, s in suite.specs if s.rate_hz > rate + 1e-9}
    suite = SensorSuite.with_overrides(over) if over else suite
    try:
        rcfg = RangeConfig(vt_fps=vt, alt_ft=alt, heading_deg=heading, duration_s=float(duration),
                           dt_s=dt, turbulence=Turbulence(severity=turbulence), sensors=suite,
                           name="flight logs")
    except InputError as exc:
        raise DataError(f"the logs' flight condition: {exc}") from None
    return DesignerKnowledge.from_range(rcfg)


def logs_batch(logs: Sequence[FlightLog], knowledge, steps: Optional[int] = None):
    """The logs as one :class:`RunBatch` for ``knowledge`` (cut or padded to its length,
    or to ``steps`` when given, at most its length)."""
    from toolbox.fdi.benchmark.design import RunBatch

    n = knowledge.steps if steps is None else min(int(steps), knowledge.steps)
    runs = len(logs)
    M = np.full((runs, n, 16), np.nan)
    C = np.full((runs, n, 4), np.nan)
    valid = np.zeros(runs, int)
    for i, l in enumerate(logs):
        if abs(l.dt_s - knowledge.dt_s) > 1e-9:
            raise DataError(f"log {l.source}: sample interval {l.dt_s:g} s, the calibration's "
                            f"is {knowledge.dt_s:g} s")
        k = min(n, l.steps)
        M[i, :k] = log_measurements(l)[:k]
        C[i, :k] = log_commands(l, knowledge.vt_fps, knowledge.alt_ft)[:k]
        valid[i] = k
    return RunBatch(knowledge, M, C, np.arange(n) * knowledge.dt_s, valid)


def _log_steps(log: FlightLog, knowledge) -> int:
    """The steps of a batch holding ``log``: its own, rounded up to whole residual samples
    (a calibration on longer logs does not make a short log's detection run their length;
    the steps beyond a log are missing data either way)."""
    per = int(round(SAMPLE_S / knowledge.dt_s))
    return min(knowledge.steps, -(-log.steps // per) * per)


@dataclass(eq=False)
class LogCalibration:
    """A design prepared (and calibrated) for logs, with what it was made from."""

    design_name: str
    false_alarms_per_hour: float
    knowledge: object
    design: object
    columns: Tuple[str, ...]
    logs: List[Dict[str, object]] = field(default_factory=list)
    trim: Dict[str, float] = field(default_factory=dict)
    turbulence: str = "moderate"
    calibrated: bool = False
    seconds: float = 0.0
    folder: Optional[str] = None
    #: the identification's figures (:meth:`Identification.summary`), None without one
    identification: Optional[Dict[str, object]] = None
    #: loaded for one log: the filter's steps read from the folder (None: all of them)
    steps_loaded: Optional[int] = None

    def settings(self) -> Dict[str, object]:
        kn = self.knowledge
        return {"design": self.design_name, "false_alarms_per_hour": self.false_alarms_per_hour,
                "uses_surface_positions": bool(self.design.uses_surface_positions),
                "columns": list(self.columns), "turbulence": self.turbulence,
                "calibrated_on_logs": self.calibrated,
                "flight_condition": {"vt_fps": kn.vt_fps, "alt_ft": kn.alt_ft,
                                     "heading_deg": kn.heading_deg, "dt_s": kn.dt_s,
                                     "duration_s": kn.duration_s,
                                     "design_aero": kn.design_aero},
                "trim": self.trim, "identification": self.identification,
                "logs": self.logs, "seconds": self.seconds}


def _trim(knowledge) -> Dict[str, float]:
    """The trim the design works about: the identified one where the knowledge has a
    model correction, else the designer's model's."""
    c = getattr(knowledge, "model_correction", None)
    if c is not None:
        x = dict(zip(c.states, c.x_trim))
        u = dict(zip(c.inputs, c.u_trim))
        return {"alpha_deg": float(np.degrees(x["alpha"])),
                "theta_deg": float(np.degrees(x["theta"])),
                "elevator_deg": float(u["elevator"]), "thrust_lbf": float(u["thrust"])}
    from toolbox.flight.trim import trim

    op = trim(knowledge.vt_fps, knowledge.alt_ft)
    s = op.summary()
    return {k: float(s[k]) for k in ("alpha_deg", "theta_deg", "elevator_deg", "thrust_lbf")}


def _labels(logs: Sequence[FlightLog]) -> List[Optional[str]]:
    return [None if (l.label is None or not l.label.faulty) else l.label.label for l in logs]


def calibrate_logs(logs: Sequence[FlightLog], design: Optional[str] = None,
                   false_alarms_per_hour: float = 0.01,
                   turbulence: str = "moderate", identify: bool = True) -> LogCalibration:
    """Prepare (and calibrate) a design on fault-free logs (see the module docstring);
    ``identify=False`` keeps the designer's model for a design that would use an
    identified one."""
    from toolbox.fdi.benchmark.design import make_design
    from toolbox.fdi.benchmark.runner import resolve_designs
    from toolbox.fdi.benchmark.knowledge import CalibrationError, FaultFreeFlights

    t0 = time.perf_counter()
    name = design or DEFAULT_LOG_DESIGN
    resolve_designs([name])
    logs = list(logs)
    for l in logs:                       # refuse a faulted log before any work
        if l.label is not None and l.label.faulty:
            raise CalibrationError(f"log {l.source} is labelled {l.label.label!r} (from "
                                   f"{l.label.onset_s + l.t0_s:g} s): a calibration takes "
                                   "fault-free logs only")
    d = make_design(name, false_alarms_per_hour)
    cols = design_columns(d)
    for l in logs:
        l.require(cols, f"design {name} reads it")
    kn = logs_knowledge(logs, turbulence)
    ident = None
    if identify and getattr(d, "uses_model_correction", False):
        from dataclasses import replace

        from toolbox.flightlog.identify import identify_logs, match_noise

        found = identify_logs(logs, kn)
        corr = match_noise(found.correction, kn, logs)
        kn = replace(kn, model_correction=corr)
        ident = dict(found.summary(),
                     rate_noise=dict(zip(corr.states, corr.rate_noise)),
                     output_noise=dict(zip(corr.outputs, corr.output_noise)))
    d.prepare(kn)
    calibrated = False
    if getattr(d, "needs_calibration", False):
        flights = FaultFreeFlights.from_labelled([logs_batch(logs, kn)], _labels(logs))
        d.calibrate(flights)
        calibrated = True
    return LogCalibration(name, float(false_alarms_per_hour), kn, d, cols,
                          [l.summary() for l in logs], _trim(kn), turbulence, calibrated,
                          time.perf_counter() - t0, identification=ident)


def _json(obj):
    if isinstance(obj, dict):
        return {str(k): _json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def save_calibration(cal: LogCalibration, folder: str) -> Dict[str, str]:
    """Write the calibration folder (a new or empty folder); the files written."""
    from toolbox.output import write_file, write_text

    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {folder} is a file; a calibration is a folder")
    if out.is_dir() and any(out.iterdir()):
        raise InputError(f"--out {folder} is a folder that is not empty; give a new one")
    if not out.parent.is_dir():
        raise InputError(f"--out {folder}: folder {out.parent} does not exist")
    from toolbox.flightlog.calstore import split_design, write_arrays

    if cal.steps_loaded is not None:
        raise InputError("this calibration was loaded for one log's steps only; load it "
                         "whole to save it")
    knowledge_blob = _dumps(cal.knowledge)
    # the filter's per-step arrays go beside the pickle, in chunks (calstore)
    slim, arrays = split_design(cal.design)
    try:
        design_blob = _dumps(slim)
    except Exception:       # a design that does not pickle is prepared again on loading
        design_blob, arrays = None, []
    if cal.calibrated and design_blob is None:
        raise InputError(f"design {cal.design_name} calibrated but does not pickle; its "
                         "calibration cannot be stored")
    settings = dict(cal.settings(), format=CALIBRATION_FORMAT, knowledge_file=KNOWLEDGE_FILE,
                    knowledge_sha256=hashlib.sha256(knowledge_blob).hexdigest(),
                    design_file=DESIGN_FILE if design_blob is not None else None,
                    design_sha256=(hashlib.sha256(design_blob).hexdigest()
                                   if design_blob is not None else None))
    import os
    import shutil
    import tempfile

    # every file into a temporary folder beside the target, renamed into place at the end:
    # an interrupted or failed save leaves no half calibration
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=str(out.parent)))
    files = {}
    try:
        write_file(str(tmp / KNOWLEDGE_FILE), lambda fh: fh.write(knowledge_blob), binary=True)
        files["knowledge"] = str(out / KNOWLEDGE_FILE)
        if design_blob is not None:
            write_file(str(tmp / DESIGN_FILE), lambda fh: fh.write(design_blob), binary=True)
            files["design"] = str(out / DESIGN_FILE)
        settings["arrays"] = write_arrays(arrays, cal.design, tmp, write_file) if arrays else []
        write_text(json.dumps(_json(settings), indent=2) + "\n", str(tmp / CALIBRATION_FILE))
        files["calibration"] = str(out / CALIBRATION_FILE)
        os.chmod(tmp, 0o777 & ~_umask())
        if out.is_dir():
            out.rmdir()
        os.rename(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    cal.folder = str(out)
    return files


def _statespace(A, B, C, D, dt, states, inputs, outputs, name):
    """A python-control state-space model rebuilt from its matrices and labels."""
    import control

    return control.ss(A, B, C, D, dt, states=list(states), inputs=list(inputs),
                      outputs=list(outputs), name=name)


def _is_statespace(obj) -> bool:
    cls = type(obj)
    return cls.__name__ == "StateSpace" and cls.__module__.startswith("control")


class _DesignPickler(pickle.Pickler):
    """Pickles a prepared design whole, CasADi Functions by CasADi's own serialisation.
    A python-control state-space model (whose update functions are local lambdas) goes
    as its matrices and labels - or, where it is only a ``cached_property``'s cache, not
    at all (it is computed again on first use, and loading then needs no python-control,
    whose import costs seconds)."""

    def reducer_override(self, obj):
        if _is_statespace(obj):
            return (_statespace, (np.asarray(obj.A), np.asarray(obj.B), np.asarray(obj.C),
                                  np.asarray(obj.D), obj.dt, list(obj.state_labels),
                                  list(obj.input_labels), list(obj.output_labels), obj.name))
        d = getattr(obj, "__dict__", None)
        cls = type(obj)
        if (isinstance(d, dict) and not isinstance(obj, type)
                and cls.__reduce_ex__ is object.__reduce_ex__
                and getattr(cls, "__getstate__", object.__getstate__) is object.__getstate__):
            drop = [k for k, v in d.items()
                    if isinstance(getattr(cls, k, None), functools.cached_property)
                    and _is_statespace(v)]
            if drop:
                import copyreg

                return (copyreg.__newobj__, (cls,),
                        {k: v for k, v in d.items() if k not in drop})
        return NotImplemented


def _dumps(obj) -> bytes:
    import io

    buf = io.BytesIO()
    _DesignPickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(obj)
    return buf.getvalue()


def _umask() -> int:
    import os

    m = os.umask(0)
    os.umask(m)
    return m


def load_calibration(folder: str, log: Optional[FlightLog] = None) -> LogCalibration:
    """Read a calibration folder written by :func:`save_calibration`; with ``log``, only
    as much of the design's per-step arrays as detection on that log reads
    (:mod:`toolbox.flightlog.calstore`: the same numbers, fewer bytes read)."""
    from toolbox.fdi.benchmark.design import make_design
    from toolbox.flightlog.calstore import restore_arrays

    p = Path(folder)
    f = p / CALIBRATION_FILE
    if not p.is_dir():
        raise DataError(f"calibration {folder} is not a folder (give the folder "
                        "'faultcast fdi calibrate --out' wrote)")
    if not f.is_file():
        raise DataError(f"calibration {folder} has no {CALIBRATION_FILE}")
    try:
        s = json.loads(f.read_text())
        if s.get("format") != CALIBRATION_FORMAT:
            raise DataError(f"calibration {folder} has format {s.get('format')!r}; this "
                            f"faultcast reads format {CALIBRATION_FORMAT}: run "
                            "'faultcast fdi calibrate' again")
        kf = p / str(s["knowledge_file"])
        blob = kf.read_bytes() if kf.is_file() else b""
        if hashlib.sha256(blob).hexdigest() != s["knowledge_sha256"]:
            raise DataError(f"calibration {folder}: the knowledge does not match its fingerprint")
        kn = pickle.loads(blob)
        name, budget = str(s["design"]), float(s["false_alarms_per_hour"])
        columns = tuple(s["columns"])
    except DataError:
        raise
    except Exception as exc:
        raise DataError(f"calibration {folder}: {CALIBRATION_FILE} is not a calibration "
                        f"({type(exc).__name__}: {exc})") from None
    if s.get("design_file"):
        blob = (p / s["design_file"]).read_bytes() if (p / s["design_file"]).is_file() else b""
        if hashlib.sha256(blob).hexdigest() != s.get("design_sha256"):
            raise DataError(f"calibration {folder}: {s['design_file']} is missing or does not "
                            "match its fingerprint")
        try:
            design = pickle.loads(blob)
        except Exception as exc:   # e.g. written by a version whose modules have moved
            raise DataError(f"calibration {folder}: {s['design_file']} does not load "
                            f"({type(exc).__name__}: {exc}); calibrate again") from None
        steps = None
        if log is not None and abs(log.dt_s - kn.dt_s) <= 1e-9:
            steps = _log_steps(log, kn)
        loaded = restore_arrays(design, s.get("arrays", []), p, steps)
    else:
        design = make_design(name, budget)
        design.prepare(kn)
        loaded = None
    return LogCalibration(name, budget, kn, design, columns, list(s.get("logs", [])),
                          dict(s.get("trim", {})), str(s.get("turbulence", "")),
                          bool(s.get("calibrated_on_logs")), float(s.get("seconds", 0.0)),
                          str(p), s.get("identification"), loaded)


def _check_log(log: FlightLog, cal: LogCalibration) -> None:
    log.require(cal.columns, f"the calibration's design {cal.design_name} reads it")
    if abs(log.dt_s - cal.knowledge.dt_s) > 1e-9:
        raise DataError(f"log {log.source}: sample interval {log.dt_s:g} s, the calibration's "
                        f"is {cal.knowledge.dt_s:g} s")
    if cal.steps_loaded is not None and _log_steps(log, cal.knowledge) > cal.steps_loaded:
        raise InputError(f"log {log.source}: the calibration was loaded for "
                         f"{cal.steps_loaded} steps (another log's); load it for this one")


def detect_log(log: FlightLog, cal: LogCalibration, frame: bool = True
               ) -> Tuple[Dict[str, object], Optional[pd.DataFrame]]:
    """The design's verdict on one log and its per-sample statistics: ``time_s``, the
    alarms started so far, and the design's decision statistic and threshold where the
    design offers them (``sample_statistics``); with ``frame=False`` the verdict alone
    (None for the statistics: neither computed nor pandas imported)."""
    t0 = time.perf_counter()
    _check_log(log, cal)
    batch = logs_batch([log], cal.knowledge, _log_steps(log, cal.knowledge))
    v = cal.design.diagnose(batch)[0]
    stats = None
    if frame and hasattr(cal.design, "sample_statistics"):
        stats = cal.design.sample_statistics(batch)[0]
    starts = [float(s) + log.t0_s for s in v.alarm_starts_s]
    res = {"log": log.source, "design": cal.design_name,
           "uses_surface_positions": bool(cal.design.uses_surface_positions),
           "false_alarms_per_hour_budget": cal.false_alarms_per_hour,
           "duration_s": log.duration_s, "alarms": len(starts), "alarm_starts_s": starts,
           "first_alarm_s": starts[0] if starts else None, "isolated": v.isolated,
           "estimate": v.estimate, "interval": list(v.interval) if v.interval else None,
           "runner_up": v.runner_up, "notes": list(log.notes)}
    if log.label is not None and log.label.faulty:
        from toolbox.fdi.benchmark.scoring import score_verdict

        s = score_verdict(log.label.onset_s, log.label.label, v,
                          np.nan if log.label.value is None else log.label.value, log.label.kind)
        res["label"] = log.label.label
        res["score"] = {k: s[k] for k in ("false_alarms", "detected", "delay_s",
                                          "isolation_correct")}
    if not frame:
        res["seconds"] = time.perf_counter() - t0
        return _json(res), None
    t = log.time_s[:batch.knowledge.steps] + log.t0_s
    frame = pd.DataFrame({"time_s": t})
    frame["alarms_started"] = np.searchsorted(np.asarray(starts), t, side="right")
    if stats is not None:
        st = stats.reindex(stats.index)
        ts = st.index.to_numpy(float) + log.t0_s
        for c in st.columns:
            frame[c] = np.interp(t, ts, st[c].to_numpy(float), left=np.nan, right=np.nan)
    res["seconds"] = time.perf_counter() - t0
    return _json(res), frame


def score_logs(logs: Sequence[FlightLog], design, knowledge, block: int = 64) -> List[dict]:
    """One scored row per labelled log (:func:`~toolbox.fdi.benchmark.scoring.score_verdict`
    plus the label's kind, surface, size and the fault-free time the design saw)."""
    from toolbox.fdi.benchmark.scoring import score_verdict

    rows = []
    for i in range(0, len(logs), block):
        part = logs[i:i + block]
        batch = logs_batch(part, knowledge)
        verdicts = design.diagnose(batch)
        for l, v, k in zip(part, verdicts, batch.valid_steps):
            lab = l.label
            dur = float(k) * l.dt_s
            onset = lab.onset_s if lab.faulty else np.nan
            s = score_verdict(onset, lab.label, v,
                              np.nan if lab.value is None else lab.value, lab.kind)
            rows.append(dict(s, log=l.source, faulty=lab.faulty, kind=lab.kind,
                             surface=lab.target or "", label=lab.label, onset_s=onset,
                             size=np.nan if lab.size is None else lab.size,
                             true_value=np.nan if lab.value is None else lab.value,
                             fault_free_s=min(onset, dur) if lab.faulty else dur,
                             recorded_s=dur))
    return rows


def scoreboard_json(frames: Dict[str, pd.DataFrame], designs: Dict[str, object],
                    knowledge, budget: float) -> Dict[str, object]:
    """The scoreboard's JSON of scored rows per design (``flight_hours``, ``designs:
    {NAME: {... uses_surface_positions}}``, per kind and surface, the targets)."""
    from toolbox.fdi.benchmark.report import SCOREBOARD_KEYS
    from toolbox.fdi.benchmark.runner import isolable_surfaces
    from toolbox.fdi.benchmark.scoring import summarise, summarise_by, targets

    out = {"flight_hours": None, "runs": None, "designs": {}, "per_kind": {},
           "per_surface": {}, "targets": {}, "false_alarms_per_hour_budget": float(budget)}
    for name, df in frames.items():
        d = designs[name]
        iso = isolable_surfaces(knowledge, d.sensors)
        s = summarise(df, iso)
        out["flight_hours"], out["runs"] = s["flight_hours"], int(len(df))
        out["designs"][name] = dict(
            {k: s.get(k) for k in SCOREBOARD_KEYS},
            **{k: v for k, v in s.items() if k not in SCOREBOARD_KEYS and k != "flight_hours"},
            uses_surface_positions=bool(d.uses_surface_positions), isolable_surfaces=list(iso),
            description=str(getattr(d, "description", "")))
        out["per_kind"][name] = summarise_by(df, "kind", iso)
        out["per_surface"][name] = summarise_by(df, "surface", iso)
        out["targets"][name] = targets(df, iso)
    return _json(out)


def benchmark_logs(logs: Sequence[FlightLog], cal: LogCalibration):
    """The scoreboard's JSON on labelled logs and the scored rows."""
    t0 = time.perf_counter()
    if cal.steps_loaded is not None:
        raise InputError("this calibration was loaded for one log's steps only; load it "
                         "whole (load_calibration(folder)) to score logs")
    for l in logs:
        if l.label is None:
            raise DataError(f"log {l.source} has no label columns (fault_onset_s, fault_kind, "
                            "fault_target): the benchmark scores labelled logs")
        _check_log(l, cal)
    df = pd.DataFrame(score_logs(list(logs), cal.design, cal.knowledge))
    out = scoreboard_json({cal.design_name: df}, {cal.design_name: cal.design}, cal.knowledge,
                          cal.false_alarms_per_hour)
    out.update(calibration=cal.folder, elapsed_s=time.perf_counter() - t0)
    return out, df
