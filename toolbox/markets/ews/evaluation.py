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

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from toolbox.errors import FitError, InputError
from toolbox.markets.ews.panel import (EVALUATIONS, CrashDefinition, Crashes, _check_specs, _monthly, _values,
                                      check_period, crash_ahead, find_crashes, shade_months)
from toolbox.markets.ews.signals import (FittedIndicator, GridMetrics, KOfNSpec, Spec, Threshold, fit_indicator,
                                        grid_metrics)
from toolbox.markets.ews.weights import CompositeOptions, composite_index, fit_weights


# ============================================================================ results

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


