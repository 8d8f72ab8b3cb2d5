"""Warm starts of the batched engine: days that start from the previous day's optima.

The windows of consecutive end dates overlap almost entirely, so a window's optimum
moves little from one day to the next. With ``EngineOptions.cold_days = n`` the engine
screens (the full global search of :func:`~toolbox.markets.lppl.engine.fit_end_dates`)
only the first trading day of each block of ``n`` calendar days (blocks counted from a
Monday, 1970-01-05: ``n = 7`` screens the first trading day of every week); every other
day starts each window length from that length's optimum of the previous trading day
(the same absolute tc, m and omega, clipped into its own box), then runs the same
neighbour restarts and basin hops of tc as a cold day.

What a day's fit depends on: the prices and the options alone. A day inside a block is
the end of a chain that starts at the block's cold day, so asking for it fits the days
since that cold day as well (all window lengths), whatever else is asked for: the same
day gives the same numbers in any chunk, on any number of workers, and for a single
window (tests/test_lppl_warm.py). Where the history is too short for the block's first
day, the first day of the block with enough history is its cold day.
"""
from __future__ import annotations

from typing import Dict, List, Sequence

import numpy as np
import pandas as pd

from toolbox.markets.lppl.polish import _window_sums

__all__ = ["cold_day_blocks", "chunk_ends", "fit_warm", "warm_windows"]

_MONDAY = 4  # 1970-01-01 was a Thursday: days since 1970-01-05 = days since epoch - 4


def cold_day_blocks(dates, cold_days: int) -> np.ndarray:
    """The block of ``cold_days`` calendar days of every date (an integer each)."""
    d = pd.DatetimeIndex(dates).to_numpy().astype("datetime64[D]").astype(np.int64)
    return (d - _MONDAY) // int(cold_days)


def chunk_ends(ends: np.ndarray, chunk_days: int, dates, cold_days: int = 0) -> List[np.ndarray]:
    """The end positions cut into chunks of ``chunk_days``; with warm starts
    (``cold_days``) each chunk but the first begins at the first end date of a block
    (a cold day, :mod:`toolbox.markets.lppl.warm`), so that no chunk refits the days
    before it in its first block: a chunk runs from its start to the first block start at
    or after ``chunk_days`` end dates. The fits do not depend on the cut."""
    ends = np.asarray(ends)
    n = int(chunk_days)
    if cold_days <= 0 or ends.size == 0:
        return [ends[i:i + n] for i in range(0, ends.size, n)]
    blk = cold_day_blocks(pd.DatetimeIndex(dates)[ends], cold_days)
    starts = np.flatnonzero(np.r_[True, np.diff(blk) != 0])
    out, i = [], 0
    while i < ends.size:
        q = int(np.searchsorted(starts, i + n))
        k = int(starts[q]) if q < starts.size else ends.size
        out.append(ends[i:k])
        i = k
    return out


def warm_windows(e: int, t: np.ndarray, y: np.ndarray, lengths: Sequence[int], sel, start: np.ndarray, opts):
    """The polish problems of end date ``e`` started from ``start`` (one absolute
    ``(tc, m, omega)`` row per length of ``lengths``), as
    :func:`~toolbox.markets.lppl.polish._newton_windows` gives them from a screen."""
    te, ye = t[:e + 1], y[:e + 1]
    out = []
    for k in sel:
        L = int(lengths[k])
        tw, yw = te[-L:], ye[-L:]
        span = float(tw[-1] - tw[0])
        ymean = float(yw.mean())
        lb, ub = opts.bounds.box(span)
        tc, m, om = (float(v) for v in start[k])
        x0 = np.clip(np.array([[(tc - float(tw[-1])) / span, m, om]]), lb, ub)
        out.append({"e": e, "k": k, "L": L, "span": span, "ymean": ymean, "s": (tw - tw[-1]) / span,
                    "y": yw - ymean, "sums": _window_sums(yw - ymean), "lb": lb, "ub": ub, "x0": x0})
    return out


def fit_warm(dates, price, t, ends, lengths, opts, should_stop=None, only=None) -> List[Dict[str, object]]:
    """:func:`~toolbox.markets.lppl.engine.fit_end_dates` with warm starts (see the
    module docstring)."""
    from toolbox.markets.lppl.engine import _fit_batch

    lengths = [int(v) for v in lengths]
    first = max(lengths) - 1
    blk = cold_day_blocks(dates, opts.cold_days)
    chains: Dict[int, int] = {}          # cold day -> the last day asked for in its block
    for e in ends:
        e = int(e)
        c = e
        while c - 1 >= first and blk[c - 1] == blk[e]:
            c -= 1
        chains[c] = max(chains.get(c, e), e)
    asked = {int(e) for e in ends}
    got: Dict[int, List[Dict[str, object]]] = {}
    prev: Dict[int, np.ndarray] = {}
    cold = sorted(chains)
    for j in range(max((chains[c] - c for c in cold), default=-1) + 1):
        live = [c for c in cold if c + j <= chains[c]]
        day = [c + j for c in live]
        warm = None if j == 0 else {c + j: prev[c] for c in live}
        rows = _fit_batch(dates, price, t, day, lengths, opts, should_stop, None, warm)
        K = len(lengths)
        for q, c in enumerate(live):
            mine = rows[q * K:(q + 1) * K]
            prev[c] = np.array([[r["tc"], r["m"], r["omega"]] for r in mine], float)
            if c + j in asked:
                got[c + j] = mine
    keep = None if only is None else {int(v) for v in only}
    out: List[Dict[str, object]] = []
    for e in ends:
        out.extend(r for r in got[int(e)] if keep is None or r["n_obs"] in keep)
    return out
