"""The batched LPPLS engine and the multi-scale indicator driver (chunks, resume, workers)."""
import numpy as np
import pandas as pd
import pytest

from models import lppl as model
from toolbox.errors import FitError, InputError
from toolbox.markets.data import load_index
from toolbox.markets.lppl import LpplsOptions, decimal_year
from toolbox.markets.lppl.engine import EngineOptions, screen_end_date, share_at_optimum
from toolbox.markets.lppl.scale import MultiScaleOptions, multiscale_indicator

SMALL = MultiScaleOptions(window_min=100, window_max=140, window_step=20, day_step=5, chunk_days=3)


@pytest.fixture(scope="module")
def sp500():
    return load_index("sp500")


@pytest.mark.parametrize("kernel", ["auto", "numpy"])
def test_screen_matches_the_casadi_profile(sp500, kernel):
    s = sp500.loc["1985-01-02":"1987-10-02"]
    t, y = decimal_year(s.index), np.log(s.to_numpy())
    lengths = [400, 250, 125]
    sse, (dtc, m, om) = screen_end_date(t, y, lengths, EngineOptions.preset("legacy", kernel=kernel))
    rng = np.random.default_rng(3)
    for _ in range(8):
        k = int(rng.integers(len(lengths)))
        i, j, w = (int(rng.integers(n)) for n in sse.shape[1:])
        L = lengths[k]
        if not np.isfinite(sse[k, i, j, w]):  # outside that window's tc box
            assert dtc[i] > 0.2 * (t[-1] - t[-L])
            continue
        tw, yw = t[-L:], y[-L:]
        ref = float(model.lppls_profile(L)(tw[-1] + dtc[i], m[j], om[w], tw, yw - yw.mean(), np.ones(L))[0])
        assert sse[k, i, j, w] == pytest.approx(ref, rel=1e-8)


def test_engine_reaches_the_single_window_optimum(sp500):
    s = sp500.loc["1980-01-02":"1990-12-31"]
    leg = EngineOptions.preset("legacy")
    ref = LpplsOptions(bounds=leg.bounds, grid=(4, 3, 8), polish=8, min_obs=8)
    df = share_at_optimum(s, [200, 175, 150, 125], n_windows=5, seed=7, options=leg, reference=ref)
    assert len(df) == 5
    assert (df["rel_excess"] <= 1e-6).all(), df


def test_resume_and_workers_give_the_same_numbers(sp500, tmp_path):
    s = sp500.loc["1986-01-02":"1987-10-16"]
    full = multiscale_indicator(s, "1987-06-01", None, SMALL, out=tmp_path / "a", workers=1, progress=False)
    assert full.fits_computed == len(full.fits) == 3 * len(full.table)
    files = sorted((tmp_path / "a").glob("fits_*.parquet"))
    assert len(files) >= 3 and (tmp_path / "a" / "config.json").is_file()
    files[1].unlink()
    files[-1].unlink()
    res = multiscale_indicator(s, "1987-06-01", None, SMALL, resume=tmp_path / "a", workers=1, progress=False)
    assert 0 < res.fits_computed < len(res.fits)
    # both runs are recorded in the folder: what each computed, in how long, on how many workers
    assert [r["fits_computed"] for r in res.runs] == [full.fits_computed, res.fits_computed]
    assert all(r["finished"] and r["workers"] == 1 and r["seconds"] > 0 for r in res.runs)
    from toolbox.markets.lppl import native

    assert {r["kernel_build"] for r in res.runs} == {native.build()}
    assert res.recorded_fits == full.fits_computed + res.fits_computed
    again = multiscale_indicator(s, "1987-06-01", None, SMALL, resume=tmp_path / "a", workers=1, progress=False)
    assert again.fits_computed == 0 and len(again.runs) == 2  # nothing computed: nothing recorded
    pd.testing.assert_frame_equal(res.fits, full.fits)
    pd.testing.assert_frame_equal(res.table, full.table)
    two = multiscale_indicator(s, "1987-06-01", None, SMALL, workers=2, progress=False)
    pd.testing.assert_frame_equal(two.fits, full.fits)
    with pytest.raises(InputError, match="other settings"):
        multiscale_indicator(s, "1987-07-01", None, SMALL, resume=tmp_path / "a", workers=1, progress=False)
    with pytest.raises(InputError, match="already holds results"):
        multiscale_indicator(s, "1987-06-01", None, SMALL, out=tmp_path / "a", workers=1, progress=False)


def test_too_little_history(sp500):
    s = sp500.iloc[:90]
    with pytest.raises(FitError, match="fewer than the smallest window"):
        multiscale_indicator(s, None, None, SMALL, workers=1, progress=False)
    with pytest.raises(FitError, match="fewer than the longest window"):
        multiscale_indicator(sp500.iloc[:120], None, None, SMALL, workers=1, progress=False)
    with pytest.raises(InputError, match="window_max"):
        MultiScaleOptions(window_min=200, window_max=150).check()


@pytest.mark.slow
def test_dask_local_cluster_same_numbers(sp500):
    distributed = pytest.importorskip("distributed")
    s = sp500.loc["1986-01-02":"1987-10-16"]
    local = multiscale_indicator(s, "1987-08-01", None, SMALL, workers=1, progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        res = multiscale_indicator(s, "1987-08-01", None, SMALL, client=client, progress=False)
    pd.testing.assert_frame_equal(res.fits, local.fits)


def _scaled_window(sp500, start, end):
    from toolbox.markets.lppl import prepare_window
    from toolbox.markets.lppl.lppls import _LpplsProblem

    return _LpplsProblem(prepare_window(sp500, start, end), LpplsOptions().bounds, 50)


def test_newton_moments_match_the_casadi_derivatives(sp500):
    from toolbox.markets.lppl.newton import profile_derivatives, profile_value

    prob = _scaled_window(sp500, "1985-01-02", "1987-10-02")
    G = model.lppls_profile_derivatives(prob.npad)
    rng = np.random.default_rng(11)
    X = np.column_stack([rng.uniform(prob.lb[0], prob.ub[0], 6), rng.uniform(0.1, 0.9, 6), rng.uniform(6, 13, 6)])
    S, Y, W = (np.tile(v, (6, 1)) for v in (prob.s, prob.yc, prob.w))
    sse, grad, hess, beta = profile_derivatives(X, S, Y, W)
    val = profile_value(X, S, Y, W)
    for i, x in enumerate(X):
        r = G(*x, prob.s, prob.yc, prob.w)
        assert sse[i] == pytest.approx(float(r[0]), rel=1e-10) and val[i] == pytest.approx(float(r[0]), rel=1e-10)
        np.testing.assert_allclose(grad[i], np.array(r[1]).ravel(), rtol=1e-7, atol=1e-9 * abs(float(r[0])))
        np.testing.assert_allclose(hess[i], np.array(r[2]), rtol=1e-6, atol=1e-8 * np.abs(np.array(r[2])).max())
        np.testing.assert_allclose(beta[i], [float(v) for v in r[3:]], rtol=1e-8, atol=1e-10)


def test_newton_polish_matches_ipopt_from_the_same_starts(sp500):
    from toolbox.markets.lppl.newton import newton_polish

    prob = _scaled_window(sp500, "1985-01-02", "1987-10-02")
    starts = np.array([[0.05, 0.3, 7.0], [0.15, 0.8, 12.0], [0.1, 0.5, 9.0], [0.01, 0.6, 8.5], [0.19, 0.85, 6.2]])
    B = len(starts)
    res = newton_polish(starts, np.tile(prob.lb, (B, 1)), np.tile(prob.ub, (B, 1)),
                        *(np.tile(v, (B, 1)) for v in (prob.s, prob.yc, prob.w)))
    assert res.converged.all()
    assert ((res.x >= prob.lb - 1e-15) & (res.x <= prob.ub + 1e-15)).all()
    for i, x0 in enumerate(starts):
        x, f, ok, _ = prob.solve(x0, 1e-10, 500, mu_init=1e-4)
        # same start, same basin: the same optimum (or a lower one) to IPOPT's accuracy
        if np.abs(x - res.x[i]).max() < 1e-3:
            assert res.sse[i] <= f * (1 + 1e-9)
    assert res.sse.min() == pytest.approx(0.52624104, abs=2e-8)  # the window's optimum (test_lppl_cli)


def test_only_gives_the_rows_of_the_full_run(sp500):
    from toolbox.markets.lppl.engine import fit_end_dates

    s = sp500.loc["1984-01-02":"1987-10-16"]
    t = decimal_year(s.index)
    lengths = [500, 450, 400, 350, 300, 250, 200]
    leg = EngineOptions.preset("legacy")
    full = fit_end_dates(s.index, s.to_numpy(), t, [s.size - 1], lengths, leg)
    one = fit_end_dates(s.index, s.to_numpy(), t, [s.size - 1], lengths, leg, only=[350])
    assert len(one) == 1 and one[0] == full[3]
    ip = fit_end_dates(s.index, s.to_numpy(), t, [s.size - 1], lengths, EngineOptions.preset("legacy", method="ipopt"))
    for a, b in zip(full, ip):  # the numpy polish does at least as well as the IPOPT one
        assert a["sse"] <= b["sse"] * (1 + 1e-6), (a["n_obs"], a["sse"], b["sse"])
    with pytest.raises(InputError, match="method"):
        EngineOptions(method="simplex").check()


def test_ipopt_takes_over_where_newton_does_not_converge(sp500):
    from toolbox.markets.lppl.engine import fit_end_dates

    s = sp500.loc["1985-01-02":"1987-10-02"]
    t = decimal_year(s.index)
    lengths = [600, 400, 250]
    ref = fit_end_dates(s.index, s.to_numpy(), t, [s.size - 1], lengths, EngineOptions.preset("legacy", neighbours=0))
    cut = fit_end_dates(s.index, s.to_numpy(), t, [s.size - 1], lengths,
                        EngineOptions.preset("legacy", neighbours=0, newton_max_iter=1))
    for a, b in zip(cut, ref):
        assert a["n_polished"] == b["n_polished"] + 1  # the IPOPT fallback ran
        assert a["sse"] <= b["sse"] * (1 + 1e-6)


def test_share_at_optimum_reads_its_reference_cache(tmp_path, monkeypatch):
    """The dense-grid reference is fitted once per window and settings, then read back."""
    from toolbox.markets.data import load_index
    from toolbox.markets.lppl import lppls as lp
    from toolbox.markets.lppl.engine import EngineOptions, share_at_optimum

    s = load_index("djia").loc["1950-01-01":"1953-12-31"]
    opts = EngineOptions.preset("legacy")
    ref = lp.LpplsOptions(bounds=opts.bounds, grid=(3, 2, 4), polish=2, min_obs=8)
    cache = tmp_path / "ref.csv"
    a = share_at_optimum(s, [200, 150], n_windows=3, seed=1, options=opts, reference=ref, reference_cache=cache)
    assert cache.is_file() and len(a) == 3

    def refuse(*args, **kw):
        raise AssertionError("the reference was refitted")

    monkeypatch.setattr(lp, "fit_lppls", refuse)
    b = share_at_optimum(s, [200, 150], n_windows=3, seed=1, options=opts, reference=ref, reference_cache=cache)
    assert np.array_equal(a["sse_reference"].to_numpy(), b["sse_reference"].to_numpy())
    assert list(a["at_optimum"]) == list(b["at_optimum"])
    # other reference settings are not read from it
    ref2 = lp.LpplsOptions(bounds=opts.bounds, grid=(3, 2, 5), polish=2, min_obs=8)
    with pytest.raises(AssertionError, match="refitted"):
        share_at_optimum(s, [200, 150], n_windows=1, seed=1, options=opts, reference=ref2, reference_cache=cache)
