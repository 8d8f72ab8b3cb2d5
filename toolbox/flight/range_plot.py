"""The figure of a range run (:meth:`toolbox.flight.range.RangeResult.plot`)."""
from __future__ import annotations

import numpy as np

from toolbox.flight.failures import SURFACES

_COLORS = {"elevator": "tab:blue", "aileron": "tab:orange", "rudder": "tab:green"}


def _shade(ax, t, flags, color="tab:red"):
    on = flags > 0
    if not on.any():
        return
    edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a], t[min(b, t.size - 1)], color=color, alpha=0.12, lw=0)


def plot_result(res, path=None):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    df = res.to_pandas()
    t = df.index.to_numpy()
    fig, axes = plt.subplots(6, 1, figsize=(8, 11), sharex=True)
    any_fault = (df[[f"fault_{s}" for s in SURFACES]].to_numpy().max(axis=1)
                 + df[[c for c in df.columns if c.startswith("fault_meas_")]].to_numpy().max(axis=1))
    for a in axes:
        _shade(a, t, any_fault)
        a.grid(alpha=0.3)
    a = axes[0]
    a.plot(t, df["alt_ft"], label="altitude")
    a.plot(t, df["pilot_alt_ft"], "k--", lw=0.8, label="reference")
    a.set_ylabel("altitude (ft)")
    a.legend(fontsize=7, loc="best")
    a = axes[1]
    a.plot(t, df["vt_fps"], label="airspeed (true)")
    a.plot(t, df["meas_vt_fps"], lw=0.6, alpha=0.7, label="measured")
    a.plot(t, df["pilot_vt_fps"], "k--", lw=0.8, label="reference")
    a.set_ylabel("airspeed (ft/s)")
    a.legend(fontsize=7, loc="best")
    a = axes[2]
    for c, lab in (("phi_deg", "bank"), ("theta_deg", "pitch"), ("alpha_deg", "alpha"),
                   ("beta_deg", "beta")):
        a.plot(t, df[c], lw=1, label=lab)
    a.set_ylabel("angles (deg)")
    a.legend(fontsize=7, ncol=4, loc="best")
    a = axes[3]
    for c, lab in (("p_dps", "p"), ("q_dps", "q"), ("r_dps", "r")):
        a.plot(t, df[c], lw=1, label=lab)
    a.set_ylabel("body rates (deg/s)")
    a.legend(fontsize=7, ncol=3, loc="best")
    a = axes[4]
    for s in SURFACES:
        a.plot(t, df[f"{s}_pos_deg"], color=_COLORS[s], lw=1.2, label=f"{s} position")
        a.plot(t, df[f"cmd_{s}_deg"], color=_COLORS[s], lw=0.7, ls=":", label=f"{s} command")
    a.set_ylabel("surfaces (deg)")
    a.legend(fontsize=6, ncol=3, loc="best")
    a = axes[5]
    for c, lab in (("air_u_fps", "u"), ("air_v_fps", "v"), ("air_w_fps", "w")):
        a.plot(t, df[c], lw=0.8, label=f"air {lab}")
    a.set_ylabel("air velocity,\nbody (ft/s)")
    a.set_xlabel("time (s)")
    a.legend(fontsize=7, ncol=3, loc="best")
    cfg = res.config
    faults = [f"{f.kind} {'+'.join(f.surfaces)} at {f.onset_s:g} s" for f in cfg.actuator_failures]
    faults += [f"{f.kind} {f.signal} at {f.onset_s:g} s" for f in cfg.sensor_failures]
    title = (f"{cfg.name}: {cfg.aero} aircraft, {cfg.vt_fps:g} ft/s at {cfg.alt_ft:g} ft, "
             f"turbulence {cfg.turbulence.severity}, seed {res.seed}")
    if faults:
        title += "\nfailures (shaded): " + "; ".join(faults)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    if path is not None:
        from toolbox.output import write_figure

        write_figure(fig, path, dpi=110)
    return fig
