"""Each range run flies its own actuators and sensors: units drawn within the stated
tolerances, and the draws do what they say to the surfaces and the measurements."""
from dataclasses import replace

import numpy as np
import pytest

from toolbox.errors import InputError
from toolbox.flight.actuators import ActuatorRange
from toolbox.flight.closed_loop import P_SLICES
from toolbox.flight.control import MEAS_NAMES
from toolbox.flight.failures import ActuatorFailure, SensorFailure
from toolbox.flight.manoeuvres import Manoeuvre
from toolbox.flight.range import RangeConfig, prepare, simulate_scenario_batch
from toolbox.flight.scenario import parse_scenario
from toolbox.flight.sensors import SensorSuite

DT = 0.01
DOUBLET = (Manoeuvre("doublet", 0.5, "nz_g", 1.5, width_s=0.6),)


def _fly(cfg, unit, seed=0):
    """Elevator position, command and dynamic pressure of one run with the elevator's
    unit parameters ``unit`` (bandwidth scale, rate scale, k_pos, k_rate) forced."""
    prep = prepare(cfg)
    X0, U, P, *_ = prep.run_inputs(seed, 0)
    a, _ = P_SLICES["actuator_unit"]
    units = np.tile([1.0, 1.0, 0.0, 0.0], (3, 1))
    units[0] = unit
    P = P.copy()
    P[a:a + 12] = cfg.actuators.run_vector(units)
    X0 = prep.sim.initial_state(prep.x0, prep.u0, P)
    X, R = prep.sim.run(X0, U, P, full=True)
    m = prep.true_model
    pos = X[:-1, m.nx + list(m.lagged).index(1)]
    pos_next = X[1:, m.nx + list(m.lagged).index(1)]
    cmd = np.clip(R[:, 22 + len(MEAS_NAMES) + 1], -25.0, 25.0)
    return pos, pos_next, cmd, R[:, 16]


def _bandwidth(pos, pos_next, cmd, target_scale=1.0, rate_cap=50.0):
    """The first-order law's bandwidth fitted where the surface is not rate limited."""
    d = pos_next - pos
    e = cmd * target_scale - pos
    ok = (np.abs(d) / DT < rate_cap) & (np.abs(e) > 0.05)
    a = float(np.sum(d[ok] * e[ok]) / np.sum(e[ok] ** 2))
    return -np.log(1.0 - a) / DT


def test_a_slower_unit_responds_measurably_slower():
    cfg = RangeConfig(duration_s=3.0, manoeuvres=DOUBLET)
    nominal = _bandwidth(*_fly(cfg, [1.0, 1.0, 0.0, 0.0])[:3])
    slow = _bandwidth(*_fly(cfg, [0.85, 1.0, 0.0, 0.0])[:3])
    fast = _bandwidth(*_fly(cfg, [1.15, 1.0, 0.0, 0.0])[:3])
    assert nominal == pytest.approx(20.2, rel=0.01)
    assert slow == pytest.approx(0.85 * 20.2, rel=0.01)
    assert fast == pytest.approx(1.15 * 20.2, rel=0.01)


def test_a_lower_rate_limit_lowers_the_largest_rate():
    # a fast 10 deg oscillation added to the command drives the elevator at its rate limit
    f = ActuatorFailure("oscillatory", ("elevator",), onset_s=0.5, amplitude_deg=10.0,
                        frequency_hz=4.0)
    cfg = RangeConfig(duration_s=2.0, actuator_failures=(f,))
    rates = {}
    for rs in (1.0, 0.9):
        pos, pos_next, _, _ = _fly(cfg, [1.0, rs, 0.0, 0.0])
        rates[rs] = float(np.max(np.abs(pos_next - pos)) / DT)
    assert rates[1.0] == pytest.approx(60.0, rel=1e-6)
    assert rates[0.9] == pytest.approx(54.0, rel=1e-6)


def test_the_load_effect_costs_travel_and_rate_at_high_dynamic_pressure():
    k_pos, k_rate = 0.10, 0.30
    ratio = {}
    for vt, alt in ((500.0, 15000.0), (800.0, 5000.0)):
        cfg = RangeConfig(duration_s=3.0, vt_fps=vt, alt_ft=alt, manoeuvres=DOUBLET)
        pos, pos_next, cmd, qbar = _fly(cfg, [1.0, 1.0, k_pos, 0.0])
        q = float(np.mean(qbar)) / 1000.0
        # the surface settles at command / (1 + k_pos qbar / qbar_ref): the law fits with
        # that target, not with the command
        assert _bandwidth(pos, pos_next, cmd, 1.0 / (1.0 + k_pos * q)) == pytest.approx(20.2, rel=0.02)
        # holding trim (no manoeuvre): the surface rests short of the command
        pos, _, cmd, qbar = _fly(replace(cfg, manoeuvres=()), [1.0, 1.0, k_pos, 0.0])
        q = float(np.mean(qbar[-50:])) / 1000.0
        ratio[vt] = float(np.mean(pos[-50:]) / np.mean(cmd[-50:]))
        assert ratio[vt] == pytest.approx(1.0 / (1.0 + k_pos * q), abs=0.002)
    assert ratio[800.0] < ratio[500.0] - 0.02           # less travel at 655 psf than at 187
    # rate authority: at high dynamic pressure and large deflection the limit falls
    f = ActuatorFailure("oscillatory", ("elevator",), onset_s=0.5, amplitude_deg=15.0,
                        frequency_hz=1.0)
    cfg = RangeConfig(duration_s=2.0, vt_fps=800.0, alt_ft=5000.0, actuator_failures=(f,))
    pos, pos_next, _, qbar = _fly(cfg, [1.0, 1.0, 0.0, k_rate])
    rate = np.abs(pos_next - pos) / DT
    bound = 60.0 * np.maximum(0.2, 1.0 - k_rate * qbar / 1000.0 * np.abs(pos) / 25.0)
    assert np.all(rate <= bound * (1 + 1e-3) + 0.5)        # RK4 within a step
    far = np.abs(pos) > 8.0                                # deflected: a large hinge moment
    p0, n0, _, _ = _fly(cfg, [1.0, 1.0, 0.0, 0.0])
    assert (np.abs(n0 - p0) / DT)[np.abs(p0) > 8.0].max() > 59.9
    assert far.sum() > 10 and rate[far].max() < 60.0 * (1.0 - k_rate * 0.6 * 8.0 / 25.0)


def test_units_are_drawn_within_the_stated_tolerances_and_reach_the_truth():
    cfg = RangeConfig(duration_s=0.5)
    _, tr = simulate_scenario_batch(cfg, 1, 40, block=20)
    a = tr["actuators"]
    assert a.shape == (40, 3, 4)
    assert np.all(np.abs(a[:, :, 0] - 1) <= 0.15) and np.ptp(a[:, :, 0]) > 0.2
    assert np.all(np.abs(a[:, :, 1] - 1) <= 0.10) and np.ptp(a[:, :, 1]) > 0.1
    assert np.all((a[:, :, 2] >= 0) & (a[:, :, 2] <= 0.10))
    assert np.all((a[:, :, 3] >= 0) & (a[:, :, 3] <= 0.30))
    sc, nz, dl = tr["sensor_scale"], tr["sensor_noise"], tr["sensor_delay_steps"]
    q = MEAS_NAMES.index("q")
    al = MEAS_NAMES.index("alpha")
    assert np.all(np.abs(sc[:, q] - 1) <= 0.005) and np.all(np.abs(sc[:, al] - 1) <= 0.02)
    assert np.all(sc[:, MEAS_NAMES.index("theta")] == 1.0)
    assert np.all(np.abs(nz - 1) <= 0.2)
    assert set(dl[:, q].tolist()) == {0, 1, 2}             # 10 ms +- 10 ms
    assert set(dl[:, MEAS_NAMES.index("alt")].tolist()) == {4, 5}   # 50 ms, at most 50
    # the same numbers whatever the blocks; nominal units with the draws off
    _, tr2 = simulate_scenario_batch(cfg, 1, 40, block=7)
    np.testing.assert_array_equal(tr2["actuators"], a)
    off = replace(cfg, actuators=ActuatorRange(enabled=False), sensors=SensorSuite().without_draws())
    _, tr3 = simulate_scenario_batch(off, 1, 4)
    assert np.all(tr3["actuators"] == np.array([1.0, 1.0, 0.0, 0.0]))
    assert np.all(tr3["sensor_scale"] == 1.0) and np.all(tr3["sensor_noise"] == 1.0)


def test_sensor_units_and_scale_failures_act_on_the_measurement():
    """nz and q without noise or bias: the measurement is the delayed true signal times
    the unit's scale factor (and times a scale failure's size after its onset)."""
    over = {n: {"noise_sd": 0.0, "bias_sd": 0.0, "scale_tolerance": 0.2, "rate_hz": 100.0}
            for n in ("nz", "q")}
    cfg = RangeConfig(duration_s=2.0, manoeuvres=DOUBLET,
                      sensors=SensorSuite.with_overrides(over),
                      sensor_failures=(SensorFailure("scale", "q", onset_s=1.2, size=1.5),))
    m, tr = simulate_scenario_batch(cfg, 2, 3)
    for name, yi in (("nz", 14), ("q", 10)):
        j = MEAS_NAMES.index(name)
        for b in range(3):
            d = int(tr["sensor_delay_steps"][b, j])
            s = float(tr["sensor_scale"][b, j])
            true = tr["outputs"][b, :, yi]
            k = np.arange(d + 1, 120)
            np.testing.assert_allclose(m[b, k, j], s * true[k - d], rtol=1e-12, atol=1e-12)
            assert abs(s - 1.0) <= 0.2
            if name == "q":
                k = np.arange(130, 200)
                np.testing.assert_allclose(m[b, k, j], 1.5 * s * true[k - d], rtol=1e-12,
                                           atol=1e-12)
    assert tr["sensor_flags"][0, -1, MEAS_NAMES.index("q")] == 5
    with pytest.raises(InputError):
        SensorFailure("scale", "q", size=-1.0)


def test_scenario_keys_for_the_units():
    cfg, _ = parse_scenario({"actuators": {"bandwidth_tolerance": 0.05, "load_rate_loss": 0.0,
                                           "qbar_ref_psf": 800},
                             "sensors": {"q": {"scale_tolerance": 0.01, "delay_tolerance_s": 0.0},
                                         "draws": True}})
    assert cfg.actuators == ActuatorRange(bandwidth_tolerance=0.05, load_rate_loss=0.0,
                                          qbar_ref_psf=800.0)
    assert cfg.sensors.spec("q").scale_tolerance == 0.01
    assert cfg.sensors.spec("q").delay_tolerance_s == 0.0
    assert cfg.sensors.spec("p").scale_tolerance == 0.005
    off, _ = parse_scenario({"actuators": {"enabled": False}, "sensors": {"draws": False}})
    assert not off.actuators.enabled
    assert all(s.scale_tolerance == s.noise_tolerance == s.delay_tolerance_s == 0
               for _, s in off.sensors.specs)
    for bad, key in (({"actuators": {"bandwidth": 0.1}}, "actuators.bandwidth"),
                     ({"actuators": {"rate_limit_tolerance": 0.9}}, "actuators"),
                     ({"sensors": {"q": {"scale_tolerance": -0.1}}}, "sensors.q"),
                     ({"actuators": {"enabled": 1}}, "actuators.enabled")):
        with pytest.raises(InputError, match=f"scenario key {key}"):
            parse_scenario(bad)
