"""EWS stage 2: indicator specs, their thresholds (value or KLR percentile), the
signals and the signal-grid metrics; the shipped US indicator set."""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np
import pandas as pd

from toolbox.errors import FitError, InputError
from toolbox.markets.ews.panel import DIRECTIONS, RULES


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
