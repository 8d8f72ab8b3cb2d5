"""The FDI scoreboard on the flight test range: every design on the default
randomised campaign, the thesis's method first.

Writes ``scoreboard.csv``, ``per_kind.csv``, ``detection_by_size.csv`` and ``.png``,
``runs.csv`` and ``benchmark.json`` (see :mod:`toolbox.fdi.benchmark.report`) into the
output folder and returns the report section. The full mode flies the default campaign
(3,700 fault-free, 750 actuator-faulted and 430 sensor-faulted 30 s runs, each with its own
actuator and sensor units); ``--quick`` flies 16 runs of it with the
fast designs only (the EKF baseline costs about 0.4 s a run), a smoke test of the
section, not a result.

Run ``python -m studies.fdi_benchmark --out DIR [--quick]``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from toolbox.fdi.benchmark.campaign import default_campaign
from toolbox.fdi.benchmark.report import (benchmark_json, plot_detection_by_size, scoreboard,
                                          write_outputs)
from toolbox.fdi.benchmark.runner import available_designs, run_benchmark
from toolbox.report.document import StudyReport

TITLE = "The FDI scoreboard on the flight test range"
QUICK_RUNS = 16
QUICK_SKIP = ("ekf",)
BUDGET = 0.01


def run(out_dir: Path, quick: bool = False, progress=None) -> StudyReport:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    c = default_campaign()
    designs = available_designs()
    if quick:
        c = c.scaled(QUICK_RUNS)
        designs = tuple(d for d in designs if d not in QUICK_SKIP)
    res = run_benchmark(c, designs, false_alarms_per_hour=BUDGET, workers=1 if quick else None,
                        progress=progress)
    write_outputs(res, out_dir)
    js = benchmark_json(res)
    rep = StudyReport("fdi_benchmark", TITLE)
    r = c.rcfg
    rep.text(
        f"**Campaign** ({'quick: ' + str(c.runs) + ' runs, a smoke test, not a result' if quick else 'the default'}). "
        f"{c.fault_free_runs} fault-free, {c.faulted_runs} actuator-faulted and "
        f"{c.sensor_faulted_runs} sensor-faulted runs of {r.duration_s:g} s at "
        f"{r.vt_fps:g} ft/s and {r.alt_ft:g} ft, closed loop, {r.turbulence.severity} turbulence, a 25 kt "
        "wind, a 1 g pitch doublet and a 30 deg/s roll doublet, the true aircraft drawn per run from the "
        "default uncertainty, each run with its own actuator units (bandwidth +-15 %, rate limit +-10 %, "
        "load effect) and sensor units (scale factor, noise level, delay), the lo-fi designer's model. "
        "Each actuator-faulted run draws kind (jam, runaway, float, "
        "loss of effectiveness, oscillation), surface, onset, size and sign from its own seed; each "
        "sensor-faulted run a sensor and kind in turn (bias, drift, stuck, noise, scale) from twice "
        "the minimum detectable size; jams run "
        f"{c.jam_offset_deg[0]:g}..{c.jam_offset_deg[1]:g} deg from where the FCS had the surface and stick. "
        f"Every design sets its thresholds for {BUDGET:g} false alarms per flight hour. "
        f"{js['flight_hours']:.2f} fault-free flight hours; {res.elapsed_s:.0f} s on {res.workers} worker{'s' if res.workers != 1 else ''}.")
    sb = scoreboard(res)
    rep.table("Scoreboard (false alarms per fault-free flight hour with the one-sided Poisson 95% upper "
              "bound; detection over faulted runs; isolation over detected runs on surfaces the analysis "
              "calls isolable, with the one-sided Clopper-Pearson 95% lower bound; estimate error: median "
              "jam/float position error, deg)", sb.round(4))
    rows = []
    for n in sb.index:
        for kind, s in js["per_kind"][n].items():
            rows.append({"design": n, "kind": kind, "runs": s.get("faulted_runs", 0),
                         "detection_rate": s.get("detection_rate"),
                         "median_delay_s": s.get("median_delay_s"),
                         "isolation_accuracy": s.get("isolation_accuracy")})
    if rows:
        rep.table("Per failure kind", pd.DataFrame(rows).set_index(["design", "kind"]).round(4))
    tg = pd.DataFrame({n: {k: v["met"] for k, v in t.items() if isinstance(v, dict)}
                       for n, t in js["targets"].items()})
    rep.table("Targets met (None: nothing to score)", tg)
    import matplotlib.pyplot as plt

    fig = plot_detection_by_size(res)
    rep.savefig("Detection probability against fault size per kind (equal-count bins, 95% intervals)",
                fig, out_dir, "detection_by_size_report.png")
    plt.close(fig)
    rep.text(budget_text(sb, c.fault_free_runs + c.faulted_runs, BUDGET))
    return rep


def budget_text(sb: pd.DataFrame, runs: int, budget: float) -> str:
    """What the scoreboard says about the false-alarm budget, from its numbers: which
    designs keep to it, which exceed it and by how much, and - only where the counts
    show it - that an over-budget design alarms about once a run and detects almost
    nothing (an alarm that starts early and does not end: a fault arriving during it
    starts no new episode)."""
    def per_h(n):
        v = sb.loc[n, "false_alarms_per_hour"]
        return float("nan") if v is None else float(v)

    over = [n for n in sb.index if per_h(n) > budget]
    keep = [n for n in sb.index if n not in over]
    parts = []
    if keep:
        parts.append(f"{', '.join(keep)} keep{'s' if len(keep) == 1 else ''} to the budget of "
                     f"{budget:g} false alarms per hour ("
                     + "; ".join(f"{n} {per_h(n):.3g}" for n in keep) + ").")
    if over:
        parts.append(f"{', '.join(over)} exceed{'s' if len(over) == 1 else ''} it ("
                     + "; ".join(f"{n} {per_h(n):.3g} per hour, {int(sb.loc[n, 'false_alarms'])} "
                                 f"alarms in {runs} runs" for n in over) + ").")
        stuck = [n for n in over if sb.loc[n, "false_alarms"] >= 0.9 * runs
                 and (sb.loc[n, "detection_rate"] or 0.0) < 0.05]
        if stuck:
            parts.append(f"{', '.join(stuck)} alarm{'s' if len(stuck) == 1 else ''} about once "
                         f"a run and detect{'s' if len(stuck) == 1 else ''} under 5% of the faults: "
                         "an alarm that starts before the onset and does not end, so a fault "
                         "arriving during it starts no new episode.")
    return " ".join(parts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.fdi_benchmark", description=TITLE)
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--quick", action="store_true", help=f"{QUICK_RUNS} runs, fast designs only")
    args = ap.parse_args(argv)
    rep = run(args.out, args.quick)
    for b in rep.blocks:
        if hasattr(b, "frame"):
            print(f"\n## {b.caption}\n{b.frame.to_string()}")
    return 0


if __name__ == "__main__":
    from toolbox.cli import guarded

    sys.exit(guarded(main))
