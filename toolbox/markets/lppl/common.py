"""Shared pieces of the LPPL fits: time in decimal years, the data window, the
search box, the qualification filters and the options of the ``lppls`` fit."""
from __future__ import annotations

import contextlib
import signal

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Dict, Optional, Tuple

import casadi as ca
import numpy as np
import pandas as pd

from models import lppl as model
from toolbox.errors import DataError, FitError, InputError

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

    ``tc`` lies in ``[t2 + tc_frac_min (t2 - t1), t2 + tc_frac_max (t2 - t1)]`` (a tc
    before t2 uses ``|tc - t|``, as the literature); without ``tc_frac_min`` (the
    legacy box) in ``(t2, t2 + tc_frac_max (t2 - t1)]``, the open lower end implemented
    as ``t2 + tc_gap_days``. The defaults are the legacy box; :data:`WIDE_BOX` is the box
    the published filters are searched in.
    """
    m: Tuple[float, float] = (0.1, 0.9)
    omega: Tuple[float, float] = (6.0, 13.0)
    tc_frac_max: float = 0.2
    tc_gap_days: float = 1.0
    tc_frac_min: Optional[float] = None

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
        if self.tc_frac_min is not None and not -1 < self.tc_frac_min < self.tc_frac_max:
            raise InputError(f"tc_frac_min must lie in (-1, tc_frac_max), got {self.tc_frac_min}")

    def box(self, win_span_years: float) -> Tuple[np.ndarray, np.ndarray]:
        """Bounds on the scaled variables (s_c = (tc - t2)/span, m, omega)."""
        if self.tc_frac_min is not None:
            lo_s = float(self.tc_frac_min)
        else:
            lo_s = self.tc_gap_days / DAYS_PER_YEAR / win_span_years
        hi_s = self.tc_frac_max
        if not lo_s < hi_s:
            raise FitError(f"the tc box is empty: t2 + {self.tc_gap_days} days is beyond t2 + "
                           f"{self.tc_frac_max} x window span")
        return (np.array([lo_s, self.m[0], self.omega[0]]), np.array([hi_s, self.m[1], self.omega[1]]))

    def describe(self) -> str:
        lo = f"t2 {self.tc_frac_min:+g} dt" if self.tc_frac_min is not None else "t2 (open)"
        return (f"tc in [{lo}, t2 + {self.tc_frac_max:g} dt], m in [{self.m[0]:g}, {self.m[1]:g}], "
                f"omega in [{self.omega[0]:g}, {self.omega[1]:g}]")


#: the search box around the published filters: tc from t2 - 0.2 dt to t2 + 0.5 dt, m in
#: [0.01, 2], omega in [1, 50]. It contains each filter with a margin except at m = 0.01
#: (the filters' own lower end, or below it): under m ~ 0.01 the power law is numerically
#: a constant plus a logarithm and the normal equations lose digits (the slaved cost at
#: m = 0.001 is off by 3% in the uncentred CasADi graph, 1e-5 at m = 0.01); an optimum
#: there is on the box's edge and never qualifies
WIDE_BOX = LpplsBounds(m=(0.01, 2.0), omega=(1.0, 50.0), tc_frac_max=0.5, tc_frac_min=-0.2)


def on_search_edge(x, lb, ub, rtol: float = 1e-6) -> bool:
    """Whether a scaled optimum ``x`` (s_c, m, omega) lies on an edge of its box."""
    x, lb, ub = (np.asarray(v, float) for v in (x, lb, ub))
    tol = rtol * np.maximum(ub - lb, 1e-12) + 1e-10  # as the fits' active bounds
    return bool(np.any((x <= lb + tol) | (x >= ub - tol)))


@dataclass(frozen=True)
class Filters:
    """The qualification filters of an LPPLS fit, as a named preset (all configurable).

    A fit qualifies when ``m`` and ``omega`` lie in their ranges; tc lies in
    ``[t2 + tc_frac[0] dt, t2 + tc_frac[1] dt]`` (``dt = t2 - t1``; and, with
    ``tc_days``, within ``[t2 - tc_days[0], t2 + tc_days[1]]`` calendar days); the number
    of oscillations ``O = omega / (2 pi) ln|(tc - t1)/(tc - t2)|`` is at least
    ``oscillations_min`` (without ``oscillations_abs`` O is undefined, so failed, for
    ``t1 < tc < t2``); the damping ``D = m |B| / (omega |C|)`` (``|C| = hypot(C1, C2)``;
    infinite when C = 0) is at least ``damping_min``; the relative error (RMSE of the
    log-price residuals, the typical relative price error) is at most
    ``rel_error_max``; ``strict`` makes every inequality strict (the ``lppls`` package).

    Two conditions hold for every preset: the power law must carry a trend (the log
    price it moves over the window, ``|B| | |tc - t1|^m - |tc - t2|^m |``, at least
    ``trend_min``: a flat price has B ~ 0 and no bubble), and, with
    ``reject_search_edge``, the optimum must not lie on the edge of the search box
    (an optimum pinned to the box is not an optimum of the model).

    Presets (:func:`filter_preset`): ``sornette2015`` (the default), ``lppls`` and
    ``legacy``; :data:`FILTER_SOURCES` names each one's source.
    """
    name: str = "sornette2015"
    m: Tuple[float, float] = (0.01, 1.2)
    omega: Tuple[float, float] = (2.0, 25.0)
    tc_frac: Tuple[float, float] = (-0.05, 0.1)
    tc_days: Optional[Tuple[float, float]] = None
    oscillations_min: float = 2.5
    oscillations_abs: bool = True
    damping_min: float = 0.8
    rel_error_max: float = 0.05
    strict: bool = False
    trend_min: float = 0.01
    reject_search_edge: bool = True

    def evaluate(self, tc, m, omega, B, C1, C2, rmse, t1, t2, on_edge: bool = False) -> Dict[str, float]:
        """The filter quantities and each condition's verdict (``on_edge``: the optimum
        lies on the edge of the search box)."""
        span = t2 - t1
        C = math.hypot(C1, C2)
        ratio = (tc - t1) / (tc - t2) if tc != t2 else float("inf")
        if self.oscillations_abs:
            osc = omega / (2 * math.pi) * math.log(abs(ratio)) if ratio != 0 else float("nan")
        else:
            osc = omega / (2 * math.pi) * math.log(ratio) if ratio > 0 else float("nan")
        damp = m * abs(B) / (omega * C) if C > 0 and omega > 0 else float("inf")
        trend = abs(B) * abs(abs(tc - t1) ** m - abs(tc - t2) ** m)
        le = (lambda a, b: a < b) if self.strict else (lambda a, b: a <= b)
        tc_lo, tc_hi = t2 + self.tc_frac[0] * span, t2 + self.tc_frac[1] * span
        if self.tc_days is not None:
            tc_lo = max(tc_lo, t2 - self.tc_days[0] / DAYS_PER_YEAR)
            tc_hi = min(tc_hi, t2 + self.tc_days[1] / DAYS_PER_YEAR)
        out = {
            "oscillations": osc, "damping": damp, "rel_error": rmse, "trend": trend,
            "ok_m": le(self.m[0], m) and le(m, self.m[1]),
            "ok_omega": le(self.omega[0], omega) and le(omega, self.omega[1]),
            "ok_tc": le(tc_lo - 1e-12, tc) and le(tc, tc_hi + 1e-12),
            "ok_oscillations": bool(le(self.oscillations_min, osc)),
            "ok_damping": bool(le(self.damping_min, damp)),
            "ok_rel_error": bool(le(rmse, self.rel_error_max)),
            "ok_trend": bool(trend >= self.trend_min),
            "ok_search_edge": not (self.reject_search_edge and bool(on_edge)),
        }
        out["qualified"] = all(v for k, v in out.items() if k.startswith("ok_"))
        return out

    def qualify(self, fits) -> np.ndarray:
        """:meth:`evaluate` on every row of a fit table (:data:`engine.FIT_COLUMNS`:
        start and end dates, tc, m, omega, B, C1, C2, rmse, on_edge): the verdicts."""
        t1 = decimal_year(fits["start"])
        t2 = decimal_year(fits["end"])
        edge = fits["on_edge"].to_numpy(bool) if "on_edge" in fits else np.zeros(len(fits), bool)
        tc, m, om, B, C1, C2, rmse = (fits[c].to_numpy(float) for c in ("tc", "m", "omega", "B", "C1", "C2", "rmse"))
        span = t2 - t1
        C = np.hypot(C1, C2)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = (tc - t1) / (tc - t2)
            lr = np.log(np.abs(ratio)) if self.oscillations_abs else np.where(ratio > 0, np.log(ratio), np.nan)
            osc = om / (2 * np.pi) * lr
            damp = np.where((C > 0) & (om > 0), m * np.abs(B) / (om * C), np.inf)
        trend = np.abs(B) * np.abs(np.abs(tc - t1) ** m - np.abs(tc - t2) ** m)
        le = np.less if self.strict else np.less_equal
        tc_lo, tc_hi = t2 + self.tc_frac[0] * span, t2 + self.tc_frac[1] * span
        if self.tc_days is not None:
            tc_lo = np.maximum(tc_lo, t2 - self.tc_days[0] / DAYS_PER_YEAR)
            tc_hi = np.minimum(tc_hi, t2 + self.tc_days[1] / DAYS_PER_YEAR)
        ok = (le(self.m[0], m) & le(m, self.m[1]) & le(self.omega[0], om) & le(om, self.omega[1])
              & le(tc_lo - 1e-12, tc) & le(tc, tc_hi + 1e-12) & le(self.oscillations_min, osc)
              & le(self.damping_min, damp) & le(rmse, self.rel_error_max) & (trend >= self.trend_min))
        if self.reject_search_edge:
            ok &= ~edge
        return ok


#: the presets' sources
FILTER_SOURCES = {
    "sornette2015": "condition 1 of Sornette, Demos, Zhang, Cauwels, Filimonov & Zhang (2015), 'Real-time "
                    "prediction and post-mortem analysis of the Shanghai 2015 stock market bubble and crash', "
                    "J. Investment Strategies 4(4): tc in [t2 - 0.05 dt, t2 + 0.1 dt], m in [0.01, 1.2], "
                    "omega in [2, 25], oscillations >= 2.5, damping >= 0.8, relative error <= 0.05",
    "lppls": "the indicator filter of the lppls Python package (0.6.x, compute_indicators defaults): "
             "max(t2 - 60 days, t2 - 0.5 dt) < tc < min(t2 + 252 days, t2 + 0.5 dt) (days of its ordinal "
             "time axis, i.e. calendar days), 0 < m < 1, 2 < omega < 15, O > 2.5 (undefined, so failed, "
             "for tc inside the window), D > 0.5, no relative-error bound",
    "legacy": "the filter faultcast used before the presets (m in [0.01, 0.99], omega in [2, 15], tc in "
              "(t2, t2 + 0.2 dt], O >= 2.5, D >= 0.5, relative error <= 0.05) on its old search box "
              "(tc in (t2, t2 + 0.2 dt], m in [0.1, 0.9], omega in [6, 13]), which lies inside the filter: "
              "kept for comparison; an optimum on that box's edge is not rejected",
}

_PRESETS = {
    "sornette2015": Filters(),
    "lppls": Filters(name="lppls", m=(0.0, 1.0), omega=(2.0, 15.0), tc_frac=(-0.5, 0.5), tc_days=(60.0, 252.0),
                     oscillations_min=2.5, oscillations_abs=False, damping_min=0.5, rel_error_max=float("inf"),
                     strict=True),
    "legacy": Filters(name="legacy", m=(0.01, 0.99), omega=(2.0, 15.0), tc_frac=(0.0, 0.2), oscillations_min=2.5,
                      oscillations_abs=False, damping_min=0.5, rel_error_max=0.05, reject_search_edge=False),
}

#: the search box of each preset
SEARCH_BOXES = {"sornette2015": WIDE_BOX, "lppls": WIDE_BOX, "legacy": LpplsBounds()}

#: the preset names, the default first
FILTER_PRESETS = tuple(_PRESETS)
DEFAULT_FILTER = "sornette2015"


def filter_preset(name: str) -> Filters:
    """The filters of a named preset (:data:`FILTER_PRESETS`).

    Raises
    ------
    InputError
        An unknown name.
    """
    if name not in _PRESETS:
        raise InputError(f"unknown filter preset {name!r} (choose {', '.join(FILTER_PRESETS)})")
    return _PRESETS[name]


def search_box(name: str) -> LpplsBounds:
    """The search box the preset ``name`` is searched in."""
    filter_preset(name)
    return SEARCH_BOXES[name]


@dataclass(frozen=True)
class LpplsOptions:
    """Options of the ``lppls`` fit.

    Parameters
    ----------
    bounds : LpplsBounds
        The search box (default :data:`WIDE_BOX`, around the default filters).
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
        Qualification filters (default the ``sornette2015`` preset).
    """
    bounds: LpplsBounds = WIDE_BOX
    starts: str = "grid"
    grid: Tuple[int, int, int] = (5, 4, 16)
    n_sobol: int = 64
    polish: Optional[int] = 4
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


def _active(x, lb, ub, names, rtol=1e-6) -> Tuple[str, ...]:
    out = []
    for xi, lo, hi, nm in zip(x, lb, ub, names):
        scale = max(abs(hi - lo), 1e-12)
        if abs(xi - lo) <= rtol * scale + 1e-10:
            out.append(f"{nm}_min")
        elif abs(xi - hi) <= rtol * scale + 1e-10:
            out.append(f"{nm}_max")
    return tuple(out)



# --------------------------------------------------------------------------- interrupts
_STOP = {"flag": False}


def stop_requested() -> bool:
    """True once SIGINT or SIGTERM arrived inside :func:`_interrupts` (checked between
    IPOPT solves: CasADi swallows a KeyboardInterrupt raised during a solve)."""
    from toolbox import interrupt

    return _STOP["flag"] or interrupt.requested() is not None


@contextlib.contextmanager
def _interrupts():
    """SIGINT/SIGTERM set the stop flag (CasADi swallows KeyboardInterrupt inside solves)."""
    _STOP["flag"] = False
    got = {}

    def handler(signum, frame):
        _STOP["flag"] = True
        got["sig"] = signum

    old = {}
    if hasattr(signal, "SIGTERM"):
        sigs = (signal.SIGINT, signal.SIGTERM)
    else:  # pragma: no cover
        sigs = (signal.SIGINT,)
    try:
        for s in sigs:
            old[s] = signal.signal(s, handler)
    except ValueError:  # not the main thread: no handlers, the run cannot be interrupted by signal
        old = {}
    try:
        yield got
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _STOP["flag"] = False


def _stop(got):
    """End the run as interrupted (exit 130 for SIGINT, 143 for SIGTERM on the CLI)."""
    from toolbox import interrupt
    from toolbox.errors import Interrupted

    raise Interrupted(got.get("sig") or interrupt.requested() or signal.SIGINT)


