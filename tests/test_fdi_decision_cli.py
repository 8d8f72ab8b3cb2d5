"""`fdi detect --decision chi2|cusum|glr --false-alarms-per-hour`: thresholds from the
budget (as toolbox.fdi.decision.rules computes them), detection through the same pipeline, and
one-line errors."""
import json

import numpy as np
import pytest

from toolbox.cli import main
from toolbox.fdi.decision.rules import Decision
from toolbox.fdi.thesis.pipeline import FDIConfig, detect_residuals
from toolbox.errors import InputError


@pytest.mark.parametrize("rule", ["chi2", "cusum", "glr"])
def test_detect_with_a_budget(capsys, rule):
    rc = main(["fdi", "detect", "--fault", "F2", "--residual", "kalman", "--duration", "10",
               "--decision", rule, "--false-alarms-per-hour", "0.1", "--seed", "5", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert d["decision"] == rule and d["false_alarms_per_hour"] == 0.1
    expected = Decision(rule, 0.1, 0.1, 5).threshold(6)
    assert d["threshold"] == pytest.approx(expected, rel=1e-9)
    assert d["detected"] is True and 0 < d["delay_s"] <= 0.5
    assert d["isolated_as"] == "F2"


@pytest.mark.parametrize("argv, message", [
    (["--decision", "cusum"], "--decision cusum needs --false-alarms-per-hour"),
    (["--false-alarms-per-hour", "0"], "--false-alarms-per-hour must be positive"),
    (["--decision", "sprt"], "invalid choice"),
])
def test_bad_decision_flags(capsys, argv, message):
    rc = main(["fdi", "detect", "--fault", "F1", *argv])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1


def test_pipeline_rules_share_the_detection_result():
    rng = np.random.default_rng(11)
    z = rng.standard_normal((400, 6))
    z[300:, 2] += 3.0                                   # a step in one channel at sample 300
    for rule in ("chi2", "cusum", "glr"):
        cfg = FDIConfig(decision=rule, false_alarms_per_hour=1.0)
        det = detect_residuals(cfg, z, np.eye(6))
        assert det.detected and 300 <= det.detection_index <= 306, rule
        assert det.detection_time_s == pytest.approx(0.1 + 0.1 * det.detection_index)
    with pytest.raises(InputError, match="needs a false-alarm budget"):
        FDIConfig(decision="glr")
    with pytest.raises(InputError, match="positive number per hour"):
        FDIConfig(false_alarms_per_hour=-1.0)


def test_fdi_detect_on_the_hifi_aircraft(capsys):
    """--aero hifi reaches the FDI plant (it is not silently the lo-fi one)."""
    outs = {}
    for aero in ("lofi", "hifi"):
        rc = main(["fdi", "detect", "--fault", "F1", "--aero", aero, "--duration", "10",
                   "--seed", "2", "--json"])
        outs[aero] = json.loads(capsys.readouterr().out)
        assert rc == 0 and outs[aero]["aero"] == aero and outs[aero]["detected"] is True
    assert outs["lofi"]["surface_noise_std_deg"] != outs["hifi"]["surface_noise_std_deg"]
