"""Fault detection and isolation: :mod:`~toolbox.fdi.faults` (fault codes and types),
:mod:`~toolbox.fdi.residuals` (the F-16 plant and residual generators),
:mod:`~toolbox.fdi.kalman` (steady-state Kalman innovations), :mod:`~toolbox.fdi.detection`
(chi-square and CUSUM tests), :mod:`~toolbox.fdi.isolation` (residual signatures and their
pseudo-inverse), :mod:`~toolbox.fdi.campaign` (model-independent Monte Carlo harness and
summaries) and :mod:`~toolbox.fdi.pipeline` (F-16 calibration and campaigns).

Import from the stage modules, e.g. ``from toolbox.fdi.pipeline import FDIConfig, calibrate,
run_fdi_campaign`` and ``from toolbox.fdi.campaign import make_specs, detection_summary``.
"""
