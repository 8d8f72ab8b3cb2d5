"""``simulate`` outside the aerodynamic data: the lo-fi model (whose textbook extrapolates
its tables linearly) completes with a warning and ``extrapolated`` in the JSON; ``--envelope
strict`` refuses; the hi-fi model (which holds the table edges) refuses unless ``--envelope
warn``; a diverged run is refused whatever the policy."""
import json

import numpy as np
import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.errors import SimulationError


def _doublet(tmp_path, amp_deg, width_s=2.0):
    p = tmp_path / f"doublet{amp_deg}.csv"
    p.write_text(f"time_s,elevator_deg\n1.0,{amp_deg}\n{1 + width_s},{-amp_deg}\n"
                 f"{1 + 2 * width_s},0\n")
    return str(p)


def _sim(capsys, tmp_path, inputs, *extra, duration="8"):
    out = tmp_path / "run.csv"
    rc = main(["simulate", "--duration", duration, "--inputs", inputs, "--save", str(out),
               "--json", *extra])
    so, err = capsys.readouterr()
    return rc, (json.loads(so) if rc == 0 else None), err, out


@pytest.mark.parametrize("method", ["rk4", "cvodes"])
def test_lofi_doublet_beyond_the_tables_completes_with_a_warning(capsys, tmp_path, method):
    # the 5 deg elevator doublet at 500 ft/s, 15,000 ft (2 s each way): alpha to about -15 deg
    rc, js, err, out = _sim(capsys, tmp_path, _doublet(tmp_path, 5), "--method", method)
    assert rc == 0, err
    assert js["extrapolated"] is True and js["aero"] == "lofi" and js["rows"] == 801
    assert "alpha" in js["envelope_note"] and "-10 deg" in js["envelope_note"]
    assert err.count("\n") == 1 and err.startswith("faultcast: warning: the run left")
    assert "--envelope strict" in err
    alpha = pd.read_csv(out)["alpha_deg"]
    assert alpha.min() < -14.0 and np.isfinite(alpha).all()


def test_strict_refuses_the_lofi_run(capsys, tmp_path):
    rc, _, err, out = _sim(capsys, tmp_path, _doublet(tmp_path, 5), "--envelope", "strict")
    assert rc == 2 and "left the aerodynamic data" in err and "alpha" in err
    assert err.count("\n") == 1 and not out.exists()


def test_inside_the_tables_is_not_flagged(capsys, tmp_path):
    rc, js, err, _ = _sim(capsys, tmp_path, _doublet(tmp_path, 1, 1.0))
    assert rc == 0 and js["extrapolated"] is False and js["envelope_note"] is None and err == ""


def test_hifi_refuses_unless_warn(capsys, tmp_path):
    d = _doublet(tmp_path, 8)
    rc, _, err, out = _sim(capsys, tmp_path, d, "--aero", "hifi")
    assert rc == 2 and "hifi aerodynamics" in err and "--envelope warn" in err
    assert not out.exists()
    rc, js, err, out = _sim(capsys, tmp_path, d, "--aero", "hifi", "--envelope", "warn")
    assert rc == 0 and js["extrapolated"] is True and "table edge" in js["envelope_note"]
    assert err.count("\n") == 1 and "warning" in err and out.exists()


def test_a_diverged_run_is_refused_whatever_the_policy(capsys, tmp_path):
    p = tmp_path / "full.csv"
    p.write_text("time_s,elevator_deg\n0,0\n1,25\n")
    for policy in ("auto", "warn"):
        rc, _, err, out = _sim(capsys, tmp_path, str(p), "--envelope", policy, duration="30")
        assert rc == 2 and "diverged" in err and "not finite" in err and not out.exists()


def test_library_default_stays_strict():
    from toolbox.flight.simulate import Schedule, simulate
    from toolbox.flight.trim import trim

    op = trim(500.0, 15000.0)
    sched = Schedule.doublet(channel=1, amplitude=5.0, width_s=2.0)
    with pytest.raises(SimulationError, match="left the aerodynamic data"):
        simulate(op, 6.0, 0.01, inputs=sched)
    res = simulate(op, 6.0, 0.01, inputs=sched, envelope="auto")
    assert res.extrapolated and "alpha" in res.envelope_note
