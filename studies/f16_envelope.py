"""Trim-and-linearise sweep over the F-16 envelope (Vt 150..900 ft/s, h 0..40,000 ft; the slow end shows where trim fails):
maps of the trim controls and alpha, and of short-period, phugoid and Dutch-roll
frequency and damping, with the untrimmable region marked."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from toolbox.flight.envelope import trim_envelope
from toolbox.flight.linearize import linearize, modes
from toolbox.report.document import StudyReport, study_main
from toolbox.flight.simulate import Schedule, simulate
from toolbox.flight.trim import trim

TITLE = "F-16 trim and linearisation over the envelope"

MAPS = [
    ("alpha_deg", "trim angle of attack (deg)"),
    ("elevator_deg", "trim elevator (deg)"),
    ("thrust_lbf", "trim thrust (lbf)"),
    ("sp_wn_rad_s", "short-period frequency (rad/s)"),
    ("sp_zeta", "short-period damping (-)"),
    ("ph_wn_rad_s", "phugoid frequency (rad/s)"),
    ("ph_zeta", "phugoid damping (-)"),
    ("dr_wn_rad_s", "Dutch-roll frequency (rad/s)"),
    ("dr_zeta", "Dutch-roll damping (-)"),
]


def _maps_figure(df: pd.DataFrame):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vts = np.sort(df["vt_fps"].unique())
    alts = np.sort(df["alt_ft"].unique())
    fig, axes = plt.subplots(3, 3, figsize=(13, 10.5), sharex=True, sharey=True)
    bad = df.pivot(index="alt_ft", columns="vt_fps", values="trimmed").reindex(
        index=alts, columns=vts).to_numpy() == False  # noqa: E712
    for ax, (col, label) in zip(axes.ravel(), MAPS):
        if col in df:
            grid = df.pivot(index="alt_ft", columns="vt_fps", values=col).reindex(
                index=alts, columns=vts).to_numpy(float)
        else:
            grid = np.full((alts.size, vts.size), np.nan)
        mesh = ax.pcolormesh(vts, alts, np.ma.masked_invalid(grid), shading="nearest",
                             cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=label)
        yy, xx = np.nonzero(bad)
        ax.scatter(vts[xx], alts[yy], marker="x", color="red", s=25,
                   label="untrimmable" if ax is axes[0, 0] else None)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("true airspeed (ft/s)")
        ax.set_ylabel("altitude (ft)")
    axes[0, 0].legend(loc="lower right", fontsize=8)
    fig.suptitle("F-16 lo-fi trim envelope, wings level (x: cannot be trimmed)")
    fig.tight_layout()
    return fig


def run(out_dir: Path, quick: bool = False, progress=None) -> StudyReport:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    step_v, step_h = (100.0, 10000.0) if quick else (50.0, 5000.0)
    vts = np.arange(150.0 if quick else 150.0, 900.0 + 1e-9, step_v)
    alts = np.arange(0.0, 40000.0 + 1e-9, step_h)
    df = trim_envelope(vts, alts, progress=progress)
    df.to_csv(out_dir / "envelope.csv", index=False, float_format="%.8g")
    rep = StudyReport("f16_envelope", TITLE)
    n_bad = int((~df["trimmed"]).sum())
    rep.text(f"Wings-level trims of the source's model (thrust control, xcg 0.30) on a "
             f"{vts.size} x {alts.size} grid of speed and altitude; {n_bad} of {len(df)} "
             f"points cannot be trimmed, each for the limit named in `envelope.csv`. "
             f"Every converged trim has a state-derivative norm below "
             f"{df['xdot_norm'].max():.1e}. Blank cells in the short-period maps are "
             f"points where the short-period pair has split into two real roots (listed "
             f"as such by the modal summary), in the phugoid maps where the phugoid has.")
    import matplotlib.pyplot as plt

    fig = _maps_figure(df)
    rep.savefig("Trim controls and mode frequency and damping over the envelope; red "
                "crosses mark untrimmable points.", fig, out_dir, "envelope_maps.png")
    plt.close(fig)
    op = trim(500.0, 15000.0)
    run_ = simulate(op, 20.0, 0.01, inputs=Schedule.doublet(channel=1, amplitude=1.0,
                                                             start_s=1.0, width_s=1.0))
    frame = run_.to_pandas()
    frame.to_csv(out_dir / "doublet.csv", float_format="%.8g")
    fig = run_.plot(["elevator_deg", "alpha_deg", "q_dps", "theta_deg", "vt_fps", "alt_ft"])
    fig.suptitle("Elevator doublet (+-1 deg) from trim at 500 ft/s, 15,000 ft")
    fig.tight_layout()
    rep.savefig("Response to a 1 deg elevator doublet at the source's operating point "
                "(RK4, dt 0.01 s, actuators on): the short period settles within about "
                "5 s and leaves the lightly damped phugoid.", fig, out_dir, "doublet.png")
    plt.close(fig)
    m = modes(linearize(op))[["wn_rad_s", "zeta", "period_s", "time_constant_s"]]
    rep.table("Modes at the source's operating point (500 ft/s, 15,000 ft): natural "
              "frequency (rad/s), damping (-), period and time constant (s).", m)
    s = op.summary()
    ref = pd.DataFrame({
        "ours": [s["thrust_lbf"], s["elevator_deg"], s["alpha_deg"], s["mach"], s["qbar_psf"]],
        "reference (nlplant, REFERENCE.md)": [2120.6214, -2.4607, 4.4655, 0.47339, 187.319],
    }, index=pd.Index(["thrust (lbf)", "elevator (deg)", "alpha (deg)", "Mach", "qbar (psf)"],
                      name="trim at 500 ft/s, 15,000 ft"))
    rep.table("The source's operating point, ours beside the reference figures.", ref)
    if n_bad:
        reasons = df.loc[~df["trimmed"], ["vt_fps", "alt_ft", "reason"]].head(12)
        rep.table("Untrimmable points (first 12) and the binding limit.", reasons)
    return rep


def main(argv=None) -> int:
    return study_main(run, "python -m studies.f16_envelope", __doc__, argv)


if __name__ == "__main__":
    from toolbox.cli import guarded

    raise SystemExit(guarded(main))
