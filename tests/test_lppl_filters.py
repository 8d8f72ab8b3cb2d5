"""Qualification presets, the search box around them, crash types and alarm rules."""
import json
import math

import numpy as np
import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.errors import InputError
from toolbox.markets.lppl.backtest import (ALARM_RULES, CRASH_TYPES, BacktestOptions, alarm_positions,
                                           evaluate_signal, label_crashes, run_backtest, score_alarms)
from toolbox.markets.lppl.common import (DAYS_PER_YEAR, FILTER_PRESETS, FILTER_SOURCES, WIDE_BOX, filter_preset,
                                        on_search_edge, search_box)
from toolbox.markets.lppl.engine import EngineOptions, fit_end_dates
from toolbox.markets.lppl.scale import MultiScaleIndicator, MultiScaleOptions, multiscale_indicator

T1, T2 = 2000.0, 2002.0  # a window of two years
BASE = dict(tc=2002.1, m=0.5, omega=10.0, B=-1.0, C1=0.05, C2=0.0, rmse=0.01, t1=T1, t2=T2)


def _eval(name, on_edge=False, **kw):
    return filter_preset(name).evaluate(**{**BASE, **kw}, on_edge=on_edge)


def _omega_for(osc, tc=BASE["tc"], t1=T1, t2=T2):
    return 2 * math.pi * osc / math.log(abs((tc - t1) / (tc - t2)))


def _c_for(damping, m=BASE["m"], omega=BASE["omega"], B=BASE["B"]):
    return m * abs(B) / (omega * damping)


def test_the_base_fit_qualifies_under_every_preset():
    for name in FILTER_PRESETS:
        out = _eval(name)
        assert out["qualified"], (name, out)
        assert name in FILTER_SOURCES and filter_preset(name).name == name


E = 1e-7
# (preset, condition, parameters just inside, parameters just outside), every bound of every preset
CASES = [
    ("sornette2015", "ok_m", dict(m=0.01), dict(m=0.01 - E)),
    ("sornette2015", "ok_m", dict(m=1.2), dict(m=1.2 + E)),
    ("sornette2015", "ok_omega", dict(omega=2.0), dict(omega=2.0 - E)),
    ("sornette2015", "ok_omega", dict(omega=25.0), dict(omega=25.0 + E)),
    ("sornette2015", "ok_tc", dict(tc=T2 - 0.05 * 2 + 1e-9), dict(tc=T2 - 0.05 * 2 - 1e-6)),
    ("sornette2015", "ok_tc", dict(tc=T2 + 0.1 * 2), dict(tc=T2 + 0.1 * 2 + 1e-6)),
    ("sornette2015", "ok_oscillations", dict(omega=_omega_for(2.5 + E)), dict(omega=_omega_for(2.5 - E))),
    ("sornette2015", "ok_damping", dict(C1=_c_for(0.8 + E)), dict(C1=_c_for(0.8 - E))),
    ("sornette2015", "ok_rel_error", dict(rmse=0.05), dict(rmse=0.05 + E)),
    ("lppls", "ok_m", dict(m=E), dict(m=0.0)),
    ("lppls", "ok_m", dict(m=1.0 - E), dict(m=1.0)),
    ("lppls", "ok_omega", dict(omega=2.0 + E, C1=0.01), dict(omega=2.0, C1=0.01)),
    ("lppls", "ok_omega", dict(omega=15.0 - E), dict(omega=15.0)),
    # dt = 2 years: the 60-day and 252-day caps bind (calendar days of lppls's time axis)
    ("lppls", "ok_tc", dict(tc=T2 - 60 / DAYS_PER_YEAR + 1e-6), dict(tc=T2 - 60 / DAYS_PER_YEAR - 1e-6)),
    ("lppls", "ok_tc", dict(tc=T2 + 252 / DAYS_PER_YEAR - 1e-6), dict(tc=T2 + 252 / DAYS_PER_YEAR + 1e-6)),
    # dt = 0.2 years: half the window binds
    ("lppls", "ok_tc", dict(t1=T2 - 0.2, tc=T2 + 0.1 - 1e-6), dict(t1=T2 - 0.2, tc=T2 + 0.1 + 1e-6)),
    ("lppls", "ok_tc", dict(t1=T2 - 0.2, tc=T2 - 0.1 + 1e-6), dict(t1=T2 - 0.2, tc=T2 - 0.1 - 1e-6)),
    ("lppls", "ok_oscillations", dict(omega=_omega_for(2.5 + E)), dict(omega=_omega_for(2.5))),
    ("lppls", "ok_oscillations", dict(tc=T2 + 1e-3), dict(tc=T2 - 1e-3)),  # undefined inside the window
    ("lppls", "ok_damping", dict(C1=_c_for(0.5 + E)), dict(C1=_c_for(0.5))),
    ("legacy", "ok_m", dict(m=0.01), dict(m=0.01 - E)),
    ("legacy", "ok_m", dict(m=0.99), dict(m=0.99 + E)),
    ("legacy", "ok_omega", dict(omega=2.0, C1=0.01), dict(omega=2.0 - E, C1=0.01)),
    ("legacy", "ok_omega", dict(omega=15.0), dict(omega=15.0 + E)),
    ("legacy", "ok_tc", dict(tc=T2 + 0.2 * 2), dict(tc=T2 + 0.2 * 2 + 1e-6)),
    ("legacy", "ok_tc", dict(tc=T2 + 1e-9), dict(tc=T2 - 1e-6)),
    ("legacy", "ok_oscillations", dict(omega=_omega_for(2.5 + E)), dict(omega=_omega_for(2.5 - E))),
    ("legacy", "ok_damping", dict(C1=_c_for(0.5 + E)), dict(C1=_c_for(0.5 - E))),
    ("legacy", "ok_rel_error", dict(rmse=0.05), dict(rmse=0.05 + E)),
]


@pytest.mark.parametrize("name,flag,inside,outside", CASES)
def test_each_bound_on_both_sides(name, flag, inside, outside):
    a, b = _eval(name, **inside), _eval(name, **outside)
    assert a[flag] is True or a[flag] == True, (a, inside)  # noqa: E712 (numpy bools)
    assert not b[flag], (b, outside)
    for out in (a, b):
        assert out["qualified"] == all(v for k, v in out.items() if k.startswith("ok_"))
    assert not b["qualified"]


def test_lppls_has_no_relative_error_bound_and_sornette_has():
    assert _eval("lppls", rmse=10.0)["ok_rel_error"]
    assert not _eval("sornette2015", rmse=10.0)["ok_rel_error"]


@pytest.mark.parametrize("name", FILTER_PRESETS)
def test_no_trend_never_qualifies(name):
    # C = 0 (no oscillation: damping infinite), so only the trend decides
    flat = _eval(name, B=0.0, C1=0.0)
    assert not flat["ok_trend"] and not flat["qualified"]
    d = abs(abs(BASE["tc"] - T1) ** 0.5 - abs(BASE["tc"] - T2) ** 0.5)
    assert not _eval(name, B=-0.01 / d * (1 - 1e-6), C1=0.0)["ok_trend"]
    assert _eval(name, B=-0.01 / d * (1 + 1e-6), C1=0.0)["ok_trend"]


@pytest.mark.parametrize("name", ["sornette2015", "lppls"])
def test_a_fit_on_the_search_edge_never_qualifies(name):
    assert _eval(name)["qualified"] and not _eval(name, on_edge=True)["qualified"]
    assert not _eval(name, on_edge=True)["ok_search_edge"]
    # the legacy preset (kept for comparison) does not reject it: its box lies inside its filter
    assert _eval("legacy", on_edge=True)["qualified"]


def test_the_wide_box_contains_the_published_filters():
    lb, ub = WIDE_BOX.box(2.0)
    f = filter_preset("sornette2015")
    assert lb[0] < f.tc_frac[0] and f.tc_frac[1] < ub[0]
    assert lb[1] <= f.m[0] and f.m[1] < ub[1] and lb[2] < f.omega[0] and f.omega[1] < ub[2]
    assert search_box("sornette2015") == WIDE_BOX and search_box("lppls") == WIDE_BOX
    assert on_search_edge([lb[0], 1.0, 10.0], lb, ub) and on_search_edge([0.0, ub[1], 10.0], lb, ub)
    assert not on_search_edge([0.0, 1.0, 10.0], lb, ub)


def test_unknown_preset_is_an_input_error():
    with pytest.raises(InputError, match="unknown filter preset 'nope'"):
        filter_preset("nope")
    with pytest.raises(InputError):
        EngineOptions.preset("nope")


@pytest.mark.parametrize("cmd", [["lppl", "indicator", "--index", "djia", "--start", "1920-01-02",
                                  "--end", "1921-06-30"],
                                 ["lppl", "backtest", "--index", "djia", "--quick"],
                                 ["lppl", "scan", "djia"]])
def test_unknown_preset_one_line_exit_2(capsys, cmd):
    rc = main(cmd + ["--filter", "nope"])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "unknown filter preset 'nope'" in err


@pytest.fixture(scope="module")
def djia():
    from toolbox.markets.data import load_index
    from toolbox.markets.lppl import decimal_year

    s = load_index("djia")
    return s, decimal_year(s.index), s.to_numpy()


def test_engine_rows_never_qualify_on_the_edge(djia):
    s, t, p = djia
    lengths = list(range(400, 124, -25))
    ends = [8_000, 20_000, 26_000, 30_000]
    rows = fit_end_dates(s.index, p, t, ends, lengths, EngineOptions())
    df = pd.DataFrame(rows)
    assert df["on_edge"].any()  # the wide box still has optima on its edge: they must not count
    assert not (df["on_edge"] & df["qualified"]).any()
    # the qualification of a stored fit table gives the rows' own verdicts
    np.testing.assert_array_equal(EngineOptions().filters.qualify(df), df["qualified"].to_numpy(bool))
    # and tc may fall before t2 in the wide box (|tc - t|)
    assert (df["tc"] < t[np.repeat(ends, len(lengths))]).any()


def test_wide_box_screen_equals_a_least_squares_reference(djia):
    from toolbox.markets.lppl.engine import screen_end_date

    s, t, p = djia
    y = np.log(p[:20_001])
    lengths = [400, 250, 125]
    for kernel in ("c", "numpy"):
        sse, (dtc, m, om) = screen_end_date(t[:20_001], y, lengths, EngineOptions(kernel=kernel))
        assert (dtc < 0).any() and (dtc > 0).any()
        rng = np.random.default_rng(1)
        n = 0
        while n < 12:
            k = int(rng.integers(3))
            i, j, w = (int(rng.integers(v)) for v in sse.shape[1:])
            if not np.isfinite(sse[k, i, j, w]) or m[j] < 0.05:  # outside the box; ill-conditioned m ~ 0.01
                continue
            L = lengths[k]
            tw, yw = t[20_001 - L:20_001], y[-L:]
            dt = np.abs(tw[-1] + dtc[i] - tw)
            f = dt ** m[j]
            X = np.column_stack([np.ones(L), f, f * np.cos(om[w] * np.log(dt)), f * np.sin(om[w] * np.log(dt))])
            q, _ = np.linalg.qr(X)
            r = yw - q @ (q.T @ yw)
            assert sse[k, i, j, w] == pytest.approx(float(r @ r), rel=1e-7)
            n += 1


def _flat(n=900):
    return pd.Series(np.full(n, 100.0), index=pd.bdate_range("2001-01-01", periods=n), name="flat")


@pytest.mark.parametrize("name", FILTER_PRESETS)
def test_flat_price_has_no_qualified_bubble(name):
    opts = MultiScaleOptions(window_min=125, window_max=250, window_step=25, day_step=50,
                             engine=EngineOptions.preset(name))
    ind = multiscale_indicator(_flat(), options=opts, workers=1, progress=False)
    assert len(ind.table) > 3
    assert not ind.fits["qualified"].any()
    assert (ind.table["pos_conf"] == 0).all() and (ind.table["neg_conf"] == 0).all()


def test_scan_of_a_flat_price_reads_no_bubble(tmp_path, capsys):
    f = tmp_path / "constant.csv"
    _flat().rename_axis("date").rename("close").to_csv(f)
    rc = main(["lppl", "scan", str(f), "--window-min", "125", "--window-max", "250", "--window-step", "25",
               "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    d = json.loads(out)
    assert d["filter"] == "sornette2015" and d["qualified_on_search_edge"] == 0
    assert d["ranking"][0]["pos_conf"] == 0 and d["ranking"][0]["neg_conf"] == 0


def test_a_results_folder_of_another_preset_is_refused(tmp_path, djia):
    s = djia[0].loc["1920-01-01":"1922-12-31"]
    opts = MultiScaleOptions(window_min=125, window_max=200, window_step=75, day_step=100)
    multiscale_indicator(s, options=opts, out=tmp_path / "r", workers=1, progress=False)
    cfg = json.loads((tmp_path / "r" / "config.json").read_text())
    assert cfg["filter"] == "sornette2015" and "t2 -0.2 dt" in cfg["search_box"]
    other = MultiScaleOptions(window_min=125, window_max=200, window_step=75, day_step=100,
                              engine=EngineOptions.preset("legacy"))
    with pytest.raises(InputError, match="other settings"):
        multiscale_indicator(s, options=other, resume=tmp_path / "r", workers=1, progress=False)


def _path(points):
    days = np.arange(points[-1][0] + 1)
    lv = np.interp(days, [d for d, _ in points], np.log([v for _, v in points]))
    return pd.Series(np.exp(lv), index=pd.bdate_range("2000-01-03", periods=days.size))


def test_crash_labels_run_up_top_and_mid_drawdown():
    from toolbox.markets.crashes import CrashRule, find_daily_crashes

    # a run-up to day 400, a crash (-20% in 30 days), a weak rebound, a second leg down (-20%)
    s = _path([(0, 100), (400, 200), (430, 160), (480, 170), (510, 136), (800, 150)])
    c = find_daily_crashes(s, CrashRule(drop=0.15, max_days=60))
    assert list(c["peak_date"]) == [s.index[400], s.index[480]]
    assert list(label_crashes(s, c)) == ["run_up_top", "mid_drawdown"]


def test_alarm_rules_on_a_signal_already_high_at_the_start():
    # the signal crosses at day 10 and stays high to day 199: at the start of the crash's
    # horizon (days 90..149) it is already high, so no crossing falls inside it
    pos = np.arange(300)
    sig = np.where((pos >= 10) & (pos < 200), 0.9, 0.0)
    assert list(alarm_positions(pos, sig, 0.5, 20, "crossing")) == [10]
    assert list(alarm_positions(pos, sig, 0.5, 20, "above")) == list(range(10, 200, 20))
    crash = np.array([150])
    opts = BacktestOptions(horizons=(60,), min_gap=20)
    th = np.full(pos.size, 0.5)
    for rule, detected in (("crossing", 0), ("above", 1)):
        al = alarm_positions(pos, sig, th, 20, rule)
        warn = pos[sig > th] if rule == "above" else None
        sc = score_alarms(al, crash, 60, 0, 299, warn=warn)
        assert sc.detected == detected
    # the lead time under "above": from the first day of the horizon above the threshold (day 90)
    sc = score_alarms(alarm_positions(pos, sig, th, 20, "above"), crash, 60, 0, 299, warn=pos[sig > th])
    assert sc.lead_times == (60,)
    # thresholds chosen in-sample: a slowly falling high signal, crossed once at day 10
    graded = np.where((pos >= 10) & (pos < 200), 0.9 - 0.1 * (pos - 10) / 190, 0.05 * pos / 300)
    sc, _, _ = evaluate_signal(pos, graded, crash, 60, 0, 299, "in-sample", opts, "above")
    assert sc.detected == 1
    sc, _, _ = evaluate_signal(pos, graded, crash, 60, 0, 299, "in-sample", opts, "crossing")
    assert sc.detected == 0
    with pytest.raises(InputError):
        alarm_positions(pos, sig, 0.5, 20, "sometimes")


def test_backtest_json_by_crash_type_and_rule():
    s = _path([(0, 100), (400, 200), (430, 160), (480, 170), (510, 136), (900, 150), (1300, 260),
               (1330, 200), (1600, 230)])
    idx = s.index[260:]
    rng = np.random.default_rng(0)
    tb = pd.DataFrame({"price": s.loc[idx].to_numpy(), "n_fits": 1, "pos_conf": rng.uniform(0, 1, idx.size),
                       "neg_conf": 0.0}, index=idx)
    fits = pd.DataFrame({"end": idx, "qualified": rng.uniform(size=idx.size) < 0.3,
                         "on_edge": rng.uniform(size=idx.size) < 0.5})
    ind = MultiScaleIndicator(fits=fits, table=tb, seconds=0.0, fits_computed=0,
                              options=MultiScaleOptions(engine=EngineOptions.preset("legacy")))
    d = run_backtest(s, indicator=ind, options=BacktestOptions(horizons=(60,), n_random=20), evaluation="in-sample")
    keys = {"alarms", "hit_rate", "precision", "false_alarms_per_year", "auroc", "lead_time_days_median",
            "baselines", "by_horizon", "alarm_rule", "threshold"}
    assert d["filter"] == "legacy" and d["alarm_rule"] == "crossing"
    assert d["qualified_on_search_edge"] == int((fits["qualified"] & fits["on_edge"]).sum()) > 0
    assert set(d["by_alarm_rule"]) == set(ALARM_RULES)
    for rule in ALARM_RULES:
        r = d["by_alarm_rule"][rule]
        assert r["alarm_rule"] == rule and keys <= set(r)
        assert set(r["by_crash_type"]) == set(CRASH_TYPES)
        for t in CRASH_TYPES:
            assert keys <= set(r["by_crash_type"][t]) and r["by_crash_type"][t]["alarm_rule"] == rule
            assert {"random", "trailing_return", "realised_volatility"} == set(r["by_crash_type"][t]["baselines"])
    assert set(d["by_crash_type"]) == set(CRASH_TYPES)
    assert d["crash_types"]["run_up_top"] == 2 and d["crash_types"]["mid_drawdown"] == 1
    assert [c["type"] for c in d["crashes"]] == ["run_up_top", "mid_drawdown", "run_up_top"]
    n = {t: d["by_crash_type"][t]["crashes_scored"] for t in CRASH_TYPES}
    assert n["run_up_top"] + n["mid_drawdown"] == d["by_horizon"]["60"]["crashes_scored"]


@pytest.mark.parametrize("name", FILTER_PRESETS)
def test_table_qualification_equals_the_fit_by_fit_verdicts(name):
    rng = np.random.default_rng(4)
    n = 400
    end = pd.Timestamp("2002-01-01")
    start = end - pd.to_timedelta(rng.integers(150, 1100, n), unit="D")
    from toolbox.markets.lppl.common import decimal_year

    t1, t2 = decimal_year(start), decimal_year([end] * n)
    span = t2 - t1
    fits = pd.DataFrame({"start": start, "end": end, "tc": t2 + rng.uniform(-0.25, 0.55, n) * span,
                         "m": rng.uniform(0, 1.4, n), "omega": rng.uniform(1, 30, n), "B": -rng.uniform(0, 1, n),
                         "C1": rng.uniform(-0.1, 0.1, n), "C2": rng.uniform(-0.1, 0.1, n),
                         "rmse": rng.uniform(0, 0.08, n), "on_edge": rng.uniform(size=n) < 0.2})
    f = filter_preset(name)
    want = [f.evaluate(*fits.loc[i, ["tc", "m", "omega", "B", "C1", "C2", "rmse"]], t1[i], t2[i],
                       on_edge=bool(fits.loc[i, "on_edge"]))["qualified"] for i in range(n)]
    got = f.qualify(fits)
    assert 0 < got.sum() < n
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("name", ["sornette2015", "legacy"])
def test_indicator_json_names_the_preset_and_counts_edge_fits(capsys, name):
    rc = main(["lppl", "indicator", "--index", "djia", "--start", "1928-01-03", "--end", "1929-10-31",
               "--window", "250", "--smallest", "149", "--outer-step", "60", "--inner-step", "50",
               "--workers", "1", "--filter", name, "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    d = json.loads(out)
    assert d["filter"] == name
    assert {"qualified_on_search_edge", "qualified_fits", "share_on_search_edge"} <= set(d)
    if name == "sornette2015":
        assert d["qualified_on_search_edge"] == 0


def test_scan_json_names_the_preset_asked_for(tmp_path, capsys):
    f = tmp_path / "constant.csv"
    _flat().rename_axis("date").rename("close").to_csv(f)
    rc = main(["lppl", "scan", str(f), "--window-min", "125", "--window-max", "250", "--window-step", "25",
               "--filter", "legacy", "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert json.loads(out)["filter"] == "legacy"


def test_backtest_json_names_the_preset_asked_for(tmp_path, capsys):
    f = tmp_path / "path.csv"
    s = _path([(0, 100), (400, 200), (430, 160), (480, 170), (510, 136), (700, 150)])
    s.rename_axis("date").rename("close").to_csv(f)
    rc = main(["lppl", "backtest", "--input", str(f), "--date-column", "date", "--value-column", "close",
               "--window-min", "125", "--window-max", "250",
               "--window-step", "125", "--day-step", "50", "--horizon", "60", "--workers", "1",
               "--filter", "lppls", "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    d = json.loads(out)
    assert d["filter"] == "lppls" and d["qualified_on_search_edge"] == 0
    assert set(d["by_crash_type"]) == set(CRASH_TYPES)
