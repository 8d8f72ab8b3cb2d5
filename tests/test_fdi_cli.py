"""`faultcast fdi detect` and `faultcast fdi study`: JSON keys, error exits, worker
independence. The calibration is cached per configuration and process, so the tests
share it (the first call costs a few seconds)."""
import json

import pytest

from toolbox.cli import main
from toolbox.cli.fdi import DETECT_KEYS


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_detect_json_keys_and_values(capsys):
    rc, out, err = run(capsys, "fdi", "detect", "--fault", "F1", "--onset", "5", "--seed", "1",
                       "--residual", "open-loop", "--json")
    assert rc == 0
    d = json.loads(out)
    assert set(DETECT_KEYS) <= set(d)
    assert d["fault"] == "F1" and d["type"] == "lock"
    assert d["detected"] is True
    assert 5.0 <= d["detection_time_s"] <= 5.5        # source Table 4: 5.2
    assert d["dof"] == 30 and d["threshold"] == pytest.approx(59.703, abs=1e-3)
    assert d["isolated_as"] == "F1"
    assert len(d["f_hat"]) == 3 and d["f_hat"][0] == pytest.approx(1.0, abs=0.5)


def test_detect_no_fault_and_kalman(capsys):
    rc, out, _ = run(capsys, "fdi", "detect", "--fault", "none", "--seed", "3", "--json")
    d = json.loads(out)
    assert rc == 0 and d["fault"] == "none" and d["type"] == "none"
    assert d["residual"] == "kalman" and d["onset_s"] is None and d["delay_s"] is None
    # a fault-free run of the thesis's plant: the Kalman innovations are white, so at
    # Pf = 0.001 this seed's run does not alarm
    assert d["detected"] is False and d["detection_time_s"] is None


def test_detect_text_and_csv(capsys, tmp_path):
    out_csv = tmp_path / "r.csv"
    rc, out, _ = run(capsys, "fdi", "detect", "--fault", "F3", "--onset", "7.33",
                     "--save", str(out_csv))
    assert rc == 0 and "detected at" in out and "isolated as" in out
    import pandas as pd

    df = pd.read_csv(out_csv)
    assert {"time_s", "phi_residual", "r_residual", "I_k", "threshold"} <= set(df.columns)
    assert len(df) == 300


@pytest.mark.parametrize("argv, text", [
    (["--fault", "F9"], "unknown fault code"),
    (["--fault", "F1", "--type", "stuck"], "unknown fault type"),
    (["--fault", "F1", "--onset", "31"], "not before the end"),
    (["--fault", "F1", "--onset", "-1"], "onset"),
    (["--fault", "F1", "--window", "400"], "longer than"),
    (["--fault", "F1", "--duration", "0.55"], "whole number"),
    (["--fault", "F1", "--magnitude", "2"], "fraction of the limit"),
    (["--fault", "F1", "--type", "loe", "--magnitude", "1.5"], "remaining gain"),
    (["--fault", "F1", "--vt", "100"], "binding limit"),
    (["--fault", "F1", "--pf", "1.5"], "--pf"),
    (["--fault", "F1", "--residual", "magic"], "invalid choice"),
    (["--fault", "F1", "--residual", "ekf"], "--residual ekf runs on the range"),
])
def test_detect_bad_arguments_exit_2_one_line(capsys, argv, text):
    rc, out, err = run(capsys, "fdi", "detect", *argv)
    assert rc == 2 and out == ""
    assert text in err and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_singular_covariance_exits_2(capsys):
    rc, out, err = run(capsys, "fdi", "detect", "--fault", "none", "--noise-std", "0",
                       "--meas-std", "0", "--duration", "5")
    assert rc == 2 and out == ""
    assert "singular" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv, text", [
    (["--runs", "0"], "must be >= 1"),
    (["--runs", "2", "--onset", "40"], "not before the end"),
    (["--runs", "2", "--workers", "0"], "--workers"),
    (["--runs", "2", "--faults", "F8"], "unknown fault code"),
])
def test_study_bad_arguments(capsys, argv, text):
    rc, out, err = run(capsys, "fdi", "study", *argv)
    assert rc == 2 and out == "" and text in err and len(err.strip().splitlines()) == 1


def test_study_json_shape_and_workers_independent(capsys):
    base = ["fdi", "study", "--runs", "2", "--faults", "F1", "F2", "F3", "--free-runs", "3",
            "--onset", "4.37", "--seed", "7", "--json", "--no-progress"]
    rc1, out1, _ = run(capsys, *base, "--workers", "1")
    rc2, out2, _ = run(capsys, *base, "--workers", "2")
    assert rc1 == 0 and rc2 == 0
    d1, d2 = json.loads(out1), json.loads(out2)
    assert d1 == d2
    assert set(d1) == {"faults", "false_alarms_per_hour", "runs"}
    assert d1["runs"] == 3 * 2 + 3
    assert set(d1["faults"]) == {"F1", "F2", "F3"}
    for v in d1["faults"].values():
        assert set(v) == {"type", "detection_rate", "median_delay_s", "max_delay_s",
                          "isolation_accuracy"}
        assert v["type"] == "lock" and v["detection_rate"] == 1.0
        assert 0.0 < v["median_delay_s"] <= 0.2
    assert d1["false_alarms_per_hour"] is not None and d1["false_alarms_per_hour"] >= 0


def test_study_several_types_keys(capsys):
    rc, out, _ = run(capsys, "fdi", "study", "--runs", "1", "--faults", "F2", "--type", "lock",
                     "float", "--free-runs", "0", "--workers", "1", "--json")
    d = json.loads(out)
    assert rc == 0 and set(d["faults"]) == {"F2/lock", "F2/float"}
    # the aileron trims at 0 deg here: floating it to 0 changes nothing
    assert d["faults"]["F2/float"]["detection_rate"] == 0.0
    assert d["false_alarms_per_hour"] is None


def test_fdi_without_command_shows_help(capsys):
    rc, out, err = run(capsys, "fdi")
    assert rc == 2 and out == "" and "detect" in err and "study" in err


def test_detect_in_a_climbing_turn(capsys):
    # fault studies trim any condition: a 3 deg climb in a 5 deg/s coordinated turn
    rc, out, _ = run(capsys, "fdi", "detect", "--fault", "F3", "--gamma", "3", "--turn-rate", "5",
                     "--json")
    d = json.loads(out)
    assert rc == 0 and d["detected"] and d["delay_s"] <= 0.3 and d["isolated_as"] != ""
