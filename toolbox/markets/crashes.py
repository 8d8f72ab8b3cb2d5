"""Crashes in a daily price series, defined from the data (stated and configurable).

Two definitions:

``peak``
    A fall of at least ``drop`` (15%) from a peak to the lowest close within ``max_days``
    (60) trading days after it, dated at the peak. Scanning forward, the first day whose
    next ``max_days`` closes fall ``drop`` below it starts an episode; its peak is the
    highest close from that day to the episode's trough (the lowest close within
    ``max_days`` of the day), and the next episode is searched after the trough.

``epsilon``
    The epsilon-drawdowns of Johansen & Sornette (2001; Filimonov & Sornette 2015): a
    drawdown runs from a local maximum while no rebound from its running minimum exceeds
    ``epsilon`` in log price, and ends at that minimum; a drawup likewise. ``epsilon`` is
    ``epsilon_sigma`` times the standard deviation of daily log returns (over the whole
    series). Drawdowns deeper than ``drop`` count as crashes, dated at their peak.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List

import numpy as np
import pandas as pd

from toolbox.errors import DataError, InputError

__all__ = ["CrashRule", "find_daily_crashes"]


@dataclass(frozen=True)
class CrashRule:
    """A crash definition (see the module docstring)."""
    kind: str = "peak"
    drop: float = 0.15
    max_days: int = 60
    epsilon_sigma: float = 3.0

    def check(self) -> None:
        if self.kind not in ("peak", "epsilon"):
            raise InputError(f"crash kind must be 'peak' or 'epsilon', got {self.kind!r}")
        if not 0 < self.drop < 1:
            raise InputError(f"crash drop must be in (0, 1), got {self.drop}")
        if not isinstance(self.max_days, (int, np.integer)) or self.max_days < 1:
            raise InputError(f"crash max_days must be a positive integer, got {self.max_days}")
        if not self.epsilon_sigma > 0:
            raise InputError(f"epsilon_sigma must be positive, got {self.epsilon_sigma}")

    def describe(self) -> str:
        if self.kind == "peak":
            return f"a fall of at least {self.drop:.0%} from a peak within {self.max_days} trading days, dated at the peak"
        return (f"an epsilon-drawdown (epsilon = {self.epsilon_sigma:g} sigma of daily log returns) deeper than "
                f"{self.drop:.0%}, dated at its peak")


def _peak_crashes(p: np.ndarray, rule: CrashRule) -> List[tuple]:
    n = p.size
    W = int(rule.max_days)
    # lowest close in the next W days, for every day (sliding minimum)
    from numpy.lib.stride_tricks import sliding_window_view

    pad = np.concatenate([p[1:], np.full(W, np.inf)])
    fwd_min = sliding_window_view(pad, W).min(axis=1)[:n]
    cand = fwd_min <= (1 - rule.drop) * p
    out = []
    i = 0
    while i < n:
        if not cand[i]:
            i += 1
            continue
        seg = p[i + 1:i + 1 + W]
        k = i + 1 + int(np.argmin(seg))
        j = i + int(np.argmax(p[i:k + 1]))
        # the trough within W days of the peak (the peak may be later than i)
        seg2 = p[j + 1:j + 1 + W]
        k = j + 1 + int(np.argmin(seg2))
        out.append((j, k, 1 - p[k] / p[j]))
        i = k + 1
    return out


def _epsilon_drawdowns(p: np.ndarray, eps: float) -> List[tuple]:
    y = np.log(p)
    n = y.size
    out = []
    i = 0
    # start on the first move
    while i + 1 < n and y[i + 1] == y[i]:
        i += 1
    down = i + 1 < n and y[i + 1] < y[i]
    ext = i  # current extreme (max in a drawup, min in a drawdown)
    start = i  # where the current phase began (its peak for a drawdown)
    for j in range(i + 1, n):
        if down:
            if y[j] < y[ext]:
                ext = j
            elif y[j] - y[ext] > eps:  # rebound: the drawdown ends at its minimum
                out.append((start, ext, 1 - math.exp(y[ext] - y[start])))
                down, start = False, ext
                ext = j
        else:
            if y[j] > y[ext]:
                ext = j
            elif y[ext] - y[j] > eps:  # a fall: the drawup ends at its maximum
                down, start = True, ext
                ext = j
    if down and ext > start:
        out.append((start, ext, 1 - math.exp(y[ext] - y[start])))
    return out


def find_daily_crashes(price: pd.Series, rule: CrashRule = CrashRule()) -> pd.DataFrame:
    """Crashes of a daily close series under ``rule``.

    Returns
    -------
    pandas.DataFrame
        One row per crash: ``peak_date``, ``trough_date``, ``peak``, ``trough``,
        ``depth`` (fraction), ``days`` (trading days peak to trough).

    Raises
    ------
    InputError, DataError
        Bad rule; prices not positive and finite, or dates not increasing.
    """
    rule.check()
    if not isinstance(price, pd.Series) or not isinstance(price.index, pd.DatetimeIndex):
        raise InputError("prices must be a pandas Series with a DatetimeIndex")
    p = price.to_numpy(float)
    if p.size < 2:
        raise DataError("fewer than two prices")
    if not (np.isfinite(p) & (p > 0)).all():
        raise DataError("prices must be positive and finite")
    if not (np.diff(price.index.asi8) > 0).all():
        raise DataError("dates must be increasing")
    if rule.kind == "peak":
        rows = _peak_crashes(p, rule)
    else:
        r = np.diff(np.log(p))
        eps = rule.epsilon_sigma * float(np.std(r))
        rows = [x for x in _epsilon_drawdowns(p, eps) if x[2] >= rule.drop]
    idx = price.index
    # dates taken from the index keep its datetime type with no crash at all (an empty
    # list would give object columns that cannot be compared with dates)
    return pd.DataFrame({
        "peak_date": idx[np.array([a for a, _, _ in rows], int)],
        "trough_date": idx[np.array([b for _, b, _ in rows], int)],
        "peak": [p[a] for a, _, _ in rows], "trough": [p[b] for _, b, _ in rows],
        "depth": [float(d) for _, _, d in rows], "days": [int(b - a) for a, b, _ in rows],
    })
