"""Diagnosability analysis: hand-derivable toy cases, the F-16's six outputs, minimum
detectable faults, and the ``fdi analyse`` command built on a parser of our own."""
import json

import control as ct
import numpy as np
import pytest

from toolbox.errors import InputError
from toolbox.fdi.analysis.diagnosability import (DEFAULT_SENSORS, actuator_faults, analyse, detectability_table,
                                  fault_model, isolability_matrix, sensor_placement,
                                  structural_analysis)


def toy():
    """phi' = p, p' = -p + aileron + rudder (same column), q' = -2 q + thrust:
    thrust has no path to phi or p; aileron and rudder enter through one column."""
    A = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -2.0]])
    B = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 1.0], [1.0, 0.0, 0.0]])
    return ct.ss(A, B, np.eye(3), np.zeros((3, 3)), states=["phi", "p", "q"],
                 inputs=["thrust_cmd", "aileron_cmd", "rudder_cmd"],
                 outputs=["phi_out", "p_out", "q_out"])


@pytest.fixture(scope="module")
def f16():
    from toolbox.flight.linearize import linearize
    from toolbox.flight.trim import trim

    op = trim(500.0, 15000.0)
    return op, linearize(op, with_actuators=True)


def test_toy_no_path_is_undetectable_and_same_column_not_isolable():
    fm = fault_model(toy(), ("phi", "p"), ("thrust", "aileron", "rudder", "p_sensor"))
    det = detectability_table(fm)
    assert not det.loc["thrust", "detectable"]
    assert det.loc[["aileron", "rudder", "p_sensor"], "detectable"].all()
    iso, ratio = isolability_matrix(fm)
    assert not iso.loc["aileron", "rudder"] and not iso.loc["rudder", "aileron"]
    assert ratio.loc["aileron", "rudder"] < 1e-12
    assert iso.loc["aileron", "p_sensor"] and iso.loc["p_sensor", "aileron"]
    st = structural_analysis(fm)
    assert not st.detectable["thrust"] and st.detectable["aileron"]
    assert not st.isolable.loc["aileron", "rudder"]
    assert st.isolable.loc["aileron", "p_sensor"]
    # measuring q makes thrust detectable
    fm2 = fault_model(toy(), ("phi", "p", "q"), ("thrust", "aileron"))
    assert detectability_table(fm2)["detectable"].all()


def test_bad_sensor_and_fault_names():
    with pytest.raises(InputError, match="unknown sensor"):
        fault_model(toy(), ("phi", "nonsense"))
    with pytest.raises(InputError, match="empty"):
        fault_model(toy(), ())
    with pytest.raises(InputError, match="unknown fault"):
        fault_model(toy(), ("phi",), ("q_sensor",))   # q is not measured


def test_f16_six_outputs_thrust_elevator_not_isolable(f16):
    _, sys = f16
    fm = fault_model(sys, DEFAULT_SENSORS)
    assert detectability_table(fm)["detectable"].all()
    iso, ratio = isolability_matrix(fm)
    off = ~np.eye(len(fm.faults), dtype=bool)
    bad = [(a, b) for i, a in enumerate(fm.faults) for j, b in enumerate(fm.faults)
           if off[i, j] and not iso.iloc[i, j]]
    # theta' = q at wings level and the lateral axis sees the longitudinal one only through
    # q (engine gyroscopics): every output is a function of q, so the pair has rank 1
    assert sorted(bad) == [("elevator", "thrust"), ("thrust", "elevator")]
    assert ratio.loc["thrust", "elevator"] < 1e-10
    st = structural_analysis(fm, mso=False)
    assert not st.isolable.loc["thrust", "elevator"]
    assert st.isolable.values[off].sum() == off.sum() - 2
    # every MSO set (every residual one could build) sees thrust and elevator together
    st = structural_analysis(fault_model(sys, DEFAULT_SENSORS, actuator_faults(sys)))
    sig = st.signatures
    assert st.n_mso == sig["count"].sum() > 0
    assert (sig["thrust"] == sig["elevator"]).all() and (sig["aileron"] != sig["rudder"]).any()


def test_f16_one_added_sensor_isolates_everything(f16):
    _, sys = f16
    place = sensor_placement(sys, DEFAULT_SENSORS, max_added=1)
    added = {a[0] for a in place["added"]}
    assert {"alpha", "vt", "elevator_pos"} <= added
    assert "beta" not in added and (place["cost"] == 1).all()
    for extra in ("alpha", "vt", "elevator_pos"):
        fm = fault_model(sys, DEFAULT_SENSORS + (extra,))   # actuator and all sensor faults
        iso, _ = isolability_matrix(fm)
        assert iso.values[~np.eye(len(fm.faults), dtype=bool)].all(), extra
    # costs steer the choice
    cheap = sensor_placement(sys, DEFAULT_SENSORS, candidates=["alpha", "vt", "beta"],
                             costs={"alpha": 3.0, "vt": 2.0}, max_added=1)
    assert list(cheap["added"]) == [("vt",)]


def test_minimum_detectable_faults_consistent_with_noncentrality(f16):
    from scipy import stats

    from toolbox.fdi.analysis.mdf import minimum_detectable_faults

    _, sys = f16
    fm = fault_model(sys, DEFAULT_SENSORS, ("thrust", "elevator", "aileron", "psi_sensor"))
    m = minimum_detectable_faults(sys, fm, false_alarms_per_hour=0.1, detection_probability=0.99)
    eta, dof = m["threshold"].iloc[0], int(m["dof"].iloc[0])
    s = m.loc["elevator", "mdf_steady"]
    lam = 5 * s ** 2 * m.loc["elevator", "ncp_per_unit2"]
    assert stats.ncx2.sf(eta, dof, lam) == pytest.approx(0.99, abs=1e-6)
    assert 0.01 < s < 5.0                               # a fraction of a degree
    # a stricter budget or higher pd needs a larger fault
    m2 = minimum_detectable_faults(sys, fm, false_alarms_per_hour=0.01, detection_probability=0.999)
    assert (m2["mdf_steady"] > m["mdf_steady"]).all()
    # a psi bias is learnt by the filter as a heading offset: only its onset is detectable
    assert m.loc["psi_sensor", "mdf_steady"] > 1e6 * m.loc["psi_sensor", "mdf_best_window"]
    assert (m["mdf_best_window"] <= m["mdf_steady"] * (1 + 1e-9)).all()
    with pytest.raises(InputError):
        minimum_detectable_faults(sys, fm, false_alarms_per_hour=0.0)


def _run_cli(argv, capsys):
    from toolbox.cli import Parser, UsageError, one_line
    from toolbox.cli.fdi_design import register_design_commands
    from toolbox.errors import FaultcastError

    parser = Parser(prog="faultcast")
    sub = parser.add_subparsers(dest="command", parser_class=Parser)
    fdi = sub.add_parser("fdi")
    register_design_commands(fdi.add_subparsers(dest="fdi_command", parser_class=Parser))
    try:
        args = parser.parse_args(argv)
        code = args.func(args)
    except (UsageError, FaultcastError) as exc:   # what toolbox.cli.main does
        print(one_line(str(exc)))
        code = 2
    return code, capsys.readouterr().out


def test_cli_analyse_json_and_errors(capsys):
    code, out = _run_cli(["fdi", "analyse", "--vt", "500", "--alt", "15000", "--json",
                          "--no-mso", "--max-added", "1"], capsys)
    assert code == 0
    d = json.loads(out)
    assert d["not_isolable_pairs"] == [["thrust", "elevator"]]
    assert ["alpha"] in [s["added"] for s in d["placement"]["solutions"]]
    code, out = _run_cli(["fdi", "analyse", "--sensors", "phi,theta,psi,p,q,r,alpha",
                          "--faults", "thrust,elevator", "--no-placement"], capsys)
    assert code == 0 and "not isolable (analytic): none" in out
    for bad in (["--sensors", "foo"], ["--false-alarms-per-hour", "0"],
                ["--false-alarms-per-hour", "-1"], ["--faults", "flap"]):
        code, out = _run_cli(["fdi", "analyse", "--no-placement", "--no-mso"] + bad, capsys)
        assert code == 2 and len(out.strip().splitlines()) == 1


def test_cli_thresholds_and_bank(capsys):
    code, out = _run_cli(["fdi", "thresholds", "--false-alarms-per-hour", "0.1", "--rule",
                          "chi2,glr", "--pf", "0.001", "--json"], capsys)
    assert code == 0
    d = json.loads(out)
    assert [r["rule"] for r in d["rules"]] == ["chi2", "glr"]
    # the source's Pf = 0.001 per 0.5 s window, tested 10 times a second: about 20-25 per hour
    assert 20.0 < d["per_test_pf"]["false_alarms_per_hour"] < 25.0
    assert d["rules"][0]["threshold"] > d["per_test_pf"]["threshold"]
    code, out = _run_cli(["fdi", "bank", "--sensors", "phi,theta,psi,p,q,r,alpha", "--json"], capsys)
    assert code == 0
    d = json.loads(out)
    for name, r in d["residuals"].items():
        assert r["structure"][r["blind"][0]] == 0 and sum(r["structure"].values()) == 3
    for bad in (["thresholds", "--false-alarms-per-hour", "0"],
                ["thresholds", "--false-alarms-per-hour", "1", "--rule", "sprt"],
                ["bank", "--window", "0"], ["bank", "--sensors", "warp"]):
        code, out = _run_cli(["fdi"] + bad, capsys)
        assert code == 2 and len(out.strip().splitlines()) == 1


def test_hifi_asymmetry_lets_six_outputs_separate_thrust_and_elevator():
    """The hi-fi data are not symmetric: the trim needs sideslip and alpha drives the roll
    axis (dp/dalpha != 0), so the lateral outputs see alpha and the pair becomes isolable."""
    from models.f16 import get_model
    from toolbox.flight.linearize import linearize
    from toolbox.flight.trim import trim

    op = trim(500.0, 15000.0, model=get_model(aero="hifi"))
    sys = linearize(op, with_actuators=True)
    assert abs(op.x[8]) > 1e-3                               # trimmed sideslip, rad
    fm = fault_model(sys, DEFAULT_SENSORS, actuator_faults(sys))
    iso, ratio = isolability_matrix(fm)
    assert iso.loc["thrust", "elevator"] and ratio.loc["thrust", "elevator"] > 0.1


def test_minimum_detectable_over_envelope():
    from toolbox.fdi.analysis.mdf import minimum_detectable_over_envelope

    df = minimum_detectable_over_envelope([{"vt_fps": 500.0, "alt_ft": 15000.0},
                                           {"vt_fps": 150.0, "alt_ft": 40000.0}],
                                          faults=("elevator", "rudder"))
    assert df.loc[0, "reason"] == "" and "cannot trim" in df.loc[1, "reason"]
    assert 0.01 < df.loc[0, "elevator_mdf_steady"] < 5.0
    assert np.isnan(df.loc[1, "rudder_mdf_best_window"])
