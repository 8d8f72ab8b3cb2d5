"""The detectors on an aircraft no one here wrote: every design calibrated on fault-free
JSBSim F-16 flights only, scored on faulted JSBSim flights, beside its row on faultcast's
own range.

JSBSim (:mod:`toolbox.flight.jsbsim_truth`) flies the benchmark's flight - 30 s at 500
ft/s and 15,000 ft, moderate turbulence (JSBSim's Milspec), a 25 kt wind, a 1 g pitch and
a 30 deg/s roll doublet - with its own FCS. Each design is calibrated on
``calibration_runs`` fault-free JSBSim flights (240: 2 flight hours) as flight logs
(:func:`toolbox.flightlog.fdi.calibrate_logs`: the designer's knowledge at the logs'
trimmed flight condition; the designs that calibrate fit themselves to the logs), then
scored on ``fault_free_runs`` fault-free and ``faulted_runs`` faulted JSBSim flights with
the benchmark's drawn actuator failures (:mod:`toolbox.flightlog.jsbsim_bench`). The
range rows are the same designs on the range's default campaign
(:func:`toolbox.fdi.benchmark.runner.run_benchmark`), those that calibrate calibrated on
as many fault-free range flights.

The targets read on JSBSim: the best design reading no surface position at most 0.1
false alarms per flight hour (one-sided 95% upper bound over at least 30 fault-free
hours), jams of each surface at least 2 deg from the command detected in at least 95%
of runs with a median delay of at most 0.5 s.

Writes ``scoreboard.csv`` (one row per design and truth), ``jams_2deg.csv`` (per
design, truth and surface), ``jsbsim_runs.csv``, ``range_runs.csv``, ``study.json`` and
``scoreboard.png``. Run ``python -m studies.jsbsim_fdi --out DIR [--quick]`` (the full run
flies 4,590 JSBSim flights: run it niced, in the background); ``faultcast reproduce`` runs
it as a study beyond the source (its quick run, a smoke test: the monitor on a few
flights).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Dict, Optional

import numpy as np
import pandas as pd

TITLE = "The detectors on JSBSim's F-16, calibrated on its fault-free flights"
BUDGET = 0.01
#: (calibration, fault-free, faulted JSBSim runs, range runs): full and quick
SIZES = {False: (240, 3600, 750, 4450), True: (3, 4, 6, 8)}
#: left out of a quick run (a smoke test of the study's making, not a result): the designs
#: whose preparation or calibration takes tens of seconds
QUICK_SKIP = ("ekf", "thesis", "kalman", "augmented_kf")
TARGETS = {"false_alarms_per_hour_upper95": 0.1, "min_flight_hours": 30.0,
           "jam_detection_rate": 0.95, "jam_median_delay_s": 0.5, "jam_size_deg": 2.0}
SURFACES = ("elevator", "aileron", "rudder")


def _jam_rows(df: pd.DataFrame, design: str, truth: str):
    out = []
    for s in SURFACES:
        g = df[df["faulty"] & (df["kind"] == "jam") & (df["surface"] == s)
               & (df["size"] >= TARGETS["jam_size_deg"] - 1e-9)]
        d = g["delay_s"].dropna()
        out.append({"design": design, "truth": truth, "surface": s, "runs": int(len(g)),
                    "detection_rate": float(g["detected"].mean()) if len(g) else None,
                    "median_delay_s": float(d.median()) if len(d) else None})
    return out


def _row(js_design: Dict, hours: float, design: str, truth: str, uses_pos: bool):
    keys = ("false_alarms", "false_alarms_per_hour", "false_alarms_per_hour_upper95",
            "detection_rate", "median_delay_s", "p95_delay_s", "isolation_accuracy",
            "estimate_error_median")
    return dict({"design": design, "truth": truth, "uses_surface_positions": uses_pos,
                 "flight_hours": hours}, **{k: js_design.get(k) for k in keys})


def run(out_dir: Path, quick: bool = False, progress=None, workers: Optional[int] = None,
        designs=None, sizes=None):
    """The study's report section (:class:`~toolbox.report.document.StudyReport`), its
    files written into ``out_dir`` (``faultcast reproduce`` runs it so)."""
    return run_study(out_dir, quick, progress, workers, designs, sizes)[0]


def run_study(out_dir: Path, quick: bool = False, progress=None,
              workers: Optional[int] = None, designs=None, sizes=None, identify: bool = True):
    """``(report, study)``: the report section and the study's figures (``study.json``);
    ``identify=False`` calibrates the designs that use a model identified from the
    fault-free flights on the designer's model instead."""
    from toolbox.flight.jsbsim_truth import jsbsim_available

    why = jsbsim_available()
    if why is not None:
        raise RuntimeError(f"the JSBSim study needs JSBSim: {why}")
    from toolbox.fdi.benchmark.campaign import default_campaign
    from toolbox.fdi.benchmark.report import benchmark_json
    from toolbox.fdi.benchmark.runner import available_designs, run_benchmark
    from toolbox.flightlog.jsbsim_bench import run_jsbsim_benchmark
    from toolbox.output import write_csv, write_text
    from toolbox.report.document import StudyReport

    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    n_cal, n_free, n_fault, n_range = sizes or SIZES[bool(quick)]
    names = tuple(designs or available_designs())
    if quick and designs is None:
        names = tuple(n for n in names if n not in QUICK_SKIP) or names[:1]
    # actuator failures only (sensor failures are not flown on JSBSim), on both truths
    base = default_campaign()
    if hasattr(base, "sensor_faulted_runs"):
        base = replace(base, sensor_faulted_runs=0)
    camp = replace(base, fault_free_runs=int(n_free), faulted_runs=int(n_fault),
                   name="jsbsim (the benchmark's flight)")
    js, js_scores = run_jsbsim_benchmark(camp, names, false_alarms_per_hour=BUDGET,
                                         calibration_runs=int(n_cal), workers=workers,
                                         progress=progress, identify=identify)
    # on the range too, the designs that calibrate get as many fault-free flights
    rng = run_benchmark(replace(base.scaled(int(n_range)), calibration_runs=int(n_cal)), names,
                        false_alarms_per_hour=BUDGET, workers=workers, progress=progress)
    rjs = benchmark_json(rng)
    rows, jams = [], []
    for n in names:
        uses = bool(js["designs"][n]["uses_surface_positions"])
        rows.append(_row(js["designs"][n], js["flight_hours"], n, "jsbsim", uses))
        rows.append(_row(rjs["designs"][n], rjs["flight_hours"], n, "range", uses))
        jams += _jam_rows(js_scores[js_scores["design"] == n], n, "jsbsim")
        jams += _jam_rows(rng.scores[rng.scores["design"] == n], n, "range")
    sb = pd.DataFrame(rows).set_index(["design", "truth"])
    jt = pd.DataFrame(jams).set_index(["design", "truth", "surface"])
    # the targets, on JSBSim, for the best design reading no surface position
    motion = [n for n in names if not js["designs"][n]["uses_surface_positions"]]
    verdict = None
    if motion:
        def key(n):
            r = js["designs"][n]
            up = r.get("false_alarms_per_hour_upper95")
            det = jt.loc[(n, "jsbsim")]["detection_rate"].fillna(0).mean()
            return (up if up is not None else np.inf, -det)

        best = min(motion, key=key)
        r = js["designs"][best]
        jb = jt.loc[(best, "jsbsim")]
        up = r.get("false_alarms_per_hour_upper95")
        verdict = {"design": best, "flight_hours": js["flight_hours"],
                   "calibration_flight_hours": js["calibration_flight_hours"],
                   "false_alarms_per_hour_upper95": up,
                   "fa_met": bool(up is not None and up <= TARGETS["false_alarms_per_hour_upper95"]
                                  and js["flight_hours"] >= TARGETS["min_flight_hours"]),
                   "jams": {s: {"runs": int(jb.loc[s, "runs"]),
                                "detection_rate": jb.loc[s, "detection_rate"],
                                "median_delay_s": jb.loc[s, "median_delay_s"]} for s in SURFACES}}
        verdict["jams_met"] = all(
            v["detection_rate"] is not None and not pd.isna(v["detection_rate"])
            and v["detection_rate"] >= TARGETS["jam_detection_rate"]
            and v["median_delay_s"] is not None and not pd.isna(v["median_delay_s"])
            and v["median_delay_s"] <= TARGETS["jam_median_delay_s"]
            for v in verdict["jams"].values())
    write_csv(sb, str(out_dir / "scoreboard.csv"))
    write_csv(jt, str(out_dir / "jams_2deg.csv"))
    write_csv(js_scores, str(out_dir / "jsbsim_runs.csv"), index=False)
    write_csv(rng.scores, str(out_dir / "range_runs.csv"), index=False)
    study = {"quick": bool(quick), "identified_model": bool(identify), "budget": BUDGET,
             "targets": TARGETS, "verdict": verdict,
             "jsbsim": js, "range_designs": rjs["designs"], "range_flight_hours": rjs["flight_hours"],
             "elapsed_s": time.perf_counter() - t0}
    write_text(json.dumps(_clean(study), indent=2) + "\n", str(out_dir / "study.json"))
    fig = plot(sb, jt)
    import matplotlib.pyplot as plt

    rep = StudyReport("jsbsim_fdi", TITLE)
    rep.text(
        f"**Flights** ({'quick: a smoke test, not a result' if quick else 'full'}). JSBSim's F-16 "
        f"with its own FCS flies the benchmark's flight ({camp.rcfg.duration_s:g} s at "
        f"{camp.rcfg.vt_fps:g} ft/s, {camp.rcfg.alt_ft:g} ft, {camp.rcfg.turbulence.severity} "
        f"turbulence, 25 kt wind, pitch and roll doublets). Each design is calibrated on "
        f"{n_cal} fault-free JSBSim flights ({js['calibration_flight_hours']:.2f} h) and scored on "
        f"{n_free} fault-free and {n_fault} faulted JSBSim flights ({js['flight_hours']:.2f} "
        f"fault-free hours; {js['departures']} runs left the designer's aerodynamic data and were "
        f"cut there); the range rows: the default campaign, {n_range} runs "
        f"({rjs['flight_hours']:.2f} fault-free hours). Budget {BUDGET:g} false alarms per hour; "
        f"{time.perf_counter() - t0:.0f} s.")
    rep.table("Scoreboard per design and true aircraft", sb.round(4))
    rep.table("Jams at least 2 deg from the command, per surface", jt.round(4))
    if verdict is not None:
        j = verdict["jams"]
        rep.text(
            f"**Targets on JSBSim** for the best design reading no surface position, "
            f"{verdict['design']}: false alarms 95% upper bound "
            f"{_f(verdict['false_alarms_per_hour_upper95'])} per hour over "
            f"{verdict['flight_hours']:.1f} h (target 0.1 over >= 30 h: "
            f"{'met' if verdict['fa_met'] else 'missed'}); 2-deg jams detected "
            + ", ".join(f"{s} {_f(j[s]['detection_rate'])} (median {_f(j[s]['median_delay_s'])} s,"
                        f" {j[s]['runs']} runs)" for s in SURFACES)
            + f" (target >= 0.95, <= 0.5 s: {'met' if verdict['jams_met'] else 'missed'}).")
    rep.savefig("False alarms (95% upper bound) and 2-deg jam detection, JSBSim beside the range",
                fig, out_dir, "scoreboard.png")
    plt.close(fig)
    return rep, study


def _f(v):
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.3g}"


def _clean(v):
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else None
    return v


def plot(sb: pd.DataFrame, jt: pd.DataFrame):
    """Two panels: false alarms per hour (95% upper bound, log scale) and the mean 2-deg
    jam detection rate, per design, JSBSim beside the range."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    designs = list(dict.fromkeys(sb.index.get_level_values(0)))
    x = np.arange(len(designs))
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    for k, (truth, hatch) in enumerate((("range", ""), ("jsbsim", "//"))):
        up = [sb.loc[(d, truth), "false_alarms_per_hour_upper95"] for d in designs]
        up = [np.nan if v is None else float(v) for v in up]
        a.bar(x + (k - 0.5) * 0.38, up, 0.38, hatch=hatch, label=truth, edgecolor="k")
        det = [jt.loc[(d, truth)]["detection_rate"].astype(float).mean() for d in designs]
        b.bar(x + (k - 0.5) * 0.38, det, 0.38, hatch=hatch, label=truth, edgecolor="k")
    a.axhline(TARGETS["false_alarms_per_hour_upper95"], color="r", lw=1, ls="--", label="target")
    a.set_yscale("log")
    a.set_ylabel("false alarms per flight hour (95% upper bound)")
    b.axhline(TARGETS["jam_detection_rate"], color="r", lw=1, ls="--", label="target")
    b.set_ylabel("2-deg jams detected (mean over surfaces)")
    b.set_ylim(0, 1.05)
    for ax in (a, b):
        ax.set_xticks(x)
        ax.set_xticklabels(designs, rotation=20)
        ax.set_xlabel("design")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.jsbsim_fdi", description=TITLE)
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--quick", action="store_true", help="a few runs, fast designs only")
    ap.add_argument("--workers", type=int, default=None, help="worker processes")
    ap.add_argument("--designs", default=None, help="comma-separated designs (default: all)")
    ap.add_argument("--sizes", default=None, metavar="CAL,FREE,FAULTED,RANGE",
                    help="calibration, fault-free and faulted JSBSim runs and range runs "
                         f"(default {','.join(map(str, SIZES[False]))})")
    ap.add_argument("--nominal-model", action="store_true",
                    help="calibrate on the designer's model (no model identified from the "
                         "fault-free flights)")
    args = ap.parse_args(argv)
    names = None if args.designs is None else [s.strip() for s in args.designs.split(",") if s.strip()]
    sizes = None if args.sizes is None else tuple(int(x) for x in args.sizes.split(","))
    if sizes is not None and len(sizes) != 4:
        raise SystemExit("--sizes needs four numbers")
    rep, study = run_study(args.out, args.quick, None, args.workers, designs=names,
                           sizes=sizes, identify=not args.nominal_model)
    for b in rep.blocks:
        if hasattr(b, "frame"):
            print(f"\n## {b.caption}\n{b.frame.to_string()}")
    print(json.dumps(_clean(study["verdict"]), indent=1))
    return 0


if __name__ == "__main__":
    from toolbox.cli import guarded

    sys.exit(guarded(main))
