"""The parts of the ``monitor`` design (:mod:`toolbox.fdi.designs.monitor`): surface
positions against a replica of the commanded actuator with a GLR at a per-hour budget
(:mod:`~toolbox.fdi.monitor.residual`), the per-run estimate of what the stated tolerances
leave unknown (:mod:`~toolbox.fdi.monitor.nuisance`), failure laws fitted through the
replica (:mod:`~toolbox.fdi.monitor.isolation`) and loss of effectiveness from the angular
rates (:mod:`~toolbox.fdi.monitor.loe`)."""
