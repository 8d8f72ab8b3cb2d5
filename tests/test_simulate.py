import numpy as np
import pytest

from models.f16 import F16Model
from toolbox.errors import InputError
from toolbox.fdi.thesis.faults import ActuatorFault, code_faults
from toolbox.flight.simulate import Schedule, Simulator, get_simulator, simulate, simulate_batch
from toolbox.flight.trim import trim


@pytest.fixture(scope="module")
def op():
    return trim(500.0, 15000.0)


def test_stays_at_trim_without_input(op):
    r = simulate(op, 30.0, 0.01)
    drift = np.abs(r.z[:, 1:] - r.z[0, 1:]).max()
    assert drift < 1e-6
    # the only motion is steady flight north
    assert r.z[-1, 0] == pytest.approx(500.0 * 30.0 * np.cos(0.0), rel=1e-9)


def test_rk4_and_cvodes_agree_on_a_doublet(op):
    u = Schedule.doublet(channel=1, amplitude=1.0, start_s=1.0, width_s=1.0)
    a = simulate(op, 10.0, 0.01, inputs=u, method="rk4")
    b = simulate(op, 10.0, 0.01, inputs=u, method="cvodes")
    scale = np.maximum(1.0, np.abs(a.z).max(axis=0))
    assert np.max(np.abs(a.z - b.z) / scale) < 1e-5
    # the doublet really moved the aircraft
    assert np.ptp(a.y[:, 10]) > 0.02


def test_result_frame_has_all_outputs_and_actuators(op):
    r = simulate(op, 1.0, 0.01)
    df = r.to_pandas()
    assert df.index.name == "time_s" and len(df) == 101
    for c in ("npos_ft", "alt_ft", "phi_deg", "alpha_deg", "q_dps", "nz_g", "mach", "qbar_psf",
              "ps_psf", "thrust_lbf", "elevator_deg", "aileron_deg", "rudder_deg"):
        assert c in df.columns
    assert df["alpha_deg"].iloc[0] == pytest.approx(4.4655, abs=5e-5)
    fig = r.plot(["alpha_deg", "elevator_deg"])
    assert fig.axes[-1].get_xlabel() == "time (s)"


def test_actuator_limits_rate_and_faults(op):
    # a large step command: the elevator moves at its 60 deg/s rate limit and stops at -25
    u = Schedule((0.5,), ((0.0, -40.0, 0.0, 0.0),))
    r = simulate(op, 2.0, 0.01, inputs=u, check_envelope=False)
    el = r.surfaces[:, 1]
    rate = np.diff(el) / 0.01
    assert rate.min() == pytest.approx(-60.0, rel=1e-6)
    assert el.min() == pytest.approx(-25.0, abs=1e-9)
    # lock-in-place at 90 % of the limit from 1 s
    r = simulate(op, 3.0, 0.01, faults=[ActuatorFault("aileron", "lock", 1.0)], check_envelope=False)
    assert r.surfaces[-1, 2] == pytest.approx(0.9 * 21.5, abs=1e-6)
    assert np.all(r.surfaces[:100, 2] == pytest.approx(0.0, abs=1e-12))
    # loss of effectiveness halves the elevator the aircraft sees
    r = simulate(op, 1.0, 0.01, faults=[ActuatorFault("elevator", "loe", 0.5, 0.5)], check_envelope=False)
    assert r.surfaces[-1, 1] == pytest.approx(0.5 * op.u[1], rel=1e-6)
    # hard-over to the lower limit, float to zero
    r = simulate(op, 2.0, 0.01, faults=[ActuatorFault("rudder", "hardover", 0.0, -1)], check_envelope=False)
    assert r.surfaces[-1, 3] == pytest.approx(-30.0)
    r = simulate(op, 2.0, 0.01, faults=[ActuatorFault("elevator", "float", 0.0)], check_envelope=False)
    assert r.surfaces[-1, 1] == pytest.approx(0.0, abs=1e-9)


def test_batch_equals_single_runs_for_any_split(op):
    rng = np.random.default_rng(7)
    off = rng.normal(0.0, 0.2, (5, 300, 4))
    flt = [code_faults("F4", onset_s=1.0)] * 2 + [()] * 3
    a = simulate_batch(op, 3.0, offsets=off, faults=flt, block=2)
    b = simulate_batch(op, 3.0, offsets=off, faults=flt, block=5, workers=2)
    np.testing.assert_array_equal(a, b)
    single = simulate(op, 3.0, offsets=off[1], faults=flt[1])
    np.testing.assert_allclose(a[1], single.z, rtol=0, atol=1e-12)


def test_interpreted_fallback_matches_compiled(op):
    from toolbox.codegen import compiler

    interp = Simulator(op.model, compiled=False)
    assert not interp.compiled
    assert get_simulator(op.model).compiled == (compiler() is not None)
    cmd = np.tile(op.u, (120, 1))
    cmd[20:60, 1] += 1.0
    a = get_simulator(op.model).states(op.z, cmd)
    b = interp.states(op.z, cmd)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)


def test_actuators_off_feeds_commands_through():
    op = trim(500.0, 15000.0, model=F16Model(actuators=False))
    u = Schedule((0.5,), ((0.0, 1.0, 0.0, 0.0),))
    r = simulate(op, 1.0, 0.01, inputs=u)
    assert r.surfaces[60, 1] == pytest.approx(op.u[1] + 1.0)
    assert r.z.shape[1] == 12


def test_simulation_errors(op):
    with pytest.raises(InputError, match="duration"):
        simulate(op, -1.0)
    with pytest.raises(InputError, match="whole number"):
        simulate(op, 1.005, 0.01)
    with pytest.raises(InputError, match="split it into shorter runs"):
        simulate(op, 1e7, 0.01)
    with pytest.raises(InputError, match="offsets"):
        simulate(op, 1.0, offsets=np.zeros((3, 4)))
    with pytest.raises(InputError, match="strictly increasing"):
        Schedule((1.0, 1.0), ((0, 0, 0, 0), (0, 0, 0, 0)))
    with pytest.raises(InputError, match="method"):
        Simulator(op.model, method="euler")
    with pytest.raises(InputError, match="fault type"):
        ActuatorFault("elevator", "jam")
    with pytest.raises(InputError, match="code"):
        code_faults("F9")
    with pytest.raises(InputError, match="outside its limits"):
        simulate(op, 1.0, faults=[ActuatorFault("elevator", "lock", 0.0, 40.0)])


def test_unwritable_cache_falls_back_to_interpreted(monkeypatch, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("FAULTCAST_CACHE", str(blocker / "cache"))
    with pytest.warns(UserWarning, match="interpreted"):
        sim = Simulator(F16Model(), compiled=True)
    assert not sim.compiled
