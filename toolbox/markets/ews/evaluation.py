"""Early warning system for stock-market crashes: the signals approach (source ch. 6).

Kaminsky, Lizondo & Reinhart (1998, "KLR") style: an indicator *signals* in a month when
it crosses its threshold; a signal is *good* when a crash follows within the horizon
(12 months in the source, 24 in KLR). Per indicator the months fall into the grid

============  =========================  ============================
..            crash within the horizon   no crash within the horizon
============  =========================  ============================
signal        A                          B
no signal     C                          D
============  =========================  ============================

counted over the months whose horizon is fully observed (the last ``horizon`` months of
the period are not scored). The source's Table 7 metrics follow: crashes detected (at
least one signal in the ``horizon`` months before a crash's onset), A/(A+C), B/(B+D),
the noise-to-signal ratio [B/(B+D)]/[A/(A+C)] and A/(A+B); we add the area under the ROC
curve of the indicator's (oriented) value and the usefulness of Alessi & Detken (2011)
with Sarlin's (2013) relative version.

Indicators with noise-to-signal below one become components of the composite
``I = sum_i w_i c_i`` (6.1) with ``c_i`` their 0/1 signals, a crash warning when
``I > 0.3``. Weights: the source's (share of crashes detected), KLR's (1/NSR), or
optimised: a small linear programme over non-negative weights summing to one that
minimises a hinge surrogate of the Alessi-Detken loss at the fixed threshold, fitted
on training data only. When a component is missing in a month the weights of those
present are rescaled to sum to one (the source: "for the period when all data is
available, the weightings are ...").

Evaluation is either *in-sample* (the source's: thresholds and weights chosen on the
months they are scored on) or *walk-forward* (expanding window: at month ``t`` the
thresholds, the components and the weights are chosen from the months ``s <= t - h``,
whose outcome is known by ``t``, and only then is month ``t`` signalled). Walk-forward
thresholds are always the KLR percentile ones: the source's values were picked with
hindsight of the whole period (``EWSOptions(walk_forward_thresholds="spec")`` keeps them
fixed, to separate the effect of the thresholds from that of the weights).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import pandas as pd

from toolbox.errors import DataError, FitError, InputError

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


# ============================================================================ thresholds
@dataclass(frozen=True)
class Threshold:
    """A fitted threshold: signal when the value is above ``upper``, below ``lower``, or
    outside the band (either side may be ``None`` = not used)."""
    direction: str
    lower: Optional[float] = None
    upper: Optional[float] = None
    rule: str = "value"
    tail_pct: Optional[Tuple[float, float]] = None

    def signal(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        s = np.zeros(len(x))
        with np.errstate(invalid="ignore"):
            if self.lower is not None and self.direction in ("below", "outside"):
                s = np.maximum(s, x < self.lower)
            if self.upper is not None and self.direction in ("above", "outside"):
                s = np.maximum(s, x > self.upper)
        s[~np.isfinite(x)] = np.nan
        return s

    def score(self, x: np.ndarray) -> np.ndarray:
        """Value oriented so that larger means "more alarming" (for AUROC)."""
        x = np.asarray(x, dtype=float)
        if self.direction == "above":
            return x
        if self.direction == "below":
            return -x
        lo = self.lower if self.lower is not None else -np.inf
        hi = self.upper if self.upper is not None else np.inf
        if np.isfinite(lo) and np.isfinite(hi):
            mid = 0.5 * (lo + hi)
            return np.abs(x - mid) / max(hi - lo, 1e-300)
        return (lo - x) if np.isfinite(lo) else (x - hi)

    def describe(self, units: str = "") -> str:
        u = f" {units}" if units else ""
        parts = []
        if self.lower is not None:
            parts.append(f"below {self.lower:.4g}{u}")
        if self.upper is not None:
            parts.append(f"above {self.upper:.4g}{u}")
        txt = " or ".join(parts) if parts else "never"
        if self.rule == "klr" and self.tail_pct is not None:
            txt += f" (KLR tails {self.tail_pct[0]:g}%/{self.tail_pct[1]:g}%)"
        return txt


@dataclass(frozen=True)
class IndicatorSpec:
    """One indicator: a panel column, a direction and a threshold rule.

    ``rule="value"`` uses ``lower``/``upper`` as given (the source's thresholds);
    ``rule="klr"`` picks them as the percentile of the indicator's own (training)
    history that minimises the noise-to-signal ratio.
    """
    name: str
    column: str
    direction: str
    lower: Optional[float] = None
    upper: Optional[float] = None
    rule: str = "value"
    label: str = ""
    units: str = ""
    note: str = ""

    def __post_init__(self):
        if self.direction not in DIRECTIONS:
            raise InputError(f"indicator {self.name!r}: direction must be one of {', '.join(DIRECTIONS)}")
        if self.rule not in RULES:
            raise InputError(f"indicator {self.name!r}: rule must be 'value' or 'klr', got {self.rule!r}")
        if self.rule == "value":
            need = {"above": ("upper",), "below": ("lower",), "outside": ("lower", "upper")}[self.direction]
            for n in need:
                if getattr(self, n) is None:
                    raise InputError(f"indicator {self.name!r}: rule 'value' with direction "
                                     f"{self.direction!r} needs a {n} threshold")
            if self.direction == "outside" and self.lower >= self.upper:
                raise InputError(f"indicator {self.name!r}: lower threshold {self.lower} must be below upper {self.upper}")

    @property
    def columns(self) -> Tuple[str, ...]:
        return (self.column,)

    def value_threshold(self) -> Threshold:
        return Threshold(self.direction, self.lower if self.direction != "above" else None,
                         self.upper if self.direction != "below" else None, "value")


@dataclass(frozen=True)
class KOfNSpec:
    """The source's external-sector rule: signal when at least ``k`` of the component
    indicators signal (months with fewer than ``k`` components observed are missing)."""
    name: str
    components: Tuple[IndicatorSpec, ...]
    k: int
    label: str = ""
    units: str = "components signalling"
    note: str = ""

    def __post_init__(self):
        if not self.components:
            raise InputError(f"indicator {self.name!r}: k-of-n needs components")
        if not 1 <= self.k <= len(self.components):
            raise InputError(f"indicator {self.name!r}: k must be in 1..{len(self.components)}, got {self.k}")

    @property
    def columns(self) -> Tuple[str, ...]:
        return tuple(c.column for c in self.components)

    @property
    def rule(self) -> str:
        return "klr" if any(c.rule == "klr" for c in self.components) else "value"


Spec = Union[IndicatorSpec, KOfNSpec]


@dataclass(frozen=True)
class FittedIndicator:
    """Thresholds in force for one indicator (one per component for k-of-n)."""
    spec: Spec
    thresholds: Tuple[Threshold, ...]

    def signal(self, values: np.ndarray) -> np.ndarray:
        """``values``: (T,) for a single indicator, (T, n) for k-of-n."""
        if isinstance(self.spec, KOfNSpec):
            v = np.atleast_2d(values)
            sig = np.column_stack([th.signal(v[:, j]) for j, th in enumerate(self.thresholds)])
            avail = np.isfinite(sig).sum(axis=1)
            out = (np.nansum(sig, axis=1) >= self.spec.k).astype(float)
            out[avail < self.spec.k] = np.nan
            return out
        return self.thresholds[0].signal(np.asarray(values, dtype=float).reshape(-1))

    def score(self, values: np.ndarray) -> np.ndarray:
        if isinstance(self.spec, KOfNSpec):
            v = np.atleast_2d(values)
            sig = np.column_stack([th.signal(v[:, j]) for j, th in enumerate(self.thresholds)])
            out = np.nansum(sig, axis=1)
            out[np.isfinite(sig).sum(axis=1) < self.spec.k] = np.nan
            return out
        return self.thresholds[0].score(np.asarray(values, dtype=float).reshape(-1))

    def describe(self) -> str:
        if isinstance(self.spec, KOfNSpec):
            inner = "; ".join(f"{c.name} {t.describe(c.units)}" for c, t in zip(self.spec.components, self.thresholds))
            return f"{self.spec.k} of {len(self.thresholds)}: {inner}"
        return self.thresholds[0].describe(self.spec.units)


def _grid_counts(S: np.ndarray, y: np.ndarray) -> Tuple[np.ndarray, np.ndarray, int, int]:
    """A and B for each row of the 0/1 signal matrix ``S`` (P, T) against labels ``y`` (T,)."""
    pos = y == 1
    neg = y == 0
    return S[:, pos].sum(axis=1), S[:, neg].sum(axis=1), int(pos.sum()), int(neg.sum())


def fit_klr_threshold(x: np.ndarray, y: np.ndarray, direction: str,
                      tails_pct: Sequence[float] = tuple(range(5, 31))) -> Threshold:
    """KLR threshold: the tail percentile of ``x``'s own history minimising the NSR.

    Only months with both ``x`` and the label observed are used. For ``outside`` every
    pair of tails (lower, upper) from ``{0} + tails_pct`` (0 = side not used, not both)
    whose total is at most the largest tail is tried. Ties in NSR go to the larger
    A/(A+C). Raises :class:`FitError` without a labelled month or a crash month.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    m = np.isfinite(x) & np.isfinite(y)
    if m.sum() < 2 or not np.any(y[m] == 1) or not np.any(y[m] == 0):
        raise FitError("KLR threshold needs labelled months both before and away from crashes "
                       f"(have {int(m.sum())} labelled months, {int(np.sum(y[m] == 1))} before a crash)")
    xs, ys = x[m], y[m]
    tails = [float(t) for t in tails_pct]
    cands: List[Tuple[Optional[float], Optional[float], Tuple[float, float]]] = []
    q_lo = dict(zip(tails, np.quantile(xs, np.array(tails) / 100)))
    q_hi = dict(zip(tails, np.quantile(xs, 1 - np.array(tails) / 100)))
    if direction == "below":
        cands = [(float(q_lo[t]), None, (t, 0.0)) for t in tails]
    elif direction == "above":
        cands = [(None, float(q_hi[t]), (0.0, t)) for t in tails]
    else:
        opts = [0.0] + tails
        tmax = max(tails)
        for tl in opts:
            for tu in opts:
                if (tl == 0 and tu == 0) or tl + tu > tmax:
                    continue
                cands.append((float(q_lo[tl]) if tl > 0 else None,
                              float(q_hi[tu]) if tu > 0 else None, (tl, tu)))
    ths = [Threshold(direction, lo, hi, "klr", tp) for lo, hi, tp in cands]
    L = np.array([-np.inf if lo is None else lo for lo, _, _ in cands])
    U = np.array([np.inf if hi is None else hi for _, hi, _ in cands])
    S = ((xs[None, :] < L[:, None]) | (xs[None, :] > U[:, None])).astype(float)
    A, B, npos, nneg = _grid_counts(S, ys)
    with np.errstate(invalid="ignore", divide="ignore"):
        nsr = np.where(A > 0, (B / max(nneg, 1)) / (A / max(npos, 1)), np.inf)
    best = np.lexsort((-A, np.round(nsr, 12)))[0]
    if not np.isfinite(nsr[best]):
        # no candidate ever signals before a crash: keep the median tail (NSR undefined)
        best = len(ths) // 2
    return ths[best]


def fit_indicator(spec: Spec, values: np.ndarray, y: np.ndarray, rule: Optional[str] = None,
                  tails_pct: Sequence[float] = tuple(range(5, 31))) -> FittedIndicator:
    """Thresholds for ``spec`` from training ``values`` and labels ``y``.

    ``rule`` overrides the spec's own (``"klr"`` in walk-forward)."""
    comps = spec.components if isinstance(spec, KOfNSpec) else (spec,)
    v = np.asarray(values, dtype=float)
    v = v.reshape(len(v), -1)
    out = []
    for j, c in enumerate(comps):
        r = rule or c.rule
        out.append(c.value_threshold() if r == "value" else fit_klr_threshold(v[:, j], y, c.direction, tails_pct))
    return FittedIndicator(spec, tuple(out))


# ============================================================================ metrics
def auroc(score: np.ndarray, y: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney, ties counted half); NaN without both classes."""
    s = np.asarray(score, dtype=float)
    y = np.asarray(y, dtype=float)
    m = np.isfinite(s) & np.isfinite(y)
    s, y = s[m], y[m]
    npos, nneg = int(np.sum(y == 1)), int(np.sum(y == 0))
    if npos == 0 or nneg == 0:
        return float("nan")
    ranks = pd.Series(s).rank(method="average").to_numpy()
    return float((ranks[y == 1].sum() - npos * (npos + 1) / 2) / (npos * nneg))


@dataclass(frozen=True)
class GridMetrics:
    """The grid (Table 6) and the Table 7 metrics, plus AUROC and usefulness.

    ``usefulness`` is Alessi & Detken's ``min(mu, 1-mu) - [mu C/(A+C) + (1-mu) B/(B+D)]``;
    ``relative_usefulness`` is Sarlin's share of the attainable ``min(mu, 1-mu)``.
    """
    A: int
    B: int
    C: int
    D: int
    months_scored: int
    total_crashes: int
    crashes_detected: int
    a_ac: float
    b_bd: float
    nsr: float
    a_ab: float
    auroc: float
    usefulness: float
    relative_usefulness: float
    mu: float = 0.5

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def crashes_detected(signal: np.ndarray, onset: np.ndarray, horizon: int) -> Tuple[int, int]:
    """(detected, total): a crash counts when the indicator is observed in at least one of
    the ``horizon`` months before its onset, and is detected when it signals in one."""
    signal = np.asarray(signal, dtype=float)
    total = det = 0
    for j in np.flatnonzero(np.asarray(onset, dtype=bool)):
        w = signal[max(0, j - horizon):j]
        if np.isfinite(w).any():
            total += 1
            det += int(np.nansum(w) > 0)
    return det, total


def grid_metrics(signal: np.ndarray, y: np.ndarray, onset: np.ndarray, horizon: int,
                 score: Optional[np.ndarray] = None, mu: float = 0.5) -> GridMetrics:
    """Grid and metrics of a 0/1/NaN ``signal`` against labels ``y`` (0/1/NaN).

    Months with either missing are not scored, so ``A + B + C + D == months_scored``.
    """
    if not 0.0 <= mu <= 1.0:
        raise InputError(f"mu must be in [0, 1], got {mu}")
    s = np.asarray(signal, dtype=float)
    y = np.asarray(y, dtype=float)
    if s.shape != y.shape:
        raise InputError(f"signal and labels differ in length ({s.shape} vs {y.shape})")
    m = np.isfinite(s) & np.isfinite(y)
    ss, yy = s[m] > 0.5, y[m] > 0.5
    A = int(np.sum(ss & yy))
    B = int(np.sum(ss & ~yy))
    C = int(np.sum(~ss & yy))
    D = int(np.sum(~ss & ~yy))
    det, tot = crashes_detected(s, onset, horizon)
    a_ac = A / (A + C) if A + C else float("nan")
    b_bd = B / (B + D) if B + D else float("nan")
    nsr = b_bd / a_ac if (np.isfinite(a_ac) and np.isfinite(b_bd) and a_ac > 0) else float("nan")
    a_ab = A / (A + B) if A + B else float("nan")
    au = auroc(score, np.where(m, y, np.nan)) if score is not None else float("nan")
    if A + C and B + D:
        loss = mu * (C / (A + C)) + (1 - mu) * (B / (B + D))
        base = min(mu, 1 - mu)
        u = base - loss
        ur = u / base if base > 0 else float("nan")
    else:
        u = ur = float("nan")
    return GridMetrics(A, B, C, D, int(m.sum()), tot, det, a_ac, b_bd, nsr, a_ab, au, u, ur, mu)


# ============================================================================ composite
@dataclass(frozen=True)
class CompositeOptions:
    """Composite index (6.1).

    Parameters
    ----------
    weights : {"source", "nsr", "optimised"}
        ``source``: share of crashes detected, normalised; ``nsr``: 1/NSR (KLR),
        normalised, with NSR floored at ``nsr_floor``; ``optimised``: the LP of
        :func:`optimise_weights`.
    threshold : float
        Warning when the index exceeds it (0.3 in the source).
    max_nsr : float
        Components are the indicators with NSR below this (1 in the source).
    mu : float
        Preference weight of missed crashes in the usefulness / the LP loss.
    margin : float
        Hinge margin of the LP surrogate.
    """
    weights: str = "source"
    threshold: float = 0.3
    max_nsr: float = 1.0
    nsr_floor: float = 0.05
    mu: float = 0.5
    margin: float = 0.1

    def __post_init__(self):
        if self.weights not in WEIGHTINGS:
            raise InputError(f"weights must be one of {', '.join(WEIGHTINGS)}, got {self.weights!r}")
        if not 0.0 <= self.threshold < 1.0:
            raise InputError(f"composite threshold must be in [0, 1), got {self.threshold}")
        if not 0.0 < self.mu < 1.0:
            raise InputError(f"mu must be in (0, 1), got {self.mu}")
        if self.nsr_floor <= 0 or self.margin < 0 or self.max_nsr <= 0:
            raise InputError("nsr_floor and max_nsr must be > 0 and margin >= 0")


def composite_index(signals: np.ndarray, weights: np.ndarray, renormalise: bool = True) -> np.ndarray:
    """The composite (6.1) per month.

    ``renormalise=True``: ``I_t = sum_i w_i c_it / sum_i w_i [c_it observed]`` over the
    components observed in month ``t`` (NaN if none with positive weight is), the
    source's reading. ``renormalise=False``: ``I_t = sum_i w_i c_it`` with a missing
    component counted as not signalling (linear in ``w``: used with optimised weights).
    """
    S = np.atleast_2d(np.asarray(signals, dtype=float))
    w = np.asarray(weights, dtype=float)
    if S.shape[1] != len(w):
        raise InputError(f"{S.shape[1]} signal columns but {len(w)} weights")
    avail = np.isfinite(S)
    num = np.nan_to_num(S) @ w
    if not renormalise:
        return num
    den = avail @ w
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)
    return out


def optimise_weights(signals: np.ndarray, y: np.ndarray, threshold: float = 0.3,
                     mu: float = 0.5, margin: float = 0.1) -> np.ndarray:
    """Weights ``w >= 0, sum w = 1`` minimising a hinge surrogate of the Alessi-Detken loss.

    The LP (solved by HiGHS through :func:`scipy.optimize.linprog`)::

        min  mu/N+ sum_{t: y=1} s_t + (1-mu)/N- sum_{t: y=0} s_t
        s.t. sum_i w_i c_it + s_t >= threshold + margin     (y_t = 1)
             sum_i w_i c_it - s_t <= threshold - margin     (y_t = 0)
             sum_i w_i = 1,  w >= 0,  s >= 0

    with ``c_it`` the 0/1 signal (0 where the component is missing, as in
    ``composite_index(..., renormalise=False)``): a crash-window month is pushed above
    ``threshold + margin`` and a calm month below ``threshold - margin``; ``s`` are the
    hinge slacks. Only the months given (training months) enter.
    """
    from scipy.optimize import linprog

    S = np.atleast_2d(np.asarray(signals, dtype=float))
    y = np.asarray(y, dtype=float)
    keep = np.isfinite(y) & np.isfinite(S).any(axis=1)
    S, y = S[keep], y[keep]
    n = S.shape[1]
    if n == 0:
        raise FitError("no components to weight")
    if n == 1:
        return np.ones(1)
    pos, neg = y == 1, y == 0
    npos, nneg = int(pos.sum()), int(neg.sum())
    if npos == 0 or nneg == 0:
        raise FitError(f"weight optimisation needs months before and away from crashes (have {npos} and {nneg})")
    c = np.nan_to_num(S)
    T = len(y)
    cost = np.r_[np.zeros(n), np.where(pos, mu / npos, (1 - mu) / nneg)]
    rows_pos = -c[pos]
    rows_neg = c[neg]
    A_ub = np.zeros((T, n + T))
    A_ub[:npos, :n] = rows_pos
    A_ub[npos:, :n] = rows_neg
    ip, ineg = np.flatnonzero(pos), np.flatnonzero(neg)
    A_ub[np.arange(npos), n + ip] = -1.0
    A_ub[npos + np.arange(nneg), n + ineg] = -1.0
    A_eq = np.r_[np.ones(n), np.zeros(T)][None, :]
    b_ub = np.r_[np.full(npos, -(threshold + margin)), np.full(nneg, threshold - margin)]
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=[1.0],
                  bounds=[(0, None)] * (n + T), method="highs")
    if res.status != 0:
        raise FitError(f"weight LP failed: {res.message}")
    w = np.clip(res.x[:n], 0.0, None)
    return w / w.sum()


def fit_weights(signals: np.ndarray, y: np.ndarray, metrics: Sequence[GridMetrics],
                options: CompositeOptions) -> np.ndarray:
    """Weights over all indicators (0 for those that are not components)."""
    n = len(metrics)
    w = np.zeros(n)
    comp = [i for i, m in enumerate(metrics) if np.isfinite(m.nsr) and m.nsr < options.max_nsr and m.A > 0]
    if not comp:
        return w
    if options.weights == "source":
        raw = np.array([metrics[i].crashes_detected / metrics[i].total_crashes if metrics[i].total_crashes else 0.0
                        for i in comp])
    elif options.weights == "nsr":
        raw = np.array([1.0 / max(metrics[i].nsr, options.nsr_floor) for i in comp])
    else:
        raw = optimise_weights(np.asarray(signals)[:, comp], y, options.threshold, options.mu, options.margin)
    if raw.sum() <= 0:
        raw = np.ones(len(comp))
    w[comp] = raw / raw.sum()
    return w


# ============================================================================ results
def shade_months(ax, months: Sequence[pd.Period], color: str = "tab:red", alpha: float = 0.25,
                 label: str = "crash month") -> None:
    """Shade each month of ``months`` on a time axis."""
    first = True
    for m in months:
        ax.axvspan(m.start_time, (m + 1).start_time, color=color, alpha=alpha, lw=0,
                   label=label if first else None)
        first = False


@dataclass(frozen=True)
class IndicatorResult:
    """One indicator's values, thresholds, signals and grid metrics."""
    spec: Spec
    values: pd.DataFrame
    fitted: FittedIndicator
    threshold_history: Optional[pd.DataFrame]
    signals: pd.Series
    metrics: GridMetrics
    evaluation: str

    @property
    def name(self) -> str:
        return self.spec.name

    def to_pandas(self) -> pd.DataFrame:
        df = self.values.copy()
        df["signal"] = self.signals
        if self.threshold_history is not None:
            df = df.join(self.threshold_history)
        return df

    def plot(self, ax=None, crashes: Optional[Crashes] = None):
        """The indicator with its threshold(s), crash months shaded (source Figs. 53-62)."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        specs = self.spec.components if isinstance(self.spec, KOfNSpec) else (self.spec,)
        if ax is None:
            _, ax = plt.subplots(figsize=(9, 3.2))
        t = self.values.index.to_timestamp()
        for j, (c, th) in enumerate(zip(specs, self.fitted.thresholds)):
            ax.plot(t, self.values[c.column].to_numpy(), lw=1, label=c.label or c.column)
            if self.threshold_history is not None:
                for side in ("lower", "upper"):
                    col = f"{c.name}_{side}"
                    if col in self.threshold_history and self.threshold_history[col].notna().any():
                        ax.step(t, self.threshold_history[col].to_numpy(), where="post", ls="--", lw=1,
                                color="k", label=f"{side} threshold (walk-forward)")
            else:
                for v, side in ((th.lower, "lower"), (th.upper, "upper")):
                    if v is not None:
                        ax.axhline(v, ls="--", lw=1, color="k", label=f"{side} threshold {v:.3g}")
        if crashes is not None:
            shade_months(ax, crashes.months)
        sig = self.signals
        on = sig.index[sig.to_numpy() == 1]
        if len(on) and not isinstance(self.spec, KOfNSpec):
            ax.plot(on.to_timestamp(), self.values.loc[on, specs[0].column].to_numpy(), "v", ms=3,
                    color="tab:orange", label="signal")
        ax.set_xlabel("month")
        ax.set_ylabel(specs[0].units or "value")
        ax.set_title(self.spec.label or self.spec.name)
        ax.legend(fontsize=7, loc="best")
        return ax


@dataclass(frozen=True)
class CompositeResult:
    """The composite index, its warnings and grid metrics."""
    weights: Dict[str, float]
    threshold: float
    weighting: str
    index: pd.Series
    signals: pd.Series
    metrics: GridMetrics
    evaluation: str
    weight_history: Optional[pd.DataFrame] = None

    @property
    def components(self) -> Tuple[str, ...]:
        return tuple(k for k, v in self.weights.items() if v > 0)

    def to_pandas(self) -> pd.DataFrame:
        df = pd.DataFrame({"index": self.index, "warning": self.signals})
        if self.weight_history is not None:
            df = df.join(self.weight_history.add_prefix("w_"))
        return df

    def plot(self, ax=None, crashes: Optional[Crashes] = None):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        if ax is None:
            _, ax = plt.subplots(figsize=(9, 3.2))
        t = self.index.index.to_timestamp()
        ax.step(t, self.index.to_numpy(), where="post", lw=1, label=f"EWS index ({self.weighting} weights)")
        ax.axhline(self.threshold, ls="--", color="k", lw=1, label=f"threshold {self.threshold:g}")
        if crashes is not None:
            shade_months(ax, crashes.months)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("month")
        ax.set_ylabel("index I (weighted share signalling)")
        ax.set_title(f"composite, {self.evaluation}")
        ax.legend(fontsize=7)
        return ax


@dataclass(frozen=True)
class EWSOptions:
    """Options of :func:`run_ews`.

    ``min_train_months``: labelled months needed before walk-forward signals start;
    ``refit_every_months``: walk-forward refit interval; ``tails_pct``: KLR percentiles;
    ``walk_forward_thresholds``: ``"klr"`` (default: every threshold chosen on the training
    months) or ``"spec"`` (keep value thresholds fixed, as given, and refit only KLR ones,
    the components and the weights; the source's values were chosen with hindsight).
    """
    horizon_months: int = 12
    crash: CrashDefinition = CrashDefinition()
    price_column: str = "sp500_close"
    composite: CompositeOptions = CompositeOptions()
    evaluation: str = "in-sample"
    tails_pct: Tuple[float, ...] = tuple(float(t) for t in range(5, 31))
    min_train_months: int = 60
    refit_every_months: int = 1
    walk_forward_thresholds: str = "klr"

    def __post_init__(self):
        if self.walk_forward_thresholds not in ("klr", "spec"):
            raise InputError("walk_forward_thresholds must be 'klr' (chosen on training data) or 'spec' "
                             f"(each indicator's own rule), got {self.walk_forward_thresholds!r}")
        if not isinstance(self.horizon_months, (int, np.integer)) or not 1 <= self.horizon_months <= 60:
            raise InputError(f"horizon must be an integer number of months in 1..60, got {self.horizon_months}")
        if self.evaluation not in EVALUATIONS:
            raise InputError(f"evaluation must be one of {', '.join(EVALUATIONS)}, got {self.evaluation!r}")
        if self.min_train_months < 12:
            raise InputError(f"min_train_months must be >= 12, got {self.min_train_months}")
        if self.refit_every_months < 1:
            raise InputError(f"refit_every_months must be >= 1, got {self.refit_every_months}")
        if not self.tails_pct or min(self.tails_pct) <= 0 or max(self.tails_pct) >= 50:
            raise InputError("tails_pct must be percentages in (0, 50)")


@dataclass(frozen=True)
class EWSResult:
    """Everything :func:`run_ews` found for one period."""
    start: pd.Period
    end: pd.Period
    options: EWSOptions
    crashes: Crashes
    labels: pd.Series
    indicators: Tuple[IndicatorResult, ...]
    composite: CompositeResult

    def indicator(self, name: str) -> IndicatorResult:
        for r in self.indicators:
            if r.name == name:
                return r
        raise InputError(f"no indicator {name!r} (have {', '.join(r.name for r in self.indicators)})")

    def to_pandas(self) -> pd.DataFrame:
        """One row per indicator and one for the composite: grid, metrics, threshold."""
        rows = []
        for r in self.indicators:
            d = r.metrics.to_dict()
            th = r.fitted.describe()
            d.update(indicator=r.name, threshold=th if r.evaluation == "in-sample" else f"last fit: {th}",
                     weight=self.composite.weights.get(r.name, 0.0))
            rows.append(d)
        d = self.composite.metrics.to_dict()
        d.update(indicator="composite", threshold=f"I > {self.composite.threshold:g}", weight=float("nan"))
        rows.append(d)
        cols = ["indicator", "threshold", "A", "B", "C", "D", "months_scored", "total_crashes",
                "crashes_detected", "a_ac", "b_bd", "nsr", "a_ab", "auroc", "usefulness",
                "relative_usefulness", "weight"]
        return pd.DataFrame(rows)[cols].set_index("indicator")

    def to_dict(self) -> dict:
        """The CLI's JSON object."""
        keys = ["A", "B", "C", "D", "crashes_detected", "total_crashes", "a_ac", "b_bd", "nsr", "a_ab", "auroc"]
        m = self.composite.metrics
        return {
            "crashes": [str(p) for p in self.crashes.months],
            "indicators": {r.name: {k: getattr(r.metrics, k) for k in keys} for r in self.indicators},
            "composite": {
                "weights": dict(self.composite.weights),
                "threshold": self.composite.threshold,
                "crashes_detected": m.crashes_detected,
                "right_signals": m.A,
                "false_signals": m.B,
                "evaluation": self.composite.evaluation,
            },
        }

    def plot(self, price: Optional[pd.Series] = None):
        """Crash months over the price and the composite index (two panels)."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
        self.crashes.plot(a1, price=price)
        self.composite.plot(a2, crashes=self.crashes)
        fig.tight_layout()
        return fig


# ============================================================================ running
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


def run_ews(panel: pd.DataFrame, specs: Sequence[Spec], start, end,
            options: EWSOptions = EWSOptions(), progress=None) -> EWSResult:
    """Signals, grid metrics and the composite over ``start..end`` (months).

    Parameters
    ----------
    panel : pandas.DataFrame
        Monthly panel (``PeriodIndex``) holding ``options.price_column`` and every
        indicator column, each month holding what was published by its end.
    specs : sequence of IndicatorSpec / KOfNSpec
    start, end : str or pandas.Period
        First and last month of the period (the last ``horizon`` months are not scored).
    options : EWSOptions
    progress : bool or None
        Progress bar for walk-forward (None: only on a terminal).
    """
    p0, p1 = check_period(panel, start, end, options)
    _check_specs(panel, specs, p0, p1)
    months = pd.period_range(p0, p1, freq="M")
    price = _monthly(panel[options.price_column].loc[:p1], options.price_column)
    crashes = find_crashes(price, options.crash, p0, p1)
    onset = crashes.flags.index.isin(crashes.onsets)
    h = options.horizon_months
    y = crash_ahead(onset, h)
    if not np.any(y == 1):
        raise FitError(f"no crash ({options.crash.describe()}) follows any scored month of {p0}..{p1}: "
                       "the grid needs at least one")
    values = [_values(panel, s, months) for s in specs]
    if options.evaluation == "in-sample":
        return _in_sample(specs, values, months, crashes, onset, y, options)
    return _walk_forward(specs, values, months, crashes, onset, y, options, progress)


def _in_sample(specs, values, months, crashes, onset, y, options) -> EWSResult:
    h = options.horizon_months
    res = []
    sig = np.full((len(months), len(specs)), np.nan)
    for j, (s, v) in enumerate(zip(specs, values)):
        fit = fit_indicator(s, v.to_numpy(), y, None, options.tails_pct)
        sj = fit.signal(v.to_numpy())
        sig[:, j] = sj
        met = grid_metrics(sj, y, onset, h, fit.score(v.to_numpy()), options.composite.mu)
        res.append(IndicatorResult(s, v, fit, None, pd.Series(sj, index=months, name=s.name), met, "in-sample"))
    w = fit_weights(sig, y, [r.metrics for r in res], options.composite)
    comp = _composite_result(sig, w, specs, months, y, onset, options, "in-sample", None)
    return EWSResult(months[0], months[-1], options, crashes, pd.Series(y, index=months, name="crash_ahead"),
                     tuple(res), comp)


def _composite_result(sig, w, specs, months, y, onset, options, evaluation, history, index=None):
    co = options.composite
    I = composite_index(sig, w, co.weights != "optimised") if index is None else index
    with np.errstate(invalid="ignore"):
        warn = np.where(np.isfinite(I), (I > co.threshold).astype(float), np.nan)
    met = grid_metrics(warn, y, onset, options.horizon_months, I, co.mu)
    return CompositeResult({s.name: float(wi) for s, wi in zip(specs, w)}, co.threshold, co.weights,
                           pd.Series(I, index=months, name="ews_index"),
                           pd.Series(warn, index=months, name="ews_warning"), met, evaluation, history)


def _walk_forward(specs, values, months, crashes, onset, y, options, progress) -> EWSResult:
    from toolbox.progress import Progress

    h = options.horizon_months
    n, k = len(months), len(specs)
    vals = [v.to_numpy() for v in values]
    sig_oos = np.full((n, k), np.nan)
    I_oos = np.full(n, np.nan)
    w_hist = np.full((n, k), np.nan)
    th_cols = []
    for s in specs:
        for c in (s.components if isinstance(s, KOfNSpec) else (s,)):
            th_cols += [f"{c.name}_lower", f"{c.name}_upper"]
    th_hist = np.full((n, len(th_cols)), np.nan)
    fits: Optional[List[FittedIndicator]] = None
    w = np.zeros(k)
    last_fit = None
    with Progress(n, desc="ews walk-forward", enabled=progress) as bar:
        for t in range(n):
            bar.update()
            # training months: outcome known by the end of month t  (s + h <= t)
            ntrain = t - h + 1
            if ntrain < options.min_train_months:
                continue
            if last_fit is None or t - last_fit >= options.refit_every_months:
                # labels of training months, from crash onsets up to month t only
                y_tr = crash_ahead(onset[:t + 1], h)[:ntrain]
                if not (np.any(y_tr == 1) and np.any(y_tr == 0)):
                    continue
                fits, mets, sig_tr = [], [], np.full((ntrain, k), np.nan)
                for j, (s, v) in enumerate(zip(specs, vals)):
                    vt = v[:ntrain]
                    try:
                        rule = "klr" if options.walk_forward_thresholds == "klr" else None
                        f = fit_indicator(s, vt, y_tr, rule, options.tails_pct)
                    except FitError:
                        f = None
                    fits.append(f)
                    if f is None:
                        mets.append(grid_metrics(np.full(ntrain, np.nan), y_tr, onset[:ntrain], h))
                        continue
                    sig_tr[:, j] = f.signal(vt)
                    mets.append(grid_metrics(sig_tr[:, j], y_tr, onset[:ntrain], h))
                try:
                    w = fit_weights(sig_tr, y_tr, mets, options.composite)
                except FitError:
                    w = np.zeros(k)
                last_fit = t
            # signal month t with the fit in force (values of month t only)
            for j, (f, v) in enumerate(zip(fits, vals)):
                if f is not None:
                    sig_oos[t, j] = f.signal(v[t:t + 1])[0]
            col = 0
            for j, s in enumerate(specs):
                comps = s.components if isinstance(s, KOfNSpec) else (s,)
                for ci in range(len(comps)):
                    if fits[j] is not None:
                        th = fits[j].thresholds[ci]
                        th_hist[t, col] = np.nan if th.lower is None else th.lower
                        th_hist[t, col + 1] = np.nan if th.upper is None else th.upper
                    col += 2
            w_hist[t] = w
            if w.sum() > 0:
                I_oos[t] = composite_index(sig_oos[t:t + 1], w, options.composite.weights != "optimised")[0]
                if not np.isfinite(I_oos[t]):
                    I_oos[t] = np.nan
            else:
                I_oos[t] = 0.0  # no component qualified: no warning
    if fits is None:
        raise FitError(f"walk-forward never had {options.min_train_months} labelled training months with a "
                       f"crash in {months[0]}..{months[-1]}; lengthen the period or lower min_train_months")
    th_df = pd.DataFrame(th_hist, index=months, columns=th_cols)
    res = []
    for j, (s, v) in enumerate(zip(specs, values)):
        f = fits[j] if fits[j] is not None else FittedIndicator(s, tuple(
            Threshold(c.direction, None, None, "klr") for c in (s.components if isinstance(s, KOfNSpec) else (s,))))
        sc = _wf_score(s, v.to_numpy(), th_df, sig_oos[:, j])
        met = grid_metrics(sig_oos[:, j], y, onset, h, sc, options.composite.mu)
        cols = [c for c in th_cols if any(c.startswith(f"{cc.name}_") for cc in
                                           (s.components if isinstance(s, KOfNSpec) else (s,)))]
        res.append(IndicatorResult(s, v, f, th_df[cols], pd.Series(sig_oos[:, j], index=months, name=s.name),
                                   met, "walk-forward"))
    wh = pd.DataFrame(w_hist, index=months, columns=[s.name for s in specs])
    comp = _composite_result(sig_oos, w, specs, months, y, onset, options, "walk-forward", wh, index=I_oos)
    return EWSResult(months[0], months[-1], options, crashes, pd.Series(y, index=months, name="crash_ahead"),
                     tuple(res), comp)


def _wf_score(spec: Spec, v: np.ndarray, th: pd.DataFrame, sig: np.ndarray) -> np.ndarray:
    """AUROC score for walk-forward: the value oriented by the threshold in force."""
    if isinstance(spec, KOfNSpec):
        return np.where(np.isfinite(sig), sig, np.nan)
    lo = th[f"{spec.name}_lower"].to_numpy()
    hi = th[f"{spec.name}_upper"].to_numpy()
    x = v[:, 0]
    if spec.direction == "above":
        out = x.copy()
    elif spec.direction == "below":
        out = -x
    else:
        with np.errstate(invalid="ignore"):
            out = np.fmax(np.where(np.isfinite(lo), lo - x, -np.inf), np.where(np.isfinite(hi), x - hi, -np.inf))
        out[~np.isfinite(out)] = np.nan
    out[~np.isfinite(sig)] = np.nan
    return out


# ============================================================================ the US setup
def us_indicator_specs(include_extra: bool = False) -> Tuple[Spec, ...]:
    """The source's S&P 500 indicators as far as the shipped panel has them, in the source's
    order (GDP, lending rate, CPI, exchange rate, [external sector], yield curve, gold, VIX).

    Value thresholds are the source's where our series is in the source's units; where
    our series is only a proxy (fed funds for the bank lending rate, the 1y-3m spread,
    the gold index) the threshold is KLR's. The external sector (current account,
    capital account, reserves) is not to be had offline: build it as a :class:`KOfNSpec`
    from user data. ``include_extra`` adds industrial production (not in the source).
    """
    specs: List[Spec] = [
        IndicatorSpec("gdp", "gdp_qoq_pct", "below", lower=0.2, rule="value",
                      label="US GDP q/q growth", units="%"),
        IndicatorSpec("lending_rate_proxy", "ffrate_pct", "above", rule="klr",
                      label="Fed funds rate (bank lending rate proxy)", units="%",
                      note="bank lending (prime) rate not offline; fed funds rate with a KLR threshold"),
        IndicatorSpec("cpi", "cpi_yoy_pct", "below", lower=0.0, rule="value",
                      label="US CPI y/y change", units="%"),
        IndicatorSpec("exchange_rate", "fx_usd_mom_pct", "outside", lower=-4.0, upper=4.0, rule="value",
                      label="USD m/m change (vs GBP, not trade-weighted)", units="%",
                      note="bilateral USD/GBP (Ecdat Forward, to 2001-12) in place of the IMF trade-weighted rate"),
        IndicatorSpec("yield_curve", "yc_10y3m_pct", "below", lower=0.5, rule="value",
                      label="Yield curve 10y - 3m", units="pp", note="Ecdat Irates, to 1991-02 only"),
        IndicatorSpec("yield_curve_1y3m", "yc_1y3m_pct", "below", rule="klr",
                      label="Yield curve proxy 1y - 3m", units="pp",
                      note="1-year minus 3-month rate (AER USMacroSW), KLR threshold"),
        IndicatorSpec("gold", "gold_index", "outside", rule="klr", label="Gold price (index)", units="index",
                      note="AER GoldSilver is an index, not USD/oz: the source's 300/450 USD do not apply"),
        IndicatorSpec("volatility", "sp500_rv_ann_pct", "above", upper=30.0, rule="value",
                      label="S&P 500 realised volatility (VIX stand-in)", units="% annualised",
                      note="realised volatility of daily S&P 500 returns in place of the VIX"),
    ]
    if include_extra:
        specs.append(IndicatorSpec("industrial_production", "ip_yoy_pct", "below", rule="klr",
                                   label="US industrial production y/y", units="%", note="not in the source"))
    return tuple(specs)


def with_klr_thresholds(specs: Sequence[Spec]) -> Tuple[Spec, ...]:
    """The same indicators with every threshold chosen by KLR (percentile minimising NSR)."""
    out = []
    for s in specs:
        if isinstance(s, KOfNSpec):
            out.append(replace(s, components=tuple(replace(c, rule="klr") for c in s.components)))
        else:
            out.append(replace(s, rule="klr"))
    return tuple(out)
