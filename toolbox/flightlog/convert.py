"""From logs to what a design sees, and from range runs to logs.

* :func:`log_measurements` and :func:`log_commands`: a log's signals in the model's units
  and order (:data:`toolbox.flight.control.MEAS_NAMES`; NaN for a signal the log does not
  have) and the four actuator commands (thrust lbf, elevator, aileron, rudder deg).
* ``throttle`` becomes thrust through the designer's engine, the Stevens & Lewis
  tables: steady-state thrust at the throttle's commanded power, at the sample's
  measured altitude and Mach number (:func:`throttle_to_thrust`; its exact inverse
  :func:`thrust_to_throttle` writes the range's thrust commands into a log).
* :func:`range_log_frame`: a range run (:class:`toolbox.flight.range.RangeResult`) as a
  log - the sensors as the FCS saw them, the FCS's commands (``throttle`` for the
  thrust command through the designer's engine, clipped to 0..1, and the thrust
  command itself as ``thrust_cmd_lbf``), the measured surface
  positions, the label of its first failure - plus every other signal of the run as
  extra columns prefixed ``range_``.
"""
from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np

from toolbox.flightlog.format import (INPUT_COLUMNS, POSITION_COLUMNS, SENSOR_COLUMNS,
                                      THRUST_COLUMN, FlightLog)
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")

__all__ = ["throttle_to_thrust", "thrust_to_throttle", "log_measurements", "log_commands",
           "range_log_frame", "failure_label_columns", "DEG_SIGNALS"]

#: measured signals logged in deg or deg/s whose model unit is rad or rad/s
DEG_SIGNALS = ("p", "q", "r", "phi", "theta", "psi", "alpha", "beta")

_ENGINE = {}


def _engine_tables(n: int):
    """(idle, mil, max) thrust Functions mapped over ``n`` samples (built once per n)."""
    f = _ENGINE.get(n)
    if f is None:
        import casadi as ca

        from models.f16 import engine as E

        x = ca.SX.sym("x", 2)
        g = ca.Function("thrust_tables", [x], [ca.vertcat(E._IDLE(x), E._MIL(x), E._MAX(x))])
        f = g.map(n)
        if len(_ENGINE) > 8:
            _ENGINE.clear()
        _ENGINE[n] = f
    return f


def _tables(vt_fps, alt_ft):
    from models.f16.atmosphere import AIR_DATA

    vt = np.atleast_1d(np.asarray(vt_fps, float))
    alt = np.atleast_1d(np.asarray(alt_ft, float))
    vt, alt = np.broadcast_arrays(vt, alt)
    mach = np.asarray(AIR_DATA(vt[None, :], alt[None, :])[0], float).ravel()
    out = np.asarray(_engine_tables(vt.size)(np.vstack([alt, mach])), float)
    return out[0], out[1], out[2]


def throttle_to_thrust(throttle, vt_fps, alt_ft) -> np.ndarray:
    """Steady-state thrust (lbf) of the Stevens & Lewis engine at ``throttle`` (0..1),
    airspeed and altitude (arrays broadcast)."""
    th = np.atleast_1d(np.asarray(throttle, float))
    vt, alt = np.broadcast_arrays(np.asarray(vt_fps, float) + 0 * th, np.asarray(alt_ft, float) + 0 * th)
    idle, mil, mx = _tables(vt.ravel(), alt.ravel())
    t = th.ravel()
    power = np.where(t <= 0.77, 64.94 * t, 217.38 * t - 117.38)
    thrust = np.where(power < 50.0, idle + (mil - idle) * power * 0.02,
                      mil + (mx - mil) * (power - 50.0) * 0.02)
    return thrust.reshape(th.shape)


def thrust_to_throttle(thrust_lbf, vt_fps, alt_ft) -> Tuple[np.ndarray, int]:
    """The throttle (0..1) whose steady-state thrust is ``thrust_lbf``, and how many
    samples were clipped to 0 or 1 (thrust below idle or above maximum)."""
    T = np.atleast_1d(np.asarray(thrust_lbf, float))
    vt, alt = np.broadcast_arrays(np.asarray(vt_fps, float) + 0 * T, np.asarray(alt_ft, float) + 0 * T)
    idle, mil, mx = _tables(vt.ravel(), alt.ravel())
    t = T.ravel()
    power = np.where(t <= mil, (t - idle) / np.maximum(mil - idle, 1e-9) * 50.0,
                     50.0 + (t - mil) / np.maximum(mx - mil, 1e-9) * 50.0)
    th = np.where(power <= 50.0, power / 64.94, (power + 117.38) / 217.38)
    clipped = int(((th < 0) | (th > 1)).sum())
    return np.clip(th, 0.0, 1.0).reshape(T.shape), clipped


def log_measurements(log: FlightLog) -> np.ndarray:
    """``(n, 16)`` in :data:`~toolbox.flight.control.MEAS_NAMES` order and model units
    (rad, rad/s, ft/s, ft, g; surface positions deg), NaN where the log has no column."""
    from toolbox.flight.control import MEAS_NAMES

    out = np.full((log.steps, len(MEAS_NAMES)), np.nan)
    cols = dict(SENSOR_COLUMNS, **POSITION_COLUMNS)
    for col, sig in cols.items():
        if col in log.signals:
            v = log.signals[col]
            out[:, MEAS_NAMES.index(sig)] = np.radians(v) if sig in DEG_SIGNALS else v
    return out


def log_commands(log: FlightLog, vt_fps: float, alt_ft: float) -> np.ndarray:
    """``(n, 4)``: thrust (lbf; ``thrust_cmd_lbf`` if the log has it, else from
    ``throttle`` at the measured airspeed and altitude,
    or ``vt_fps`` / ``alt_ft`` where the log has no such sensor), elevator, aileron,
    rudder commands (deg); NaN for an input the log lacks."""
    out = np.full((log.steps, 4), np.nan)
    if THRUST_COLUMN in log.signals:
        out[:, 0] = log.signals[THRUST_COLUMN]
    elif "throttle" in log.signals:
        vt = log.signals.get("vt_fps", np.full(log.steps, float(vt_fps)))
        alt = log.signals.get("alt_ft", np.full(log.steps, float(alt_ft)))
        out[:, 0] = throttle_to_thrust(log.signals["throttle"], vt, alt)
    for j, c in enumerate(INPUT_COLUMNS[1:]):
        if c in log.signals:
            out[:, 1 + j] = log.signals[c]
    return out


def failure_label_columns(actuator_failures: Sequence, sensor_failures: Sequence,
                          final_positions: Optional[dict] = None, positions_at_onset=None,
                          limits: Optional[dict] = None):
    """The label values of a run's earliest failure: ``(onset_s, kind, target, size,
    value)``, all None for a fault-free run. ``size`` in the scoreboard's units (a jam's
    offset, a float's distance from 0, a runaway's travel from its position at onset to
    the limit (``limits``: surface -> (min, max) deg), LOE ``1 - e``, oscillation
    amplitude); ``value`` the true final position (jam, float) or the remaining
    effectiveness (LOE)."""
    fails = [(f.onset_s, 0, f) for f in actuator_failures] + [
        (f.onset_s, 1, f) for f in sensor_failures]
    if not fails:
        return None, None, None, None, None
    onset, sensor, f = min(fails, key=lambda x: (x[0], x[1]))
    if sensor:
        return float(onset), f.kind, f"sensor:{f.signal}", float(f.size), None
    surf = f.surfaces[0]
    size = value = None
    fin = (final_positions or {}).get(surf)
    at_onset = (positions_at_onset or {}).get(surf)
    if f.kind == "jam":
        size = abs(f.offset_deg) if f.offset_deg is not None else 0.0
        value = fin
    elif f.kind == "float":
        size = abs(at_onset) if at_onset is not None else None
        value = fin
    elif f.kind == "runaway" and limits and surf in limits and at_onset is not None:
        lo, hi = limits[surf]
        size = abs((hi if f.direction > 0 else lo) - at_onset)
    elif f.kind == "loe":
        size, value = 1.0 - f.effectiveness, f.effectiveness
    elif f.kind == "oscillatory":
        size = f.amplitude_deg
    return float(onset), f.kind, surf, size, value


def range_log_frame(result) -> pd.DataFrame:
    """A range run (:class:`toolbox.flight.range.RangeResult`) as a log frame: the log
    columns first, then every column of ``result.to_pandas()`` prefixed ``range_``."""
    from toolbox.flight.failures import SURFACES

    full = result.to_pandas()
    cfg = result.config
    out = {"time_s": full.index.to_numpy(float)}
    for col in SENSOR_COLUMNS:
        out[col] = full[f"meas_{col}"].to_numpy(float)
    th, _ = thrust_to_throttle(full["cmd_thrust_lbf"].to_numpy(float),
                               full["meas_vt_fps"].to_numpy(float),
                               full["meas_alt_ft"].to_numpy(float))
    out["throttle"] = th
    out[THRUST_COLUMN] = full["cmd_thrust_lbf"].to_numpy(float)
    for s in SURFACES:
        out[f"{s}_cmd_deg"] = full[f"cmd_{s}_deg"].to_numpy(float)
    for s in SURFACES:
        out[f"{s}_deg"] = full[f"meas_{s}_deg"].to_numpy(float)
    dt = cfg.dt_s
    fin = {s: float(full[f"{s}_pos_deg"].iloc[-1]) for s in SURFACES}
    at_onset = {}
    for f in cfg.actuator_failures:
        k = max(int(round(f.onset_s / dt)) - 1, 0)
        for s in f.surfaces:
            at_onset[s] = float(full[f"{s}_pos_deg"].iloc[min(k, len(full) - 1)])
    ch = result.model.channels
    lim = {s: (float(c.min_pos), float(c.max_pos)) for s, c in zip(SURFACES, ch[1:4])}
    onset, kind, target, size, value = failure_label_columns(
        cfg.actuator_failures, cfg.sensor_failures, fin, at_onset, lim)
    n = len(full)
    out["fault_onset_s"] = np.full(n, np.nan if onset is None else onset)
    out["fault_kind"] = [kind or ""] * n
    out["fault_target"] = [target or ""] * n
    out["fault_size"] = np.full(n, np.nan if size is None else size)
    out["fault_value"] = np.full(n, np.nan if value is None else value)
    frame = pd.DataFrame(out)
    extra = full.reset_index(drop=True).add_prefix("range_")
    return pd.concat([frame, extra], axis=1)
