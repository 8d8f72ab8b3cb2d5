"""A dense global reference optimum of one LPPLS window, and the engine's share at it.

The reference profiles the linear parameters out (variable projection: the cost is a
function of ``(tc, m, omega)`` alone) and searches that cost exhaustively:

1. a dense grid over the whole search box (:class:`ReferenceOptions`: by default
   192 cells of ``tc - t2`` log-spaced after t2 and 64 before it, 25 of ``m``, 197 of
   ``omega``: 1.2 million cells, against the engine's 28,000), evaluated exactly by the
   screen of :func:`~toolbox.markets.lppl.engine.screen_end_date` for the one window;
2. the ``polish`` best local minima of that grid (cells no larger than any of their 26
   neighbours) refined by the bounded Newton method of
   :mod:`toolbox.markets.lppl.newton`, every one of them, converged or not (each result
   is the cost at a point of the box, so the lowest is an upper bound of the global
   minimum whichever start reached it);
3. the reference is the lowest of these.

:func:`share_at_optimum` compares the engine with it. The reference is computed without
the engine (nothing of the engine's result enters it), and its settings are its own;
where the engine ends lower, the engine's point is the lower bound found, so the final
reference of a window is the lower of the two (the share then counts the engine at the
optimum exactly where its cost is within ``rtol`` of the dense reference's or below it),
and ``engine_below_dense`` says how often the dense search alone was beaten.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Optional, Sequence, Tuple, Union

import numpy as np
import pandas as pd

from toolbox.errors import FitError, InputError
from toolbox.markets.lppl.common import LpplsBounds, LpplsOptions, decimal_year, on_search_edge

__all__ = ["ReferenceOptions", "dense_reference", "share_at_optimum"]


@dataclass(frozen=True)
class ReferenceOptions:
    """The dense reference's grid and polish (see the module docstring).

    Parameters
    ----------
    n_tc, n_m, n_omega : int
        Grid cells: ``tc - t2`` log-spaced after t2 from ``tc_gap_days`` to the box's
        end (``n_tc`` cells), ``m`` and ``omega`` evenly spaced over the box, end points
        included.
    per_gap : int
        In a box that lets tc fall before t2: cells in every gap between two
        consecutive observations inside the box (and between t2 and ``tc_gap_days``
        after it), evenly inside it. With ``|tc - t|`` the cost has a kink wherever tc
        crosses an observation, so each gap can hold its own local minimum: a
        log-spaced tc axis before t2 misses most of them.
    polish : int
        Best local minima of the grid refined by the Newton method.
    newton_rtol, newton_max_iter : the Newton method's stopping rule.
    """
    n_tc: int = 192
    per_gap: int = 1
    n_m: int = 25
    n_omega: int = 197
    polish: int = 64
    newton_rtol: float = 1e-12
    newton_max_iter: int = 100

    def check(self) -> None:
        for nm in ("n_tc", "per_gap", "n_m", "n_omega", "polish", "newton_max_iter"):
            if int(getattr(self, nm)) < 1:
                raise InputError(f"{nm} must be a positive integer, got {getattr(self, nm)}")
        if not self.newton_rtol > 0:
            raise InputError("newton_rtol must be positive")

    def key(self, bounds: LpplsBounds) -> str:
        """The settings a reference optimum depends on, as one string."""
        b = bounds
        return (f"dense tc[{b.tc_frac_min},{b.tc_frac_max}] gap{b.tc_gap_days} m{list(b.m)} omega{list(b.omega)} "
                f"grid{[self.n_tc, self.per_gap, self.n_m, self.n_omega]} polish{self.polish} "
                f"rtol{self.newton_rtol:g} it{self.newton_max_iter}")


@dataclass(frozen=True)
class ReferenceOptimum:
    """The reference of one window: its cost, the scaled optimum ``(s_c, m, omega)``,
    whether it lies on the box's edge, and how many grid minima were polished."""
    sse: float
    x: np.ndarray
    on_edge: bool
    n_polished: int


def reference_axes(t: np.ndarray, bounds: LpplsBounds, options: ReferenceOptions):
    """The reference grid of the window ``t``: ``(dtc, m, omega)`` (``dtc = tc - t2`` in
    years, ascending)."""
    from toolbox.markets.lppl.common import DAYS_PER_YEAR

    ro = options
    t = np.asarray(t, float)
    t2, span = float(t[-1]), float(t[-1] - t[0])
    gap = bounds.tc_gap_days / DAYS_PER_YEAR
    hi = bounds.tc_frac_max * span
    if not gap < hi:
        raise FitError("the tc box of the window is empty")
    after = np.exp(np.linspace(np.log(gap), np.log(hi), ro.n_tc))
    parts = [after]
    if bounds.tc_frac_min is not None:
        lo = bounds.tc_frac_min * span
        # the gaps between consecutive observations from the box's lower end to t2, and
        # the first gap after t2 (up to the log-spaced axis)
        d = t - t2
        edges = np.concatenate([d[d >= lo], [gap]])
        if lo < 0 and d[d >= lo].size and d[d >= lo][0] > lo:
            edges = np.concatenate([[lo], edges])
        f = (np.arange(ro.per_gap) + 1.0) / (ro.per_gap + 1.0)
        inner = (edges[:-1, None] + f[None, :] * np.diff(edges)[:, None]).ravel()
        parts.append(inner[inner >= lo])
    dtc = np.unique(np.concatenate(parts))
    m = np.linspace(bounds.m[0], bounds.m[1], ro.n_m)
    om = np.linspace(bounds.omega[0], bounds.omega[1], ro.n_omega)
    return dtc, m, om


def dense_reference(t: np.ndarray, y: np.ndarray, bounds: LpplsBounds,
                    options: Optional[ReferenceOptions] = None, kernel: str = "auto") -> ReferenceOptimum:
    """The dense-grid reference optimum of the window ``t`` (decimal years), ``y`` (log
    prices), searched in ``bounds``.

    Raises
    ------
    InputError
        Bad options.
    FitError
        Fewer than 8 points, or an empty tc box.
    """
    from toolbox.markets.lppl.engine import EngineOptions, _local_minima, screen_end_date
    from toolbox.markets.lppl.native import best_minima, use_native
    from toolbox.markets.lppl.newton import newton_polish
    from toolbox.markets.lppl.polish import _best_cells

    ro = options or ReferenceOptions()
    ro.check()
    t, y = np.asarray(t, float), np.asarray(y, float)
    L = int(t.size)
    if L < 8 or y.size != L:
        raise FitError(f"a reference window needs at least 8 points and as many prices, got {L} and {y.size}")
    grid = EngineOptions(n_tc=ro.n_tc, n_m=ro.n_m, n_omega=ro.n_omega, bounds=bounds, kernel=kernel)
    sse, (dtc, m, om) = screen_end_date(t, y, [L], grid, axes=reference_axes(t, bounds, ro))
    if use_native(kernel):
        cells, ok = best_minima(sse, ro.polish)
    else:
        cells, ok = _best_cells(sse, _local_minima(sse), ro.polish)
    cells = cells[0][ok[0]]
    it, im, iw = np.unravel_index(cells, sse.shape[1:])
    span = float(t[-1] - t[0])
    lb, ub = bounds.box(span)
    X0 = np.clip(np.column_stack([dtc[it] / span, m[im], om[iw]]), lb, ub)
    P = X0.shape[0]
    ym = float(y.mean())
    s = np.tile((t - t[-1]) / span, (P, 1))
    yc = np.tile(y - ym, (P, 1))
    w = np.ones_like(s)
    res = newton_polish(X0, np.tile(lb, (P, 1)), np.tile(ub, (P, 1)), s, yc, w, rtol=ro.newton_rtol,
                        max_iter=ro.newton_max_iter, native=use_native(kernel))
    fin = np.isfinite(res.sse)
    if not fin.any():
        raise FitError("no polished start of the reference has a finite cost")
    b = int(np.argmin(np.where(fin, res.sse, np.inf)))
    x = res.x[b]
    return ReferenceOptimum(sse=max(float(res.sse[b]), 0.0), x=x, on_edge=on_search_edge(x, lb, ub), n_polished=P)


def share_at_optimum(series: pd.Series, lengths: Sequence[int], n_windows: int = 200, seed: int = 0,
                     options=None, reference: Union[ReferenceOptions, LpplsOptions, None] = None,
                     rtol: float = 1e-6, reference_cache=None) -> pd.DataFrame:
    """The engine against a global reference optimum on randomly drawn windows.

    Windows: ``n_windows`` (end date, length) pairs drawn with
    ``numpy.random.default_rng(seed)`` among the end dates with ``max(lengths)`` of
    history and the given lengths. For each, the engine fits that length as it does in
    the indicator (:func:`~toolbox.markets.lppl.engine.fit_end_dates`: the screen of all
    ``lengths`` at that end date, and, with warm starts, the days since its last cold
    search); the reference is :func:`dense_reference` (default
    :class:`ReferenceOptions`), or, given :class:`~toolbox.markets.lppl.common.LpplsOptions`,
    the multi-start IPOPT fit :func:`~toolbox.markets.lppl.lppls.fit_lppls` with those
    options. Columns: end, n_obs, sse_engine, sse_dense (the reference search's own
    optimum), sse_reference (the final reference: the lower of ``sse_dense`` and the
    engine's), engine_on_edge, reference_on_edge (the optimum on the edge of the box:
    such a fit never qualifies under the published presets; the final reference's),
    engine_below_dense (the engine more than ``rtol`` below the reference search),
    rel_excess (``sse_engine / sse_reference - 1``), at_optimum (``rel_excess <= rtol``).

    ``reference_cache``: a CSV file of reference optima (end, n_obs, the reference's
    settings, sse_reference, reference_on_edge). The reference does not depend on the
    engine, so the optima found there for the same window and settings are read instead
    of refitted; the others are fitted and the file is written again with them (through
    :mod:`toolbox.output`).
    """
    from toolbox.markets.lppl.engine import EngineOptions, fit_end_dates
    from toolbox.markets.lppl.lppls import fit_lppls

    opts = options or EngineOptions()
    ref = reference if reference is not None else ReferenceOptions()
    if not isinstance(ref, (ReferenceOptions, LpplsOptions)):
        raise InputError(f"reference must be ReferenceOptions or LpplsOptions, got {type(ref).__name__}")
    lengths = [int(v) for v in lengths]
    dates = series.index
    price = series.to_numpy(float)
    t = decimal_year(dates)
    y = np.log(price)
    rng = np.random.default_rng(int(seed))
    lo = max(lengths) - 1
    if dates.size <= lo:
        raise FitError(f"{dates.size} observations, fewer than the longest window of {max(lengths)}")
    ends = rng.integers(lo, dates.size, size=int(n_windows))
    Ls = rng.choice(lengths, size=int(n_windows))
    key = ref.key(opts.bounds) if isinstance(ref, ReferenceOptions) else _ipopt_key(ref)
    cache = _read_reference_cache(reference_cache)
    rows, new = [], []
    for e, L in zip(ends, Ls):
        e, L = int(e), int(L)
        r = fit_end_dates(dates, price, t, [e], lengths, opts, only=[L])[0]
        hit = cache.get((str(dates[e].date()), L, key))
        if hit is None:
            if isinstance(ref, ReferenceOptions):
                d = dense_reference(t[e + 1 - L:e + 1], y[e + 1 - L:e + 1], opts.bounds, ref, opts.kernel)
                hit = (d.sse, d.on_edge)
            else:
                f = fit_lppls(series.iloc[e + 1 - L:e + 1], options=ref)
                hit = (float(f.sse), bool(f.active_bounds))
            new.append(hit)
            cache[(str(dates[e].date()), L, key)] = hit
        below = r["sse"] < hit[0] * (1 - rtol)
        rows.append({"end": dates[e], "n_obs": L, "sse_engine": r["sse"], "sse_dense": hit[0],
                     "sse_reference": min(hit[0], r["sse"]), "engine_on_edge": bool(r["on_edge"]),
                     "reference_on_edge": bool(r["on_edge"]) if below else hit[1], "engine_below_dense": bool(below)})
    if reference_cache is not None and new:
        from toolbox.output import write_csv

        out = pd.DataFrame([{"end": k[0], "n_obs": k[1], "reference": k[2], "sse_reference": v[0],
                             "reference_on_edge": v[1]} for k, v in cache.items()])
        write_csv(out, str(reference_cache), flag="reference cache", float_format="%.17g", index=False)
    df = pd.DataFrame(rows)
    df["rel_excess"] = df["sse_engine"] / df["sse_reference"] - 1.0
    df["at_optimum"] = df["rel_excess"] <= rtol
    return df


def _ipopt_key(ref: LpplsOptions) -> str:
    """The settings an IPOPT multi-start reference depends on (box, grid, polish, tol)."""
    b = ref.bounds
    return (f"tc[{b.tc_frac_min},{b.tc_frac_max}] gap{b.tc_gap_days} m{list(b.m)} omega{list(b.omega)} "
            f"grid{list(ref.grid)} polish{ref.polish} tol{ref.tol:g}")


def _read_reference_cache(path) -> Dict[Tuple[str, int, str], Tuple[float, bool]]:
    """(end, n_obs, settings) -> (sse, on_edge) from a reference cache file (empty when
    there is none); a file that is not one is an InputError."""
    if path is None or not Path(path).is_file():
        return {}
    try:
        df = pd.read_csv(path, dtype={"end": str, "reference": str})
        return {(str(r.end), int(r.n_obs), str(r.reference)): (float(r.sse_reference), bool(r.reference_on_edge))
                for r in df.itertuples(index=False)}
    except (ValueError, AttributeError, KeyError, pd.errors.ParserError) as exc:
        raise InputError(f"{path}: not a reference cache of share_at_optimum ({exc})") from None
