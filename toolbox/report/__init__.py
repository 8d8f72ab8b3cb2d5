"""Study reports and the reproduction. Public API: :mod:`~toolbox.report.document` (the
blocks a study returns: :class:`~toolbox.report.document.StudyReport` with text, tables,
figures, differences from the source) and :func:`toolbox.report.reproduce.reproduce`
(run every study and benchmark, write report.md and report.html). Inside, by stage:
``runner`` (running, outcomes), ``render`` and ``markup`` (Markdown by markdown-it-py,
HTML by jinja2 templates in ``templates/``), ``provenance``, ``interrupt`` (SIGINT/SIGTERM).
"""
