"""Fault detection and the command line: exact thresholds, sensible refusals,
help and version."""
import json

import numpy as np
import pytest
from scipy import stats

from toolbox.cli import build_parser, main
from toolbox.errors import InputError
from toolbox.fdi.thesis.campaign import make_specs
from toolbox.fdi.thesis.summaries import poisson_interval
from toolbox.fdi.decision.detection import chi2_threshold
from toolbox.parallel import cap_workers


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_thresholds_stay_exact_for_tiny_pf():
    assert chi2_threshold(1e-16, 30) == pytest.approx(143.346077, rel=1e-8)
    assert chi2_threshold(1e-17, 30) == pytest.approx(float(stats.chi2.isf(1e-17, 30)))
    for pf in (1e-30, 1e-100, 1e-300, 5e-324):
        assert np.isfinite(chi2_threshold(pf, 30))
    assert chi2_threshold(1e-3, 30) == pytest.approx(59.7031, abs=1e-4)
    with pytest.raises(InputError):
        chi2_threshold(0.0, 30)            # e.g. --pf 1e-400, which is 0 as a float
    conf = 1 - 1e-15                       # upper tail of the Poisson interval by isf too
    lo, hi = poisson_interval(0, 1.0, conf)
    assert hi == pytest.approx(float(stats.chi2.isf((1 - conf) / 2, 2)) / 2, rel=1e-12)


def test_detect_tiny_pf_gives_a_finite_threshold(capsys):
    rc, out, _ = run(capsys, "fdi", "detect", "--fault", "F4", "--pf", "1e-17", "--json",
                     "--duration", "8")
    d = json.loads(out)
    assert rc == 0 and d["threshold"] == pytest.approx(149.0206, abs=1e-3) and d["detected"]
    rc, _, err = run(capsys, "fdi", "detect", "--fault", "F4", "--pf", "1e-400")
    assert rc == 2 and "--pf" in err


def test_too_many_runs_is_called_too_many(capsys):
    rc, _, err = run(capsys, "fdi", "study", "--runs", "1e9")
    assert rc == 2 and "too many" in err and "not a whole number" not in err
    rc, _, err = run(capsys, "fdi", "study", "--runs", "2.5")
    assert rc == 2 and "not a whole number" in err
    rc, _, err = run(capsys, "fdi", "study", "--runs", "200000")   # x 7 codes + free runs
    assert rc == 2 and "too many" in err


def test_fault_none_with_a_magnitude_is_refused(capsys):
    rc, _, err = run(capsys, "fdi", "detect", "--fault", "none", "--magnitude", "0.3")
    assert rc == 2 and "--magnitude" in err and err.count("\n") == 1


def test_faults_none_is_refused_before_computing(capsys, monkeypatch):
    import toolbox.fdi.thesis.pipeline as pipeline

    def no_work(*a, **k):
        raise AssertionError("calibrated before refusing")

    monkeypatch.setattr(pipeline, "calibrate", no_work)
    monkeypatch.setattr(pipeline, "run_fdi_campaign", no_work)
    rc, _, err = run(capsys, "fdi", "study", "--runs", "2", "--faults", "none")
    assert rc == 2 and "--free-runs" in err and "calibrated" not in err


def test_make_specs_single_code_and_whole_run_counts():
    specs = make_specs(1, 2, "F1")
    assert [s.fault_code for s in specs] == ["F1", "F1"]
    with pytest.raises(InputError, match="whole number"):
        make_specs(1, 2.5, ["F1"])
    assert len(make_specs(1, 2.0, ["F1"])) == 2


def test_workers_capped_at_the_cores_with_a_note():
    n, note = cap_workers(1000)
    assert 1 <= n <= 1000 and n < 1000 and "cores" in note
    assert cap_workers(1) == (1, None)


def _help(*path):
    p = build_parser()
    for name in path:
        p = next(a for a in p._actions if hasattr(a, "choices") and isinstance(a.choices, dict)
                 ).choices[name]
    return p.format_help()


@pytest.mark.parametrize("path", [("simulate",), ("fdi", "detect"), ("fdi", "study"),
                                  ("trim",)])
def test_help_shows_each_default_once(path):
    text = " ".join(_help(*path).split())
    assert "(default: None)" not in text and "(default: False)" not in text
    assert "(5) (default" not in text and "(lock) (default" not in text
    # a required flag shows no default
    if path == ("simulate",):
        assert "output CSV file (default" not in text


def test_version(capsys):
    rc, out, _ = run(capsys, "--version")
    assert rc == 0 and out.startswith("faultcast ") and out.strip().split()[1][0].isdigit()


def test_interrupt_flag_survives_a_solver_that_swallowed_it():
    import signal

    from toolbox import interrupt
    from toolbox.errors import Interrupted
    from toolbox.flight.trim import trim

    interrupt._state["signum"] = signal.SIGTERM    # as left by the handler during a solve
    try:
        with pytest.raises(Interrupted) as info:
            trim(500.0, 15000.0)
        assert info.value.exit_status == 143
    finally:
        interrupt.reset()
    assert trim(500.0, 15000.0).xdot_norm < 1e-6      # after a reset, solves run again
