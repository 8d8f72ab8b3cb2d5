"""
Fly the flight test range and read a flight
===========================================

The range flies a *true aircraft* that differs from the designer's model under the
flight control system, through pilot manoeuvres, turbulence and wind, with sensors that
have noise, bias and delay, and fails the way aircraft fail. A flight is described by a
scenario (a TOML file; see :doc:`/scenarios`); the shipped ones are found by name.
"""
# %%
# A shipped scenario
# ------------------
from toolbox.flight.scenario import load_scenario, shipped_scenarios

print("shipped:", ", ".join(p.stem for p in shipped_scenarios()))
cfg, seed = load_scenario("elevator_jam")
print(cfg.name, "-", cfg.vt_fps, "ft/s at", cfg.alt_ft, "ft for", cfg.duration_s, "s")
print("failures:", cfg.actuator_failures)

# %%
# One flight
# ----------
# ``fly`` returns a ``RangeResult``; ``to_pandas()`` gives one row per sample with the
# truth, the sensors' outputs, the FCS's commands and the failure flags, ``plot()`` the
# figure below. The same on the command line:
# ``faultcast fly elevator_jam --plot run.png``.
from toolbox.flight.range import fly

run = fly(cfg, seed=seed)
df = run.to_pandas()
print(df.shape[0], "samples; a few columns:")
print(df.filter(regex="^(alt_ft|vt_fps|elevator|q_)").iloc[::500].round(2).to_string())
fig = run.plot()

# %%
# Changing a scenario
# -------------------
# A ``RangeConfig`` is a frozen dataclass: ``dataclasses.replace`` makes a variant, here
# the same flight in severe turbulence without the failure.
from dataclasses import replace
from toolbox.flight.turbulence import Turbulence

calm = replace(cfg, actuator_failures=(), turbulence=Turbulence(severity="severe"))
df2 = fly(calm, seed=seed).to_pandas()
print("nz standard deviation, moderate vs severe turbulence:",
      round(float(df["nz_g"].std()), 3) if "nz_g" in df else None,
      round(float(df2["nz_g"].std()), 3) if "nz_g" in df2 else None)
