"""`fdi thresholds`, `fdi detect` and `fdi analyse` at the edges: far budgets and tiny sample
times give the threshold or one line naming the limit; empty or unknown names are refused."""
import json
import time

import numpy as np
import pytest

from toolbox.cli import main
from toolbox.errors import InputError
from toolbox.fdi.decision.rules import Decision
from toolbox.fdi.decision.cusum import CUSUM_MAX_ARL_SAMPLES, cusum_arl, cusum_threshold


def _run(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_a_budget_of_1e_8_per_hour_gives_every_threshold(capsys):
    rc, out, err = _run(capsys, ["fdi", "thresholds", "--false-alarms-per-hour", "1e-8", "--json"])
    assert rc == 0, err
    rules = {r["rule"]: r["threshold"] for r in json.loads(out)["rules"]}
    assert set(rules) == {"chi2", "cusum", "glr"} and all(np.isfinite(v) for v in rules.values())
    # the CUSUM threshold meets the budget: ARL0 = 3600 / (1e-8 * 0.1) samples
    arl = cusum_arl(rules["cusum"], 6)
    assert arl == pytest.approx(3600 / (1e-8 * 0.1), rel=1e-3)


@pytest.mark.parametrize("argv, limit", [
    (["--false-alarms-per-hour", "1e-9"], "1e+13 samples"),
    (["--false-alarms-per-hour", "0.1", "--dt", "1e-9"], "1e+13 samples"),
    (["--false-alarms-per-hour", "1e-320", "--rule", "chi2"], "smallest probability per test"),
    (["--false-alarms-per-hour", "1e-320", "--rule", "glr"], "smallest probability per test"),
])
def test_beyond_the_limits_is_one_line_naming_it(capsys, argv, limit):
    rc, out, err = _run(capsys, ["fdi", "thresholds", *argv])
    assert rc == 2 and out == "" and limit in err and err.count("\n") == 1
    assert "internal error" not in err


def test_the_cusum_limit_states_the_smallest_budget():
    with pytest.raises(InputError, match="3.6e-09 false alarms per hour"):
        cusum_threshold(3600 / 1e-9, 0.1, 6)
    # just inside the limit: solved, and the chain still resolves it
    h, _ = cusum_threshold(CUSUM_MAX_ARL_SAMPLES * 0.1 * 0.99, 0.1, 6)
    assert cusum_arl(h, 6) == pytest.approx(CUSUM_MAX_ARL_SAMPLES * 0.99, rel=1e-2)


def test_detect_refuses_a_far_cusum_budget_before_simulating(capsys):
    t0 = time.monotonic()
    rc, out, err = _run(capsys, ["fdi", "detect", "--fault", "F1", "--decision", "cusum",
                                 "--false-alarms-per-hour", "1e-9"])
    assert rc == 2 and "1e+13 samples" in err and err.count("\n") == 1
    assert time.monotonic() - t0 < 5.0          # no calibration ran
    with pytest.raises(InputError, match="1e\\+13 samples"):
        Decision("cusum", 1e-9, 0.1, 5)


def test_a_rule_given_twice_is_printed_once_with_a_note(capsys):
    rc, out, err = _run(capsys, ["fdi", "thresholds", "--false-alarms-per-hour", "0.1",
                                 "--rule", "chi2", "chi2"])
    assert rc == 0 and len(out.strip().splitlines()) == 1 and out.lstrip().startswith("chi2")
    assert "once" in err and err.count("\n") == 1
    rc, _, err = _run(capsys, ["fdi", "thresholds", "--false-alarms-per-hour", "0.1", "--rule", ""])
    assert rc == 2 and "--rule" in err


@pytest.mark.parametrize("flag", ["--sensors", "--faults", "--candidates"])
def test_analyse_refuses_an_empty_list(capsys, flag):
    rc, out, err = _run(capsys, ["fdi", "analyse", flag, ""])
    assert rc == 2 and f"{flag} was given no names" in err


@pytest.mark.parametrize("costs, message", [
    ("nosuch=1", "unknown sensor(s) nosuch; the sensors are phi, theta"),
    ("phi=1", "already measured"),
])
def test_analyse_refuses_costs_for_sensors_it_does_not_place(capsys, costs, message):
    rc, out, err = _run(capsys, ["fdi", "analyse", "--costs", costs, "--no-mso"])
    assert rc == 2 and message in err and err.count("\n") == 1
    assert "alpha" in err          # the choices are named


def test_analyse_costs_need_the_placement(capsys):
    rc, _, err = _run(capsys, ["fdi", "analyse", "--costs", "alpha=2", "--no-placement"])
    assert rc == 2 and "--no-placement" in err
