"""EWS stage 1: crash months from the monthly price (definitions, flags, episode
onsets, the crash-ahead label) and access to the monthly panel."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from toolbox.errors import DataError, InputError

if TYPE_CHECKING:  # annotations only (signals and evaluation import this module)
    from toolbox.markets.ews.evaluation import EWSOptions
    from toolbox.markets.ews.signals import Spec

DIRECTIONS = ("above", "below", "outside")
RULES = ("value", "klr")
WEIGHTINGS = ("source", "nsr", "optimised")
EVALUATIONS = ("in-sample", "walk-forward")
CRASH_KINDS = ("monthly_fall", "drawdown", "cmax")


# ============================================================================ crashes
@dataclass(frozen=True)
class CrashDefinition:
    """What counts as a crash month.

    Parameters
    ----------
    kind : {"monthly_fall", "drawdown", "cmax"}
        ``monthly_fall``: the index falls by more than ``fall`` on the previous month
        (the source, ``fall = 0.05``). ``drawdown``: the index is more than ``fall``
        below its running peak since the first price given. ``cmax`` (Patel & Sarkar
        1998): ``P_t / max(P_{t-w+1..t}) < cmax_level`` with ``w = cmax_window_months``.
        All three use only prices up to the month itself.
    fall : float
        Fraction (0.05 = 5 %).
    cmax_window_months, cmax_level : int, float
        CMAX window and level.
    episode_gap_months : int
        Crash months at most this many months apart form one episode (1 merges
        consecutive months); an episode's first month is its onset.
    """
    kind: str = "monthly_fall"
    fall: float = 0.05
    cmax_window_months: int = 24
    cmax_level: float = 0.8
    episode_gap_months: int = 1

    def __post_init__(self):
        if self.kind not in CRASH_KINDS:
            raise InputError(f"crash kind must be one of {', '.join(CRASH_KINDS)}, got {self.kind!r}")
        if not 0.0 < self.fall < 1.0:
            raise InputError(f"crash fall must be in (0, 1), got {self.fall}")
        if self.cmax_window_months < 2:
            raise InputError(f"cmax_window_months must be >= 2, got {self.cmax_window_months}")
        if not 0.0 < self.cmax_level < 1.0:
            raise InputError(f"cmax_level must be in (0, 1), got {self.cmax_level}")
        if self.episode_gap_months < 1:
            raise InputError(f"episode_gap_months must be >= 1, got {self.episode_gap_months}")

    def describe(self) -> str:
        if self.kind == "monthly_fall":
            return f"monthly fall of more than {100 * self.fall:g}%"
        if self.kind == "drawdown":
            return f"more than {100 * self.fall:g}% below the running peak"
        return f"CMAX({self.cmax_window_months} months) below {self.cmax_level:g}"


def crash_flags(price: np.ndarray, definition: CrashDefinition) -> np.ndarray:
    """Boolean crash flag per month from month-by-month prices (causal)."""
    p = np.asarray(price, dtype=float)
    out = np.zeros(len(p), dtype=bool)
    if definition.kind == "monthly_fall":
        r = np.full(len(p), np.nan)
        r[1:] = p[1:] / p[:-1] - 1.0
        with np.errstate(invalid="ignore"):
            out = r < -definition.fall
    elif definition.kind == "drawdown":
        peak = np.fmax.accumulate(np.where(np.isfinite(p), p, -np.inf))
        with np.errstate(invalid="ignore", divide="ignore"):
            out = p / peak - 1.0 < -definition.fall
    else:
        s = pd.Series(p)
        mx = s.rolling(definition.cmax_window_months, min_periods=1).max().to_numpy()
        with np.errstate(invalid="ignore", divide="ignore"):
            out = p / mx < definition.cmax_level
    return np.asarray(out & np.isfinite(p), dtype=bool)


def episode_onsets(flags: np.ndarray, gap_months: int = 1) -> Tuple[np.ndarray, List[Tuple[int, int]]]:
    """Onset flags and (first, last) positions of crash episodes (causal: an onset at ``t``
    depends only on flags up to ``t``)."""
    flags = np.asarray(flags, dtype=bool)
    onset = np.zeros(len(flags), dtype=bool)
    episodes: List[Tuple[int, int]] = []
    last = None
    for i in np.flatnonzero(flags):
        if last is None or i - last > gap_months:
            onset[i] = True
            episodes.append((int(i), int(i)))
        else:
            episodes[-1] = (episodes[-1][0], int(i))
        last = i
    return onset, episodes


@dataclass(frozen=True)
class Crashes:
    """Crash months and episodes over a period."""
    months: pd.PeriodIndex
    flags: pd.Series
    onsets: pd.PeriodIndex
    episodes: Tuple[Tuple[pd.Period, pd.Period], ...]
    definition: CrashDefinition
    monthly_return: pd.Series

    @property
    def n_episodes(self) -> int:
        return len(self.episodes)

    def to_pandas(self) -> pd.DataFrame:
        rows = []
        for a, b in self.episodes:
            r = self.monthly_return.loc[a:b]
            rows.append({"onset": str(a), "end": str(b), "months": int(self.flags.loc[a:b].sum()),
                         "worst_monthly_return_pct": 100.0 * float(r.min())})
        return pd.DataFrame(rows, columns=["onset", "end", "months", "worst_monthly_return_pct"])

    def plot(self, ax=None, price: Optional[pd.Series] = None):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        if ax is None:
            _, ax = plt.subplots(figsize=(9, 3))
        if price is not None:
            p = price.loc[self.flags.index[0]:self.flags.index[-1]]
            ax.plot(p.index.to_timestamp(), p.to_numpy(), lw=1, color="k")
            ax.set_ylabel("index level (points)")
        shade_months(ax, self.months)
        ax.set_xlabel("month")
        ax.set_title(f"crash months: {self.definition.describe()}")
        return ax


def find_crashes(price: pd.Series, definition: CrashDefinition = CrashDefinition(),
                 start=None, end=None) -> Crashes:
    """Crash months of ``price`` (monthly ``PeriodIndex``) within ``start..end``.

    Prices before ``start`` are used (the first month's fall needs the month before;
    drawdown and CMAX need the history); crash months are reported only inside the period.
    """
    price = _monthly(price, "price")
    p = price.to_numpy(dtype=float)
    flags = crash_flags(p, definition)
    ret = pd.Series(np.r_[np.nan, p[1:] / p[:-1] - 1.0], index=price.index)
    fl = pd.Series(flags, index=price.index)
    lo = pd.Period(start, "M") if start is not None else price.index[0]
    hi = pd.Period(end, "M") if end is not None else price.index[-1]
    fl = fl.loc[lo:hi]
    onset, eps = episode_onsets(fl.to_numpy(), definition.episode_gap_months)
    idx = fl.index
    return Crashes(months=idx[fl.to_numpy()], flags=fl, onsets=idx[onset],
                   episodes=tuple((idx[a], idx[b]) for a, b in eps), definition=definition,
                   monthly_return=ret.loc[lo:hi])


def crash_ahead(onset: np.ndarray, horizon: int, observed: Optional[int] = None) -> np.ndarray:
    """Label per month: 1 if a crash onset falls in the next ``horizon`` months, else 0;
    NaN where that horizon reaches past the last observed month (``observed`` positions,
    default all)."""
    onset = np.asarray(onset, dtype=bool)
    n = len(onset)
    observed = n if observed is None else observed
    c = np.r_[0, np.cumsum(onset)]
    y = np.full(n, np.nan)
    for t in range(n):
        if t + horizon < observed:
            y[t] = float(c[t + horizon + 1] - c[t + 1] > 0)
    return y


def shade_months(ax, months: Sequence[pd.Period], color: str = "tab:red", alpha: float = 0.25,
                 label: str = "crash month") -> None:
    """Shade each month of ``months`` on a time axis."""
    first = True
    for m in months:
        ax.axvspan(m.start_time, (m + 1).start_time, color=color, alpha=alpha, lw=0,
                   label=label if first else None)
        first = False



# ============================================================================ the panel
def _monthly(s: pd.Series, what: str) -> pd.Series:
    if not isinstance(s.index, pd.PeriodIndex) or s.index.freqstr != "M":
        raise DataError(f"{what}: needs a monthly PeriodIndex")
    if np.any(np.diff(s.index.asi8) != 1):
        raise DataError(f"{what}: months are not consecutive")
    return s


def _values(panel: pd.DataFrame, spec: Spec, months: pd.PeriodIndex) -> pd.DataFrame:
    for c in spec.columns:
        if c not in panel.columns:
            raise DataError(f"indicator {spec.name!r}: column {c!r} not in the panel "
                            f"(add it with toolbox.markets.macro.add_indicators)")
    return panel.reindex(months)[list(spec.columns)].astype(float)


def check_period(panel: pd.DataFrame, start, end, options: EWSOptions) -> Tuple[pd.Period, pd.Period]:
    try:
        p0, p1 = pd.Period(start, "M"), pd.Period(end, "M")
    except (ValueError, TypeError) as exc:
        raise InputError(f"start/end must be months YYYY-MM ({exc})") from None
    if p1 <= p0:
        raise InputError(f"end {p1} must be after start {p0}")
    if options.price_column not in panel.columns:
        raise DataError(f"panel has no price column {options.price_column!r}")
    price = panel[options.price_column].dropna()
    if len(price) == 0 or p0 < price.index[0] or p1 > price.index[-1]:
        lo = price.index[0] if len(price) else "?"
        hi = price.index[-1] if len(price) else "?"
        raise InputError(f"period {p0}..{p1} is outside the index data ({lo}..{hi})")
    if (p1 - p0).n + 1 <= options.horizon_months + 1:
        raise InputError(f"period {p0}..{p1} is too short for a {options.horizon_months}-month horizon")
    return p0, p1


def _check_specs(panel: pd.DataFrame, specs: Sequence[Spec], p0: pd.Period, p1: pd.Period) -> None:
    if not specs:
        raise InputError("no indicators given")
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise InputError(f"indicator names repeat: {names}")
    for s in specs:
        v = _values(panel, s, pd.period_range(p0, p1, freq="M"))
        if not v.notna().any().any():
            col = panel[list(s.columns)].dropna(how="all")
            if not len(col):
                where = "it has no data"
            elif col.index[0] > p1:
                where = f"it starts {col.index[0]}, after the period"
            else:
                where = f"it ends {col.index[-1]}, before the period"
            raise DataError(f"indicator {s.name!r} has no value in the period {p0}..{p1} ({where})")


def specs_with_data(panel: pd.DataFrame, specs: Sequence[Spec], start, end) -> Tuple[Tuple[Spec, ...], Tuple[str, ...]]:
    """Split ``specs`` into those with at least one value in ``start..end`` and the names of
    those without (for the shipped indicator set on periods outside some series' spans)."""
    months = pd.period_range(pd.Period(start, "M"), pd.Period(end, "M"), freq="M")
    keep, drop = [], []
    for s in specs:
        v = _values(panel, s, months)
        (keep if v.notna().any().any() else drop).append(s if v.notna().any().any() else s.name)
    return tuple(keep), tuple(drop)


