"""The FDI scoreboard on the flight test range (``faultcast fdi benchmark``).

:mod:`~toolbox.fdi.benchmark.design` is the contract between the benchmark and the designs
it compares: what a design sees of a batch of range runs (:class:`RunBatch`), what it says
about each run (:class:`Verdict`), the :class:`Design` base class and the registry of
design names (:data:`DESIGNS`, :func:`make_design`).
"""
