"""The ``monitor`` design: actuator monitors on the surface positions plus an
effectiveness monitor on the aircraft's response, for the range's FDI benchmark.

What it sees (:class:`toolbox.fdi.benchmark.design.RunBatch`): the range's sensors and the
flight control system's own commands. How it decides:

1. Detection of jams, runaways, floats and oscillations
   (:mod:`toolbox.fdi.monitor.residual`): per surface, the measured position against a
   replica of the nominal actuator driven by the FCS command. The design knows the
   actuators and position sensors only by their nominal specification and stated
   tolerances, and each run flies its own units: what the tolerances leave unknown
   (bandwidth, rate limit, the load effect, the sensor's scale factor, bias and delay) is
   estimated per run, online, and its uncertainty carried in the statistic
   (:mod:`toolbox.fdi.monitor.nuisance`). A window-limited GLR per surface holds its
   share of the per-hour budget through a Bonferroni bound.
2. Isolation (:mod:`toolbox.fdi.monitor.isolation`): the first surface to alarm; its
   failure type by fitting each failure law (jam, float, runaway, oscillatory, none, and
   the position sensor's own bias, drift or stuck output) through the same replica
   around the alarm, chosen by BIC, runner-up when close.
3. Loss of effectiveness (:mod:`toolbox.fdi.monitor.loe`): invisible to the position
   sensors; detected and estimated from the angular rates with the nominal aerodynamic
   model driven by the measured surface positions (an equation-error regression whose
   per-axis scale absorbs the true aircraft's moment and inertia mismatch).

4. Sensor failures (:mod:`toolbox.fdi.monitor.sensors`, :mod:`toolbox.fdi.monitor.airdata`):
   stuck outputs of every signal read (bit-identical updates), the gyros' noise, the
   gyros against the attitude's Euler kinematics (bias, drift, scale), and the angle of
   attack, sideslip, accelerometers and airspeed against the designer's force model
   (normal, lateral and longitudinal), the sensor named by the point-mass kinematics'
   signatures.

Budget: ``MonitorOptions.budget_share`` of the design's per-hour budget is split evenly
over the three position monitors, ``MonitorOptions.sensor_share`` goes to the sensor
monitors, the rest to the effectiveness monitor.

Not covered: the altimeter's drift (its stuck output is); an accelerometer failure fed back by the FCS can be taken for
the elevator's (or rudder's) loss of effectiveness, which it mimics.
"""
from __future__ import annotations

from typing import List, Optional

import numpy as np

from toolbox.errors import InputError
from toolbox.fdi.benchmark.design import Design, RunBatch, Verdict, fault_label
from toolbox.fdi.monitor.isolation import IsolationOptions, isolate_surface
from toolbox.fdi.monitor.residual import (SURFACE_CHANNELS, MonitorOptions, actuator_laws,
                                          glr_windows_threshold,
                                          position_residuals)

__all__ = ["MonitorDesign"]

SURFACES = tuple(SURFACE_CHANNELS)


def _label(kind: str, surface: str) -> str:
    """The benchmark's label of a hypothesis: ``surface:kind`` for the actuator's,
    ``sensor:surface:kind`` for its position sensor's (``sensor_bias`` -> ``bias``)."""
    if kind.startswith("sensor_"):
        return fault_label(kind[len("sensor_"):], surface, sensor=True)
    return fault_label(kind, surface)


class MonitorDesign(Design):
    """Actuator monitors with model-based isolation and an effectiveness monitor.

    Parameters
    ----------
    false_alarms_per_hour : float
        Budget of alarm episodes per fault-free flight hour, for all monitors together.
    options, isolation : MonitorOptions, IsolationOptions
    loe : bool
        Run the effectiveness monitor (default True).
    sensor_monitors : bool
        Run the motion sensors' monitors (:mod:`toolbox.fdi.monitor.sensors`; default
        True).
    airdata : bool
        With them, the air-data monitor (:mod:`toolbox.fdi.monitor.airdata`; default
        True): alpha, beta, vt and the nx, ny, nz accelerometers' bias and drift
        (docs/fdi_monitor.md).
    """

    name = "monitor"
    #: what it measures, in the analysis' names (:mod:`toolbox.fdi.analysis.diagnosability`): the rates,
    #: attitudes, air data and the three surface positions
    sensors = ("p", "q", "r", "phi", "theta", "psi", "alpha", "beta", "vt", "alt",
               "nx", "ny", "nz", "elevator_pos", "aileron_pos", "rudder_pos")
    #: runs of 30 s processed together inside diagnose (memory; fewer for longer runs)
    chunk_runs = 32
    description = ("surface-position monitors against the commanded actuator (GLR at the "
                   "per-hour budget), failure laws fitted by BIC, LOE from the rates")

    def __init__(self, false_alarms_per_hour: float = 0.01,
                 options: MonitorOptions = MonitorOptions(),
                 isolation: IsolationOptions = IsolationOptions(), loe: bool = True,
                 sensor_monitors: bool = True, airdata: bool = True):
        super().__init__(false_alarms_per_hour)
        self.options = options
        self.isolation = isolation
        self.use_loe = bool(loe)
        self.use_sensors = bool(sensor_monitors)
        self.use_airdata = bool(airdata)
        self._prepared = None

    # ------------------------------------------------------------------ prepare
    def prepare(self, knowledge) -> None:
        from toolbox.flight.range import aircraft_model
        from toolbox.flight.trim import trim

        model = aircraft_model(knowledge.design_aero)
        self.laws = actuator_laws(model)
        op = trim(knowledge.vt_fps, knowledge.alt_ft, model=model)
        self.x0 = np.asarray(op.u, float)[1:4]
        self.knowledge = knowledge
        self.dt_s = float(knowledge.dt_s)
        per = knowledge.sensors.period_steps(knowledge.dt_s)
        from toolbox.flight.control import MEAS_NAMES

        p = int(per[MEAS_NAMES.index("elevator")])
        sens = self.options.sensor_share if self.use_sensors else 0.0
        share = self.options.budget_share if self.use_loe else 1.0 - sens
        self.position_budget = self.false_alarms_per_hour * share / 3.0
        self.threshold = glr_windows_threshold(self.position_budget, self.dt_s * p,
                                               len(self.options.windows))
        from toolbox.fdi.monitor.nuisance import Tolerances

        # per surface, the bandwidths and rate limits the stated tolerances allow a unit
        # (the load's rate loss at full deflection included)
        self.unit_ranges = []
        for law, s in zip(self.laws, SURFACES):
            tol = Tolerances.from_knowledge(knowledge, s)
            self.unit_ranges.append(
                ((law.gain_per_s * (1 - tol.bandwidth), law.gain_per_s * (1 + tol.bandwidth)),
                 (law.rate_limit * (1 - tol.rate - tol.rate_loss),
                  law.rate_limit * (1 + tol.rate))))
        self.loe = None
        if self.use_loe:
            from toolbox.fdi.monitor.loe import LOEMonitor

            self.loe = LOEMonitor(knowledge, model, op,
                                  self.false_alarms_per_hour
                                  * (1.0 - self.options.budget_share - sens))
        self.sensor_monitor = None
        if self.use_sensors:
            from toolbox.fdi.monitor.sensors import SensorMonitor

            from toolbox.fdi.monitor.airdata import AirDataMonitor

            # the gyros' six tests and the air-data monitor share the sensors' budget
            self.sensor_monitor = SensorMonitor(knowledge,
                                                self.false_alarms_per_hour * sens * 6 / 7)
            self.airdata = (AirDataMonitor(knowledge, model, op,
                                           self.false_alarms_per_hour * sens / 7)
                            if self.use_airdata else None)
        self._prepared = knowledge

    # ------------------------------------------------------------------ diagnose
    def diagnose(self, batch: RunBatch) -> List[Verdict]:
        if self._prepared is None:
            raise InputError("prepare() the monitor design before diagnose()")
        M = np.asarray(batch.measurements, float)
        C = np.asarray(batch.commands, float)
        from toolbox.flight.control import MEAS_NAMES

        if (M.ndim != 3 or C.ndim != 3 or M.shape[:2] != C.shape[:2]
                or M.shape[2] != len(MEAS_NAMES) or C.shape[2] != 4):
            raise InputError("measurements (runs, steps, 16) and commands (runs, steps, 4) "
                             "must agree")
        out = []
        # bounded memory for any batch: chunk_runs runs of 30 s at 100 Hz, fewer if longer
        chunk = max(1, int(self.chunk_runs * 3000 / max(M.shape[1], 3000)))
        valid = np.asarray(batch.valid_steps, int)
        for a in range(0, M.shape[0], chunk):
            Mi, Ci = M[a:a + chunk], C[a:a + chunk]
            with np.errstate(invalid="ignore"):   # NaN after a cut: no statistic, no alarm
                pr = position_residuals(Mi, Ci, self.knowledge, self.x0, self.laws,
                                        self.threshold, self.options)
                loe = self.loe.run(Mi, Ci) if self.loe is not None else None
                sa = None
                if self.sensor_monitor is not None:
                    ad, ad_starts = (self.airdata.run(Mi, Ci) if self.airdata is not None
                                     else (None, None))
                    sa = self.sensor_monitor.run(Mi, ad, ad_starts)
            for i in range(Mi.shape[0]):
                out.append(self._verdict(i, pr, Mi[i], Ci[i], loe, int(valid[a + i]), sa))
        return out

    def _verdict(self, i, pr, meas, cmd, loe, valid: int, sa=None) -> Verdict:
        """Run ``i`` of a chunk: every alarm episode; isolation by the first position
        monitor to alarm (unless the effectiveness monitor alarmed more than a second
        before it, or a sensor monitor before it), else the effectiveness monitor's
        surface and estimate. A stuck position sensor (its output repeating exactly) is
        named by the sensor monitor even when the position monitor alarmed first: a jammed
        surface's sensor still carries its noise."""
        starts = []
        for j in range(3):
            starts.extend(pr.time_s[pr.alarm_starts[i][j]].tolist())
        fa = pr.first_alarm[i]
        loe_alarm = None
        if loe is not None:
            starts.extend(loe.alarm_starts_s[i])
            loe_alarm = loe.first_alarm_s[i]
        t_sens = np.inf
        if sa is not None:
            starts.extend(sa.alarm_starts_s[i])
            t_sens = float(sa.first_alarm_s[i])
        starts = tuple(sorted(set(round(s, 6) for s in starts)))
        if not starts:
            return Verdict()
        pos_alarm = [pr.time_s[f] if f >= 0 else np.inf for f in fa]
        jbest = int(np.argmin(pos_alarm))
        if np.isfinite(t_sens):
            sig, kind = sa.signal[i], sa.kind[i]
            stuck_pos = (kind == "stuck" and sig in SURFACES
                         and t_sens <= pos_alarm[jbest] + self.isolation.window_s)
            if kind == "actuator" and t_sens < pos_alarm[jbest]:
                # the air-data monitor found the aircraft itself off its model, no sensor:
                # the effectiveness monitor's verdict if it has one, else the surface's loss
                if loe_alarm is not None and np.isfinite(loe_alarm):
                    j = loe.surface[i]
                    return Verdict(starts, fault_label("loe", SURFACES[j]),
                                   float(loe.effectiveness[i]),
                                   tuple(map(float, loe.interval[i])), None)
                e = float(sa.estimate[i])
                return Verdict(starts, fault_label("loe", sig), e if np.isfinite(e) else None,
                               None, None)
            if kind != "actuator" and (stuck_pos or (t_sens < pos_alarm[jbest] and
                                       (loe_alarm is None or t_sens <= loe_alarm + 1.0))):
                est = float(sa.estimate[i])
                return Verdict(starts, fault_label(kind, sig, sensor=True),
                               est if np.isfinite(est) else None, None, None)
        if np.isfinite(pos_alarm[jbest]) and (loe_alarm is None or not np.isfinite(loe_alarm)
                                              or pos_alarm[jbest] <= loe_alarm + 1.0):
            return self._isolate_position(i, jbest, pr, meas, cmd, starts, valid)
        j = loe.surface[i]
        e = float(loe.effectiveness[i])
        return Verdict(starts, fault_label("loe", SURFACES[j]), e,
                       tuple(map(float, loe.interval[i])), None)

    def _isolate_position(self, i, j, pr, meas, cmd, starts, valid: int) -> Verdict:
        dt = self.dt_s
        per = pr.period
        x = pr.replica[i, :, j]
        if pr.correction is None:
            yc = pr.y[i, :, j] - pr.bias[i, j]
        else:
            # before the alarm the run's estimate as a whole; after it the sensor's terms
            # only (bias, scale): the actuator's terms describe a healthy response to the
            # command, which a failure no longer follows
            k_al = int(pr.first_alarm[i, j])
            yc = pr.y[i, :, j] - pr.correction[i, :, j]
            yc[k_al:] = (pr.y[i, k_al:, j] - pr.bias[i, j]) / (1.0 + pr.scale[i, j])
        samp = np.arange(pr.y.shape[1]) * per
        alarm_step = int(pr.first_alarm[i, j]) * per
        spec = self.knowledge.sensors.spec(SURFACES[j])
        guard = int(round(self.options.guard_s / (dt * per)))
        n_bias = max(1.0, pr.first_alarm[i, j] - guard + 1.0)    # samples in the bias estimate
        sd_b = min(spec.bias_sd, float(pr.sigma[j]) / np.sqrt(n_bias))
        law = self.laws[j]
        if pr.unit is not None:        # the failure laws through the unit as estimated
            from dataclasses import replace

            law = replace(law, gain_per_s=law.gain_per_s * float(pr.unit[i, j, 0]),
                          rate_limit=law.rate_limit * float(pr.unit[i, j, 1]))
        try:
            fits = isolate_surface(yc, samp, int(pr.delay[j]), cmd[:, 1 + j], x, law,
                                   dt, float(pr.sigma[j]), sd_b, alarm_step, self.isolation,
                                   end_step=valid, unit_range=self.unit_ranges[j])
        except InputError:             # the run was cut too soon after the alarm to say
            return Verdict(starts, None, None, None, None)
        best = fits[0]
        if best.kind == "none":        # the monitor alarmed: name the likeliest failure
            best = fits[1]
        runner = None
        others = [f for f in fits if f.kind not in (best.kind, "none")]
        if others and others[0].bic - best.bic < self.isolation.close_bic:
            runner = _label(others[0].kind, SURFACES[j])
        return Verdict(starts, _label(best.kind, SURFACES[j]), best.estimate,
                       best.interval, runner)
