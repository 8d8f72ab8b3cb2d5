"""Early warning system for stock-market crashes: the signals approach (source ch. 6).

Stages: :mod:`.panel` (crash months from the monthly price, panel access),
:mod:`.signals` (indicator specs, value and KLR thresholds, signal-grid metrics, the US
indicator set), :mod:`.weights` (the composite index and its weights, including the LP
optimisation), :mod:`.evaluation` (in-sample and walk-forward runs and their results).

Public API: ``run_ews(panel, specs, start, end, EWSOptions(...))`` returning an
``EWSResult``; the pieces it is made of are re-exported below.
"""
from toolbox.markets.ews.panel import (CRASH_KINDS, DIRECTIONS, EVALUATIONS, RULES, WEIGHTINGS, CrashDefinition,
                                      Crashes, check_period, crash_ahead, crash_flags, episode_onsets, find_crashes,
                                      shade_months, specs_with_data)
from toolbox.markets.ews.signals import (FittedIndicator, GridMetrics, IndicatorSpec, KOfNSpec, Spec, Threshold, auroc,
                                        crashes_detected, fit_indicator, fit_klr_threshold, grid_metrics,
                                        us_indicator_specs, with_klr_thresholds)
from toolbox.markets.ews.weights import CompositeOptions, composite_index, fit_weights, optimise_weights
from toolbox.markets.ews.evaluation import CompositeResult, EWSOptions, EWSResult, IndicatorResult, run_ews

__all__ = [
    "CRASH_KINDS", "DIRECTIONS", "EVALUATIONS", "RULES", "WEIGHTINGS", "CrashDefinition", "Crashes", "check_period",
    "crash_ahead", "crash_flags", "episode_onsets", "find_crashes", "shade_months", "specs_with_data",
    "FittedIndicator", "GridMetrics", "IndicatorSpec", "KOfNSpec", "Spec", "Threshold", "auroc", "crashes_detected",
    "fit_indicator", "fit_klr_threshold", "grid_metrics", "us_indicator_specs", "with_klr_thresholds",
    "CompositeOptions", "composite_index", "fit_weights", "optimise_weights", "CompositeResult", "EWSOptions",
    "EWSResult", "IndicatorResult", "run_ews",
]
