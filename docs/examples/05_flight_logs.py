"""
Calibrate a detector on flight logs
===================================

Recorded flights - from a simulator, a hardware-in-the-loop rig or a flight test - come in
one format (see :doc:`/flight_logs`): one row per sample, every column named with its
unit. A detector is calibrated on fault-free logs only and then run on any log. Here the
logs come from the flight test range itself (``faultcast fly SCENARIO --save run.csv``
writes the same format); the same calls take logs from anywhere.
"""
# %%
# Fault-free logs, and one with an elevator jam
# ---------------------------------------------
from dataclasses import replace

from toolbox.flight.range import fly
from toolbox.flight.scenario import load_scenario
from toolbox.flightlog import read_log
from toolbox.flightlog.convert import range_log_frame

cfg, seed = load_scenario("elevator_jam")
free_cfg = replace(cfg, actuator_failures=(), duration_s=20.0)
free_logs = [read_log(range_log_frame(fly(free_cfg, seed=100, index=i)), f"free-{i}") for i in range(4)]
jam_frame = range_log_frame(fly(cfg, seed=seed))
jam_log = read_log(jam_frame, "jam")
print(jam_frame.filter(regex="^(time_s|q_dps|elevator_cmd_deg|elevator_deg|fault_)").iloc[::800].to_string())

# %%
# Calibrate on the fault-free logs, detect on the jam
# ---------------------------------------------------
# A labelled faulted log handed to ``calibrate_logs`` is refused. The ``monitor`` design
# reads the surface positions; ``faultcast fdi calibrate --logs DIR --out CAL`` and
# ``faultcast fdi detect --log FILE --calibration CAL`` do the same from the command line.
from toolbox.flightlog.fdi import calibrate_logs, detect_log

cal = calibrate_logs(free_logs, design="monitor")
verdict, per_sample = detect_log(jam_log, cal)
print({k: verdict[k] for k in ("alarm_starts_s", "isolated", "estimate") if k in verdict})

# %%
# The jam as the log shows it, with the alarm
import matplotlib.pyplot as plt

fig, ax = plt.subplots(figsize=(8, 3), layout="constrained")
ax.plot(jam_frame["time_s"], jam_frame["elevator_cmd_deg"], label="elevator command")
ax.plot(jam_frame["time_s"], jam_frame["elevator_deg"], label="elevator position (measured)")
for t in verdict.get("alarm_starts_s", ())[:1]:
    ax.axvline(t, color="tab:red", ls="--", label=f"alarm at {t:.2f} s")
ax.set(xlabel="time (s)", ylabel="deg", title="an elevator jam in a flight log")
ax.legend()
