"""Residual generators: the source's F-16 plant and its open-loop residuals
(:mod:`~toolbox.fdi.residuals.plant`), steady-state Kalman innovations
(:mod:`~toolbox.fdi.residuals.kalman`), the extended Kalman filter on the nonlinear model
(:mod:`~toolbox.fdi.residuals.ekf`, batched in compiled code by
:mod:`~toolbox.fdi.residuals.ekf_batch`) and fault-decoupling parity banks
(:mod:`~toolbox.fdi.residuals.decoupling`)."""
