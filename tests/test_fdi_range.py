"""Detectors on the flight test range: `fdi detect/study --scenario`."""
import json

import numpy as np
import pytest

from toolbox.cli import main
from toolbox.fdi.thesis.pipeline import FDIConfig
from toolbox.fdi.thesis.range_runs import detect_on_range, range_summary
from toolbox.flight.scenario import load_scenario


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_detect_on_a_jam_scenario(capsys):
    rc, out, _ = run(capsys, "fdi", "detect", "--scenario", "elevator_jam", "--residual", "ekf",
                     "--false-alarms-per-hour", "0.1", "--json")
    d = json.loads(out)
    assert rc == 0
    assert d["scenario"] == "elevator jam" and d["residual"] == "ekf" and d["onset_s"] == 12.0
    # the command reports the library's run of the same scenario and seed, field by field
    rcfg, seed = load_scenario("elevator_jam")
    row = detect_on_range(rcfg, FDIConfig(false_alarms_per_hour=0.1), d["seed"], 1,
                          residual="ekf").iloc[0]
    assert d["seed"] == seed
    for k in ("detected", "early_alarm", "false_alarm_episodes", "detection_time_s", "delay_s"):
        assert d[k] == row[k], k
    # the EKF is designed on the nominal aircraft (no turbulence, sensor errors or FCS):
    # on the range it alarms before the onset, and that alarm runs into the fault
    assert d["early_alarm"] is True and d["false_alarm_episodes"] >= 1
    assert d["detection_time_s"] == d["onset_s"] + d["delay_s"]


def test_range_runs_do_not_depend_on_workers():
    rcfg, seed = load_scenario("elevator_jam")
    cfg = FDIConfig(false_alarms_per_hour=1.0)
    a = detect_on_range(rcfg, cfg, seed, 2, residual="kalman", workers=1)
    b = detect_on_range(rcfg, cfg, seed, 2, residual="kalman", workers=2)
    assert a.equals(b)
    s = range_summary(a)
    assert s["runs"] == 2 and s["fault_free_hours"] == pytest.approx(2 * 12.0 / 3600)
    # the summary is of these runs: detections, false alarms and their rate per hour
    assert s["detection_rate"] == a["detected"].mean()
    assert s["false_alarms"] == int(a["false_alarm_episodes"].sum())
    assert s["false_alarms_per_hour"] == pytest.approx(s["false_alarms"] / s["fault_free_hours"])
    assert s["false_alarms_per_hour_upper95"] > s["false_alarms_per_hour"]


@pytest.mark.parametrize("argv, message", [
    (["detect", "--residual", "ekf", "--fault", "F1"], "--residual ekf runs on the range"),
    (["detect", "--scenario", "elevator_jam", "--fault", "F1"], "--scenario sets the failures"),
    (["detect", "--scenario", "elevator_jam", "--residual", "open-loop"], "no meaning on the closed-loop range"),
    (["detect", "--scenario", "no_such_scenario"], "no such file"),
    (["detect"], "--fault is required"),
    (["study", "--scenario", "elevator_jam"], "--runs is required"),
])
def test_bad_range_flags(capsys, argv, message):
    rc, _, err = run(capsys, "fdi", *argv)
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1
