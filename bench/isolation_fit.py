"""Isolation benchmark: the source's signatures against hypothesis fits, on locks of
random surface subsets at random positions (either sign, 0.1-0.8 of the limit) and
random onsets, none of which the fits were tuned on (the signatures are trained on
locks at +0.9 of the limit, as in the source).

Prints, for each method, the share of runs isolated as the right code (with a 95 %
Clopper-Pearson interval), and for the fits the runs left ambiguous, the median error of the estimated stuck
position of single-surface locks and the seconds per isolated alarm.

``python -m bench.isolation_fit [--json] [--quick]``. The machine is shared: compare ratios.
"""
from __future__ import annotations

import time

SEED = 7301
RUNS, QUICK_RUNS = 40, 8
DURATION_S = 12.0
LIMITS_DEG = {"F1": 25.0, "F2": 21.5, "F3": 30.0}


def _specs(n: int):
    import numpy as np

    from toolbox.fdi.thesis.campaign import make_specs

    rng = np.random.default_rng(SEED)
    codes = [f"F{k}" for k in range(1, 8)]
    specs = []
    for i in range(n):
        code = codes[int(rng.integers(len(codes)))]
        frac = float(rng.uniform(0.1, 0.8) * rng.choice([-1.0, 1.0]))
        onset = float(np.round(rng.uniform(4.0, 8.0), 2))
        specs += make_specs(SEED, 1, [code], ("lock",), (onset,), (frac,), duration_s=DURATION_S,
                            residual="kalman", start_index=i)
    return specs


def measure(quick: bool = False) -> dict:
    import dataclasses

    import numpy as np

    from toolbox.fdi.thesis.pipeline import FDIConfig, calibrate, run_fdi_campaign
    from toolbox.fdi.thesis.summaries import clopper_pearson

    specs = _specs(QUICK_RUNS if quick else RUNS)
    base = FDIConfig(duration_s=DURATION_S)
    out = {"runs": len(specs), "seed": SEED}
    for name in ("signatures", "fit"):
        cfg = dataclasses.replace(base, isolation=name)
        cal = calibrate(cfg)
        t0 = time.perf_counter()
        df = run_fdi_campaign(cfg, cal, specs, workers=1, progress=False)
        secs = time.perf_counter() - t0
        ok = int((df["isolated_as"] == df["fault_code"]).sum())
        lo, hi = clopper_pearson(ok, len(df))
        res = {"correct": ok, "accuracy": ok / len(df), "accuracy_lower95": lo,
               "accuracy_upper95": hi, "seconds_per_run": secs / len(df)}
        if name == "fit":
            res["ambiguous"] = int((df["isolated_as"] == "ambiguous").sum())
        if name == "fit" and "fit_param" in df:
            single = df[df["fault_code"].isin(list(LIMITS_DEG))]
            truth = single["magnitude"] * single["fault_code"].map(LIMITS_DEG)
            err = (single["fit_param"] - truth).abs()
            res["stuck_position_error_median_deg"] = float(np.nanmedian(err)) if len(err) else None
        out[name] = res
    return out


def describe(r: dict) -> None:
    print(f"isolation of {r['runs']} locks at random positions and onsets (seed {r['seed']}):")
    for name in ("signatures", "fit"):
        m = r[name]
        print(f"  {name:10s}: {m['correct']}/{r['runs']} right ({100 * m['accuracy']:.0f}%, 95% "
              f"interval {100 * m['accuracy_lower95']:.0f}-{100 * m['accuracy_upper95']:.0f}%), "
              f"{m['seconds_per_run']:.2f} s per run")
    if "ambiguous" in r["fit"]:
        print(f"  fit: {r['fit']['ambiguous']}/{r['runs']} runs ambiguous (more than one hypothesis "
              "within the evidence margin; counted as not right)")
    e = r["fit"].get("stuck_position_error_median_deg")
    if e is not None:
        print(f"  fit: median stuck-position error of single-surface locks {e:.3f} deg")


def main(argv=None) -> int:
    from bench import bench_main

    return bench_main(measure, describe, "bench.isolation_fit", __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
