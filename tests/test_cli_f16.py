import json

import numpy as np
import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.cli.flight import TRIM_KEYS


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_trim_json(capsys):
    rc, out, err = run(capsys, "trim", "--vt", "500", "--alt", "15000", "--json")
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert set(TRIM_KEYS) <= set(d)
    assert d["thrust_lbf"] == pytest.approx(2120.6214, abs=5e-4)
    assert d["elevator_deg"] == pytest.approx(-2.4607, abs=5e-5)
    assert d["throttle"] is None and d["xdot_norm"] < 1e-8


def test_trim_stevens_lewis_engine(capsys):
    rc, out, _ = run(capsys, "trim", "--vt", "502", "--alt", "0", "--xcg", "0.35",
                     "--engine", "stevens-lewis", "--json")
    d = json.loads(out)
    assert rc == 0 and d["throttle"] == pytest.approx(0.1385, abs=5e-5)


def test_linearize_json(capsys):
    rc, out, _ = run(capsys, "linearize", "--json")
    d = json.loads(out)
    assert rc == 0 and len(d["states"]) == 12 and len(d["inputs"]) == 4
    A = np.array(d["A"])
    assert A.shape == (12, 12) and np.array(d["B"]).shape == (12, 4)
    assert np.array(d["C"]).shape == (18, 12) and np.array(d["D"]).shape == (18, 4)
    eig = np.array(d["eigenvalues"])
    np.testing.assert_allclose(np.sort_complex(eig[:, 0] + 1j * eig[:, 1]),
                               np.sort_complex(np.linalg.eigvals(A)), atol=1e-9)
    rc, out, _ = run(capsys, "linearize", "--with-actuators", "--json")
    assert len(json.loads(out)["states"]) == 16


def test_simulate_with_inputs_file(capsys, tmp_path):
    inp = tmp_path / "in.csv"
    inp.write_text("time_s,elevator_deg\n1.0,1.0\n2.0,-1.0\n3.0,0.0\n")
    out = tmp_path / "run.csv"
    rc, stdout, _ = run(capsys, "simulate", "--duration", "5", "--dt", "0.01",
                        "--inputs", str(inp), "--save", str(out), "--json")
    assert rc == 0 and json.loads(stdout)["rows"] == 501
    df = pd.read_csv(out)
    expected = ["time_s", "npos_ft", "epos_ft", "alt_ft", "phi_deg", "theta_deg", "psi_deg",
                "vt_fps", "alpha_deg", "beta_deg", "p_dps", "q_dps", "r_dps", "nx_g", "ny_g",
                "nz_g", "mach", "qbar_psf", "ps_psf", "thrust_lbf", "elevator_deg",
                "aileron_deg", "rudder_deg"]
    assert list(df.columns) == expected
    el = df.set_index("time_s")["elevator_deg"]
    assert el.loc[1.5] > el.loc[0.5] + 0.9  # the +1 deg step reached the surface


@pytest.mark.parametrize("argv, message", [
    (["trim", "--vt", "100"], "binding limit"),
    (["trim", "--vt", "abc"], "not a number"),
    (["trim", "--alt", "70000"], "--alt"),
    (["trim", "--engine", "rocket"], "invalid choice"),
    (["trim", "--turn-rate", "5", "--pull-up", "5"], "not both"),
    (["simulate", "--duration", "-3", "--save", "x.csv"], "duration"),
    (["simulate"], "required"),
])
def test_errors_exit_2_with_one_line(capsys, argv, message):
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == ""
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_bad_inputs_files_name_the_problem(capsys, tmp_path):
    cases = {
        "no_time.csv": ("elevator_deg\n1\n", "no time_s column"),
        "bad_col.csv": ("time_s,flaps_deg\n1,1\n", "unknown column"),
        "bad_val.csv": ("time_s,elevator_deg\n1,1\n2,abc\n", "line 3"),
        "unsorted.csv": ("time_s,elevator_deg\n2,1\n1,1\n", "increase"),
    }
    for name, (text, message) in cases.items():
        p = tmp_path / name
        p.write_text(text)
        out = tmp_path / "o.csv"
        rc, _, err = run(capsys, "simulate", "--duration", "1", "--inputs", str(p),
                         "--save", str(out))
        assert rc == 2 and message in err, (name, err)
        assert not out.exists()
    rc, _, err = run(capsys, "simulate", "--duration", "1", "--save",
                     str(tmp_path / "missing" / "o.csv"))
    assert rc == 2 and "does not exist" in err


def test_negative_numbers_in_e_notation_are_values(capsys):
    rc, out, _ = run(capsys, "trim", "--gamma", "-2.5e0", "--json")
    assert rc == 0 and json.loads(out)["theta_deg"] < json.loads(out)["alpha_deg"]
