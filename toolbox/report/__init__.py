"""Study reports and the reproduction: :mod:`~toolbox.report.document` (the blocks a study
writes: text, tables, figures, differences from the source) and
:mod:`~toolbox.report.reproduce` (run every study and benchmark, write report.md and
report.html).
"""
