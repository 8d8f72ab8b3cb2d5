"""Source ch. 3 reproduced: residuals of the F-16 with actuator faults (Figs. 8-16), the
windowed chi-square statistic I(k) (Figs. 9, 17), detection times (Table 4) for the
source's open-loop residual and for Kalman innovations, fault-free false alarms per
flight hour beside what Pf implies (with exact intervals and the reason the open-loop
test misses its nominal rate), a chi-square CUSUM beside the windowed test, and the same
pipeline from a fresh trim at a second flight condition (700 ft/s, 5,000 ft).

``python -m studies.fdi_detection --out DIR [--quick]``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from studies.fdi_detection_figures import _acf_figure, _ik_figure, _plt, _residual_figure
from studies.fdi_detection_runs import (CODES, CUSUM_MTBFA_S, CUSUM_RHO, ONSET_S, RESIDUALS,
                                        SEED_FREE, SEED_PLOTS, SEED_TABLE4, _condition_block,
                                        _cusum_rows, _false_alarm_rows, _pf_sweep_rows,
                                        _white_reference, first_sample_text, rate_relation,
                                        residual_pass)
from toolbox.fdi.decision.detection import chi2_detect, chi2_threshold
from toolbox.fdi.residuals.plant import RESIDUAL_OUTPUTS
from toolbox.fdi.thesis.campaign import fault_free_specs, make_specs
from toolbox.fdi.thesis.pipeline import FDIConfig, plant_for, simulate_runs
from toolbox.report.document import StudyReport, study_main

__all__ = ["run", "main", "rate_relation", "first_sample_text"]

TITLE = "Fault detection: residuals, chi-square test and false alarms (source ch. 3)"
SECOND_CONDITION = (700.0, 5000.0)


def run(out_dir: Path, quick: bool = False, progress=None) -> StudyReport:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    plt = _plt()
    n_table4 = 4 if quick else 40
    n_free = 150 if quick else 2000
    n_free2 = 60 if quick else 1000
    n_pass = 100 if quick else 2000
    n_white = 1000 if quick else 20000
    rep = StudyReport("fdi_detection", TITLE)

    # ---------------------------------------------------------------- set-up
    sizes = dict(calibration_runs=100, training_runs=10) if quick else {}
    cfg = FDIConfig(**sizes)
    cal, t4, df4, fa, dff = _condition_block(cfg, n_table4, n_free, progress)
    plant = plant_for(cfg)
    tr = cal.trim
    rep.text(
        f"Set-up as the source's section 3.2: the nonlinear F-16 (the *plant*, with white "
        f"noise on its surface commands and actuator faults) beside the nominal *model* "
        f"(noise-free, fed the trim inputs), trimmed wings-level at {cfg.vt_fps:g} ft/s and "
        f"{cfg.alt_ft:g} ft (alpha {tr['alpha_deg']:.3f} deg, elevator "
        f"{tr['elevator_deg']:.3f} deg, thrust {tr['thrust_lbf']:.1f} lbf; aileron and rudder "
        f"at 0). Runs of {cfg.duration_s:g} s, RK4 at {cfg.dt_s:g} s, residuals on phi, "
        f"theta, psi (deg) and p, q, r (deg/s) every {cfg.sample_s:g} s. Two residual "
        f"generators: the source's open-loop residual (plant minus model, eq. 3.1) and the "
        f"innovations of a steady-state Kalman filter designed on the CasADi linearisation. "
        f"The test is eq. (3.2): I(k) over N = {cfg.window} samples, {cfg.window * 6} degrees "
        f"of freedom, threshold chi2.ppf(1 - {cfg.pf:g}, {cfg.window * 6}) = "
        f"{chi2_threshold(cfg.pf, cfg.window * 6):.2f} (the source's 59.7, computed).\n\n"
        f"**Noise.** The source does not give its noise intensity, only that the fault-free "
        f"residuals stay within about +-2 (Fig. 8). Rule: each surface command carries "
        f"zero-mean Gaussian noise, redrawn every {cfg.noise.sample_s:g} s and held, with the "
        f"standard deviation set on the linearisation so that the fault-free phi residual's "
        f"{cfg.noise.band_sigma:g}-sigma band at the end of the run is +-{cfg.noise.band_deg:g} "
        f"deg. Result: **{cal.surface_std_deg:.4f} deg** on elevator, aileron and rudder "
        f"(thrust noise {cfg.noise.thrust_std_lbf:g} lbf), plus {cfg.noise.measurement_std:g} "
        f"(deg, deg/s) white measurement noise. The open-loop covariance V is estimated from "
        f"{cfg.calibration_runs} fault-free calibration runs (seeds of their own, pooled over "
        f"time); the Kalman test uses the filter's innovation covariance S."
        + (f"\n\n*Quick mode:* {n_table4} runs per code for Table 4, {n_free} fault-free runs "
           f"per residual for the false-alarm rates (the full study uses 40 and 2,000); the "
           f"intervals are correspondingly wider; calibration on 100 fault-free runs and 10 "
           f"training runs per code (200 and 20); residual plots for no fault, F1 and F2 only "
           f"(all seven codes in the full study)." if quick else ""))

    # ---------------------------------------------------------------- Figs. 8-16
    specs = [fault_free_specs(SEED_PLOTS, 1, cfg.duration_s, "open-loop")[0]] + \
        make_specs(SEED_PLOTS, 1, list(CODES), ("lock",), (ONSET_S,), duration_s=cfg.duration_s,
                   residual="open-loop", start_index=1)
    Y, R, dep = simulate_runs(cfg, specs)
    E = plant.innovations(Y).innovations
    t = plant.time_s
    det_o = chi2_detect(R, cal.V("open-loop"), dt_s=cfg.sample_s, window=cfg.window, pf=cfg.pf,
                        t0_s=cfg.sample_s)
    det_k = chi2_detect(E, cal.V("kalman"), dt_s=cfg.sample_s, window=cfg.window, pf=cfg.pf,
                        t0_s=cfg.sample_s)
    ex = []
    plot_codes = ("none", "F1", "F2") if quick else ("none",) + CODES
    for i, s in enumerate(specs):
        code = s.fault_code
        onset = s.onset_s if s.faulty else None
        td = det_o.detection_time_s[i] if s.faulty else None
        if code not in plot_codes:
            continue
        fig = _residual_figure(t, R[i], code, onset, td)
        src = "Fig. 8" if code == "none" else f"Figs. 10-16 ({code})"
        rep.savefig(f"Open-loop residuals, {'no fault' if code == 'none' else code + ' lock-in-place from 5 s'}"
                    f" (the source's {src}); dotted: onset, dashed red: first alarm"
                    + (f"; the aircraft leaves the aerodynamic data range at {dep[i]:.1f} s and "
                       f"the measurements are held from there" if np.isfinite(dep[i]) else "")
                    + ".", fig, out_dir, f"residuals_{code}.png", dpi=80 if quick else 110)
        plt.close(fig)
    for i, s in enumerate(specs):
        code = s.fault_code
        frame = pd.DataFrame(R[i], columns=[f"{n}_open_loop" for n in RESIDUAL_OUTPUTS])
        frame.insert(0, "time_s", t)
        frame.insert(0, "fault", code)
        for j, n in enumerate(RESIDUAL_OUTPUTS):
            frame[f"{n}_kalman"] = E[i, :, j]
        frame["I_open_loop"] = det_o.statistic[i]
        frame["I_kalman"] = det_k.statistic[i]
        ex.append(frame)
    pd.concat(ex).to_csv(out_dir / "example_runs.csv", index=False, float_format="%.6g")
    band = pd.DataFrame({"max |residual|": np.abs(R[0]).max(axis=0),
                         "std at the end (calibration rule)": np.nan},
                        index=pd.Index(RESIDUAL_OUTPUTS, name="residual"))
    sd = plant._output_std_per_unit() * cal.surface_std_deg
    band["std at the end (calibration rule)"] = sd
    band["3 sigma"] = 3 * sd
    rep.table("Fault-free run of Fig. 8: largest absolute residual over the run (deg, deg/s) "
              "beside the linearised standard deviation at 30 s; the source reports "
              "fluctuations within +-2.", band)
    i_f1 = 1 + CODES.index("F1")
    fig = _ik_figure(t, {("no fault", "open-loop"): det_o.statistic[0],
                         ("no fault", "kalman"): det_k.statistic[0],
                         ("F1 (elevator) from 5 s", "open-loop"): det_o.statistic[i_f1],
                         ("F1 (elevator) from 5 s", "kalman"): det_k.statistic[i_f1]},
                     det_o.threshold)
    rep.savefig("I(k) with the threshold 59.7, fault-free (the source's Fig. 9) and with an "
                "elevator lock from 5 s (Fig. 17), for both residual generators (log scale).",
                fig, out_dir, "ik.png")
    plt.close(fig)

    # ---------------------------------------------------------------- Table 4
    t4.to_csv(out_dir / "table4.csv", float_format="%.6g")
    df4.to_csv(out_dir / "table4_runs.csv", index=False, float_format="%.6g")
    rep.table(f"Table 4: detection time (s) of lock-in-place faults (stuck at 90% of the "
              f"upper limit) from {ONSET_S:g} s; the source's single run beside our first run, "
              f"and the median and maximum delay after the onset over {n_table4} seeds per "
              f"code, for the open-loop residual and the Kalman innovations.", t4)
    all_d = df4.loc[df4["detected"].astype(bool), "delay_s"]
    n_zero = int((all_d < 0.05).sum())
    zero_note = (f" {n_zero} run(s) show a delay of 0 s: I(k) was already above the threshold "
                 f"at the onset sample, i.e. an ongoing false alarm (the sample at the onset "
                 f"cannot yet show the fault); "
                 f"{int(df4['early_alarm'].sum())} of the {len(df4)} runs had a false alarm "
                 f"before the onset ({int(df4.loc[df4['residual'] == 'open-loop', 'early_alarm'].sum())} "
                 f"of them with the open-loop residual)." if n_zero else
                 f" {int(df4['early_alarm'].sum())} of the {len(df4)} runs had a false alarm before "
                 f"the onset.")
    rep.text(f"Every one of the {len(df4)} fault runs is "
             f"{'detected' if df4['detected'].all() else 'not detected in ' + str(int((~df4['detected'].astype(bool)).sum())) + ' cases'}"
             f"; delays {all_d.min():.2f}-{all_d.max():.2f} s after the onset (the source: "
             f"0.1-0.2 s). With the onset on a sample instant, {cfg.sample_s:g} s is the first "
             f"residual sample that can show the fault. {first_sample_text(df4, cfg.sample_s)}"
             + zero_note)

    # ---------------------------------------------------------------- false alarms
    free_specs = fault_free_specs(SEED_FREE, n_pass, cfg.duration_s, "kalman")
    agg = residual_pass(cfg, cal, free_specs, progress=progress)
    fault_specs = make_specs(SEED_TABLE4, n_table4, list(CODES), ("lock",), (ONSET_S,),
                             duration_s=cfg.duration_s)
    agg_fault = residual_pass(cfg, cal, fault_specs, arm_s=ONSET_S, progress=progress)
    white = _white_reference(n_white, plant.n_samples, cfg.window, cfg.pf, cfg.sample_s)
    fat = _false_alarm_rows(fa, white, cfg)
    fat.to_csv(out_dir / "false_alarms.csv", float_format="%.6g")
    dff.to_csv(out_dir / "fault_free_runs.csv", index=False, float_format="%.6g")
    s_o, s_k = fa["open-loop"], fa["kalman"]
    rep.table(f"Fault-free false alarms over {n_free} runs of {cfg.duration_s:g} s per residual "
              f"(the same noise draws for both), testing every sample: alarm episodes "
              f"(up-crossings) per flight hour with exact Poisson 95% intervals; the fraction "
              f"of non-overlapping 0.5 s windows above the threshold with Clopper-Pearson 95% "
              f"intervals (independent tests for a white residual: should hold Pf = {cfg.pf:g}); "
              f"the fraction of all tests above the threshold. Reference rows: the same test on "
              f"a simulated white Gaussian residual (what Pf implies for episodes when testing "
              f"every sample; Pf = {cfg.pf:g} per test gives between "
              f"{s_o['nominal_per_hour_disjoint']:.1f} and {s_o['nominal_exceed_per_hour']:.0f} per "
              f"hour), and the limit of a residual constant over the window.", fat)
    pfs = _pf_sweep_rows(agg)
    pfs.to_csv(out_dir / "pf_sweep.csv", float_format="%.6g")
    rep.table(f"Non-overlapping windows above chi2.ppf(1 - Pf, 30) at three Pf, over {n_pass} "
              f"fault-free runs (a second set of draws): the exceedance fraction with its "
              f"Clopper-Pearson 95% interval.", pfs)
    acf = pd.DataFrame({f"{res}: lag {lag * 0.1:.1f} s": agg[res]["ac"][lag]
                        for res in RESIDUALS for lag in (1, 5, 10)},
                       index=pd.Index(RESIDUAL_OUTPUTS, name="residual (whitened)"))
    blocks = np.array_split(np.arange(plant.n_samples), 10)
    energy = pd.DataFrame({res: [agg[res]["q_mean"][b].mean() / 6.0 for b in blocks]
                           for res in RESIDUALS},
                          index=pd.Index([f"{t[b[0]] - cfg.sample_s:.0f}-{t[b[-1]]:.0f} s"
                                          for b in blocks], name="part of the run"))
    acf.to_csv(out_dir / "autocorrelation.csv", float_format="%.6g")
    energy.to_csv(out_dir / "energy_vs_time.csv", float_format="%.6g")
    fig = _acf_figure(agg, t)
    rep.savefig("Why the open-loop test misses its nominal rate: autocorrelation of the "
                "whitened residuals (left: open loop, centre: Kalman innovations) and the mean "
                "whitened energy per output along the run (right; 1 for a white residual "
                "with covariance V).", fig, out_dir, "whiteness.png")
    plt.close(fig)
    rep.table("Autocorrelation of the whitened residuals at lags 0.1, 0.5 and 1 s.", acf)
    rep.table("Mean whitened energy E[R' V^-1 R] / 6 in each tenth of the run (1 for a "
              "stationary residual with covariance V).", energy)
    ac1 = agg["open-loop"]["ac"][1]
    rep.text(
        f"**Why the open-loop test does not hold its nominal rate.** The chi-square(30) law "
        f"of I(k) needs R white with covariance V. The open-loop residual is the aircraft's "
        f"response to the input noise, integrated by its slow modes (spiral, roll, Dutch roll, "
        f"phugoid): its lag-0.1 s autocorrelation is {ac1.min():.2f}-{ac1.max():.2f}, so the "
        f"five samples of a window are nearly the same sample and I(k) behaves like 5 q with "
        f"q ~ chi2(6) rather than chi2(30); the tail P(5 q > 59.7) = "
        f"{stats.chi2.sf(59.7 / 5, 6):.3f} is that limit. It is not stationary either: its "
        f"energy grows along the run ({energy['open-loop'].iloc[0]:.2f} of V in the first "
        f"tenth, {energy['open-loop'].iloc[-1]:.2f} in the last), while V is pooled over the "
        f"run. Measured: {s_o['disjoint_exceed_fraction']:.3f} of non-overlapping windows "
        f"exceed the threshold (Pf = {cfg.pf:g}) and {s_o['false_alarms_per_hour']:.0f} false "
        f"alarms per flight hour ({s_o['runs_with_alarm_fraction']:.0%} of 30 s runs alarm at "
        f"least once). The innovations of the Kalman filter are white (|autocorrelation| "
        f"<= {np.abs(agg['kalman']['ac'][1:]).max():.3f} at every lag to 3 s) with energy "
        f"{energy['kalman'].min():.3f}-{energy['kalman'].max():.3f} of S, and their test gives "
        f"{s_k['disjoint_exceed_fraction']:.2e} of windows above the threshold (95% "
        f"{s_k['disjoint_lo']:.2e}-{s_k['disjoint_hi']:.2e}) and "
        f"{s_k['false_alarms_per_hour']:.1f} alarms per hour (95% {s_k['fa_per_hour_lo']:.1f}-"
        f"{s_k['fa_per_hour_hi']:.1f}) beside {white[0]:.1f} per hour for a truly white "
        f"residual. The source saw no false alarm in its single 30 s run (Fig. 9); over many "
        f"runs the open-loop test alarms {rate_relation(s_o['false_alarms_per_hour'], white[0])} "
        f"the white residual's rate.")

    # ---------------------------------------------------------------- CUSUM
    cus = _cusum_rows(agg, agg_fault, cfg.duration_s, fault_specs, n_table4)
    cus.to_csv(out_dir / "cusum.csv", float_format="%.6g")
    rep.table(f"Sequential chi-square CUSUM beside the windowed test (covariance-inflation "
              f"ratio {CUSUM_RHO:g}, threshold from a target mean time between false alarms "
              f"of {CUSUM_MTBFA_S:g} s by the Brook-Evans chain, no restart): first false "
              f"alarm per fault-free run ({n_pass} runs, rate = alarms / time watched, exact "
              f"Poisson 95% interval) and the median delay of the lock faults of Table 4.", cus)

    # ---------------------------------------------------------------- second condition
    cfg2 = FDIConfig(vt_fps=SECOND_CONDITION[0], alt_ft=SECOND_CONDITION[1], **sizes)
    cal2, t42, df42, fa2, dff2 = _condition_block(cfg2, n_table4, n_free2, progress)
    tr2 = cal2.trim
    cond = pd.DataFrame({
        f"{cfg.vt_fps:g} ft/s, {cfg.alt_ft:g} ft": [tr["alpha_deg"], tr["elevator_deg"],
                                                     tr["thrust_lbf"], tr["mach"], tr["qbar_psf"],
                                                     cal.surface_std_deg],
        f"{cfg2.vt_fps:g} ft/s, {cfg2.alt_ft:g} ft": [tr2["alpha_deg"], tr2["elevator_deg"],
                                                       tr2["thrust_lbf"], tr2["mach"],
                                                       tr2["qbar_psf"], cal2.surface_std_deg]},
        index=pd.Index(["alpha (deg)", "elevator (deg)", "thrust (lbf)", "Mach", "qbar (psf)",
                        "calibrated surface noise std (deg)"], name="trim"))
    rep.table("Second flight condition from a fresh trim: trim and the noise the same "
              "calibration rule gives.", cond)
    t42 = t42.drop(columns=["source (s)"])
    t42.to_csv(out_dir / "table4_second_condition.csv", float_format="%.6g")
    rep.table(f"Table 4 at {cfg2.vt_fps:g} ft/s, {cfg2.alt_ft:g} ft (no source figures: the "
              f"source flies only 500 ft/s, 15,000 ft), {n_table4} seeds per code.", t42)
    fa2t = pd.DataFrame([{"residual": res, "runs": fa2[res]["runs"],
                          "false alarms per hour": fa2[res]["false_alarms_per_hour"],
                          "95% low": fa2[res]["fa_per_hour_lo"], "95% high": fa2[res]["fa_per_hour_hi"],
                          "disjoint windows > eps": fa2[res]["disjoint_exceed_fraction"],
                          "disjoint 95% low": fa2[res]["disjoint_lo"],
                          "disjoint 95% high": fa2[res]["disjoint_hi"]} for res in RESIDUALS]
                        ).set_index("residual")
    fa2t.to_csv(out_dir / "false_alarms_second_condition.csv", float_format="%.6g")
    rep.table(f"Fault-free false alarms at {cfg2.vt_fps:g} ft/s, {cfg2.alt_ft:g} ft over "
              f"{n_free2} runs per residual (Pf = {cfg2.pf:g}).", fa2t)
    specs2 = make_specs(SEED_PLOTS, 1, ["F1"], ("lock",), (ONSET_S,), duration_s=cfg2.duration_s,
                        residual="open-loop")
    _, R2, _ = simulate_runs(cfg2, specs2)
    det2 = chi2_detect(R2[0], cal2.V("open-loop"), dt_s=cfg2.sample_s, window=cfg2.window,
                       pf=cfg2.pf, t0_s=cfg2.sample_s)
    fig = _residual_figure(plant_for(cfg2).time_s, R2[0], "F1", ONSET_S, det2.detection_time_s)
    fig.suptitle(f"Open-loop residuals at {cfg2.vt_fps:g} ft/s, {cfg2.alt_ft:g} ft, F1 lock from 5 s")
    rep.savefig(f"Open-loop residuals at the second condition ({cfg2.vt_fps:g} ft/s, "
                f"{cfg2.alt_ft:g} ft), elevator lock from 5 s.", fig, out_dir,
                "residuals_F1_second_condition.png", dpi=80 if quick else 110)
    plt.close(fig)
    d2 = df42.loc[df42["detected"].astype(bool), "delay_s"]
    rep.text(f"At {cfg2.vt_fps:g} ft/s and {cfg2.alt_ft:g} ft the same code trims afresh, "
             f"calibrates its own noise ({cal2.surface_std_deg:.4f} deg), covariance and filter, "
             f"and detects {int(df42['detected'].sum())} of {len(df42)} lock faults with delays "
             f"{d2.min():.2f}-{d2.max():.2f} s; the open-loop test "
             f"alarms {rate_relation(fa2['open-loop']['false_alarms_per_hour'], white[0])} "
             f"the rate of a white residual "
             f"({fa2['open-loop']['false_alarms_per_hour']:.0f} per hour beside {white[0]:.1f}) "
             f"and the innovations test "
             f"{rate_relation(fa2['kalman']['false_alarms_per_hour'], white[0])} it "
             f"({fa2['kalman']['false_alarms_per_hour']:.1f} per hour).")

    # ---------------------------------------------------------------- differences
    rep.difference(
        "**Window length.** The source sets 'N = 5 seconds' yet uses 30 degrees of freedom "
        "(N p = 5 x 6) and reports detection times to 0.1 s, 0.1-0.2 s after the onset. A 5 s "
        "window of 0.1 s samples would have 300 degrees of freedom and could not react within "
        "0.1 s, so we read N as 5 samples of 0.1 s (a 0.5 s window), which gives the source's "
        "30 dof and 59.7.")
    rep.difference(
        f"**Noise intensity.** Not stated in the source; we calibrate the surface-command "
        f"noise to the source's +-2 deg fault-free phi band (3 sigma at 30 s on the "
        f"linearisation), giving {cal.surface_std_deg:.4f} deg; other residuals then have the "
        f"bands the dynamics give (table above), not the source's figure axes.")
    rep.difference(
        f"**Detection times.** Ours are {np.median(all_d):.1f} s after the onset (median; "
        f"range {all_d.min():.1f}-{all_d.max():.1f} s) for every code and both residuals; the source's are 0.1 s (F2, F4, F6, F7) or 0.2 s "
        f"(F1, F3, F5). {first_sample_text(df4, cfg.sample_s)} The source's stuck positions "
        f"are only 'near the threshold values' and its noise is unknown.")
    rep.difference(
        f"**False alarms.** The source checks one fault-free run (I(k) below 59.7, Fig. 9). "
        f"Over {n_free} runs its open-loop test alarms {s_o['false_alarms_per_hour']:.0f} times "
        f"per flight hour, far from what Pf = 0.001 implies, because the open-loop residual is "
        f"neither white nor stationary; the Kalman innovations give "
        f"{s_k['false_alarms_per_hour']:.1f} per hour beside {white[0]:.1f} for a white "
        f"residual. V is estimated from {cfg.calibration_runs} fault-free runs (the source "
        f"takes it as known).")
    return rep


def main(argv=None) -> int:
    return study_main(run, "python -m studies.fdi_detection", __doc__, argv)


if __name__ == "__main__":
    from toolbox.cli import guarded

    raise SystemExit(guarded(main))
