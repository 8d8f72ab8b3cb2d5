"""The ``lppls`` fit (Filimonov & Sornette 2013) with slaved linear parameters: one IPOPT
solver per (padded) window length, a ranked multi-start, and the profile over tc."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Dict, List, Optional, Sequence, Tuple

import casadi as ca
import numpy as np
import pandas as pd

from models import lppl as model
from toolbox.errors import InputError
from toolbox.markets.lppl.common import (_IPOPT, LpplsBounds, LpplsOptions, Window,
                                        _active, _fit_summary, _over_times, decimal_year, from_decimal_year,
                                        prepare_window, stop_requested)


# --------------------------------------------------------------------------- solvers (built once)
@lru_cache(maxsize=None)
def _lppls_solver(n: int, tol: float = 1e-7, max_iter: int = 200, mu_init: float = 0.1) -> ca.Function:
    """IPOPT on the slaved LPPLS cost at ``n`` points; data (s, y, w) are parameters.

    The objective, its gradient and its Hessian are the closed-form moment expressions
    of :func:`models.lppl.lppls_profile_derivatives` (exact, checked against CasADi's
    automatic differentiation of :func:`models.lppl.lppls_profile` in the tests), passed
    to IPOPT as ``grad_f`` and ``hess_lag``.
    """
    G = model.lppls_profile_derivatives(n)
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p", 3 * n)
    args = (x[0], x[1], x[2], p[:n], p[n:2 * n], p[2 * n:])
    sse, grad, hess = G(*args)[:3]
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", 0, 1)
    grad_f = ca.Function("lppls_grad_f", [x, p], [sse, grad], ["x", "p"], ["f", "grad_f_x"])
    hess_lag = ca.Function("lppls_hess_lag", [x, p, lam_f, lam_g], [ca.triu(lam_f * hess)],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    opts = dict(_IPOPT)
    opts.update({"ipopt.tol": float(tol), "ipopt.max_iter": int(max_iter), "ipopt.mu_init": float(mu_init),
                 "grad_f": grad_f, "hess_lag": hess_lag})
    return ca.nlpsol(f"lppls_nlp_{n}", "ipopt", {"x": x, "p": p, "f": sse}, opts)


@lru_cache(maxsize=None)
def _lppls_screen(n: int, k: int) -> ca.Function:
    """The slaved cost at ``k`` candidate points at once (map of the model's Function)."""
    return model.lppls_profile(n).map(k)


def _pad(n: int, bucket: Optional[int]) -> int:
    if not bucket:
        return n
    return int(math.ceil(n / bucket) * bucket)


class _LpplsProblem:
    """One window's data, scaled, padded, with its box; reuses the cached solver."""

    def __init__(self, win: Window, bounds: LpplsBounds, pad_bucket: Optional[int] = None):
        self.win = win
        self.n = win.n
        self.npad = _pad(self.n, pad_bucket)
        s = (win.t - win.t2) / win.span
        y = np.log(win.price)
        self.ymean = float(y.mean())
        yc = y - self.ymean
        pad = self.npad - self.n
        self.s = np.concatenate([s, np.full(pad, s[0])])
        self.yc = np.concatenate([yc, np.zeros(pad)])
        self.w = np.concatenate([np.ones(self.n), np.zeros(pad)])
        self.p = ca.DM(np.concatenate([self.s, self.yc, self.w]))
        self.lb, self.ub = bounds.box(win.span)

    def to_scaled(self, tc: float, m: float, omega: float) -> np.ndarray:
        x = np.array([(tc - self.win.t2) / self.win.span, m, omega])
        return np.clip(x, self.lb, self.ub)

    def screen(self, X: np.ndarray) -> np.ndarray:
        F = _lppls_screen(self.npad, X.shape[0])
        out = F(X[:, 0][None, :], X[:, 1][None, :], X[:, 2][None, :], self.s, self.yc, self.w)
        v = np.array(out[0]).ravel()
        v[~np.isfinite(v)] = np.inf
        return v

    def solve(self, x0: np.ndarray, tol: float, max_iter: int, fix_tc: Optional[float] = None,
              mu_init: float = 0.1):
        S = _lppls_solver(self.npad, tol, max_iter, mu_init)
        lb, ub = self.lb.copy(), self.ub.copy()
        if fix_tc is not None:
            lb[0] = ub[0] = fix_tc
        x0 = np.clip(np.asarray(x0, float), lb, ub)
        r = S(x0=x0, lbx=lb, ubx=ub, p=self.p)
        st = S.stats()
        return np.clip(np.array(r["x"]).ravel(), lb, ub), float(r["f"]), bool(st["success"]), int(st["iter_count"])

    def linear(self, x: np.ndarray) -> Tuple[float, float, float, float, float]:
        """SSE and (A, B, C1, C2) in decimal-year units at scaled ``x``."""
        F = model.lppls_profile(self.npad)
        sse, A, B, C1, C2 = (float(v) for v in F(x[0], x[1], x[2], self.s, self.yc, self.w))
        m, om = x[1], x[2]
        span = self.win.span
        k = span ** (-m)  # (tc - t)^m in years = span^m * (scaled)^m
        a = om * math.log(span)  # ln(dt_years) = ln(dt_scaled) + ln(span)
        C1y = k * (C1 * math.cos(a) - C2 * math.sin(a))
        C2y = k * (C1 * math.sin(a) + C2 * math.cos(a))
        return sse, A + self.ymean, B * k, C1y, C2y


# --------------------------------------------------------------------------- lppls fit

@dataclass(frozen=True)
class LpplsFit:
    """Result of an ``lppls`` fit (times in decimal years; A, B, C1, C2 for log prices
    with ``tc - t`` in years)."""
    method: str
    start: pd.Timestamp
    end: pd.Timestamp
    tc: float
    m: float
    omega: float
    A: float
    B: float
    C1: float
    C2: float
    sse: float
    rmse: float
    n_obs: int
    t1: float
    t2: float
    active_bounds: Tuple[str, ...]
    qualified: bool
    filters: Dict[str, float]
    n_starts: int
    n_polished: int
    n_at_best: int
    seconds: float
    dates: pd.DatetimeIndex = field(repr=False)
    price: np.ndarray = field(repr=False)
    starts: np.ndarray = field(repr=False)
    polished: np.ndarray = field(repr=False)

    @property
    def tc_date(self) -> pd.Timestamp:
        return from_decimal_year(self.tc)

    @property
    def C(self) -> float:
        return math.hypot(self.C1, self.C2)

    def log_price_fit(self, t: Optional[np.ndarray] = None) -> np.ndarray:
        """The fitted log price at decimal-year times ``t`` (default: the window's)."""
        t = decimal_year(self.dates) if t is None else np.asarray(t, float)
        F = _over_times("lppls_price", t.size)
        return np.array(F(t[None, :], self.tc, self.m, self.omega, self.A, self.B, self.C1, self.C2)).ravel()

    def summary(self) -> Dict[str, object]:
        """The figures the CLI prints (``--json`` keys)."""
        return _fit_summary(self)

    def to_pandas(self) -> pd.Series:
        d = self.summary()
        d.update({"start": str(self.start.date()), "end": str(self.end.date()),
                  "n_starts": self.n_starts, "n_polished": self.n_polished, "n_at_best": self.n_at_best})
        d.update({k: v for k, v in self.filters.items()})
        d["active_bounds"] = ",".join(self.active_bounds)
        return pd.Series(d, name="lppls")

    def plot(self, ax=None):
        """Price and fitted LPPLS curve (log scale), with tc marked."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(8, 4))
        t = decimal_year(self.dates)
        ax.semilogy(t, self.price, lw=0.8, label="close")
        ax.semilogy(t, np.exp(self.log_price_fit(t)), lw=1.5, label="LPPLS fit")
        ax.axvline(self.tc, color="r", ls="--", lw=1, label=f"tc = {self.tc_date.date()}")
        ax.set_xlabel("time (decimal year)")
        ax.set_ylabel("index level (points, log scale)")
        ax.legend(loc="upper left")
        return ax



def _fit_problem(prob: _LpplsProblem, opts: LpplsOptions, extra_starts: Sequence[np.ndarray] = (),
                 force_extra: bool = False):
    """Multi-start on one window: returns (best x, best sse, starts, polished table).

    Every start (the design's, then any ``extra_starts``) is ranked by its cost; IPOPT
    polishes the ``opts.polish`` best (all if None), plus the extra starts when
    ``force_extra``. Table columns: start index, start (3), optimum (3), sse, success,
    iterations.
    """
    X = prob.lb + opts.unit_starts() * (prob.ub - prob.lb)
    ne = len(extra_starts)
    if ne:
        X = np.vstack([np.clip(np.atleast_2d(np.asarray(extra_starts, float)), prob.lb, prob.ub), X])
    k = X.shape[0]
    cost = prob.screen(X)
    order = [int(i) for i in np.argsort(cost, kind="stable")]
    npol = k if opts.polish is None else min(int(opts.polish), k)
    # polish the best-ranked starts, one per omega level: neighbours in omega usually
    # share a basin, and the LPPLS cost is most multimodal in omega
    n_om = opts.grid[2] if opts.starts == "grid" else max(1, round(k ** (1 / 3)))
    sep = 0.5 * (prob.ub[2] - prob.lb[2]) / n_om
    chosen: List[int] = []
    for i in order:
        if len(chosen) >= npol:
            break
        if npol < k and any(abs(X[i, 2] - X[j, 2]) < sep for j in chosen):
            continue
        chosen.append(i)
    for i in order:  # fewer distinct levels than npol: fill up in rank order
        if len(chosen) >= npol:
            break
        if i not in chosen:
            chosen.append(i)
    if force_extra:
        chosen = list(range(ne)) + [i for i in chosen if i >= ne]
    rows = []
    best_x, best_f = None, np.inf
    for i in chosen:
        if stop_requested():  # SIGINT/SIGTERM arrived (CasADi swallows it inside a solve)
            from toolbox import interrupt
            from toolbox.errors import Interrupted

            raise Interrupted(interrupt.requested() or 2)
        x, f, ok, it = prob.solve(X[i], opts.tol, opts.max_iter, mu_init=opts.mu_init)
        rows.append([i, *X[i], *x, f, ok, it])
        if ok and f < best_f:
            best_x, best_f = x, f
    if best_x is None:  # no start converged: keep the lowest cost reached
        j = int(np.argmin([r[7] for r in rows]))
        best_x, best_f = np.array(rows[j][4:7]), rows[j][7]
    return best_x, best_f, X, np.array(rows, dtype=float)


def _make_fit(prob: _LpplsProblem, opts: LpplsOptions, x, X, pol, seconds) -> LpplsFit:
    win = prob.win
    sse, A, B, C1, C2 = prob.linear(x)
    sse = max(sse, 0.0)
    tc = win.t2 + x[0] * win.span
    rmse = math.sqrt(sse / win.n)
    active = _active(x, prob.lb, prob.ub, ("tc", "m", "omega"))
    flt = opts.filters.evaluate(tc, x[1], x[2], B, C1, C2, rmse, win.t1, win.t2, on_edge=bool(active))
    fbest = np.nanmin(pol[:, 7]) if pol.size else sse
    n_at_best = int(np.sum(np.abs(pol[:, 7] - fbest) <= 1e-6 * max(fbest, 1e-12))) if pol.size else 0
    return LpplsFit(
        method="lppls", start=win.dates[0], end=win.dates[-1], tc=float(tc), m=float(x[1]),
        omega=float(x[2]), A=A, B=B, C1=C1, C2=C2, sse=sse, rmse=rmse, n_obs=win.n,
        t1=win.t1, t2=win.t2, active_bounds=active,
        qualified=bool(flt["qualified"]), filters=flt, n_starts=int(X.shape[0]),
        n_polished=int(pol.shape[0]), n_at_best=n_at_best, seconds=float(seconds),
        dates=win.dates, price=win.price, starts=X, polished=pol)


def fit_lppls(series: pd.Series, start=None, end=None, options: Optional[LpplsOptions] = None) -> LpplsFit:
    """Fit the LPPLS model (Filimonov & Sornette 2013) to log prices on ``[start, end]``.

    Parameters
    ----------
    series : pandas.Series
        Prices (positive) with a DatetimeIndex.
    start, end : date-like, optional
        Window (inclusive); default the whole series.
    options : LpplsOptions, optional

    Returns
    -------
    LpplsFit
        ``seconds`` is the time of the multi-start itself (screening and IPOPT), not
        the one-off build of the solver.

    Raises
    ------
    InputError, DataError, FitError
        See :func:`prepare_window`; FitError also when the tc box is empty.
    """
    opts = options or LpplsOptions()
    opts.check()
    win = prepare_window(series, start, end, opts.min_obs)
    prob = _LpplsProblem(win, opts.bounds)
    _lppls_solver(prob.npad, opts.tol, opts.max_iter, opts.mu_init)  # build outside the timed part (once per length)
    _lppls_screen(prob.npad, opts.unit_starts().shape[0])
    t0 = time.perf_counter()
    x, _, X, pol = _fit_problem(prob, opts)
    seconds = time.perf_counter() - t0
    return _make_fit(prob, opts, x, X, pol, seconds)


# --------------------------------------------------------------------------- tc uncertainty
@dataclass(frozen=True)
class TcProfile:
    """Profile of the LPPLS cost over tc (m and omega re-optimised at each tc).

    The interval is the set of tc with ``n ln(SSE(tc)/SSE*) <= chi2_1(level)``, its ends
    interpolated linearly between grid points (a
    likelihood-ratio interval under i.i.d. Gaussian residuals; daily residuals are
    autocorrelated, so it is optimistic: read it as a lower bound of the uncertainty).
    ``low_at_bound`` / ``high_at_bound`` tell when it is cut by the box.
    """
    tc: np.ndarray
    sse: np.ndarray
    level: float
    tc_best: float
    sse_best: float
    low: float
    high: float
    low_at_bound: bool
    high_at_bound: bool

    @property
    def low_date(self) -> pd.Timestamp:
        return from_decimal_year(self.low)

    @property
    def high_date(self) -> pd.Timestamp:
        return from_decimal_year(self.high)

    def to_pandas(self) -> pd.DataFrame:
        return pd.DataFrame({"tc_decimal_year": self.tc, "tc_date": [str(from_decimal_year(v).date()) for v in self.tc],
                             "sse": self.sse})

    def plot(self, ax=None):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot(self.tc, self.sse, ".-")
        ax.axvspan(self.low, self.high, alpha=0.2, label=f"{self.level:.0%} interval")
        ax.axvline(self.tc_best, color="r", ls="--", lw=1)
        ax.set_xlabel("tc (decimal year)")
        ax.set_ylabel("profile SSE (log-price$^2$)")
        ax.legend()
        return ax


def tc_profile(series: pd.Series, fit_result: LpplsFit, n_grid: int = 25, level: float = 0.95,
               options: Optional[LpplsOptions] = None) -> TcProfile:
    """Profile the cost over tc across the box, warm-started from the fit.

    Raises
    ------
    InputError
        ``n_grid`` below 3 or ``level`` not in (0, 1).
    """
    from scipy.stats import chi2

    if int(n_grid) < 3:
        raise InputError(f"n_grid must be at least 3, got {n_grid}")
    if not 0 < level < 1:
        raise InputError(f"level must be in (0, 1), got {level}")
    opts = options or LpplsOptions()
    win = prepare_window(series, fit_result.start, fit_result.end, opts.min_obs)
    prob = _LpplsProblem(win, opts.bounds)
    xbest = prob.to_scaled(fit_result.tc, fit_result.m, fit_result.omega)
    grid = np.unique(np.concatenate([np.linspace(prob.lb[0], prob.ub[0], int(n_grid)), [xbest[0]]]))
    sse = np.full(grid.size, np.nan)
    ib = int(np.argmin(np.abs(grid - xbest[0])))
    for direction in (range(ib, grid.size), range(ib - 1, -1, -1)):
        x0 = xbest.copy()
        for i in direction:
            x0[0] = grid[i]
            best = None
            for cand in (x0, np.array([grid[i], *(0.5 * (prob.lb[1:] + prob.ub[1:]))])):
                x, f, ok, _ = prob.solve(cand, opts.tol, opts.max_iter, fix_tc=grid[i])
                if best is None or f < best[1]:
                    best = (x, f)
            sse[i] = best[1]
            x0 = best[0].copy()
    sse_best = float(np.nanmin(sse))
    tc = win.t2 + grid * win.span
    thr = sse_best * math.exp(chi2.ppf(level, 1) / win.n)
    inside = np.flatnonzero(sse <= thr)
    lo_i, hi_i = int(inside.min()), int(inside.max())

    def cross(i_in, i_out):  # linear interpolation of the threshold crossing
        s_in, s_out = sse[i_in], sse[i_out]
        if not np.isfinite(s_out) or s_out <= s_in:
            return float(tc[i_in])
        return float(tc[i_in] + (thr - s_in) / (s_out - s_in) * (tc[i_out] - tc[i_in]))

    low = float(tc[0]) if lo_i == 0 else cross(lo_i, lo_i - 1)
    high = float(tc[-1]) if hi_i == grid.size - 1 else cross(hi_i, hi_i + 1)
    return TcProfile(tc=tc, sse=sse, level=level, tc_best=float(tc[int(np.nanargmin(sse))]), sse_best=sse_best,
                     low=low, high=high, low_at_bound=lo_i == 0, high_at_bound=hi_i == grid.size - 1)


