"""The source's pipeline (ch. 3-4): fault codes and types (:mod:`~toolbox.fdi.thesis.faults`),
the model-independent Monte Carlo harness (:mod:`~toolbox.fdi.thesis.campaign`) and its
summaries (:mod:`~toolbox.fdi.thesis.summaries`), a synthetic linear example for it
(:mod:`~toolbox.fdi.thesis.synthetic`), the F-16 calibration and campaigns
(:mod:`~toolbox.fdi.thesis.pipeline`) and its residual generators flown on the range
(:mod:`~toolbox.fdi.thesis.range_runs`)."""
