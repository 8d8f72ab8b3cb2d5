"""bench.fdi: the figures it reports (a tiny campaign; speed is judged in the bench
itself, never here)."""
import json

import bench.fdi as bf


def test_measure_reports_rates(monkeypatch):
    monkeypatch.setattr(bf, "QUICK_RUNS", 20)
    monkeypatch.setattr(bf, "BENCHMARK_QUICK_RUNS", 4)
    monkeypatch.setattr(bf, "BENCHMARK_REPEATS", 2)
    r = bf.measure(quick=True)
    assert r["runs"] == 20 and r["workers"] == 2
    assert r["runs_per_s"] > 0 and r["campaign_s"] > 0
    assert r["time_for_10000_extrapolated"] is True
    assert r["time_for_10000_runs_s"] > r["campaign_s"]          # 10,000 runs take longer than 20
    assert r["meets_target"] == (r["time_for_10000_runs_s"] <= r["target_s"])
    # the false-alarm figures are those of the same campaign run by the library
    from toolbox.fdi.thesis.campaign import fault_free_specs
    from toolbox.fdi.thesis.pipeline import FDIConfig, calibrate, run_fdi_campaign
    from toolbox.fdi.thesis.summaries import false_alarm_summary

    cfg = FDIConfig()
    df = run_fdi_campaign(cfg, calibrate(cfg), fault_free_specs(bf.SEED, 20, cfg.duration_s, "kalman"),
                          workers=1, progress=False)
    fa = false_alarm_summary(df)
    assert r["false_alarms_per_hour"] == fa["false_alarms_per_hour"] and r["pf"] == 0.001
    assert r["flight_hours"] == fa["flight_hours"]
    # the scoreboard's projection: medians of the repeats
    assert r["benchmark_repeats"] == 2 and len(r["benchmark_wall_full_s_repeats"]) == 2
    assert min(r["benchmark_wall_full_s_repeats"]) <= r["benchmark_wall_full_s"] \
        <= max(r["benchmark_wall_full_s_repeats"])
    assert r["benchmark_target_s"] == 300.0
    if "ekf" in r["benchmark_design_s_per_run"]:
        assert r["ekf_batched_s_per_run"] > 0 and r["ekf_loop_s_per_run"] > 0
        assert abs(r["ekf_speedup"] - r["ekf_loop_s_per_run"] / r["ekf_batched_s_per_run"]) < 1e-9
    json.dumps(r)
