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

Stages: :mod:`.common` (time, window, box, filters, options), :mod:`.lppls` (the LPPLS
fit and its tc profile), :mod:`.thesis` (the source's method, :func:`fft_omega`,
:func:`fit`), :mod:`.indicator` (the confidence indicator), :mod:`.engine` (the batched
fit of many windows sharing an end date: screen, then :mod:`.polish` with the batched
bounded Newton method of :mod:`.newton`), :mod:`.scale` (the multi-scale DS LPPLS
confidence at every trading day: chunks, Parquet output, resume, workers or dask),
:mod:`.backtest` (alarms scored against crashes, baselines).

Public API: ``fit_lppls``, ``fit_thesis``, ``fit``, ``tc_profile``, ``confidence_indicator``
with their options and results (``LpplsOptions``, ``LpplsBounds``, ``Filters`` and the
named presets of ``filter_preset``/``FILTER_PRESETS`` with their search boxes ``search_box``,
``ThesisOptions``, ``IndicatorOptions``, ``LpplsFit``, ``ThesisFit``, ``TcProfile``,
``Indicator``), ``fft_omega``/``FftPeak``, ``prepare_window``/``Window`` and the time
conversions ``decimal_year``/``from_decimal_year``; at scale ``multiscale_indicator``
(``MultiScaleOptions``, ``EngineOptions``) and ``run_backtest`` (``BacktestOptions``).
"""
from toolbox.markets.lppl.common import (DAYS_PER_YEAR, DEFAULT_FILTER, FILTER_PRESETS, FILTER_SOURCES, WIDE_BOX,
                                        Filters, LpplsBounds, LpplsOptions, Window, decimal_year, filter_preset,
                                        from_decimal_year, prepare_window, search_box)
from toolbox.markets.lppl.lppls import LpplsFit, TcProfile, fit_lppls, tc_profile
from toolbox.markets.lppl.thesis import FftPeak, ThesisFit, ThesisOptions, fft_omega, fit, fit_thesis
from toolbox.markets.lppl.indicator import Indicator, IndicatorOptions, confidence_indicator
from toolbox.markets.lppl.engine import EngineOptions
from toolbox.markets.lppl.scale import MultiScaleIndicator, MultiScaleOptions, multiscale_indicator
from toolbox.markets.lppl.backtest import BacktestOptions, run_backtest

__all__ = [
    "DAYS_PER_YEAR", "decimal_year", "from_decimal_year", "Window", "prepare_window", "LpplsBounds", "LpplsOptions",
    "Filters", "filter_preset", "search_box", "FILTER_PRESETS", "FILTER_SOURCES", "DEFAULT_FILTER", "WIDE_BOX",
    "LpplsFit", "fit_lppls", "TcProfile", "tc_profile", "ThesisOptions", "ThesisFit", "fit_thesis",
    "fft_omega", "FftPeak", "fit", "IndicatorOptions", "Indicator", "confidence_indicator", "EngineOptions",
    "MultiScaleOptions", "MultiScaleIndicator", "multiscale_indicator", "BacktestOptions", "run_backtest",
]
