"""The FDI scoreboard: scoring on hand-made verdicts, the campaign's draws, per-run
failures on the range, the JSON and the command line (`fdi benchmark`)."""
import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.errors import InputError
from toolbox.fdi.benchmark.campaign import BenchmarkCampaign, default_campaign, draw_fault
from toolbox.fdi.benchmark.design import DESIGNS, Design, Verdict
from toolbox.fdi.benchmark.scoring import (detection_by_size, score_verdict, summarise,
                                           targets)
from toolbox.fdi.thesis.summaries import clopper_pearson, poisson_interval
from toolbox.flight.failures import ActuatorFailure
from toolbox.flight.range import RangeConfig, fly, simulate_scenario_batch
from fdi_toy_design import position_gap_verdicts


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------ scoring by hand
def test_score_verdict_splits_false_alarms_from_the_detection():
    v = Verdict(alarm_starts_s=(2.0, 9.5, 10.4, 12.0), isolated="rudder:jam", estimate=3.2)
    s = score_verdict(10.0, "rudder:jam", v, true_value=3.0, kind="jam")
    assert s["false_alarms"] == 2                     # 2.0 and 9.5 are before the onset
    assert s["detected"] and s["delay_s"] == pytest.approx(0.4)
    assert s["isolation_correct"] and s["surface_correct"]
    assert s["estimate_error"] == pytest.approx(0.2)
    # wrong kind, right surface; no estimate scored for a wrong isolation
    s = score_verdict(10.0, "rudder:float", v, true_value=0.0, kind="float")
    assert not s["isolation_correct"] and s["surface_correct"] and np.isnan(s["estimate_error"])
    # no alarm after the onset: not detected, nothing isolated
    s = score_verdict(10.0, "rudder:jam", Verdict(alarm_starts_s=(1.0,), isolated="rudder:jam"))
    assert s["false_alarms"] == 1 and not s["detected"] and not s["isolation_correct"]
    # a fault-free run: every alarm is false
    s = score_verdict(np.nan, None, Verdict(alarm_starts_s=(1.0, 5.0, 29.0)))
    assert s["false_alarms"] == 3 and not s["detected"]


def _frame(rows):
    out = []
    for onset, label, v, size in rows:
        kind = None if label is None else label.split(":")[1]
        r = dict(score_verdict(onset, label, v, 0.0, kind), faulty=label is not None, kind=kind,
                 surface=None if label is None else label.split(":")[0],
                 fault_free_s=30.0 if label is None else onset, size=size)
        out.append(r)
    return pd.DataFrame(out)


def test_summarise_counts_hours_rates_delays_and_isolation():
    rows = [(np.nan, None, Verdict(), np.nan)] * 10
    rows += [(np.nan, None, Verdict(alarm_starts_s=(3.0,)), np.nan)]
    rows += [(10.0, "elevator:jam", Verdict((10.2,), "elevator:jam", 0.0), 3.0),
             (10.0, "elevator:jam", Verdict((11.0,), "aileron:jam"), 4.0),
             (20.0, "aileron:loe", Verdict((4.0, 20.5), "aileron:loe"), np.nan),
             (20.0, "rudder:runaway", Verdict(), 20.0)]
    df = _frame(rows)
    s = summarise(df)
    hours = (11 * 30 + 10 + 10 + 20 + 20) / 3600
    assert s["flight_hours"] == pytest.approx(hours)
    assert s["false_alarms"] == 2                      # one fault-free, one before an onset
    assert s["false_alarms_per_hour"] == pytest.approx(2 / hours)
    # one-sided 95% bounds (the two-sided 90% interval's ends)
    assert s["false_alarms_per_hour_upper95"] == pytest.approx(poisson_interval(2, hours, 0.9)[1])
    assert s["false_alarms_per_hour_upper95"] == pytest.approx(6.2958 / hours, rel=1e-4)
    assert s["detection_rate"] == pytest.approx(3 / 4)
    assert s["median_delay_s"] == pytest.approx(0.5)   # delays 0.2, 1.0, 0.5
    assert s["p95_delay_s"] == pytest.approx(np.quantile([0.2, 0.5, 1.0], 0.95))
    assert s["isolation_accuracy"] == pytest.approx(2 / 3)
    assert s["isolation_accuracy_lower95"] == pytest.approx(clopper_pearson(2, 3, 0.9)[0])
    assert s["isolation_accuracy_lower95"] == pytest.approx(0.13535, abs=1e-4)
    assert s["estimate_error_median"] == pytest.approx(0.0)
    # isolation only over the surfaces called isolable
    s2 = summarise(df, isolable=("aileron",))
    assert s2["isolation_runs"] == 1 and s2["isolation_accuracy"] == 1.0
    t = targets(df)
    assert t["detection_rate_2deg"]["value"] == pytest.approx(2 / 3)   # jams of 3, 4 deg and the runaway
    assert t["detection_rate_2deg"]["met"] is False and t["all_met"] is False
    d = detection_by_size(df, bins=2)
    assert set(d["kind"]) == {"jam", "runaway"} and d["runs"].sum() == 3


def test_sensor_faults_are_scored_per_sensor_and_kind_with_look_alikes():
    from toolbox.fdi.benchmark.scoring import confusion, look_alikes, summarise_by

    rows = []
    for onset, label, v in [
            (10.0, "sensor:q:bias", Verdict((10.3,), "sensor:q:bias", 1.1)),
            (10.0, "sensor:q:bias", Verdict((10.2,), "elevator:jam")),      # a look-alike
            (10.0, "sensor:alpha:stuck", Verdict()),
            (10.0, "elevator:jam", Verdict((10.1,), "sensor:q:bias")),      # and back
            (10.0, "elevator:jam", Verdict((10.1,), "elevator:jam"))]:
        kind = label.rsplit(":", 1)[1]
        sens = label.startswith("sensor:")
        s = score_verdict(onset, label, v, 1.0 if kind == "bias" else np.nan,
                          ("sensor_" if sens else "") + kind)
        rows.append(dict(s, faulty=True, sensor_fault=sens, kind=kind, label=label,
                         surface=label.split(":")[1] if sens else label.split(":")[0],
                         fault_free_s=onset, size=1.0))
    rows.append(dict(score_verdict(np.nan, None, Verdict()), faulty=False, sensor_fault=False,
                     kind=None, label=None, surface=None, fault_free_s=30.0, size=np.nan))
    df = pd.DataFrame(rows)
    s = summarise(df, isolable=("elevator",), sensor_isolable=("q", "alpha"))
    assert s["faulted_runs"] == 2 and s["detection_rate"] == 1.0
    assert s["isolation_accuracy"] == 0.5
    assert s["sensor_faulted_runs"] == 3 and s["sensor_detection_rate"] == pytest.approx(2 / 3)
    assert s["sensor_isolation_accuracy"] == 0.5
    assert s["sensor_estimate_error_median"] == pytest.approx(0.1)
    k = summarise_by(df, "kind", ("elevator",), ("q", "alpha"), sensors=None)
    assert set(k) == {"jam", "sensor:bias", "sensor:stuck"}
    assert k["sensor:stuck"]["detection_rate"] == 0.0
    assert look_alikes(df) == [{"true": "elevator:jam", "isolated": "sensor:q:bias", "runs": 1},
                               {"true": "sensor:q:bias", "isolated": "elevator:jam", "runs": 1}]
    cm = confusion(df)
    assert cm.loc["sensor:q:bias", "elevator:jam"] == 1 and cm.loc["elevator:jam", "elevator:jam"] == 1
    t = targets(df, ("elevator",), sensor_isolable=("q", "alpha"))
    assert t["sensor_detection_rate"] == {"value": pytest.approx(2 / 3), "target": 0.95, "met": False}
    # a design that never reads the vane: its stuck vane is counted apart, not as a miss
    r = summarise(df, ("elevator",), ("q", "alpha"), sensors_read=("p", "q", "r"))
    assert r["sensor_faulted_runs"] == 2 and r["sensor_faulted_runs_unread"] == 1
    assert r["sensor_detection_rate"] == 1.0
    assert r["sensor_detection_rate_all_signals"] == pytest.approx(2 / 3)
    t = targets(df, ("elevator",), sensor_isolable=("q", "alpha"), sensors_read=("q",))
    assert t["sensor_detection_rate"]["value"] == 1.0 and t["sensor_detection_rate"]["met"]


def test_poisson_bound_of_the_default_hours_is_under_the_target():
    c = default_campaign()
    hours = c.fault_free_runs * c.rcfg.duration_s / 3600
    assert hours >= 30 and poisson_interval(0, hours, 0.9)[1] < 0.1
    assert poisson_interval(0, 30.0, 0.9)[1] == pytest.approx(0.0999, abs=1e-4)


# ------------------------------------------------------------------ campaign
def test_draws_are_seeded_per_run_and_kinds_take_turns():
    c = default_campaign(seed=3)
    a = [draw_fault(c, i) for i in range(c.fault_free_runs, c.fault_free_runs + 10)]
    b = [draw_fault(c, i) for i in reversed(range(c.fault_free_runs, c.fault_free_runs + 10))][::-1]
    assert [repr(d) for d in a] == [repr(d) for d in b]
    assert [d.kind for d in a] == list(c.kinds) * 2
    assert not draw_fault(c, 0).faulty and draw_fault(c, 0).failures() == ((), ())
    for d in a:
        assert c.onset_s[0] - 0.01 <= d.onset_s <= c.onset_s[1] + 0.01
        if d.kind == "jam":
            assert c.jam_offset_deg[0] <= d.parameter <= c.jam_offset_deg[1]
            assert d.failures()[0][0].offset_deg == pytest.approx(d.sign * d.parameter)
    assert repr(draw_fault(default_campaign(seed=4), c.fault_free_runs)) != repr(a[0])


def test_sensor_faults_take_turns_with_sizes_in_their_ranges():
    from toolbox.fdi.benchmark.campaign import SENSOR_FAULTS, SENSOR_SIZES
    from toolbox.fdi.benchmark.runner import minimum_detectable_sensor_faults

    c = default_campaign(seed=5)
    first = c.fault_free_runs + c.faulted_runs
    assert c.sensor_faulted_runs == 430 == 10 * len(SENSOR_FAULTS)
    draws = [draw_fault(c, i) for i in range(first, first + 2 * len(SENSOR_FAULTS))]
    assert [(d.surface, d.kind) for d in draws] == list(SENSOR_FAULTS) * 2
    for d in draws:
        assert d.sensor and d.label == f"sensor:{d.surface}:{d.kind}"
        (f,) = d.failures()[1]
        assert d.failures()[0] == () and f.signal == d.surface and f.onset_s == d.onset_s
        if d.kind != "stuck":
            lo, hi = SENSOR_SIZES[(d.surface, d.kind)]
            assert lo <= d.parameter <= hi
    assert not draw_fault(c, first - 1).sensor
    with pytest.raises(InputError):
        draw_fault(c, c.runs)
    # every bias range starts at twice the minimum detectable bias or more (stated)
    mdf = minimum_detectable_sensor_faults(c.rcfg, 0.01)
    for (sig, kind), (lo, _) in SENSOR_SIZES.items():
        if kind == "bias":
            assert lo >= 2 * mdf[sig], sig
        if kind == "drift":        # twice the MDF within 7 s (the gyros': 3.2 s)
            assert 2 * mdf[sig] / lo <= (3.2 if sig in ("p", "q", "r") else 7.0), sig


def test_campaign_checks_and_scaling():
    c = default_campaign().scaled(10)
    assert c.runs == 10 and c.faulted_runs >= 1 and c.fault_free_runs >= 1
    assert c.sensor_faulted_runs >= 1
    big = default_campaign().scaled(976)                  # a fifth: the proportions kept
    assert (big.fault_free_runs, big.faulted_runs, big.sensor_faulted_runs) == (740, 150, 86)
    with pytest.raises(InputError):
        default_campaign().scaled(0)
    with pytest.raises(InputError):
        BenchmarkCampaign(onset_s=(5.0, 40.0))
    with pytest.raises(InputError):
        BenchmarkCampaign(kinds=("melt",))


# ------------------------------------------------------------------ the range
SHORT = RangeConfig(duration_s=6.0)


def test_jam_offset_runs_the_surface_away_and_sticks():
    f = ActuatorFailure("jam", ("elevator",), onset_s=2.0, offset_deg=-3.0)
    df = fly(replace(SHORT, actuator_failures=(f,)), 1).to_pandas()
    p0 = df["elevator_pos_deg"].iloc[199]
    assert df["elevator_pos_deg"].iloc[-1] == pytest.approx(p0 - 3.0, abs=0.05)
    assert df["elevator_pos_deg"].iloc[-100:].std() < 1e-3
    with pytest.raises(InputError):
        ActuatorFailure("float", ("elevator",), offset_deg=2.0)


def test_per_run_failures_differ_and_match_single_flights():
    fails = [((ActuatorFailure("jam", ("aileron",), onset_s=2.0, offset_deg=4.0),), ()),
             ((), ()),
             ((ActuatorFailure("runaway", ("rudder",), onset_s=1.0, direction=-1),), ())]
    m, tr = simulate_scenario_batch(SHORT, 7, 3, failures=fails, first_index=5, block=3)
    assert tr["actuator_flags"].shape == (3, SHORT.steps, 3)
    assert tr["actuator_flags"][:, -1].tolist() == [[0, 1, 0], [0, 0, 0], [0, 0, 2]]
    for b in range(3):
        r = fly(replace(SHORT, actuator_failures=fails[b][0]), 7, 5 + b)
        np.testing.assert_array_equal(r.record[:, 22:38], m[b])
    assert not np.allclose(m[0], m[1])
    # the existing path: the configuration's failures for every run, flags (n, 3)
    m2, tr2 = simulate_scenario_batch(SHORT, 7, 2)
    assert tr2["actuator_flags"].shape == (SHORT.steps, 3)


def test_per_run_failures_do_not_depend_on_workers_or_blocks():
    fails = [((ActuatorFailure("loe", ("elevator",), onset_s=1.0, effectiveness=0.3),), ())] * 2 + \
        [((), ())] * 2
    a, _ = simulate_scenario_batch(SHORT, 2, 4, failures=fails, block=4, workers=1)
    b, _ = simulate_scenario_batch(SHORT, 2, 4, failures=fails, block=1, workers=2)
    np.testing.assert_array_equal(a, b)


def test_per_run_failures_checked():
    with pytest.raises(InputError, match="2 entries for 3 runs"):
        simulate_scenario_batch(SHORT, 0, 3, failures=[((), ())] * 2)
    with pytest.raises(InputError, match="expected ActuatorFailure"):
        simulate_scenario_batch(SHORT, 0, 1, failures=[(("jam",), ())])


# ------------------------------------------------------------------ a tiny real run
class OracleFreeDesign(Design):
    """A test design that sees only the sensors and commands: alarms when the FCS's
    elevator command and the measured elevator position part by more than 2 deg, calls
    it an elevator jam at the last measured position."""

    name = "stub"
    description = "elevator position threshold (test)"
    sensors = ("phi", "theta", "psi", "p", "q", "r", "elevator_pos")

    def prepare(self, knowledge):
        from toolbox.flight.control import MEAS_NAMES

        self.k = MEAS_NAMES.index("elevator")        # its measured position, deg

    def diagnose(self, batch):
        return position_gap_verdicts(batch, self.k)


@pytest.fixture
def stub_design(monkeypatch):
    monkeypatch.setitem(DESIGNS, "stub", f"{__name__}:OracleFreeDesign")
    return "stub"


def test_tiny_real_benchmark_and_its_json(stub_design, tmp_path):
    from toolbox.fdi.benchmark.report import SCOREBOARD_KEYS, benchmark_json, write_outputs
    from toolbox.fdi.benchmark.runner import run_benchmark

    c = replace(default_campaign().scaled(10), kinds=("jam",), surfaces=("elevator",))
    res = run_benchmark(c, ["thesis", "stub"], workers=1, block=5, progress=False)
    js = benchmark_json(res)
    assert set(js) >= {"flight_hours", "runs", "designs", "per_kind", "detection_by_size",
                       "targets", "elapsed_s"}
    assert js["runs"] == 10 and list(js["designs"]) == ["thesis", "stub"]
    for d in js["designs"].values():
        assert set(SCOREBOARD_KEYS) <= set(d)
    assert js["flight_hours"] > 0 and js["designs"]["stub"]["detection_rate"] is not None
    # the stub sees the measured elevator position: every jam of >= 2 deg is visible to it
    assert js["designs"]["stub"]["detection_rate"] > 0
    assert res.isolable["stub"] == ("elevator", "aileron", "rudder")
    st = js["designs"]["stub"]
    assert st["sensors"] == list(OracleFreeDesign.sensors) and st["uses_surface_positions"] is True
    assert js["designs"]["thesis"]["uses_surface_positions"] is False
    for n in ("thesis", "stub"):
        t = js["targets"][n]
        for k in ("sensor_detection_rate", "sensor_isolation_accuracy"):
            assert set(t[k]) == {"value", "target", "met"}
        assert t["sensor_detection_rate"]["target"] == 0.95
    assert set(js) >= {"per_sensor", "confusion", "look_alikes",
                       "minimum_detectable_sensor_fault"}
    assert js["minimum_detectable_sensor_fault"]["q"] == pytest.approx(0.157, abs=0.01)
    files = write_outputs(res, tmp_path / "out")
    assert json.loads((tmp_path / "out" / "benchmark.json").read_text())["runs"] == 10
    assert (tmp_path / "out" / "detection_by_size.png").read_bytes()[:4] == b"\x89PNG"
    assert set(files) >= {"scoreboard", "json", "plot"}


# ------------------------------------------------------------------ command line
@pytest.mark.parametrize("argv, message", [
    (["--designs", "nope"], "unknown design 'nope'"),
    (["--false-alarms-per-hour", "0"], "must be positive"),
    (["--false-alarms-per-hour", "-0.5"], "must be positive"),
    (["--runs", "0"], "must be >= 1"),
    (["--scenario", "no_such_scenario"], "no such file"),
    (["--designs", ","], "names no design"),
])
def test_cli_errors_are_one_line_exit_2(capsys, argv, message):
    rc, out, err = run(capsys, "fdi", "benchmark", *argv, "--runs", "2") if "--runs" not in argv \
        else run(capsys, "fdi", "benchmark", *argv)
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1 and not out


def test_cli_unavailable_design_is_one_line(capsys, monkeypatch):
    monkeypatch.setitem(DESIGNS, "ghost", "toolbox.fdi.no_such_module:Ghost")
    rc, _, err = run(capsys, "fdi", "benchmark", "--designs", "ghost", "--runs", "2")
    assert rc == 2 and "not available" in err and len(err.strip().splitlines()) == 1
    from toolbox.fdi.benchmark.runner import available_designs

    assert "ghost" not in available_designs()


def test_cli_out_must_be_a_folder(capsys, tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    rc, _, err = run(capsys, "fdi", "benchmark", "--runs", "2", "--out", str(f))
    assert rc == 2 and "give a folder" in err


def test_cli_json_run(capsys, stub_design):
    rc, out, _ = run(capsys, "fdi", "benchmark", "--runs", "4", "--designs", "stub",
                     "--workers", "1", "--json")
    assert rc == 0
    d = json.loads(out)
    assert d["runs"] == 4 and set(d["designs"]) == {"stub"}
    assert {"false_alarms_per_hour", "false_alarms_per_hour_upper95", "detection_rate",
            "median_delay_s", "p95_delay_s", "isolation_accuracy", "isolation_accuracy_lower95",
            "estimate_error_median"} <= set(d["designs"]["stub"])


def test_benchmark_scores_do_not_depend_on_workers_or_blocks(stub_design):
    from toolbox.fdi.benchmark.runner import run_benchmark

    c = default_campaign(seed=2).scaled(6)
    a = run_benchmark(c, ["stub"], workers=1, block=6, progress=False).scores
    b = run_benchmark(c, ["stub"], workers=2, block=2, progress=False).scores
    pd.testing.assert_frame_equal(a, b)


def test_campaign_from_a_scenario_drops_its_failures():
    from toolbox.fdi.benchmark.campaign import campaign_from_scenario

    c = campaign_from_scenario("elevator_jam")
    assert c.rcfg.actuator_failures == () and c.rcfg.duration_s == 40
    assert c.fault_free_runs * 40 / 3600 >= 30.8 and c.onset_s[1] < 40
    assert c.seed == 3 and campaign_from_scenario("elevator_jam", seed=9).seed == 9


@pytest.mark.slow
def test_a_hundred_runs_of_the_default_with_every_baseline():
    from toolbox.fdi.benchmark.report import benchmark_json
    from toolbox.fdi.benchmark.runner import run_benchmark

    res = run_benchmark(default_campaign().scaled(100), ["thesis", "kalman", "ekf"], workers=2,
                        progress=False)
    js = benchmark_json(res)
    assert js["runs"] == 100 and set(js["designs"]) == {"thesis", "kalman", "ekf"}
    assert len(res.scores) == 300
    sc = res.scores
    by = {n: sc[sc["design"] == n].sort_values("run") for n in js["designs"]}
    ref = by["thesis"]
    hours = ref["fault_free_s"].sum() / 3600.0
    assert js["flight_hours"] == pytest.approx(hours)
    for n, d in js["designs"].items():
        g = by[n]
        # every design is scored on the same 100 runs ...
        assert list(g["run"]) == list(range(100))
        assert (g["faulty"].values == ref["faulty"].values).all()
        assert list(g["kind"].fillna("none")) == list(ref["kind"].fillna("none"))
        # ... and its scoreboard row is those runs' scores
        assert d["false_alarms_per_hour"] == pytest.approx(g["false_alarms"].sum() / hours)
        assert d["false_alarms_per_hour_upper95"] > d["false_alarms_per_hour"]
    for d in js["designs"].values():
        assert d["sensor_faulted_runs"] == 9 and d["sensor_detection_rate"] is not None
    kinds = set(js["per_kind"]["thesis"])
    assert {"jam", "runaway", "float", "loe", "oscillatory"} <= kinds
    assert {k for k in kinds if k.startswith("sensor:")} <= {
        "sensor:bias", "sensor:drift", "sensor:stuck", "sensor:noise", "sensor:scale"}
    assert len(kinds) > 5 and len(js["per_sensor"]["thesis"]) == 9


def test_analyse_with_the_range_sensors_gives_the_campaign_mdf(capsys):
    out = {}
    for flag in ([], ["--range-sensors"]):
        rc, text, _ = run(capsys, "fdi", "analyse", "--sensors", "p,q,r,phi,theta,psi,alpha",
                          "--false-alarms-per-hour", "0.01", "--no-placement", "--no-mso",
                          "--json", *flag)
        assert rc == 0
        out[bool(flag)] = json.loads(text)
    det = {True: out[True]["detectability"], False: out[False]["detectability"]}

    def mdf(d, f):
        return d[f]["mdf_best_window"] if isinstance(d, dict) else \
            next(r["mdf_best_window"] for r in d if r.get("fault") == f)

    # the range's gyro noise (0.03 deg/s) is three times the analysis' default (0.01)
    assert mdf(det[True], "q_sensor") == pytest.approx(3 * mdf(det[False], "q_sensor"), rel=0.05)
    assert mdf(det[True], "alpha_sensor") > 5 * mdf(det[False], "q_sensor")


def test_cli_variants(capsys, stub_design):
    rc, out, _ = run(capsys, "fdi", "benchmark", "--runs", "3", "--designs", "stub",
                     "--workers", "1", "--turbulence", "light", "--truth", "hifi", "--json")
    assert rc == 0
    c = json.loads(out)["campaign"]
    assert c["aero"] == "hifi" and c["turbulence"] == "light" and c["design_aero"] == "lofi"
    for argv, msg in ((["--turbulence", "heavy"], "invalid choice"),
                      (["--truth", "x"], "invalid choice")):
        rc, out, err = run(capsys, "fdi", "benchmark", "--runs", "2", *argv)
        assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1 and not out
