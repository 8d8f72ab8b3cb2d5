"""The monitor's sensor monitors: stuck, noisy and biased, drifting or rescaled motion
sensors detected and named; no alarm on fault-free flights whose units sit at their
stated tolerances' bounds; the actuator failures' isolation rules."""
from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest

from toolbox.errors import InputError
from toolbox.fdi.benchmark.campaign import default_range_config
from toolbox.fdi.benchmark.design import RunBatch
from toolbox.fdi.benchmark.knowledge import DesignerKnowledge
from toolbox.fdi.designs.monitor import MonitorDesign
from toolbox.fdi.monitor.isolation import isolate_surface, simulate_paths
from toolbox.fdi.monitor.residual import ActuatorLaw, MonitorOptions, actuator_replica
from toolbox.fdi.monitor.sensors import SensorMonitorOptions, stuck_alarms
from toolbox.flight import actuators as act_mod
from toolbox.flight import sensors as sens_mod
from toolbox.flight.failures import SensorFailure
from toolbox.flight.range import simulate_scenario_batch


@lru_cache(maxsize=1)
def _design():
    d = MonitorDesign(0.01)
    d.prepare(DesignerKnowledge.from_range(default_range_config()))
    return d


def _diagnose(cfg, runs, seed):
    M, tr = simulate_scenario_batch(cfg, seed=seed, runs=runs, on_departure="hold")
    return _design().diagnose(RunBatch.from_simulation(DesignerKnowledge.from_range(cfg), M, tr))


def test_stuck_alarm_is_exact():
    rng = np.random.default_rng(0)
    M = rng.normal(0.0, 1e-3, (2, 400, 1))
    M = np.repeat(M[:, ::2], 2, axis=1)                 # a 50 Hz sensor, held over 2 steps
    M[1, 250:] = M[1, 250]                              # run 1 stuck from step 250
    first = stuck_alarms(M, [2], 5)
    assert first[0, 0] == -1                            # held samples are no stuck sensor
    assert 250 <= first[1, 0] <= 250 + 5 * 2            # five repeated updates
    M[1, 300:] = np.nan                                 # a cut run: no data, no alarm
    M[1, 250:300] = rng.normal(0.0, 1e-3, (50, 1))
    assert stuck_alarms(M, [2], 5)[1, 0] == -1
    with pytest.raises(InputError):
        SensorMonitorOptions(stuck_updates=1)
    with pytest.raises(InputError):
        MonitorOptions(budget_share=0.9, sensor_share=0.2)


#: (signal, kind, size in display units as the range takes it, onset s): one of each
#: kind the campaign draws, sizes inside the campaign's ranges (scale: a gain of 1.35,
#: before the roll doublet that shows it)
CASES = [("q", "bias", 1.0, 12.0), ("p", "drift", 0.3, 15.0), ("r", "stuck", 0.0, 12.0),
         ("q", "noise", 10.0, 16.0), ("p", "scale", 1.35, 11.0), ("alpha", "bias", -2.0, 12.0),
         ("beta", "bias", 2.0, 17.0), ("nx", "bias", 0.08, 14.0), ("nx", "drift", 0.015, 14.0)]


@pytest.mark.parametrize("signal,kind,size,onset", CASES,
                         ids=[f"{s}-{k}" for s, k, _, _ in CASES])
def test_sensor_fault_of_each_kind_is_detected_and_named(signal, kind, size, onset):
    cfg = replace(default_range_config(),
                  sensor_failures=(SensorFailure(kind, signal, onset_s=onset, size=size),))
    for v in _diagnose(cfg, runs=2, seed=11):
        assert v.alarm_starts_s and min(v.alarm_starts_s) >= onset
        assert v.isolated == f"sensor:{signal}:{kind}"


def test_accelerometer_bias_is_detected_and_named_or_taken_for_its_look_alike():
    """The normal accelerometer feeds the FCS: its bias moves the elevator as the
    elevator's loss of effectiveness does, and the kinematic references that tell them
    apart carry the gusts. The bias is detected, and named either the sensor's or that
    look-alike (never another sensor)."""
    cfg = replace(default_range_config(),
                  sensor_failures=(SensorFailure("bias", "nz", onset_s=18.0, size=0.15),))
    for v in _diagnose(cfg, runs=2, seed=11):
        assert v.alarm_starts_s and min(v.alarm_starts_s) >= 18.0
        assert v.isolated in ("sensor:nz:bias", "elevator:loe")


def _at_bounds(monkeypatch):
    """Every run's actuator and sensor units drawn at their stated tolerances' ends."""
    act_draw = act_mod.ActuatorRange.draw
    sens_draw = sens_mod.SensorSuite.draw_run

    class Ends:
        def __init__(self, rng):
            self.rng = rng

        def uniform(self, lo, hi, size=None):
            u = self.rng.uniform(lo, hi, size)
            return np.where(u >= 0.5 * (lo + hi), hi, lo)

    monkeypatch.setattr(act_mod.ActuatorRange, "draw",
                        lambda self, rng: act_draw(self, Ends(rng)))
    monkeypatch.setattr(sens_mod.SensorSuite, "draw_run",
                        lambda self, rng, *a, **k: sens_draw(self, Ends(rng), *a, **k))


@pytest.mark.slow
def test_no_sensor_alarm_with_the_units_at_their_tolerances_bounds(monkeypatch):
    """64 fault-free default flights (0.53 h) whose actuators' bandwidth, rate limit and
    load effect and whose sensors' scale factor, noise and delay all sit at an end of
    their stated tolerance: no alarm from the sensor monitors (stuck, noise, the gyros'
    kinematics, the air-data monitor). (The position monitors' own behaviour at these
    corners is reported in docs/fdi_monitor.md.)"""
    _at_bounds(monkeypatch)
    cfg = default_range_config()
    suite = cfg.sensors
    scale, noise, _ = suite.draw_run(np.random.default_rng(1), cfg.dt_s, 4)
    tol = np.array([suite.spec(n).scale_tolerance for n in sens_mod.MEAS_NAMES])
    assert np.allclose(np.abs(scale - 1.0), tol)        # the patch draws the ends
    M, tr = simulate_scenario_batch(cfg, seed=5, runs=64, on_departure="hold")
    d = _design()
    batch = RunBatch.from_simulation(DesignerKnowledge.from_range(cfg), M, tr)
    with np.errstate(invalid="ignore"):
        ad, ad_starts = d.airdata.run(batch.measurements, batch.commands)
        sa = d.sensor_monitor.run(batch.measurements, ad, ad_starts)
    assert sum(len(s) for s in sa.alarm_starts_s) == 0
    assert not np.isfinite(sa.first_alarm_s).any()


def test_runaway_is_fitted_through_units_within_the_tolerances():
    """A hard-over through a unit 10 % slower than nominal: named a runaway when the fit may
    range over the stated units, the oscillation's low frequencies barred by the rule that
    an oscillation must reverse within the data."""
    dt = 0.01
    law = ActuatorLaw(-25.0, 25.0, 60.0, 20.2)
    slow = replace(law, rate_limit=54.0)
    n = 400
    cmd = np.full(n, -2.0)
    k_on = 200
    tg = cmd.copy()
    tg[k_on:] = 25.0
    x_true = actuator_replica(tg[None, :, None], -2.0, [slow], dt)[0, :, 0]
    x_nom = actuator_replica(cmd[None, :, None], -2.0, [law], dt)[0, :, 0]
    rng = np.random.default_rng(3)
    samp = np.arange(n)
    y = x_true[samp - 1 + 1] + rng.normal(0.0, 0.05, n)
    alarm = k_on + 3
    rng_units = ((law.gain_per_s * 0.85, law.gain_per_s * 1.15), (54.0 * 0.95, 66.0))
    fits = isolate_surface(y, samp, 0, cmd, x_nom, law, dt, 0.05, 0.01, alarm,
                           unit_range=rng_units)
    best = [f for f in fits if f.kind != "none"][0]
    assert best.kind == "runaway" and best.params["direction"] == 1.0
    # the compiled paths equal the replica's own loop
    T = np.tile(tg, (3, 1))
    P = simulate_paths(T, -2.0, law, dt, np.array([20.2, 18.0, 22.0]), np.array([60.0, 54.0, 66.0]))
    ref = actuator_replica(T[1:2, :, None], -2.0, [replace(law, gain_per_s=18.0, rate_limit=54.0)],
                           dt)[0, :, 0]
    assert np.allclose(P[1], ref, atol=1e-9)


def test_air_data_monitor_can_be_left_out():
    """Without the air-data monitor a vane's bias is not named by it (the gyros' and the
    stuck tests still run)."""
    d = MonitorDesign(0.01, airdata=False)
    cfg = replace(default_range_config(),
                  sensor_failures=(SensorFailure("bias", "alpha", onset_s=12.0, size=-2.0),))
    d.prepare(DesignerKnowledge.from_range(cfg))
    assert d.airdata is None and d.sensor_monitor is not None
    M, tr = simulate_scenario_batch(cfg, seed=11, runs=1, on_departure="hold")
    (v,) = d.diagnose(RunBatch.from_simulation(DesignerKnowledge.from_range(cfg), M, tr))
    assert v.isolated != "sensor:alpha:bias"


def test_longitudinal_force_check_has_its_budget_share_and_regressors():
    """The air-data monitor's share is split over its three force axes; the nx axis
    carries the thrust's share (at the stated mass bound) and the model floor; every
    axis carries the accelerometer's and the vane's own delay at the sample rate."""
    from toolbox.fdi.monitor.residual import glr_windows_threshold

    d = _design()
    ad = d.airdata
    share = d.false_alarms_per_hour * d.options.sensor_share / 7
    assert ad.th_force == pytest.approx(glr_windows_threshold(share / 3, ad.T,
                                                              len(ad.opts.windows)))
    pri = [ad.force_prior(a) for a in range(3)]
    assert all(p.size == 6 for p in pri)
    assert pri[0][5] == pri[1][5] == 0.0 and pri[2][5] == pytest.approx(0.05)
    spec = d.knowledge.sensors
    assert pri[0][3] == pytest.approx(spec.spec("nz").delay_tolerance_s + ad.dt)
    assert pri[1][4] > spec.spec("beta").delay_tolerance_s
    assert ad.force_sigma(2) > ad.opts.nx_floor_g


def test_no_air_data_alarm_where_a_gust_or_a_doublet_moves_the_vane_within_a_block():
    """Two default-campaign runs (a fault-free one through a roll doublet, a faulted one
    before its onset through a gust) where a vane-to-accelerometer delay mismatch left a
    one-block spike in the force residual that a delay term on the blocks' derivative
    could not see: the sample-rate delay terms carry it, and no air-data alarm is raised
    before any failure."""
    from toolbox.fdi.benchmark.campaign import default_campaign
    from toolbox.fdi.benchmark.runner import fly_block

    c = default_campaign()
    d = _design()
    for i in (950, 3782):
        batch, draws, _ = fly_block(c, [i])
        with np.errstate(invalid="ignore"):
            cand, starts = d.airdata.run(batch.measurements, batch.commands)
        onset = draws[0].onset_s if draws[0].kind else np.inf
        assert not [t for t in starts[0] if t < onset]
