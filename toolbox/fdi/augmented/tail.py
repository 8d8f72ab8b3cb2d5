"""The upper tail of a detection statistic, fitted on fault-free flights and extrapolated
to a false-alarm budget per flight hour.

A detector alarms when its statistic crosses the threshold upwards; what the budget
bounds is the number of those *upcrossings* per flight hour. Successive windows overlap
(a 0.2 s window moves one step at a time), so the statistic's exceedances of a high
level come in clusters, one per excursion; counting windows above the level would
overstate the rate by the cluster size. The model here (peaks over threshold, the
standard extreme-value model of a stationary sequence's excursions):

* a base level ``u`` is set where the calibration flights show ``base_episodes``
  excursions (declustered: exceedances closer than ``gap`` steps belong to one
  excursion, whose peak is its largest statistic);
* the excursions above ``u`` are a Poisson stream of rate ``lambda_u`` per hour, and
  their peaks' excesses over ``u`` follow a generalised Pareto law (scale ``sigma``,
  shape ``xi``; maximum likelihood). ``xi`` is not allowed below 0: a bounded tail would
  put the threshold at the calibration's own end point, which a few hours of flight
  cannot show;
* the rate of excursions above ``x > u`` is then
  ``lambda_u (1 + xi (x - u) / sigma)^(-1 / xi)`` (``lambda_u exp(-(x - u) / sigma)`` at
  ``xi = 0``) and the threshold at a budget ``B`` is its inverse.

:func:`observed_rate` counts upcrossings per hour on other flights, to validate the
extrapolation on held-out fault-free flights.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toolbox.errors import InputError
from toolbox.lazy import lazy_module

stats = lazy_module("scipy.stats")

__all__ = ["TailModel", "fit_tail", "fit_run_tail", "excursion_peaks", "observed_rate", "alarm_starts"]


@dataclass(frozen=True)
class TailModel:
    """A fitted upper tail: excursions above ``base_level`` at ``base_rate_per_h`` per
    hour, their excesses generalised Pareto (``scale``, ``shape`` >= 0)."""

    base_level: float
    base_rate_per_h: float
    scale: float
    shape: float
    episodes: int
    flight_hours: float

    def rate_per_h(self, level) -> np.ndarray:
        """Predicted excursions (upcrossings) above ``level`` per flight hour."""
        x = np.asarray(level, float)
        e = np.maximum(x - self.base_level, 0.0) / self.scale
        if self.shape < 1e-9:
            r = np.exp(-e)
        else:
            r = (1.0 + self.shape * e) ** (-1.0 / self.shape)
        out = self.base_rate_per_h * r
        return np.where(x < self.base_level, np.nan, out)

    def level_at(self, rate_per_h: float) -> float:
        """The level whose predicted upcrossing rate is ``rate_per_h`` (per hour); never
        below the base level."""
        rate = float(rate_per_h)
        if not (np.isfinite(rate) and rate > 0):
            raise InputError(f"the false-alarm rate must be a positive number per hour, "
                             f"got {rate_per_h}")
        ratio = self.base_rate_per_h / rate
        if ratio <= 1.0:
            return float(self.base_level)
        if self.shape < 1e-9:
            e = np.log(ratio)
        else:
            e = (ratio ** self.shape - 1.0) / self.shape
        return float(self.base_level + self.scale * e)


def _as_runs(statistic) -> list:
    if isinstance(statistic, np.ndarray) and statistic.ndim == 2:
        return list(statistic)
    if isinstance(statistic, np.ndarray) and statistic.ndim == 1:
        return [statistic]
    return [np.asarray(s, float).ravel() for s in statistic]


def excursion_peaks(statistic, level: float, gap: int = 1) -> np.ndarray:
    """The peaks of the excursions above ``level`` of each run's statistic (a
    ``(runs, n)`` array or a list of 1-D arrays; NaN is below every level);
    exceedances fewer than ``gap`` steps apart belong to one excursion."""
    gap = max(1, int(gap))
    peaks = []
    for s in _as_runs(statistic):
        s = np.nan_to_num(np.asarray(s, float), nan=-np.inf)
        idx = np.flatnonzero(s > level)
        if not idx.size:
            continue
        cut = np.flatnonzero(np.diff(idx) > gap) + 1
        for grp in np.split(idx, cut):
            peaks.append(float(s[grp].max()))
    return np.asarray(peaks, float)


def alarm_starts(above: np.ndarray, gap: int = 1) -> np.ndarray:
    """The steps at which alarms start, ``above`` a run's steps over the threshold: an
    alarm lasts while the statistic is above it and ends once it has stayed below for
    ``gap`` steps (a statistic that dips under the threshold for a step or two and comes
    back is the same excursion, as :func:`excursion_peaks` counts it)."""
    idx = np.flatnonzero(np.asarray(above, bool))
    if not idx.size:
        return idx
    return idx[np.r_[True, np.diff(idx) > max(1, int(gap))]]


def observed_rate(statistic, level: float, dt_s: float, gap: int = 1) -> tuple:
    """``(alarms, hours, per_hour)``: the alarm starts (:func:`alarm_starts`) at
    ``level`` over runs of the statistic sampled every ``dt_s`` (finite samples count as
    flown)."""
    runs = _as_runs(statistic)
    ups, steps = 0, 0
    for s in runs:
        s = np.asarray(s, float)
        steps += int(np.isfinite(s).sum())
        ups += int(alarm_starts(np.nan_to_num(s, nan=-np.inf) > level, gap).size)
    hours = steps * float(dt_s) / 3600.0
    return ups, hours, (ups / hours if hours > 0 else np.nan)


def fit_tail(statistic, dt_s: float, gap: int, base_episodes: int = 200,
             min_episodes: int = 30, by_run: bool = False) -> TailModel:
    """Fit the tail model of the module docstring to fault-free runs of a statistic.

    ``base_episodes``: how many of the largest excursions the Pareto law is fitted to
    (the base level is set just below the smallest of them); fewer than
    ``min_episodes`` excursions in the flights is refused (:class:`InputError`).
    ``by_run``: the law fitted to the runs' largest values instead (see
    :func:`fit_run_tail`).
    """
    runs = _as_runs(statistic)
    steps = sum(int(np.isfinite(np.asarray(s, float)).sum()) for s in runs)
    hours = steps * float(dt_s) / 3600.0
    if hours <= 0:
        raise InputError("the tail fit needs flown steps")
    if by_run:
        return fit_run_tail(runs, dt_s, gap, base_episodes, min_episodes)
    x = np.concatenate([np.asarray(s, float).ravel() for s in runs])
    x = np.sort(x[np.isfinite(x)])[::-1]
    # search the base level down the order statistics until it has enough excursions
    k = max(int(base_episodes), int(min_episodes))
    level, peaks = None, np.empty(0)
    probe = k
    while probe <= x.size:
        level = float(x[probe - 1]) - 1e-12
        peaks = excursion_peaks(runs, level, gap)
        if peaks.size >= k:
            break
        probe *= 2
    if peaks.size < int(min_episodes):
        raise InputError(f"{peaks.size} excursions in {hours:.2f} flight hours: the tail "
                         f"fit needs at least {int(min_episodes)}")
    top = np.sort(peaks)[::-1][:k]
    u = float(top[-1]) - 1e-9 * max(1.0, abs(float(top[-1])))
    # the base level's rate: the excursions above u
    n_u = int(excursion_peaks(runs, u, gap).size)
    exc = excursion_peaks(runs, u, gap) - u
    shape, _, scale = stats.genpareto.fit(exc, floc=0.0)
    if shape < 0.0:
        # a bounded tail is not extrapolated: the exponential law's MLE
        shape, scale = 0.0, float(exc.mean())
    return TailModel(base_level=u, base_rate_per_h=n_u / hours, scale=float(scale),
                     shape=float(shape), episodes=n_u, flight_hours=hours)


def _pareto(exc: np.ndarray) -> tuple:
    """Maximum-likelihood generalised Pareto ``(shape, scale)`` of excesses over 0; a
    bounded tail (negative shape) is replaced by the exponential law's MLE."""
    shape, _, scale = stats.genpareto.fit(exc, floc=0.0)
    if shape < 0.0:
        shape, scale = 0.0, float(exc.mean())
    return float(shape), float(scale)


def fit_run_tail(statistic, dt_s: float, gap: int, base_runs: int = 200,
                 min_runs: int = 30) -> TailModel:
    """The tail model fitted to each run's largest value rather than to the pooled
    excursions.

    Runs differ (every run flies its own units: sensors' scale, delay and bias, the
    actuators' bandwidth and rate): a few runs carry most of a statistic's far tail, and
    the pooled excursions - dominated by the many ordinary runs - extrapolate it too
    light. A run's largest value carries its own level, so the law of the runs' maxima
    (the ``base_runs`` largest, generalised Pareto over the base level just below the
    smallest of them) holds across runs. The base rate is the alarms (declustered
    excursions, :func:`alarm_starts`) above the base level per flight hour, not the
    runs above it: a run that crosses a level once often crosses it again, and the
    budget counts alarms. The rate above ``x`` is then that rate times the runs'
    exceedance law at ``x`` (the clustering of the base level kept: conservative,
    since a run's crossings of a higher level are fewer)."""
    runs = _as_runs(statistic)
    steps = sum(int(np.isfinite(np.asarray(s, float)).sum()) for s in runs)
    hours = steps * float(dt_s) / 3600.0
    if hours <= 0:
        raise InputError("the tail fit needs flown steps")
    mx = np.array([np.nanmax(s) if np.isfinite(s).any() else np.nan
                   for s in (np.asarray(r, float) for r in runs)])
    mx = np.sort(mx[np.isfinite(mx)])[::-1]
    k = min(max(int(base_runs), int(min_runs)), mx.size)
    if k < int(min_runs):
        raise InputError(f"{mx.size} flown runs: the tail fit on the runs' maxima needs at "
                         f"least {int(min_runs)}")
    u = float(mx[k - 1]) - 1e-9 * max(1.0, abs(float(mx[k - 1])))
    shape, scale = _pareto(mx[:k] - u)
    n_u = int(excursion_peaks(runs, u, gap).size)
    return TailModel(base_level=u, base_rate_per_h=n_u / hours, scale=scale, shape=shape,
                     episodes=n_u, flight_hours=hours)
