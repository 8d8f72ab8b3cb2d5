"""The LPPLS confidence indicator: nested windows, executors, warm starts."""
import concurrent.futures as cf

import numpy as np
import pandas as pd
import pytest

from toolbox.markets.data import load_index
from toolbox.errors import FitError, InputError
from toolbox.markets.lppl import IndicatorOptions, LpplsOptions, confidence_indicator, fit_lppls

SMALL = IndicatorOptions(window=120, smallest=80, outer_step=20, inner_step=20)


@pytest.fixture(scope="module")
def sp500():
    return load_index("sp500")


@pytest.fixture(scope="module")
def inline(sp500):
    return confidence_indicator(sp500, "1987-01-02", "1987-10-16", options=SMALL, workers=1, progress=False)


def test_nested_windows_layout(sp500, inline):
    assert SMALL.lengths() == [120, 100]
    tb = inline.to_pandas()
    n_obs = 201  # 1987-01-02..1987-10-16 has 201 closes
    assert len(tb) == len(range(119, n_obs, 20))
    assert (tb["n_fits"] == 2).all()
    assert ((tb["pos_conf"] >= 0) & (tb["pos_conf"] <= 1) & (tb["neg_conf"] >= 0)).all()
    days = sp500.loc["1987-01-02":"1987-10-16"].index
    # end dates are anchored at the last close, which is always evaluated
    assert list(tb.index) == list(days[len(days) - 1:118:-20][::-1])
    assert tb.index[-1] == days[-1]
    assert set(inline.fits["n_obs"]) == {100, 120}


def test_lppls_package_grid_has_920_fits():
    o = IndicatorOptions()
    assert len(o.lengths()) == 20 and o.lengths()[0] == 250 and o.lengths()[-1] == 60


def test_each_window_matches_a_standalone_fit(sp500, inline):
    row = inline.fits.iloc[-1]
    f = fit_lppls(sp500, row["start"], row["end"], SMALL.fit)
    # the indicator polishes a subset of starts (plus a warm start): never worse than
    # ~the standalone multi-start with the same options
    assert row["sse"] <= f.sse * (1 + 1e-6)


def test_same_numbers_with_processes(sp500, inline):
    with cf.ProcessPoolExecutor(max_workers=2) as ex:
        par = confidence_indicator(sp500, "1987-01-02", "1987-10-16", options=SMALL, executor=ex, progress=False)
    pd.testing.assert_frame_equal(par.table, inline.table)
    np.testing.assert_array_equal(par.fits["sse"].to_numpy(), inline.fits["sse"].to_numpy())


def test_warm_start_never_hurts_much(sp500, inline):
    cold = confidence_indicator(sp500, "1987-01-02", "1987-10-16",
                                options=IndicatorOptions(window=120, smallest=80, outer_step=20, inner_step=20,
                                                         warm_start=False), workers=1, progress=False)
    assert len(cold.fits) == len(inline.fits)
    assert inline.fits["sse"].sum() <= cold.fits["sse"].sum() * (1 + 1e-6)


def test_plot(sp500, inline):
    ax = inline.plot(sp500)
    assert "end date" in ax.get_xlabel()


def test_indicator_errors(sp500):
    with pytest.raises(FitError, match="fewer than the window of 250"):
        confidence_indicator(sp500, "1987-01-02", "1987-06-30", workers=1)
    with pytest.raises(InputError, match="smallest"):
        IndicatorOptions(window=50, smallest=60).check()
    with pytest.raises(InputError, match="outer_step"):
        IndicatorOptions(outer_step=0).check()
    with pytest.raises(InputError, match="min_obs"):
        IndicatorOptions(window=40, smallest=10, fit=LpplsOptions()).check()


@pytest.mark.slow
def test_dask_distributed_executor(sp500, inline):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        res = confidence_indicator(sp500, "1987-01-02", "1987-10-16", options=SMALL,
                                   executor=client.get_executor(), progress=False)
    pd.testing.assert_frame_equal(res.table, inline.table)
