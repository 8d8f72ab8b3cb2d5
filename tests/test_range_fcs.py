"""Range: the flight control system's design, margins, holds and manoeuvre tracking."""
import numpy as np
import pytest

from toolbox.flight.control import (DESIGN_POINTS, MIN_GAIN_MARGIN_DB, MIN_PHASE_MARGIN_DEG,
                                    get_design, loop_analysis)
from toolbox.flight.manoeuvres import Manoeuvre
from toolbox.flight.range import RangeConfig, fly
from toolbox.flight.sensors import SensorSuite
from toolbox.flight.trim import trim
from toolbox.flight.turbulence import Turbulence

#: three envelope points (vt ft/s, alt ft): slow and high, mid, fast and low
ENVELOPE = ((400.0, 20000.0), (500.0, 15000.0), (800.0, 5000.0))


def _margins(point):
    d = get_design()
    op = trim(*point)
    delays = SensorSuite().delay_steps(0.01)
    return loop_analysis(op, d, delay_steps=delays)


def test_design_schedule_is_sorted_and_interpolates():
    d = get_design()
    q = [p.qbar_psf for p in d.points]
    assert q == sorted(q) and len(q) == len(DESIGN_POINTS)
    g0, g1 = d.points[0].as_dict(), d.points[1].as_dict()
    mid = d.gains_at(0.5 * (q[0] + q[1]))
    assert mid["k_q"] == pytest.approx(0.5 * (g0["k_q"] + g1["k_q"]))
    assert d.gains_at(q[0] - 50) == d.gains_at(q[0])      # held beyond the ends


@pytest.mark.parametrize("point", [DESIGN_POINTS[0], DESIGN_POINTS[-1]])
def test_margins_at_each_actuator_above_minimums(point):
    margins, modes = _margins(point)
    assert set(margins.channel) >= {"elevator", "aileron", "rudder", "thrust"}
    surf = margins[margins.channel != "thrust"]
    assert (surf.gain_margin_db >= MIN_GAIN_MARGIN_DB).all(), surf
    assert (margins.phase_margin_deg >= MIN_PHASE_MARGIN_DEG).all(), margins
    # the autothrottle's loop is conditionally stable: its (lower) gain margin in size
    assert (margins.gain_margin_db.abs() >= MIN_GAIN_MARGIN_DB).all()
    ap = modes[modes.config == "autopilot"]
    assert ap.stable.all() and (ap.real < 0).all()


@pytest.mark.slow
@pytest.mark.parametrize("point", DESIGN_POINTS[1:-1])
def test_margins_at_inner_design_points(point):
    margins, modes = _margins(point)
    assert (margins[margins.channel != "thrust"].gain_margin_db >= MIN_GAIN_MARGIN_DB).all()
    assert (margins.phase_margin_deg >= MIN_PHASE_MARGIN_DEG).all()


#: tolerances: altitude 250 ft, heading 5 deg, airspeed 50 ft/s (the air-relative speed
#: carries the u-gust itself, sigma about 8-10 ft/s in moderate turbulence)


def _hold(point, duration_s, seed):
    cfg = RangeConfig(vt_fps=point[0], alt_ft=point[1], heading_deg=30.0,
                      duration_s=duration_s, turbulence=Turbulence("moderate"))
    df = fly(cfg, seed).to_pandas()
    settled = df.loc[5.0:]
    alt_err = (settled.alt_ft - point[1]).abs().max()
    hdg_err = ((settled.psi_deg - 30.0 + 180) % 360 - 180).abs().max()
    vt_err = (settled.vt_fps - point[0]).abs().max()
    return alt_err, hdg_err, vt_err


@pytest.mark.parametrize("point", ENVELOPE)
def test_holds_altitude_heading_speed_in_moderate_turbulence_60s(point):
    alt_err, hdg_err, vt_err = _hold(point, 60.0, seed=11)
    assert alt_err < 250.0 and hdg_err < 5.0 and vt_err < 50.0, (alt_err, hdg_err, vt_err)


@pytest.mark.slow
@pytest.mark.parametrize("point", ENVELOPE)
def test_holds_altitude_heading_speed_in_moderate_turbulence_5min(point):
    alt_err, hdg_err, vt_err = _hold(point, 300.0, seed=12)
    assert alt_err < 250.0 and hdg_err < 5.0 and vt_err < 50.0, (alt_err, hdg_err, vt_err)


def _fly(*mans, duration_s=40.0, **kw):
    cfg = RangeConfig(duration_s=duration_s, manoeuvres=tuple(mans), **kw)
    return fly(cfg, 3).to_pandas()


def test_coordinated_turn_reaches_the_new_heading_with_little_sideslip():
    df = _fly(Manoeuvre("turn", start_s=2.0, amplitude=40.0), duration_s=45.0)
    assert abs(df.psi_deg.iloc[-1] - 40.0) < 2.0
    assert df.phi_deg.max() > 20.0                       # it banked to turn
    assert df.beta_deg.abs().max() < 1.5                 # coordinated
    assert (df.alt_ft - 15000.0).abs().max() < 100.0


def test_climb_tracks_the_ramp_and_levels_off():
    df = _fly(Manoeuvre("climb", start_s=2.0, amplitude=1000.0, rate=50.0), duration_s=60.0)
    err = (df.alt_ft - df.pilot_alt_ft).abs()
    # the flight-path loop lags by about 4 s (k_gamma ~ 0.26 rad/s here): ~ 200 ft at 50 ft/s
    assert err.max() < 300.0
    assert abs(df.alt_ft.iloc[-1] - 16000.0) < 50.0
    assert df.pilot_alt_ft.iloc[-1] == pytest.approx(16000.0)


def test_load_factor_step_and_roll_rate_and_bank_commands_track():
    df = _fly(Manoeuvre("step", start_s=2.0, command="nz_g", amplitude=1.0, duration_s=4.0),
              Manoeuvre("step", start_s=12.0, command="p_dps", amplitude=20.0, duration_s=2.0),
              Manoeuvre("bank", start_s=20.0, amplitude=-30.0, duration_s=10.0),
              duration_s=32.0, turbulence=Turbulence("none"))
    nz = df.loc[4.5:6.0, "nz_g"].mean()
    assert nz == pytest.approx(2.0, abs=0.15)             # normal-acceleration command
    assert df.loc[2.5:6.0, "nz_g"].max() < 2.3            # without overshooting much
    p = df.loc[13.0:14.0, "p_dps"].mean()
    assert p == pytest.approx(20.0, rel=0.2)
    assert df.loc[27.0:30.0, "phi_deg"].mean() == pytest.approx(-30.0, abs=2.0)


def test_speed_change_with_autothrottle():
    df = _fly(Manoeuvre("speed", start_s=2.0, amplitude=50.0), duration_s=60.0)
    assert abs(df.vt_fps.iloc[-1] - 550.0) < 8.0


def test_hifi_true_aircraft_under_the_lofi_design_holds_in_moderate_turbulence():
    # the range: the hi-fi F-16 (dynamic leading-edge flap) is the true aircraft,
    # the flight control system is designed on the lo-fi model
    cfg = RangeConfig(aero="hifi", design_aero="lofi", duration_s=60.0,
                      turbulence=Turbulence("moderate"),
                      manoeuvres=(Manoeuvre("turn", start_s=20.0, amplitude=20.0),))
    df = fly(cfg, 21).to_pandas()
    assert (df.alt_ft - 15000.0).abs().max() < 250.0
    assert abs(df.psi_deg.iloc[-1] - 20.0) < 3.0
    assert (df.vt_fps - 500.0).abs().max() < 50.0


@pytest.mark.slow
def test_hifi_design_margins():
    from toolbox.flight.range import aircraft_model

    model = aircraft_model("hifi")
    d = get_design(model)
    for p in (d.points[0], d.points[-1]):
        margins, modes = loop_analysis(trim(p.vt_fps, p.alt_ft, model=model), d,
                                       delay_steps=SensorSuite().delay_steps(0.01))
        assert (margins[margins.channel != "thrust"].gain_margin_db >= MIN_GAIN_MARGIN_DB).all()
        assert (margins.phase_margin_deg >= MIN_PHASE_MARGIN_DEG).all()
        assert modes[modes.config == "autopilot"].stable.all()


def test_compiled_schedule_matches_the_interpolation():
    import casadi as ca

    from toolbox.flight.control import GAIN_NAMES, _scheduled

    d = get_design()
    sched = d.schedule_vector()
    for q in (50.0, 101.6, 150.0, 300.0, 500.0, 700.0):
        got = [float(ca.DM(v)) for v in _scheduled(ca.DM(sched), q)]
        want = d.gains_at(q)
        assert np.allclose(got, [want[k] for k in GAIN_NAMES], rtol=1e-12, atol=1e-12)


def test_windup_turn_tracks_load_factor_and_bank():
    df = _fly(Manoeuvre("windup", start_s=2.0, amplitude=3.0, duration_s=20.0),
              duration_s=22.0, vt_fps=800.0, alt_ft=5000.0)
    late = df.loc[12.0:21.9]
    assert (late.nz_g - late.pilot_nz_g).abs().mean() < 0.15
    assert (late.phi_deg - late.pilot_phi_deg).abs().max() < 4.0
    assert late.pilot_nz_g.iloc[-1] == pytest.approx(3.0, abs=0.02)
