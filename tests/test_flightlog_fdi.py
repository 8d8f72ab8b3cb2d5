"""Detectors on flight logs: calibrate (fault-free logs only), detect, benchmark, and the
command line's refusals (one line, exit 2, nothing written)."""
import json

import numpy as np
import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.errors import DataError
from toolbox.fdi.benchmark.knowledge import CalibrationError
from toolbox.flightlog.fdi import (DEFAULT_LOG_DESIGN, benchmark_logs, calibrate_logs,
                                   design_columns, detect_log, load_calibration, logs_batch,
                                   save_calibration)
from toolbox.flightlog.format import read_log

SCEN = """name = "t"
duration_s = 6
seed = 3
[turbulence]
severity = "light"
"""
JAM = SCEN + """[[fault.actuator]]
kind = "jam"
surfaces = ["elevator"]
onset_s = 3.0
offset_deg = 2.0
"""


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    (d / "free.toml").write_text(SCEN)
    (d / "jam.toml").write_text(JAM)
    free = d / "free"
    free.mkdir()
    for s in (1, 2):
        assert main(["fly", str(d / "free.toml"), "--seed", str(s),
                     "--save", str(free / f"f{s}.csv")]) == 0
    assert main(["fly", str(d / "jam.toml"), "--seed", "7", "--save", str(d / "jam.csv")]) == 0
    return d


def test_design_columns_follow_its_sensors():
    from toolbox.fdi.benchmark.design import make_design

    assert design_columns(make_design("ekf")) == (
        "p_dps", "q_dps", "r_dps", "phi_deg", "theta_deg", "psi_deg", "throttle",
        "elevator_cmd_deg", "aileron_cmd_deg", "rudder_cmd_deg")
    assert "elevator_deg" in design_columns(make_design("monitor"))
    assert not make_design(DEFAULT_LOG_DESIGN).uses_surface_positions


def test_logs_become_a_run_batch_in_model_units(logs):
    log = read_log(logs / "free" / "f1.csv")
    cal = calibrate_logs([log], "monitor")
    b = logs_batch([log], cal.knowledge)
    assert b.measurements.shape == (1, 600, 16) and b.valid_steps[0] == 600
    assert np.allclose(b.measurements[0, :, 6], np.radians(log.signals["alpha_deg"]))
    assert abs(cal.knowledge.vt_fps - np.mean(log.signals["vt_fps"])) < 1e-9
    assert cal.trim["alpha_deg"] == pytest.approx(4.46, abs=0.2)   # the mean measured vt


def test_calibration_refuses_a_faulted_log(logs, tmp_path, capsys):
    with pytest.raises(CalibrationError, match="labelled 'elevator:jam'"):
        calibrate_logs([read_log(logs / "free" / "f1.csv"), read_log(logs / "jam.csv")],
                       "monitor")
    out = tmp_path / "cal"
    assert main(["fdi", "calibrate", "--logs", str(logs / "free"), str(logs / "jam.csv"),
                 "--design", "monitor", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "jam.csv is labelled 'elevator:jam'" in err[0]
    assert not out.exists()


def test_calibrate_detect_and_benchmark_through_the_command_line(logs, tmp_path, capsys):
    cal = tmp_path / "cal"
    assert main(["fdi", "calibrate", "--logs", str(logs / "free"), "--design", "monitor",
                 "--out", str(cal), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["design"] == "monitor" and len(js["logs"]) == 2
    assert all(len(l["fingerprint"]) == 64 for l in js["logs"])
    assert sorted(p.name for p in cal.iterdir()) == ["calibration.json", "design.pkl",
                                                     "knowledge.pkl"]
    stats = tmp_path / "stats.csv"
    assert main(["fdi", "detect", "--log", str(logs / "jam.csv"), "--calibration", str(cal),
                 "--save", str(stats), "--json"]) == 0
    det = json.loads(capsys.readouterr().out)
    assert det["alarms"] >= 1 and 3.0 <= det["first_alarm_s"] < 4.0
    assert det["isolated"] == "elevator:jam" and det["score"]["detected"]
    assert det["interval"][0] <= det["estimate"] <= det["interval"][1]
    frame = pd.read_csv(stats)
    assert len(frame) == 600 and frame["alarms_started"].iloc[-1] == det["alarms"]
    assert main(["fdi", "benchmark", "--logs", str(logs / "free"), str(logs / "jam.csv"),
                 "--calibration", str(cal), "--json"]) == 0
    bm = json.loads(capsys.readouterr().out)
    row = bm["designs"]["monitor"]
    assert bm["runs"] == 3 and row["uses_surface_positions"] is True
    assert row["detection_rate"] == 1.0 and bm["flight_hours"] == pytest.approx(
        (6 + 6 + 3) / 3600.0)


def test_detection_on_a_log_imports_no_scipy_statistics(logs, tmp_path):
    """``fdi detect --log`` with the monitor's and the EKF's calibrations, as a new
    process: neither SciPy's statistics nor its signal processing is imported (they
    cost a detection most of a second), and the verdict is the in-process one."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    free = [read_log(p) for p in sorted((logs / "free").iterdir())]
    for name in ("monitor", "ekf"):
        cal = tmp_path / name
        save_calibration(calibrate_logs(free, name), str(cal))
        code = (f"import sys, json; sys.path.insert(0, {str(root)!r})\n"
                "from toolbox.cli import main\n"
                f"rc = main(['fdi', 'detect', '--log', {str(logs / 'jam.csv')!r}, "
                f"'--calibration', {str(cal)!r}, '--json'])\n"
                "print(json.dumps({'rc': rc, 'mods': sorted(sys.modules)}))\n")
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           cwd=root, timeout=600)
        lines = r.stdout.strip().splitlines()
        det, js = json.loads(lines[-2]), json.loads(lines[-1])
        assert js["rc"] == 0, r.stderr
        heavy = {"scipy.stats", "scipy.signal", "scipy.optimize", "control"} & set(js["mods"])
        assert not heavy, (name, sorted(heavy))
        ref, _ = detect_log(read_log(logs / "jam.csv"), load_calibration(str(cal)))
        assert det["alarm_starts_s"] == ref["alarm_starts_s"] and det["isolated"] == ref["isolated"]


def test_a_calibration_from_other_columns_is_refused(logs, tmp_path, capsys):
    """Calibrated with the surface positions, a log without them is refused naming the
    first missing column; so is calibrating on logs without a column the design reads."""
    cal = tmp_path / "cal"
    assert main(["fdi", "calibrate", "--logs", str(logs / "free"), "--design", "monitor",
                 "--out", str(cal)]) == 0
    capsys.readouterr()
    f = pd.read_csv(logs / "jam.csv").drop(columns=["elevator_deg", "rudder_deg"])
    f.to_csv(tmp_path / "nopos.csv", index=False)
    stats = tmp_path / "s.csv"
    assert main(["fdi", "detect", "--log", str(tmp_path / "nopos.csv"), "--calibration",
                 str(cal), "--save", str(stats)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no elevator_deg column" in err[0] and not stats.exists()
    out = tmp_path / "cal2"
    f = pd.read_csv(logs / "free" / "f1.csv").drop(columns=["elevator_deg"])
    f.to_csv(tmp_path / "nopos.csv", index=False)
    assert main(["fdi", "calibrate", "--logs", str(tmp_path / "nopos.csv"), "--design",
                 "monitor", "--out", str(out)]) == 2
    assert "has no elevator_deg column" in capsys.readouterr().err and not out.exists()


def test_a_tampered_calibration_is_refused(logs, tmp_path):
    cal = calibrate_logs([read_log(logs / "free" / "f1.csv")], "monitor")
    save_calibration(cal, str(tmp_path / "cal"))
    (tmp_path / "cal" / "design.pkl").write_bytes(b"not the design")
    with pytest.raises(DataError, match="does not match its fingerprint"):
        load_calibration(str(tmp_path / "cal"))


def test_a_calibration_of_another_format_is_one_line(logs, tmp_path, capsys):
    import json

    cal = calibrate_logs([read_log(logs / "free" / "f1.csv")], "monitor")
    save_calibration(cal, str(tmp_path / "cal"))
    f = tmp_path / "cal" / "calibration.json"
    s = json.loads(f.read_text())
    s["format"] = 2                 # a folder written before the knowledge held a model
    f.write_text(json.dumps(s))
    with pytest.raises(DataError, match="has format 2; this faultcast reads format 4"):
        load_calibration(str(tmp_path / "cal"))
    assert main(["fdi", "detect", "--log", str(logs / "jam.csv"), "--calibration",
                 str(tmp_path / "cal")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run 'faultcast fdi calibrate' again" in err[0]


@pytest.mark.slow
def test_an_ekf_calibration_loads_without_preparing_again(logs, tmp_path, monkeypatch):
    """The EKF design (CasADi Functions, a python-control model in a cache) is stored
    whole: loading it prepares nothing and gives the same verdicts as the design that
    was calibrated."""
    from toolbox.fdi.designs.baselines import EKFDesign

    cal = calibrate_logs([read_log(logs / "free" / "f1.csv")], "ekf")
    files = save_calibration(cal, str(tmp_path / "cal"))
    assert "design" in files
    monkeypatch.setattr(EKFDesign, "prepare", lambda self, kn: pytest.fail("prepared again"))
    back = load_calibration(str(tmp_path / "cal"))
    log = read_log(logs / "jam.csv")
    a, fa = detect_log(log, cal)
    b, fb = detect_log(log, back)
    for k in ("alarms", "alarm_starts_s", "isolated"):
        assert a[k] == b[k]
    pd.testing.assert_frame_equal(fa, fb)
    # loading and detecting in a new process needs no python-control (seconds to import)
    import subprocess
    import sys

    code = ("import sys; from toolbox.flightlog.fdi import load_calibration, detect_log; "
            "from toolbox.flightlog.format import read_log; "
            f"c = load_calibration({str(tmp_path / 'cal')!r}); "
            f"detect_log(read_log({str(logs / 'jam.csv')!r}), c); "
            "print('control' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_benchmark_needs_labelled_logs(logs, tmp_path):
    f = pd.read_csv(logs / "free" / "f1.csv").drop(columns=["fault_onset_s", "fault_kind",
                                                            "fault_target", "fault_size",
                                                            "fault_value"])
    cal = calibrate_logs([read_log(f)], "monitor")
    with pytest.raises(DataError, match="has no label columns"):
        benchmark_logs([read_log(f)], cal)


def test_the_python_api_takes_a_dataframe(logs):
    f = pd.read_csv(logs / "free" / "f1.csv")
    cal = calibrate_logs([read_log(f)], "monitor")
    res, frame = detect_log(read_log(pd.read_csv(logs / "jam.csv")), cal)
    assert res["isolated"] == "elevator:jam" and len(frame) == 600


@pytest.mark.parametrize("case", ["misnamed", "unit", "time", "nan", "inf", "text", "empty",
                                  "folder"])
def test_every_bad_log_is_one_line_exit_2_nothing_written(logs, tmp_path, capsys, case):
    f = pd.read_csv(logs / "free" / "f1.csv")
    bad = tmp_path / "bad.csv"
    if case == "misnamed":
        f = f.rename(columns={"q_dps": "Q_dps"})
        needle = "'Q_dps' is misnamed"
    elif case == "unit":
        f = f.rename(columns={"vt_fps": "vt"})
        needle = "vt is logged as vt_fps"
    elif case == "time":
        f.loc[10, "time_s"] = 0.05
        needle = "line 12: time_s does not increase"
    elif case in ("nan", "inf", "text"):
        f = f.astype({"r_dps": object})
        f.loc[20, "r_dps"] = {"nan": np.nan, "inf": np.inf, "text": "n/a"}[case]
        needle = "line 22: r_dps is not a finite number"
    elif case == "empty":
        needle = "is empty"
    else:
        bad = tmp_path / "nologs"
        bad.mkdir()
        needle = "has no logs"
    if case == "empty":
        bad.write_text("")
    elif case != "folder":
        f.to_csv(bad, index=False)
    out = tmp_path / "cal"
    assert main(["fdi", "calibrate", "--logs", str(bad), "--design", "monitor",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not out.exists()
