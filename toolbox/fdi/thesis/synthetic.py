"""A synthetic example for the campaign harness: a stable linear 3-actuator system with
input noise, Kalman innovations or open-loop residuals, chi-square detection and residual
characteristics. The tests use it; a real model plugs into
:func:`toolbox.fdi.thesis.campaign.run_campaign` the same way.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import List, Sequence, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.fdi.thesis.campaign import (FAULT_TYPES, RunOutcome, RunSpec, fault_free_specs,
                                  outcome_from_detection)
from toolbox.parallel import run_rng

__all__ = ["SyntheticSystem", "synthetic_residuals", "synthetic_run_batch", "synthetic_run", "SYNTHETIC"]


# --------------------------------------------------------------------------- synthetic example
@dataclass(frozen=True)
class SyntheticSystem:
    """Settings of the synthetic example system of :func:`synthetic_run`.

    A stable continuous linear system with 6 states, 3 actuators (trim positions
    ``u0``, limits ``+-u_max``) and 6 measured outputs (all states); white noise of
    standard deviation ``input_noise_std`` on each actuator command, held over each
    sample; measurement noise ``meas_noise_std``.
    """

    dt_s: float = 0.05
    input_noise_std: float = 0.3
    meas_noise_std: float = 0.05
    u0: Tuple[float, float, float] = (-2.0, 0.5, 1.0)
    u_max: Tuple[float, float, float] = (25.0, 21.5, 30.0)
    lock_fraction: float = 0.9
    loe_gain: float = 0.2
    window_s: float = 0.25
    pf: float = 0.001
    calibration_runs: int = 40

    def matrices(self):
        A = np.array([[-0.8, 1.5, 0, 0, 0, 0],
                      [-1.5, -0.8, 0, 0, 0, 0],
                      [0, 0, -1.2, 0.6, 0, 0],
                      [0, 0, -0.6, -1.2, 0, 0],
                      [0, 0.1, 0, 0, -0.5, 0.4],
                      [0, 0, 0, 0.1, -0.4, -2.0]])
        B = np.array([[1.0, 0.0, 0.0],
                      [0.3, 0.0, 0.0],
                      [0.0, 1.0, 0.0],
                      [0.0, -0.4, 0.0],
                      [0.0, 0.0, 0.6],
                      [0.0, 0.0, 1.0]])
        return A, B, np.eye(6), np.zeros((6, 3))

    def statespace(self):
        import control

        return control.ss(*self.matrices())


SYNTHETIC = SyntheticSystem()


@functools.lru_cache(maxsize=8)
def _synthetic_parts(system: SyntheticSystem):
    from toolbox.fdi.residuals.kalman import design_kalman

    kf = design_kalman(system.statespace(), system.dt_s,
                       input_noise_cov=system.input_noise_std ** 2,
                       meas_noise_cov=system.meas_noise_std ** 2)
    return kf


def _actuator(system: SyntheticSystem, spec: RunSpec, cmd: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Actual actuator positions (n_steps, 3) from noisy commands, with the spec's fault."""
    from toolbox.fdi.isolation.signatures import fault_vector

    u_max = np.asarray(system.u_max)
    pos = np.clip(cmd, -u_max, u_max)
    if not spec.faulty:
        return pos
    if spec.fault_type not in FAULT_TYPES:
        raise InputError(f"unknown fault type {spec.fault_type!r}; known: {', '.join(FAULT_TYPES)}")
    fv = fault_vector(spec.fault_code).astype(bool)
    on = t >= spec.onset_s - 1e-9 * system.dt_s
    mag = spec.magnitude
    u0 = np.asarray(system.u0)
    if spec.fault_type == "lock":
        frac = system.lock_fraction if not np.isfinite(mag) else mag
        val = np.sign(np.where(u0 == 0, 1.0, u0)) * frac * u_max
        faulted = np.broadcast_to(val, pos.shape)
    elif spec.fault_type == "float":
        faulted = np.zeros_like(pos)
    elif spec.fault_type == "hardover":
        faulted = np.broadcast_to(np.sign(np.where(u0 == 0, 1.0, u0)) * u_max, pos.shape)
    else:  # loe
        k = system.loe_gain if not np.isfinite(mag) else mag
        faulted = k * pos
    sel = on[:, None] & fv[None, :]
    return np.where(sel, faulted, pos)


def synthetic_residuals(spec: RunSpec, system: SyntheticSystem = SYNTHETIC) -> np.ndarray:
    """Residuals ``(n_steps, 6)`` of one synthetic run (``spec.residual``: "kalman" or "open-loop").

    "open-loop" is the source's scheme: plant (noise, fault) minus the noise-free model
    fed the trim inputs (here 0 in deviations); "kalman" are the innovations of the
    steady-state filter.
    """
    if spec.residual not in ("kalman", "open-loop"):
        raise InputError(f"unknown residual generator {spec.residual!r}; use 'kalman' or 'open-loop'")
    kf = _synthetic_parts(system)
    rng = run_rng(spec.seed, spec.index)
    n_steps = int(round(spec.duration_s / system.dt_s))
    t = system.dt_s * np.arange(n_steps)
    u0 = np.asarray(system.u0)
    cmd = u0 + system.input_noise_std * rng.standard_normal((n_steps, 3))
    v = system.meas_noise_std * rng.standard_normal((n_steps, 6))
    du = _actuator(system, spec, cmd, t) - u0
    x = np.zeros(kf.n_states)
    y = np.empty((n_steps, 6))
    for k in range(n_steps):
        y[k] = kf.C @ x + v[k]
        x = kf.Ad @ x + kf.Bd @ du[k]
    if spec.residual == "open-loop":
        return y
    return kf.run(y).innovations


@functools.lru_cache(maxsize=8)
def _synthetic_calibration(system: SyntheticSystem, residual: str):
    """Residual covariance and characteristic thresholds from fault-free calibration runs.

    Uses its own seed (2**31 - 1, indices 0..calibration_runs-1), so campaigns never reuse
    these draws; the same in every worker.
    """
    from toolbox.fdi.decision.detection import estimate_covariance
    from toolbox.fdi.isolation.signatures import thresholds_from_fault_free

    specs = fault_free_specs(2 ** 31 - 1, system.calibration_runs, 30.0, residual)
    R = np.stack([synthetic_residuals(s, system) for s in specs])
    if residual == "kalman":
        V = _synthetic_parts(system).S
    else:
        V = estimate_covariance(R)
    return V, thresholds_from_fault_free(R, margin=0.1)


def synthetic_run_batch(specs: Sequence[RunSpec]) -> List[RunOutcome]:
    """Batch form of :func:`synthetic_run` (for ``run_campaign(..., batch_size=...)``)."""
    return [synthetic_run(s) for s in specs]


def synthetic_run(spec: RunSpec) -> RunOutcome:
    """One run of the synthetic example: residuals, chi-square detection, characteristics.

    The covariance ``V`` is the filter's ``S`` (Kalman) or estimated on calibration runs
    (open loop); thresholds for the characteristics come from the calibration runs;
    the characteristics are taken from the onset on (whole run if fault-free).
    """
    from toolbox.fdi.decision.detection import chi2_detect
    from toolbox.fdi.isolation.signatures import characteristics

    system = SYNTHETIC
    r = synthetic_residuals(spec, system)
    V, thr = _synthetic_calibration(system, spec.residual)
    det = chi2_detect(r, V, dt_s=system.dt_s, window_s=system.window_s, pf=system.pf)
    onset = spec.onset_s if spec.faulty else None
    ra = characteristics(r, thr, dt_s=system.dt_s, from_s=onset if onset is not None else None)
    return outcome_from_detection(det, onset, r_all=ra)
