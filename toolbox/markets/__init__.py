"""Market crashes: :mod:`~toolbox.markets.data` (shipped index histories and user CSVs),
:mod:`~toolbox.markets.macro` (the monthly US indicator panel), :mod:`~toolbox.markets.lppl`
(LPPL crash-time fits, the LPPLS confidence indicator at scale and its backtest),
:mod:`~toolbox.markets.crashes` (crashes of a daily series: drawdowns, epsilon-drawdowns)
and :mod:`~toolbox.markets.ews` (the early warning system: crashes, signals, weights,
evaluation).

Import from the stage modules, e.g. ``from toolbox.markets.lppl import fit_lppls``.
"""
