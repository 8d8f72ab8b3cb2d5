"""JSBSim's F-16 beside faultcast's lo-fi model, and what flying it costs.

``python -m bench.jsbsim [--json] [--runs N]`` prints:

* the level trim at 500 ft/s and 15,000 ft of faultcast's lo-fi model (the designer's)
  and of JSBSim's F-16 (its own trim, gear up): alpha, pitch, elevator, thrust, throttle;
  their weights, centres of gravity (fraction of the mean chord; JSBSim's from its cg's
  distance to its aerodynamic reference point, which carries the textbook's moment
  reference at 0.35 chord) and inertias;
* the cost of ``fly --truth jsbsim``: over ``N`` runs (default 10) of the benchmark's
  flight (30 s at 100 Hz, moderate turbulence, pitch and roll doublets), the median time
  inside JSBSim's own stepping (``FGFDMExec.run``), its loading and trim, and the whole
  run, and what the adapter adds as a share of the stepping (the median over the runs
  of each run's share); and the largest difference between a run's record read through
  the adapter's property nodes and read property by property by name (0: the same
  numbers). The machine is shared: quote ``uptime`` with the figures.
"""
from __future__ import annotations

import argparse
import json
import sys


def model_figures():
    """(faultcast lo-fi, JSBSim) figures at 500 ft/s, 15,000 ft."""
    from models.f16 import F16Parameters
    from toolbox.flight.jsbsim_truth import JSBSimF16
    from toolbox.flight.trim import trim

    prm = F16Parameters()
    op = trim(500.0, 15000.0)
    s = op.summary()
    ours = {"alpha_deg": s["alpha_deg"], "theta_deg": s["theta_deg"],
            "elevator_deg": s["elevator_deg"], "thrust_lbf": s["thrust_lbf"],
            "weight_lbf": prm.mass_slug * prm.g_fps2, "cg_chord": prm.xcg,
            "jx_slugft2": prm.jx_slugft2, "jy_slugft2": prm.jy_slugft2,
            "jz_slugft2": prm.jz_slugft2, "jxz_slugft2": prm.jxz_slugft2}
    ex = JSBSimF16(0.01)
    t = ex.reset(500.0, 15000.0)
    f = ex.fdm
    theirs = {"alpha_deg": t["alpha_deg"], "theta_deg": t["theta_deg"],
              "elevator_deg": t["elevator_deg"], "thrust_lbf": t["thrust_lbf"],
              "throttle": t["throttle"], "weight_lbf": t["weight_lbf"],
              "cg_chord": prm.xcg_ref + t["cg_chord"],
              "jx_slugft2": f["inertia/ixx-slugs_ft2"], "jy_slugft2": f["inertia/iyy-slugs_ft2"],
              "jz_slugft2": f["inertia/izz-slugs_ft2"], "jxz_slugft2": f["inertia/ixz-slugs_ft2"],
              "cg_to_aero_rp_z_in": f["metrics/aero-rp-z-in"] - f["inertia/cg-z-in"]}
    return ours, theirs


def stepping(runs: int = 10):
    """Median seconds per 30 s run: JSBSim's stepping, load+trim, the whole run."""
    import numpy as np

    from toolbox.fdi.benchmark.campaign import default_range_config
    from toolbox.flight.jsbsim_truth import fly_jsbsim

    cfg = default_range_config()
    fly_jsbsim(cfg, 0, 0)      # warm: imports, first load
    rec = [fly_jsbsim(cfg, 0, i) for i in range(int(runs))]
    agree = by_name_difference(cfg)
    step = np.array([r.step_s for r in rec])
    own = np.array([r.jsbsim_s for r in rec])
    total = np.array([r.total_s for r in rec])
    return {"runs": int(runs), "steps_per_run": int(cfg.steps),
            "jsbsim_step_s": float(np.median(step)),
            "jsbsim_load_trim_s": float(np.median(own - step)),
            "run_total_s": float(np.median(total)),
            "adapter_s": float(np.median(total - own)),
            "adapter_share_of_stepping": float(np.median((total - own) / step)),
            "adapter_share_of_jsbsim": float(np.median((total - own) / own)),
            "adapter_share_of_stepping_runs": [float(x) for x in (total - own) / step],
            "record_vs_by_name_max_abs": agree,
            "load_average_1min": _load()}


def by_name_difference(cfg) -> float:
    """The largest difference between a run's record read through the adapter's cached
    property nodes and the same run read property by property by name (JSBSim's own
    lookup), over every recorded array, fault-free and with an elevator jam (0: the
    same numbers)."""
    import numpy as np

    from toolbox.flight.failures import ActuatorFailure
    from toolbox.flight.jsbsim_truth import JSBSimF16, fly_jsbsim

    worst = 0.0
    for fails in ((), [ActuatorFailure("jam", ("elevator",), onset_s=10.0, offset_deg=2.0)]):
        ref = JSBSimF16(cfg.dt_s)
        ref.read_by_name()
        a = fly_jsbsim(cfg, 0, 1, failures=fails)
        b = fly_jsbsim(cfg, 0, 1, failures=fails, executive=ref)
        for k in ("truth", "measurements", "commands", "positions", "thrust_lbf", "intended"):
            worst = max(worst, float(np.max(np.abs(getattr(a, k) - getattr(b, k)))))
    return worst


def _load():
    """The machine's 1-minute load average (None where the system does not say)."""
    import os

    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return None


def main(argv=None) -> int:
    from toolbox.flight.jsbsim_truth import jsbsim_available

    p = argparse.ArgumentParser(prog="python -m bench.jsbsim", description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    why = jsbsim_available()
    if why is not None:
        print(f"bench.jsbsim: {why}", file=sys.stderr)
        return 2
    ours, theirs = model_figures()
    cost = stepping(a.runs)
    if a.json:
        print(json.dumps({"faultcast_lofi": ours, "jsbsim": theirs, "cost": cost}, indent=2))
        return 0
    print("at 500 ft/s, 15,000 ft        faultcast lo-fi      JSBSim F-16")
    for k in ("alpha_deg", "theta_deg", "elevator_deg", "thrust_lbf", "throttle", "weight_lbf",
              "cg_chord", "jx_slugft2", "jy_slugft2", "jz_slugft2", "jxz_slugft2",
              "cg_to_aero_rp_z_in"):
        a_, b_ = ours.get(k), theirs.get(k)
        fa = "-" if a_ is None else f"{a_:.4g}"
        fb = "-" if b_ is None else f"{b_:.4g}"
        print(f"  {k:24s} {fa:>16s} {fb:>16s}")
    print(f"fly --truth jsbsim, median of {cost['runs']} runs of {cost['steps_per_run']} steps: "
          f"JSBSim stepping {cost['jsbsim_step_s']:.3f} s, its load and trim "
          f"{cost['jsbsim_load_trim_s']:.3f} s; the whole run {cost['run_total_s']:.3f} s; the "
          f"adapter adds {cost['adapter_s']:.3f} s = {100 * cost['adapter_share_of_stepping']:.0f}% "
          f"of the stepping ({100 * cost['adapter_share_of_jsbsim']:.0f}% of JSBSim's own time)"
          + (f"; load average {cost['load_average_1min']:.1f}"
             if cost["load_average_1min"] is not None else ""))
    print(f"  the record by property nodes against by property name: largest difference "
          f"{cost['record_vs_by_name_max_abs']:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
