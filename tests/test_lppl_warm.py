"""The dense global reference, the basin hops of tc across observations, and warm starts."""
import numpy as np
import pandas as pd
import pytest

from toolbox.markets.data import load_index
from toolbox.markets.lppl import decimal_year
from toolbox.markets.lppl.common import WIDE_BOX
from toolbox.markets.lppl.engine import EngineOptions, fit_end_dates
from toolbox.markets.lppl.newton import newton_polish
from toolbox.markets.lppl.reference import ReferenceOptions, dense_reference, reference_axes
from toolbox.markets.lppl.warm import cold_day_blocks

LENGTHS = [200, 175, 150, 125]


@pytest.fixture(scope="module")
def djia():
    return load_index("djia")


def _lppl_series(n=300, tc_frac=0.1, m=0.5, omega=9.0, noise=0.0, seed=0):
    """Log prices of an LPPL bubble on ``n`` business days (tc after the last day)."""
    dates = pd.bdate_range("2001-01-01", periods=n)
    t = decimal_year(dates)
    tc = t[-1] + tc_frac * (t[-1] - t[0])
    dt = tc - t
    y = 5.0 - 0.8 * dt ** m + 0.06 * dt ** m * np.cos(omega * np.log(dt) + 0.4)
    y = y + noise * np.random.default_rng(seed).standard_normal(n)
    return t, y, (tc, m, omega)


def test_reference_finds_the_global_optimum_of_a_series_with_two_minima():
    t, y, (tc, m, om) = _lppl_series()
    span = t[-1] - t[0]
    ref = dense_reference(t, y, WIDE_BOX, ReferenceOptions(n_tc=48, n_m=9, n_omega=49, polish=16))
    # the truth is the global optimum (a zero cost)
    assert ref.sse < 1e-12 * float(((y - y.mean()) ** 2).sum())
    assert ref.x == pytest.approx([(tc - t[-1]) / span, m, om], rel=1e-5)
    # the landscape has another local minimum: a polish started at omega = 30 stays in it
    lb, ub = WIDE_BOX.box(span)
    s = ((t - t[-1]) / span)[None, :]
    yc = (y - y.mean())[None, :]
    other = newton_polish(np.array([[0.3, 0.5, 30.0]]), lb[None], ub[None], s, yc, np.ones_like(s), max_iter=200)
    assert other.sse[0] > 1e3 * max(ref.sse, 1e-300) and other.sse[0] > 1e-6
    assert abs(other.x[0, 2] - om) > 1.0


def test_reference_grid_has_cells_in_every_gap_before_t2(djia):
    w = djia.iloc[-300:]
    t = decimal_year(w.index)
    dtc, m, om = reference_axes(t, WIDE_BOX, ReferenceOptions(per_gap=1))
    d = t - t[-1]
    inside = d[d >= WIDE_BOX.tc_frac_min * (t[-1] - t[0])]
    # one cell strictly inside every gap between consecutive observations of the box
    for a, b in zip(inside[:-1], inside[1:]):
        assert np.any((dtc > a) & (dtc < b)), (a, b)
    assert not np.isin(dtc, d).any()       # never on an observation
    assert m[0] == WIDE_BOX.m[0] and m[-1] == WIDE_BOX.m[1] and om[-1] == WIDE_BOX.omega[1]


def test_gap_hops_reach_the_reference_where_the_polish_alone_does_not(djia):
    """A window whose optimum has tc inside the window, in a gap next to the one the
    polish ends in: without the hops the engine stops 1e-3 above the reference."""
    e = int(djia.index.get_loc(pd.Timestamp("1956-06-25")))
    lengths = list(range(750, 124, -5))
    t = decimal_year(djia.index)
    p = djia.to_numpy()
    L = 320
    ref = dense_reference(t[e + 1 - L:e + 1], np.log(p[e + 1 - L:e + 1]), WIDE_BOX)
    no_hop = fit_end_dates(djia.index, p, t, [e], lengths, EngineOptions.preset("sornette2015", hop_gaps=0,
                                                                                  cold_days=0), only=[L])[0]
    hop = fit_end_dates(djia.index, p, t, [e], lengths, EngineOptions.preset("sornette2015", cold_days=0),
                        only=[L])[0]
    assert no_hop["sse"] > ref.sse * (1 + 1e-4)
    assert hop["sse"] <= ref.sse * (1 + 1e-6)


def test_shared_data_rows_give_the_same_polish_as_copied_rows(djia):
    w = djia.iloc[-200:]
    t = decimal_year(w.index)
    y = np.log(w.to_numpy())
    span = t[-1] - t[0]
    s = ((t - t[-1]) / span)[None, :]
    yc = (y - y.mean())[None, :]
    lb, ub = WIDE_BOX.box(span)
    X0 = np.array([[0.05, 0.5, 8.0], [-0.05, 0.9, 4.0], [0.3, 1.5, 20.0]])
    sums = (np.full(3, 200.0), np.full(3, yc.sum()), np.full(3, (yc * yc).sum()))
    a = newton_polish(X0, np.tile(lb, (3, 1)), np.tile(ub, (3, 1)), np.repeat(s, 3, 0), np.repeat(yc, 3, 0),
                      np.ones((3, 200)), sums=sums)
    b = newton_polish(X0, np.tile(lb, (3, 1)), np.tile(ub, (3, 1)), s, yc, np.ones((1, 200)), sums=sums,
                      data_rows=[0, 0, 0])
    assert np.array_equal(a.x, b.x) and np.array_equal(a.sse, b.sse)


def test_cold_day_blocks_are_weeks_from_monday():
    d = pd.DatetimeIndex(["2024-01-05", "2024-01-08", "2024-01-12", "2024-01-14", "2024-01-15"])
    assert list(np.diff(cold_day_blocks(d, 7))) == [1, 0, 0, 1]


def test_warm_cold_day_equals_the_cold_engine(djia):
    """The first trading day of a block is fitted as the engine without warm starts."""
    s = djia.loc["1960-01-01":"1964-12-31"]
    t = decimal_year(s.index)
    blk = cold_day_blocks(s.index, 7)
    e = int(np.flatnonzero(np.diff(blk) > 0)[-3]) + 1    # a Monday (or the week's first day)
    warm = fit_end_dates(s.index, s.to_numpy(), t, [e], LENGTHS, EngineOptions.preset("sornette2015", cold_days=7))
    cold = fit_end_dates(s.index, s.to_numpy(), t, [e], LENGTHS, EngineOptions.preset("sornette2015", cold_days=0))
    assert [r["sse"] for r in warm] == [r["sse"] for r in cold]


def test_warm_results_do_not_depend_on_what_else_is_asked(djia):
    """A day inside a block gives the same fits asked alone, with its neighbours, for one
    length, or in a slice of the prices with the history it needs."""
    s = djia.loc["1960-01-01":"1964-12-31"]
    t = decimal_year(s.index)
    p = s.to_numpy()
    o = EngineOptions.preset("sornette2015", cold_days=7)
    blk = cold_day_blocks(s.index, 7)
    e = int(np.flatnonzero(np.diff(blk) > 0)[-3]) + 3    # the week's third trading day
    alone = fit_end_dates(s.index, p, t, [e], LENGTHS, o)
    many = fit_end_dates(s.index, p, t, np.arange(e - 6, e + 4), LENGTHS, o)
    one = fit_end_dates(s.index, p, t, [e], LENGTHS, o, only=[150])
    a = e - (max(LENGTHS) - 1) - 7
    sl = fit_end_dates(s.index[a:], p[a:], t[a:], [e - a], LENGTHS, o)
    key = [(r["sse"], r["tc"], r["m"], r["omega"]) for r in alone]
    assert key == [(r["sse"], r["tc"], r["m"], r["omega"]) for r in many if r["end"] == s.index[e]]
    assert key == [(r["sse"], r["tc"], r["m"], r["omega"]) for r in sl]
    assert [(r["sse"], r["tc"]) for r in one] == [k[:2] for k, L in zip(key, LENGTHS) if L == 150]
    # warm and cold reach the same optimum on most windows of the fixture
    cold = fit_end_dates(s.index, p, t, [e], LENGTHS, EngineOptions.preset("sornette2015", cold_days=0))
    same = [abs(w["sse"] / c["sse"] - 1) <= 1e-6 for w, c in zip(alone, cold)]
    assert sum(same) >= len(same) - 1, (alone, cold)


def test_chunks_begin_on_cold_days_and_the_cut_does_not_change_the_fits(djia):
    from toolbox.markets.lppl.scale import MultiScaleOptions, chunk_ends, multiscale_indicator

    s = djia.loc["1986-01-02":"1987-10-16"]
    ends = np.arange(300, 360)
    chunks = chunk_ends(ends, 7, s.index, 7)
    assert np.array_equal(np.concatenate(chunks), ends)
    blk = cold_day_blocks(s.index, 7)
    for ch in chunks[1:]:
        assert blk[ch[0] - 1] != blk[ch[0]]
    assert all(len(ch) >= 7 for ch in chunks[:-1])
    a = multiscale_indicator(s, "1987-08-01", None, MultiScaleOptions(window_min=100, window_max=140, window_step=20,
                                                                        chunk_days=3), workers=1, progress=False)
    b = multiscale_indicator(s, "1987-08-01", None, MultiScaleOptions(window_min=100, window_max=140, window_step=20,
                                                                        chunk_days=8), workers=1, progress=False)
    cols = ["end", "n_obs", "sse", "tc", "m", "omega", "qualified"]
    pd.testing.assert_frame_equal(a.fits[cols].reset_index(drop=True), b.fits[cols].reset_index(drop=True))
