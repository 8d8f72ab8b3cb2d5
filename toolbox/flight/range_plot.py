"""The figure of a range run (:meth:`toolbox.flight.range.RangeResult.plot`), and the
traces of a sensor failure (the signal as the sensor reads it beside the truth,
:func:`sensor_traces`, :func:`plot_sensor_traces`)."""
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


def _true_column(signal: str) -> str:
    from toolbox.flight.sensors import DISPLAY_UNITS

    if signal in SURFACES:
        return f"{signal}_pos_deg"
    suffix = {"deg/s": "dps", "deg": "deg", "ft/s": "fps", "ft": "ft", "g": "g"}
    return f"{signal}_{suffix[DISPLAY_UNITS[signal]]}"


def sensor_traces(res, signal: str):
    """One signal of a range run at its sensor's update instants: ``true`` (the aircraft's,
    display units), ``measured`` (what the FCS saw) and ``fault`` (the failure flag), as a
    DataFrame indexed by time (s)."""
    from toolbox.errors import InputError
    from toolbox.flight.control import MEAS_NAMES
    from toolbox.flight.sensors import DISPLAY_UNITS

    if signal not in MEAS_NAMES:
        raise InputError(f"unknown measured signal {signal!r}; choose from {', '.join(MEAS_NAMES)}")
    df = res.to_pandas()
    suffix = {"deg/s": "dps", "deg": "deg", "ft/s": "fps", "ft": "ft", "g": "g"}
    meas = df[f"meas_{signal}_{suffix[DISPLAY_UNITS[signal]]}"]
    per = int(res.config.sensors.period_steps(res.config.dt_s)[MEAS_NAMES.index(signal)])
    out = df[[_true_column(signal)]].rename(columns={_true_column(signal): "true"})
    out["measured"] = meas
    out["fault"] = df[f"fault_meas_{signal}"]
    out = out.iloc[::per]
    out.attrs["unit"] = DISPLAY_UNITS[signal]
    out.attrs["signal"] = signal
    return out


def plot_sensor_traces(cases, path=None, ncols: int = 3):
    """A grid of sensor failures: each case ``(title, traces)`` (:func:`sensor_traces`)
    plots the measured signal against the truth, the failure shaded; saved to ``path``
    if given; returns the figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    cases = list(cases)
    ncols = max(1, min(int(ncols), len(cases)))
    nrows = -(-len(cases) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 2.8 * nrows), squeeze=False)
    for ax in axes.ravel()[len(cases):]:
        ax.set_visible(False)
    for ax, (title, tr) in zip(axes.ravel(), cases):
        t = tr.index.to_numpy()
        _shade(ax, t, tr["fault"].to_numpy())
        ax.plot(t, tr["true"], "k", lw=1.0, label="true")
        ax.plot(t, tr["measured"], color="tab:red", lw=0.8, alpha=0.8, label="measured")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{tr.attrs.get('signal', '')} ({tr.attrs.get('unit', '')})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle("sensor failures on the range (failure shaded)", fontsize=10)
    fig.tight_layout()
    if path is not None:
        from toolbox.output import write_figure

        try:
            write_figure(fig, path, dpi=100)
        finally:
            plt.close(fig)
    return fig
