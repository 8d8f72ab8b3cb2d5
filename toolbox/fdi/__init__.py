"""Fault detection and isolation, one subpackage per role.

* :mod:`toolbox.fdi.residuals` - residual generators: the source's F-16 plant and its
  open-loop residuals, steady-state Kalman innovations, the extended Kalman filter,
  fault-decoupling parity banks;
* :mod:`toolbox.fdi.decision` - decision rules: the windowed chi-square test, CUSUM, GLR,
  thresholds from false alarms per flight hour;
* :mod:`toolbox.fdi.isolation` - isolation and identification: the signature
  pseudo-inverse, least-squares identification, hypothesis fits through the model;
* :mod:`toolbox.fdi.analysis` - design before simulating: detectability, isolability,
  sensor placement, minimum detectable faults;
* :mod:`toolbox.fdi.benchmark` - the scoreboard on the flight test range and the design
  contract (:mod:`~toolbox.fdi.benchmark.knowledge`, :mod:`~toolbox.fdi.benchmark.design`);
* :mod:`toolbox.fdi.designs` - the shipped designs, one module each; the parts of the larger
  ones in :mod:`toolbox.fdi.monitor` and :mod:`toolbox.fdi.augmented`;
* :mod:`toolbox.fdi.thesis` - the source's pipeline: fault codes, the Monte Carlo harness,
  its summaries, the F-16 calibration and campaigns.

Import from the stage modules, e.g. ``from toolbox.fdi.thesis.pipeline import FDIConfig,
calibrate, run_fdi_campaign`` and ``from toolbox.fdi.thesis.campaign import make_specs``.
"""
