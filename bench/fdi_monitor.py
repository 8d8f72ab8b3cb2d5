"""The monitor design alone on range runs: false alarms per flight hour, detection,
delays, isolation, estimates and its cost per flight hour.

``python -m bench.fdi_monitor [--json] [--quick]``: ``N`` fault-free flight hours (10, quick
2) and ``M`` faulted runs (150, quick 40: jam, runaway, float, loe, oscillatory in turn on
a uniformly drawn surface, onset uniform 8..22 s, sizes and signs drawn over the
benchmark's ranges: jams 2..10 deg from where the surface stood when the range supports
jam offsets, LOE effectiveness 0.1..0.7, oscillations 1..5 deg at 0.5..4 Hz) of the
benchmark's flight (30 s at 500 ft/s and 15,000 ft, moderate turbulence, 25 kt wind,
pitch and roll doublets, mismatched aircraft), at a budget of 0.01 false alarms per hour.
The machine is shared: quote ``uptime`` with the figures.
"""
from __future__ import annotations

import inspect
import time

import numpy as np

BUDGET = 0.01
#: (fault-free flight hours, faulted runs): default and --quick
SIZES = {False: (10.0, 150), True: (2.0, 40)}
KINDS = ("jam", "runaway", "float", "loe", "oscillatory")
SURFACES = ("elevator", "aileron", "rudder")


def flight_config():
    """The benchmark's default flight (its own module's when present)."""
    try:
        from toolbox.fdi.benchmark.campaign import default_range_config

        return default_range_config()
    except ImportError:
        from toolbox.flight.manoeuvres import Manoeuvre
        from toolbox.flight.range import RangeConfig
        from toolbox.flight.turbulence import Turbulence, Wind

        return RangeConfig(
            duration_s=30.0, manoeuvres=(Manoeuvre("doublet", 4.0, "nz_g", 1.0, width_s=1.0),
                                         Manoeuvre("doublet", 14.0, "p_dps", 30.0, width_s=1.0)),
            turbulence=Turbulence(severity="moderate"), wind=Wind(speed_kt=25.0, from_deg=270.0))


def draw_faults(m: int, seed: int = 12345):
    """``m`` drawn actuator failures and what each one's estimate should be."""
    from toolbox.flight.failures import ActuatorFailure

    has_offset = "offset_deg" in ActuatorFailure.__dataclass_fields__
    rng = np.random.default_rng(seed)
    out = []
    for i in range(m):
        kind = KINDS[i % len(KINDS)]
        s = SURFACES[int(rng.integers(3))]
        onset = float(rng.uniform(8.0, 22.0))
        sign = float(rng.choice([-1.0, 1.0]))
        if kind == "jam":
            kw = {"offset_deg": sign * float(rng.uniform(2.0, 10.0))} if has_offset else {}
            f, val = ActuatorFailure("jam", (s,), onset_s=onset, **kw), None
        elif kind == "runaway":
            f, val = ActuatorFailure("runaway", (s,), onset_s=onset, direction=sign), sign
        elif kind == "float":
            f, val = ActuatorFailure("float", (s,), onset_s=onset), 0.0
        elif kind == "loe":
            e = float(rng.uniform(0.1, 0.7))
            f, val = ActuatorFailure("loe", (s,), onset_s=onset, effectiveness=e), e
        else:
            a = float(rng.uniform(1.0, 5.0))
            f, val = ActuatorFailure("oscillatory", (s,), onset_s=onset, amplitude_deg=a,
                                     frequency_hz=float(rng.uniform(0.5, 4.0))), a
        out.append((kind, s, f, val))
    return out


def _fly(cfg, seed, runs, failures=None):
    """Measurements, commands, true surfaces; with per-run failures when the range has
    them (else one batch per run, cut short if the run leaves the data)."""
    from dataclasses import replace

    from toolbox.errors import InputError
    from toolbox.flight.range import simulate_scenario_batch

    params = inspect.signature(simulate_scenario_batch).parameters
    if failures is None:
        M, tr = simulate_scenario_batch(cfg, seed=seed, runs=runs, workers=2, progress=False)
        return [(cfg, M, tr)]
    if "failures" in params:
        M, tr = simulate_scenario_batch(cfg, seed=seed, runs=runs, workers=2, progress=False,
                                        failures=[((f,), ()) for f in failures],
                                        on_departure="hold")
        return [(cfg, M[i:i + 1], {k: (v[i:i + 1] if isinstance(v, np.ndarray)
                                       and (v.ndim > 1 or k == "departure_s")
                                       and v.shape[0] == runs else v) for k, v in tr.items()})
                for i in range(runs)]
    out = []
    for i, f in enumerate(failures):
        c = replace(cfg, actuator_failures=(f,))
        for cut in (None, 1.1, 0.8, 0.5):  # a run that leaves the data: its first seconds
            if cut is not None:
                c = replace(c, duration_s=round(f.onset_s + cut, 2))
            try:
                M, tr = simulate_scenario_batch(c, seed=seed + i, runs=1, progress=False)
                break
            except InputError:
                continue
        else:
            out.append(None)
            continue
        out.append((c, M, tr))
    return out


def measure(quick: bool = False) -> dict:
    from toolbox.fdi.benchmark.design import RunBatch
    from toolbox.fdi.decision.rules import poisson_rate_interval
    from toolbox.fdi.benchmark.knowledge import DesignerKnowledge
    from toolbox.fdi.designs.monitor import MonitorDesign

    hours, m = SIZES[bool(quick)]
    cfg = flight_config()
    d = MonitorDesign(BUDGET)
    t0 = time.perf_counter()
    d.prepare(DesignerKnowledge.from_range(cfg))
    prepare_s = time.perf_counter() - t0
    runs = int(round(hours * 3600 / cfg.duration_s))
    fa, diag_s, fly_s = 0, 0.0, 0.0
    for c0 in range(0, runs, 240):
        k = min(240, runs - c0)
        t0 = time.perf_counter()
        ((c, M, tr),) = _fly(cfg, 7000 + c0, k)
        t1 = time.perf_counter()
        v = d.diagnose(RunBatch.from_simulation(DesignerKnowledge.from_range(c), M, tr))
        diag_s += time.perf_counter() - t1
        fly_s += t1 - t0
        fa += sum(len(x.alarm_starts_s) for x in v)
    ff_hours = runs * cfg.duration_s / 3600
    draws = draw_faults(m)
    flown = _fly(cfg, 90000, m, [f for _, _, f, _ in draws])
    rows = []
    fdiag = 0.0
    for (kind, s, f, val), fl in zip(draws, flown):
        if fl is None:
            continue
        c, M, tr = fl
        t1 = time.perf_counter()
        (v,) = d.diagnose(RunBatch.from_simulation(DesignerKnowledge.from_range(c), M, tr))
        fdiag += time.perf_counter() - t1
        st = np.asarray(v.alarm_starts_s)
        before = int((st < f.onset_s - 1e-9).sum())
        fa += before
        ff_hours += f.onset_s / 3600
        after = st[st >= f.onset_s - 1e-9]
        j = SURFACES.index(s)
        k_on = int(np.ceil(f.onset_s / c.dt_s - 1e-9))
        cmd = tr["commands"][0, k_on:, 1 + j]
        pos = tr["surfaces"][0, k_on:, 1 + j]
        big = bool(np.abs(pos - cmd).max() >= 2.0) if kind in ("jam", "runaway", "float") else False
        if kind == "jam":
            val = float(tr["surfaces"][0, -1, 1 + j])
        ok = v.isolated == f"{s}:{kind}"
        err = (abs(v.estimate - val) if ok and v.estimate is not None and val is not None
               else np.nan)
        rows.append(dict(kind=kind, big=big, detected=bool(after.size),
                         delay=float(after.min() - f.onset_s) if after.size else np.nan,
                         correct=ok, err=err))
    rate, _, hi = poisson_rate_interval(fa, ff_hours)

    def agg(sel):
        sel = [r for r in rows if sel(r)]
        det = [r for r in sel if r["detected"]]
        dl = np.array([r["delay"] for r in det])
        return {"runs": len(sel), "detection_rate": len(det) / max(len(sel), 1),
                "median_delay_s": float(np.median(dl)) if dl.size else None,
                "p95_delay_s": float(np.percentile(dl, 95)) if dl.size else None,
                "isolation_accuracy": (sum(r["correct"] for r in det) / len(det)) if det else None,
                "estimate_error_median": (float(np.nanmedian([r["err"] for r in det]))
                                          if det and np.isfinite([r["err"] for r in det]).any()
                                          else None)}

    per_kind = {k: agg(lambda r, k=k: r["kind"] == k) for k in KINDS}
    return {"budget_per_hour": BUDGET, "flight_hours": ff_hours, "false_alarms": fa,
            "false_alarms_per_hour": rate, "false_alarms_per_hour_upper95": hi,
            "faulted_runs": m, "targets_subset": agg(lambda r: r["big"]),
            "all_faulted": agg(lambda r: True), "per_kind": per_kind,
            "prepare_s": prepare_s, "fly_s": fly_s,
            "diagnose_s_per_flight_hour": diag_s / (runs * cfg.duration_s / 3600),
            "diagnose_s_per_faulted_run": fdiag / m}


def describe(r: dict) -> None:
    def f(x, fmt="{:.3f}"):
        return "-" if x is None else fmt.format(x)

    print(f"monitor design at {r['budget_per_hour']:g} false alarms/h: {r['flight_hours']:.1f} "
          f"fault-free flight hours, {r['faulted_runs']} faulted runs")
    print(f"  false alarms {r['false_alarms']} -> {r['false_alarms_per_hour']:.3f}/h "
          f"(95% upper {r['false_alarms_per_hour_upper95']:.3f}/h)")
    print(f"  {'subset':<26} runs  det    med s  p95 s  iso    est err")
    for name, a in [("jam/runaway/float >= 2 deg", r["targets_subset"]),
                    ("all faulted", r["all_faulted"])] + list(r["per_kind"].items()):
        print(f"  {name:<26} {a['runs']:>4}  {f(a['detection_rate'])}  "
              f"{f(a['median_delay_s'], '{:.2f}'):>5}  {f(a['p95_delay_s'], '{:.2f}'):>5}  "
              f"{f(a['isolation_accuracy'])}  {f(a['estimate_error_median'])}")
    print(f"  cost: prepare {r['prepare_s']:.1f} s, diagnose {r['diagnose_s_per_flight_hour']:.2f} s "
          f"per fault-free flight hour, {r['diagnose_s_per_faulted_run'] * 1e3:.0f} ms per faulted "
          f"run (flying the runs: {r['fly_s']:.0f} s)")


def main(argv=None) -> int:
    from bench import bench_main

    return bench_main(measure, describe, "python -m bench.fdi_monitor",
                      "the monitor design alone on range runs", argv)


if __name__ == "__main__":
    raise SystemExit(main())
