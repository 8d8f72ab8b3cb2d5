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


