"""Flight mechanics on any :mod:`models` aircraft: :mod:`~toolbox.flight.trim` (operating
points by IPOPT), :mod:`~toolbox.flight.linearize` (python-control ``StateSpace`` and modes),
:mod:`~toolbox.flight.simulate` (compiled RK4 and CVODES runs, input schedules) and
:mod:`~toolbox.flight.envelope` (trim and modes over a grid of flight conditions).

The flight test range: :mod:`~toolbox.flight.control` (gain-scheduled FCS and its loop
analysis), :mod:`~toolbox.flight.truth` (the true aircraft: wind, uncertainty),
:mod:`~toolbox.flight.turbulence`, :mod:`~toolbox.flight.sensors`,
:mod:`~toolbox.flight.failures`, :mod:`~toolbox.flight.manoeuvres`,
:mod:`~toolbox.flight.closed_loop` (the compiled loop), :mod:`~toolbox.flight.range`
(``fly``, ``simulate_scenario_batch``) and :mod:`~toolbox.flight.scenario` (TOML).

Import from the stage modules, e.g. ``from toolbox.flight.trim import trim``.
"""
