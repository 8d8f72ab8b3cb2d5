"""Calibration of the augmented filter design on fault-free flights only.

What the design cannot derive from the model and the specification:

* the process-noise scalings (:class:`~toolbox.fdi.augmented.model.FilterOptions`
  ``disturbance_scale`` and ``manoeuvre_scale``): the stated uncertainty bounds give the
  disturbances' size, not how fast the mismatch moves in flight. Each candidate of a
  small grid is flown over the calibration flights; its threshold is set as below; the
  candidate chosen is the one whose model-predicted detection margin is largest: the
  smallest, over the three surfaces, of the window statistic a 2 deg step of the surface
  adds (from the model's own signatures, :meth:`AugmentedFilter.impulse_responses`:
  no fault is flown) over the threshold's excess above the statistic's mean;
* the threshold: the window chi-square's at the budget times a tail factor, the largest
  ratio of the calibration statistic's upper quantiles (1e-3, 1e-4 of the windows) to
  the chi-square's at the same quantiles (1 if the innovations are as white as the model
  says), and never below the largest statistic of the calibration flights times
  ``margin``.

The flights must be fault free: :class:`toolbox.fdi.benchmark.knowledge.FaultFreeFlights` is the
only way to hand them over (it refuses a faulted run); a list of batches is accepted
where that module is absent.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Dict, Sequence, Tuple

import numpy as np
from scipy import stats

from toolbox.errors import InputError

__all__ = ["CalibrationResult", "calibrate", "flight_batches", "GRID", "MARGIN"]

#: candidate (disturbance_scale, manoeuvre_scale)
GRID: Tuple[Tuple[float, float], ...] = ((0.3, 10.0), (1.0, 0.0), (1.0, 3.0), (1.0, 10.0),
                                         (1.0, 30.0), (3.0, 10.0))
#: the threshold stays this factor above the calibration flights' largest statistic
MARGIN = 1.1
#: tail quantiles (exceedance per window) the tail factor compares
TAIL_P = (1e-3, 1e-4)
STEP_DEG = 2.0
#: the predicted margin looks at windows ending up to this long after the step (s)
DELAY_S = 0.3


@dataclass(frozen=True)
class CalibrationResult:
    """What calibration chose and what it saw (every candidate's figures)."""

    disturbance_scale: float
    manoeuvre_scale: float
    tail_factor: float
    floor: float
    threshold: float
    flights: int
    flight_hours: float
    candidates: Tuple[Dict[str, float], ...]


def flight_batches(flights) -> list:
    """The fault-free batches of a :class:`FaultFreeFlights` (or a list of batches)."""
    try:
        from toolbox.fdi.benchmark.knowledge import FaultFreeFlights
    except ImportError:
        FaultFreeFlights = None
    if FaultFreeFlights is not None and not isinstance(flights, FaultFreeFlights):
        from toolbox.fdi.benchmark.knowledge import CalibrationError

        raise CalibrationError(f"calibration takes FaultFreeFlights, not a "
                               f"{type(flights).__name__}")
    batches = list(getattr(flights, "batches", flights))
    if not batches:
        raise InputError("calibration needs at least one fault-free flight")
    return batches


def _step_margin(design) -> float:
    """Smallest over the surfaces of the largest window-statistic increase a 2 deg step
    of the surface causes within ``DELAY_S`` (model signatures, no fault flown)."""
    from toolbox.fdi.augmented.isolation import signature_operator

    h = design.signatures                      # (2, 12, M, 9)
    N = design.window
    K = min(h.shape[2], N + int(round(DELAY_S / design.view.dt_s)))
    worst = np.inf
    for i in range(3):
        best = 0.0
        for par in (0, 1):
            T = signature_operator(h[:, i:i + 1], par, K)[0]       # (K, K, 9)
            step = STEP_DEG * T.sum(axis=1)
            q = (step ** 2).sum(axis=1)
            c = np.cumsum(q)
            win = c[N - 1:] - np.r_[0.0, c[:-N]][:c[N - 1:].size]
            best = max(best, float(win.max()))
        worst = min(worst, best)
    return worst


def _evaluate(design, batches) -> Dict[str, float]:
    stats_all = []
    for b in batches:
        s, _ = design.statistic(b)
        stats_all.append(s[:, design.window:].ravel())
    x = np.concatenate(stats_all)
    x = x[np.isfinite(x)]
    dof = design.window_dof
    tail = max(float(np.quantile(x, 1 - p) / stats.chi2.isf(p, dof)) for p in TAIL_P)
    floor = MARGIN * float(x.max())
    thr = max(tail * design.chi2_threshold(), floor)
    mean = float(x.mean())
    energy = _step_margin(design)
    return {"tail_factor": tail, "floor": floor, "threshold": thr, "mean_statistic": mean,
            "dof": float(dof), "step_energy": energy,
            "predicted_margin": energy / max(thr - mean, 1e-9)}


def calibrate(design, flights, grid: Sequence[Tuple[float, float]] = GRID
              ) -> CalibrationResult:
    """Choose the scalings and set the threshold of ``design`` (prepared) from
    fault-free ``flights`` (see the module docstring); the design is left built with
    the choice."""
    batches = flight_batches(flights)
    runs = sum(int(b.measurements.shape[0]) for b in batches)
    hours = sum(float(b.measurements.shape[0] * b.measurements.shape[1]) for b in batches) \
        * design.view.dt_s / 3600.0
    base = design.options
    rows = []
    for ds, ms in grid:
        design.build(replace(base, disturbance_scale=float(ds), manoeuvre_scale=float(ms)))
        r = _evaluate(design, batches)
        r.update(disturbance_scale=float(ds), manoeuvre_scale=float(ms))
        rows.append(r)
    best = max(rows, key=lambda r: r["predicted_margin"])
    design.build(replace(base, disturbance_scale=best["disturbance_scale"],
                         manoeuvre_scale=best["manoeuvre_scale"]))
    design.tail_factor = best["tail_factor"]
    design.floor = best["floor"]
    return CalibrationResult(best["disturbance_scale"], best["manoeuvre_scale"],
                             best["tail_factor"], best["floor"], design.threshold, runs,
                             hours, tuple(rows))
