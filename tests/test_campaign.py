import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from toolbox.fdi.thesis import campaign as c
from toolbox.fdi.thesis import synthetic as syn
from toolbox.fdi.thesis import summaries as summ
from toolbox.fdi.decision.detection import chi2_detect
from toolbox.errors import InputError


def small_specs(seed=3):
    return (c.fault_free_specs(seed, 6)
            + c.make_specs(seed, 2, ["F1", "F6"], ["lock", "float"], onsets_s=[4.0],
                           duration_s=12.0, start_index=100))


def test_make_specs_grid_and_validation():
    specs = c.make_specs(7, 3, ["F1", "F2"], ["lock", "loe"], onsets_s=[5.0, 8.0],
                         magnitudes=[0.5], start_index=10)
    assert len(specs) == 2 * 2 * 2 * 3
    assert [s.index for s in specs] == list(range(10, 34))
    assert specs[0].fault_code == "F1" and specs[-1].fault_type == "loe" and specs[-1].onset_s == 8.0
    with pytest.raises(InputError, match="not before the end"):
        c.RunSpec(0, 1, "F1", "lock", onset_s=30.0, duration_s=30.0)
    with pytest.raises(InputError, match="both or neither"):
        c.RunSpec(0, 1, "F1", "none")
    with pytest.raises(InputError, match="seed"):
        c.RunSpec(0, -1)
    spec = c.RunSpec(0, 1, extra=(("vt_fps", 700.0),))
    assert spec.option("vt_fps") == 700.0 and spec.option("alt_ft", 5000.0) == 5000.0


def test_unknown_fault_code_and_type_raise():
    with pytest.raises(InputError, match="unknown fault type"):
        syn.synthetic_run(c.RunSpec(0, 1, "F1", "wobble"))
    with pytest.raises(InputError, match="unknown fault code"):
        syn.synthetic_run(c.RunSpec(0, 1, "F9", "lock"))
    with pytest.raises(InputError, match="residual generator"):
        syn.synthetic_run(c.RunSpec(0, 1, residual="magic"))


def test_same_numbers_whatever_the_number_of_workers():
    specs = small_specs()
    a = c.run_campaign(syn.synthetic_run, specs, workers=1)
    b = c.run_campaign(syn.synthetic_run, specs, workers=2, chunksize=3)
    pd.testing.assert_frame_equal(a, b)
    assert len(a) == len(specs)
    # distinct seeds give distinct runs
    other = c.run_campaign(syn.synthetic_run, small_specs(seed=4), workers=1)
    assert not np.array_equal(a["detection_time_s"].to_numpy(), other["detection_time_s"].to_numpy()) \
        or not (a["r_all"] == other["r_all"]).all()


def test_dask_executor_gives_the_same_numbers():
    distributed = pytest.importorskip("distributed", reason="dask distributed is not installed")
    specs = small_specs()
    a = c.run_campaign(syn.synthetic_run, specs, workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        b = c.run_campaign(syn.synthetic_run, specs, executor=client.get_executor())
    pd.testing.assert_frame_equal(a, b)


def test_harness_errors():
    specs = small_specs()
    with pytest.raises(InputError, match="distinct"):
        c.run_campaign(syn.synthetic_run, specs + specs[:1], workers=1)
    with pytest.raises(InputError, match="no runs"):
        c.run_campaign(syn.synthetic_run, [], workers=1)
    with pytest.raises(InputError, match="RunOutcome"):
        c.run_campaign(repr, specs[:1], workers=1)


def test_outcome_from_detection_counts():
    dt = 0.1
    r = np.zeros((100, 1))
    r[[12, 13, 30, 61]] = 10.0            # alarms before an onset at 5 s and one after
    det = chi2_detect(r, np.eye(1), dt_s=dt, window=2, pf=0.01)   # threshold 9.21
    out = c.outcome_from_detection(det, 5.0)
    assert out.alarm_episodes == 2        # samples 12-14 and 30-31 form two episodes
    assert out.early_alarm and out.detected
    assert out.detection_time_s == pytest.approx(6.1)
    assert out.fault_free_time_s == pytest.approx((50 - 1) * dt)
    assert out.n_disjoint == 25           # windows ending at 1, 3, ..., 49
    assert out.n_disjoint_exceed == 2     # windows (12, 13) and (30, 31)
    assert out.n_tests == 49 and out.n_exceed == 5   # samples 12, 13, 14, 30, 31
    assert out.dt_s == dt
    ff = c.outcome_from_detection(det, None)
    assert ff.alarm_episodes == 3 and ff.detection_time_s == pytest.approx(1.2)
    assert ff.n_disjoint == 50


def test_intervals():
    lo, hi = summ.clopper_pearson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** 0.1)
    lo, hi = summ.poisson_interval(0, 2.0)
    assert lo == 0.0 and hi == pytest.approx(-math.log(0.025) / 2.0)
    lo, hi = summ.poisson_interval(10, 1.0)
    assert stats.poisson.sf(9, lo) == pytest.approx(0.025) and stats.poisson.cdf(10, hi) == pytest.approx(0.025)


def crafted():
    rows = []
    for i, (code, det, t, iso) in enumerate([("F1", True, 5.1, "F1"), ("F1", True, 5.3, "F1"),
                                             ("F1", False, np.nan, "F2"), ("F2", True, 5.2, "F2"),
                                             ("F2", True, 5.4, "F1")]):
        rows.append(dict(index=i, fault_code=code, fault_type="lock", onset_s=5.0, detected=det,
                         detection_time_s=t, early_alarm=False, isolated_as=iso))
    for i in range(4):
        rows.append(dict(index=10 + i, fault_code="none", fault_type="none", onset_s=np.nan,
                         detected=i == 0, detection_time_s=1.0 if i == 0 else np.nan, early_alarm=False,
                         isolated_as="", alarm_episodes=2 if i == 0 else 0, fault_free_time_s=1800.0,
                         n_disjoint=1000, n_disjoint_exceed=1 if i == 0 else 0, pf=0.001, window_s=0.25,
                         n_tests=36000, n_exceed=9 if i == 0 else 0, dt_s=0.05))
    df = pd.DataFrame(rows)
    df["delay_s"] = df["detection_time_s"] - df["onset_s"]
    return df


def test_summaries_on_crafted_campaign():
    df = crafted()
    det = summ.detection_summary(df).set_index("fault_code")
    assert det.loc["F1", "detection_rate"] == pytest.approx(2 / 3)
    assert det.loc["F1", "median_delay_s"] == pytest.approx(0.2)
    assert det.loc["F1", "max_delay_s"] == pytest.approx(0.3)
    assert det.loc["F2", "median_delay_s"] == pytest.approx(0.3)
    iso = summ.isolation_summary(df).set_index("fault_code")
    assert iso.loc["F1", "isolation_accuracy"] == pytest.approx(2 / 3)
    assert iso.loc["F1", "accuracy_given_detection"] == pytest.approx(1.0)
    assert iso.loc["F2", "isolation_accuracy"] == pytest.approx(0.5)
    cm = summ.confusion_matrix(df)
    assert cm.loc["F1", "F2"] == 1 and cm.loc["F2", "F1"] == 1 and cm.loc["F1", "F1"] == 2
    fa = summ.false_alarm_summary(df)
    assert fa["flight_hours"] == pytest.approx(2.0)
    assert fa["false_alarms_per_hour"] == pytest.approx(1.0)
    assert fa["fa_per_hour_lo"] < 1.0 < fa["fa_per_hour_hi"]
    assert fa["disjoint_exceed_fraction"] == pytest.approx(1 / 4000)
    assert fa["nominal_per_hour_disjoint"] == pytest.approx(0.001 * 3600 / 0.25)
    assert fa["nominal_exceed_per_hour"] == pytest.approx(0.001 * 3600 / 0.05)
    assert fa["exceed_fraction"] == pytest.approx(9 / 144000)
    js = summ.summary_json(df)
    assert set(js) == {"faults", "false_alarms_per_hour", "runs"} and js["runs"] == 9
    assert js["faults"]["F1"] == {"type": "lock", "detection_rate": pytest.approx(2 / 3),
                                  "median_delay_s": pytest.approx(0.2), "max_delay_s": pytest.approx(0.3),
                                  "isolation_accuracy": pytest.approx(2 / 3)}


def test_synthetic_false_alarms_innovations_hold_pf_open_loop_does_not():
    kal = c.run_campaign(syn.synthetic_run, c.fault_free_specs(11, 60), workers=1)
    fa = summ.false_alarm_summary(kal)
    lo, hi = stats.binom.ppf([0.0005, 0.9995], fa["disjoint_windows"], fa["pf"])
    assert lo <= fa["disjoint_exceed"] <= hi
    opl = c.run_campaign(syn.synthetic_run, c.fault_free_specs(11, 60, residual="open-loop"), workers=1)
    fo = summ.false_alarm_summary(opl)
    assert fo["disjoint_exceed"] > hi
    assert fo["false_alarms_per_hour"] > fa["false_alarms_per_hour"]


def test_synthetic_faults_detected():
    specs = c.make_specs(5, 3, ["F1", "F2", "F3", "F7"], ["lock", "hardover"], onsets_s=[5.0])
    df = c.run_campaign(syn.synthetic_run, specs, workers=1)
    s = summ.detection_summary(df)
    assert (s["detection_rate"] == 1.0).all()
    assert (s["max_delay_s"] <= 0.5).all()
    assert (df.loc[df["detected"], "delay_s"] >= 0).all()


def test_batch_mode_gives_the_same_numbers():
    specs = small_specs()
    a = c.run_campaign(syn.synthetic_run, specs, workers=1)
    b = c.run_campaign(syn.synthetic_run_batch, specs, workers=1, batch_size=3)
    d = c.run_campaign(syn.synthetic_run_batch, specs, workers=2, batch_size=5)
    pd.testing.assert_frame_equal(a, b)
    pd.testing.assert_frame_equal(a, d)
    with pytest.raises(InputError, match="batch_size"):
        c.run_campaign(syn.synthetic_run_batch, specs, workers=1, batch_size=0)
