"""The figures of :mod:`studies.fdi_detection`: the open-loop residuals of a run, the
windowed chi-square statistic I(k), and the whiteness of both residual generators
(autocorrelation and whitened energy along the run)."""
from __future__ import annotations

import numpy as np

from studies.fdi_detection_runs import MAX_LAG, RESIDUALS
from toolbox.fdi.residuals.plant import RESIDUAL_OUTPUTS, RESIDUAL_UNITS


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _residual_figure(time_s, R, code, onset_s, det_time, band=2.0):
    plt = _plt()
    fig, axes = plt.subplots(2, 3, figsize=(12, 5.5), sharex=True)
    for j, ax in enumerate(axes.ravel()):
        ax.plot(time_s, R[:, j], lw=0.8, color="C0")
        if onset_s is not None:
            ax.axvline(onset_s, color="k", ls=":", lw=1, label="onset")
        if det_time is not None and np.isfinite(det_time):
            ax.axvline(det_time, color="r", ls="--", lw=1, label="alarm")
        if j == 0 and onset_s is None:
            ax.axhline(band, color="grey", ls="--", lw=0.8, label="+-2 deg (source)")
            ax.axhline(-band, color="grey", ls="--", lw=0.8)
        ax.set_title(f"{RESIDUAL_OUTPUTS[j]} residual", fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{RESIDUAL_OUTPUTS[j]} ({RESIDUAL_UNITS[j]})")
    axes[0, 0].legend(fontsize=7, loc="best")
    what = "no fault" if code == "none" else f"{code} lock-in-place from {onset_s:g} s"
    fig.suptitle(f"Open-loop residuals (plant minus model), {what}")
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.09, top=0.9, hspace=0.3, wspace=0.3)
    return fig


def _ik_figure(time_s, stats_, threshold):
    """stats_: {(case, residual): I(k)}; 2 x 2 panels, log scale."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for i, case in enumerate(("no fault", "F1 (elevator) from 5 s")):
        for j, res in enumerate(RESIDUALS):
            ax = axes[i, j]
            s = stats_[(case, res)]
            ax.semilogy(time_s, np.where(np.isfinite(s), s, np.nan), lw=0.8)
            ax.axhline(threshold, color="r", ls="--", lw=1, label=f"threshold {threshold:.1f}")
            ax.set_title(f"{case}, {res} residual", fontsize=9)
            ax.set_xlabel("time (s)")
            ax.set_ylabel("I(k) (-)")
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Windowed chi-square statistic I(k), 5 samples x 6 outputs = 30 dof")
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.09, top=0.9, hspace=0.3, wspace=0.2)
    return fig


def _acf_figure(agg, q_time):
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    lags = np.arange(MAX_LAG + 1) * 0.1
    for res, ls in zip(RESIDUALS, ("-", "--")):
        for j in range(6):
            axes[0 if res == "open-loop" else 1].plot(lags, agg[res]["ac"][:, j], ls, lw=1,
                                                      label=RESIDUAL_OUTPUTS[j])
    for k, res in enumerate(RESIDUALS):
        axes[k].axhline(0, color="k", lw=0.5)
        axes[k].set_title(f"autocorrelation, {res} residual (whitened)", fontsize=9)
        axes[k].set_xlabel("lag (s)")
        axes[k].set_ylabel("autocorrelation (-)")
        axes[k].legend(fontsize=7, ncol=2)
    for res in RESIDUALS:
        axes[2].plot(q_time, agg[res]["q_mean"] / 6.0, lw=1, label=res)
    axes[2].axhline(1.0, color="k", ls=":", lw=1, label="white with covariance V")
    axes[2].set_title("mean whitened energy per output vs time", fontsize=9)
    axes[2].set_xlabel("time (s)")
    axes[2].set_ylabel("E[R' V^-1 R] / 6 (-)")
    axes[2].legend(fontsize=7)
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.14, top=0.9, wspace=0.25)
    return fig
