"""Detectors on the flight test range: the designer's residual generators run on what the
range's flight control system saw (its sensors and its own commands) while the true
aircraft - mismatched, in turbulence, manoeuvring, failing as the scenario says - flew.

The designer's model is the nominal F-16 trimmed at the scenario's flight condition
(:func:`toolbox.fdi.thesis.pipeline.plant_for`). Residuals:

* ``kalman``: the steady-state Kalman filter on the linearisation, fed the FCS's commands
  (deviations from trim, averaged over each 0.1 s sample) as known inputs;
* ``ekf``: the extended Kalman filter on the nonlinear model (:mod:`toolbox.fdi.residuals.ekf`),
  fed the absolute commands, so manoeuvres away from trim are not faults.

The decision rule is the configuration's (:func:`toolbox.fdi.thesis.pipeline.detect_residuals`).
A run's fault onset is the earliest failure onset of the scenario; alarms before it are
false alarms.
"""
from __future__ import annotations

from dataclasses import replace
from functools import lru_cache
from typing import Optional

import numpy as np
import pandas as pd

from toolbox.errors import InputError

__all__ = ["RANGE_RESIDUALS", "fdi_config_for", "ekf_for", "range_residuals", "detect_on_range",
           "range_summary"]

RANGE_RESIDUALS = ("kalman", "ekf")
_OUTPUTS = ("phi", "theta", "psi", "p", "q", "r")


def fdi_config_for(rcfg, fdi_cfg):
    """The FDI configuration at the scenario's flight condition and length."""
    n = rcfg.duration_s / fdi_cfg.sample_s
    if abs(n - round(n)) > 1e-6:
        raise InputError(f"the scenario's duration_s {rcfg.duration_s:g} s must be a whole number "
                         f"of {fdi_cfg.sample_s:g} s residual samples")
    if rcfg.design_aero != "lofi":
        raise InputError("fdi on the range uses the lo-fi designer's model; set the scenario's "
                         "aircraft.design_aero to lofi")
    return replace(fdi_cfg, vt_fps=float(rcfg.vt_fps), alt_ft=float(rcfg.alt_ft),
                   duration_s=float(rcfg.duration_s))


def _onset_s(rcfg) -> float:
    onsets = [f.onset_s for f in rcfg.actuator_failures] + [f.onset_s for f in rcfg.sensor_failures]
    return float(min(onsets)) if onsets else float("nan")


@lru_cache(maxsize=4)
def ekf_for(cfg):
    """The designer's EKF of a configuration (its CasADi Functions built once per process)."""
    from toolbox.fdi.residuals.ekf import ExtendedKalman
    from toolbox.fdi.thesis.pipeline import plant_for

    return ExtendedKalman(plant_for(cfg).op, _OUTPUTS, noise=cfg.noise)


def range_residuals(rcfg, cfg, measurements: np.ndarray, truth: dict, residual: str = "ekf"):
    """Whitened residuals ``(runs, n_samples, 6)`` of range runs for the designer's filter."""
    from toolbox.flight.range import select_measurements
    from toolbox.fdi.thesis.pipeline import plant_for

    if residual not in RANGE_RESIDUALS:
        raise InputError(f"unknown residual {residual!r} on the range; choose "
                         f"{' or '.join(RANGE_RESIDUALS)}")
    every = int(round(cfg.sample_s / rcfg.dt_s))
    if every < 1 or abs(every * rcfg.dt_s - cfg.sample_s) > 1e-9:
        raise InputError(f"the scenario's dt_s {rcfg.dt_s:g} s must divide the {cfg.sample_s:g} s "
                         "residual sample")
    Y = select_measurements(measurements, _OUTPUTS, every=every)          # deg, deg/s
    cmd = np.asarray(truth["commands"], float)
    runs, n_steps = cmd.shape[:2]
    n = n_steps // every
    U = cmd[:, :n * every].reshape(runs, n, every, 4).mean(axis=2)
    Y = Y[:, :n]
    plant = plant_for(cfg)
    op = plant.op
    if residual == "ekf":
        ekf = ekf_for(cfg)
        z0 = np.asarray(op.z, float).copy()
        z0[5] = np.radians(rcfg.heading_deg)
        return np.stack([ekf.run(Y[i], U[i], z0=z0).normalized for i in range(runs)])
    y_ref = np.degrees(np.array([0.0, op.x[4], np.radians(rcfg.heading_deg), 0.0, 0.0, 0.0]))
    inn = plant.kalman.run(Y - y_ref, u=U - op.u)
    L = np.linalg.cholesky(np.asarray(plant.kalman.S))
    return np.linalg.solve(L, inn.innovations[..., None])[..., 0]


def detect_on_range(rcfg, fdi_cfg, seed: int = 0, runs: int = 1, *, residual: str = "ekf",
                    workers: Optional[int] = 1, progress: Optional[bool] = None) -> pd.DataFrame:
    """Fly ``runs`` seeds of a scenario and run the designer's detector on each.

    Returns one row per run: ``run``, ``seed``, ``onset_s``, ``detected``,
    ``detection_time_s``, ``delay_s``, ``early_alarm``, ``false_alarm_episodes`` (before
    the onset, or over the whole run without a failure), ``fault_free_s`` and
    ``threshold``, ``decision``, ``residual``.
    """
    from toolbox.flight.range import simulate_scenario_batch
    from toolbox.fdi.thesis.pipeline import detect_residuals

    cfg = fdi_config_for(rcfg, fdi_cfg)
    meas, truth = simulate_scenario_batch(rcfg, seed, runs, workers=workers, progress=progress)
    Z = range_residuals(rcfg, cfg, meas, truth, residual)
    det = detect_residuals(cfg, Z, np.eye(Z.shape[-1]))
    onset = _onset_s(rcfg)
    t = cfg.sample_s * (np.arange(Z.shape[1]) + 1)
    stat = np.atleast_2d(det.statistic)
    rows = []
    for i in range(runs):
        above = np.nan_to_num(stat[i], nan=-np.inf) > det.threshold
        starts = above & ~np.r_[False, above[:-1]]
        before = starts & (t < onset - 1e-9) if np.isfinite(onset) else starts
        after = np.flatnonzero(above & (t >= onset - 1e-9)) if np.isfinite(onset) else np.array([], int)
        t_det = float(t[after[0]]) if after.size else float("nan")
        ff_s = float(min(onset, rcfg.duration_s)) if np.isfinite(onset) else float(rcfg.duration_s)
        rows.append({"run": i, "seed": int(seed), "onset_s": onset,
                     "detected": bool(after.size) if np.isfinite(onset) else bool(starts.any()),
                     "detection_time_s": t_det, "delay_s": t_det - onset if after.size else float("nan"),
                     "early_alarm": bool(before.any()) if np.isfinite(onset) else False,
                     "false_alarm_episodes": int(before.sum()), "fault_free_s": ff_s,
                     "threshold": float(det.threshold), "decision": cfg.decision,
                     "residual": residual})
    return pd.DataFrame(rows)


def range_summary(df: pd.DataFrame) -> dict:
    """Detection rate, delays and false alarms per fault-free flight hour of range runs."""
    from toolbox.fdi.thesis.summaries import clopper_pearson, poisson_interval

    faulty = df[np.isfinite(df["onset_s"])]
    hours = float(df["fault_free_s"].sum()) / 3600.0
    fa = int(df["false_alarm_episodes"].sum())
    lo, hi = poisson_interval(fa, hours) if hours > 0 else (float("nan"), float("nan"))
    out = {"runs": int(len(df)), "fault_free_hours": hours, "false_alarms": fa,
           "false_alarms_per_hour": fa / hours if hours > 0 else None,
           "false_alarms_per_hour_upper95": hi}
    if len(faulty):
        k = int(faulty["detected"].sum())
        dl, dh = clopper_pearson(k, len(faulty))
        d = faulty["delay_s"].dropna()
        out.update({"detection_rate": k / len(faulty), "detection_rate_lower95": dl,
                    "median_delay_s": float(d.median()) if len(d) else None,
                    "p95_delay_s": float(d.quantile(0.95)) if len(d) else None})
    return out
