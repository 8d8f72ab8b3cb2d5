"""A batched LPPLS fit engine for many windows that share an end date.

For windows ``[t_{e-L+1}, t_e]`` ending at the same date ``t_e`` and one absolute
``(tc, m, omega)``, the regressors ``f = (tc - t)^m``, ``g = f cos(omega ln(tc - t))``,
``h = f sin(...)`` are the same numbers in every window: only the range of the sums
changes. The eleven weighted sums of the Gram matrix and the four of the right-hand side
(see :func:`models.lppl.lppls_profile`) are therefore suffix sums of one array per cell,
read off at every window length at once (``cumsum`` from the end date backwards). A
dense screen of ``(tc, m, omega)`` cells over all lengths of one end date costs about as
much as one window's screen times a small factor, in vectorised numpy.

The screen is on an absolute grid: ``tc - t2`` log-spaced from ``tc_gap_days`` to
``tc_frac_max`` times the longest window's span (each window uses the cells inside its
own box ``(t2, t2 + tc_frac_max span]``), ``m`` and ``omega`` evenly spaced over the
box (end points included) of :class:`~toolbox.markets.lppl.common.LpplsBounds`. Per window the ``polish`` best
local minima of the screened cost (over the 3-D grid, inside the box) are refined by the
exact-derivative IPOPT fit of :mod:`toolbox.markets.lppl.lppls` (solvers built once per
padded length), started with a small barrier parameter so each stays in its basin; the
best is the window's fit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from toolbox.errors import FitError, InputError
from toolbox.markets.lppl.common import DAYS_PER_YEAR, Filters, LpplsBounds, LpplsOptions, Window
from toolbox.markets.lppl.lppls import _LpplsProblem, _make_fit

__all__ = ["EngineOptions", "screen_end_date", "fit_end_date", "share_at_optimum", "FIT_COLUMNS"]

#: the columns of one fit row (the engine's output and the indicator's chunk files)
FIT_COLUMNS = ("end", "start", "n_obs", "tc", "m", "omega", "A", "B", "C1", "C2", "sse", "rmse", "qualified",
               "oscillations", "damping", "n_polished")


class Interrupted(Exception):
    """Raised between IPOPT solves when the caller's ``should_stop`` says so."""


@dataclass(frozen=True)
class EngineOptions:
    """The batched engine: screen grid, polish and IPOPT settings.

    Parameters
    ----------
    n_tc, n_m, n_omega : int
        Screen grid: ``tc - t2`` log-spaced over the longest window's tc range, ``m``
        and ``omega`` evenly spaced over their box, end points included.
    polish : int
        Best local minima of the screen refined by IPOPT in each window.
    tol, max_iter, mu_init : IPOPT settings (``mu_init`` small: polish in the basin).
    pad_bucket : int
        Windows are padded to multiples of this length (one solver per padded length).
    bounds, filters : the box and the qualification filters.
    """
    n_tc: int = 20
    n_m: int = 5
    n_omega: int = 13
    polish: int = 2
    tol: float = 1e-7
    max_iter: int = 200
    mu_init: float = 1e-4
    pad_bucket: int = 50
    bounds: LpplsBounds = field(default_factory=LpplsBounds)
    filters: Filters = field(default_factory=Filters)

    def check(self) -> None:
        self.bounds.check()
        for nm in ("n_tc", "n_m", "n_omega", "polish", "max_iter", "pad_bucket"):
            if int(getattr(self, nm)) < 1:
                raise InputError(f"{nm} must be a positive integer, got {getattr(self, nm)}")
        if not self.tol > 0 or not self.mu_init > 0:
            raise InputError("tol and mu_init must be positive")

    def fit_options(self) -> LpplsOptions:
        """The single-window options whose solver the polish uses."""
        return LpplsOptions(bounds=self.bounds, polish=self.polish, tol=self.tol, max_iter=self.max_iter,
                            mu_init=self.mu_init, filters=self.filters, min_obs=8)


def _axes(opts: EngineOptions, span_max: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    b = opts.bounds
    lo = math.log(b.tc_gap_days / DAYS_PER_YEAR)
    hi = math.log(b.tc_frac_max * span_max)
    if not lo < hi:
        raise FitError("the tc box of the longest window is empty")
    # end points included: LPPLS optima often sit on the box (tc_max, omega_min, m_max)
    dtc = np.exp(np.linspace(lo, hi, opts.n_tc))
    m = np.linspace(b.m[0], b.m[1], opts.n_m)
    om = np.linspace(b.omega[0], b.omega[1], opts.n_omega)
    return dtc, m, om


def screen_end_date(t: np.ndarray, y: np.ndarray, lengths: Sequence[int], opts: EngineOptions):
    """The slaved LPPLS cost of every window length on the screen grid.

    Parameters
    ----------
    t, y : ndarray
        Decimal-year times and log prices, ending at the common end date (at least
        ``max(lengths)`` points).
    lengths : sequence of int
        Window lengths (observations).

    Returns
    -------
    sse : ndarray, shape (len(lengths), n_tc, n_m, n_omega)
        ``inf`` outside each window's box.
    axes : (dtc, m, omega) in years and box units.
    """
    lengths = np.asarray(lengths, int)
    Lmax = int(lengths.max())
    if t.size < Lmax:
        raise FitError(f"{t.size} observations, fewer than the longest window of {Lmax}")
    tt = t[-Lmax:][::-1]  # backwards from the end date: suffix sums become prefix sums
    yy = y[-Lmax:][::-1] - y[-1]
    t2 = float(tt[0])
    spans = t2 - t[-lengths]  # t1 of each window is t[-L]
    dtc, m, om = _axes(opts, float(spans.max()))
    lg = np.log(dtc[:, None] + (t2 - tt)[None, :])          # (T, N)
    e1 = np.exp(m[None, :, None] * lg[:, None, :])          # (T, M, N)
    ph = om[None, :, None] * lg[:, None, :]                 # (T, W, N)
    c1, s1 = np.cos(ph), np.sin(ph)
    c2, s2 = c1 * c1 - s1 * s1, 2.0 * s1 * c1
    e2 = e1 * e1
    idx = lengths - 1

    def csum(a):  # prefix sums along the last axis read at every length -> (..., K)
        return np.cumsum(a, axis=-1)[..., idx]

    n_w = lengths.astype(float)                                   # (K,)
    s_y = csum(yy)                                                # (K,)
    s_yy = csum(yy * yy)
    s_f = csum(e1)                                                # (T, M, K)
    s_ff = csum(e2)
    s_yf = csum(e1 * yy)
    E1 = e1[:, :, None, :]                                        # (T, M, 1, N)
    E2 = e2[:, :, None, :]
    C1, S1 = c1[:, None, :, :], s1[:, None, :, :]                 # (T, 1, W, N)
    s_g, s_h = csum(E1 * C1), csum(E1 * S1)                       # (T, M, W, K)
    s_fg, s_fh = csum(E2 * C1), csum(E2 * S1)
    s_c2, s_s2 = csum(E2 * c2[:, None]), csum(E2 * s2[:, None])
    Y = yy[None, None, None, :]
    s_yg, s_yh = csum(Y * E1 * C1), csum(Y * E1 * S1)
    shape = s_g.shape                                             # (T, M, W, K)
    bc = lambda a: np.broadcast_to(a, shape)  # noqa: E731
    s_gg, s_hh, s_gh = 0.5 * (bc(s_ff[:, :, None]) + s_c2), 0.5 * (bc(s_ff[:, :, None]) - s_c2), 0.5 * s_s2
    M = np.empty(shape + (4, 4))
    M[..., 0, 0] = n_w
    M[..., 0, 1] = M[..., 1, 0] = bc(s_f[:, :, None])
    M[..., 0, 2] = M[..., 2, 0] = s_g
    M[..., 0, 3] = M[..., 3, 0] = s_h
    M[..., 1, 1] = bc(s_ff[:, :, None])
    M[..., 1, 2] = M[..., 2, 1] = s_fg
    M[..., 1, 3] = M[..., 3, 1] = s_fh
    M[..., 2, 2] = s_gg
    M[..., 2, 3] = M[..., 3, 2] = s_gh
    M[..., 3, 3] = s_hh
    b = np.empty(shape + (4,))
    b[..., 0] = s_y
    b[..., 1] = bc(s_yf[:, :, None])
    b[..., 2] = s_yg
    b[..., 3] = s_yh
    # scale rows and columns to unit diagonal (conditioning), a tiny ridge against singular cells
    d = np.sqrt(np.maximum(np.einsum("...ii->...i", M), 1e-300))
    Ms = M / (d[..., :, None] * d[..., None, :]) + 1e-12 * np.eye(4)
    bs = b / d
    beta = np.linalg.solve(Ms, bs[..., None])[..., 0]
    sse = bc(s_yy) - np.einsum("...i,...i->...", bs, beta)
    sse = np.moveaxis(sse, -1, 0)                                 # (K, T, M, W)
    inbox = dtc[None, :] <= opts.bounds.tc_frac_max * spans[:, None] * (1 + 1e-12)   # (K, T)
    sse = np.where(inbox[:, :, None, None] & np.isfinite(sse), sse, np.inf)
    return sse, (dtc, m, om)


def _local_minima(sse: np.ndarray) -> np.ndarray:
    """Boolean mask of cells no larger than any of their 26 grid neighbours (finite only)."""
    K = sse.shape[0]
    P = np.pad(sse, [(0, 0), (1, 1), (1, 1), (1, 1)], constant_values=np.inf)
    core = P[:, 1:-1, 1:-1, 1:-1]
    ok = np.isfinite(core)
    T, Mm, W = sse.shape[1:]
    for a in (0, 1, 2):
        for b in (0, 1, 2):
            for c in (0, 1, 2):
                if a == b == c == 1:
                    continue
                ok &= core <= P[:, a:a + T, b:b + Mm, c:c + W]
    assert ok.shape[0] == K
    return ok


def fit_end_date(dates: pd.DatetimeIndex, price: np.ndarray, t: np.ndarray, lengths: Sequence[int],
                 opts: EngineOptions, should_stop: Optional[Callable[[], bool]] = None,
                 only: Optional[Sequence[int]] = None) -> List[Dict[str, object]]:
    """Fit every window length ending at the last of ``dates``; one row (dict of
    :data:`FIT_COLUMNS`) per length, in the order of ``lengths``. ``only`` restricts the
    polish (and the rows) to some of the lengths; the screen still covers all, so the
    fits are those of the full run.

    Raises
    ------
    Interrupted
        When ``should_stop()`` turns true (checked between IPOPT solves).
    """
    y = np.log(price)
    sse, (dtc, m, om) = screen_end_date(t, y, lengths, opts)
    lmin = _local_minima(sse)
    fopts = opts.fit_options()
    rows = []
    T, Mm, W = sse.shape[1:]
    for k, L in enumerate(lengths):
        if only is not None and L not in only:
            continue
        win = Window(dates[-L:], price[-L:], t[-L:])
        prob = _LpplsProblem(win, opts.bounds, opts.pad_bucket)
        flat = np.where(lmin[k], sse[k], np.inf).ravel()
        order = np.argsort(flat, kind="stable")
        cand = [int(i) for i in order[:opts.polish] if np.isfinite(flat[i])]
        if not cand:  # no interior minimum: the best cell
            cand = [int(np.argmin(np.where(np.isfinite(sse[k]), sse[k], np.inf).ravel()))]
        X, pol = [], []
        for ci in cand:
            it, im, iw = np.unravel_index(ci, (T, Mm, W))
            x0 = np.array([dtc[it] / win.span, m[im], om[iw]])
            if should_stop is not None and should_stop():
                raise Interrupted("stopped between IPOPT solves")
            x, f, ok, nit = prob.solve(x0, opts.tol, opts.max_iter, mu_init=opts.mu_init)
            X.append(np.clip(x0, prob.lb, prob.ub))
            pol.append([len(X) - 1, *X[-1], *x, f, ok, nit])
        pol = np.array(pol, float)
        okrows = pol[pol[:, 8] > 0] if np.any(pol[:, 8] > 0) else pol
        j = int(np.argmin(okrows[:, 7]))
        best = okrows[j, 4:7]
        fit = _make_fit(prob, fopts, best, np.array(X), pol, 0.0)
        rows.append({"end": dates[-1], "start": dates[-L], "n_obs": int(L), "tc": fit.tc, "m": fit.m,
                     "omega": fit.omega, "A": fit.A, "B": fit.B, "C1": fit.C1, "C2": fit.C2, "sse": fit.sse,
                     "rmse": fit.rmse, "qualified": bool(fit.qualified),
                     "oscillations": float(fit.filters["oscillations"]), "damping": float(fit.filters["damping"]),
                     "n_polished": int(pol.shape[0])})
    return rows


def share_at_optimum(series: pd.Series, lengths: Sequence[int], n_windows: int = 200, seed: int = 0,
                     options: Optional[EngineOptions] = None, reference: Optional[LpplsOptions] = None,
                     rtol: float = 1e-6) -> pd.DataFrame:
    """The engine against a dense-grid reference optimum on randomly drawn windows.

    Windows: ``n_windows`` (end date, length) pairs drawn with
    ``numpy.random.default_rng(seed)`` among the end dates with ``max(lengths)`` of
    history and the given lengths. For each, the engine runs the screen of all
    ``lengths`` at that end date and polishes that length; the reference is
    :func:`~toolbox.markets.lppl.lppls.fit_lppls` with a dense start grid
    (default 6 x 4 x 12 = 288 starts, the 24 best-ranked polished by IPOPT). Columns:
    end, n_obs, sse_engine, sse_reference, rel_excess, at_optimum
    (``sse_engine <= sse_reference (1 + rtol)``).
    """
    from toolbox.markets.lppl.common import decimal_year
    from toolbox.markets.lppl.lppls import fit_lppls

    opts = options or EngineOptions()
    ref = reference or LpplsOptions(bounds=opts.bounds, grid=(6, 4, 12), polish=24, tol=opts.tol, min_obs=8)
    lengths = [int(v) for v in lengths]
    dates = series.index
    price = series.to_numpy(float)
    t = decimal_year(dates)
    rng = np.random.default_rng(int(seed))
    lo = max(lengths) - 1
    if dates.size <= lo:
        raise FitError(f"{dates.size} observations, fewer than the longest window of {max(lengths)}")
    ends = rng.integers(lo, dates.size, size=int(n_windows))
    Ls = rng.choice(lengths, size=int(n_windows))
    rows = []
    for e, L in zip(ends, Ls):
        e, L = int(e), int(L)
        r = fit_end_date(dates[:e + 1], price[:e + 1], t[:e + 1], lengths, opts, only=[L])[0]
        f = fit_lppls(series.iloc[e + 1 - L:e + 1], options=ref)
        rows.append({"end": dates[e], "n_obs": L, "sse_engine": r["sse"], "sse_reference": f.sse})
    df = pd.DataFrame(rows)
    df["rel_excess"] = df["sse_engine"] / df["sse_reference"] - 1.0
    df["at_optimum"] = df["rel_excess"] <= rtol
    return df
