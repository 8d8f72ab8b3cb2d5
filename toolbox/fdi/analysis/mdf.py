"""Minimum detectable faults (fault-to-noise gap) of the Kalman-innovation chi-square test.

For a sensor set at one flight condition the steady-state Kalman filter of
:mod:`toolbox.fdi.residuals.kalman` is designed on the linear fault model of
:mod:`toolbox.fdi.analysis.diagnosability` (input noise on the surface commands as in
:class:`toolbox.fdi.residuals.plant.NoiseModel`, calibrated by the same rule when not given;
white measurement noise per sensor). With error ``eps = x - xhat`` a step fault ``f = s``
on channel ``j`` drives::

    eps(k+1) = F eps(k) + (Bf_d - L Df) s,    e(k) = C eps(k) + Df s,    F = Ad - L C

so the innovation settles at ``e_ss = g s``, ``g = C (I - F)^-1 (Bf_d - L Df) + Df``. The
windowed chi-square statistic over ``N`` samples of ``p`` innovations is then noncentral
chi-square with ``N p`` degrees of freedom and noncentrality ``lambda = N s^2 g' S^-1 g``.
The threshold comes from the false-alarm budget (:class:`toolbox.fdi.decision.rules.Decision`,
rule ``chi2``); the minimum detectable fault is the ``s`` whose steady-state test exceeds it
with probability ``pd`` (``ncx2.sf(eta, N p, lambda) = pd`` solved for ``lambda``).
``mdf_best_window`` uses instead the largest windowed noncentrality of the step response
(over ``horizon_s``, or the steady state if larger): the filter may absorb part of a
fault in steady state (a bias on psi, an integrated output with no feedback, is learnt
as a heading offset and is visible only at its onset), and a slow fault may need longer
than the horizon to settle.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import pandas as pd
from scipy import optimize, stats

from models.f16.parameters import RAD2DEG
from toolbox.errors import InputError

__all__ = ["calibrated_surface_std", "kalman_for", "minimum_detectable_faults", "FaultFilter",
           "minimum_detectable_over_envelope"]


def calibrated_surface_std(sys, noise, duration_s: float = 30.0) -> float:
    """Surface-command noise std (deg) by :class:`NoiseModel`'s rule: the fault-free phi
    deviation's ``band_sigma`` standard deviations after ``duration_s`` (FDIPlant's default
    30 s) equal ``band_deg``. Give ``noise.surface_std_deg`` to fix it instead."""
    from toolbox.fdi.residuals.kalman import discretize_zoh

    if noise.surface_std_deg is not None:
        return float(noise.surface_std_deg)
    Ad, Bd = discretize_zoh(np.asarray(sys.A), np.asarray(sys.B), noise.sample_s)
    G = Bd[:, 1:4]
    Q = G @ G.T
    P = np.zeros_like(Ad)
    for _ in range(int(round(duration_s / noise.sample_s))):
        P = Ad @ P @ Ad.T + Q
    i = list(sys.state_labels).index("phi")
    return float(noise.band_deg / (noise.band_sigma * np.sqrt(P[i, i]) * RAD2DEG))


@dataclass(frozen=True, eq=False)
class FaultFilter:
    """A steady-state Kalman filter with the fault model in its own coordinates."""

    kalman: object          # SteadyStateKalman
    Bf_d: np.ndarray        # discrete fault input (reduced coordinates)
    Df: np.ndarray
    T_o: np.ndarray         # x_kept ~ T_o xr
    kept_states: tuple
    faults: tuple
    fault_units: tuple
    sensors: tuple
    input_std: np.ndarray   # noise std on the four commands


def kalman_for(sys, fm, noise=None) -> FaultFilter:
    """Design the steady-state filter for fault model ``fm`` of linearisation ``sys``."""
    import control as ct

    from toolbox.fdi.residuals.kalman import design_kalman, discretize_zoh, observable_subsystem
    from toolbox.fdi.residuals.plant import NoiseModel

    noise = noise if noise is not None else NoiseModel()
    s = calibrated_surface_std(sys, noise)
    std = np.array([noise.thrust_std_lbf, s, s, s])
    keep = [i for i, n in enumerate(fm.states) if n not in ("npos", "epos")]
    meas = ct.ss(fm.A[np.ix_(keep, keep)], fm.Bu[keep], fm.C[:, keep], fm.Du)
    red, To = observable_subsystem(meas)
    noisy = [i for i in range(4) if std[i] > 0]
    kf = design_kalman(red, noise.sample_s, input_noise_cov=np.diag(std[noisy] ** 2),
                       noise_inputs=noisy, meas_noise_cov=np.asarray(fm.sensor_std) ** 2)
    Bf_r = To.T @ fm.Bf[keep]
    _, Bf_d = discretize_zoh(np.asarray(red.A), Bf_r, noise.sample_s)
    return FaultFilter(kf, Bf_d, fm.Df, To, tuple(fm.states[i] for i in keep), fm.faults,
                       fm.fault_units, fm.sensors, std)


def _ncp_for(eta: float, dof: int, pd_: float) -> float:
    f = lambda lam: stats.ncx2.sf(eta, dof, lam) - pd_  # noqa: E731
    hi = max(eta, 1.0)
    while f(hi) < 0:
        hi *= 2.0
    return float(optimize.brentq(f, 1e-12, hi, xtol=1e-10, rtol=1e-12))


def minimum_detectable_faults(sys, fm, *, false_alarms_per_hour: float = 0.1, window: int = 5,
                              tests_per_s: Optional[float] = None, detection_probability: float = 0.99,
                              noise=None, horizon_s: float = 10.0) -> pd.DataFrame:
    """Minimum detectable step fault per channel (see the module docstring).

    Returns
    -------
    DataFrame indexed by fault: ``unit``, ``mdf_steady`` (steady-state test), ``mdf_best_window``
    (best window of the step response), ``ncp_per_unit2`` (``g' S^-1 g``, per sample),
    ``threshold``, ``dof``; ``attrs`` hold the budget, window, test rate and ``pd``.
    """
    from toolbox.fdi.decision.rules import Decision

    if not (0.0 < detection_probability < 1.0):
        raise InputError(f"detection probability must be in (0, 1), got {detection_probability}")
    ff = kalman_for(sys, fm, noise)
    kf = ff.kalman
    p = kf.n_outputs
    dec = Decision("chi2", false_alarms_per_hour, kf.dt_s, window, tests_per_s)
    eta = dec.threshold(p)
    dof = window * p
    if stats.chi2.sf(eta, dof) >= detection_probability:
        raise InputError("the detection probability is below the false-alarm probability")
    lam = _ncp_for(eta, dof, detection_probability)
    F = kf.Ad - kf.L @ kf.C
    Sinv = np.linalg.inv(kf.S)
    n = F.shape[0]
    K = max(int(round(horizon_s / kf.dt_s)), window)
    rows = []
    for j, f in enumerate(ff.faults):
        b = ff.Bf_d[:, j] - kf.L @ ff.Df[:, j]
        g = kf.C @ np.linalg.solve(np.eye(n) - F, b) + ff.Df[:, j]
        c = float(g @ Sinv @ g)
        # step response of the innovation
        eps = np.zeros(n)
        q = np.empty(K)
        for k in range(K):
            e = kf.C @ eps + ff.Df[:, j]
            q[k] = e @ Sinv @ e
            eps = F @ eps + b
        wq = np.convolve(q, np.ones(window))[window - 1:K]
        peak = max(float(wq.max()), window * c)      # the steady state is one window too
        rows.append({"fault": f, "unit": ff.fault_units[j],
                     "mdf_steady": np.sqrt(lam / (window * c)) if c > 0 else np.inf,
                     "mdf_best_window": np.sqrt(lam / peak) if peak > 0 else np.inf,
                     "ncp_per_unit2": c, "threshold": eta, "dof": dof})
    out = pd.DataFrame(rows).set_index("fault")
    out.attrs.update({"false_alarms_per_hour": float(false_alarms_per_hour), "window": int(window),
                      "tests_per_s": dec.test_rate_per_s, "detection_probability": float(detection_probability),
                      "surface_noise_std_deg": float(ff.input_std[1])})
    return out


def minimum_detectable_over_envelope(conditions, sensors=("phi", "theta", "psi", "p", "q", "r"),
                                     faults=("thrust", "elevator", "aileron", "rudder"),
                                     model=None, **kw) -> pd.DataFrame:
    """Minimum detectable step faults at several flight conditions (one row each).

    ``conditions`` is a sequence of :class:`toolbox.flight.trim.FlightCondition` or of
    keyword dicts for :func:`toolbox.flight.trim.trim` (``vt_fps``, ``alt_ft``, ...); the
    other keywords go to :func:`minimum_detectable_faults`. Columns: the condition, then
    ``<fault>_mdf_steady`` and ``<fault>_mdf_best_window`` in the fault's unit; a row whose
    condition cannot be trimmed carries the reason instead. The largest value down a
    column is a fault size detectable in principle everywhere on the list.
    """
    from dataclasses import asdict

    from toolbox.errors import TrimError
    from toolbox.fdi.analysis.diagnosability import fault_model
    from toolbox.flight.linearize import linearize
    from toolbox.flight.trim import FlightCondition, trim

    rows = []
    for c in conditions:
        cd = asdict(c) if isinstance(c, FlightCondition) else dict(c)
        row = dict(cd)
        try:
            op = trim(**cd, model=model) if model is not None else trim(**cd)
        except TrimError as exc:
            row["reason"] = str(exc)
            rows.append(row)
            continue
        sys = linearize(op, with_actuators=True)
        m = minimum_detectable_faults(sys, fault_model(sys, sensors, faults), **kw)
        for f in m.index:
            row[f"{f}_mdf_steady"] = float(m.loc[f, "mdf_steady"])
            row[f"{f}_mdf_best_window"] = float(m.loc[f, "mdf_best_window"])
        row["reason"] = ""
        rows.append(row)
    return pd.DataFrame(rows)
