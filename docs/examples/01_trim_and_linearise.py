"""
Trim and linearise across the envelope
======================================

The F-16's equations are written once in CasADi; trim is an IPOPT solve on them, and the
linearisation is their exact Jacobian returned as a python-control ``StateSpace`` with
named states, inputs and outputs.
"""
# %%
# One operating point
# -------------------
# ``trim`` returns an ``OperatingPoint`` that unpacks as the state and the controls.
from toolbox.flight.trim import trim
from toolbox.flight.linearize import linearize, longitudinal, modes

op = trim(500.0, 15000.0)                       # 500 ft/s, 15,000 ft, wings level
x0, u0 = op
summary = op.summary()
for key in ("alpha_deg", "elevator_deg", "thrust_lbf", "qbar_psf", "mach"):
    print(f"{key:>13}: {summary[key]:.4f}")

# %%
# The linear model and its modes
# ------------------------------
sys = linearize(op)
print(sys.nstates, "states:", ", ".join(sys.state_labels))
print(modes(sys).round(3).to_string())

# %%
# Its longitudinal part is an ordinary python-control system: here the pitch-rate
# response to a one-degree elevator step, open loop (the phugoid shows after the short
# period).
import control
import matplotlib.pyplot as plt
import numpy as np

lon = longitudinal(sys)
t = np.linspace(0.0, 20.0, 801)
resp = control.forced_response(lon, t, np.vstack([np.zeros_like(t), np.ones_like(t)]))
q_row = list(lon.output_labels).index("q_out")
fig, ax = plt.subplots(figsize=(6, 3), layout="constrained")
ax.plot(t, np.degrees(resp.outputs[q_row]))
ax.set(xlabel="time (s)", ylabel="pitch rate (deg/s)",
       title="pitch rate after a 1 deg elevator step (linear, open loop)")
ax.grid(True)

# %%
# A sweep over speed and altitude
# -------------------------------
# ``trim_envelope`` trims and linearises at every point of a grid and returns one row per
# point; points that cannot be trimmed say why.
from toolbox.flight.envelope import trim_envelope

env = trim_envelope(np.arange(350.0, 901.0, 50.0), [5000.0, 15000.0, 30000.0], progress=False)
print(env[["vt_fps", "alt_ft", "trimmed", "alpha_deg", "sp_wn_rad_s", "sp_zeta"]].head(8).to_string())

fig, ax = plt.subplots(1, 2, figsize=(9, 3.5), layout="constrained")
for alt, rows in env[env.trimmed].groupby("alt_ft"):
    ax[0].plot(rows.vt_fps, rows.sp_wn_rad_s, marker="o", label=f"{alt:,.0f} ft")
    ax[1].plot(rows.vt_fps, rows.alpha_deg, marker="o", label=f"{alt:,.0f} ft")
ax[0].set(xlabel="true airspeed (ft/s)", ylabel="short-period natural frequency (rad/s)")
ax[1].set(xlabel="true airspeed (ft/s)", ylabel="trim angle of attack (deg)")
ax[0].legend(title="altitude")
ax[0].grid(True); ax[1].grid(True)
