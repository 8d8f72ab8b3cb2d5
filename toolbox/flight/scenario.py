"""TOML scenarios for the range: read, validate strictly, turn into a RangeConfig.

The format is documented in ``scenarios/README.md``. Validation is strict: an unknown
key, a value of the wrong type, an impossible value or a failure on a surface the
aircraft does not have ends with :class:`~toolbox.errors.InputError` naming the key
(``fault.actuator[0].surfaces``...). Scenarios may be given by path or, for the shipped
ones, by name (``elevator_jam``): see :func:`find_scenario`.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Dict, List, Mapping, Tuple

from toolbox.errors import InputError
from toolbox.flight.control import MEAS_NAMES, MODE_NAMES
from toolbox.flight.failures import ActuatorFailure, SensorFailure
from toolbox.flight.manoeuvres import Manoeuvre
from toolbox.flight.actuators import ActuatorRange
from toolbox.flight.range import DEFAULT_UNCERTAINTY, RangeConfig, Uncertainty
from toolbox.flight.sensors import SensorSpec, SensorSuite
from toolbox.flight.turbulence import Turbulence, Wind

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

NUM = (int, float)
TOP = {"name": str, "duration_s": NUM, "dt_s": NUM, "seed": int, "aircraft": dict,
       "flight": dict, "fcs": dict, "manoeuvre": list, "turbulence": dict, "wind": dict,
       "sensors": dict, "fault": dict, "actuators": dict}
AIRCRAFT = {"aero": str, "design_aero": str, "lef": str, "uncertainty": dict}
UNCERTAINTY = dict({"enabled": bool}, **{k: NUM for k in DEFAULT_UNCERTAINTY})
FLIGHT = {"vt_fps": NUM, "alt_ft": NUM, "heading_deg": NUM}
FCS = {k: bool for k in MODE_NAMES}
MANOEUVRE = {"kind": str, "start_s": NUM, "command": str, "amplitude": NUM, "width_s": NUM,
             "duration_s": NUM, "rate": NUM}
TURBULENCE = {"severity": str, "sigma_fps": NUM, "scale_ft": NUM}
WIND = {"speed_kt": NUM, "from_deg": NUM, "shear_kt_per_kft": NUM, "ref_alt_ft": NUM}
SENSOR = {"noise_sd": NUM, "bias_sd": NUM, "rate_hz": NUM, "delay_s": NUM,
          "scale_tolerance": NUM, "noise_tolerance": NUM, "delay_tolerance_s": NUM}
ACTUATORS = {"enabled": bool, "bandwidth_tolerance": NUM, "rate_limit_tolerance": NUM,
             "load_position_loss": NUM, "load_rate_loss": NUM, "qbar_ref_psf": NUM}
FAULT = {"actuator": list, "sensor": list}
ACT_FAULT = {"kind": str, "surfaces": list, "onset_s": NUM, "duration_s": NUM,
             "period_s": NUM, "direction": NUM, "rate_dps": NUM, "effectiveness": NUM,
             "amplitude_deg": NUM, "frequency_hz": NUM, "mode": str,
             "offset_deg": NUM}
SENSOR_FAULT = {"kind": str, "signal": str, "onset_s": NUM, "duration_s": NUM,
                "period_s": NUM, "size": NUM}


def _type_name(t) -> str:
    if t is NUM:
        return "a number"
    return {str: "a string", bool: "true or false", int: "a whole number", dict: "a table",
            list: "a list"}[t]


def _table(d: Any, schema: Mapping[str, Any], where: str) -> Dict[str, Any]:
    if not isinstance(d, dict):
        raise InputError(f"scenario key {where}: must be a table")
    for k, v in d.items():
        key = f"{where}.{k}" if where else k
        if k not in schema:
            raise InputError(f"scenario key {key}: unknown key (allowed: "
                             f"{', '.join(sorted(schema))})")
        t = schema[k]
        ok = (isinstance(v, t) and not (t in (NUM, int) and isinstance(v, bool)))
        if not ok:
            raise InputError(f"scenario key {key}: must be {_type_name(t)}, got {v!r}")
    return d


def _build(where: str, fn, **kw):
    try:
        return fn(**kw)
    except InputError as exc:
        raise InputError(f"scenario key {where}: {exc}") from None
    except TypeError as exc:
        raise InputError(f"scenario key {where}: {exc}") from None


def _one_failure_per_surface(failures: List[ActuatorFailure]) -> None:
    """Two failures on one surface are refused: the closed loop applies one failure state
    per surface, so the later one would silently override the earlier."""
    first: Dict[str, int] = {}
    for i, f in enumerate(failures):
        for s in f.surfaces:
            if s in first:
                raise InputError(f"scenario key fault.actuator[{i}].surfaces: {s} already fails "
                                 f"in fault.actuator[{first[s]}]; one failure per surface")
            first[s] = i


def _onsets_before_the_end(cfg: RangeConfig) -> None:
    """Every failure and manoeuvre starts before the end of the run (one that starts
    later would never happen, silently)."""
    end = cfg.duration_s
    items = [(f"fault.actuator[{i}].onset_s", f.onset_s) for i, f in enumerate(cfg.actuator_failures)]
    items += [(f"fault.sensor[{i}].onset_s", f.onset_s) for i, f in enumerate(cfg.sensor_failures)]
    items += [(f"manoeuvre[{i}].start_s", m.start_s) for i, m in enumerate(cfg.manoeuvres)]
    for key, t in items:
        if not t < end:
            raise InputError(f"scenario key {key}: {t:g} s is not before the end of the "
                             f"{end:g} s run (duration_s)")


def parse_scenario(data: Mapping[str, Any], source: str = "scenario") -> Tuple[RangeConfig, int]:
    """A validated :class:`RangeConfig` and the scenario's seed from a parsed TOML table."""
    d = _table(dict(data), TOP, "")
    ac = _table(d.get("aircraft", {}), AIRCRAFT, "aircraft")
    un = _table(ac.get("uncertainty", {}), UNCERTAINTY, "aircraft.uncertainty")
    hw = dict(DEFAULT_UNCERTAINTY)
    hw.update({k: float(v) for k, v in un.items() if k != "enabled"})
    for k, v in hw.items():
        _build(f"aircraft.uncertainty.{k}", Uncertainty, half_widths=((k, v),))
    unc = Uncertainty(tuple(hw.items()), bool(un.get("enabled", True)))
    fl = _table(d.get("flight", {}), FLIGHT, "flight")
    fcs = _table(d.get("fcs", {}), FCS, "fcs")
    modes = tuple(1.0 if fcs.get(k, True) else 0.0 for k in MODE_NAMES)
    mans: List[Manoeuvre] = []
    for i, m in enumerate(d.get("manoeuvre", [])):
        w = f"manoeuvre[{i}]"
        _table(m, MANOEUVRE, w)
        if "kind" not in m:
            raise InputError(f"scenario key {w}.kind: missing")
        mans.append(_build(w, Manoeuvre, **m))
    tu = _table(d.get("turbulence", {}), TURBULENCE, "turbulence")
    turb = _build("turbulence", Turbulence, **tu)
    wi = _table(d.get("wind", {}), WIND, "wind")
    wind = _build("wind", Wind, **{k: float(v) for k, v in wi.items()})
    se = d.get("sensors", {})
    _table(se, dict({"perfect": bool, "draws": bool}, **{n: dict for n in MEAS_NAMES}), "sensors")
    base = SensorSuite.perfect() if se.get("perfect", False) else SensorSuite()
    if not se.get("draws", True):
        base = base.without_draws()
    over = {}
    for n, spec in se.items():
        if n in ("perfect", "draws"):
            continue
        _table(spec, SENSOR, f"sensors.{n}")
        cur = base.spec(n)
        kw = {k: float(spec.get(k, getattr(cur, k))) for k in SENSOR}
        _build(f"sensors.{n}", SensorSpec, **kw)
        over[n] = spec
    sensors = SensorSuite.with_overrides(over, base) if over else base
    acts = _build("actuators", ActuatorRange,
                  **{k: (float(v) if k != "enabled" else v) for k, v in
                     _table(d.get("actuators", {}), ACTUATORS, "actuators").items()})
    fa = _table(d.get("fault", {}), FAULT, "fault")
    afs, sfs = [], []
    for i, f in enumerate(fa.get("actuator", [])):
        w = f"fault.actuator[{i}]"
        _table(f, ACT_FAULT, w)
        for req in ("kind", "surfaces"):
            if req not in f:
                raise InputError(f"scenario key {w}.{req}: missing")
        kw = dict(f)
        kw["surfaces"] = tuple(kw["surfaces"])
        if not all(isinstance(s, str) for s in kw["surfaces"]):
            raise InputError(f"scenario key {w}.surfaces: must be a list of surface names")
        twice = sorted({s for s in kw["surfaces"] if kw["surfaces"].count(s) > 1})
        if twice:
            raise InputError(f"scenario key {w}.surfaces: {', '.join(twice)} listed twice")
        afs.append(_build(w, ActuatorFailure, **kw))
    _one_failure_per_surface(afs)
    for i, f in enumerate(fa.get("sensor", [])):
        w = f"fault.sensor[{i}]"
        _table(f, SENSOR_FAULT, w)
        for req in ("kind", "signal"):
            if req not in f:
                raise InputError(f"scenario key {w}.{req}: missing")
        sfs.append(_build(w, SensorFailure, **f))
    kw = dict(name=str(d.get("name", source)), aero=ac.get("aero", "lofi"),
              design_aero=ac.get("design_aero", "lofi"), lef=ac.get("lef", "dynamic"),
              modes=modes,
              manoeuvres=tuple(mans), turbulence=turb, wind=wind, sensors=sensors,
              actuator_failures=tuple(afs), sensor_failures=tuple(sfs), uncertainty=unc,
              actuators=acts,
              **{k: float(v) for k, v in fl.items()})
    for k in ("duration_s", "dt_s"):
        if k in d:
            kw[k] = float(d[k])
    cfg = _build("(top level)", RangeConfig, **kw)
    _onsets_before_the_end(cfg)
    try:
        from toolbox.flight.closed_loop import ClosedLoopSimulator

        cfg.sensors.period_steps(cfg.dt_s)
        ClosedLoopSimulator.delay_weights(cfg.sensors.delay_steps(cfg.dt_s))
    except InputError as exc:
        raise InputError(f"scenario key sensors: {exc}") from None
    seed = int(d.get("seed", 0))
    if seed < 0:
        raise InputError(f"scenario key seed: must be a non-negative integer, got {seed}")
    return cfg, seed


def scenario_dirs() -> List[Path]:
    """Where shipped scenarios live: the checkout's ``scenarios/``, then the installed
    ``share/faultcast/scenarios``."""
    here = Path(__file__).resolve().parents[2] / "scenarios"
    return [here, Path(sys.prefix) / "share" / "faultcast" / "scenarios"]


def find_scenario(name: str) -> Path:
    """A scenario file by path, or a shipped scenario by name (with or without .toml)."""
    p = Path(name)
    if p.is_file():
        return p
    if p.exists():
        raise InputError(f"scenario {name}: not a file")
    stem = p.name if p.suffix == ".toml" else p.name + ".toml"
    if p.parent == Path("."):
        for d in scenario_dirs():
            if (d / stem).is_file():
                return d / stem
    raise InputError(f"scenario {name}: no such file (and no shipped scenario of that name)")


def load_scenario(name: str) -> Tuple[RangeConfig, int]:
    """Read and validate a scenario file (or a shipped scenario by name)."""
    path = find_scenario(str(name))
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"scenario {path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise InputError(f"scenario {path}: not a text file") from None
    return parse_scenario(data, path.stem)


def shipped_scenarios() -> List[Path]:
    for d in scenario_dirs():
        if d.is_dir():
            return sorted(d.glob("*.toml"))
    return []
