"""The engine's starts on both sides of t2 and the data rows shared by a chunk's polish."""
import numpy as np
import pandas as pd
import pytest

from toolbox.markets.data import load_index
from toolbox.markets.lppl import decimal_year
from toolbox.markets.lppl import polish
from toolbox.markets.lppl.engine import EngineOptions, _local_minima, fit_end_dates
from toolbox.markets.lppl.native import best_minima, use_native
from toolbox.markets.lppl.polish import _best_cells, _with_sides


@pytest.fixture(scope="module")
def djia():
    return load_index("djia")


def _two_sided_screen():
    """One window's screen (1, 6 tc cells, 3, 3): the best minimum after t2 (tc cell 4),
    a worse one before it (tc cell 1), nothing else below the background."""
    sse = np.full((1, 6, 3, 3), 10.0)
    sse[0, 4, 1, 1] = 1.0
    sse[0, 1, 2, 0] = 2.0
    return sse


@pytest.mark.parametrize("compiled", [False, True])
def test_sides_add_the_best_minimum_before_t2(compiled):
    if compiled and not use_native("auto"):
        pytest.skip("no C compiler: the compiled search is not built")
    sse = _two_sided_screen()
    if compiled:
        cells, ok = best_minima(sse, 1)
    else:
        cells, ok = _best_cells(sse, _local_minima(sse), 1)
    assert cells[0, 0] == np.ravel_multi_index((4, 1, 1), (6, 3, 3))
    c2, ok2 = _with_sides(sse, None if compiled else _local_minima(sse), 3, cells, ok)
    starts = set(c2[0][ok2[0]].tolist())
    # the best before t2 joins; the best after t2 is already the first start (not twice)
    assert starts == {int(cells[0, 0]), int(np.ravel_multi_index((1, 2, 0), (6, 3, 3)))}
    assert ok2[0].sum() == 2


def test_sides_skip_a_side_outside_the_window_box():
    sse = _two_sided_screen()
    sse[0, :3] = np.inf                       # no tc cell before t2 inside this window's box
    cells, ok = _best_cells(sse, _local_minima(sse), 1)
    c2, ok2 = _with_sides(sse, _local_minima(sse), 3, cells, ok)
    assert ok2[0].sum() == 1 and c2[0][ok2[0]][0] == cells[0, 0]


def test_polish_sides_starts_more_problems_on_a_cold_day(djia, monkeypatch):
    seen = []
    real = polish._newton_windows

    def spy(*a, **k):
        out = real(*a, **k)
        seen.append(sum(len(w["x0"]) for w in out))
        return out

    monkeypatch.setattr("toolbox.markets.lppl.engine._newton_windows", spy)
    e = int(djia.index.get_loc(pd.Timestamp("1999-07-06")))
    lengths = list(range(400, 124, -25))
    t = decimal_year(djia.index)
    p = djia.to_numpy()
    for sides in (False, True):
        fit_end_dates(djia.index, p, t, [e], lengths, EngineOptions.preset("sornette2015", cold_days=0,
                                                                            polish=1, polish_sides=sides))
    assert seen[0] == len(lengths) and seen[1] > seen[0]


def test_shared_rows_give_the_same_fits_as_copied_rows(djia, monkeypatch):
    e = int(djia.index.get_loc(pd.Timestamp("2001-01-22")))
    lengths = list(range(300, 124, -25))
    t = decimal_year(djia.index)
    p = djia.to_numpy()
    opts = EngineOptions.preset("sornette2015")
    ends = [e, e + 1, e + 2]
    shared = pd.DataFrame(fit_end_dates(djia.index, p, t, ends, lengths, opts))
    calls = []
    monkeypatch.setattr("toolbox.markets.lppl.engine.share_rows", lambda wins, o: calls.append(len(wins)))
    copied = pd.DataFrame(fit_end_dates(djia.index, p, t, ends, lengths, opts))
    assert calls                                  # the copied path really ran
    pd.testing.assert_frame_equal(shared, copied, check_exact=True)


def test_warm_days_hop_with_their_own_number_of_starts(djia, monkeypatch):
    seen = []
    real = polish._gap_hops

    def spy(wins, best, opts, should_stop, **kw):
        seen.append(kw.get("starts"))
        return real(wins, best, opts, should_stop, **kw)

    monkeypatch.setattr("toolbox.markets.lppl.engine._gap_hops", spy)
    # 2001-01-22 is a Monday (its week's cold day); the Tuesday is a warm day
    e = int(djia.index.get_loc(pd.Timestamp("2001-01-23")))
    t = decimal_year(djia.index)
    fit_end_dates(djia.index, djia.to_numpy(), t, [e], [200, 150], EngineOptions.preset(
        "sornette2015", hop_starts=3, warm_hop_starts=1))
    assert seen == [None, 1]          # the cold day: hop_starts (3); the warm day: 1
