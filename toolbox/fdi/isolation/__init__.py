"""Isolation and identification: residual characteristics and the source's signature
pseudo-inverse (:mod:`~toolbox.fdi.isolation.signatures`), least-squares identification of
input offsets (:mod:`~toolbox.fdi.isolation.identification`) and model-based hypothesis fits
through the nonlinear model (:mod:`~toolbox.fdi.isolation.hypotheses`,
:mod:`~toolbox.fdi.isolation.hypothesis_fit`)."""
