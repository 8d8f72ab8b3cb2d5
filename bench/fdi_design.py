"""FDI design benchmark: do the false-alarm budgets hold, and what does the EKF cost?

1. White Gaussian residuals (6 channels, 0.1 s): alarms per hour of each decision rule at
   its budget, over ``WHITE_HOURS`` simulated hours, with the exact 95 % Poisson interval.
2. The nonlinear F-16 at the source's operating point (RK4 at 0.01 s, command noise
   calibrated to the +-2 deg band), steady-state Kalman innovations, fault-free 60 s runs
   making ``PLANT_HOURS`` flight hours: alarms per hour of each rule at its budget. The
   innovations are white only to first order (the plant is nonlinear), so this measures
   the budget on the real residual rather than on its law.
3. The parity-residual bank (six outputs) on the same plant: alarm episodes per hour of
   each residual under the bound rule of ``ResidualBank.diagnose`` (at most the budget).
4. EKF: median time per filter step (interpreted and compiled), and the diagnosability
   analysis' wall time.

``python -m bench.fdi_design [--quick] [--budget PER_HOUR] [--hours SCALE] [--json]``. The machine is shared: compare ratios.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

BUDGET_PER_H = 10.0     # high enough for a tight interval in a few hours
WHITE_HOURS = 50.0
PLANT_HOURS = 20.0
BANK_HOURS = 5.0
SEED = 7101


def white(hours: float, budget: float = BUDGET_PER_H) -> dict:
    from toolbox.fdi.decision.rules import Decision, poisson_rate_interval

    rng = np.random.default_rng(SEED)
    n = int(hours * 36000)
    z = rng.standard_normal((10, n // 10, 6))
    out = {}
    for rule in ("chi2", "cusum", "glr"):
        d = Decision(rule, budget, 0.1, 5)
        k = int(np.sum(d.detect(z).n_alarms))
        rate, lo, hi = poisson_rate_interval(k, hours)
        out[rule] = {"alarms": k, "per_hour": rate, "lower95": lo, "upper95": hi}
    return out


def plant(hours: float, budget: float = BUDGET_PER_H) -> dict:
    from toolbox.fdi.decision.rules import Decision, poisson_rate_interval
    from toolbox.fdi.residuals.plant import FDIPlant
    from toolbox.flight.trim import trim

    op = trim(500.0, 15000.0)
    pl = FDIPlant(op, duration_s=60.0)
    runs = int(round(hours * 60))
    counts = {r: 0 for r in ("chi2", "cusum", "glr")}
    nis = []
    t0 = time.perf_counter()
    for start in range(0, runs, 60):
        b = min(60, runs - start)
        rngs = [np.random.default_rng([SEED, start + i]) for i in range(b)]
        Y = pl.measurements(rngs, [()] * b)
        res = pl.innovations(Y)
        nis.append(np.mean(np.sum(res.normalized ** 2, axis=-1)))
        for rule in counts:
            counts[rule] += int(np.sum(Decision(rule, budget, 0.1, 5).detect(res.normalized).n_alarms))
    wall = time.perf_counter() - t0
    out = {"flight_hours": runs / 60.0, "wall_s": wall, "mean_nis": float(np.mean(nis))}
    for rule, k in counts.items():
        rate, lo, hi = poisson_rate_interval(k, runs / 60.0)
        out[rule] = {"alarms": k, "per_hour": rate, "lower95": lo, "upper95": hi}
    return out


def bank(hours: float, budget: float = BUDGET_PER_H) -> dict:
    """Fault-free alarm episodes per hour of each parity residual (six outputs) through
    :meth:`ResidualBank.diagnose`'s rule (a per-hour bound)."""
    from scipy import stats

    from toolbox.fdi.decision.rules import alarm_episode_starts, poisson_rate_interval
    from toolbox.fdi.residuals.decoupling import design_bank
    from toolbox.fdi.residuals.plant import FDIPlant, NoiseModel
    from toolbox.flight.linearize import linearize
    from toolbox.flight.trim import trim

    op = trim(500.0, 15000.0)
    pl = FDIPlant(op, duration_s=60.0)
    bk = design_bank(linearize(op, with_actuators=True),
                     noise=NoiseModel(surface_std_deg=pl.surface_std_deg))
    a = budget * 0.1 / 3600.0
    runs = int(round(hours * 60))
    cnt = {r.name: 0 for r in bk.bank}
    for start in range(0, runs, 60):
        b = min(60, runs - start)
        Ys = pl.measurements([np.random.default_rng([SEED, 1, start + i]) for i in range(b)],
                             [()] * b) - pl.nominal
        for Y in Ys:
            st = bk.window_statistics(Y, window=5)
            for r in bk.bank:
                eta = stats.chi2.isf(a, bk.window_dof(r, 5))
                cnt[r.name] += int(alarm_episode_starts(st[r.name], eta).sum())
    out = {"flight_hours": runs / 60.0}
    for name, k in cnt.items():
        rate, lo, hi = poisson_rate_interval(k, runs / 60.0)
        out[name] = {"alarms": k, "per_hour": rate, "lower95": lo, "upper95": hi}
    return out


def ekf_speed(steps: int = 200) -> dict:
    from toolbox.fdi.residuals.ekf import ExtendedKalman, simulate_measurements
    from toolbox.fdi.analysis.diagnosability import analyse
    from toolbox.flight.trim import trim

    op = trim(500.0, 15000.0)
    Y, U = simulate_measurements(op, np.zeros((steps, 4)), np.random.default_rng(SEED))
    out = {}
    for compiled in (False, True):
        t0 = time.perf_counter()
        ekf = ExtendedKalman(op, compiled=compiled)
        build = time.perf_counter() - t0
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            ekf.run(Y, U)
            times.append((time.perf_counter() - t0) / steps)
        out["compiled" if compiled else "interpreted"] = {"build_s": build,
                                                           "median_ms_per_step": 1e3 * float(np.median(times))}
    t0 = time.perf_counter()
    analyse(op)
    out["analyse_s"] = time.perf_counter() - t0
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tenth of the hours")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--budget", type=float, default=BUDGET_PER_H, help="false alarms per hour")
    ap.add_argument("--hours", type=float, default=1.0, help="scale the simulated hours")
    a = ap.parse_args(argv)
    f = (0.1 if a.quick else 1.0) * a.hours
    res = {"budget_per_hour": a.budget, "white": white(WHITE_HOURS * f, a.budget),
           "plant_kalman": plant(PLANT_HOURS * f, a.budget),
           "parity_bank": bank(BANK_HOURS * f, a.budget), "ekf": ekf_speed()}
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"budget {a.budget:g} false alarms per hour, window 5 x 0.1 s, 10 tests/s")
    for key, label in (("white", f"white residuals, {WHITE_HOURS * f:g} h"),
                       ("plant_kalman", f"F-16 Kalman innovations, {res['plant_kalman']['flight_hours']:g} "
                                        f"flight hours (mean NIS {res['plant_kalman']['mean_nis']:.3f}, 6 expected)")):
        print(label)
        for rule in ("chi2", "cusum", "glr"):
            r = res[key][rule]
            print(f"  {rule:>6}: {r['per_hour']:.2f} per hour  [{r['lower95']:.2f}, {r['upper95']:.2f}]  "
                  f"({r['alarms']} alarms)")
    pb = res["parity_bank"]
    print(f"parity residual bank (six outputs), {pb['flight_hours']:g} flight hours, bound rule:")
    for name, r in pb.items():
        if isinstance(r, dict):
            print(f"  {name:>15}: {r['per_hour']:.2f} per hour  [{r['lower95']:.2f}, {r['upper95']:.2f}]")
    e = res["ekf"]
    print(f"EKF: interpreted {e['interpreted']['median_ms_per_step']:.2f} ms/step, compiled "
          f"{e['compiled']['median_ms_per_step']:.2f} ms/step (build {e['compiled']['build_s']:.1f} s); "
          f"analyse {e['analyse_s']:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
