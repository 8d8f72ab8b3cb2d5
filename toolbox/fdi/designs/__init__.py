"""The designs the benchmark ships, one module each, every one implementing the contract
of :mod:`toolbox.fdi.benchmark.design`: the baselines ``thesis``, ``kalman`` and ``ekf``
(:mod:`~toolbox.fdi.designs.baselines`), the actuator ``monitor``
(:mod:`~toolbox.fdi.designs.monitor`, its parts in :mod:`toolbox.fdi.monitor`) and the
augmented Kalman filter ``augmented_kf`` (:mod:`~toolbox.fdi.designs.augmented_kf`, its parts
in :mod:`toolbox.fdi.augmented`). They are named in
:data:`toolbox.fdi.benchmark.design.DESIGNS`."""
