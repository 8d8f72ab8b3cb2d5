"""Range: failures do what they say (surface and sensor trajectories), truth wrapper."""
import casadi as ca
import numpy as np
import pytest

from models.f16 import NO_FAULT, get_model
from toolbox.errors import InputError
from toolbox.flight.actuators import ActuatorRange
from toolbox.flight.failures import ActuatorFailure, SensorFailure, active_windows
from toolbox.flight.manoeuvres import Manoeuvre
from toolbox.flight.range import RangeConfig, Uncertainty, fly
from toolbox.flight.sensors import SensorSuite
from toolbox.flight.truth import NOMINAL_UNC, true_plant
from toolbox.flight.turbulence import Turbulence

MANS = (Manoeuvre("doublet", start_s=3.0, command="nz_g", amplitude=0.5, width_s=1.0),
        Manoeuvre("doublet", start_s=8.0, command="p_dps", amplitude=20.0, width_s=1.0))


def _fly(*failures, sensors=None, duration_s=16.0, mans=MANS, **kw):
    acts = tuple(f for f in failures if isinstance(f, ActuatorFailure))
    sens = tuple(f for f in failures if isinstance(f, SensorFailure))
    cfg = RangeConfig(duration_s=duration_s, manoeuvres=mans, actuator_failures=acts,
                      sensor_failures=sens, turbulence=Turbulence("light"),
                      sensors=sensors or SensorSuite(), **kw)
    return fly(cfg, 5).to_pandas()


def test_jam_holds_its_position_then_moves_again_when_intermittent():
    df = _fly(ActuatorFailure("jam", ("elevator", "rudder"), onset_s=4.0, duration_s=6.0))
    for s in ("elevator", "rudder"):
        x = df[f"{s}_pos_deg"]
        held = x.loc[4.0:9.99]
        assert held.max() - held.min() < 1e-9
        assert abs(held.iloc[0] - x.loc[3.99]) < 0.1                  # where it was
        assert x.loc[10.5:].std() > 1e-3                              # released
    assert (df.loc[4.0:9.99, "fault_elevator"] == 1).all()
    assert (df.loc[10.0:, "fault_elevator"] == 0).all()


def test_runaway_reaches_the_limit_at_the_rate_limit():
    # the nominal actuator unit (a drawn unit's rate limit: tests/test_range_units.py)
    df = _fly(ActuatorFailure("runaway", ("aileron",), onset_s=4.0, duration_s=1.0,
                              direction=-1), actuators=ActuatorRange(enabled=False))
    x = df["aileron_pos_deg"].loc[4.0:5.0]
    assert x.min() == pytest.approx(-21.5, abs=1e-4)                  # the lower limit
    rate = np.diff(x.to_numpy()) / 0.01
    travel = x[(x < x.iloc[0] - 2.0) & (x > -21.5 + 4.5)]
    mid_rate = np.diff(travel.to_numpy()) / 0.01
    assert np.allclose(mid_rate, -80.0, atol=1e-6)                    # at the rate limit
    assert rate.min() >= -80.0 - 1e-6


def test_oscillatory_failure_has_the_stated_frequency():
    for mode in ("add", "replace"):
        df = _fly(ActuatorFailure("oscillatory", ("rudder",), onset_s=2.0, amplitude_deg=2.0,
                                  frequency_hz=3.0, mode=mode), mans=(), duration_s=12.0)
        x = df["rudder_pos_deg"].loc[2.0:12.0].to_numpy()
        x = x - x.mean()
        f = np.fft.rfftfreq(x.size, 0.01)
        peak = f[np.argmax(np.abs(np.fft.rfft(x * np.hanning(x.size))))]
        assert peak == pytest.approx(3.0, abs=0.1), mode
        if mode == "replace":     # 2 deg through the actuator's lag 20.2/(s + 20.2) at 3 Hz
            gain = 1.0 / np.hypot(1.0, 2 * np.pi * 3.0 / 20.2)
            assert 0.5 * (x[200:].max() - x[200:].min()) == pytest.approx(2.0 * gain, rel=0.05)


def test_float_goes_to_zero_and_loe_scales_the_effective_surface():
    df = _fly(ActuatorFailure("float", ("aileron",), onset_s=4.0),
              ActuatorFailure("loe", ("elevator",), onset_s=4.0, effectiveness=0.3))
    assert df["aileron_pos_deg"].loc[5.0:].abs().max() < 1e-6
    sl = df.loc[4.5:]
    assert np.allclose(sl.elevator_deg, 0.3 * sl.elevator_pos_deg)
    assert np.allclose(df.loc[:3.9].elevator_deg, df.loc[:3.9].elevator_pos_deg)


def test_sensor_bias_drift_stuck_noise():
    perfect = SensorSuite.perfect()
    df = _fly(SensorFailure("bias", "alpha", onset_s=4.0, size=1.5),
              SensorFailure("drift", "theta", onset_s=4.0, size=0.2),
              SensorFailure("stuck", "r", onset_s=6.0),
              SensorFailure("noise", "q", onset_s=4.0, size=1.0),
              sensors=SensorSuite.with_overrides({"q": {"noise_sd": 0.5}}, perfect),
              uncertainty=Uncertainty(enabled=False))
    after = df.loc[4.5:]
    assert np.allclose(after.meas_alpha_deg - after.alpha_deg, 1.5, atol=1e-6)
    drift = df.loc[4.0:].meas_theta_deg - df.loc[4.0:].theta_deg
    assert np.allclose(drift, 0.2 * (drift.index - 4.0), atol=1e-6)
    assert df.loc[6.0:].meas_r_dps.nunique() == 1
    assert (df.loc[:3.99].meas_q_dps - df.loc[:3.99].q_dps).std() == pytest.approx(0.5, rel=0.15)
    assert (df.loc[:5.9].fault_meas_r == 0).all() and (df.loc[6.0:].fault_meas_r == 3).all()


def test_failures_validate_their_inputs():
    with pytest.raises(InputError, match="canard"):
        ActuatorFailure("jam", ("canard",))
    with pytest.raises(InputError, match="period_s"):
        ActuatorFailure("jam", ("elevator",), duration_s=2.0, period_s=1.0)
    with pytest.raises(InputError, match="measured signal"):
        SensorFailure("bias", "gps")
    a, since = active_windows(np.arange(0, 10, 0.5), 2.0, 1.0, 4.0)
    assert a.tolist() == [t % 4 >= 2 and t % 4 < 3 and t >= 2 for t in np.arange(0, 10, 0.5)]


def test_leaving_the_data_names_time_variable_limit():
    with pytest.raises(InputError, match=r"alpha = .* at t = .*|at t = .*: alpha"):
        _fly(ActuatorFailure("float", ("elevator",), onset_s=2.0), duration_s=30.0, mans=())


def test_true_plant_is_the_plant_in_still_air_and_moves_with_the_wind():
    m = get_model()
    z = ca.SX.sym("z", m.nz)
    c, f = ca.SX.sym("c", 4), ca.SX.sym("f", 12)
    w, u, R = ca.SX.sym("w", 6), ca.SX.sym("u", 12), ca.SX.sym("R", 3, 3)
    zd, y, _ = true_plant(m, z, c, f, w, u, R)
    F = ca.Function("t", [z, c, f, w, u, R], [zd, y])
    z0 = np.r_[0, 0, 15000, 0.1, 0.05, 0.3, 500, 0.08, 0.02, 0.1, 0.05, -0.02, 2000, -2, .5, .3]
    u0 = np.array([3000.0, -2, 1, 0.5])
    a = [np.asarray(v).ravel() for v in m.plant(z0, u0, NO_FAULT)[:2]]
    b = [np.asarray(v).ravel() for v in F(z0, u0, NO_FAULT, np.zeros(6), NOMINAL_UNC, np.eye(3))]
    assert np.allclose(a[0], b[0], atol=1e-10) and np.allclose(a[1], b[1], atol=1e-10)
    # a heavier aircraft: the same aerodynamic and thrust forces, smaller specific force
    unc = NOMINAL_UNC.copy()
    unc[0] = 1.25
    yh = np.asarray(F(z0, u0, NO_FAULT, np.zeros(6), unc, np.eye(3))[1]).ravel()
    assert np.allclose(yh[12:15], a[1][12:15] / 1.25)
    # a steady wind: the air-relative dynamics are the plant's, the positions move with it
    wind = np.array([30.0, -10.0, 0, 0, 0, 0])
    dw = np.asarray(F(z0, u0, NO_FAULT, wind, NOMINAL_UNC, np.eye(3))[0]).ravel()
    assert np.allclose(dw[3:], a[0][3:]) and np.allclose(dw[:2] - a[0][:2], [30.0, -10.0])
    # a shear: the air accelerates as the aircraft climbs, and the airspeed feels it
    shear = np.array([0, 0, 0, 0.01, 0, 15000.0])
    ds = np.asarray(F(z0, u0, NO_FAULT, shear, NOMINAL_UNC, np.eye(3))[0]).ravel()
    assert not np.isclose(ds[6], a[0][6]) and np.allclose(ds[9:], a[0][9:])
