import numpy as np
import pytest

from models.f16 import F16Model, F16Parameters
from models.f16.parameters import RAD2DEG
from toolbox.errors import InputError, TrimError
from toolbox.flight.trim import trim


def test_source_operating_point():
    op = trim(500.0, 15000.0)
    s = op.summary()
    assert s["thrust_lbf"] == pytest.approx(2120.6214, abs=5e-4)
    assert s["elevator_deg"] == pytest.approx(-2.4607, abs=5e-5)
    assert s["alpha_deg"] == pytest.approx(4.4655, abs=5e-5)
    assert s["theta_deg"] == pytest.approx(4.4655, abs=5e-5)
    assert abs(s["aileron_deg"]) < 1e-8 and abs(s["rudder_deg"]) < 1e-8
    assert s["mach"] == pytest.approx(0.47339, abs=5e-6)
    assert s["qbar_psf"] == pytest.approx(187.319, abs=5e-4)
    assert s["ps_psf"] == pytest.approx(1193.19, abs=5e-3)
    assert s["nx_g"] == pytest.approx(0.07786, abs=5e-6)
    assert s["nz_g"] == pytest.approx(0.99696, abs=5e-6)
    assert op.xdot_norm < 1e-8
    x0, u0 = op
    assert x0.shape == (12,) and u0.shape == (4,)
    # all state derivatives but the northward motion vanish
    xd = op.model.xdot(x0, u0)
    assert np.abs(xd[1:]).max() < 1e-8 and xd[0] == pytest.approx(500.0 * np.cos(0.0))


def test_source_point_at_reference_cg():
    op = trim(500.0, 15000.0, model=F16Model(F16Parameters(xcg=0.35)))
    s = op.summary()
    assert s["thrust_lbf"] == pytest.approx(1932.6, abs=0.1)  # "near 1932.6"
    assert s["elevator_deg"] == pytest.approx(-0.584, abs=5e-4)
    assert s["alpha_deg"] == pytest.approx(4.2416, abs=5e-5)


def test_stevens_lewis_table_3_6_3_row():
    m = F16Model(F16Parameters(xcg=0.35, heng_slugft2_s=160.0), engine="stevens-lewis")
    op = trim(502.0, 0.0, model=m)
    s = op.summary()
    assert s["throttle"] == pytest.approx(0.1385, abs=5e-5)
    assert s["elevator_deg"] == pytest.approx(-0.7588, abs=5e-5)
    assert op.x[7] == pytest.approx(0.03691, abs=5e-6)
    assert abs(s["beta_deg"]) < 1e-6 and abs(s["aileron_deg"]) < 1e-6
    assert op.xdot_norm < 1e-8


@pytest.mark.parametrize("kw", [dict(gamma_deg=5.0), dict(turn_rate_dps=10.0),
                                dict(pull_up_dps=5.0)])
def test_other_trim_conditions(kw):
    m = F16Model(F16Parameters(xcg=0.35), engine="stevens-lewis")
    op = trim(502.0, 0.0, model=m, **kw)
    assert op.xdot_norm < 1e-8
    x, u = op
    xd = m.xdot(x, u)
    if "gamma_deg" in kw:
        assert xd[2] == pytest.approx(502.0 * np.sin(np.radians(5.0)), rel=1e-9)
        assert x[4] - x[7] == pytest.approx(np.radians(5.0), abs=1e-6)  # theta = alpha + gamma
    if "turn_rate_dps" in kw:
        assert xd[5] * RAD2DEG == pytest.approx(10.0, rel=1e-9)
        assert op.y[13] == pytest.approx(0.0, abs=1e-9)  # coordinated: no lateral force
        assert x[3] * RAD2DEG > 30  # banked into the turn
    if "pull_up_dps" in kw:
        assert x[10] * RAD2DEG == pytest.approx(5.0)
        assert op.y[14] > 1.0  # more than 1 g
    assert np.abs(xd[6:12]).max() < 1e-8


def test_second_flight_condition_and_repeatability():
    op1 = trim(700.0, 5000.0)
    op2 = trim(700.0, 5000.0)
    assert op1.xdot_norm < 1e-8
    np.testing.assert_array_equal(op1.u, op2.u)


def test_untrimmable_conditions_name_the_binding_limit():
    with pytest.raises(TrimError, match=r"alpha \(table range .*would need 69\.\d+ deg"):
        trim(150.0, 30000.0)  # below stall speed
    with pytest.raises(TrimError, match=r"binding limit: thrust .*would need 2\.42\d*e\+04 lbf"):
        trim(900.0, 0.0, gamma_deg=60.0)  # beyond the thrust limit
    with pytest.raises(TrimError, match=r"binding limit: throttle \(0\.\.1\) would need 1\.2\d+, above"):
        trim(900.0, 40000.0, gamma_deg=30.0, model=F16Model(engine="stevens-lewis"))
    with pytest.raises(InputError, match="alt_ft"):
        trim(500.0, 60000.0)
    with pytest.raises(InputError, match="vt_fps"):
        trim(-1.0, 0.0)
    with pytest.raises(InputError, match="turn or a pull-up"):
        trim(500.0, 0.0, turn_rate_dps=5.0, pull_up_dps=5.0)


@pytest.mark.parametrize("xcg, throttle, elevator_deg, alpha_rad", [
    (0.30, 0.1485, -1.931, 0.03936),
    (0.38, 0.1325, -0.05590, 0.03544),
])
def test_table_3_6_3_other_cg_rows(xcg, throttle, elevator_deg, alpha_rad):
    # further rows of Stevens & Lewis Table 3.6-3 (502 ft/s, sea level, wings level)
    op = trim(502.0, 0.0, model=F16Model(F16Parameters(xcg=xcg), engine="stevens-lewis"))
    s = op.summary()
    assert s["throttle"] == pytest.approx(throttle, abs=5e-5)
    assert s["elevator_deg"] == pytest.approx(elevator_deg, abs=5e-4)
    assert op.x[7] == pytest.approx(alpha_rad, abs=5e-6)


def test_table_3_6_3_coordinated_turn_row():
    # Table 3.6-3's coordinated turn: 502 ft/s, sea level, xcg 0.30, psi_dot 0.3 rad/s
    m = F16Model(F16Parameters(xcg=0.30), engine="stevens-lewis")
    op = trim(502.0, 0.0, turn_rate_dps=np.degrees(0.3), model=m)
    s = op.summary()
    assert s["throttle"] == pytest.approx(0.8499, abs=5e-5)
    assert s["elevator_deg"] == pytest.approx(-6.256, abs=5e-4)
    assert s["aileron_deg"] == pytest.approx(0.09891, abs=5e-5)
    assert s["rudder_deg"] == pytest.approx(-0.4218, abs=5e-5)
    assert op.x[[7, 3, 4]] == pytest.approx([0.2485, 1.367, 0.05185], abs=5e-4)
