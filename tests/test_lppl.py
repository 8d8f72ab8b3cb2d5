"""LPPL fits on the S&P 500 1985-1987 window, the thesis method, tc uncertainty, errors."""
import math

import numpy as np
import pandas as pd
import pytest

from toolbox.markets.data import load_index
from toolbox.errors import DataError, FitError, InputError
from toolbox.markets.lppl import (Filters, LpplsBounds, LpplsOptions, search_box, ThesisOptions, decimal_year, fft_omega, fit,
                          fit_lppls, fit_thesis, from_decimal_year, tc_profile)

START, END = "1985-01-02", "1987-10-02"
# the dense-grid reference quoted by the issue (what we compare against)
REF_SSE, REF_TC_DATE, REF_M, REF_OMEGA = 0.52624, pd.Timestamp("1987-12-26"), 0.623, 8.58


@pytest.fixture(scope="module")
def sp500():
    return load_index("sp500")


@pytest.fixture(scope="module")
def sp_fit(sp500):
    return fit_lppls(sp500, START, END)


def _assert_reference(f):
    assert f.sse == pytest.approx(REF_SSE, abs=5e-6)
    assert abs((f.tc_date - REF_TC_DATE).days) <= 2
    assert f.m == pytest.approx(REF_M, abs=1e-3)
    assert f.omega == pytest.approx(REF_OMEGA, abs=5e-3)


def test_sp500_1987_box_optimum(sp_fit):
    _assert_reference(sp_fit)
    assert sp_fit.n_obs == 696
    assert sp_fit.active_bounds == ()
    assert sp_fit.rmse == pytest.approx(math.sqrt(sp_fit.sse / 696))
    assert sp_fit.B < 0  # a positive bubble
    assert sp_fit.qualified
    assert sp_fit.filters["oscillations"] > 2.5 and sp_fit.filters["damping"] > 0.5


# on the legacy box (tc in (t2, t2 + 0.2 dt], m in [0.1, 0.9], omega in [6, 13]) every start
# configuration reaches the optimum; on the wide default box a few starts do not (omega up
# to 50 has many more basins), so only the default configuration is checked there
LEGACY_BOX = search_box("legacy")


@pytest.mark.parametrize("opts", [
    LpplsOptions(),
    LpplsOptions(bounds=LEGACY_BOX, grid=(2, 2, 2)),
    LpplsOptions(bounds=LEGACY_BOX, grid=(1, 1, 1)),
    LpplsOptions(bounds=LEGACY_BOX, grid=(5, 4, 6), polish=1),
    LpplsOptions(bounds=LEGACY_BOX, starts="sobol", n_sobol=16),
    LpplsOptions(bounds=LEGACY_BOX, starts="sobol", n_sobol=128, polish=2),
], ids=["default", "grid8", "grid1", "grid120-p1", "sobol16", "sobol128"])
def test_sp500_1987_optimum_from_every_start_configuration(sp500, opts):
    _assert_reference(fit_lppls(sp500, START, END, opts))


def test_every_single_start_converges_to_the_optimum(sp500):
    f = fit_lppls(sp500, START, END, LpplsOptions(bounds=LEGACY_BOX, grid=(3, 2, 3), polish=None))
    assert f.n_polished == 18
    assert np.all(np.abs(f.polished[:, 7] - f.sse) <= 1e-6 * f.sse)
    assert f.n_at_best == 18


def test_independent_dense_grid_does_not_beat_the_optimum(sp500, sp_fit):
    """Brute force with numpy least squares (no CasADi) over a grid of the box."""
    w = sp500.loc[START:END]
    t = decimal_year(w.index)
    y = np.log(w.to_numpy())
    t2, span = t[-1], t[-1] - t[0]
    tcs = t2 + np.linspace(2 / 365.2425, 0.2 * span, 24)
    ms = np.linspace(0.1, 0.9, 17)
    oms = np.linspace(6, 13, 29)
    best = np.inf
    for tc in tcs:
        lg = np.log(tc - t)
        for m in ms:
            f = np.exp(m * lg)
            X = np.empty((oms.size, t.size, 4))
            X[:, :, 0] = 1
            X[:, :, 1] = f
            X[:, :, 2] = f * np.cos(oms[:, None] * lg)
            X[:, :, 3] = f * np.sin(oms[:, None] * lg)
            G = np.einsum("kni,knj->kij", X, X)
            b = np.einsum("kni,n->ki", X, y)
            beta = np.linalg.solve(G, b[..., None])[..., 0]
            r = y[None, :] - np.einsum("kni,ki->kn", X, beta)
            best = min(best, float(np.min(np.sum(r * r, axis=1))))
    assert best >= sp_fit.sse * (1 - 1e-9)
    assert best <= sp_fit.sse * 1.05


def test_fit_is_repeatable(sp500, sp_fit):
    g = fit_lppls(sp500, START, END)
    assert (g.tc, g.m, g.omega, g.sse) == (sp_fit.tc, sp_fit.m, sp_fit.omega, sp_fit.sse)


def test_log_price_fit_matches_sse(sp500, sp_fit):
    y = np.log(sp500.loc[START:END].to_numpy())
    assert np.sum((y - sp_fit.log_price_fit()) ** 2) == pytest.approx(sp_fit.sse, rel=1e-8)


def test_active_bounds_reported_when_box_binds(sp500):
    f = fit_lppls(sp500, START, END, LpplsOptions(bounds=LpplsBounds(omega=(9.5, 13.0))))
    assert "omega_min" in f.active_bounds
    assert f.sse > REF_SSE


def test_results_to_pandas_and_plot(sp_fit):
    row = sp_fit.to_pandas()
    assert row["tc_date"] == str(sp_fit.tc_date.date())
    assert row["n_obs"] == 696
    ax = sp_fit.plot()
    assert "decimal year" in ax.get_xlabel() and "points" in ax.get_ylabel()


def test_tc_profile_interval(sp500, sp_fit):
    prof = tc_profile(sp500, sp_fit, n_grid=9)
    assert prof.sse_best == pytest.approx(sp_fit.sse, rel=1e-6)
    assert prof.low <= sp_fit.tc <= prof.high
    assert prof.low < prof.high
    assert np.all(prof.sse >= prof.sse_best * (1 - 1e-9))
    assert len(prof.to_pandas()) == prof.tc.size
    with pytest.raises(InputError, match="n_grid"):
        tc_profile(sp500, sp_fit, n_grid=2)


def test_decimal_year_roundtrip():
    d = pd.DatetimeIndex(["1987-10-19", "2000-01-01", "2008-09-15"])
    t = decimal_year(d)
    assert t[1] == 2000.0
    assert abs(t[0] - (1987 + 291 / 365)) < 2 / 365
    assert [from_decimal_year(v) for v in t] == list(d)


def test_filters_flag_out_of_range():
    flt = Filters()
    ok = flt.evaluate(tc=2.1, m=0.5, omega=8.0, B=-1.0, C1=0.05, C2=0.0, rmse=0.01, t1=0.0, t2=2.0)
    assert ok["qualified"]
    bad = flt.evaluate(tc=2.1, m=0.5, omega=8.0, B=-1.0, C1=5.0, C2=0.0, rmse=0.01, t1=0.0, t2=2.0)
    assert not bad["ok_damping"] and not bad["qualified"]


# ---------------------------------------------------------------- thesis method
def test_thesis_method_sp500(sp500):
    g = fit_thesis(sp500, "1985-01-02", "1987-10-16")
    assert g.tc > decimal_year([pd.Timestamp("1987-10-16")])[0]
    assert 0.1 <= g.z <= 0.9 and 0.1 <= g.m <= 0.9
    assert g.sse < g.sse_power  # the oscillation explains part of the power-law residual
    assert g.omega_fft == pytest.approx(2 * math.pi * g.f_hat)
    d = g.summary()
    assert set(d["power_law"]) == {"A", "B", "tc", "tc_date", "z", "sse"}
    p1 = g.power_law_fit()
    assert np.sum((g.price - p1) ** 2) == pytest.approx(g.sse_power, rel=1e-8)
    assert np.sum((g.price - p1 - g.oscillation_fit()) ** 2) == pytest.approx(g.sse, rel=1e-8)
    axes = g.plot()
    assert axes.shape == (2, 2)
    # same seed, same numbers
    assert fit_thesis(sp500, "1985-01-02", "1987-10-16").tc == g.tc


def test_fft_rule_picks_low_frequency_peak_and_skips_noise_peak():
    n = 696
    k = np.arange(n)
    low = 3.0 * np.cos(2 * np.pi * 2 * k / 1024)           # bin 2 of nfft = 1024
    high = 10.0 * np.cos(2 * np.pi * 400 * k / 1024)       # strong "daily noise" peak, bin 400
    peak = fft_omega(low + high, dt_years=1 / 252)
    assert peak.nfft == 1024
    assert peak.f_hat == pytest.approx(2 * 1000 / 1024)
    assert peak.omega_hat == pytest.approx(2 * math.pi * 2 * 1000 / 1024)
    phys = fft_omega(low, dt_years=1 / 252, fs=None)
    assert phys.f_hat == pytest.approx(2 * 252 / 1024)
    assert phys.unit == "cycles per year"


def test_dispatch_and_unknown_method(sp500):
    assert fit(sp500, START, END).method == "lppls"
    with pytest.raises(InputError, match="unknown method"):
        fit(sp500, START, END, method="nelder")


# ---------------------------------------------------------------- errors
@pytest.mark.parametrize("method", ["lppls", "thesis"])
def test_clear_errors(sp500, method):
    with pytest.raises(FitError, match="has 6 observations; at least 20"):
        fit(sp500, "1987-01-02", "1987-01-10", method=method)
    with pytest.raises(InputError, match="must be before end"):
        fit(sp500, "1987-10-02", "1985-01-02", method=method)
    with pytest.raises(InputError, match="outside the data"):
        fit(sp500, "2030-01-01", "2031-01-01", method=method)
    with pytest.raises(InputError, match="after the last date"):
        fit(sp500, "2018-01-02", "2019-06-01", method=method)
    s = sp500.loc["1985-01-02":"1987-10-02"].copy()
    s.iloc[10] = np.nan
    with pytest.raises(DataError, match=r"price on 1985-01-16 \(row 11 of the window\) is nan"):
        fit(s, method=method)
    s.iloc[10] = -3.0
    with pytest.raises(DataError, match="positive and finite"):
        fit(s, method=method)
    with pytest.raises(InputError, match="DatetimeIndex"):
        fit(pd.Series([1.0, 2.0]), method=method)


def test_bad_options():
    with pytest.raises(InputError, match="lower < upper"):
        LpplsOptions(bounds=LpplsBounds(m=(0.9, 0.1))).check()
    with pytest.raises(InputError, match="starts"):
        LpplsOptions(starts="random").check()
    with pytest.raises(InputError, match="fft_band"):
        ThesisOptions(fft_band=0.9).check()


def test_closed_form_derivatives_match_automatic_differentiation():
    import casadi as ca

    from models.lppl import lppls_profile, lppls_profile_derivatives

    n = 120
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(-1, 0, n))
    y = rng.normal(0, 0.1, n)
    w = np.ones(n)
    w[-10:] = 0  # padding mask
    x = ca.SX.sym("x", 3)
    T, Y, W = ca.SX.sym("t", n), ca.SX.sym("y", n), ca.SX.sym("w", n)
    sse = lppls_profile(n)(x[0], x[1], x[2], T, Y, W)[0]
    ad = ca.Function("ad", [x, T, Y, W], [sse, ca.gradient(sse, x), ca.hessian(sse, x)[0]])
    closed = lppls_profile_derivatives(n)
    for xv in ([0.05, 0.5, 8.0], [0.15, 0.2, 12.5], [0.01, 0.85, 6.3]):
        a = [np.array(v) for v in ad(xv, t, y, w)]
        b = [np.array(v) for v in closed(*xv, t, y, w)[:3]]
        for u, v in zip(a, b):
            np.testing.assert_allclose(v, u, rtol=1e-9, atol=1e-12 * np.max(np.abs(u)))
