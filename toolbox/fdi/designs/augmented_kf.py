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
from toolbox.fdi.augmented.sensor_tests import (READ_SIGNALS, InnovationTestOptions,
                                                InnovationTests, SensorTestOptions, SensorTests,
                                                stuck_units)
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
    #: the filter's signals and, for the sensor tests, the attitude's heading, the air data
    #: and the longitudinal accelerometer (no surface position)
    sensors = READ_SIGNALS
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
    #: the gyros' kinematic test (:mod:`toolbox.fdi.augmented.sensor_tests`; ``None``:
    #: none), its share of the budget taken from the other statistics'
    sensor_options: Optional[SensorTestOptions] = SensorTestOptions()
    #: the vanes' and accelerometers' innovation test
    #: (:class:`~toolbox.fdi.augmented.sensor_tests.InnovationTests`; ``None``: none), its
    #: share of the budget likewise; it names the fault where it alarms first
    innovation_options: Optional[InnovationTestOptions] = InnovationTestOptions()
    #: a kinematic alarm before the chi-square's (or alone) names the fault (the gyro and
    #: kind) if it is at most this long after the first alarm of all
    sensor_confirm_s: float = 1.0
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
        self.sensor_tests = (None if self.sensor_options is None else
                             SensorTests(knowledge, self.false_alarms_per_hour,
                                         self.sensor_options))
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
        # the innovation test belongs to the filter built: calibrated after the build
        self.innovation_tests = (None if self.innovation_options is None else
                                 InnovationTests(SIGNALS, self.filter.fresh, v.dt_s,
                                                 self.false_alarms_per_hour,
                                                 self.innovation_options))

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
        """Each window's share of the budget (alarms per hour): the budget less the
        sensor tests' share, split evenly."""
        left = 1.0 - sum(o.share for o in (self.sensor_options, self.innovation_options)
                         if o is not None)
        return self.false_alarms_per_hour * left / len(self.gaps)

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
        names = list(SIGNALS)
        units = self.model.to_model
        if self.stuck_repeats:
            stuck_at, stuck_sig, names, units = self._stuck_extra(batch, n_valid, stuck_at,
                                                                  stuck_sig)
        kin = self.sensor_tests
        if kin is not None and kin.tail is not None:
            kin_at, evidence = kin.alarms(batch.measurements, n_valid)
        else:
            kin_at, evidence = np.full(batch.runs, -1), None
        inn = self.innovation_tests
        if inn is not None and inn.tail is not None:
            inn_at, inn_label = inn.alarms(out.whitened, n_valid)
        else:
            inn_at, inn_label = np.full(batch.runs, -1), [None] * batch.runs
        confirm = int(round(self.sensor_confirm_s / dt))
        verdicts = []
        for i in range(batch.runs):
            starts = alarm_starts(above[i], self.window)
            chi_first = int(starts[0]) if starts.size else -1
            # every sensor test's alarm is an alarm
            starts = np.union1d(starts, [k for k in (int(kin_at[i]), int(inn_at[i])) if k >= 0])
            ks = int(stuck_at[i])
            if ks >= 0 and (not starts.size or ks <= starts[0] + int(round(
                    self.isolation.after_s / dt))):
                # a unit that stopped moving: named by its samples, not by a fit
                c = int(stuck_sig[i])
                starts = np.union1d(starts, [ks])
                verdicts.append(Verdict(
                    alarm_starts_s=tuple(float(k * dt) for k in starts),
                    isolated=f"sensor:{names[c]}:stuck",
                    estimate=float(self._raw_value(batch, i, ks, names[c]) / units[c])))
                continue
            kk = int(kin_at[i])
            if kk >= 0 and (chi_first < 0 or kk <= chi_first) and kk <= starts[0] + confirm:
                # the gyros' kinematics name the unit and the kind
                label, est = kin.name_fault(batch.measurements, evidence, i, kk)
                starts = np.union1d(starts, [kk])
                verdicts.append(Verdict(alarm_starts_s=tuple(float(k * dt) for k in starts),
                                        isolated=label, estimate=est))
                continue
            if not starts.size:
                verdicts.append(Verdict())
                continue
            times = tuple(float(k * dt) for k in starts)
            ki = int(inn_at[i])
            first_inn = ki >= 0 and (chi_first < 0 or ki < chi_first)
            ka = ki if first_inn else chi_first
            if ka < 0:
                verdicts.append(Verdict(alarm_starts_s=times))
                continue
            iso = self.isolate(out, raw, i, ka)
            if first_inn and (not iso or str(iso[0].label).startswith("sensor:")):
                # a vane's or accelerometer's slow failure, before the other statistics
                # and not a surface's by the hypothesis fits
                verdicts.append(Verdict(alarm_starts_s=times,
                                        isolated=self._innovation_label(out, i, ki,
                                                                        inn_label[i])))
                continue
            if not iso:
                verdicts.append(Verdict(alarm_starts_s=times))
                continue
            best = iso[0]
            runner = iso[1].label if len(iso) > 1 and iso[0].score - iso[1].score < 3.0 else None
            label, est = self._sensor_check(batch, evidence, i, ka, kk,
                                            best.label, best.estimate)
            verdicts.append(Verdict(alarm_starts_s=times, isolated=label,
                                    estimate=est, runner_up=runner))
        return verdicts

    #: a fit naming a gyro's or an attitude's failure is checked by the kinematic test up
    #: to this long after the first alarm (s): it names the gyro and kind if it alarms
    sensor_kinematic_s: float = 3.0

    def _sensor_check(self, batch, evidence, run: int, ka: int, kk: int, label, estimate):
        """The hypothesis fits' sensor verdicts checked by the sensor tests: a gyro's or
        an attitude's failure is the kinematic test's to name (the exact kinematics tell a
        gyro from an attitude); a noise increase the unit's samples do not show is a
        bias; the noisiest of the gyros and attitudes where it does."""
        kin = self.sensor_tests
        if kin is None or not label or not str(label).startswith("sensor:"):
            return label, estimate
        _, sig, kind = str(label).split(":")[:3]
        motion = ("p", "q", "r", "phi", "theta")
        if sig in motion and kk >= 0 and evidence is not None and \
                kk <= ka + int(round(self.sensor_kinematic_s / self.view.dt_s)):
            return kin.name_fault(batch.measurements, evidence, run, kk)
        if kind == "noise":
            M = batch.measurements
            cands = motion if sig in motion else (sig,)
            ratios = {s: kin.noise_ratio(M, run, ka, s) for s in cands}
            ratios = {s: r for s, r in ratios.items() if np.isfinite(r)}
            if ratios:
                s_best = max(ratios, key=ratios.get)
                if ratios[s_best] > kin.options.noise_ratio:
                    return f"sensor:{s_best}:noise", ratios[s_best]
                if sig in ratios:
                    return f"sensor:{sig}:bias", float("nan")
        return label, estimate

    def _innovation_label(self, out, run: int, k: int, label: str) -> str:
        """The innovation test's verdict with its signal chosen by the model's
        signatures: the watched signal whose step signature (summed over its lags, the
        whitened innovations' direction of a lasting offset of that sensor) is closest in
        angle to the innovations' sum over the test's window (a lateral accelerometer's
        offset moves the sideslip's innovations most: the largest channel is not the
        unit)."""
        inn = self.innovation_tests
        kind = str(label).rsplit(":", 1)[-1]
        k0 = max(0, k + 1 - inn.W)
        zsum = np.nansum(out.whitened_nominal[run, k0:k + 1], axis=0)
        b = int(np.clip(np.searchsorted(self.signature_steps, k0, side="right") - 1, 0,
                        len(self.signature_steps) - 1))
        best, name = -np.inf, None
        for s in inn.options.signals:
            d = self.step_bank[b][:, 3 + SIGNALS.index(s)].sum(axis=(0, 1))
            c = abs(float(d @ zsum)) / max(np.linalg.norm(d) * np.linalg.norm(zsum), 1e-300)
            if c > best:
                best, name = c, s
        return f"sensor:{name}:{kind}"

    #: the signals beside the filter's that the stuck test watches
    STUCK_EXTRA = ("psi", "vt", "alt", "nx")

    def _stuck_extra(self, batch, n_valid, stuck_at, stuck_sig):
        """The stuck test on :attr:`STUCK_EXTRA` too: the earliest stuck unit of all."""
        from toolbox.flight.control import MEAS_NAMES
        from toolbox.flight.sensors import TO_MODEL

        specs = dict(self.knowledge.sensors.specs)
        extra = [s for s in self.STUCK_EXTRA if s in specs]
        names = list(SIGNALS) + extra
        units = np.r_[self.model.to_model, [TO_MODEL[s] for s in extra]]
        if not extra:
            return stuck_at, stuck_sig, names, units
        M = np.asarray(batch.measurements, float)[:, :, [MEAS_NAMES.index(s) for s in extra]]
        k = np.arange(M.shape[1])
        per = [max(1, int(round(1.0 / (specs[s].rate_hz * self.view.dt_s)))) for s in extra]
        fresh = (k[:, None] % np.array(per)[None, :]) == 0
        at2, sig2 = stuck_units(M, fresh, n_valid, self.stuck_repeats)
        take = (at2 >= 0) & ((stuck_at < 0) | (at2 < stuck_at))
        stuck_at = np.where(take, at2, stuck_at)
        base = np.full(len(stuck_at), -1) if stuck_sig is None else np.asarray(stuck_sig)
        stuck_sig = np.where(take, len(SIGNALS) + np.asarray(sig2), base)
        return stuck_at, stuck_sig, names, units

    @staticmethod
    def _raw_value(batch, run: int, step: int, name: str) -> float:
        from toolbox.flight.control import MEAS_NAMES

        return float(batch.measurements[run, step, MEAS_NAMES.index(name)])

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
        from toolbox.fdi.augmented.calibrate import _pieces, flight_batches

        batches = flight_batches(flights)
        #: why a sensor test was left out (a source without its signals: no statistic
        #: to fit on), by test
        self.sensor_tests_off = {}
        for name, test, data in (
                ("kinematic", self.sensor_tests, lambda: batches),
                ("innovation", self.innovation_tests,
                 lambda: (self.statistics(p)[1].whitened for p in _pieces(batches)))):
            if test is None:
                continue
            try:
                test.calibrate(data())
            except InputError as exc:
                test.tail = None
                self.sensor_tests_off[name] = str(exc)
