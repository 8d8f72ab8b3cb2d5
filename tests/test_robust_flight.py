"""Flights: runs that leave the data, CVODES failures, large inputs files,
and the small refusals (channels, descents, actuator modes, flag names)."""
import numpy as np
import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.cli.flight import read_inputs_csv
from toolbox.errors import InputError, SimulationError
from toolbox.flight.linearize import linearize, modes
from toolbox.flight.simulate import Schedule, Simulator, simulate
from toolbox.flight.trim import FlightCondition, trim


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def op():
    return trim(500.0, 15000.0)


@pytest.fixture
def full_csv(tmp_path):
    p = tmp_path / "full.csv"
    p.write_text("time_s,elevator_deg\n0,0\n1,25\n")
    return p


@pytest.mark.parametrize("method", ["rk4", "cvodes"])
def test_leaving_the_data_is_exit_2_naming_time_variable_and_limit(capsys, tmp_path, full_csv,
                                                                   method):
    out = tmp_path / "o.csv"
    rc, so, err = run(capsys, "simulate", "--duration", "30", "--inputs", str(full_csv),
                      "--method", method, "--save", str(out), "--envelope", "strict")
    assert rc == 2 and so == "" and err.count("\n") == 1
    assert "alpha" in err and "t = 1.71 s" in err and "-10 deg" in err
    assert not out.exists()


def test_divergence_is_named_not_returned_as_nan(op):
    sim = Simulator(op.model, "rk4")
    z = np.tile(op.z, (4, 1))
    z[2:, 6] = np.nan
    from toolbox.flight.validity import run_violation

    msg = run_violation(op.model, np.arange(4) * 0.01, z)
    assert "vt" in msg and "t = 0.02 s" in msg and "not finite" in msg
    assert sim.method == "rk4"


def test_cvodes_failure_is_one_line_without_casadi_dumps(op, capfd):
    sim = Simulator(op.model, "cvodes")
    sim._cv_opts = dict(sim._cv_opts, max_num_steps=2)
    cmd = np.tile(op.u, (20, 1))
    with pytest.raises(SimulationError) as info:
        sim.states(op.z, cmd, dt_s=0.05)
    msg = str(info.value)
    assert "\n" not in msg and "CVODES failed" in msg
    printed = capfd.readouterr()
    assert "Input 0" not in printed.out + printed.err


def test_large_inputs_file_is_thinned_to_the_samples(op, tmp_path, monkeypatch):
    import toolbox.cli.flight as cli_flight

    monkeypatch.setattr(cli_flight, "INPUT_CHUNK_ROWS", 7_777)   # many chunks, odd edges
    n = 100_000
    t = np.arange(n) * 3e-5                      # 3 s of rows at 30 microseconds
    e = np.where(t > 1.0, 1.0, 0.0) + np.where(t > 2.0, -2.0, 0.0)
    big = tmp_path / "big.csv"
    pd.DataFrame({"time_s": t, "elevator_deg": e}).to_csv(big, index=False, float_format="%.9g")
    sched = read_inputs_csv(str(big), duration_s=3.0, dt_s=0.01)
    assert len(sched.time_s) <= 301               # at most one row per sample
    full = read_inputs_csv(str(big))              # every row (no run given)
    assert len(full.time_s) == n
    grid = np.arange(300) * 0.01
    np.testing.assert_array_equal(sched.sample(grid), full.sample(grid))
    a = simulate(op, 3.0, 0.01, inputs=sched)
    b = simulate(op, 3.0, 0.01, inputs=full)
    np.testing.assert_array_equal(a.z, b.z)


def test_repeated_inputs_column_named_by_its_real_name(capsys, tmp_path):
    p = tmp_path / "dup.csv"
    p.write_text("time_s,elevator_deg,elevator_deg\n0,1,2\n")
    rc, _, err = run(capsys, "simulate", "--duration", "1", "--inputs", str(p), "--save",
                     str(tmp_path / "o.csv"))
    assert rc == 2 and "elevator_deg appears twice" in err and ".1" not in err


def test_row_numbers_are_file_lines(capsys, tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("time_s,elevator_deg\n0,1\n0.5,2,3\n")
    rc, _, err = run(capsys, "simulate", "--duration", "1", "--inputs", str(p), "--save",
                     str(tmp_path / "o.csv"))
    assert rc == 2 and "line 3: 3 fields, the header has 2" in err


def test_doublet_channel_checked():
    with pytest.raises(InputError, match="channel"):
        Schedule.doublet(channel=9)
    with pytest.raises(InputError, match="channel"):
        Schedule.doublet(channel=-1)
    assert np.asarray(Schedule.doublet(channel=3).offsets)[0, 3] == 1.0


def test_negative_gamma_is_a_descent(capsys):
    assert FlightCondition(gamma_deg=-30.0).kind == "steady descent"
    assert FlightCondition(gamma_deg=5.0).kind == "steady climb"
    rc, out, _ = run(capsys, "trim", "--gamma", "-3", "--json")
    assert rc == 0 and '"condition": "steady descent"' in out


def test_actuator_poles_labelled_actuator(op):
    m = modes(linearize(op, with_actuators=True))
    act = m[m["axis"] == "actuator"]
    assert sorted(act.index) == ["aileron actuator", "elevator actuator", "rudder actuator",
                                 "thrust actuator"]
    assert np.allclose(act.loc["elevator actuator", "real"], -20.2)
    assert list(m.index).count("altitude") == 1


@pytest.mark.parametrize("argv, flag, internal", [
    (["trim", "--vt", "-5"], "--vt", "vt_fps"),
    (["trim", "--xcg", "5"], "--xcg", "F16Parameters"),
    (["fdi", "detect", "--fault", "F1", "--vt", "0"], "--vt", "vt_fps"),
])
def test_messages_name_flags_not_internals(capsys, argv, flag, internal):
    rc, _, err = run(capsys, *argv)
    assert rc == 2 and flag in err and internal not in err
