"""The LPPLS confidence indicator: nested windows at each end date, the share of
qualified fits by bubble sign."""
from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
import pandas as pd

from toolbox.errors import FitError, InputError
from toolbox.markets.lppl.common import (LpplsOptions, Window, _interrupts, _stop, decimal_year, filter_preset,
                                        prepare_window, search_box)
from toolbox.markets.lppl.lppls import _LpplsProblem, _fit_problem, _make_fit


# --------------------------------------------------------------------------- confidence indicator
@dataclass(frozen=True)
class IndicatorOptions:
    """Nested windows of the confidence indicator (counted in observations).

    End dates run every ``outer_step`` observations back from the last date (which is
    always evaluated) to the first date with a full ``window`` of history; at each end date the window lengths are ``window,
    window - inner_step, ...`` down to, but excluding, ``smallest`` (the convention of
    the ``lppls`` package, so that ``window=250, smallest=50, steps 10`` gives 20
    lengths). Sub-windows are padded to multiples of ``pad_bucket`` observations so that
    a handful of solvers serve every length. ``warm_start`` adds the neighbouring
    (next longer) window's optimum to the ranked starts. The default per-window
    multi-start is a 2 x 2 x 8 grid (omega, the most multimodal direction, finest) over
    the legacy box with the legacy filters (this indicator is kept as the benchmark of
    the single-window fit; the multi-scale indicator of :mod:`.scale` is the one used)
    with the two best-ranked starts (on distinct omega levels) polished by IPOPT started
    with a small barrier parameter (``mu_init=1e-4``).
    """
    window: int = 250
    smallest: int = 50
    outer_step: int = 10
    inner_step: int = 10
    pad_bucket: int = 50
    warm_start: bool = True
    fit: LpplsOptions = field(default_factory=lambda: LpplsOptions(bounds=search_box("legacy"),
                                                                   filters=filter_preset("legacy"), grid=(2, 2, 8),
                                                                   polish=2, mu_init=1e-4))

    def check(self) -> None:
        self.fit.check()
        for nm in ("window", "smallest", "outer_step", "inner_step", "pad_bucket"):
            if int(getattr(self, nm)) < 1:
                raise InputError(f"{nm} must be a positive integer, got {getattr(self, nm)}")
        if not self.smallest < self.window:
            raise InputError(f"smallest ({self.smallest}) must be below window ({self.window})")
        if self.smallest < self.fit.min_obs:
            raise InputError(f"smallest ({self.smallest}) must be at least min_obs ({self.fit.min_obs})")

    def lengths(self) -> List[int]:
        return [self.window - j for j in range(0, self.window - self.smallest, self.inner_step)]


def _indicator_task(args):
    """All nested windows ending at one date (module level: runs in worker processes)."""
    dates, price, opts = args
    t = decimal_year(dates)
    rows = []
    prev = None
    for L in opts.lengths():
        win = Window(dates[-L:], price[-L:], t[-L:])
        prob = _LpplsProblem(win, opts.fit.bounds, opts.pad_bucket)
        extra = [prob.to_scaled(*prev)] if (opts.warm_start and prev is not None) else []
        x, _, X, pol = _fit_problem(prob, opts.fit, extra)
        f = _make_fit(prob, opts.fit, x, X, pol, 0.0)
        prev = (f.tc, f.m, f.omega)
        rows.append({"end": dates[-1], "start": dates[-L], "n_obs": L, "tc": f.tc, "m": f.m, "omega": f.omega,
                     "A": f.A, "B": f.B, "C1": f.C1, "C2": f.C2, "sse": f.sse, "rmse": f.rmse,
                     "qualified": f.qualified, "oscillations": f.filters["oscillations"],
                     "damping": f.filters["damping"], "active_bounds": ",".join(f.active_bounds)})
    return rows


@dataclass(frozen=True)
class Indicator:
    """The LPPLS confidence indicator: at each end date, the share of nested windows
    whose fit qualifies, split by the sign of B (B < 0: positive bubble)."""
    fits: pd.DataFrame
    table: pd.DataFrame
    seconds: float
    options: IndicatorOptions

    def to_pandas(self) -> pd.DataFrame:
        return self.table

    def plot(self, series: Optional[pd.Series] = None, ax=None):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(9, 4))
        tb = self.table
        if series is not None:
            s = series.loc[tb.index[0] - pd.Timedelta(days=400):tb.index[-1]]
            ax.plot(s.index, s.to_numpy(), color="k", lw=0.8, label="close")
            ax.set_ylabel("index level (points)")
            ax2 = ax.twinx()
        else:
            ax2 = ax
        ax2.bar(tb.index, tb["pos_conf"], width=8, color="tab:red", alpha=0.6, label="positive bubble")
        ax2.bar(tb.index, -tb["neg_conf"], width=8, color="tab:green", alpha=0.6, label="negative bubble")
        ax2.set_ylabel("confidence (share of qualified fits)")
        ax.set_xlabel("window end date")
        ax2.legend(loc="upper left")
        return ax


def confidence_indicator(series: pd.Series, start=None, end=None, options: Optional[IndicatorOptions] = None,
                         executor=None, workers: Optional[int] = None, progress: Optional[bool] = None) -> Indicator:
    """The LPPLS confidence indicator over ``[start, end]``.

    Parameters
    ----------
    series : pandas.Series
        Prices with a DatetimeIndex; ``[start, end]`` is the data the windows slide over
        (the first end date is ``window - 1`` observations after ``start``).
    options : IndicatorOptions, optional
    executor : concurrent.futures.Executor, optional
        Where to run (one task per end date); default local processes, inline when
        ``workers == 1``. A ``distributed`` client's executor works too (process
        workers: the cached CasADi solvers are not shared between threads).
    workers : int, optional
        Number of local processes (default: the number of cores).
    progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).

    Raises
    ------
    InputError, DataError, FitError
        Bad options, bad prices, or fewer observations than ``window``.
    """
    from toolbox.parallel import parallel_map

    opts = options or IndicatorOptions()
    opts.check()
    win = prepare_window(series, start, end, opts.fit.min_obs)
    if win.n < opts.window:
        raise FitError(f"{win.n} observations in {win.dates[0].date()}..{win.dates[-1].date()}, fewer than the "
                       f"window of {opts.window}")
    # anchored at the last date, so the requested end date is always evaluated
    ends = list(range(win.n - 1, opts.window - 2, -opts.outer_step))[::-1]
    items = [(win.dates[e - opts.window + 1:e + 1], win.price[e - opts.window + 1:e + 1], opts) for e in ends]
    t0 = time.perf_counter()
    inline = executor is None and workers == 1
    with (_interrupts() if inline else contextlib.nullcontext({})) as got:
        try:
            res = parallel_map(_indicator_task, items, executor=executor, workers=workers, chunksize=1,
                               desc="LPPLS indicator", progress=progress)
        except KeyboardInterrupt:
            _stop(got)
    seconds = time.perf_counter() - t0
    fits = pd.DataFrame([r for rows in res for r in rows])
    g = fits.groupby("end")
    n = g.size()
    table = pd.DataFrame({
        "price": pd.Series(win.price, index=win.dates).reindex(n.index),
        "n_fits": n,
        "pos_conf": g.apply(lambda d: float(np.mean(d["qualified"] & (d["B"] < 0))), include_groups=False),
        "neg_conf": g.apply(lambda d: float(np.mean(d["qualified"] & (d["B"] > 0))), include_groups=False),
    })
    table.index.name = "end"
    return Indicator(fits=fits, table=table, seconds=seconds, options=opts)
