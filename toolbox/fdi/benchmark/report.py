"""The scoreboard of a benchmark run: table, JSON, per-kind tables (actuator kinds and
``sensor:<kind>``), per sensor and kind, the isolation confusion table and its
look-alike pairs, detection against size (with its plot), the targets, and the files
``--out`` writes."""
from __future__ import annotations

import os
from dataclasses import asdict
from pathlib import Path
from typing import Dict

import numpy as np
import pandas as pd

from toolbox.fdi.benchmark.scoring import (SIZE_UNITS, confusion, detection_by_size,
                                           look_alikes, summarise, summarise_by, targets)

__all__ = ["SCOREBOARD_KEYS", "scoreboard", "benchmark_json", "plot_detection_by_size",
           "write_outputs", "format_table"]

#: the leading keys of each design's row, in order
SCOREBOARD_KEYS = ("false_alarms_per_hour", "false_alarms_per_hour_upper95", "detection_rate",
                   "median_delay_s", "p95_delay_s", "isolation_accuracy",
                   "isolation_accuracy_lower95", "estimate_error_median")


def _clean(v):
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else None
    return v


def _design_frame(run, name: str) -> pd.DataFrame:
    s = run.scores
    return s[s["design"] == name]


def _s_iso(run, name: str):
    return getattr(run, "sensor_isolable", {}).get(name, ())


def _read(run, name: str):
    """The signals design ``name`` reads (None when the run does not say)."""
    s = getattr(run, "sensors", {}).get(name)
    return tuple(s) if s else None


def scoreboard(run) -> pd.DataFrame:
    """One row per design (in the order asked; the thesis first when present), the
    leading columns first."""
    order = sorted(run.designs, key=lambda n: (n != "thesis", run.designs.index(n)))
    rows = []
    for n in order:
        s = summarise(_design_frame(run, n), run.isolable[n], _s_iso(run, n), _read(run, n))
        rows.append(dict({"design": n}, **{k: s.get(k) for k in SCOREBOARD_KEYS},
                         false_alarms=s["false_alarms"], loe_error_median=s.get("loe_error_median"),
                         surface_accuracy=s.get("surface_accuracy"),
                         isolation_runs=s.get("isolation_runs"),
                         sensor_detection_rate=s.get("sensor_detection_rate"),
                         sensor_detection_rate_all_signals=s.get("sensor_detection_rate_all_signals"),
                         sensor_isolation_accuracy=s.get("sensor_isolation_accuracy")))
    return pd.DataFrame(rows).set_index("design")


def benchmark_json(run) -> Dict[str, object]:
    """``{"flight_hours", "runs", "designs": {NAME: {...}}}`` plus per kind, per size,
    targets, timings and the campaign."""
    order = list(scoreboard(run).index)
    designs, per_kind, per_surface, per_sensor, by_size, tg = {}, {}, {}, {}, {}, {}
    conf, alike = {}, {}
    hours = None
    for n in order:
        df = _design_frame(run, n)
        si = _s_iso(run, n)
        s = summarise(df, run.isolable[n], si, _read(run, n))
        hours = s["flight_hours"]
        designs[n] = dict({k: s.get(k) for k in SCOREBOARD_KEYS},
                          **{k: v for k, v in s.items() if k not in SCOREBOARD_KEYS
                             and k != "flight_hours"},
                          description=run.descriptions.get(n, ""),
                          sensors=list(getattr(run, "sensors", {}).get(n, ())),
                          uses_surface_positions=getattr(run, "uses_surface_positions", {}).get(n),
                          isolable_surfaces=list(run.isolable[n]),
                          isolable_sensor_faults=list(si),
                          diagnose_s=run.design_seconds.get(n),
                          diagnose_ms_per_run=1e3 * run.design_seconds.get(n, 0.0) / max(run.campaign.runs, 1))
        per_kind[n] = summarise_by(df, "kind", run.isolable[n], si, sensors=None)
        per_surface[n] = summarise_by(df, "surface", run.isolable[n])
        sens = df[df["faulty"] & df.get("sensor_fault", False)] if "sensor_fault" in df else df.iloc[:0]
        per_sensor[n] = {f"{sig}:{kind}": summarise_by(g, "kind", None, si, sensors=True)[f"sensor:{kind}"]
                         for (sig, kind), g in sens.groupby(["surface", "kind"], sort=True)}
        by_size[n] = detection_by_size(df).to_dict(orient="records")
        tg[n] = targets(df, run.isolable[n], run.elapsed_s, si, _read(run, n))
        cm = confusion(df)
        conf[n] = {str(t): {str(i): int(v) for i, v in row.items() if v}
                   for t, row in cm.iterrows()} if len(cm) else {}
        alike[n] = look_alikes(df)
    c = run.campaign
    camp = {"name": c.name, "seed": c.seed, "fault_free_runs": c.fault_free_runs,
            "faulted_runs": c.faulted_runs, "duration_s": float(c.rcfg.duration_s),
            "vt_fps": float(c.rcfg.vt_fps), "alt_ft": float(c.rcfg.alt_ft),
            "turbulence": str(getattr(c.rcfg.turbulence, "severity", "")),
            "manoeuvres": [asdict(m) for m in c.rcfg.manoeuvres],
            "uncertainty": bool(c.rcfg.uncertainty.enabled), "aero": c.rcfg.aero,
            "design_aero": c.rcfg.design_aero, "kinds": list(c.kinds),
            "surfaces": list(c.surfaces), "onset_s": list(c.onset_s),
            "jam_offset_deg": list(c.jam_offset_deg),
            "loe_effectiveness": list(c.loe_effectiveness),
            "osc_amplitude_deg": list(c.osc_amplitude_deg),
            "osc_frequency_hz": list(c.osc_frequency_hz), "size_units": SIZE_UNITS,
            "sensor_faulted_runs": int(getattr(c, "sensor_faulted_runs", 0)),
            "sensor_faults": [f"{a}:{b}" for a, b in getattr(c, "sensor_faults", ())],
            "sensor_sizes": {f"{a}:{b}": list(v) for (a, b), v in getattr(c, "sensor_sizes", ())},
            "actuator_tolerances": asdict(c.rcfg.actuators) if hasattr(c.rcfg, "actuators") else None}
    one = run.scores[run.scores["design"] == order[0]] if order else run.scores
    dep = one[one["departure_s"].notna()] if "departure_s" in one else one.iloc[:0]
    departures = {"runs": int(len(dep)), "fault_free_runs": int((~dep["faulty"]).sum()),
                  "per_kind": {str(k): int(v) for k, v in dep[dep["faulty"]].groupby("kind").size().items()},
                  "note": "runs that left the aerodynamic data or the envelope; they are cut "
                          "there: designs see nothing after it and the fault-free time stops"}
    return _clean({"flight_hours": hours, "runs": int(c.runs), "designs": designs,
                   "departures": departures,
                   "per_kind": per_kind, "per_surface": per_surface, "per_sensor": per_sensor,
                   "confusion": conf, "look_alikes": alike,
                   "detection_by_size": by_size, "targets": tg,
                   "targets_met": {n: tg[n]["all_met"] for n in order},
                   "elapsed_s": run.elapsed_s, "workers": run.workers,
                   "setup_s": run.setup_s, "fly_s": run.fly_s,
                   "fly_ms_per_run": 1e3 * run.fly_s / max(c.runs, 1),
                   "costs": _costs(run),
                   "false_alarms_per_hour_budget": run.budget,
                   "minimum_detectable_fault_deg": run.mdf_deg,
                   "minimum_detectable_sensor_fault": getattr(run, "mdf_sensor", {}),
                   "campaign": camp})


def _costs(run) -> dict:
    """Where the time went (:mod:`toolbox.fdi.benchmark.costs`): wall and CPU seconds
    per stage, the per-run stages' CPU milliseconds per run."""
    from toolbox.fdi.benchmark.costs import per_run_ms

    wall = dict(getattr(run, "stage_seconds", {}) or {})
    cpu = dict(getattr(run, "stage_cpu_s", {}) or {})
    return {"stage_wall_s": wall, "stage_cpu_s": cpu,
            "cpu_ms_per_run": per_run_ms(cpu, run.campaign.runs),
            "note": "CPU seconds per stage of the set-up (once) and of the runs (summed over "
                    "the workers); wall seconds stretch with the machine's load"}


def plot_detection_by_size(run, path=None):
    """Detection probability against fault size, one panel per failure kind, one line
    per design (95% intervals as bars); saved to ``path`` if given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = list(run.campaign.kinds)
    if getattr(run.campaign, "sensor_faulted_runs", 0):
        kinds += sorted({f"sensor:{k}" for _, k in run.campaign.sensor_faults})
    ncol = min(len(kinds), 5)
    nrow = -(-len(kinds) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 3.2 * nrow), squeeze=False,
                             sharey=True)
    styles = [("o", "-"), ("s", "--"), ("^", ":"), ("D", "-."), ("v", "-")]
    for ax in axes.ravel()[len(kinds):]:
        ax.set_visible(False)
    for ax, kind in zip(axes.ravel(), kinds):
        for j, n in enumerate(scoreboard(run).index):
            mk, ls = styles[j % len(styles)]
            t = detection_by_size(_design_frame(run, n))
            t = t[t["kind"] == kind] if len(t) else t
            if not len(t):
                continue
            p = t["detection_probability"].to_numpy()
            yerr = np.vstack([p - t["lower95"].to_numpy(), t["upper95"].to_numpy() - p])
            ax.errorbar(t["size_median"], p, yerr=yerr, marker=mk, linestyle=ls, capsize=2,
                        label=n, alpha=0.8, markersize=7 - j)
        ax.set_title(kind)
        ax.set_xlabel(f"fault size ({SIZE_UNITS.get(kind, '')})")
        ax.set_ylabel("detection probability")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    handles, labels = [], []
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        axes.ravel()[len(kinds) - 1].legend(handles, labels, fontsize=8, loc="lower right")
    nf = run.campaign.faulted_runs + getattr(run.campaign, "sensor_faulted_runs", 0)
    fig.suptitle(f"detection probability against fault size ({nf} faulted runs)", fontsize=10)
    fig.tight_layout()
    if path is not None:
        from toolbox.output import write_figure

        try:
            write_figure(fig, path, flag="--out", dpi=110)
        finally:
            plt.close(fig)
    return fig


def format_table(run) -> str:
    """The scoreboard as a fixed-width text table."""
    sb = scoreboard(run)

    def f(v, fmt):
        return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, fmt)

    head = (f"{'design':<10} {'FA/h':>8} {'FA/h up95':>9} {'det':>6} {'med s':>6} {'p95 s':>6} "
            f"{'iso':>6} {'iso lo95':>8} {'est err':>7} {'s det':>6} {'s iso':>6}")
    lines = [head]
    for n, r in sb.iterrows():
        lines.append(f"{n:<10} {f(r['false_alarms_per_hour'], '8.2f')} "
                     f"{f(r['false_alarms_per_hour_upper95'], '9.2f')} "
                     f"{f(r['detection_rate'], '6.3f')} {f(r['median_delay_s'], '6.2f')} "
                     f"{f(r['p95_delay_s'], '6.2f')} {f(r['isolation_accuracy'], '6.3f')} "
                     f"{f(r['isolation_accuracy_lower95'], '8.3f')} "
                     f"{f(r['estimate_error_median'], '7.2f')} "
                     f"{f(r['sensor_detection_rate'], '6.3f')} "
                     f"{f(r['sensor_isolation_accuracy'], '6.3f')}")
    return "\n".join(lines)


def _staged(write):
    """``write(run, out)`` made all-or-nothing: the files are written into a fresh
    hidden folder inside ``out`` and each is then renamed into ``out`` (an atomic
    replace); when anything fails (a full disk, an interrupt) the files already moved
    are removed again, the hidden folder goes, and a folder this call created is
    removed, so a failed write leaves no partial set of outputs."""
    import functools
    import shutil
    import tempfile

    @functools.wraps(write)
    def staged(run, out) -> Dict[str, str]:
        out = Path(out)
        created = not out.exists()
        out.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".outputs-", suffix=".partial", dir=out))
        moved = []
        try:
            files = dict(write(run, stage))
            for key, f in files.items():
                target = out / Path(f).relative_to(stage)
                os.replace(f, target)
                moved.append(target)
                files[key] = str(target)
            return files
        except BaseException:
            for t in moved:
                try:
                    os.unlink(t)
                except OSError:
                    pass
            shutil.rmtree(stage, ignore_errors=True)
            if created:
                try:
                    out.rmdir()
                except OSError:
                    pass
            raise
        finally:
            shutil.rmtree(stage, ignore_errors=True)

    return staged


@_staged
def write_outputs(run, out) -> Dict[str, str]:
    """``scoreboard.csv``, ``per_kind.csv``, ``detection_by_size.csv``, ``runs.csv`` (every
    run's score per design), ``benchmark.json`` and ``detection_by_size.png`` in ``out``."""
    import json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    sb = scoreboard(run)
    sb.to_csv(out / "scoreboard.csv")
    files["scoreboard"] = str(out / "scoreboard.csv")
    rows = []
    for n in sb.index:
        for kind, s in summarise_by(_design_frame(run, n), "kind", run.isolable[n],
                                    _s_iso(run, n), sensors=None).items():
            rows.append(dict({"design": n, "kind": kind}, **s))
    pd.DataFrame(rows).to_csv(out / "per_kind.csv", index=False)
    files["per_kind"] = str(out / "per_kind.csv")
    ds = [detection_by_size(_design_frame(run, n)).assign(design=n) for n in sb.index]
    pd.concat(ds, ignore_index=True).to_csv(out / "detection_by_size.csv", index=False)
    files["detection_by_size"] = str(out / "detection_by_size.csv")
    run.scores.to_csv(out / "runs.csv", index=False)
    files["runs"] = str(out / "runs.csv")
    cm = [confusion(_design_frame(run, n)).stack().rename("runs").reset_index().assign(design=n)
          for n in sb.index if len(confusion(_design_frame(run, n)))]
    (pd.concat(cm, ignore_index=True) if cm else pd.DataFrame(
        columns=["true", "isolated", "runs", "design"])).to_csv(out / "confusion.csv", index=False)
    files["confusion"] = str(out / "confusion.csv")
    (out / "benchmark.json").write_text(json.dumps(benchmark_json(run), indent=2))
    files["json"] = str(out / "benchmark.json")
    plot_detection_by_size(run, out / "detection_by_size.png")
    files["plot"] = str(out / "detection_by_size.png")
    return files
