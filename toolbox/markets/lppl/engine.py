"""A batched LPPLS fit engine for many windows that share an end date.

For windows ``[t_{e-L+1}, t_e]`` ending at the same date ``t_e`` and one absolute
``(tc, m, omega)``, the regressors ``f = (tc - t)^m``, ``g = f cos(omega ln(tc - t))``,
``h = f sin(...)`` are the same numbers in every window: only the range of the sums
changes. The eleven weighted sums of the Gram matrix and the four of the right-hand side
(see :func:`models.lppl.lppls_profile`) are therefore prefix sums backwards from the end
date, read off at every window length at once. A dense screen of ``(tc, m, omega)``
cells over all lengths of one end date costs about as much as one window's screen
times a small factor, in vectorised numpy (:func:`screen_end_date`).

The screen is on an absolute grid: ``tc - t2`` log-spaced from ``tc_gap_days`` to
``tc_frac_max`` times the longest window's span (each window uses the cells inside its
own box ``(t2, t2 + tc_frac_max span]``), ``m`` and ``omega`` evenly spaced over the
box (end points included) of :class:`~toolbox.markets.lppl.common.LpplsBounds`. Per
window the ``polish`` best local minima of the screened cost (over the 3-D grid, inside
the box) are refined by a batched, bounded Newton method on the same concentrated cost
(:mod:`toolbox.markets.lppl.newton`, all windows of a chunk of end dates at once; the
linear parameters are solved exactly at every step), then every window is restarted
from the optima of its ``neighbours`` nearest lengths at the same end date that beat its
own (:mod:`toolbox.markets.lppl.polish`); the best is the window's fit. Windows none of
whose starts converged are polished again by the exact-derivative IPOPT fit of
:mod:`toolbox.markets.lppl.lppls`, and ``method="ipopt"`` polishes every start with
IPOPT (the previous engine, kept as the reference). Optima with tc before t2 then hop
across the observations (the cost has a kink at each; :func:`~toolbox.markets.lppl.polish._gap_hops`),
and with warm starts (``cold_days``) only the first day of each week is screened
(:mod:`toolbox.markets.lppl.warm`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from toolbox.errors import FitError, InputError
from models.lppl import TINY
from toolbox.markets.lppl.common import (DAYS_PER_YEAR, DEFAULT_FILTER, WIDE_BOX, Filters, LpplsBounds, LpplsOptions,
                                        Window, filter_preset, on_search_edge, search_box)
from toolbox.markets.lppl.lppls import _LpplsProblem, _make_fit
from toolbox.markets.lppl.native import KERNELS, screen_sse, use_native
from toolbox.markets.lppl.polish import (Interrupted, _from_neighbours, _gap_hops, _near, _newton_windows, _run_newton,
                                        share_rows)

__all__ = ["EngineOptions", "screen_end_date", "fit_end_date", "fit_end_dates", "share_at_optimum", "FIT_COLUMNS"]

#: the columns of one fit row (the engine's output and the indicator's chunk files)
FIT_COLUMNS = ("end", "start", "n_obs", "tc", "m", "omega", "A", "B", "C1", "C2", "sse", "rmse", "qualified",
               "oscillations", "damping", "n_polished", "on_edge")


@dataclass(frozen=True)
class EngineOptions:
    """The batched engine: screen grid, polish and IPOPT settings.

    Parameters
    ----------
    n_tc, n_m, n_omega : int
        Screen grid: ``tc - t2`` log-spaced over the longest window's tc range after t2
        (``n_tc`` cells) and, when the box lets tc fall before t2, ``n_tc_before`` cells
        log-spaced before it (on half days, never on an observation), ``m`` and ``omega``
        evenly spaced over their box, end points included.
    polish : int
        Best local minima of the screen refined in each window.
    polish_sides : bool
        In a box that lets tc fall before t2: besides the ``polish`` best local minima,
        the best local minimum of the screen on each side of t2 (tc before it, tc after
        it) is polished too when it is not among them. The two sides are different
        families of fits (a critical time inside the window or ahead of it) whose
        screened costs are often close, and the coarse screen ranks them unreliably.
    tol, max_iter, mu_init : IPOPT settings (``mu_init`` small: polish in the basin).
    pad_bucket : int
        Windows are padded to multiples of this length (one solver per padded length).
    kernel : {"auto", "c", "numpy"}
        The screen's and the Newton polish's inner loops: compiled C
        (:mod:`toolbox.markets.lppl.native`; ``"auto"`` when a C compiler works) or numpy.
        Both give the same results to rounding.
    neighbours, neighbour_sep, neighbour_margin : the restarts of each window from the
        optima of its nearest lengths at the same end date (:mod:`toolbox.markets.lppl.polish`).
    hop_gaps, hop_starts, hop_rounds : the basin hops of tc across the observations for
        an optimum with tc before t2 (gaps on each side, starts polished, rounds;
        :func:`toolbox.markets.lppl.polish._gap_hops`); 0 turns them off.
    cold_days : int
        Warm starts (:mod:`toolbox.markets.lppl.warm`): only the first trading day of
        each block of ``cold_days`` calendar days is screened, the others start from the
        previous day's optima (0: every day screened; the legacy preset).
    warm_hop_rounds, warm_hop_starts, warm_neighbours : the hop rounds, hop starts and
        neighbours of a warm day.
    bounds, filters : the box and the qualification filters (:meth:`preset` gives a
        preset's filters with its box; the default is ``sornette2015`` in
        :data:`~toolbox.markets.lppl.common.WIDE_BOX`).
    """
    n_tc: int = 48
    n_m: int = 9
    n_omega: int = 49
    n_tc_before: int = 16
    polish: int = 1
    method: str = "newton"
    newton_rtol: float = 1e-10
    newton_max_iter: int = 60
    neighbours: int = 4
    neighbour_sep: float = 0.02
    neighbour_margin: float = 0.0
    polish_sides: bool = True
    hop_gaps: int = 4
    hop_starts: int = 2
    hop_rounds: int = 2
    cold_days: int = 7
    warm_hop_rounds: int = 1
    warm_hop_starts: int = 1
    warm_neighbours: int = 4
    fallback_ipopt: bool = True
    tol: float = 1e-7
    max_iter: int = 200
    mu_init: float = 1e-4
    pad_bucket: int = 50
    kernel: str = "auto"
    bounds: LpplsBounds = WIDE_BOX
    filters: Filters = field(default_factory=Filters)

    @classmethod
    def preset(cls, name: str = DEFAULT_FILTER, **kw) -> "EngineOptions":
        """The engine with a filter preset, in that preset's search box (the legacy box
        with its legacy grid)."""
        box = search_box(name)
        if box.tc_frac_min is None:
            # the legacy grid (n_tc_before is unused in a box without tc before t2; pinned
            # so that the legacy settings, and so its results folders, stay as they were)
            kw = {"n_tc": 20, "n_m": 5, "n_omega": 13, "n_tc_before": 8, "cold_days": 0, "polish": 2, "hop_starts": 1,
                  **kw}
        return cls(bounds=box, filters=filter_preset(name), **kw)

    def check(self) -> None:
        self.bounds.check()
        for nm in ("hop_gaps", "hop_starts", "hop_rounds", "cold_days", "warm_hop_rounds", "warm_hop_starts",
                   "warm_neighbours"):
            if int(getattr(self, nm)) < 0:
                raise InputError(f"{nm} must be a non-negative integer, got {getattr(self, nm)}")
        for nm in ("n_tc", "n_m", "n_omega", "n_tc_before", "polish", "max_iter", "pad_bucket"):
            if int(getattr(self, nm)) < 1:
                raise InputError(f"{nm} must be a positive integer, got {getattr(self, nm)}")
        if not self.tol > 0 or not self.mu_init > 0 or not self.newton_rtol > 0:
            raise InputError("tol, mu_init and newton_rtol must be positive")
        if self.method not in ("newton", "ipopt"):
            raise InputError(f"method must be 'newton' or 'ipopt', got {self.method!r}")
        if self.kernel not in KERNELS:
            raise InputError(f"kernel must be one of {', '.join(KERNELS)}, got {self.kernel!r}")
        if int(self.newton_max_iter) < 1:
            raise InputError(f"newton_max_iter must be a positive integer, got {self.newton_max_iter}")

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
    if b.tc_frac_min is not None and b.tc_frac_min < 0:
        # before t2: half days back from t2 (a trading day is a whole number of days, so
        # a cell never falls on an observation), log-spaced up to the box's lower end
        half = 0.5 / DAYS_PER_YEAR
        hi_b = math.log(-b.tc_frac_min * span_max)
        back = np.exp(np.linspace(math.log(half), hi_b, opts.n_tc_before))
        back = np.unique((np.floor(back * DAYS_PER_YEAR) + 0.5) / DAYS_PER_YEAR)
        dtc = np.concatenate([-back[::-1], dtc])
    m = np.linspace(b.m[0], b.m[1], opts.n_m)
    om = np.linspace(b.omega[0], b.omega[1], opts.n_omega)
    return dtc, m, om


def screen_end_date(t: np.ndarray, y: np.ndarray, lengths: Sequence[int], opts: EngineOptions, axes=None):
    """The slaved LPPLS cost of every window length on the screen grid.

    Parameters
    ----------
    t, y : ndarray
        Decimal-year times and log prices, ending at the common end date (at least
        ``max(lengths)`` points).
    lengths : sequence of int
        Window lengths (observations).
    axes : (dtc, m, omega), optional
        The grid's cells (``tc - t2`` in years ascending, ``m``, ``omega``) instead of the
        options' grid.

    Returns
    -------
    sse : ndarray, shape (len(lengths), n_tc, n_m, n_omega)
        ``inf`` outside each window's box (and where the Gram matrix is singular).
    axes : (dtc, m, omega) in years and box units.

    Notes
    -----
    Backwards from the end date the windows are prefixes of one series. The series is cut
    into blocks of ``gcd(lengths)`` points; each block's sums of the products of an
    ``m``-regressor (``f``, ``f^2``, ``y f``) with an ``omega``-regressor (``cos``,
    ``sin`` of ``omega L`` and ``2 omega L``) are one small matrix product per block and
    tc cell, and the windows' sums are cumulative sums over blocks. The constant is
    concentrated out (centred sums) and the remaining 3 x 3 normal equations are solved
    by an explicit Cholesky factorisation, cell by cell in vectorised numpy.
    """
    lengths = np.asarray(lengths, int)
    Lmax = int(lengths.max())
    if t.size < Lmax:
        raise FitError(f"{t.size} observations, fewer than the longest window of {Lmax}")
    tt = t[-Lmax:][::-1]  # backwards from the end date: suffix sums become prefix sums
    yy = y[-Lmax:][::-1] - y[-1]
    t2 = float(tt[0])
    spans = t2 - t[-lengths]  # t1 of each window is t[-L]
    dtc, m, om = _axes(opts, float(spans.max())) if axes is None else (np.asarray(a, float) for a in axes)
    inbox = dtc[None, :] <= opts.bounds.tc_frac_max * spans[:, None] * (1 + 1e-12)   # (K, T)
    if opts.bounds.tc_frac_min is not None:
        inbox &= dtc[None, :] >= opts.bounds.tc_frac_min * spans[:, None] * (1 + 1e-12)
    if use_native(opts.kernel):
        sse = screen_sse(t2 - tt, yy, dtc, m, om, lengths, valid=inbox)
        sse[~np.isfinite(sse)] = np.inf     # outside the box (not read off) and singular cells
        return sse, (dtc, m, om)
    T, Mm, W = dtc.size, m.size, om.size
    bs = int(np.gcd.reduce(lengths))
    J = Lmax // bs
    idx = lengths // bs - 1                                       # (K,) block index of each window's end
    lg = np.log(np.abs(dtc[:, None] + (t2 - tt)[None, :]) + TINY)  # (T, N): ln |tc - t|
    e1 = np.exp(m[None, :, None] * lg[:, None, :])                # (T, M, N)
    e2 = e1 * e1
    ph = om[None, :, None] * lg[:, None, :]                       # (T, W, N)
    c1, s1 = np.cos(ph), np.sin(ph)
    trig1 = np.concatenate([c1, s1], axis=1)                      # (T, 2W, N)
    trig2 = np.concatenate([trig1, c1 * c1 - s1 * s1, 2.0 * s1 * c1], axis=1)   # (T, 4W, N)

    def blocks(a):  # (T, R, N) -> (T, J, R, bs)
        return a.reshape(a.shape[0], a.shape[1], J, bs).transpose(0, 2, 1, 3)

    def prefix(a):  # block sums (T, J, ...) -> window sums (T, K, ...)
        return np.cumsum(a, axis=1)[:, idx]

    def cross(left, right):  # sum of left_m * right_w over each window -> (T, K, M, R)
        return prefix(np.matmul(blocks(left), blocks(right).transpose(0, 1, 3, 2)))

    P1 = cross(e1, trig1)                                         # s_g, s_h
    P2 = cross(e2, trig2)                                         # s_fg, s_fh, s_c2, s_s2
    P3 = cross(e1 * yy, trig1)                                    # s_yg, s_yh

    def msum(a):  # (T, M, N) -> (T, K, M, 1)
        return prefix(a.reshape(T, Mm, J, bs).sum(-1).transpose(0, 2, 1))[..., None]

    s_f, s_ff, s_yf = msum(e1), msum(e2), msum(e1 * yy)
    n = lengths.astype(float)[None, :, None, None]
    ycs = np.cumsum(yy)
    s_y = ycs[lengths - 1][None, :, None, None]
    s_yy = np.cumsum(yy * yy)[lengths - 1][None, :, None, None]
    s_g, s_h = P1[..., :W], P1[..., W:]
    s_fg, s_fh, s_c2, s_s2 = (P2[..., i * W:(i + 1) * W] for i in range(4))
    s_yg, s_yh = P3[..., :W], P3[..., W:]
    # the constant concentrated out: centred sums of (f, g, h) and y
    fm, gm, hm, ym = s_f / n, s_g / n, s_h / n, s_y / n
    a11 = s_ff - s_f * fm
    a12 = s_fg - s_f * gm
    a13 = s_fh - s_f * hm
    a22 = 0.5 * (s_ff + s_c2) - s_g * gm
    a23 = 0.5 * s_s2 - s_g * hm
    a33 = 0.5 * (s_ff - s_c2) - s_h * hm
    b1 = s_yf - s_f * ym
    b2 = s_yg - s_g * ym
    b3 = s_yh - s_h * ym
    syy = s_yy - s_y * ym
    with np.errstate(invalid="ignore", divide="ignore"):
        # Cholesky of the 3 x 3 centred Gram matrix, a tiny ridge against singular cells
        l11 = np.sqrt(a11 * (1 + 1e-12))
        l21, l31 = a12 / l11, a13 / l11
        l22 = np.sqrt(a22 * (1 + 1e-12) - l21 * l21)
        l32 = (a23 - l31 * l21) / l22
        l33 = np.sqrt(a33 * (1 + 1e-12) - l31 * l31 - l32 * l32)
        z1 = b1 / l11
        z2 = (b2 - l21 * z1) / l22
        z3 = (b3 - l31 * z1 - l32 * z2) / l33
        sse = syy - (z1 * z1 + z2 * z2 + z3 * z3)               # (T, K, M, W)
    sse = np.moveaxis(sse, 1, 0)                                  # (K, T, M, W)
    sse = np.where(inbox[:, :, None, None] & np.isfinite(sse), sse, np.inf)
    return sse, (dtc, m, om)


def _local_minima(sse: np.ndarray) -> np.ndarray:
    """Boolean mask of cells no larger than any of their 26 grid neighbours (finite only):
    the cell equals the minimum over its 3 x 3 x 3 box, taken axis by axis."""
    box = sse
    for ax in (1, 2, 3):
        pad = [(0, 0)] * 4
        pad[ax] = (1, 1)
        P = np.pad(box, pad, constant_values=np.inf)
        n = box.shape[ax]
        box = np.minimum(np.minimum(P.take(range(0, n), axis=ax), P.take(range(1, n + 1), axis=ax)),
                         P.take(range(2, n + 2), axis=ax))
    return np.isfinite(sse) & (sse <= box)


def _candidates(sse_k: np.ndarray, lmin_k: np.ndarray, n: int) -> List[int]:
    """The ``n`` best local minima of one window's screen (flat cell indices), else its best cell."""
    flat = np.where(lmin_k, sse_k, np.inf).ravel()
    order = np.argsort(flat, kind="stable")
    cand = [int(i) for i in order[:n] if np.isfinite(flat[i])]
    if not cand:
        cand = [int(np.argmin(np.where(np.isfinite(sse_k), sse_k, np.inf).ravel()))]
    return cand


def _row(end, start, t1, t2, L, x, sse, beta, ymean, opts: EngineOptions, n_polished: int) -> Dict[str, object]:
    """One fit row from the scaled optimum and the linear parameters of the scaled problem."""
    span = t2 - t1
    sc, m, om = (float(v) for v in x)
    A, B, C1, C2 = (float(v) for v in beta)
    k = span ** (-m)  # (tc - t)^m in years = span^m (scaled)^m
    a = om * math.log(span)
    C1y = k * (C1 * math.cos(a) - C2 * math.sin(a))
    C2y = k * (C1 * math.sin(a) + C2 * math.cos(a))
    sse = max(float(sse), 0.0)
    tc = t2 + sc * span
    rmse = math.sqrt(sse / L)
    lb, ub = opts.bounds.box(span)
    edge = on_search_edge(x, lb, ub)
    flt = opts.filters.evaluate(tc, m, om, B * k, C1y, C2y, rmse, t1, t2, on_edge=edge)
    return {"end": end, "start": start, "n_obs": int(L), "tc": float(tc), "m": m, "omega": om,
            "A": A + ymean, "B": B * k, "C1": C1y, "C2": C2y, "sse": sse, "rmse": rmse,
            "qualified": bool(flt["qualified"]), "oscillations": float(flt["oscillations"]),
            "damping": float(flt["damping"]), "n_polished": int(n_polished), "on_edge": bool(edge)}


def _polish_ipopt(dates, price, t, lengths, sel, sse, lmin, axes, opts, should_stop, n_starts):
    """IPOPT from each window's best screen cells (the reference polish)."""
    dtc, m, om = axes
    T, Mm, W = sse.shape[1:]
    fopts = opts.fit_options()
    rows = []
    for k in sel:
        L = lengths[k]
        win = Window(dates[-L:], price[-L:], t[-L:])
        prob = _LpplsProblem(win, opts.bounds, opts.pad_bucket)
        X0 = [np.array([dtc[it] / win.span, m[im], om[iw]])
              for it, im, iw in (np.unravel_index(ci, (T, Mm, W)) for ci in _candidates(sse[k], lmin[k], n_starts))]
        rows.append(_ipopt_row(prob, fopts, X0, opts, should_stop))
    return rows


def _ipopt_row(prob, fopts, X0, opts, should_stop):
    win = prob.win
    X, pol = [], []
    for x0 in X0:
        if should_stop is not None and should_stop():
            raise Interrupted("stopped between IPOPT solves")
        x, f, ok, nit = prob.solve(x0, opts.tol, opts.max_iter, mu_init=opts.mu_init)
        X.append(np.clip(x0, prob.lb, prob.ub))
        pol.append([len(X) - 1, *X[-1], *x, f, ok, nit])
    pol = np.array(pol, float)
    okrows = pol[pol[:, 8] > 0] if np.any(pol[:, 8] > 0) else pol
    best = okrows[int(np.argmin(okrows[:, 7])), 4:7]
    fit = _make_fit(prob, fopts, best, np.array(X), pol, 0.0)
    L = win.n
    return {"end": win.dates[-1], "start": win.dates[0], "n_obs": int(L), "tc": fit.tc, "m": fit.m,
            "omega": fit.omega, "A": fit.A, "B": fit.B, "C1": fit.C1, "C2": fit.C2, "sse": fit.sse,
            "rmse": fit.rmse, "qualified": bool(fit.qualified),
            "oscillations": float(fit.filters["oscillations"]), "damping": float(fit.filters["damping"]),
            "n_polished": int(pol.shape[0]), "on_edge": bool(fit.active_bounds)}


def fit_end_dates(dates: pd.DatetimeIndex, price: np.ndarray, t: np.ndarray, ends: Sequence[int],
                  lengths: Sequence[int], opts: EngineOptions, should_stop: Optional[Callable[[], bool]] = None,
                  only: Optional[Sequence[int]] = None) -> List[Dict[str, object]]:
    """Fit every window length ending at each of the positions ``ends`` of ``dates``; one
    row (dict of :data:`FIT_COLUMNS`) per end date and length, in the order of ``ends``
    then ``lengths``. ``only`` restricts the rows (and, without warm starts, the polish)
    to some of the lengths; the screen still covers all.

    Each end date is screened on its own; the Newton polish of all the end dates' windows
    runs in shared batches (each problem's iterations are its own, so the fits do not
    depend on which windows share a batch); windows none of whose starts converged are
    polished again by IPOPT (``fallback_ipopt``), which is kept when it does better.
    With ``cold_days`` (warm starts, :mod:`toolbox.markets.lppl.warm`) only the first
    trading day of each block of ``cold_days`` calendar days is screened; the others
    start from the previous day's optima, and the days since the block's first are
    fitted as well when asked for a day inside it, so that a day's fits depend on the
    prices and the options alone.

    Raises
    ------
    Interrupted
        When ``should_stop()`` turns true (checked between end dates, polish batches and
        IPOPT solves).
    """
    if opts.method == "newton" and opts.cold_days > 0:
        from toolbox.markets.lppl.warm import fit_warm

        return fit_warm(dates, price, t, ends, lengths, opts, should_stop, only)
    return _fit_batch(dates, price, t, ends, lengths, opts, should_stop, only)


def _fit_batch(dates: pd.DatetimeIndex, price: np.ndarray, t: np.ndarray, ends: Sequence[int],
               lengths: Sequence[int], opts: EngineOptions, should_stop: Optional[Callable[[], bool]] = None,
               only: Optional[Sequence[int]] = None, warm: Optional[Dict[int, np.ndarray]] = None
               ) -> List[Dict[str, object]]:
    """:func:`fit_end_dates` on its own end dates (``warm``: per end date, the starts of
    every length as absolute ``(tc, m, omega)`` rows, instead of its screen)."""
    y = np.log(price)
    rows: List[Dict[str, object]] = []
    wins: List[dict] = []
    for e in ends:
        e = int(e)
        if should_stop is not None and should_stop():
            raise Interrupted("stopped between end dates")
        if warm is not None and e in warm:   # no screen: the previous day's optima
            from toolbox.markets.lppl.warm import warm_windows

            sel = [k for k, L in enumerate(lengths) if only is None or L in only]
            want = set(sel)
            near = sel if only is None else sorted(set(sel) | {j for k in sel
                                                              for j in _near(lengths, k, opts.neighbours)})
            for wn in warm_windows(e, t, y, lengths, near, warm[e], opts):
                wn["want"] = wn["k"] in want
                wins.append(wn)
            continue
        sse, axes = screen_end_date(t[:e + 1], y[:e + 1], lengths, opts)
        native = opts.method != "ipopt" and use_native(opts.kernel)
        lmin = None if native else _local_minima(sse)
        sel = [k for k, L in enumerate(lengths) if only is None or L in only]
        if opts.method == "ipopt":
            rows.extend(_polish_ipopt(dates[:e + 1], price[:e + 1], t[:e + 1], lengths, sel, sse, lmin, axes, opts,
                                      should_stop, opts.polish))
        else:
            want = set(sel)
            near = sel if only is None else sorted(set(sel) | {j for k in sel
                                                              for j in _near(lengths, k, opts.neighbours)})
            for wn in _newton_windows(e, t, y, lengths, near, sse, lmin, axes, opts):
                wn["want"] = wn["k"] in want
                wins.append(wn)
    if opts.method == "ipopt":
        return rows
    share_rows(wins, opts)
    best = _run_newton(wins, opts, should_stop)
    # a warm day starts from optima the previous day's neighbours and hops reached
    nopts = dataclasses.replace(opts, neighbours=opts.warm_neighbours) if warm else opts
    if nopts.neighbours > 0:
        best = _from_neighbours(wins, best, lengths, nopts, should_stop)
    best = _gap_hops(wins, best, opts, should_stop, starts=opts.warm_hop_starts if warm else None,
                     rounds=opts.warm_hop_rounds if warm else None)
    fopts = opts.fit_options()
    dv = dates.to_numpy()
    for wn, (x, f, beta, converged) in zip(wins, best):
        if not wn["want"]:
            continue
        e, L = wn["e"], wn["L"]
        n_c = len(wn["x0"])
        if not converged and opts.fallback_ipopt:
            win = Window(dates[e + 1 - L:e + 1], price[e + 1 - L:e + 1], t[e + 1 - L:e + 1])
            prob = _LpplsProblem(win, opts.bounds, opts.pad_bucket)
            r = _ipopt_row(prob, fopts, [x], opts, should_stop)
            if r["sse"] <= f:
                r["n_polished"] = n_c + 1
                rows.append(r)
                continue
        rows.append(_row(pd.Timestamp(dv[e]), pd.Timestamp(dv[e + 1 - L]), float(t[e + 1 - L]), float(t[e]), L, x, f,
                         beta, wn["ymean"], opts, n_c))
    return rows


def fit_end_date(dates: pd.DatetimeIndex, price: np.ndarray, t: np.ndarray, lengths: Sequence[int],
                 opts: EngineOptions, should_stop: Optional[Callable[[], bool]] = None,
                 only: Optional[Sequence[int]] = None) -> List[Dict[str, object]]:
    """Fit every window length ending at the last of ``dates`` (:func:`fit_end_dates`
    with one end date); one row per length, in the order of ``lengths``."""
    return fit_end_dates(dates, price, t, [len(dates) - 1], lengths, opts, should_stop, only)


def share_at_optimum(*args, **kw):
    """The engine against the dense global reference on random windows: see
    :func:`toolbox.markets.lppl.reference.share_at_optimum`."""
    from toolbox.markets.lppl.reference import share_at_optimum as _share

    return _share(*args, **kw)
