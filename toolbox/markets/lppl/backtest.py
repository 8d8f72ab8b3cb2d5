"""Scoring a daily crash signal like an early-warning system (the LPPLS backtest).

Alarms (rule ``crossing``): an alarm is raised on a scored day when the signal crosses its
threshold upward (above it that day, not the scored day before) and no alarm was raised
in the ``min_gap`` trading days before. Rule ``above``: a crash is warned of when the
signal is above the threshold at any time in its horizon (the lead time from the first
such day); its alarm days are the days above the threshold, one per ``min_gap``.
Crash peaks are labelled run-up tops (a 250-day high) or mid-drawdown falls
(:func:`label_crashes`) and scored as two sets as well as together. An alarm at day ``a`` is a *hit* when a crash peak
(:mod:`toolbox.markets.crashes`) follows in ``(a, a + horizon]`` trading days. A crash is
*detected* when an alarm falls in the ``horizon`` trading days before its peak; its lead
time is the distance from the first such alarm to the peak.

Figures: ``hit_rate`` = detected / crashes, ``precision`` = hits / alarms,
``false_alarms_per_year`` = (alarms - hits) / scored years, ``auroc`` = the area under
the ROC curve of the signal's value for the daily label "a crash peak follows within the
horizon", ``lead_time_days_median``. Alarms are scored when their horizon is observed
(``a + horizon <= last day``); crashes when their whole warning window lies in the
scored period.

Thresholds: chosen on a grid (quantiles 50%..99.5% of the signal) to maximise the F1
score of precision and hit rate, either *in-sample* (on the scored period itself) or
*walk-forward* (every ``refit_days``, from the days whose outcome is known by then:
``s + horizon <= t``; no alarm before the first crash has been seen). Baselines use the
same rule: random alarms at the signal's rate (Monte Carlo median and 90% interval), a
trailing-return rule (price above its 250-day moving average by x) and realised
volatility (21-day, annualised).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from toolbox.errors import InputError
from toolbox.markets.crashes import CrashRule, find_daily_crashes
from toolbox.markets.ews.signals import auroc

__all__ = ["BacktestOptions", "Score", "alarm_positions", "score_alarms", "crash_warnings", "choose_threshold", "evaluate_signal",
           "baseline_signals", "backtest_signal", "SCORE_KEYS", "ALARM_RULES", "CRASH_TYPES", "label_crashes",
           "RUN_UP_CRITERION"]

SCORE_KEYS = ("alarms", "hit_rate", "precision", "false_alarms_per_year", "auroc", "lead_time_days_median")
DAYS_PER_YEAR_TRADING = 252.0
#: ``crossing``: an alarm when the signal crosses the threshold upward; ``above``: the
#: signal above the threshold at any time in the horizon warns of the crash (alarms: the
#: days above it, one per ``min_gap`` trading days, so a signal already high counts)
ALARM_RULES = ("crossing", "above")
#: the crash types of :func:`label_crashes`
CRASH_TYPES = ("run_up_top", "mid_drawdown")
#: trading days of the run-up-top criterion
RUN_UP_DAYS = 250
RUN_UP_CRITERION = (f"run-up top: the peak close is the highest close of the {RUN_UP_DAYS} trading days up to and "
                    f"including the peak (a {RUN_UP_DAYS}-day high); otherwise a mid-drawdown fall")


@dataclass(frozen=True)
class BacktestOptions:
    """Horizons (trading days), alarm spacing, threshold choice and the random baseline."""
    horizons: Tuple[int, ...] = (60, 250)
    min_gap: int = 20
    refit_days: int = 250
    n_random: int = 200
    seed: int = 0
    crash: CrashRule = field(default_factory=CrashRule)

    def check(self) -> None:
        if not self.horizons:
            raise InputError("at least one horizon is needed")
        for h in self.horizons:
            if not isinstance(h, (int, np.integer)) or h < 1:
                raise InputError(f"horizon must be a positive number of trading days, got {h!r}")
        for nm in ("min_gap", "refit_days", "n_random"):
            v = getattr(self, nm)
            if not isinstance(v, (int, np.integer)) or v < (0 if nm == "min_gap" else 1):
                raise InputError(f"{nm} must be a {'non-negative' if nm == 'min_gap' else 'positive'} integer, got {v!r}")
        self.crash.check()


@dataclass(frozen=True)
class Score:
    """Figures of one alarm sequence against the crashes."""
    alarms: Tuple[int, ...]
    hits: int
    crashes: int
    detected: int
    years: float
    lead_times: Tuple[int, ...]
    auroc: float

    @property
    def hit_rate(self) -> float:
        return self.detected / self.crashes if self.crashes else float("nan")

    @property
    def precision(self) -> float:
        return self.hits / len(self.alarms) if self.alarms else float("nan")

    @property
    def false_alarms_per_year(self) -> float:
        return (len(self.alarms) - self.hits) / self.years if self.years > 0 else float("nan")

    @property
    def lead_time_days_median(self) -> float:
        return float(np.median(self.lead_times)) if self.lead_times else float("nan")

    @property
    def f1(self) -> float:
        p, r = self.precision, self.hit_rate
        if not (p > 0 and r > 0):
            return 0.0
        return 2 * p * r / (p + r)


def alarm_positions(pos: np.ndarray, signal: np.ndarray, threshold, min_gap: int, rule: str = "crossing") -> np.ndarray:
    """Alarm days (positions) of ``signal`` sampled at ``pos`` (increasing trading-day
    positions): upward crossings of ``threshold`` (scalar or one value per sample;
    ``rule="above"``: every sample above it), at least ``min_gap`` trading days after the
    previous alarm."""
    if rule not in ALARM_RULES:
        raise InputError(f"alarm rule must be one of {', '.join(ALARM_RULES)}, got {rule!r}")
    s = np.asarray(signal, float)
    th = np.broadcast_to(np.asarray(threshold, float), s.shape)
    above = np.isfinite(s) & np.isfinite(th) & (s > th)
    prev = np.concatenate([[False], above[:-1]]) if rule == "crossing" else np.zeros_like(above)
    cross = np.flatnonzero(above & ~prev)
    if min_gap <= 1 or cross.size < 2 or np.all(np.diff(np.asarray(pos)[cross]) >= min_gap):
        return np.asarray(pos, int)[cross].astype(int)  # nothing to thin
    out, last = [], -10 ** 12
    for i in cross:
        if pos[i] - last >= min_gap:
            out.append(int(pos[i]))
            last = pos[i]
    return np.array(out, dtype=int)


def score_alarms(alarms: np.ndarray, crash_pos: np.ndarray, horizon: int, first: int, last: int,
                 pos: Optional[np.ndarray] = None, signal: Optional[np.ndarray] = None,
                 warn: Optional[np.ndarray] = None) -> Score:
    """Score alarm positions against crash-peak positions over trading days ``first..last``.

    ``warn``: the days that warn of a crash (detection and lead time; default the
    alarms): the ``above`` rule passes every day the signal is above its threshold."""
    if horizon < 1:
        raise InputError(f"horizon must be at least one trading day, got {horizon}")
    a, c, cs, hit, leads = _counts(alarms, crash_pos, horizon, first, last, warn)
    au = float("nan")
    if pos is not None and signal is not None:
        p = np.asarray(pos, int)
        keep = (p >= first) & (p + horizon <= last)
        k = np.searchsorted(cs, p[keep], side="right")
        y = ((k < cs.size) & (cs[np.minimum(k, max(cs.size - 1, 0))] <= p[keep] + horizon)).astype(float) \
            if cs.size else np.zeros(int(keep.sum()))
        au = auroc(np.asarray(signal, float)[keep], y)
    years = max(last - horizon - first + 1, 0) / DAYS_PER_YEAR_TRADING
    return Score(tuple(a.tolist()), int(hit.sum()), int(c.size), int(leads.size), years, tuple(leads.tolist()), au)


def _counts(alarms, crash_pos, horizon, first, last, warn=None):
    """The scored alarms, the scored crashes, all crash peaks sorted, which alarms hit, and
    the lead times of the crashes warned of (earliest warning day in the horizon)."""
    a = np.asarray(alarms, dtype=np.int64)
    a = a[(a >= first) & (a + horizon <= last)]
    wa = a if warn is None else np.asarray(warn, dtype=np.int64)
    wa = np.sort(wa[(wa >= first) & (wa + horizon <= last)])
    c = np.asarray(crash_pos, dtype=np.int64)
    c = c[(c - horizon >= first) & (c <= last)]
    cs = np.sort(np.asarray(crash_pos, dtype=np.int64))
    j = np.searchsorted(cs, a, side="right")  # first crash peak after each alarm
    hit = (j < cs.size) & (cs[np.minimum(j, cs.size - 1)] <= a + horizon) if cs.size else np.zeros(a.size, bool)
    k = np.searchsorted(wa, c - horizon, side="left")  # first warning day in each crash's horizon
    ok = k < wa.size
    ok[ok] &= wa[k[ok]] < c[ok]
    leads = (c[ok] - wa[k[ok]]).astype(int)
    return a, c, cs, hit, leads


def _f1(alarms, crash_pos, horizon, first, last, warn=None):
    """(F1 of precision and hit rate, crashes scored) without the rest of a Score."""
    a, c, _, hit, leads = _counts(alarms, crash_pos, horizon, first, last, warn)
    p = hit.sum() / a.size if a.size else 0.0
    r = leads.size / c.size if c.size else 0.0
    return (2 * p * r / (p + r) if p > 0 and r > 0 else 0.0), int(c.size)


def crash_warnings(dates: pd.DatetimeIndex, crashes: pd.DataFrame, alarms: Sequence, horizon: int,
                   scored_from=None, scored_to=None) -> pd.DataFrame:
    """Crash by crash: was it warned of, and how early (the rule of :func:`score_alarms`).

    Parameters
    ----------
    dates : DatetimeIndex
        The trading days (positions count in them).
    crashes : DataFrame
        With ``peak_date`` and ``depth`` (:func:`~toolbox.markets.crashes.find_daily_crashes`).
    alarms : sequence of dates
        Alarm days.
    horizon : int
        Trading days: a crash is warned of when an alarm falls in the ``horizon`` days
        before its peak.
    scored_from, scored_to : date, optional
        The scored period (default: all of ``dates``); crashes whose horizon starts before
        it, and alarms whose horizon ends after it, are left out as in the scores.

    Returns
    -------
    DataFrame
        One row per scored crash: ``peak_date``, ``depth``, ``warned``, ``lead_days``
        (trading days from the earliest alarm in the horizon to the peak; NaN when not
        warned), ``alarms_in_horizon``.
    """
    if int(horizon) < 1:
        raise InputError(f"horizon must be at least one trading day, got {horizon}")
    h = int(horizon)
    first = 0 if scored_from is None else int(dates.searchsorted(pd.Timestamp(scored_from)))
    last = dates.size - 1 if scored_to is None else int(dates.searchsorted(pd.Timestamp(scored_to), side="right")) - 1
    a = dates.get_indexer(pd.DatetimeIndex(list(alarms))) if len(alarms) else np.array([], int)
    if np.any(a < 0):
        raise InputError("alarm dates must be trading days of the price series")
    a = a[(a >= first) & (a + h <= last)]
    rows = []
    for r in crashes.itertuples():
        c = int(dates.get_indexer([pd.Timestamp(r.peak_date)])[0])
        if c < 0 or c - h < first or c > last:
            continue
        w = a[(a >= c - h) & (a < c)]
        rows.append({"peak_date": pd.Timestamp(r.peak_date), "depth": float(r.depth), "warned": bool(w.size),
                     "lead_days": float(c - w.min()) if w.size else float("nan"), "alarms_in_horizon": int(w.size)})
    return pd.DataFrame(rows, columns=["peak_date", "depth", "warned", "lead_days", "alarms_in_horizon"])


def _grid(signal: np.ndarray) -> np.ndarray:
    s = np.asarray(signal, float)
    s = s[np.isfinite(s)]
    if not s.size:
        return np.array([np.inf])
    return np.unique(np.quantile(s, np.linspace(0.5, 0.995, 40)))


def _warn_days(pos, signal, ths, rule):
    """The days that warn of a crash under ``rule`` (None: the alarms themselves)."""
    if rule == "crossing":
        return None
    th = np.broadcast_to(np.asarray(ths, float), np.shape(signal))
    return np.asarray(pos, int)[np.isfinite(signal) & np.isfinite(th) & (signal > th)]


def _alarm_score(pos, signal, ths, crash_pos, horizon, first, last, min_gap, rule, with_auroc=False):
    al = alarm_positions(pos, signal, ths, min_gap, rule)
    extra = (pos, signal) if with_auroc else (None, None)
    return score_alarms(al, crash_pos, horizon, first, last, *extra, warn=_warn_days(pos, signal, ths, rule))


def choose_threshold(pos, signal, crash_pos, horizon, first, last, min_gap, rule: str = "crossing") -> float:
    """The grid threshold of best F1 on ``first..last`` (ties: the higher); inf without crashes."""
    best, th_best = -1.0, np.inf
    for th in _grid(signal[(pos >= first) & (pos <= last)]):
        al = alarm_positions(pos, signal, th, min_gap, rule)
        f1, n_crashes = _f1(al, crash_pos, horizon, first, last, _warn_days(pos, signal, th, rule))
        if n_crashes == 0:
            return np.inf
        if f1 >= best:
            best, th_best = f1, float(th)
    return th_best if best > 0 else np.inf


def evaluate_signal(pos, signal, crash_pos, horizon, first, last, evaluation, opts: BacktestOptions,
                    rule: str = "crossing"):
    """(Score, threshold per sample, first scored position) for one signal."""
    pos = np.asarray(pos, int)
    signal = np.asarray(signal, float)
    if evaluation == "in-sample":
        th = choose_threshold(pos, signal, crash_pos, horizon, first, last, opts.min_gap, rule)
        ths = np.full(signal.shape, th)
        start = first
    elif evaluation == "walk-forward":
        ths = np.full(signal.shape, np.inf)
        cp = np.asarray(crash_pos, int)
        start = None
        for t in range(first + opts.refit_days, last + 1, opts.refit_days):
            known_last = t - horizon  # days whose outcome is known at t
            if known_last <= first or not np.any((cp > first + horizon) & (cp <= t)):
                continue
            th = choose_threshold(pos, signal, cp[cp <= t], horizon, first, known_last, opts.min_gap, rule)
            seg = (pos >= t) & (pos < t + opts.refit_days)
            ths[seg] = th
            if start is None and np.isfinite(th):
                start = t
        start = last if start is None else start
    else:
        raise InputError(f"evaluation must be 'in-sample' or 'walk-forward', got {evaluation!r}")
    return _alarm_score(pos, signal, ths, crash_pos, horizon, start, last, opts.min_gap, rule, True), ths, start


def baseline_signals(price: pd.Series, dates: pd.DatetimeIndex) -> Dict[str, pd.Series]:
    """Trailing return (price / 250-day moving average - 1) and 21-day realised
    volatility (annualised), at ``dates``."""
    lp = np.log(price)
    ma = price.rolling(250, min_periods=250).mean()
    vol = lp.diff().rolling(21, min_periods=21).std() * math.sqrt(DAYS_PER_YEAR_TRADING)
    return {"trailing_return": (price / ma - 1).reindex(dates), "realised_volatility": vol.reindex(dates)}


def _score_dict(sc: Score, dates: pd.DatetimeIndex) -> Dict[str, object]:
    return {"alarms": [str(dates[a].date()) for a in sc.alarms], "hit_rate": sc.hit_rate,
            "precision": sc.precision, "false_alarms_per_year": sc.false_alarms_per_year, "auroc": sc.auroc,
            "lead_time_days_median": sc.lead_time_days_median, "n_alarms": len(sc.alarms),
            "crashes_scored": sc.crashes, "crashes_detected": sc.detected}


def _random_baseline(sc_ref: Score, pos, crash_pos, horizon, first, last, rng) -> Dict[str, object]:
    cand = pos[(pos >= first) & (pos + horizon <= last)]
    k = len(sc_ref.alarms)
    vals = {key: [] for key in ("hit_rate", "precision", "false_alarms_per_year", "lead_time_days_median")}
    n_draw = rng["n"]
    g = rng["gen"]
    for _ in range(n_draw):
        a = np.sort(g.choice(cand, size=min(k, cand.size), replace=False)) if k and cand.size else np.array([], int)
        sc = score_alarms(a, crash_pos, horizon, first, last)
        for key in vals:
            vals[key].append(getattr(sc, key))
    out: Dict[str, object] = {"alarms": k, "auroc": 0.5}
    interval = {}
    for key, v in vals.items():
        v = np.asarray(v, float)
        v = v[np.isfinite(v)]
        out[key] = float(np.median(v)) if v.size else float("nan")
        interval[key] = [float(np.quantile(v, 0.05)), float(np.quantile(v, 0.95))] if v.size else [None, None]
    out["interval_90"] = interval
    out["draws"] = n_draw
    return out


def backtest_signal(price: pd.Series, signal: pd.Series, crashes: pd.DataFrame, evaluation: str,
                    options: BacktestOptions, rule: str = "crossing") -> Dict[int, Dict[str, object]]:
    """Score ``signal`` (on a subset of the trading days of ``price``) and the baselines
    for every horizon under the alarm ``rule``:
    ``{horizon: {keys..., "threshold", "baselines": {name: keys}}}``.

    The random baseline draws as many alarm days as the signal raised; under the
    ``above`` rule they warn only on their own days (the rate is the signal's)."""
    options.check()
    dates = price.index
    pos = dates.get_indexer(signal.index)
    if np.any(pos < 0):
        raise InputError("signal dates must be trading days of the price series")
    crash_pos = dates.get_indexer(pd.DatetimeIndex(crashes["peak_date"])) if len(crashes) else np.array([], int)
    first, last = int(pos[0]), int(pos[-1])
    base = baseline_signals(price, signal.index)
    out = {}
    for h in options.horizons:
        sc, ths, start = evaluate_signal(pos, signal.to_numpy(float), crash_pos, int(h), first, last, evaluation,
                                         options, rule)
        d = _score_dict(sc, dates)
        fin = ths[np.isfinite(ths)]
        d["threshold"] = float(fin[-1]) if fin.size else float("nan")
        d["scored_from"] = str(dates[start].date())
        bl = {}
        rng = {"gen": np.random.default_rng(np.random.SeedSequence([int(options.seed), int(h)])),
               "n": int(options.n_random)}
        bl["random"] = _random_baseline(sc, pos, crash_pos, int(h), start, last, rng)
        for name, s in base.items():
            bsc, bth, _ = evaluate_signal(pos, s.to_numpy(float), crash_pos, int(h), first, last, evaluation, options,
                                          rule)
            bd = _score_dict(bsc, dates)
            fin = bth[np.isfinite(bth)]
            bd["threshold"] = float(fin[-1]) if fin.size else float("nan")
            bl[name] = bd
        d["baselines"] = bl
        out[int(h)] = d
    return out


def label_crashes(price: pd.Series, crashes: pd.DataFrame, days: int = RUN_UP_DAYS) -> pd.Series:
    """The type of each crash (:data:`CRASH_TYPES`, :data:`RUN_UP_CRITERION`): a
    ``run_up_top`` when its peak close is the highest of the ``days`` trading days up to
    and including the peak (fewer at the start of the data), else a ``mid_drawdown``
    fall (the second leg of a decline, which a positive-bubble indicator is not meant to
    see)."""
    if int(days) < 1:
        raise InputError(f"days must be a positive number of trading days, got {days}")
    hi = price.rolling(int(days), min_periods=1).max()
    out = []
    for d in crashes["peak_date"]:
        d = pd.Timestamp(d)
        out.append("run_up_top" if float(price.loc[d]) >= float(hi.loc[d]) else "mid_drawdown")
    return pd.Series(out, index=crashes.index, name="type", dtype=object)


def crash_list(price: pd.Series, rule: CrashRule) -> Tuple[pd.DataFrame, List[Dict[str, object]]]:
    """The crashes (with their ``type``, :func:`label_crashes`) and their JSON form (peak
    dates, depths and types)."""
    c = find_daily_crashes(price, rule)
    c = c.assign(type=label_crashes(price, c)) if len(c) else c.assign(type=pd.Series([], dtype=object))
    return c, [{"peak_date": str(r.peak_date.date()), "depth": float(r.depth), "type": r.type}
               for r in c.itertuples()]


def _scores(price, signal, crashes, evaluation, opts, rule) -> Dict[str, object]:
    """The current keys of the backtest JSON for one crash set and alarm rule."""
    res = backtest_signal(price, signal, crashes, evaluation, opts, rule)
    by_h = {}
    for h, d in res.items():
        by_h[str(h)] = {**{k: d[k] for k in SCORE_KEYS}, "evaluation": evaluation, "threshold": d["threshold"],
                        "scored_from": d["scored_from"], "crashes_scored": d["crashes_scored"],
                        "crashes_detected": d["crashes_detected"], "baselines": d["baselines"]}
    top = dict(by_h[str(opts.horizons[0])])
    return {**{k: top[k] for k in SCORE_KEYS}, "evaluation": evaluation, "baselines": top["baselines"],
            "horizon": int(opts.horizons[0]), "threshold": top["threshold"], "alarm_rule": rule,
            "crashes_scored": top["crashes_scored"], "crashes_detected": top["crashes_detected"], "by_horizon": by_h}


def _by_type(price, signal, crashes, evaluation, opts, rule) -> Dict[str, object]:
    return {t: _scores(price, signal, crashes[crashes["type"] == t], evaluation, opts, rule) for t in CRASH_TYPES}


def fit_edge_counts(fits: pd.DataFrame) -> Dict[str, object]:
    """How many fits (and qualified fits) sit on the edge of the search box."""
    none = pd.Series(False, index=fits.index)
    edge = fits["on_edge"].astype(bool) if "on_edge" in fits else none
    q = fits["qualified"].astype(bool) if "qualified" in fits else none
    return {"qualified_on_search_edge": int((edge & q).sum()), "qualified_fits": int(q.sum()),
            "share_on_search_edge": float(edge.mean()) if len(fits) else float("nan"),
            "share_qualified_on_search_edge": float((edge & q).sum() / q.sum()) if q.any() else float("nan")}


def run_backtest(series: pd.Series, start=None, end=None, indicator_options=None,
                 options: Optional[BacktestOptions] = None, evaluation: str = "walk-forward",
                 indicator=None, breakdown: bool = True, **run) -> Dict[str, object]:
    """The LPPLS backtest: the DS LPPLS confidence (positive bubbles) over
    ``[start, end]`` (:func:`~toolbox.markets.lppl.scale.multiscale_indicator`, ``run``
    passes ``out``, ``resume``, ``workers``, ``scheduler``, ``progress``), scored for every
    horizon beside the baselines.

    Returns the JSON object: ``crashes``, ``alarms``, ``hit_rate``, ``precision``,
    ``false_alarms_per_year``, ``auroc``, ``lead_time_days_median``, ``evaluation``,
    ``baselines``, ``fits``, ``seconds`` for the first horizon, with ``horizon``,
    ``threshold`` and ``by_horizon`` (the same keys for every horizon), all under the
    ``crossing`` alarm rule on every crash; ``by_crash_type`` (``run_up_top``,
    ``mid_drawdown``: the same keys on each set of crashes, :func:`label_crashes`);
    ``by_alarm_rule`` (``crossing``, ``above``: the same keys with their own
    ``by_crash_type``); ``alarm_rule`` in each; ``filter`` (the preset) and the
    search-edge counts of :func:`fit_edge_counts`. ``breakdown=False`` leaves out the
    other rule and the crash sets (``by_crash_type`` and ``by_alarm_rule`` then hold only
    the crossing rule on every crash).
    """
    from toolbox.markets.lppl.scale import multiscale_indicator

    opts = options or BacktestOptions()
    opts.check()
    if evaluation not in ("in-sample", "walk-forward"):
        raise InputError(f"evaluation must be 'in-sample' or 'walk-forward', got {evaluation!r}")
    ind = indicator if indicator is not None else multiscale_indicator(series, start, end, indicator_options, **run)
    tb = ind.table
    if len(tb) < 3:
        raise InputError(f"only {len(tb)} indicator days in the period: too few to score")
    price = series.loc[:tb.index[-1]]
    crashes, clist = crash_list(price, opts.crash)
    crashes_in = crashes[(crashes["peak_date"] > tb.index[0]) & (crashes["peak_date"] <= tb.index[-1])]
    sig = tb["pos_conf"]
    rules = {}
    for rule in (ALARM_RULES if breakdown else ALARM_RULES[:1]):
        rules[rule] = {**_scores(price, sig, crashes, evaluation, opts, rule),
                       "by_crash_type": _by_type(price, sig, crashes, evaluation, opts, rule) if breakdown else {}}
    top = rules["crossing"]
    eng = getattr(getattr(ind, "options", None), "engine", None)
    return {
        "crashes": [c for c in clist if tb.index[0] < pd.Timestamp(c["peak_date"]) <= tb.index[-1]],
        **{k: top[k] for k in SCORE_KEYS}, "evaluation": evaluation, "baselines": top["baselines"],
        "fits": int(len(ind.fits)), "seconds": float(ind.seconds),
        "horizon": int(opts.horizons[0]), "threshold": top["threshold"], "crash_definition": opts.crash.describe(),
        "n_crashes": int(len(crashes_in)), "first_day": str(tb.index[0].date()), "last_day": str(tb.index[-1].date()),
        "by_horizon": top["by_horizon"], "alarm_rule": "crossing",
        "filter": eng.filters.name if eng is not None else None,
        "search_box": eng.bounds.describe() if eng is not None else None,
        **fit_edge_counts(ind.fits),
        "crash_types": {"criterion": RUN_UP_CRITERION,
                        **{t: int((crashes_in["type"] == t).sum()) for t in CRASH_TYPES}},
        "by_crash_type": top["by_crash_type"], "by_alarm_rule": rules,
    }


def monthly_lppl_indicator(table: pd.DataFrame) -> pd.Series:
    """The positive-bubble confidence as a monthly EWS series: each month's highest value
    over the end dates computed in it (every value uses only closes up to its day)."""
    s = table["pos_conf"].astype(float)
    m = s.groupby(s.index.to_period("M")).max()
    m.name = "lppl_pos_conf"
    return m


def lppl_indicator_spec():
    """The EWS indicator spec of :func:`monthly_lppl_indicator` (signal above a KLR
    percentile threshold)."""
    from toolbox.markets.ews import IndicatorSpec

    return IndicatorSpec(name="lppls_confidence", column="lppl_pos_conf", direction="above", rule="klr",
                         label="LPPLS positive-bubble confidence", units="share of fits",
                         note="DS LPPLS confidence of the S&P 500, month's highest value")
