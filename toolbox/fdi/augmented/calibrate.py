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
* the threshold: where the window statistic's fitted upper tail
  (:func:`toolbox.fdi.augmented.tail.fit_tail`: peaks over a high level of the
  declustered excursions, a generalised Pareto law, extrapolated) predicts the budget's
  alarms per flight hour; never below the largest statistic of the calibration flights.
  The grid's candidates are compared on the first :data:`GRID_FLIGHTS` flights (the
  short window); the chosen candidate's tails - the short window's and the long
  window's, each at its share of the budget - are then fitted on every calibration
  flight.
* the matched tests' thresholds (:mod:`toolbox.fdi.augmented.glr`): their statistic is
  divided by its fault-free profile along the run (cross-fitted on two halves of the
  flights), and its tail is fitted to the runs' largest values
  (:data:`MATCHED_TAIL_BY_RUN`).

The flights must be fault free: :class:`toolbox.fdi.benchmark.knowledge.FaultFreeFlights` is the
only way to hand them over (it refuses a faulted run); a list of batches is accepted
where that module is absent.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Dict, Sequence, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.lazy import lazy_module

stats = lazy_module("scipy.stats")

__all__ = ["CalibrationResult", "calibrate", "flight_batches", "GRID", "GRID_FLIGHTS"]

#: candidate (disturbance_scale, manoeuvre_scale)
GRID: Tuple[Tuple[float, float], ...] = ((0.3, 10.0), (1.0, 0.0), (1.0, 3.0), (1.0, 10.0),
                                         (1.0, 30.0), (3.0, 10.0))
#: the grid's candidates are compared on this many of the calibration flights
GRID_FLIGHTS = 420
#: the tail fit's excursions (the largest ones of the calibration flights)
TAIL_EPISODES = 200
STEP_DEG = 2.0
#: the predicted margin looks at windows ending up to this long after the step (s)
DELAY_S = 0.3
#: the matched tests' fault-free profile: at least this many steps either side
PROFILE_WIDTH = 25
#: below twice this many flights the profile is not cross-fitted
PROFILE_MIN_FLIGHTS = 32
#: the matched tests' tails fitted to the calibration runs' maxima
#: (:func:`toolbox.fdi.augmented.tail.fit_run_tail`), not to the pooled excursions: on
#: fault-free flights their largest excursions all lie along the rudder's signature, in
#: runs whose whole statistic runs two to three times the fleet's median (the units a
#: run flies), and the pooled fit's far tail was lighter than on held-out flights
MATCHED_TAIL_BY_RUN = True
#: below this many calibration flights (a few flight logs) the matched tests' tails
#: cannot be fitted (too few runs' maxima, too few excursions of their smooth
#: statistic): the design is calibrated with the chi-square windows alone
RUN_TAIL_MIN_FLIGHTS = 30


@dataclass(frozen=True)
class CalibrationResult:
    """What calibration chose and what it saw (every candidate's figures)."""

    disturbance_scale: float
    manoeuvre_scale: float
    #: per window (the design's :attr:`windows`), the chosen candidate's tail model, the
    #: largest statistic and the threshold (every calibration flight)
    tails: tuple
    floors: tuple
    thresholds: tuple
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


def _pieces(batches, size: int = 128):
    """The batches in pieces of at most ``size`` runs (the filter's output of a
    thousand runs does not fit in memory at once)."""
    for b in batches:
        n = int(b.measurements.shape[0])
        for a in range(0, n, size):
            if a == 0 and n <= size:
                yield b
                continue
            vs = getattr(b, "valid_steps", None)
            yield replace(b, measurements=b.measurements[a:a + size],
                          commands=b.commands[a:a + size],
                          **({} if vs is None else {"valid_steps": vs[a:a + size]}))


def _statistics(design, batches) -> list:
    """Each calibration flight's window statistic once the window is full."""
    out = []
    for b in _pieces(batches):
        st, _ = design.statistic(b)
        out.extend(list(st[:, design.window:]))
    return out


def _evaluate(design, batches) -> Dict[str, float]:
    from toolbox.fdi.augmented.tail import fit_tail

    runs = _statistics(design, batches)
    x = np.concatenate(runs)
    x = x[np.isfinite(x)]
    tail = fit_tail(runs, design.view.dt_s, gap=design.window, base_episodes=TAIL_EPISODES)
    floor = float(x.max())
    thr = max(tail.level_at(design.window_budget), floor)
    mean = float(x.mean())
    energy = _step_margin(design)
    return {"tail_scale": tail.scale, "tail_shape": tail.shape, "floor": floor,
            "threshold": thr, "mean_statistic": mean, "dof": float(design.window_dof),
            "step_energy": energy, "predicted_margin": energy / max(thr - mean, 1e-9)}


def _subset(batches, runs: int) -> list:
    """The first ``runs`` flights of the batches."""
    out, left = [], int(runs)
    for b in batches:
        if left <= 0:
            break
        n = int(b.measurements.shape[0])
        if n <= left:
            out.append(b)
        else:
            vs = getattr(b, "valid_steps", None)
            out.append(replace(b, measurements=b.measurements[:left], commands=b.commands[:left],
                            **({} if vs is None else {"valid_steps": vs[:left]})))
        left -= n
    return out


def calibrate(design, flights, grid: Sequence[Tuple[float, float]] = GRID
              ) -> CalibrationResult:
    """Choose the scalings and set the threshold of ``design`` (prepared) from
    fault-free ``flights`` (see the module docstring); the design is left built with
    the choice."""
    from toolbox.fdi.augmented.tail import fit_tail

    batches = flight_batches(flights)
    runs = sum(int(b.measurements.shape[0]) for b in batches)
    hours = sum(float(b.measurements.shape[0] * b.measurements.shape[1]) for b in batches) \
        * design.view.dt_s / 3600.0
    base = design.options
    if runs < RUN_TAIL_MIN_FLIGHTS and design.glr_windows_s:
        design.glr_windows_s = ()
    head = _subset(batches, GRID_FLIGHTS)
    rows = []
    for ds, ms in grid:
        design.build(replace(base, disturbance_scale=float(ds), manoeuvre_scale=float(ms)))
        r = _evaluate(design, head)
        r.update(disturbance_scale=float(ds), manoeuvre_scale=float(ms))
        rows.append(r)
    best = max(rows, key=lambda r: r["predicted_margin"])
    design.build(replace(base, disturbance_scale=best["disturbance_scale"],
                         manoeuvre_scale=best["manoeuvre_scale"]))
    # every window's tail on every calibration flight
    from toolbox.fdi.augmented.glr import fault_free_profile

    design.glr_profiles = None
    per_window = [[] for _ in design.gaps]
    for b in _pieces(batches):
        sts, _ = design.statistics(b)
        for w, (N, st) in enumerate(zip(design.gaps, sts)):
            per_window[w].extend(list(st[:, N:]))
    # the matched tests: their fault-free profile along the run, then their tails. The
    # profile is cross-fitted: each half of the flights is divided by the other half's
    # profile for the tail fit (a profile divides its own flights' peaks away: fitted on
    # them, the tail was lighter than on other flights), the design keeps the mean of the
    # two halves' profiles
    nw = len(design.windows)
    profiles = []
    for j, M in enumerate(design.glr_lengths):
        N = design.gaps[nw + j]
        runs_j = per_window[nw + j]
        width = max(M, PROFILE_WIDTH)
        if len(runs_j) >= 2 * PROFILE_MIN_FLIGHTS:
            halves = (runs_j[0::2], runs_j[1::2])
            pa, pb = (fault_free_profile(h, width) for h in halves)
            per_window[nw + j] = [s / pb[:s.size] for s in halves[0]] + \
                [s / pa[:s.size] for s in halves[1]]
            prof = 0.5 * (pa + pb)
        else:
            prof = fault_free_profile(runs_j, width)
            per_window[nw + j] = [s / prof[:s.size] for s in runs_j]
        profiles.append(np.r_[np.ones(N), prof])
    design.glr_profiles = tuple(profiles) if profiles else None
    # the chi-square windows' tails from the pooled excursions; the matched tests' from
    # the runs' maxima (their far tail is carried by a few runs: see MATCHED_TAIL_BY_RUN)
    design.tails = tuple(fit_tail(st, design.view.dt_s, gap=N, base_episodes=TAIL_EPISODES,
                                  by_run=MATCHED_TAIL_BY_RUN and w >= nw)
                         for w, (N, st) in enumerate(zip(design.gaps, per_window)))
    design.floors = tuple(float(max(np.nanmax(s) for s in st)) for st in per_window)
    summary = tuple(rows)
    return CalibrationResult(best["disturbance_scale"], best["manoeuvre_scale"], design.tails,
                             design.floors, design.thresholds, runs, hours, summary)
