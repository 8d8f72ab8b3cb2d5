"""Crash finder, alarm scorer, backtest JSON, bad input and interrupts of the LPPL commands."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.errors import InputError
from toolbox.markets.crashes import CrashRule, find_daily_crashes
from toolbox.markets.lppl.backtest import (BacktestOptions, alarm_positions, run_backtest, score_alarms,
                                           SCORE_KEYS)
from toolbox.markets.lppl.scale import MultiScaleIndicator, MultiScaleOptions

ROOT = Path(__file__).resolve().parents[1]


def _path(points):
    """A piecewise log-linear price through (day, level) points, one close per business day."""
    days = np.arange(points[-1][0] + 1)
    lv = np.interp(days, [d for d, _ in points], np.log([v for _, v in points]))
    return pd.Series(np.exp(lv), index=pd.bdate_range("2000-01-03", periods=days.size))


def test_peak_crashes_found_at_their_peaks():
    # +50% to day 200, -20% in 30 days (a crash), up, -10% (not one), up, -25% over 250 days (too slow)
    s = _path([(0, 100), (200, 150), (230, 120), (400, 160), (420, 144), (600, 200), (850, 150), (900, 160)])
    c = find_daily_crashes(s, CrashRule(drop=0.15, max_days=60))
    assert list(c["peak_date"]) == [s.index[200]]
    assert c["trough_date"].iloc[0] == s.index[230] and c["depth"].iloc[0] == pytest.approx(0.2, abs=1e-9)
    slow = find_daily_crashes(s, CrashRule(drop=0.15, max_days=300))
    assert list(slow["peak_date"]) == [s.index[200], s.index[600]]


def test_epsilon_drawdowns_ignore_small_rebounds():
    rng = np.random.default_rng(0)
    base = _path([(0, 100), (300, 200), (330, 150), (600, 260), (610, 250), (900, 300)])
    noisy = base * np.exp(rng.normal(0, 0.002, base.size))
    c = find_daily_crashes(noisy, CrashRule(kind="epsilon", drop=0.15, epsilon_sigma=3.0))
    assert len(c) == 1
    assert abs(noisy.index.get_loc(c["peak_date"].iloc[0]) - 300) <= 3
    assert c["depth"].iloc[0] == pytest.approx(0.25, abs=0.02)


def test_alarm_crossings_and_gap():
    pos = np.arange(10) * 10
    sig = np.array([0, .6, .7, 0, .8, 0, .9, .9, 0, .7])
    assert list(alarm_positions(pos, sig, 0.5, 0)) == [10, 40, 60, 90]
    assert list(alarm_positions(pos, sig, 0.5, 25)) == [10, 40, 90]


def test_scorer_on_hand_made_alarms():
    crashes = np.array([100, 300])
    sc = score_alarms(np.array([50, 200, 290]), crashes, 60, 0, 1000)
    assert sc.hits == 2 and len(sc.alarms) == 3 and sc.detected == 2
    assert sc.hit_rate == 1.0 and sc.precision == pytest.approx(2 / 3)
    assert sc.lead_time_days_median == 30.0  # leads 50 and 10
    assert sc.false_alarms_per_year == pytest.approx(1 / ((1000 - 60 + 1) / 252))
    late = score_alarms(np.array([980]), crashes, 60, 0, 1000)  # outcome not observed: not scored
    assert late.alarms == () and np.isnan(late.precision)
    with pytest.raises(InputError):
        score_alarms(np.array([1]), crashes, 0, 0, 1000)


def test_crash_warnings_on_hand_made_alarms():
    from toolbox.markets.lppl.backtest import crash_warnings

    dates = pd.bdate_range("2000-01-03", periods=1000)
    crashes = pd.DataFrame({"peak_date": dates[[100, 300, 500, 30]], "depth": [0.2, 0.3, 0.25, 0.4]})
    alarms = dates[[50, 70, 200, 290, 980]]
    w = crash_warnings(dates, crashes, alarms, 60)
    # the crash at day 30 has no full horizon before it: not scored (as in score_alarms)
    assert list(w["peak_date"]) == list(dates[[100, 300, 500]])
    assert list(w["warned"]) == [True, True, False]
    assert w["lead_days"].iloc[0] == 50.0 and w["alarms_in_horizon"].iloc[0] == 2  # earliest of 50 and 70
    assert w["lead_days"].iloc[1] == 10.0 and np.isnan(w["lead_days"].iloc[2])
    sc = score_alarms(dates.get_indexer(alarms), dates.get_indexer(crashes["peak_date"]), 60, 0, 999)
    assert sc.detected == int(w["warned"].sum()) and sc.crashes == len(w)
    with pytest.raises(InputError, match="horizon"):
        crash_warnings(dates, crashes, alarms, 0)
    with pytest.raises(InputError, match="trading days"):
        crash_warnings(dates, crashes, [pd.Timestamp("1999-01-01")], 60)


def test_backtest_json_keys_on_a_given_indicator():
    s = _path([(0, 100), (300, 180), (330, 140), (700, 220), (720, 180), (1500, 300)])
    idx = s.index[100::5]
    conf = pd.Series(0.0, index=idx)
    conf[(idx > s.index[250]) & (idx < s.index[300])] = 0.6  # bubble before the first crash
    conf[(idx > s.index[650]) & (idx < s.index[700])] = 0.6
    tb = pd.DataFrame({"price": s.reindex(idx), "n_fits": 10, "pos_conf": conf, "neg_conf": 0.0})
    ind = MultiScaleIndicator(fits=pd.DataFrame({"end": idx}), table=tb, seconds=0.0, fits_computed=0,
                              options=MultiScaleOptions())
    d = run_backtest(s, indicator=ind, evaluation="in-sample", options=BacktestOptions(horizons=(60, 250), n_random=20))
    keys = {"crashes", "alarms", "hit_rate", "precision", "false_alarms_per_year", "auroc",
            "lead_time_days_median", "evaluation", "baselines", "fits", "seconds"}
    assert keys <= set(d)
    assert [c["peak_date"] for c in d["crashes"]] == [str(s.index[300].date()), str(s.index[700].date())]
    assert d["hit_rate"] == 1.0 and d["precision"] == 1.0 and d["auroc"] > 0.8
    assert set(d["baselines"]) == {"random", "trailing_return", "realised_volatility"}
    for b in d["baselines"].values():
        assert set(SCORE_KEYS) <= set(b)
    assert set(d["by_horizon"]) == {"60", "250"}


def _run(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def _csv(tmp_path, rows, name="x.csv"):
    p = tmp_path / name
    p.write_text("Date,Close\n" + "".join(f"{d},{v}\n" for d, v in rows))
    return p


def test_bad_input_one_line_exit_2(tmp_path, capsys):
    short = _csv(tmp_path, [(d.date(), 100 + i) for i, d in enumerate(pd.bdate_range("2020-01-01", periods=80))])
    cases = [
        (["lppl", "backtest", "--input", str(short), "--date-column", "Date", "--value-column", "Close"],
         "fewer than the smallest window"),
        (["lppl", "backtest", "--index", "sp500", "--horizon", "0"], "at least 1 trading day"),
        (["lppl", "backtest", "--index", "sp500", "--horizon", "60", "x"], "invalid horizon"),
    ]
    unsorted = _csv(tmp_path, [("2020-01-02", 1), ("2020-01-06", 2), ("2020-01-03", 3)], "u.csv")
    cases.append((["lppl", "backtest", "--input", str(unsorted), "--date-column", "Date", "--value-column", "Close"],
                  "dates must be sorted"))
    dmy = _csv(tmp_path, [("02/01/1985", 1), ("03/01/1985", 2)], "dmy.csv")
    cases.append((["lppl", "fit", "--input", str(dmy), "--date-column", "Date", "--value-column", "Close",
                   "--start", "1985-01-01", "--end", "1985-02-01"], "dates must be YYYY-MM-DD"))
    cases.append((["lppl", "scan", str(tmp_path / "nothing.csv")], "no such file"))
    for argv, msg in cases:
        rc, out, err = _run(capsys, argv)
        assert rc == 2, (argv, err)
        assert msg in err and len(err.strip().splitlines()) == 1, (argv, err)


@pytest.mark.parametrize("suffix", [" 16:00:00", "T00:00:00+05:00"])
def test_csv_dates_with_times_and_zones_are_days(tmp_path, capsys, suffix):
    from toolbox.markets.data import load_index

    s = load_index("sp500").loc["1985-01-02":"1987-10-02"]
    p = _csv(tmp_path, [(f"{d.date()}{suffix}", v) for d, v in s.items()])
    rc, out, err = _run(capsys, ["lppl", "fit", "--input", str(p), "--date-column", "Date", "--value-column", "Close",
                                 "--start", "1985-01-02", "--end", "1987-10-02", "--json"])
    assert rc == 0, err
    assert json.loads(out)["n_obs"] == 696


def test_dmy_dates_with_an_explicit_format(tmp_path):
    from toolbox.markets.data import load_csv

    p = _csv(tmp_path, [("02/01/1985", 1), ("14/01/1985", 2), ("01/11/1985", 3)])
    s = load_csv(p, "Date", "Close", date_format="%d/%m/%Y")
    assert list(s.index) == [pd.Timestamp("1985-01-02"), pd.Timestamp("1985-01-14"), pd.Timestamp("1985-11-01")]


def test_sigint_stops_indicator_within_2s_and_resume_matches(tmp_path):
    out = tmp_path / "run"
    argv = ["lppl", "indicator", "--index", "sp500", "--start", "1986-01-02", "--end", "1987-03-31",
            "--window-max", "140", "--window-min", "100", "--window-step", "20", "--day-step", "4", "--chunk-days", "2",
            "--workers", "1"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "toolbox", *argv, "--out", str(out), "--json"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t_end = time.time() + 60
    while time.time() < t_end and not list(out.glob("fits_*.parquet")):
        time.sleep(0.05)
    assert list(out.glob("fits_*.parquet")), "no chunk written"
    t0 = time.time()
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
    finally:
        proc.kill()
    assert time.time() - t0 < 2.0
    assert proc.returncode == 130, proc.stderr.read()
    assert not list(out.glob("*.tmp"))
    from toolbox.cli import main as cli

    import io
    import contextlib
    buf1, buf2 = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf1):
        assert cli([*argv, "--resume", str(out), "--json"]) == 0
    with contextlib.redirect_stdout(buf2):
        assert cli([*argv, "--json"]) == 0
    a, b = json.loads(buf1.getvalue()), json.loads(buf2.getvalue())
    assert 0 < a["fits_computed"] < a["n_fits"]
    for k in ("end_dates", "pos_conf", "neg_conf", "price", "n_fits"):
        assert a[k] == b[k]
    runs = json.loads((out / "runs.json").read_text())  # the interrupted run, then the resumed one
    assert a["recorded_runs"] == runs and "recorded_runs" in b and b["recorded_runs"] == []  # no folder: no record
    assert [r["finished"] for r in runs] == [False, True]
    assert runs[0]["fits_computed"] + runs[1]["fits_computed"] == a["n_fits"]


def test_scan_ranks_series_by_bubble_state(tmp_path, capsys):
    from toolbox.markets.data import load_index

    d = tmp_path / "csvs"
    d.mkdir()
    sp = load_index("sp500")
    sp.loc["1986-01-02":"1987-08-25"].rename("close").rename_axis("date").to_csv(d / "sp_1987.csv")
    sp.loc["1988-01-04":"1989-06-30"].rename("Close").rename_axis("Date").to_csv(d / "sp_1989.csv")
    rc, out, err = _run(capsys, ["lppl", "scan", str(d), "--window-min", "100", "--window-max", "140",
                                 "--window-step", "20", "--json"])
    assert rc == 0, err
    res = json.loads(out)
    names = [r["name"] for r in res["ranking"]]
    assert sorted(names) == ["sp_1987", "sp_1989"]
    assert [r["rank"] for r in res["ranking"]] == [1, 2]
    confs = [r["pos_conf"] for r in res["ranking"]]
    assert confs == sorted(confs, reverse=True) and all(r["n_fits"] == 3 for r in res["ranking"])
    assert {r["name"]: r["date"] for r in res["ranking"]}["sp_1987"] == "1987-08-25"
