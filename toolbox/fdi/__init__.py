"""Fault detection and isolation: :mod:`~toolbox.fdi.faults` (fault codes and types),
:mod:`~toolbox.fdi.residuals` (the F-16 plant and residual generators),
:mod:`~toolbox.fdi.kalman` (steady-state Kalman innovations), :mod:`~toolbox.fdi.detection`
(chi-square and CUSUM tests), :mod:`~toolbox.fdi.isolation` (residual signatures and their
pseudo-inverse), :mod:`~toolbox.fdi.campaign` (model-independent Monte Carlo harness and
summaries) and :mod:`~toolbox.fdi.pipeline` (F-16 calibration and campaigns).

Design before simulating: :mod:`~toolbox.fdi.analysis` (detectability, isolability, sensor
placement), :mod:`~toolbox.fdi.mdf` (minimum detectable faults), :mod:`~toolbox.fdi.decision`
(thresholds from false alarms per hour for chi2 / CUSUM / GLR), :mod:`~toolbox.fdi.ekf`
(extended Kalman filter on the nonlinear model) and :mod:`~toolbox.fdi.decoupling`
(fault-decoupling parity residual banks).

On the range: :mod:`~toolbox.fdi.monitor` (the ``monitor`` benchmark design), built from
:mod:`~toolbox.fdi.monitor_residual` (surface positions against an exact replica of the
commanded actuator, GLR at a per-hour budget), :mod:`~toolbox.fdi.monitor_isolation`
(failure laws fitted through the replica, BIC) and :mod:`~toolbox.fdi.monitor_loe`
(loss of effectiveness from the angular rates).

Import from the stage modules, e.g. ``from toolbox.fdi.pipeline import FDIConfig, calibrate,
run_fdi_campaign`` and ``from toolbox.fdi.campaign import make_specs, detection_summary``.
"""
