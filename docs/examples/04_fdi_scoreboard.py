"""
Run a fault campaign and the FDI scoreboard
===========================================

``faultcast fdi benchmark`` flies a randomised campaign on the range - fault-free runs,
runs with one actuator failure and runs with one sensor failure, every run with its own
aircraft, actuators, sensors and turbulence - and scores every design side by side. A
design sees only the designer's knowledge (the nominal specification) and what the
aircraft's computers see; designs that calibrate get fault-free flights of their own.
Here a campaign small enough for this page; the default is ``--runs`` 5,300.
"""
# %%
# A small campaign with the default's proportions
# ------------------------------------------------
import os
from dataclasses import replace

from toolbox.fdi.benchmark.campaign import default_campaign
from toolbox.fdi.benchmark.design import DESIGNS
from toolbox.fdi.benchmark.report import benchmark_json, plot_detection_by_size, scoreboard
from toolbox.fdi.benchmark.runner import run_benchmark

quick = os.environ.get("DOCS_QUICK") == "1"
campaign = replace(default_campaign(seed=5), fault_free_runs=12 if quick else 40,
                   faulted_runs=10 if quick else 30, sensor_faulted_runs=6 if quick else 20,
                   calibration_runs=30 if quick else 60)
print("designs shipped:", ", ".join(DESIGNS))
print(campaign.runs, "runs:", campaign.fault_free_runs, "fault free,", campaign.faulted_runs,
      "actuator failures,", campaign.sensor_faulted_runs, "sensor failures")

# %%
# Score the designs
# -----------------
designs = [d for d in ("thesis", "monitor", "augmented_kf") if d in DESIGNS]
run = run_benchmark(campaign, designs, false_alarms_per_hour=0.01, workers=1, progress=False)
board = scoreboard(run)
print(board.to_string(float_format=lambda v: f"{v:.3g}"))

# %%
# Each design's targets, met or not, as the command's ``--json`` gives them
js = benchmark_json(run)
for name, d in js["designs"].items():
    met = {k: v["met"] for k, v in js["targets"][name].items() if isinstance(v, dict) and "met" in v}
    reads = "reads surface positions" if d["uses_surface_positions"] else "motion sensors only"
    print(f"{name} ({reads}): targets met {sum(ok is True for ok in met.values())} of {len(met)}")
    print("   missed:", ", ".join(k for k, ok in met.items() if ok is False) or "none")
    print("   not measurable on this campaign:", ", ".join(k for k, ok in met.items() if ok is None) or "none")

# %%
# Detection against fault size
fig = plot_detection_by_size(run)
