"""What each part of the augmented Kalman filter design contributes: an ablation.

``python -m bench.fdi_augmented [--quick] [--json] [--out FILE]`` flies a campaign of its
own (the benchmark's default flight - 30 s at 500 ft/s and 15,000 ft, moderate turbulence,
25 kt wind, pitch and roll doublets, mismatched aircraft, actuator and sensor units drawn
within their specification - from seed :data:`SEED`, never the scoreboard's), calibrates
each variant on the campaign's own fault-free calibration flights (its calibration
stream) and scores it on the campaign's scored runs:

* ``full``: the shipped design (``augmented_kf``), calibrated: the chi-square windows
  and the matched tests on the surfaces' step signatures
  (:mod:`toolbox.fdi.augmented.glr`, 0.3 s and 1 s);
* ``no matched tests``: the chi-square windows alone (each at half the budget);
* ``no stuck test``: no alarm from exactly repeated samples (a stuck unit is then left
  to the chi-square and the hypothesis fits);
* ``short window only``: the 0.2 s window alone (the whole budget), no 1 s window, no
  matched tests;
* ``no gust states``, ``no bias states``, ``no disturbance states``: the same design
  with that part of the filter's model removed, calibrated the same way;
* ``no calibration``: the full filter with its default scalings and each window's
  chi-square threshold at its share of the budget (no tail model, no floor).

``python -m bench.fdi_augmented --tail [--quick]`` checks the threshold's tail model
instead: the design calibrated on the campaign's calibration flights (:data:`TAIL_SIZES`),
then every window's statistic on held-out fault-free flights of another seed's calibration
stream (neither a scored run nor a calibration flight): per window and predicted rate
(alarms per hour), the level, the alarms the tail predicts on the held-out hours and the
alarms observed there.

Per variant: false alarms per flight hour (and the one-sided 95% upper bound), the
detection rate and median delay of jams, runaways and floats of at least 2 deg, the
actuator isolation accuracy (surface and kind, detected runs), the sensor faults'
detection rate (the motion sensors the design reads) and isolation accuracy. The machine
is shared: quote ``uptime`` with the figures.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np
import pandas as pd

SEED = 424242
BUDGET = 0.01
#: (fault-free, actuator-faulted, sensor-faulted, calibration runs): default and --quick
SIZES = {False: (480, 150, 86, 240), True: (64, 40, 43, 64)}
#: the calibration grid of each variant (the design's own in the full ablation; --quick
#: the two candidates the design's calibration chooses between on the default flight)
QUICK_GRID = ((1.0, 10.0), (1.0, 30.0))
#: (calibration flights, held-out flights): --tail and --tail --quick
TAIL_SIZES = {False: (1260, 1260), True: (420, 840)}
#: the predicted rates (alarms per flight hour) --tail compares
TAIL_RATES = (30.0, 10.0, 3.0, 1.0, 0.3, 0.1)
VARIANTS = ("full", "no matched tests", "no stuck test", "short window only",
            "no gust states", "no bias states", "no disturbance states", "no calibration")


def _variant(name: str, knowledge, flights, grid=None):
    from toolbox.fdi.designs.augmented_kf import DEFAULT_OPTIONS, AugmentedKFDesign

    opts = DEFAULT_OPTIONS
    if name == "no gust states":
        opts = replace(opts, gust_states=False)
    elif name == "no bias states":
        opts = replace(opts, bias_states=False)
    elif name == "no disturbance states":
        opts = replace(opts, disturbance_states=False)
    d = AugmentedKFDesign(BUDGET, options=opts)
    if name == "short window only":
        d.long_window_s = None
        d.glr_windows_s = ()
    elif name == "no matched tests":
        d.glr_windows_s = ()
    elif name == "no stuck test":
        d.stuck_repeats = 0
    d.prepare(knowledge)
    if name != "no calibration":
        if grid is None:
            d.calibrate(flights)
        else:
            from toolbox.fdi.augmented.calibrate import calibrate

            d.calibration = calibrate(d, flights, grid=grid)
    return d


def _summary(df: pd.DataFrame, reads) -> dict:
    from toolbox.fdi.benchmark.scoring import summarise

    s = summarise(df)
    act = df[df["faulty"] & ~df["label"].fillna("").str.startswith("sensor:")]
    tgt = act[act["kind"].isin(("jam", "runaway", "float")) & (act["size"] >= 2.0)]
    det = act[act["detected"]]
    sen = df[df["faulty"] & df["label"].fillna("").str.startswith("sensor:")]
    sen = sen[sen["label"].str.split(":").str[1].isin(reads)]
    sdet = sen[sen["detected"]]
    return {"flight_hours": s["flight_hours"], "false_alarms": s["false_alarms"],
            "false_alarms_per_hour": s["false_alarms_per_hour"],
            "false_alarms_per_hour_upper95": s["false_alarms_per_hour_upper95"],
            "detection_rate_2deg": float(tgt["detected"].mean()) if len(tgt) else None,
            "median_delay_s_2deg": (float(tgt["delay_s"].median())
                                    if tgt["detected"].any() else None),
            "actuator_detection_rate": float(act["detected"].mean()) if len(act) else None,
            "actuator_isolation_accuracy": (float(det["isolation_correct"].mean())
                                            if len(det) else None),
            "sensor_detection_rate": float(sen["detected"].mean()) if len(sen) else None,
            "sensor_isolation_accuracy": (float(sdet["isolation_correct"].mean())
                                          if len(sdet) else None),
            "target_runs_2deg": int(len(tgt)), "sensor_runs": int(len(sen))}


def run(quick: bool = False) -> dict:
    from toolbox.fdi.benchmark.campaign import BenchmarkCampaign
    from toolbox.fdi.benchmark.runner import _truth_rows, calibration_flights, fly_block
    from toolbox.fdi.benchmark.scoring import score_verdict
    from toolbox.fdi.benchmark.knowledge import DesignerKnowledge

    nff, nf, ns, ncal = SIZES[bool(quick)]
    camp = BenchmarkCampaign(fault_free_runs=nff, faulted_runs=nf, sensor_faulted_runs=ns,
                             calibration_runs=ncal, seed=SEED)
    kn = DesignerKnowledge.from_range(camp.rcfg)
    t0 = time.perf_counter()
    flights = calibration_flights(camp, progress=False)
    designs, cal_s = {}, {}
    for v in VARIANTS:
        t = time.perf_counter()
        designs[v] = _variant(v, kn, flights, QUICK_GRID if quick else None)
        cal_s[v] = time.perf_counter() - t
    rows = {v: [] for v in VARIANTS}
    for a in range(0, camp.runs, 32):
        batch, draws, truth = fly_block(camp, range(a, min(a + 32, camp.runs)))
        base = _truth_rows(camp, draws, truth)
        for v, d in designs.items():
            for r, verdict in zip(base, d.diagnose(batch)):
                s = score_verdict(r["onset_s"], r["label"], verdict, r["true_value"], r["kind"])
                rows[v].append(dict(r, **s))
    reads = designs["full"].sensors
    out = {"seed": SEED, "budget": BUDGET, "quick": bool(quick),
           "runs": {"fault_free": nff, "actuator_faulted": nf, "sensor_faulted": ns,
                    "calibration": ncal},
           "variants": {v: dict(_summary(pd.DataFrame(rows[v]), reads),
                                threshold=float(designs[v].threshold),
                                calibrate_s=cal_s[v])
                        for v in VARIANTS},
           "elapsed_s": time.perf_counter() - t0}
    return out


def tail_check(quick: bool = False) -> dict:
    """The tail model's predicted alarm rates against held-out fault-free flights (see
    the module docstring)."""
    from toolbox.fdi.augmented.calibrate import flight_batches
    from toolbox.fdi.designs.augmented_kf import AugmentedKFDesign
    from toolbox.fdi.augmented.tail import observed_rate
    from toolbox.fdi.benchmark.campaign import BenchmarkCampaign
    from toolbox.fdi.benchmark.runner import calibration_flights
    from toolbox.fdi.benchmark.knowledge import DesignerKnowledge

    ncal, nheld = TAIL_SIZES[bool(quick)]
    t0 = time.perf_counter()
    camp = BenchmarkCampaign(calibration_runs=ncal, seed=SEED)
    d = AugmentedKFDesign(BUDGET)
    d.prepare(DesignerKnowledge.from_range(camp.rcfg))
    from toolbox.fdi.augmented.calibrate import calibrate

    d.calibration = calibrate(d, calibration_flights(camp, progress=False),
                              **({"grid": QUICK_GRID} if quick else {}))
    held = flight_batches(calibration_flights(BenchmarkCampaign(seed=SEED + 1), nheld,
                                              progress=False))
    per_window = [[] for _ in d.gaps]
    for b in held:
        for a in range(0, b.runs, 128):
            part = replace(b, measurements=b.measurements[a:a + 128],
                           commands=b.commands[a:a + 128], valid_steps=b.valid_steps[a:a + 128])
            sts, _ = d.statistics(part)
            for w, (N, st) in enumerate(zip(d.gaps, sts)):
                per_window[w].append(st[:, N:])
    rows = []
    for w, (N, tail) in enumerate(zip(d.gaps, d.tails)):
        st = np.concatenate(per_window[w])
        rates = TAIL_RATES + (d.window_budget,)
        for r in rates:
            level = tail.level_at(r)
            n, hours, _ = observed_rate(st, level, d.view.dt_s, gap=N)
            rows.append({"statistic": d.statistic_names[w], "window_s": N * d.view.dt_s,
                         "predicted_per_h": r, "level": level,
                         "held_out_hours": hours, "predicted_alarms": r * hours,
                         "observed_alarms": n, "observed_per_h": n / hours,
                         "threshold": bool(r == d.window_budget)})
    return {"seed": SEED, "budget": BUDGET, "calibration_flights": ncal,
            "held_out_flights": nheld,
            "tails": [dict(t.__dict__) for t in d.tails],
            "thresholds": list(d.thresholds), "rows": rows,
            "elapsed_s": time.perf_counter() - t0}


def _tail_table(res: dict) -> str:
    lines = [f"calibrated on {res['calibration_flights']} flights, held out "
             f"{res['held_out_flights']}; thresholds {', '.join(f'{t:.1f}' for t in res['thresholds'])}",
             "statistic          predicted/h     level  held-out h  predicted  observed"]
    for r in res["rows"]:
        lines.append(f"{r['statistic']:<17} {r['predicted_per_h']:11.3g}  {r['level']:8.1f}  "
                     f"{r['held_out_hours']:10.2f}  {r['predicted_alarms']:9.2f}  "
                     f"{r['observed_alarms']:8d}" + ("  (threshold)" if r["threshold"] else ""))
    return "\n".join(lines)


def _table(res: dict) -> str:
    cols = (("false_alarms_per_hour", "FA/h"), ("false_alarms_per_hour_upper95", "FA/h 95%"),
            ("detection_rate_2deg", "det >=2deg"), ("median_delay_s_2deg", "median s"),
            ("actuator_isolation_accuracy", "act iso"), ("sensor_detection_rate", "sens det"),
            ("sensor_isolation_accuracy", "sens iso"), ("threshold", "threshold"))
    lines = ["variant".ljust(24) + "".join(h.rjust(12) for _, h in cols)]
    for v, r in res["variants"].items():
        cells = []
        for k, _ in cols:
            x = r.get(k)
            cells.append(("-" if x is None else f"{x:.3g}").rjust(12))
        lines.append(v.ljust(24) + "".join(cells))
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.fdi_augmented", description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="a smaller campaign")
    p.add_argument("--tail", action="store_true",
                   help="check the threshold's tail model on held-out fault-free flights")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--out", default=None, metavar="FILE", help="also write the JSON here")
    a = p.parse_args(argv)
    res = tail_check(a.quick) if a.tail else run(a.quick)
    text = json.dumps(res, indent=2, default=float)
    if a.out:
        from toolbox.output import write_text

        write_text(text + "\n", a.out)
    print(text if a.json else (_tail_table(res) if a.tail else _table(res)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
