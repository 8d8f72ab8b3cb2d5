"""
The thesis's fault detection and isolation
==========================================

The source's method on its own terms: the trimmed F-16 flown open loop with noise,
actuator lock-in-place faults on the elevator (F1), aileron (F2), rudder (F3) and their
combinations, residuals against the nominal model, a windowed chi-square test for
detection and the residual-signature pseudo-inverse for isolation. ``calibrate`` flies
the fault-free and training runs once (noise covariance, thresholds, signatures); a
campaign then flies runs with seeds of their own.
"""
# %%
# Calibrate, then fly a small campaign
# ------------------------------------
import os
from toolbox.fdi.thesis.campaign import fault_free_specs, make_specs
from toolbox.fdi.thesis.pipeline import FDIConfig, calibrate, detect_residuals, plant_for, run_fdi_campaign, simulate_runs
from toolbox.fdi.thesis.summaries import confusion_matrix, detection_summary

quick = os.environ.get("DOCS_QUICK") == "1"
cfg = FDIConfig(vt_fps=500.0, alt_ft=15000.0)
cal = calibrate(cfg, progress=False)
specs = make_specs(seed=1, n_runs=3 if quick else 10, fault_codes=["F1", "F2", "F3", "F4"],
                   onsets_s=(5.0,), residual="kalman")
runs = run_fdi_campaign(cfg, cal, specs, progress=False, workers=1)
print(detection_summary(runs).round(3).to_string())

# %%
# Which code was isolated for which fault (rows: the true code)
print(confusion_matrix(runs).to_string())

# %%
# The detection statistic
# -----------------------
# ``detect_residuals`` applies the configuration's test to any residual: the windowed
# chi-square statistic I(k) of Kalman innovations, fault free and with the elevator
# locked from 5 s, against the threshold for a false-alarm probability of 0.001.
import matplotlib.pyplot as plt
import numpy as np

pair = fault_free_specs(seed=2, n_runs=1) + make_specs(seed=2, n_runs=1, fault_codes=["F1"], onsets_s=(5.0,))
Y, _, _ = simulate_runs(cfg, pair)
innovations = plant_for(cfg).innovations(Y).innovations
fig, ax = plt.subplots(1, 2, figsize=(9, 3), sharey=True, layout="constrained")
for k, (title, r) in enumerate(zip(("fault free", "elevator locked at 5 s"), innovations)):
    det = detect_residuals(cfg, r, cal.V("kalman"))
    t = det.t0_s + det.dt_s * np.arange(det.statistic.size)
    ax[k].semilogy(t, det.statistic, lw=1)
    ax[k].axhline(det.threshold, color="k", ls="--", lw=1, label=f"threshold {det.threshold:.1f}")
    ax[k].set(title=title, xlabel="time (s)")
ax[0].set_ylabel("I(k), chi-square, %d dof" % det.dof)
ax[0].legend()
