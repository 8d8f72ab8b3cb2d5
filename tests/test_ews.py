"""Early warning system: grid arithmetic, thresholds, composite, walk-forward honesty."""
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st

from toolbox.errors import DataError, FitError, InputError
from toolbox.markets.ews import (CompositeOptions, CrashDefinition, EWSOptions, IndicatorSpec, KOfNSpec, Threshold,
                         auroc, composite_index, crash_ahead, crash_flags, episode_onsets, find_crashes,
                         fit_indicator, fit_klr_threshold, fit_weights, grid_metrics, optimise_weights,
                         run_ews, us_indicator_specs, with_klr_thresholds)

NAN = np.nan


# ---------------------------------------------------------------- grid arithmetic by hand
def test_labels_hand_case():
    onset = np.zeros(10, bool)
    onset[5] = True
    y = crash_ahead(onset, 2)
    np.testing.assert_array_equal(y[:8], [0, 0, 0, 1, 1, 0, 0, 0])
    assert np.isnan(y[8:]).all()  # horizon not yet observed: not scored


def test_grid_hand_case():
    onset = np.zeros(10, bool)
    onset[5] = True
    y = crash_ahead(onset, 2)
    sig = np.array([0, 1, 0, 1, 0, 0, 1, NAN, 1, 0])
    m = grid_metrics(sig, y, onset, 2)
    assert (m.A, m.B, m.C, m.D) == (1, 2, 1, 3)
    assert m.A + m.B + m.C + m.D == m.months_scored == 7
    assert (m.crashes_detected, m.total_crashes) == (1, 1)
    assert m.a_ac == pytest.approx(0.5)
    assert m.b_bd == pytest.approx(0.4)
    assert m.nsr == pytest.approx(0.8)
    assert m.a_ab == pytest.approx(1 / 3)
    # Alessi-Detken, mu = 0.5: loss 0.5*0.5 + 0.5*0.4 = 0.45, U = 0.05, Ur = 0.1
    assert m.usefulness == pytest.approx(0.05)
    assert m.relative_usefulness == pytest.approx(0.1)


def test_grid_two_crashes_one_missed():
    # onsets at 3 and 9, horizon 3; the indicator signals only at 1 (before the first)
    onset = np.zeros(14, bool)
    onset[[3, 9]] = True
    y = crash_ahead(onset, 3)
    sig = np.zeros(14)
    sig[1] = 1
    m = grid_metrics(sig, y, onset, 3)
    # scored months 0..10; crash-ahead months 0,1,2 and 6,7,8
    assert m.months_scored == 11
    assert (m.A, m.B, m.C, m.D) == (1, 0, 5, 5)
    assert (m.crashes_detected, m.total_crashes) == (1, 2)
    assert m.nsr == 0.0 and m.a_ab == 1.0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from([0.0, 1.0, NAN]), min_size=5, max_size=60),
       st.integers(1, 6), st.integers(0, 10_000))
def test_grid_sums_to_months_scored(sig, h, seed):
    sig = np.array(sig)
    rng = np.random.default_rng(seed)
    onset = rng.random(len(sig)) < 0.15
    y = crash_ahead(onset, h)
    m = grid_metrics(sig, y, onset, h)
    assert m.A + m.B + m.C + m.D == m.months_scored
    assert m.months_scored == int(np.sum(np.isfinite(sig) & np.isfinite(y)))
    assert 0 <= m.crashes_detected <= m.total_crashes <= int(onset.sum())


def test_auroc_hand_cases():
    assert auroc([1, 2, 3], [0, 1, 1]) == 1.0
    assert auroc([2, 1, 3], [1, 0, 0]) == 0.5
    assert auroc([1, 1], [1, 0]) == 0.5
    assert np.isnan(auroc([1, 2], [1, 1]))


# ---------------------------------------------------------------- crashes
def test_crash_definitions_hand_case():
    p = np.array([100, 94, 96, 90, 95, 99, 80, 81, 82.0])
    np.testing.assert_array_equal(crash_flags(p, CrashDefinition()),
                                  [0, 1, 0, 1, 0, 0, 1, 0, 0])  # -6%, -6.25%, -19.2%
    dd = crash_flags(p, CrashDefinition(kind="drawdown", fall=0.15))
    np.testing.assert_array_equal(dd, [0, 0, 0, 0, 0, 0, 1, 1, 1])  # 80/100 - 1 = -20%
    cm = crash_flags(p, CrashDefinition(kind="cmax", cmax_window_months=3, cmax_level=0.85))
    np.testing.assert_array_equal(cm, [0, 0, 0, 0, 0, 0, 1, 1, 0])  # 80/99, 81/99 < 0.85; 82/max(80,81,82) = 1
    onset, eps = episode_onsets(np.array([1, 1, 0, 1, 0, 0, 1], bool), gap_months=1)
    assert eps == [(0, 1), (3, 3), (6, 6)]
    onset, eps = episode_onsets(np.array([1, 1, 0, 1, 0, 0, 1], bool), gap_months=2)
    assert eps == [(0, 3), (6, 6)]
    np.testing.assert_array_equal(onset, [1, 0, 0, 0, 0, 0, 1])


def test_find_crashes_uses_month_before_period():
    idx = pd.period_range("2000-01", periods=6, freq="M")
    price = pd.Series([100, 90, 91, 92, 80, 81.0], index=idx)
    c = find_crashes(price, CrashDefinition(), "2000-02", "2000-06")
    assert [str(m) for m in c.months] == ["2000-02", "2000-05"]
    assert c.n_episodes == 2
    assert c.to_pandas()["worst_monthly_return_pct"].round(3).tolist() == [-10.0, -13.043]


def test_crash_definition_rejects_bad_values():
    with pytest.raises(InputError, match="crash kind"):
        CrashDefinition(kind="bubble")
    with pytest.raises(InputError, match="fall"):
        CrashDefinition(fall=5)


# ---------------------------------------------------------------- signals and thresholds
def test_threshold_directions():
    x = np.array([-5, 0, 5, NAN])
    np.testing.assert_array_equal(Threshold("below", lower=0).signal(x)[:3], [1, 0, 0])
    np.testing.assert_array_equal(Threshold("above", upper=0).signal(x)[:3], [0, 0, 1])
    out = Threshold("outside", lower=-4, upper=4).signal(x)
    np.testing.assert_array_equal(out[:3], [1, 0, 1])
    assert np.isnan(out[3])


def test_k_of_n_signal():
    comps = (IndicatorSpec("ca", "ca", "below", lower=0.0), IndicatorSpec("ka", "ka", "below", lower=0.0),
             IndicatorSpec("res", "res", "below", lower=-4.0))
    spec = KOfNSpec("external", comps, k=2)
    v = np.array([[-1, -1, 0], [-1, 1, 0], [-1, 1, -5], [1, 1, -5], [-1, NAN, NAN], [-1, -1, NAN]])
    f = fit_indicator(spec, v, np.zeros(len(v)))
    out = f.signal(v)
    np.testing.assert_array_equal(out[[0, 1, 2, 3, 5]], [1, 0, 1, 0, 1])
    assert np.isnan(out[4])  # only one component observed: fewer than k
    with pytest.raises(InputError, match="k must be"):
        KOfNSpec("x", comps, k=4)


def test_klr_threshold_minimises_nsr():
    rng = np.random.default_rng(3)
    n = 200
    onset = rng.random(n) < 0.05
    y = crash_ahead(onset, 6)
    x = rng.normal(size=n) - 1.5 * np.nan_to_num(y)  # low before crashes
    th = fit_klr_threshold(x, y, "below", tails_pct=range(5, 31))
    m = np.isfinite(y)

    def nsr(lo):
        s = (x[m] < lo).astype(float)
        a = np.sum(s * y[m]) / np.sum(y[m])
        b = np.sum(s * (1 - y[m])) / np.sum(1 - y[m])
        return b / a if a > 0 else np.inf

    best = min(nsr(np.quantile(x[m], t / 100)) for t in range(5, 31))
    assert nsr(th.lower) == pytest.approx(best)
    assert th.rule == "klr" and th.upper is None
    with pytest.raises(FitError):
        fit_klr_threshold(x, np.zeros(n), "below")


def test_value_spec_needs_thresholds():
    with pytest.raises(InputError, match="needs a lower"):
        IndicatorSpec("g", "g", "below", rule="value")
    with pytest.raises(InputError, match="direction"):
        IndicatorSpec("g", "g", "sideways", lower=0)


# ---------------------------------------------------------------- composite
def test_composite_index_hand_case():
    S = np.array([[1, 0], [1, 1], [NAN, 1], [NAN, NAN]])
    w = np.array([0.25, 0.75])
    I = composite_index(S, w)
    np.testing.assert_allclose(I[:3], [0.25, 1.0, 1.0])
    assert np.isnan(I[3])
    np.testing.assert_allclose(composite_index(S, w, renormalise=False), [0.25, 1.0, 0.75, 0.0])


def test_optimised_weights_find_the_informative_indicator():
    rng = np.random.default_rng(0)
    y = (rng.random(300) < 0.3).astype(float)
    good = y.copy()
    noise = (rng.random(300) < 0.5).astype(float)
    w = optimise_weights(np.column_stack([noise, good]), y, threshold=0.3, margin=0.1)
    assert np.all(w >= 0) and w.sum() == pytest.approx(1.0)
    warn = composite_index(np.column_stack([noise, good]), w, renormalise=False) > 0.3
    np.testing.assert_array_equal(warn, y == 1)  # the LP reaches zero loss
    with pytest.raises(FitError):
        optimise_weights(np.column_stack([noise, good]), np.zeros(300))


def test_source_and_nsr_weights():
    from toolbox.markets.ews import GridMetrics

    def gm(nsr, det, tot, A=5):
        return GridMetrics(A, 1, 1, 1, 8, tot, det, 0.5, 0.5, nsr, 0.5, 0.5, 0.0, 0.0)

    mets = [gm(0.5, 3, 4), gm(0.25, 1, 4), gm(1.5, 4, 4), gm(float("nan"), 0, 4, A=0)]
    S = np.zeros((5, 4))
    w = fit_weights(S, np.zeros(5), mets, CompositeOptions(weights="source"))
    np.testing.assert_allclose(w, [0.75, 0.25, 0, 0])  # NSR >= 1 and undefined are not components
    w = fit_weights(S, np.zeros(5), mets, CompositeOptions(weights="nsr"))
    np.testing.assert_allclose(w, [2 / 6, 4 / 6, 0, 0])


# ---------------------------------------------------------------- on a synthetic panel
def synthetic_panel(seed=1, n=240):
    rng = np.random.default_rng(seed)
    idx = pd.period_range("1980-01", periods=n, freq="M")
    r = rng.normal(0.008, 0.035, n)
    crash = rng.random(n) < 0.05
    r[crash] = -0.08
    price = 100 * np.exp(np.cumsum(r))
    onset = np.r_[False, crash[1:]]
    ahead = crash_ahead(onset, 12)
    lead = rng.normal(size=n) - 1.0 * np.nan_to_num(ahead)
    return pd.DataFrame({"px": price, "lead": lead, "noise": rng.normal(size=n),
                         "late": np.r_[np.full(60, np.nan), rng.normal(size=n - 60)]}, index=idx)


SYN_SPECS = (IndicatorSpec("lead", "lead", "below", lower=-1.0), IndicatorSpec("noise", "noise", "above", rule="klr"),
             IndicatorSpec("late", "late", "outside", rule="klr"))


@pytest.mark.parametrize("weights", ["source", "nsr", "optimised"])
def test_in_sample_run(weights):
    panel = synthetic_panel()
    res = run_ews(panel, SYN_SPECS, "1980-02", "1999-12",
                  EWSOptions(price_column="px", composite=CompositeOptions(weights=weights)))
    for r in res.indicators + (res.composite,):
        m = r.metrics
        assert m.A + m.B + m.C + m.D == m.months_scored
    # the last 12 months are not scored
    assert res.indicator("lead").metrics.months_scored == len(res.labels) - 12
    assert res.indicator("late").metrics.months_scored == len(res.labels) - 12 - 59
    assert res.indicator("lead").metrics.auroc > 0.6
    w = res.composite.weights
    assert sum(w.values()) == pytest.approx(1.0) and w["lead"] > 0
    df = res.to_pandas()
    assert list(df.index) == ["lead", "noise", "late", "composite"]
    d = res.to_dict()
    assert set(d) == {"crashes", "indicators", "composite"}
    assert set(d["composite"]) == {"weights", "threshold", "crashes_detected", "right_signals",
                                   "false_signals", "evaluation"}
    assert set(d["indicators"]["lead"]) == {"A", "B", "C", "D", "crashes_detected", "total_crashes",
                                            "a_ac", "b_bd", "nsr", "a_ab", "auroc"}


def _perturb_after(panel, t, seed):
    rng = np.random.default_rng(seed)
    out = panel.copy()
    after = out.index > pd.Period(t, "M")
    for c in out.columns:
        out.loc[after, c] = out.loc[after, c].to_numpy() * rng.uniform(0.3, 1.7, after.sum()) + rng.normal(size=after.sum())
    out.loc[after, "px"] = np.abs(out.loc[after, "px"]) + 1.0
    return out


@pytest.mark.parametrize("weights", ["source", "optimised"])
def test_walk_forward_no_look_ahead(weights):
    panel = synthetic_panel()
    t = "1994-06"
    opts = EWSOptions(price_column="px", evaluation="walk-forward", min_train_months=48,
                      composite=CompositeOptions(weights=weights))
    a = run_ews(panel, SYN_SPECS, "1980-02", "1999-12", opts)
    b = run_ews(_perturb_after(panel, t, 7), SYN_SPECS, "1980-02", "1999-12", opts)
    upto = a.labels.index <= pd.Period(t, "M")
    assert np.isfinite(a.composite.index[upto]).sum() > 50
    for ra, rb in zip(a.indicators, b.indicators):
        pd.testing.assert_series_equal(ra.signals[upto], rb.signals[upto])
        pd.testing.assert_frame_equal(ra.threshold_history[upto], rb.threshold_history[upto])
    pd.testing.assert_series_equal(a.composite.index[upto], b.composite.index[upto])
    pd.testing.assert_frame_equal(a.composite.weight_history[upto], b.composite.weight_history[upto])
    # and the perturbation did change later signals (the test has teeth)
    assert not a.composite.index[~upto].equals(b.composite.index[~upto])


def test_walk_forward_signals_start_after_training():
    panel = synthetic_panel()
    res = run_ews(panel, SYN_SPECS, "1980-02", "1999-12",
                  EWSOptions(price_column="px", evaluation="walk-forward", min_train_months=48))
    first = res.composite.index.first_valid_index()
    assert first >= pd.Period("1980-02", "M") + 48 + 12 - 1
    assert res.composite.evaluation == "walk-forward"
    m = res.composite.metrics
    assert m.A + m.B + m.C + m.D == m.months_scored


def test_run_errors():
    panel = synthetic_panel()
    o = EWSOptions(price_column="px")
    with pytest.raises(InputError, match="after start"):
        run_ews(panel, SYN_SPECS, "1990-01", "1989-01", o)
    with pytest.raises(InputError, match="outside the index data"):
        run_ews(panel, SYN_SPECS, "1970-01", "1989-01", o)
    with pytest.raises(DataError, match="column 'zzz' not in the panel"):
        run_ews(panel, (IndicatorSpec("z", "zzz", "above", upper=1.0),), "1980-02", "1999-12", o)
    with pytest.raises(DataError, match=r"'late' has no value in the period 1980-02..1984-06 .it starts 1985-01, after"):
        run_ews(panel, (SYN_SPECS[2],), "1980-02", "1984-06", o)
    with pytest.raises(InputError, match="horizon"):
        EWSOptions(horizon_months=0)
    with pytest.raises(InputError, match="evaluation"):
        EWSOptions(evaluation="oracle")
    with pytest.raises(InputError, match="weights"):
        CompositeOptions(weights="equal")


# ---------------------------------------------------------------- the shipped US panel
def test_us_panel_in_sample_runs_and_plots(tmp_path):
    from toolbox.markets.macro import load_us_panel

    panel = load_us_panel()
    res = run_ews(panel, us_indicator_specs(), "1981-01", "2005-12", EWSOptions())
    assert len(res.crashes.months) == 25 and res.crashes.n_episodes == 19
    vol = res.indicator("volatility").metrics
    assert vol.A + vol.B + vol.C + vol.D == vol.months_scored == 288
    ax = res.indicator("gold").plot(crashes=res.crashes)
    ax.figure.savefig(tmp_path / "gold.png")
    fig = res.plot(price=panel["sp500_close"])
    fig.savefig(tmp_path / "composite.png")
    assert (tmp_path / "gold.png").stat().st_size > 1000
    klr = run_ews(panel, with_klr_thresholds(us_indicator_specs()), "1981-01", "2005-12", EWSOptions())
    assert all(r.fitted.thresholds[0].rule == "klr" for r in klr.indicators)


def test_walk_forward_no_look_ahead_on_us_panel():
    from toolbox.markets.macro import load_us_panel

    panel = load_us_panel()
    t = pd.Period("1995-06", "M")
    opts = EWSOptions(evaluation="walk-forward", composite=CompositeOptions(weights="nsr"))
    a = run_ews(panel, us_indicator_specs(), "1981-01", "2005-12", opts)
    rng = np.random.default_rng(11)
    alt = panel.copy()
    after = alt.index > t
    alt.loc[after] = alt.loc[after].to_numpy() * rng.uniform(0.5, 1.5, size=(after.sum(), alt.shape[1]))
    b = run_ews(alt, us_indicator_specs(), "1981-01", "2005-12", opts)
    upto = a.labels.index <= t
    for ra, rb in zip(a.indicators, b.indicators):
        pd.testing.assert_series_equal(ra.signals[upto], rb.signals[upto])
    pd.testing.assert_series_equal(a.composite.signals[upto], b.composite.signals[upto])
    assert not a.composite.index[~upto].equals(b.composite.index[~upto])


def test_walk_forward_can_keep_value_thresholds():
    panel = synthetic_panel()
    res = run_ews(panel, SYN_SPECS, "1980-02", "1999-12",
                  EWSOptions(price_column="px", evaluation="walk-forward", min_train_months=48,
                             walk_forward_thresholds="spec"))
    lo = res.indicator("lead").threshold_history["lead_lower"].dropna()
    assert len(lo) > 50 and (lo == -1.0).all()  # the given value, never refitted
    assert res.indicator("noise").threshold_history["noise_upper"].dropna().nunique() > 1  # KLR refits
    with pytest.raises(InputError, match="walk_forward_thresholds"):
        EWSOptions(walk_forward_thresholds="oracle")


@pytest.mark.parametrize("evaluation", ["in-sample", "walk-forward"])
def test_user_csv_k_of_n_external_sector(tmp_path, evaluation):
    from toolbox.markets.macro import add_indicators, load_indicator_csv

    panel = synthetic_panel()
    rng = np.random.default_rng(5)
    n = len(panel)
    ahead = np.nan_to_num(crash_ahead(np.r_[False, crash_flags(panel["px"].to_numpy(), CrashDefinition())[1:]], 12))
    csv = pd.DataFrame({"month": panel.index.strftime("%Y-%m"),
                        "ca_bn": rng.normal(size=n) - ahead, "ka_bn": rng.normal(size=n) - ahead,
                        "res_mom_pct": rng.normal(size=n)})
    path = tmp_path / "external.csv"
    csv.to_csv(path, index=False)
    ext = load_indicator_csv(path, start="1980-01", end="1999-12")
    full = add_indicators(panel, ext)
    spec = KOfNSpec("external", (IndicatorSpec("ca", "ca_bn", "below", lower=-0.5),
                                 IndicatorSpec("ka", "ka_bn", "below", lower=-0.5),
                                 IndicatorSpec("res", "res_mom_pct", "below", rule="klr")), k=2,
                    label="external sector (2 of 3)")
    res = run_ews(full, (spec, SYN_SPECS[0]), "1980-02", "1999-12",
                  EWSOptions(price_column="px", evaluation=evaluation, min_train_months=48))
    r = res.indicator("external")
    m = r.metrics
    assert m.A + m.B + m.C + m.D == m.months_scored > 100
    assert m.a_ac > m.b_bd  # two informative components out of three
    ax = r.plot(crashes=res.crashes)
    assert ax.get_title() == "external sector (2 of 3)"
    if evaluation == "walk-forward":
        assert set(r.threshold_history.columns) == {"ca_lower", "ca_upper", "ka_lower", "ka_upper",
                                                    "res_lower", "res_upper"}
