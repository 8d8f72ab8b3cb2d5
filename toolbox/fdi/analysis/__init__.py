"""Design before simulating: detectability, isolability and sensor placement at one flight
condition (:mod:`~toolbox.fdi.analysis.diagnosability`) and the minimum detectable faults of
the Kalman-innovation chi-square test (:mod:`~toolbox.fdi.analysis.mdf`)."""
