"""The augmented Kalman filter design of the benchmark (``augmented_kf``).

The source's method built for the range: the filter of
:mod:`toolbox.fdi.augmented.model` / :mod:`~toolbox.fdi.augmented.filter` on the
designer's lo-fi linearisation (gusts, disturbances, sensor biases and delays, the FCS's
commands through the nominal actuators, the exact Euler kinematics in the prediction),
reading the motion sensors only (``p q r phi theta alpha beta ny nz``: no surface
position); the source's windowed chi-square test on its whitened innovations
(eq. 3.2 of :mod:`toolbox.fdi.decision.detection`, window :attr:`window_s`, by cumulative
sums; NaN once a run is lost); isolation
by signature pseudo-inverse and identification by hypothesis fits on the innovations
(:mod:`toolbox.fdi.augmented.isolation`).

The threshold: where the tail of the window statistic, fitted on the fault-free
calibration flights (:mod:`toolbox.fdi.augmented.tail`, :mod:`~toolbox.fdi.augmented.calibrate`),
predicts the budget's alarms per flight hour; never below the calibration flights' largest
statistic. Uncalibrated, the chi-square's at the budget (one window's exceedance
probability ``budget * dt_s / 3600``). An alarm lasts while the statistic is above the
threshold and ends once it has stayed below for a window
(:func:`toolbox.fdi.augmented.tail.alarm_starts`): a statistic that dips under it for a
step and comes back is one alarm, as the tail model counts them.
"""
from __future__ import annotations

from dataclasses import replace
from typing import List, Optional

import numpy as np

from toolbox.errors import InputError
from toolbox.fdi.augmented.filter import AugmentedFilter, FilterOutput
from toolbox.fdi.augmented.glr import glr_statistic, step_templates, stuck_onsets
from toolbox.fdi.augmented.isolation import (IsolationOptions, isolate_alarm,
                                             rank_directions, signature_operator,
                                             window_bounds)
from toolbox.fdi.augmented.tail import alarm_starts
from toolbox.fdi.augmented.model import (SIGNALS, FilterOptions, build_model, designer_view,
                                         expected_rates, manoeuvre_activity)
from toolbox.fdi.benchmark.design import Design, RunBatch, Verdict
from toolbox.lazy import lazy_module

stats = lazy_module("scipy.stats")

__all__ = ["AugmentedKFDesign"]

#: the default options before calibration
DEFAULT_OPTIONS = FilterOptions(manoeuvre_scale=10.0)


def _select(measurements: np.ndarray) -> np.ndarray:
    from toolbox.flight.control import MEAS_NAMES

    return np.asarray(measurements, float)[:, :, [MEAS_NAMES.index(s) for s in SIGNALS]]


class AugmentedKFDesign(Design):
    """Augmented Kalman filter, window chi-square, signature and hypothesis isolation."""

    name = "augmented_kf"
    description = ("augmented Kalman filter on the designer's linearisation (Dryden gusts, "
                   "disturbances, sensor biases and delays, FCS commands through the nominal "
                   "actuators), motion sensors only, window chi-square calibrated on fault-free "
                   "flights, signature pseudo-inverse and hypothesis-fit isolation")
    sensors = SIGNALS
    needs_calibration = True
    #: on flight logs, the model identified from the fault-free logs replaces the
    #: linearisation's aircraft rows and trim (``DesignerKnowledge.model_correction``)
    uses_model_correction = True
    #: the chi-square window (s): the source's short window
    window_s = 0.2
    #: the second, longer window (s) beside it (a fault whose innovations the filter's
    #: disturbance states soon absorb, small but lasting, shows in a longer sum); each
    #: window gets half the budget. ``None``: the short window alone
    long_window_s: Optional[float] = 1.0
    #: the matched tests' lengths (s) on the surfaces' step signatures
    #: (:mod:`toolbox.fdi.augmented.glr`), each a statistic of its own beside the
    #: chi-square windows, its threshold from its own tail at its share of the budget;
    #: ``()``: none. Their tails are fitted to the calibration runs' maxima
    #: (:data:`toolbox.fdi.augmented.calibrate.MATCHED_TAIL_BY_RUN`)
    glr_windows_s: tuple = (0.3, 1.0)
    #: the lengths the matched tests were measured with
    GLR_MEASURED_S = (0.3, 1.0)
    #: a signal whose fresh samples are exactly equal this many times running is a
    #: stuck unit (its own alarm and name; the stated noise makes it impossible for a
    #: live one); 0: no such test
    stuck_repeats: int = 4
    #: how long the isolation's signatures run (s), and how often along the run
    signature_s = 1.7
    signature_every_s = 2.0
    #: the isolation's hypothesis fits on signatures computed at the window's start
    #: (else the bank's point at or before it)
    signatures_at_window: bool = True
    #: runs filtered side by side (memory)
    chunk_runs = 64

    def __init__(self, false_alarms_per_hour: float = 0.01,
                 options: FilterOptions = DEFAULT_OPTIONS,
                 isolation: IsolationOptions = IsolationOptions()):
        super().__init__(false_alarms_per_hour)
        self.options = options
        self.isolation = isolation
        #: the calibrated tail models (:class:`toolbox.fdi.augmented.tail.TailModel`), one
        #: per window, and the calibration flights' largest statistics
        self.tails = None
        self.floors = None
        self.calibration = None
        #: the matched tests' fault-free profiles along the run
        #: (:func:`toolbox.fdi.augmented.glr.fault_free_profile`), set by calibration
        self.glr_profiles = None

    # ------------------------------------------------------------------ building
    def prepare(self, knowledge) -> None:
        self.knowledge = knowledge
        self.view = designer_view(knowledge)
        self.build(self.options)

    def build(self, options: FilterOptions) -> None:
        """(Re)build the model, the filter's gains and the signatures for ``options``."""
        v = self.view
        self.options = options
        self.model = build_model(v, options)
        n = int(round(v.duration_s / v.dt_s))
        self.filter = AugmentedFilter(self.model, n, manoeuvre_activity(v, n),
                                      expected_rates(v, n))
        self.window = max(1, int(round(self.window_s / v.dt_s)))
        self.windows = (self.window,) if self.long_window_s is None else (
            self.window, max(self.window + 1, int(round(self.long_window_s / v.dt_s))))
        M = int(round(self.signature_s / v.dt_s))
        # the gains keep changing slowly (the bias states settle): signatures every
        # ``signature_every_s`` of the run, the nearest before a window's start is used
        every = int(round(self.signature_every_s / v.dt_s))
        self.signature_steps = np.arange(0, max(n - M - 2, 1), every)
        self.signature_bank = np.stack([self.filter.impulse_responses(M, int(k))
                                        for k in self.signature_steps])
        self.signatures = self.signature_bank[min(len(self.signature_steps) - 1,
                                                  int(10.0 / self.signature_every_s))]
        # every input's step signature (the isolation's directions)
        self.step_bank = step_templates(self.signature_bank, M, range(self.signature_bank.shape[2]))
        self.glr_lengths = tuple(max(1, min(M, int(round(w / v.dt_s))))
                                 for w in self.glr_windows_s)
        self.glr_templates = tuple(step_templates(self.signature_bank, L)
                                   for L in self.glr_lengths)

    @property
    def statistic_names(self) -> tuple:
        """Each statistic's name, in :attr:`gaps` order."""
        dt = self.view.dt_s
        return tuple(f"chi-square {N * dt:g} s" for N in self.windows) + tuple(
            f"matched {M * dt:g} s" for M in self.glr_lengths)

    @property
    def gaps(self) -> tuple:
        """Every statistic's declustering gap (steps): the chi-square windows', then the
        matched tests' lengths."""
        return tuple(self.windows) + tuple(self.glr_lengths)

    @property
    def window_dof(self) -> int:
        return int(self.filter.dof[:self.window].sum())

    @property
    def window_budget(self) -> float:
        """Each window's share of the budget (alarms per hour)."""
        return self.false_alarms_per_hour / len(self.gaps)

    def chi2_threshold(self, N: Optional[int] = None) -> float:
        """A window's (``N`` steps, default the short one) threshold for white
        innovations at its share of the budget."""
        N = self.window if N is None else int(N)
        pf = self.window_budget * self.view.dt_s / 3600.0
        return float(stats.chi2.isf(pf, int(self.filter.dof[:N].sum())))

    @property
    def thresholds(self) -> tuple:
        """Each window's threshold: the calibrated tail's level at the window's share of
        the budget, never below the calibration flights' largest statistic; uncalibrated
        the chi-square's."""
        if self.tails is None:
            pf = self.window_budget * self.view.dt_s / 3600.0
            return tuple(self.chi2_threshold(N) for N in self.windows) + tuple(
                float(stats.chi2.isf(pf / 3.0, 1)) for _ in self.glr_lengths)
        return tuple(max(t.level_at(self.window_budget), f)
                     for t, f in zip(self.tails, self.floors))

    @property
    def threshold(self) -> float:
        """The short window's threshold."""
        return self.thresholds[0]

    # ------------------------------------------------------------------ running
    def statistic(self, batch: RunBatch):
        """The short window's statistic ``(runs, n)`` (NaN until the window is full and
        after a run is lost) and the filter's output."""
        stats_, out = self.statistics(batch)
        return stats_[0], out

    def statistics(self, batch: RunBatch):
        """Every statistic (a tuple of ``(runs, n)`` arrays, in :attr:`gaps` order: the
        chi-square windows, then the matched tests) and the filter's output."""
        if batch.knowledge != self.knowledge:
            raise InputError("the batch's designer's knowledge is not the one this design was "
                             "prepared for")
        Y = _select(batch.measurements)
        vs = getattr(batch, "valid_steps", None)
        parts = [self.filter.run(Y[a:a + self.chunk_runs], batch.commands[a:a + self.chunk_runs],
                                 None if vs is None else vs[a:a + self.chunk_runs])
                 for a in range(0, Y.shape[0], self.chunk_runs)]
        out = parts[0] if len(parts) == 1 else FilterOutput(
            *[np.concatenate([getattr(p, f) for p in parts])
              for f in ("innovations", "whitened", "valid", "positions", "whitened_nominal",
                        "weights")])
        q = np.sum(out.whitened ** 2, axis=2)            # NaN once a run is lost
        c = np.cumsum(np.nan_to_num(q, nan=0.0), axis=1)
        res = []
        for N in self.windows:
            stat = np.full(q.shape, np.nan)
            if N <= q.shape[1]:
                stat[:, N - 1] = c[:, N - 1]
                stat[:, N:] = c[:, N:] - c[:, :-N]
            stat[~np.isfinite(q)] = np.nan
            res.append(stat)
        if self.glr_lengths:
            zm = np.nan_to_num(out.whitened_nominal) * out.weights
            for j, T in enumerate(self.glr_templates):
                g = glr_statistic(zm, T, self.signature_steps, out.valid)
                if self.glr_profiles is not None:
                    g = g / self.glr_profiles[j][None, :g.shape[1]]
                res.append(g)
        return tuple(res), out

    def diagnose(self, batch: RunBatch) -> List[Verdict]:
        from threadpoolctl import threadpool_limits

        # small dense products: threaded BLAS only contends on a shared machine
        with threadpool_limits(limits=1):
            return self._diagnose(batch)

    def _diagnose(self, batch: RunBatch) -> List[Verdict]:
        stats_, out = self.statistics(batch)
        above = np.zeros(stats_[0].shape, bool)
        for st, thr in zip(stats_, self.thresholds):
            above |= np.nan_to_num(st, nan=-np.inf) > thr
        dt = self.view.dt_s
        raw = _select(batch.measurements)
        n = above.shape[1]
        n_valid = np.where(out.valid.all(axis=1), n, np.argmin(out.valid, axis=1))
        stuck_at, stuck_sig = (stuck_onsets(raw, self.filter.fresh, n_valid, self.stuck_repeats)
                               if self.stuck_repeats else (np.full(batch.runs, -1), None))
        verdicts = []
        for i in range(batch.runs):
            starts = alarm_starts(above[i], self.window)
            ks = int(stuck_at[i])
            if ks >= 0 and (not starts.size or ks <= starts[0] + int(round(
                    self.isolation.after_s / dt))):
                # a unit that stopped moving: named by its samples, not by a fit
                c = int(stuck_sig[i])
                starts = np.union1d(starts, [ks])
                verdicts.append(Verdict(
                    alarm_starts_s=tuple(float(k * dt) for k in starts),
                    isolated=f"sensor:{SIGNALS[c]}:stuck",
                    estimate=float(raw[i, ks, c] / self.model.to_model[c])))
                continue
            if not starts.size:
                verdicts.append(Verdict())
                continue
            times = tuple(float(k * dt) for k in starts)
            iso = self.isolate(out, raw, i, int(starts[0]))
            if not iso:
                verdicts.append(Verdict(alarm_starts_s=times))
                continue
            best = iso[0]
            runner = iso[1].label if len(iso) > 1 and iso[0].score - iso[1].score < 3.0 else None
            verdicts.append(Verdict(alarm_starts_s=times, isolated=best.label,
                                    estimate=best.estimate, runner_up=runner))
        return verdicts

    def isolate(self, out, raw: np.ndarray, run: int, ka: int):
        """The ranked hypotheses for run ``run``'s alarm at step ``ka``."""
        valid = out.valid[run]
        n_valid = int(valid.sum()) if valid.all() else int(np.argmin(valid))
        if n_valid <= ka:
            return []
        k0, k1 = window_bounds(ka, n_valid, self.view.dt_s, self.isolation)
        L = k1 - k0
        if L < 2:
            return []
        b = int(np.clip(np.searchsorted(self.signature_steps, k0, side="right") - 1, 0,
                        len(self.signature_steps) - 1))
        # the sensors' tolerances weigh each sample down as the detection's whitening does
        w = out.weights[run, k0:k1]
        z = np.nan_to_num(out.whitened_nominal[run, k0:k1]) * w
        keep = rank_directions(self.step_bank[b], z, w, k0, ka, self.view.dt_s,
                               self.isolation)
        # the hypothesis fits on the responses from the window's own start: the gains
        # change within a second in the manoeuvres (raised process noise), the bank's
        # point can be two seconds earlier
        h = (self.filter.impulse_responses(self.signature_bank.shape[3], k0)
             if self.signatures_at_window else self.signature_bank[b])
        T = signature_operator(h[:, keep], k0, L)
        T *= w[None, :, None, :]
        fresh = self.filter.fresh[k0:k1]
        r = raw[run, k0:k1]
        pred = r - np.nan_to_num(out.innovations[run, k0:k1])
        return isolate_alarm(T, z, fresh, r, out.positions[run, k0:k1],
                             k0, ka, self.view.dt_s, self.model.actuators,
                             self.model.to_model, self.isolation, pred, inputs=keep)

    # ------------------------------------------------------------------ calibration
    def calibrate(self, flights) -> None:
        """Set the process-noise scalings and the threshold's tail model and floor from
        fault-free flights only (:func:`toolbox.fdi.augmented.calibrate.calibrate`)."""
        from toolbox.fdi.augmented.calibrate import calibrate

        self.calibration = calibrate(self, flights)
