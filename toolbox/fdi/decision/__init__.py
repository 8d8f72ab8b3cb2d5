"""Decision rules on residuals: the windowed chi-square test and the chi-square CUSUM
(:mod:`~toolbox.fdi.decision.detection`), thresholds stated as false alarms per flight hour
for chi-square, CUSUM and GLR (:mod:`~toolbox.fdi.decision.rules`) and the sliding-window
sums both use (:mod:`~toolbox.fdi.decision.windows`)."""
