"""Flight mechanics on any :mod:`models` aircraft: :mod:`~toolbox.flight.trim` (operating
points by IPOPT), :mod:`~toolbox.flight.linearize` (python-control ``StateSpace`` and modes),
:mod:`~toolbox.flight.simulate` (compiled RK4 and CVODES runs, input schedules) and
:mod:`~toolbox.flight.envelope` (trim and modes over a grid of flight conditions).

Import from the stage modules, e.g. ``from toolbox.flight.trim import trim``.
"""
