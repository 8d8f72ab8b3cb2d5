"""The campaigns of :mod:`studies.fdi_detection` and the statistics gathered from them:
their seeds and sizes, Table 4 at a flight condition, the fault-free false alarms, a
residual pass over many runs (CUSUM, disjoint windows at several Pf, autocorrelation,
whitened energy along the run), the white-residual reference, and the rows of the
study's tables."""
from __future__ import annotations

from typing import Dict

import numpy as np
import pandas as pd
from scipy import stats

from toolbox.fdi.decision.cusum import cusum_detect
from toolbox.fdi.decision.detection import (chi2_threshold, count_alarm_episodes,
                                            disjoint_window_statistic, whiten)
from toolbox.fdi.thesis.campaign import fault_free_specs, make_specs
from toolbox.fdi.thesis.faults import FAULT_CODES
from toolbox.fdi.thesis.pipeline import FDIConfig, calibrate, plant_for, run_fdi_campaign, simulate_runs
from toolbox.fdi.thesis.summaries import (clopper_pearson, detection_summary, false_alarm_summary,
                                          poisson_interval)
from toolbox.parallel import parallel_map

#: the source's Table 4 (detection time in s, faults from 5.0 s)
SOURCE_TABLE4 = {"F1": 5.2, "F2": 5.1, "F3": 5.2, "F4": 5.1, "F5": 5.2, "F6": 5.1, "F7": 5.1}
CODES = tuple(FAULT_CODES)
RESIDUALS = ("open-loop", "kalman")
ONSET_S = 5.0
#: campaign seeds (calibration uses seeds of its own inside toolbox.fdi.thesis.pipeline)
SEED_TABLE4 = 3001
SEED_FREE = 3002
SEED_PLOTS = 3003
SEED_WHITE = 3004
#: CUSUM: target mean time between false alarms (s) and the covariance inflation it is tuned to
CUSUM_MTBFA_S = 600.0
CUSUM_RHO = 4.0
PF_SWEEP = (0.1, 0.01, 0.001)
MAX_LAG = 30


# ------------------------------------------------------------------ residual pass
def _pass_batch(job):
    """Statistics of a batch of runs for both residual generators (picklable worker).

    Returns per-run CUSUM first-alarm times, disjoint-window exceedance counts at the
    Pf of :data:`PF_SWEEP`, and sums for the autocorrelation and the mean whitened
    energy per sample time (aggregated by the caller).
    """
    cfg, cal, specs, arm_s = job
    Y, R, _ = simulate_runs(cfg, specs)
    E = plant_for(cfg).innovations(Y).innovations
    out = {}
    for name, r in (("open-loop", R), ("kalman", E)):
        V = cal.V(name)
        p = r.shape[-1]
        z = whiten(r, V)
        q = (z * z).sum(-1)
        dis = disjoint_window_statistic(r, V, cfg.window)
        exceed = {pf: int((dis > chi2_threshold(pf, cfg.window * p)).sum()) for pf in PF_SWEEP}
        cu = cusum_detect(r, V, dt_s=cfg.sample_s, mtbfa_s=CUSUM_MTBFA_S,
                          variance_ratio=CUSUM_RHO, t0_s=cfg.sample_s, arm_time_s=arm_s)
        n = r.shape[1]
        x = z  # whitened residual: channels on a common scale
        ac = np.array([(x[:, l:] * x[:, :n - l]).sum(axis=(0, 1)) for l in range(MAX_LAG + 1)])
        cnt = np.array([x.shape[0] * (n - l) for l in range(MAX_LAG + 1)], float)
        out[name] = {"cusum_t": np.atleast_1d(cu.detection_time_s), "cusum_h": cu.threshold,
                     "cusum_lorden": cu.lorden_threshold, "n_dis": int(dis.size),
                     "exceed": exceed, "ac_sum": ac, "ac_cnt": cnt, "q_sum": q.sum(0),
                     "runs": int(r.shape[0])}
    return out


def residual_pass(cfg, cal, specs, arm_s=0.0, progress=None, batch=50) -> Dict[str, dict]:
    """Run :func:`_pass_batch` over ``specs`` in parallel and aggregate."""
    jobs = [(cfg, cal, tuple(specs[i:i + batch]), arm_s) for i in range(0, len(specs), batch)]
    parts = parallel_map(_pass_batch, jobs, desc="residual statistics", progress=progress)
    agg = {}
    for name in RESIDUALS:
        ps = [pt[name] for pt in parts]
        agg[name] = {
            "cusum_t": np.concatenate([p["cusum_t"] for p in ps]),
            "cusum_h": ps[0]["cusum_h"], "cusum_lorden": ps[0]["cusum_lorden"],
            "n_dis": sum(p["n_dis"] for p in ps),
            "exceed": {pf: sum(p["exceed"][pf] for p in ps) for pf in PF_SWEEP},
            "ac": sum(p["ac_sum"] for p in ps) / sum(p["ac_cnt"] for p in ps)[:, None],
            "q_mean": sum(p["q_sum"] for p in ps) / sum(p["runs"] for p in ps),
            "runs": sum(p["runs"] for p in ps),
        }
        agg[name]["ac"] = agg[name]["ac"] / agg[name]["ac"][0]
    return agg


# ------------------------------------------------------------------ tables
def _table4(cfgs_cal, n_runs, progress):
    """Detection of F1..F7 lock faults from 5 s, both residual generators."""
    cfg, cal = cfgs_cal
    rows, frames = {}, []
    for res in RESIDUALS:
        specs = make_specs(SEED_TABLE4, n_runs, list(CODES), ("lock",), (ONSET_S,),
                           duration_s=cfg.duration_s, residual=res)
        df = run_fdi_campaign(cfg, cal, specs, progress=progress)
        frames.append(df)
        summ = detection_summary(df).set_index("fault_code")
        first = df[df["index"] % n_runs == 0].set_index("fault_code")["detection_time_s"]
        rows[res] = (summ, first)
    out = pd.DataFrame(index=pd.Index(CODES, name="fault"))
    out["source (s)"] = [SOURCE_TABLE4[c] for c in CODES]
    for res in RESIDUALS:
        summ, first = rows[res]
        tag = "open-loop" if res == "open-loop" else "Kalman"
        out[f"{tag}: first run (s)"] = first.reindex(CODES).to_numpy()
        out[f"{tag}: detected"] = [f"{int(summ.loc[c, 'detected'])}/{int(summ.loc[c, 'runs'])}"
                                   for c in CODES]
        out[f"{tag}: median delay (s)"] = summ["median_delay_s"].reindex(CODES).to_numpy()
        out[f"{tag}: max delay (s)"] = summ["max_delay_s"].reindex(CODES).to_numpy()
    return out, pd.concat(frames, ignore_index=True)


def rate_relation(rate: float, reference: float) -> str:
    """How ``rate`` compares with ``reference``, in words chosen by their ratio: "far
    above" (10x or more), "above" (2x), "near" (within a factor 2), "below", "far below"
    (a tenth or less)."""
    if not (np.isfinite(rate) and np.isfinite(reference)) or reference <= 0:
        return "beside"
    r = rate / reference
    if r >= 10:
        return "far above"
    if r >= 2:
        return "above"
    if r > 0.5:
        return "near"
    return "below" if r > 0.1 else "far below"


def first_sample_text(df: pd.DataFrame, sample_s: float) -> str:
    """Whether every fault code was detected at the first sample after its onset, from
    the runs (columns ``fault_code``, ``detected``, ``delay_s``): the codes that took
    longer are named with their largest delay."""
    det = df[df["detected"].astype(bool)]
    if not len(det):
        return "No run was detected."
    worst = det.groupby("fault_code")["delay_s"].max()
    late = worst[worst > sample_s + 1e-9]
    missed = sorted(set(df["fault_code"]) - set(det["fault_code"]))
    if not len(late) and not missed:
        return f"Every code was detected at the first sample after the onset ({sample_s:g} s) or earlier."
    out = []
    if len(late):
        out.append("Detected later than the first sample: "
                   + ", ".join(f"{c} (up to {d:.1f} s)" for c, d in late.items()) + ".")
    if missed:
        out.append(f"Never detected: {', '.join(missed)}.")
    return " ".join(out)


def _white_reference(n_runs: int, n_samples: int, window: int, pf: float, dt_s: float):
    """Episodes per hour of the same test on a truly white Gaussian residual (6 outputs)."""
    rng = np.random.default_rng(SEED_WHITE)
    eps = chi2_threshold(pf, window * 6)
    k, done = 0, 0
    while done < n_runs:
        b = min(1000, n_runs - done)
        q = rng.chisquare(6, size=(b, n_samples))
        c = np.cumsum(q, axis=1)
        stat = np.full(q.shape, np.nan)
        stat[:, window - 1] = c[:, window - 1]
        stat[:, window:] = c[:, window:] - c[:, :-window]
        k += int(count_alarm_episodes(stat, eps, window - 1).sum())
        done += b
    hours = n_runs * (n_samples - window + 1) * dt_s / 3600.0
    lo, hi = poisson_interval(k, hours)
    return k / hours, lo, hi, n_runs


def _false_alarm_rows(fa: Dict[str, dict], white, cfg) -> pd.DataFrame:
    rows = []
    for res in RESIDUALS:
        s = fa[res]
        rows.append({
            "residual": res, "runs": s["runs"], "flight hours": s["flight_hours"],
            "alarm episodes": s["alarm_episodes"],
            "false alarms per hour": s["false_alarms_per_hour"],
            "95% low": s["fa_per_hour_lo"], "95% high": s["fa_per_hour_hi"],
            "runs with an alarm": s["runs_with_alarm_fraction"],
            "disjoint windows > eps": s["disjoint_exceed_fraction"],
            "disjoint 95% low": s["disjoint_lo"], "disjoint 95% high": s["disjoint_hi"],
            "all tests > eps": s["exceed_fraction"]})
    rate, lo, hi, n = white
    eps = chi2_threshold(cfg.pf, cfg.window * 6)
    # fraction of runs with an alarm for the white reference is not computed; left blank
    rows.append({"residual": f"white Gaussian reference ({n} runs)", "runs": n,
                 "flight hours": float("nan"), "alarm episodes": float("nan"),
                 "false alarms per hour": rate, "95% low": lo, "95% high": hi,
                 "runs with an alarm": float("nan"), "disjoint windows > eps": cfg.pf,
                 "disjoint 95% low": float("nan"), "disjoint 95% high": float("nan"),
                 "all tests > eps": cfg.pf})
    rows.append({"residual": "fully correlated limit (I = N q, q ~ chi2(6))", "runs": float("nan"),
                 "flight hours": float("nan"), "alarm episodes": float("nan"),
                 "false alarms per hour": float("nan"), "95% low": float("nan"),
                 "95% high": float("nan"), "runs with an alarm": float("nan"),
                 "disjoint windows > eps": float(stats.chi2.sf(eps / cfg.window, 6)),
                 "disjoint 95% low": float("nan"), "disjoint 95% high": float("nan"),
                 "all tests > eps": float(stats.chi2.sf(eps / cfg.window, 6))})
    return pd.DataFrame(rows).set_index("residual")


def _cusum_rows(agg_free, agg_fault, duration_s, fault_specs, n_runs) -> pd.DataFrame:
    rows = []
    for res in RESIDUALS:
        t = agg_free[res]["cusum_t"]
        k = int(np.isfinite(t).sum())
        exposure_h = float(np.where(np.isfinite(t), t, duration_s).sum()) / 3600.0
        lo, hi = poisson_interval(k, exposure_h)
        tf = agg_fault[res]["cusum_t"]
        delays = tf - ONSET_S
        codes = np.array([s.fault_code for s in fault_specs])
        row = {"residual": res, "threshold h": agg_free[res]["cusum_h"],
               "Lorden h = ln(T/dt)": agg_free[res]["cusum_lorden"],
               "target false alarms per hour": 3600.0 / CUSUM_MTBFA_S,
               "false alarms per hour": k / exposure_h, "95% low": lo, "95% high": hi,
               "fault-free runs": agg_free[res]["runs"]}
        for c in CODES:
            d = delays[codes == c]
            row[f"{c} median delay (s)"] = float(np.nanmedian(d)) if np.isfinite(d).any() else float("nan")
        row["faults detected"] = f"{int(np.isfinite(tf).sum())}/{tf.size}"
        rows.append(row)
    return pd.DataFrame(rows).set_index("residual")


def _pf_sweep_rows(agg) -> pd.DataFrame:
    rows = []
    for res in RESIDUALS:
        n = agg[res]["n_dis"]
        for pf in PF_SWEEP:
            k = agg[res]["exceed"][pf]
            lo, hi = clopper_pearson(k, n)
            rows.append({"residual": res, "Pf": pf, "windows": n, "exceed": k,
                         "fraction": k / n, "95% low": lo, "95% high": hi,
                         "Pf inside interval": bool(lo <= pf <= hi)})
    return pd.DataFrame(rows).set_index(["residual", "Pf"])


# ------------------------------------------------------------------ one flight condition
def _condition_block(cfg: FDIConfig, n_table4: int, n_free: int, progress):
    """Calibrate, Table 4 and false alarms at one flight condition."""
    cal = calibrate(cfg)
    t4, df4 = _table4((cfg, cal), n_table4, progress)
    fa, dfs = {}, []
    for res in RESIDUALS:
        specs = fault_free_specs(SEED_FREE, n_free, cfg.duration_s, res)
        df = run_fdi_campaign(cfg, cal, specs, progress=progress)
        fa[res] = false_alarm_summary(df)
        dfs.append(df)
    return cal, t4, df4, fa, pd.concat(dfs, ignore_index=True)
