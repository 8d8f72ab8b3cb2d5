"""JSBSim's F-16 as the true aircraft: units and signs against JSBSim's own properties,
seeded turbulence, failures through the aerodynamics' surface properties, the log, and
detection on a JSBSim log with a jam."""
import json

import numpy as np
import pytest

from toolbox.flight.jsbsim_truth import jsbsim_available

pytestmark = pytest.mark.skipif(jsbsim_available() is not None,
                                reason=str(jsbsim_available()))

from toolbox.cli import main  # noqa: E402
from toolbox.flight.failures import ActuatorFailure  # noqa: E402
from toolbox.flight.range import RangeConfig  # noqa: E402
from toolbox.flight.sensors import SensorSuite  # noqa: E402
from toolbox.flight.turbulence import Turbulence  # noqa: E402


def _designer_signs():
    """Sign of (qdot, pdot, rdot) per unit of elevator, aileron, rudder in faultcast's
    model (the textbook's conventions)."""
    from toolbox.flight.linearize import linearize
    from toolbox.flight.trim import trim

    s = linearize(trim(500.0, 15000.0))
    B = np.asarray(s.B)
    st = list(s.state_labels)
    return {"elevator": np.sign(B[st.index("q"), 1]), "aileron": np.sign(B[st.index("p"), 2]),
            "rudder": np.sign(B[st.index("r"), 3])}


@pytest.mark.parametrize("surface,rate_prop", [("elevator", "velocities/q-rad_sec"),
                                               ("aileron", "velocities/p-rad_sec"),
                                               ("rudder", "velocities/r-rad_sec")])
def test_surface_signs_and_units_match_the_textbook(surface, rate_prop):
    """A surface set 2 deg (textbook) from trim through the adapter moves JSBSim's
    aerodynamic property by the adapter's sign, and the aircraft answers with the sign
    faultcast's model has for that surface."""
    from toolbox.flight.jsbsim_truth import SURFACE_PROPS, JSBSimF16

    ex = JSBSimF16(0.01)
    ex.reset(500.0, 15000.0)
    prop, _, _, _, sign = SURFACE_PROPS[surface]
    before = ex.position_deg(surface)
    target = before + 2.0
    ex.lock(surface, np.radians(target) * sign)
    for _ in range(30):
        ex.fdm.run()
    assert ex.position_deg(surface) == pytest.approx(target)        # held against the FCS
    assert ex.fdm[prop] == pytest.approx(np.radians(target) * sign)  # JSBSim's own, rad
    assert np.sign(ex.fdm[rate_prop]) == _designer_signs()[surface]
    ex.unlock_all()


def test_jsbsim_trim_and_mass_at_500_fps_15000_ft():
    from toolbox.flight.jsbsim_truth import jsbsim_trim

    t = jsbsim_trim(500.0, 15000.0)
    assert t["weight_lbf"] == pytest.approx(20630.0)
    assert 3.9 < t["alpha_deg"] < 4.3 and -1.6 < t["elevator_deg"] < -1.1
    assert 1900 < t["thrust_lbf"] < 2500


def test_the_log_is_jsbsim_in_faultcast_units():
    """With perfect sensors, the log's columns are JSBSim's properties in the format's
    units; the first sample is JSBSim's trim."""
    from toolbox.flight.jsbsim_truth import fly_jsbsim
    from toolbox.flightlog.format import read_log

    cfg = RangeConfig(duration_s=2.0, sensors=SensorSuite.perfect(), heading_deg=350.0)
    run = fly_jsbsim(cfg, 1, 0)
    df = run.to_log()
    log = read_log(df)
    assert log.steps == 200 and log.label is not None and not log.label.faulty
    assert df["alpha_deg"].iloc[0] == pytest.approx(run.trim["alpha_deg"], abs=1e-9)
    assert df["theta_deg"].iloc[0] == pytest.approx(run.trim["theta_deg"], abs=1e-9)
    assert df["vt_fps"].iloc[0] == pytest.approx(500.0, abs=1e-6)
    assert df["alt_ft"].iloc[0] == pytest.approx(15000.0, abs=1e-6)
    assert df["nz_g"].iloc[0] == pytest.approx(np.cos(np.radians(run.trim["theta_deg"])), abs=0.01)
    # JSBSim's heading 350 deg stays continuous about the scenario's (not 0..360 wraps)
    assert abs(df["psi_deg"] - 350.0).max() < 5.0
    for col, j in (("p_dps", "jsbsim_p"), ("alpha_deg", "jsbsim_alpha"), ("phi_deg", "jsbsim_phi")):
        assert np.allclose(df[col], np.degrees(df[j]))
    assert np.allclose(df["elevator_deg"], df["jsbsim_elevator_pos_deg"])
    assert np.allclose(df["aileron_deg"], df["jsbsim_aileron_pos_deg"])


def test_turbulence_is_seeded():
    from toolbox.flight.jsbsim_truth import fly_jsbsim

    cfg = RangeConfig(duration_s=3.0, turbulence=Turbulence(severity="moderate"))
    a, b, c = fly_jsbsim(cfg, 2, 0), fly_jsbsim(cfg, 2, 0), fly_jsbsim(cfg, 2, 1)
    assert np.array_equal(a.measurements, b.measurements)
    assert np.abs(a.truth[:, 0] - c.truth[:, 0]).max() > 1e-3     # another run, other gusts
    calm = fly_jsbsim(RangeConfig(duration_s=3.0), 2, 0)
    assert np.abs(a.truth[:, 0]).std() > 5 * np.abs(calm.truth[:, 0]).std()


@pytest.mark.parametrize("kind,surface,extra,check", [
    ("jam", "aileron", {"offset_deg": 3.0}, lambda p0, p: abs(p[-1] - (p0 + 3.0)) < 1e-9),
    ("runaway", "aileron", {"direction": -1.0}, lambda p0, p: abs(p[-1] + 21.49) < 0.05),
    ("float", "elevator", {}, lambda p0, p: abs(p[-1]) < 1e-9 and p0 < -1.0),
])
def test_failures_act_on_the_aerodynamics_surface(kind, surface, extra, check):
    from toolbox.flight.failures import SURFACES
    from toolbox.flight.jsbsim_truth import fly_jsbsim

    cfg = RangeConfig(duration_s=3.0, sensors=SensorSuite.perfect())
    f = ActuatorFailure(kind, (surface,), onset_s=1.0, **extra)
    run = fly_jsbsim(cfg, 3, 0, failures=[f])
    j = SURFACES.index(surface)
    p = run.positions[:, j]
    assert check(p[100], p)
    # the FCS's command keeps moving: the failure is in the surface, not in the command
    assert np.abs(run.commands[150:, 1 + j] - p[150:]).max() > 0.5


def test_the_record_read_by_nodes_is_jsbsim_properties_read_by_name():
    """The step loop's reads through cached property nodes give what JSBSim's lookup by
    property name gives, bit for bit, with and without a failure holding a surface."""
    from toolbox.flight.jsbsim_truth import JSBSimF16, fly_jsbsim

    cfg = RangeConfig(duration_s=3.0, turbulence=Turbulence(severity="moderate"))
    for fails in ((), [ActuatorFailure("jam", ("elevator",), onset_s=1.0, offset_deg=2.0)]):
        ref = JSBSimF16(0.01)
        ref.read_by_name()
        a = fly_jsbsim(cfg, 5, 1, failures=fails)
        b = fly_jsbsim(cfg, 5, 1, failures=fails, executive=ref)
        for k in ("truth", "measurements", "commands", "positions", "thrust_lbf", "intended"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), k
        assert a.truth.shape == (300, 13) and np.ptp(a.truth[:, 1]) > 0


def test_a_held_surface_is_written_only_when_it_moves():
    """A jam moves the surface at the actuator's rate to its offset, then holds it: the
    adapter writes JSBSim's property on those few steps only, and the hold stays
    write-protected against the FCS."""
    from toolbox.flight.jsbsim_truth import JSBSimF16, fly_jsbsim

    ex = JSBSimF16(0.01)
    writes = []
    lock = ex.lock
    ex.lock = lambda s, v: (writes.append((s, v)), lock(s, v))
    cfg = RangeConfig(duration_s=4.0, sensors=SensorSuite.perfect(),
                      turbulence=Turbulence(severity="light"))
    run = fly_jsbsim(cfg, 3, 0, executive=ex,
                     failures=[ActuatorFailure("jam", ("elevator",), onset_s=1.0,
                                               offset_deg=2.0)])
    # 2 deg at 60 deg/s and 0.01 s a step: 4 steps, against 300 steps held
    assert 1 <= len(writes) <= 5 and all(s == "elevator" for s, _ in writes)
    p = run.positions[:, 0]
    assert np.ptp(p[110:]) == 0.0 and abs(p[-1] - (p[100] + 2.0)) < 1e-9


def test_loss_of_effectiveness_scales_the_fcs_surface():
    from toolbox.flight.jsbsim_truth import fly_jsbsim

    cfg = RangeConfig(duration_s=3.0, sensors=SensorSuite.perfect(),
                      turbulence=Turbulence(severity="light"))
    run = fly_jsbsim(cfg, 3, 0, failures=[ActuatorFailure("loe", ("elevator",), onset_s=1.0,
                                                          effectiveness=0.5)])
    pos, fcs = run.positions[101:, 0], run.intended[100:-1, 0]   # one step behind the FCS
    assert np.abs(fcs).mean() > 0.5 and np.allclose(pos, 0.5 * fcs, atol=1e-9)
    assert np.allclose(run.positions[:100, 0], run.intended[:100, 0])   # healthy before


def test_fly_truth_jsbsim_writes_a_log_and_the_bench(tmp_path, capsys):
    from toolbox.flightlog.format import read_log

    scen = tmp_path / "s.toml"
    scen.write_text('name = "j"\nduration_s = 4\nseed = 1\n[turbulence]\nseverity = "light"\n'
                    '[[fault.actuator]]\nkind = "jam"\nsurfaces = ["rudder"]\nonset_s = 2\n'
                    'offset_deg = 2.0\n')
    out = tmp_path / "j.parquet"
    assert main(["fly", str(scen), "--truth", "jsbsim", "--save", str(out), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["truth"] == "jsbsim" and js["jsbsim_step_s"] > 0 and js["adapter_s"] >= 0
    log = read_log(out)
    assert log.label.label == "rudder:jam" and log.label.size == 2.0 and log.steps == 400
    assert main(["fly", str(scen), "--truth", "jsbsim", "--fcs", "faultcast",
                 "--save", str(tmp_path / "x.csv"), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["fcs"] == "faultcast" and js["departure_s"] is None
    log = read_log(tmp_path / "x.csv")
    assert log.label.label == "rudder:jam" and log.steps == 400


def test_detection_on_a_jsbsim_log_with_a_jam():
    """Fault-free JSBSim logs set up the position monitors; an aileron jam on JSBSim is
    alarmed within 0.2 s of its onset, a fault-free log of the same flight is not."""
    from toolbox.fdi.designs.monitor import MonitorDesign
    from toolbox.flightlog.fdi import logs_batch, logs_knowledge
    from toolbox.flightlog.jsbsim_bench import jsbsim_logs

    cfg = RangeConfig(duration_s=8.0)
    free = jsbsim_logs(cfg, 5, range(2))
    jam = jsbsim_logs(cfg, 5, [10], [[ActuatorFailure("jam", ("aileron",), onset_s=5.0,
                                                       offset_deg=3.0)]])
    assert jam[0].label.label == "aileron:jam"
    kn = logs_knowledge(free, "none")
    d = MonitorDesign(0.1, loe=False)
    d.prepare(kn)
    v_free, v_jam = d.diagnose(logs_batch([free[0], jam[0]], kn))
    assert any(5.0 <= t <= 5.2 for t in v_jam.alarm_starts_s)
    assert not any(4.0 <= t <= 8.0 for t in v_free.alarm_starts_s)


def test_fdi_benchmark_truth_jsbsim_scores_designs_calibrated_on_jsbsim(tmp_path, capsys):
    out = tmp_path / "bm"
    assert main(["fdi", "benchmark", "--truth", "jsbsim", "--runs", "4", "--calibration-runs",
                 "2", "--designs", "monitor", "--workers", "1", "--out", str(out),
                 "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    c = js["campaign"]      # the campaign's actuator runs (no sensor failures on JSBSim)
    assert js["truth"] == "jsbsim" and js["calibration_runs"] == 2
    assert js["runs"] == c["fault_free_runs"] + c["faulted_runs"] >= 3
    assert js["calibration_flight_hours"] == pytest.approx(60.0 / 3600.0)
    row = js["designs"]["monitor"]
    assert row["uses_surface_positions"] is True and "false_alarms_per_hour_upper95" in row
    assert (out / "runs.csv").is_file() and (out / "benchmark.json").is_file()


@pytest.mark.slow
def test_the_jsbsim_study_writes_its_tables(tmp_path):
    import pandas as pd

    from studies.jsbsim_fdi import run_study

    rep, study = run_study(tmp_path, quick=True, workers=1, designs=["monitor"],
                           sizes=(2, 3, 5, 8))
    sb = pd.read_csv(tmp_path / "scoreboard.csv", index_col=[0, 1])
    assert set(sb.index) == {("monitor", "jsbsim"), ("monitor", "range")}
    jt = pd.read_csv(tmp_path / "jams_2deg.csv")
    assert set(jt["surface"]) == {"elevator", "aileron", "rudder"}
    assert (tmp_path / "scoreboard.png").stat().st_size > 5000
    assert study["jsbsim"]["calibration_runs"] == 2 and study["verdict"] is None  # monitor reads positions


@pytest.mark.slow
def test_the_jsbsim_study_is_in_reproduce_with_a_small_quick_run(tmp_path):
    """``faultcast reproduce`` runs the JSBSim study (timed apart from the source's own
    chapters); its quick run is a few flights and returns the report section."""
    from studies import jsbsim_fdi
    from toolbox.report.document import StudyReport
    from toolbox.report.render import BEYOND_SOURCE
    from toolbox.report.reproduce import STUDY_MODULES
    from toolbox.report.runner import run_study

    assert "studies.jsbsim_fdi" in STUDY_MODULES and "studies.jsbsim_fdi" in BEYOND_SOURCE
    cal, free, faulted, rng = jsbsim_fdi.SIZES[True]
    assert cal + free + faulted <= 20 and rng <= 10
    res = run_study("studies.jsbsim_fdi", tmp_path, quick=True)
    assert res.status == "ok", res.reason
    assert isinstance(res.report, StudyReport) and res.report.tables
    assert (tmp_path / "jsbsim_fdi" / "scoreboard.csv").is_file()


def _fly_faultcast(manoeuvres, duration_s=4.0, failures=None):
    from toolbox.flight.jsbsim_truth import fly_jsbsim

    cfg = RangeConfig(duration_s=duration_s, sensors=SensorSuite.perfect(),
                      manoeuvres=tuple(manoeuvres))
    return fly_jsbsim(cfg, 4, 0, fcs="faultcast", failures=failures)


def test_faultcast_fcs_writes_its_actuators_into_jsbsim_surfaces():
    """With faultcast's FCS, the surface JSBSim's aerodynamics reads is faultcast's
    actuator position (textbook deg to JSBSim's sign and radians, read back through the
    adapter's units), one step later; in level flight the law holds JSBSim's trim."""
    run = _fly_faultcast([], duration_s=4.0)
    assert run.departure_s is None and run.time_s.size == 400
    assert np.allclose(run.positions[1:], run.intended[:-1], atol=1e-9)
    assert abs(run.commands[0, 1] - run.trim["elevator_deg"]) < 0.5
    assert np.ptp(run.truth[:, 9]) < 30.0                      # altitude held, ft
    # the commands are the law's, not JSBSim's FCS's: the actuator lags them
    assert np.abs(run.commands[:, 1] - run.positions[:, 0]).max() > 0


@pytest.mark.parametrize("command,amp,rate_col,surface", [("nz_g", 1.0, 1, "elevator"),
                                                           ("p_dps", 30.0, 0, "aileron")])
def test_faultcast_fcs_moves_jsbsim_the_commanded_way(command, amp, rate_col, surface):
    """A pull-up (roll to the right) commanded to faultcast's law pitches JSBSim's F-16 up
    (rolls it right) with the surface moved the way faultcast's model says it must."""
    from toolbox.flight.failures import SURFACES
    from toolbox.flight.manoeuvres import Manoeuvre

    run = _fly_faultcast([Manoeuvre("doublet", 1.0, command, amp, 1.0)], duration_s=3.0)
    k0, k1 = 100, 160                                          # the doublet's first half
    rate = run.truth[k0:k1, rate_col]
    assert rate.max() > np.radians(3.0) and rate.mean() > 0
    j = SURFACES.index(surface)
    moved = run.positions[k0:k1, j] - run.positions[k0 - 1, j]
    sign = _designer_signs()[surface]
    assert np.sign(moved[np.argmax(np.abs(moved))]) == sign     # the way that gives +rate


def test_a_jam_with_faultcast_fcs_holds_the_surface_against_its_actuator():
    run = _fly_faultcast([], duration_s=3.0,
                         failures=[ActuatorFailure("jam", ("rudder",), onset_s=1.0,
                                                   offset_deg=2.0)])
    p = run.positions[:, 2]
    assert abs(p[-1] - (p[100] + 2.0)) < 1e-9 and np.ptp(p[120:]) == 0.0


@pytest.mark.slow
def test_detection_on_a_jsbsim_log_with_a_jam_after_an_identified_calibration():
    """The augmented filter calibrated on fault-free JSBSim logs (level flight, calm air)
    with the model identified from them - JSBSim's trim, not the textbook's - alarms
    2-deg jams of each surface within 0.2 s; fault-free logs of other runs stay quiet."""
    from toolbox.flightlog.fdi import calibrate_logs, detect_log
    from toolbox.flightlog.jsbsim_bench import jsbsim_logs

    cfg = RangeConfig(duration_s=20.0)
    cal = calibrate_logs(jsbsim_logs(cfg, 11, range(24)), "augmented_kf", 0.1, "none")
    c = cal.knowledge.model_correction
    assert c is not None and cal.design.model.u_trim[1] == pytest.approx(c.u_trim[1])
    assert cal.trim["elevator_deg"] == pytest.approx(-1.352, abs=0.1)    # JSBSim's trim
    assert cal.trim["alpha_deg"] == pytest.approx(4.129, abs=0.1)
    for surface in ("elevator", "aileron", "rudder"):
        jam = jsbsim_logs(cfg, 5, [3], [[ActuatorFailure("jam", (surface,), onset_s=12.0,
                                                          offset_deg=2.0)]])[0]
        res, _ = detect_log(jam, cal)
        assert res["first_alarm_s"] is not None and 12.0 <= res["first_alarm_s"] <= 12.2, surface
    for i in (4, 5):
        assert detect_log(jsbsim_logs(cfg, 5, [i])[0], cal)[0]["alarms"] == 0
