"""LPPL crash-time forecasting as bounded CasADi/IPOPT NLPs.

Two methods:

``lppls``
    The field's standard (Filimonov & Sornette 2013) on log prices. The linear
    parameters (A, B, C1, C2) are slaved: solved exactly inside the CasADi graph
    (:func:`models.lppl.lppls_profile`), so IPOPT solves a bounded NLP in
    (tc, m, omega) only, with exact gradient and Hessian. A deterministic set of starts
    (a grid or a Sobol set) is screened with the same graph and the best-ranked starts
    are polished by IPOPT. One solver per (padded) window length is built once and
    reused over starts and windows, with the data passed as NLP parameters.

``thesis``
    The source's three steps (ch. 5): (1) the power law ``A + B (tc - t)^z`` fitted to
    prices as a bounded NLP in (A, B, tc, z); (2) the FFT of its residual, whose
    low-frequency peak gives omega-hat (rule: :func:`fft_omega`); (3) the oscillation
    ``C (tc' - t)^m cos(omega ln(tc' - t) + phi)`` fitted to the residual as a bounded
    NLP in (C, tc', m, omega, phi), started from (tc, z, omega-hat) with C and phi drawn
    from a seeded generator. tc' is the forecast.

Time is in decimal years (:func:`decimal_year`, linear in calendar days; every fit is
invariant to a linear change of time unit, only B, C1, C2 and C scale). Internally each
window is mapped to ``s = (t - t2) / (t2 - t1)`` so the NLPs are well scaled.
"""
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
from toolbox.errors import DataError, FitError, InputError

__all__ = [
    "decimal_year", "from_decimal_year", "LpplsBounds", "LpplsOptions", "Filters",
    "LpplsFit", "fit_lppls", "TcProfile", "tc_profile", "ThesisOptions", "ThesisFit",
    "fit_thesis", "fft_omega", "FftPeak", "fit", "IndicatorOptions", "Indicator",
    "confidence_indicator", "prepare_window",
]

_EPOCH = pd.Timestamp("2000-01-01")
DAYS_PER_YEAR = 365.2425
_IPOPT = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}


# --------------------------------------------------------------------------- time
def decimal_year(dates) -> np.ndarray:
    """Dates as decimal years, linear in calendar days: ``2000 + days since
    2000-01-01 / 365.2425`` (within a day of the calendar's decimal year)."""
    idx = pd.DatetimeIndex(pd.to_datetime(dates))
    return 2000.0 + (idx - _EPOCH).total_seconds().to_numpy() / 86400.0 / DAYS_PER_YEAR


def from_decimal_year(t: float) -> pd.Timestamp:
    """Inverse of :func:`decimal_year`, rounded to the nearest calendar day."""
    if not np.isfinite(t):
        raise InputError(f"decimal year {t!r} is not finite")
    return (_EPOCH + pd.Timedelta(days=float(t - 2000.0) * DAYS_PER_YEAR)).round("D")


# --------------------------------------------------------------------------- data window
@dataclass(frozen=True)
class Window:
    """A fitting window: dates, prices and decimal-year times."""
    dates: pd.DatetimeIndex
    price: np.ndarray
    t: np.ndarray

    @property
    def n(self) -> int:
        return int(self.price.size)

    @property
    def t1(self) -> float:
        return float(self.t[0])

    @property
    def t2(self) -> float:
        return float(self.t[-1])

    @property
    def span(self) -> float:
        return self.t2 - self.t1


def prepare_window(series: pd.Series, start=None, end=None, min_obs: int = 20) -> Window:
    """Check and cut ``series`` to ``[start, end]`` (inclusive dates).

    Raises
    ------
    InputError
        Not a Series with a DatetimeIndex, start not before end, the window outside the
        data.
    DataError
        A price in the window is NaN, infinite or not positive (names the date), or the
        dates are not increasing.
    FitError
        Fewer than ``min_obs`` observations in the window.
    """
    if not isinstance(series, pd.Series) or not isinstance(series.index, pd.DatetimeIndex):
        raise InputError("prices must be a pandas Series with a DatetimeIndex")
    if series.size == 0:
        raise DataError("the price series is empty")
    if not series.index.is_monotonic_increasing or series.index.has_duplicates:
        raise DataError("the price series' dates must be increasing and unique")
    first, last = series.index[0], series.index[-1]
    s = pd.Timestamp(start) if start is not None else first
    e = pd.Timestamp(end) if end is not None else last
    if not s < e:
        raise InputError(f"start {s.date()} must be before end {e.date()}")
    if e < first or s > last:
        raise InputError(f"window {s.date()}..{e.date()} is outside the data ({first.date()}..{last.date()})")
    if s < first - pd.Timedelta(days=7):
        raise InputError(f"start {s.date()} is before the first date of the data ({first.date()})")
    if e > last + pd.Timedelta(days=7):
        raise InputError(f"end {e.date()} is after the last date of the data ({last.date()})")
    w = series.loc[s:e]
    vals = pd.to_numeric(w, errors="coerce").to_numpy(dtype=float)
    bad = np.flatnonzero(~(np.isfinite(vals) & (vals > 0)))
    if bad.size:
        i = int(bad[0])
        raise DataError(f"price on {w.index[i].date()} (row {i + 1} of the window) is {float(vals[i])}:"
                        " prices must be positive and finite")
    if vals.size < min_obs:
        raise FitError(f"window {s.date()}..{e.date()} has {vals.size} observations; at least {min_obs} are needed")
    return Window(pd.DatetimeIndex(w.index), vals, decimal_year(w.index))


# --------------------------------------------------------------------------- lppls options
@dataclass(frozen=True)
class LpplsBounds:
    """The search box of the ``lppls`` method.

    ``tc`` lies in ``(t2, t2 + tc_frac_max (t2 - t1)]``; the open lower end is
    implemented as ``t2 + tc_gap_days``.
    """
    m: Tuple[float, float] = (0.1, 0.9)
    omega: Tuple[float, float] = (6.0, 13.0)
    tc_frac_max: float = 0.2
    tc_gap_days: float = 1.0

    def check(self) -> None:
        for name in ("m", "omega"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise InputError(f"bounds for {name} must be finite with lower < upper, got {(lo, hi)}")
        if self.m[0] <= 0:
            raise InputError(f"the lower bound of m must be positive, got {self.m[0]}")
        if not self.tc_frac_max > 0:
            raise InputError(f"tc_frac_max must be positive, got {self.tc_frac_max}")
        if not self.tc_gap_days > 0:
            raise InputError(f"tc_gap_days must be positive, got {self.tc_gap_days}")

    def box(self, win_span_years: float) -> Tuple[np.ndarray, np.ndarray]:
        """Bounds on the scaled variables (s_c = (tc - t2)/span, m, omega)."""
        lo_s = self.tc_gap_days / DAYS_PER_YEAR / win_span_years
        hi_s = self.tc_frac_max
        if not lo_s < hi_s:
            raise FitError(f"the tc box is empty: t2 + {self.tc_gap_days} days is beyond t2 + "
                           f"{self.tc_frac_max} x window span")
        return (np.array([lo_s, self.m[0], self.omega[0]]), np.array([hi_s, self.m[1], self.omega[1]]))


@dataclass(frozen=True)
class Filters:
    """The literature's qualification filters for an LPPLS fit (all configurable).

    A fit qualifies when ``m`` and ``omega`` lie in their ranges, tc lies within
    ``tc_frac`` window spans after t2, the number of oscillations
    ``O = omega / (2 pi) ln((tc - t1)/(tc - t2))`` is at least ``oscillations_min``, the
    damping ``D = m |B| / (omega |C|)`` (``|C| = hypot(C1, C2)``) is at least
    ``damping_min``, and the relative error (RMSE of the log-price residuals, i.e.
    the typical relative price error) is at most ``rel_error_max``. The defaults
    follow Filimonov & Sornette (2013) and Sornette et al. (2015).
    """
    m: Tuple[float, float] = (0.01, 0.99)
    omega: Tuple[float, float] = (2.0, 15.0)
    tc_frac: Tuple[float, float] = (0.0, 0.2)
    oscillations_min: float = 2.5
    damping_min: float = 0.5
    rel_error_max: float = 0.05

    def evaluate(self, tc, m, omega, B, C1, C2, rmse, t1, t2) -> Dict[str, float]:
        """The filter quantities and each condition's verdict."""
        span = t2 - t1
        C = math.hypot(C1, C2)
        osc = omega / (2 * math.pi) * math.log((tc - t1) / (tc - t2)) if tc > t2 else float("nan")
        damp = m * abs(B) / (omega * C) if C > 0 and omega > 0 else float("inf")
        out = {
            "oscillations": osc, "damping": damp, "rel_error": rmse,
            "ok_m": self.m[0] <= m <= self.m[1],
            "ok_omega": self.omega[0] <= omega <= self.omega[1],
            "ok_tc": t2 + self.tc_frac[0] * span <= tc <= t2 + self.tc_frac[1] * span + 1e-12,
            "ok_oscillations": bool(osc >= self.oscillations_min),
            "ok_damping": bool(damp >= self.damping_min),
            "ok_rel_error": bool(rmse <= self.rel_error_max),
        }
        out["qualified"] = all(v for k, v in out.items() if k.startswith("ok_"))
        return out


@dataclass(frozen=True)
class LpplsOptions:
    """Options of the ``lppls`` fit.

    Parameters
    ----------
    bounds : LpplsBounds
        The search box.
    starts : str
        ``"grid"`` (cell midpoints of a ``grid`` = (n_tc, n_m, n_omega) lattice of the
        box) or ``"sobol"`` (the first ``n_sobol`` points of an unscrambled Sobol
        sequence; deterministic).
    polish : int or None
        How many of the best-ranked starts (ranked by their cost, evaluated with the
        same CasADi graph) IPOPT refines; ``None`` refines every start.
    tol : float
        IPOPT tolerance.
    mu_init : float
        IPOPT's initial barrier parameter. The default (IPOPT's, 0.1) lets a start
        travel far: on the S&P 500 1985-1987 window every one of 60 grid starts reaches
        the optimum. The indicator uses 1e-4, which keeps each polish in the basin of its
        screened start: fewer iterations and, on the 920-window grid, a lower total SSE.
    min_obs : int
        Smallest window accepted.
    filters : Filters
        Qualification filters.
    """
    bounds: LpplsBounds = field(default_factory=LpplsBounds)
    starts: str = "grid"
    grid: Tuple[int, int, int] = (4, 3, 5)
    n_sobol: int = 64
    polish: Optional[int] = 3
    tol: float = 1e-7
    max_iter: int = 200
    mu_init: float = 0.1
    min_obs: int = 20
    filters: Filters = field(default_factory=Filters)

    def check(self) -> None:
        self.bounds.check()
        if self.starts not in ("grid", "sobol"):
            raise InputError(f"starts must be 'grid' or 'sobol', got {self.starts!r}")
        if any(int(k) < 1 for k in self.grid) or len(self.grid) != 3:
            raise InputError(f"grid must be three positive integers, got {self.grid}")
        if int(self.n_sobol) < 1:
            raise InputError(f"n_sobol must be positive, got {self.n_sobol}")
        if self.polish is not None and int(self.polish) < 1:
            raise InputError(f"polish must be positive or None, got {self.polish}")
        if not self.mu_init > 0:
            raise InputError(f"mu_init must be positive, got {self.mu_init}")
        if int(self.min_obs) < 8:
            raise InputError(f"min_obs must be at least 8 (7 parameters), got {self.min_obs}")

    def unit_starts(self) -> np.ndarray:
        """Starts in the unit cube, shape (k, 3), in a fixed order."""
        if self.starts == "grid":
            axes = [(np.arange(k) + 0.5) / k for k in self.grid]
            g = np.meshgrid(*axes, indexing="ij")
            return np.column_stack([a.ravel() for a in g])
        return _sobol_unit(int(self.n_sobol))


@lru_cache(maxsize=None)
def _sobol_unit(n: int) -> np.ndarray:
    from scipy.stats import qmc

    m = int(math.ceil(math.log2(n + 1)))
    pts = qmc.Sobol(d=3, scramble=False).random_base2(m)[1:n + 1]  # skip the corner point 0
    return np.clip(pts, 1e-3, 1 - 1e-3)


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

@lru_cache(maxsize=None)
def _over_times(name: str, n: int) -> ca.Function:
    """A model Function of :mod:`models.lppl` mapped over ``n`` times (built once per n)."""
    return getattr(model, name)().map(n)


def _fit_summary(fit) -> Dict[str, object]:
    """The keys both methods report (the CLI's ``--json`` core)."""
    return {
        "method": fit.method, "tc": fit.tc, "tc_date": str(fit.tc_date.date()),
        "m": fit.m, "omega": fit.omega, "A": fit.A, "B": fit.B, "C1": fit.C1, "C2": fit.C2,
        "sse": fit.sse, "rmse": fit.rmse, "n_obs": fit.n_obs,
        "active_bounds": list(fit.active_bounds), "qualified": bool(fit.qualified),
        "seconds": fit.seconds,
    }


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


def _active(x, lb, ub, names, rtol=1e-6) -> Tuple[str, ...]:
    out = []
    for xi, lo, hi, nm in zip(x, lb, ub, names):
        scale = max(abs(hi - lo), 1e-12)
        if abs(xi - lo) <= rtol * scale + 1e-10:
            out.append(f"{nm}_min")
        elif abs(xi - hi) <= rtol * scale + 1e-10:
            out.append(f"{nm}_max")
    return tuple(out)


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
    flt = opts.filters.evaluate(tc, x[1], x[2], B, C1, C2, rmse, win.t1, win.t2)
    fbest = np.nanmin(pol[:, 7]) if pol.size else sse
    n_at_best = int(np.sum(np.abs(pol[:, 7] - fbest) <= 1e-6 * max(fbest, 1e-12))) if pol.size else 0
    return LpplsFit(
        method="lppls", start=win.dates[0], end=win.dates[-1], tc=float(tc), m=float(x[1]),
        omega=float(x[2]), A=A, B=B, C1=C1, C2=C2, sse=sse, rmse=rmse, n_obs=win.n,
        t1=win.t1, t2=win.t2, active_bounds=_active(x, prob.lb, prob.ub, ("tc", "m", "omega")),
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


# --------------------------------------------------------------------------- thesis method
@dataclass(frozen=True)
class ThesisOptions:
    """Options of the source's three-step method.

    Bounds: z and m in [0.1, 0.9] (the usual LPPL range; the source's STI fit sits on
    0.9 and 0.1, which suggests the same box, while its DJIA fit has z, m < 0), tc and
    tc' in ``(t2, t2 + tc_frac_max (t2 - t1)]``, omega in ``omega``, phi in
    [-2 pi, 2 pi]. The FFT rule is that of :func:`fft_omega` with ``fft_fs`` and
    ``fft_band``. Step 3 runs ``n_random`` starts with C and phi drawn from
    ``numpy.random.default_rng(seed)``; the best is kept.
    """
    z: Tuple[float, float] = (0.1, 0.9)
    m: Tuple[float, float] = (0.1, 0.9)
    omega: Tuple[float, float] = (1.0, 20.0)
    tc_frac_max: float = 1.0
    tc_gap_days: float = 1.0
    fft_fs: Optional[float] = 1000.0
    fft_band: float = 0.25
    n_random: int = 10
    seed: int = 0
    tol: float = 1e-10
    min_obs: int = 20

    def check(self) -> None:
        for name in ("z", "m", "omega"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise InputError(f"bounds for {name} must be finite with lower < upper, got {(lo, hi)}")
        if not self.tc_frac_max > 0 or not self.tc_gap_days > 0:
            raise InputError("tc_frac_max and tc_gap_days must be positive")
        if self.fft_fs is not None and not self.fft_fs > 0:
            raise InputError(f"fft_fs must be positive or None, got {self.fft_fs}")
        if not 0 < self.fft_band <= 0.5:
            raise InputError(f"fft_band must be in (0, 0.5], got {self.fft_band}")
        if int(self.n_random) < 1:
            raise InputError(f"n_random must be positive, got {self.n_random}")
        if int(self.seed) < 0:
            raise InputError(f"seed must be non-negative, got {self.seed}")


@dataclass(frozen=True)
class FftPeak:
    """The FFT step: amplitude spectrum of the residual and the chosen peak."""
    freq: np.ndarray
    amplitude: np.ndarray
    f_hat: float
    omega_hat: float
    nfft: int
    fs: float
    unit: str


def fft_omega(residual: np.ndarray, dt_years: float, fs: Optional[float] = 1000.0, band: float = 0.25) -> FftPeak:
    """omega-hat from the FFT of a residual (step 2 of the source's method).

    The rule: the residual (mean removed) is zero-padded to ``nfft``, the next power of
    two at or above its length, and its single-sided amplitude spectrum
    ``2 |FFT| / n`` is taken at ``f_k = k fs / nfft``, k = 0..nfft/2. The DC bin is
    skipped, and so is the high-frequency part: only bins with ``f <= band * fs``
    (a quarter of the sampling rate by default, i.e. half the band up to Nyquist) are
    searched, which drops the peak of day-to-day noise the source ignores. The
    low-frequency peak is the largest amplitude there; ``omega_hat = 2 pi f_hat``.

    ``fs`` is the sampling rate given to the FFT. The source's spectra (titled "Single-
    Sided Amplitude Spectrum of y(t)", axes in "Hz" up to ~400) follow the MATLAB
    example with ``Fs = 1000``: with n = 696 S&P closes, nfft = 1024 and the peak at
    bin 2 that gives f = 1.953 and omega = 12.27, the source's f-hat = 1.95,
    omega-hat = 12.246. That is our default; ``fs=None`` uses the physical rate,
    samples per year (``1 / dt_years``), so that f is in cycles per year.
    """
    r = np.asarray(residual, float)
    n = r.size
    if n < 8:
        raise FitError(f"the FFT step needs at least 8 residuals, got {n}")
    nfft = 1 << int(math.ceil(math.log2(n)))
    rate = float(fs) if fs is not None else 1.0 / dt_years
    Y = np.fft.rfft(r - r.mean(), nfft)
    amp = 2.0 * np.abs(Y) / n
    freq = np.arange(amp.size) * rate / nfft
    kmax = max(1, int(math.floor(band * nfft)))
    kmax = min(kmax, amp.size - 1)
    k = 1 + int(np.argmax(amp[1:kmax + 1]))
    f_hat = float(freq[k])
    return FftPeak(freq=freq, amplitude=amp, f_hat=f_hat, omega_hat=2 * math.pi * f_hat, nfft=nfft, fs=rate,
                   unit="Hz, source convention" if fs is not None else "cycles per year")


@lru_cache(maxsize=None)
def _power_solver(n: int) -> ca.Function:
    F = model.power_law_sse(n)
    x = ca.SX.sym("x", 4)  # A, B (price / scale), s_c, z
    p = ca.SX.sym("p", 3 * n)
    f = F(x[0], x[1], x[2], x[3], p[:n], p[n:2 * n], p[2 * n:])
    opts = dict(_IPOPT)
    opts.update({"ipopt.tol": 1e-10, "ipopt.max_iter": 500})
    return ca.nlpsol(f"power_law_nlp_{n}", "ipopt", {"x": x, "p": p, "f": f}, opts)


@lru_cache(maxsize=None)
def _osc_solver(n: int) -> ca.Function:
    F = model.oscillation_sse(n)
    x = ca.SX.sym("x", 5)  # C (scaled), s_c', m, omega, phi
    p = ca.SX.sym("p", 3 * n)
    f = F(x[0], x[1], x[2], x[3], x[4], p[:n], p[n:2 * n], p[2 * n:])
    opts = dict(_IPOPT)
    opts.update({"ipopt.tol": 1e-10, "ipopt.max_iter": 500})
    return ca.nlpsol(f"oscillation_nlp_{n}", "ipopt", {"x": x, "p": p, "f": f}, opts)


@dataclass(frozen=True)
class ThesisFit:
    """Result of the source's three-step method (prices; times in decimal years).

    Power law (5.2): ``A, B, tc_power, z``; FFT: ``f_hat, omega_fft``; oscillation
    (5.3): ``C, tc, m, omega, phi`` where ``tc`` is the forecast tc'. ``C1 = C cos phi``
    and ``C2 = -C sin phi`` restate the oscillation in the lppls form. ``sse`` and
    ``rmse`` are of the combined fit p1 + p2 against prices.
    """
    method: str
    start: pd.Timestamp
    end: pd.Timestamp
    A: float
    B: float
    tc_power: float
    z: float
    sse_power: float
    f_hat: float
    omega_fft: float
    C: float
    tc: float
    m: float
    omega: float
    phi: float
    sse_oscillation: float
    sse: float
    rmse: float
    n_obs: int
    active_bounds: Tuple[str, ...]
    qualified: bool
    filters: Dict[str, float]
    seconds: float
    dates: pd.DatetimeIndex = field(repr=False)
    price: np.ndarray = field(repr=False)
    spectrum: FftPeak = field(repr=False)

    @property
    def tc_date(self) -> pd.Timestamp:
        return from_decimal_year(self.tc)

    @property
    def tc_power_date(self) -> pd.Timestamp:
        return from_decimal_year(self.tc_power)

    @property
    def C1(self) -> float:
        return self.C * math.cos(self.phi)

    @property
    def C2(self) -> float:
        return -self.C * math.sin(self.phi)

    def power_law_fit(self) -> np.ndarray:
        t = decimal_year(self.dates)
        return np.array(_over_times("power_law", t.size)(t[None, :], self.A, self.B, self.tc_power,
                                                         self.z)).ravel()

    def oscillation_fit(self) -> np.ndarray:
        t = decimal_year(self.dates)
        return np.array(_over_times("oscillation", t.size)(t[None, :], self.C, self.tc, self.m,
                                                           self.omega, self.phi)).ravel()

    def summary(self) -> Dict[str, object]:
        return {
            **_fit_summary(self),
            "C": self.C, "phi": self.phi,
            "power_law": {"A": self.A, "B": self.B, "tc": self.tc_power,
                          "tc_date": str(self.tc_power_date.date()), "z": self.z, "sse": self.sse_power},
            "omega_fft": self.omega_fft,
        }

    def to_pandas(self) -> pd.Series:
        d = {k: v for k, v in self.summary().items() if k != "power_law"}
        d.update({"tc_power": self.tc_power, "tc_power_date": str(self.tc_power_date.date()), "z": self.z,
                  "sse_power": self.sse_power, "f_hat": self.f_hat, "sse_oscillation": self.sse_oscillation,
                  "start": str(self.start.date()), "end": str(self.end.date())})
        d["active_bounds"] = ",".join(self.active_bounds)
        return pd.Series(d, name="thesis")

    def plot(self, axes=None):
        """Four panels: price with the fits, power-law residual, its spectrum, the
        oscillation fit to the residual."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if axes is None:
            _, axes = plt.subplots(2, 2, figsize=(11, 7))
        a = np.asarray(axes).ravel()
        t = decimal_year(self.dates)
        p1 = self.power_law_fit()
        p2 = self.oscillation_fit()
        a[0].plot(t, self.price, lw=0.8, label="close")
        a[0].plot(t, p1, label="power law (5.2)")
        a[0].plot(t, p1 + p2, label="power law + oscillation")
        a[0].set_xlabel("time (decimal year)")
        a[0].set_ylabel("index level (points)")
        a[0].legend(fontsize=8)
        a[1].plot(t, self.price - p1, lw=0.8)
        a[1].set_xlabel("time (decimal year)")
        a[1].set_ylabel("residual (points)")
        a[1].set_title("power-law residual (5.4)")
        sp = self.spectrum
        kmax = min(sp.freq.size, 64)
        a[2].plot(sp.freq[:kmax], sp.amplitude[:kmax], ".-")
        a[2].axvline(self.f_hat, color="r", ls="--", lw=1, label=f"f-hat = {self.f_hat:.3g}")
        a[2].set_xlabel(f"frequency ({sp.unit})")
        a[2].set_ylabel("amplitude (points)")
        a[2].set_title("residual spectrum (low-frequency end)")
        a[2].legend(fontsize=8)
        a[3].plot(t, self.price - p1, lw=0.6, label="residual")
        a[3].plot(t, p2, label="oscillation (5.3)")
        a[3].axvline(self.tc, color="r", ls="--", lw=1, label=f"tc' = {self.tc_date.date()}")
        a[3].set_xlabel("time (decimal year)")
        a[3].set_ylabel("points")
        a[3].legend(fontsize=8)
        return axes


def fit_thesis(series: pd.Series, start=None, end=None, options: Optional[ThesisOptions] = None) -> ThesisFit:
    """The source's three-step LPPL fit (power law, FFT, oscillation) on prices.

    Raises
    ------
    InputError, DataError, FitError
        See :func:`prepare_window`.
    """
    opts = options or ThesisOptions()
    opts.check()
    win = prepare_window(series, start, end, opts.min_obs)
    n = win.n
    S1, S3 = _power_solver(n), _osc_solver(n)
    t0 = time.perf_counter()
    scale = float(np.mean(win.price))
    P = win.price / scale
    s = (win.t - win.t2) / win.span
    w = np.ones(n)
    sc_lo = opts.tc_gap_days / DAYS_PER_YEAR / win.span
    sc_hi = opts.tc_frac_max
    if not sc_lo < sc_hi:
        raise FitError("the tc box is empty")
    big = 1e4
    # step 1: power law, starts on a (tc, z) grid with A, B from linear least squares
    lb1 = np.array([-big, -big, sc_lo, opts.z[0]])
    ub1 = np.array([big, big, sc_hi, opts.z[1]])
    p1 = ca.DM(np.concatenate([s, P, w]))
    cands = []
    for sc in sc_lo + (np.arange(4) + 0.5) / 4 * (sc_hi - sc_lo):
        for z in opts.z[0] + (np.arange(4) + 0.5) / 4 * (opts.z[1] - opts.z[0]):
            f = (sc - s) ** z
            X = np.column_stack([np.ones(n), f])
            beta, *_ = np.linalg.lstsq(X, P, rcond=None)
            cands.append((float(np.sum((P - X @ beta) ** 2)), [beta[0], beta[1], sc, z]))
    cands.sort(key=lambda c: c[0])
    best1 = None
    for _, x0 in cands[:4]:
        r = S1(x0=np.clip(x0, lb1, ub1), lbx=lb1, ubx=ub1, p=p1)
        f = float(r["f"])
        if best1 is None or f < best1[1]:
            best1 = (np.clip(np.array(r["x"]).ravel(), lb1, ub1), f)
    x1, f1 = best1
    A, B, sc, z = x1[0] * scale, x1[1] * scale, x1[2], x1[3]
    tc_power = win.t2 + sc * win.span
    resid = win.price - (A + B * (sc - s) ** z)
    # step 2: FFT
    peak = fft_omega(resid, win.span / max(n - 1, 1), opts.fft_fs, opts.fft_band)
    # step 3: oscillation on the residual
    rs = resid / scale
    p3 = ca.DM(np.concatenate([s, rs, w]))
    lb3 = np.array([-big, sc_lo, opts.m[0], opts.omega[0], -2 * math.pi])
    ub3 = np.array([big, sc_hi, opts.m[1], opts.omega[1], 2 * math.pi])
    rng = np.random.default_rng(int(opts.seed))
    amp = float(np.std(rs)) * 2
    best3 = None
    for _ in range(int(opts.n_random)):
        C0 = rng.uniform(-amp, amp)
        phi0 = rng.uniform(0, 2 * math.pi)
        x0 = np.clip([C0, sc, z, peak.omega_hat, phi0], lb3, ub3)
        r = S3(x0=x0, lbx=lb3, ubx=ub3, p=p3)
        f = float(r["f"])
        if best3 is None or f < best3[1]:
            best3 = (np.clip(np.array(r["x"]).ravel(), lb3, ub3), f)
    x3, f3 = best3
    seconds = time.perf_counter() - t0
    C = x3[0] * scale
    tc_osc = win.t2 + x3[1] * win.span
    # C (tc' - t)^m in years: scaled time s_c' - s = (tc' - t)/span -> C_years = C_s / span^m
    C_years = C * win.span ** (-x3[2])
    phi = x3[4] - x3[3] * math.log(win.span)  # ln(dt_s) = ln(dt_years) - ln(span)
    phi = (phi + math.pi) % (2 * math.pi) - math.pi
    B_years = B * win.span ** (-z)
    osc = C_years * (tc_osc - win.t) ** x3[2] * np.cos(x3[3] * np.log(tc_osc - win.t) + phi)
    sse = float(np.sum((resid - osc) ** 2))
    rmse = math.sqrt(sse / n)
    active = tuple("power_" + a for a in _active(x1[2:], lb1[2:], ub1[2:], ("tc", "z"))) + \
        _active(x3[1:4], lb3[1:4], ub3[1:4], ("tc", "m", "omega"))
    fitted = win.price - resid + osc
    rel = float(np.sqrt(np.mean((np.log(win.price) - np.log(np.maximum(fitted, 1e-300))) ** 2)))
    flt = Filters(m=opts.m, omega=opts.omega, tc_frac=(0.0, opts.tc_frac_max)).evaluate(
        tc_osc, x3[2], x3[3], B_years, C_years, 0.0, rel, win.t1, win.t2)
    return ThesisFit(
        method="thesis", start=win.dates[0], end=win.dates[-1], A=A, B=B_years, tc_power=float(tc_power),
        z=float(z), sse_power=float(f1 * scale ** 2), f_hat=peak.f_hat, omega_fft=peak.omega_hat, C=float(C_years),
        tc=float(tc_osc), m=float(x3[2]), omega=float(x3[3]), phi=float(phi), sse_oscillation=float(f3 * scale ** 2),
        sse=sse, rmse=rmse, n_obs=n, active_bounds=active, qualified=bool(flt["qualified"]), filters=flt,
        seconds=float(seconds), dates=win.dates, price=win.price, spectrum=peak)


def fit(series: pd.Series, start=None, end=None, method: str = "lppls", options=None):
    """Dispatch to :func:`fit_lppls` (``method="lppls"``) or :func:`fit_thesis`."""
    if method == "lppls":
        return fit_lppls(series, start, end, options)
    if method == "thesis":
        return fit_thesis(series, start, end, options)
    raise InputError(f"unknown method {method!r}; choose 'lppls' or 'thesis'")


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
    multi-start is a 2 x 2 x 8 grid (omega, the most multimodal direction, finest)
    with the two best-ranked starts (on distinct omega levels) polished by IPOPT started
    with a small barrier parameter (``mu_init=1e-4``).
    """
    window: int = 250
    smallest: int = 50
    outer_step: int = 10
    inner_step: int = 10
    pad_bucket: int = 50
    warm_start: bool = True
    fit: LpplsOptions = field(default_factory=lambda: LpplsOptions(grid=(2, 2, 8), polish=2, mu_init=1e-4))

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
    res = parallel_map(_indicator_task, items, executor=executor, workers=workers, chunksize=1,
                       desc="LPPLS indicator", progress=progress)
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
