"""Source ch. 4 reproduced: isolation thresholds tau_h / tau_l from fault-free runs, the
residual characteristics R_all and which are kept, the signature table (Table 5) and
A+ = F R+ with its rank, condition and collisions, for the source's whole-run
characteristics and for characteristics over 0.5 s from each alarm; held-out isolation
accuracy and confusion matrices; float, hard-over and loss-of-effectiveness faults; and
a least-squares estimate of the stuck positions on the linearisation.

``python -m studies.fdi_isolation --out DIR [--quick]``.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from toolbox.fdi.thesis.campaign import fault_free_specs, make_specs
from toolbox.fdi.thesis.summaries import confusion_matrix, detection_summary, isolation_summary
from toolbox.fdi.decision.detection import chi2_detect
from toolbox.fdi.thesis.faults import FAULT_CODES
from toolbox.fdi.thesis.pipeline import FDIConfig, calibrate, plant_for, run_fdi_campaign, simulate_runs
from toolbox.fdi.isolation.identification import identify_input_offsets, identify_with_unknown_onset
from toolbox.fdi.isolation.signatures import build_isolator
from toolbox.report.document import StudyReport, study_main
from toolbox.fdi.residuals.plant import RESIDUAL_OUTPUTS

TITLE = "Fault isolation: residual characteristics, signatures and A+ (source ch. 4)"

CODES = tuple(FAULT_CODES)
#: the source's thresholds (phi, theta, psi, P, Q, R), section 4.2
SOURCE_TAU_H = (2.0, 0.4, 1.7, 1.1, 0.4, 0.25)
SOURCE_TAU_L = (-0.2, -0.3, -0.1, -1.3, -0.45, -0.1)
#: the source's Table 5 (its 9 kept characteristics, which 9 is not stated)
SOURCE_TABLE5 = {"F1": (1, 1, 0, 1, 1, 1, 1, 1, 1), "F2": (0, 0, 1, 0, 1, 0, 1, 0, 1),
                 "F3": (1, 1, 1, 1, 1, 1, 1, 1, 1), "F4": (1, 1, 1, 1, 0, 1, 1, 1, 1),
                 "F5": (0, 0, 1, 0, 1, 0, 1, 1, 1), "F6": (0, 1, 1, 1, 1, 0, 1, 1, 1),
                 "F7": (0, 1, 1, 1, 1, 1, 1, 1, 1)}
#: the 27 numbers of the source's A+ as extracted from the PDF, in text order
SOURCE_APLUS_EXTRACTED = (0, -1, 0, -1, -1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0.5, 0, 0.5, -1, 0,
                          -0.5, 1, -0.5, 0, 1, -0.5, 1, -0.5)
LIMITS_DEG = {"elevator": 25.0, "aileron": 21.5, "rudder": 30.0}
SURFACES = ("elevator", "aileron", "rudder")
SEED_HELD = 4001
SEED_TYPES = 4002
SEED_FREE = 4003
SEED_IDENT = 4004
SEED_SECOND = 4005
SEED_BANK = 4006
SEED_BANK_TEST = 4007
SECOND_CONDITION = (700.0, 5000.0)
IDENT_HORIZON_S = 0.5


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _sig_str(v) -> str:
    return "".join(str(int(x)) for x in v)


def _confusion_figure(cms, titles):
    plt = _plt()
    fig, axes = plt.subplots(1, len(cms), figsize=(5.2 * len(cms), 4.3))
    axes = np.atleast_1d(axes)
    for ax, cm, title in zip(axes, cms, titles):
        cols = [c for c in list(CODES) + ["none", "ambiguous"] if c in cm.columns]
        m = cm.reindex(index=list(CODES), columns=cols, fill_value=0)
        frac = m.to_numpy(float) / np.maximum(m.to_numpy().sum(axis=1, keepdims=True), 1)
        ax.imshow(frac, cmap="Blues", vmin=0, vmax=1, aspect="auto")
        for i in range(m.shape[0]):
            for j in range(m.shape[1]):
                if m.iat[i, j]:
                    ax.text(j, i, str(m.iat[i, j]), ha="center", va="center", fontsize=7,
                            color="white" if frac[i, j] > 0.5 else "black")
        ax.set_xticks(range(len(cols)), cols, rotation=45, ha="right")
        ax.set_yticks(range(len(CODES)), list(CODES))
        ax.set_xlabel("isolated as (-)")
        ax.set_ylabel("injected fault code (-)")
        ax.set_title(title, fontsize=9)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.2, top=0.9, wspace=0.3)
    return fig


def _threshold_figure(R, cal, cal_source_thr, t):
    plt = _plt()
    fig, axes = plt.subplots(2, 3, figsize=(12, 5.5), sharex=True)
    for j, ax in enumerate(axes.ravel()):
        ax.plot(t, R[:, :, j].T, lw=0.5, color="C0", alpha=0.5)
        ax.axhline(cal.thresholds.tau_h[j], color="r", ls="-.", lw=1, label="tau_h (ours)")
        ax.axhline(cal.thresholds.tau_l[j], color="r", ls=":", lw=1, label="tau_l (ours)")
        ax.axhline(cal_source_thr[0][j], color="k", ls="-.", lw=0.8, label="tau_h (source)")
        ax.axhline(cal_source_thr[1][j], color="k", ls=":", lw=0.8, label="tau_l (source)")
        unit = "deg" if j < 3 else "deg/s"
        ax.set_title(f"{RESIDUAL_OUTPUTS[j]} residual", fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{RESIDUAL_OUTPUTS[j]} ({unit})")
    axes[0, 0].legend(fontsize=6, loc="upper left")
    fig.suptitle("Fault-free open-loop residuals and the isolation thresholds "
                 "(the source's Fig. 18)")
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.09, top=0.9, hspace=0.3, wspace=0.3)
    return fig


def _run_characteristics(cfg, cal, R, t):
    """R_all of one open-loop residual over ``isolation_span_s`` from time ``t``."""
    from toolbox.fdi.isolation.signatures import characteristics

    return characteristics(R, cal.thresholds, dt_s=cfg.sample_s, from_s=t,
                           to_s=t + cfg.isolation_span_s, t0_s=cfg.sample_s)


def _negative_bank(cfg, cal, names12):
    """A second signature bank: training runs locked at -0.9 of the limit from 5 s (seeds
    of this study's own), characteristics over the span from the first alarm."""
    from toolbox.fdi.isolation.signatures import signatures_from_runs

    train = make_specs(SEED_BANK, cfg.training_runs, list(CODES), ("lock",), (5.0,), (-0.9,),
                       duration_s=cfg.duration_s, residual="open-loop")
    _, R, _ = simulate_runs(cfg, train)
    det = chi2_detect(R, cal.V("open-loop"), dt_s=cfg.sample_s, window=cfg.window, pf=cfg.pf,
                      t0_s=cfg.sample_s, arm_time_s=5.0)
    by_code = {c: np.stack([_run_characteristics(cfg, cal, R[i], det.detection_time_s[i])
                            for i, sp in enumerate(train) if sp.fault_code == c])
               for c in CODES}
    return build_isolator(signatures_from_runs(by_code), keep=cfg.keep, names=names12)


def _isolate_with_banks(cfg, cal, banks, specs):
    """Alarm-by-alarm isolation as :func:`toolbox.fdi.thesis.pipeline.run_batch` does, but with several
    signature banks: at each alarm every bank isolates; the first alarm at which some bank
    names a fault decides, and among banks naming a fault the one whose A+ R lies nearest
    its code wins. Returns the isolated code per run."""
    from toolbox.fdi.thesis.pipeline import alarm_times

    _, R, _ = simulate_runs(cfg, specs)
    out = []
    for i in range(len(specs)):
        det = chi2_detect(R[i], cal.V("open-loop"), dt_s=cfg.sample_s, window=cfg.window,
                          pf=cfg.pf, t0_s=cfg.sample_s)
        code = "none"
        for t in alarm_times(det):
            if t + cfg.isolation_span_s > cfg.duration_s + 1e-9:
                continue
            ra = _run_characteristics(cfg, cal, R[i], t)
            res = [b.isolate(ra) for b in banks]
            named = [r for r in res if r.code not in ("none", "ambiguous")]
            if named:
                code = min(named, key=lambda r: r.distance).code
                break
        out.append(code)
    return out


def _identification(cfg, cal, n_per_code):
    """Stuck positions by least squares on the linearisation, from the detection time."""
    plant = plant_for(cfg)
    lin = plant.residual_output_system()
    specs = make_specs(SEED_IDENT, n_per_code, list(CODES), ("lock",), (6.37,), (0.7,),
                       duration_s=cfg.duration_s, residual="open-loop")
    _, R, _ = simulate_runs(cfg, specs)
    det = chi2_detect(R, cal.V("open-loop"), dt_s=cfg.sample_s, window=cfg.window, pf=cfg.pf,
                      t0_s=cfg.sample_s, arm_time_s=specs[0].onset_s)
    rows = []
    u0 = plant.op.u
    for i, s in enumerate(specs):
        inputs = [k + 1 for k, f in enumerate(FAULT_CODES[s.fault_code]) if f]
        truth = {SURFACES[k - 1]: 0.7 * LIMITS_DEG[SURFACES[k - 1]] for k in inputs}
        t_alarm = float(det.detection_time_s[i])
        for label in ("true onset", "estimated onset"):
            if label == "true onset":
                res = identify_input_offsets(lin, R[i], dt_s=cfg.sample_s, onset_s=s.onset_s,
                                             inputs=inputs, V=cal.V("open-loop"),
                                             t0_s=cfg.sample_s, horizon_s=IDENT_HORIZON_S)
            else:
                res = identify_with_unknown_onset(
                    lin, R[i], cal.V("open-loop"), dt_s=cfg.sample_s, t0_s=cfg.sample_s,
                    window=cfg.window, alarm_s=t_alarm, horizon_s=IDENT_HORIZON_S, inputs=inputs)
            est = res.stuck_position(u0)
            for k, e in zip(inputs, est):
                ch = SURFACES[k - 1]
                rows.append({"fault": s.fault_code, "onset used": label, "surface": ch,
                             "true stuck (deg)": truth[ch], "estimated (deg)": float(e),
                             "error (deg)": float(e - truth[ch])})
    return pd.DataFrame(rows)


def run(out_dir: Path, quick: bool = False, progress=None) -> StudyReport:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    plt = _plt()
    rep = StudyReport("fdi_isolation", TITLE)
    if quick:
        rep.text("*Quick mode:* calibration on 100 fault-free runs and 10 training runs per "
                 "code (200 and 20 in the full study), few held-out runs, one characteristic "
                 "span at the second flight condition; the figures are a smoke test, not "
                 "the study's result.")
        onsets, mags, n_held, n_types, n_free, n_ident = (3.27, 13.71), (0.65, 0.95), 1, 2, 40, 1
    else:
        onsets, mags, n_held = (2.03, 6.47, 11.11, 15.58, 19.96), (0.6, 0.7, 0.8, 0.9, 0.98), 4
        n_types, n_free, n_ident = 10, 300, 5

    sizes = dict(calibration_runs=100, training_runs=10) if quick else {}
    cfg = FDIConfig(**sizes)                              # 0.5 s characteristics
    cfg_whole = replace(cfg, isolation_span_s=None)        # the source's whole run
    cal = calibrate(cfg)
    cal_whole = calibrate(cfg_whole)
    iso, iso_w = cal.isolator, cal_whole.isolator
    names12 = [f"{n}{hl}" for hl in ("H", "L") for n in RESIDUAL_OUTPUTS]

    # ---------------------------------------------------------------- thresholds
    thr = cal.thresholds_frame()
    thr["source tau_h"] = SOURCE_TAU_H
    thr["source tau_l"] = SOURCE_TAU_L
    thr.to_csv(out_dir / "thresholds.csv", float_format="%.6g")
    rep.text(
        f"Thresholds (section 4.2): the source reads tau_h and tau_l off one fault-free run "
        f"(Fig. 18). We take, per residual, the maximum and minimum over the "
        f"{cfg.calibration_runs} fault-free calibration runs of 30 s and widen each side by "
        f"{cfg.threshold_margin:.0%} of the range, so a fault-free run almost never crosses "
        f"them. The source's are asymmetric (e.g. phi 2 / -0.2): one run's excursion, not a "
        f"band; ours are nearly symmetric because the noise is.")
    rep.table("Isolation thresholds (deg for phi, theta, psi; deg/s for p, q, r): ours beside "
              "the source's.", thr)
    free = fault_free_specs(SEED_FREE, 20, cfg.duration_s, "open-loop")
    _, Rf, _ = simulate_runs(cfg, free)
    fig = _threshold_figure(Rf, cal, (SOURCE_TAU_H, SOURCE_TAU_L), plant_for(cfg).time_s)
    rep.savefig("Twenty fault-free open-loop residuals with our thresholds (red) and the "
                "source's (black).", fig, out_dir, "thresholds.png", dpi=80 if quick else 110)
    plt.close(fig)

    # ---------------------------------------------------------------- signatures
    sig_rows = []
    for label, c in (("0.5 s from the alarm", cal), ("whole run (source)", cal_whole)):
        for code in CODES:
            row = {"characteristics": label, "fault": code}
            row.update({n: int(v) for n, v in zip(names12, c.signatures[code])})
            sig_rows.append(row)
    sig12 = pd.DataFrame(sig_rows).set_index(["characteristics", "fault"])
    sig12.to_csv(out_dir / "signatures_all12.csv")
    rep.table("All twelve characteristics R_all = [r_iH, r_iL] of each code (majority over "
              f"{cfg.training_runs} training runs: lock at 90% of the upper limit from 5 s, "
              "seeds of their own), for characteristics over 0.5 s from the alarm and over "
              "the whole run.", sig12)

    def dropped(cal_):
        S = np.array([cal_.signatures[c] for c in CODES]).T       # 12 x 7
        kept = set(cal_.isolator.kept.tolist())
        out = []
        for k in range(12):
            if k in kept:
                continue
            if not S[k].any():
                out.append(f"{names12[k]} (never fires)")
            else:
                twin = next(j for j in sorted(kept) if (S[j] == S[k]).all())
                out.append(f"{names12[k]} (same as {names12[twin]})")
        return out

    rep.text(
        f"**Which characteristics are kept, and why.** The source keeps 9 of 12 without "
        f"saying which. Our rule (`keep='distinct'`): drop a characteristic that is 0 for "
        f"every code (it never fires, so it adds nothing to R) and keep only the first of "
        f"characteristics identical across all codes (a duplicate row adds no rank and only "
        f"re-weights the least squares); this never lowers the rank. Over 0.5 s from the "
        f"alarm it keeps {len(iso.kept)}: {', '.join(iso.kept_names)}; dropped: "
        f"{', '.join(dropped(cal)) or 'none'}. Over the whole run it keeps {len(iso_w.kept)}: "
        f"{', '.join(iso_w.kept_names)}; dropped: {', '.join(dropped(cal_whole)) or 'none'}.")

    t5 = pd.DataFrame(index=pd.Index(CODES, name="fault"))
    t5["F (Table 3)"] = [_sig_str(FAULT_CODES[c]) for c in CODES]
    t5["source Table 5 (9 kept)"] = [_sig_str(SOURCE_TABLE5[c]) for c in CODES]
    t5[f"ours, whole run ({', '.join(iso_w.kept_names)})"] = [_sig_str(iso_w.Rmat[:, j])
                                                             for j in range(len(CODES))]
    t5[f"ours, 0.5 s ({', '.join(iso.kept_names)})"] = [_sig_str(iso.Rmat[:, j])
                                                       for j in range(len(CODES))]
    t5.to_csv(out_dir / "table5.csv")
    rep.table("Table 5: signatures over the kept characteristics, ours beside the source's "
              "(the source's characteristics are not named, so only the pattern compares).", t5)

    # ---------------------------------------------------------------- A+
    ap = iso.to_pandas()
    ap.to_csv(out_dir / "A_plus.csv", float_format="%.6g")
    rep.table("Our A+ = F R+ (rows f1 elevator, f2 aileron, f3 rudder; columns the kept "
              "characteristics, 0.5 s from the alarm).", ap.round(4))
    apw = iso_w.to_pandas()
    apw.to_csv(out_dir / "A_plus_whole_run.csv", float_format="%.6g")
    rep.table("A+ for whole-run characteristics (the source's choice).", apw.round(4))
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.2))
    iso.plot(ax=axes[0])
    iso_w.plot(ax=axes[1])
    axes[0].set_title(f"A+, 0.5 s (rank {iso.rank}, cond {iso.cond:.3g})", fontsize=9)
    axes[1].set_title(f"A+, whole run (rank {iso_w.rank}, cond {iso_w.cond:.3g})", fontsize=9)
    for ax in axes:
        ax.set_xlabel("kept characteristic (-)")
        ax.set_ylabel("fault component (-)")
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.3, top=0.88, wspace=0.25)
    rep.savefig("A+ as heat maps.", fig, out_dir, "A_plus.png")
    plt.close(fig)

    src_iso = build_isolator(SOURCE_TABLE5, keep="all")
    ext = np.asarray(SOURCE_APLUS_EXTRACTED, float)
    Rsrc = np.array([SOURCE_TABLE5[c] for c in CODES], float).T
    Fsrc = np.array([FAULT_CODES[c] for c in CODES], float).T
    err_row = float(np.abs(ext.reshape(3, 9) @ Rsrc - Fsrc).max())
    err_col = float(np.abs(ext.reshape(9, 3).T @ Rsrc - Fsrc).max())
    srcA = src_iso.to_pandas()
    srcA.columns = [f"c{k + 1}" for k in range(9)]
    srcA.to_csv(out_dir / "A_plus_from_source_table5.csv", float_format="%.6g")
    rep.table("The Moore-Penrose A+ of the source's own Table 5 (computed here).", srcA.round(4))
    rep.text(
        f"**The source's A+.** Its Table 5 has rank {src_iso.rank} (condition "
        f"{src_iso.cond:.3g}) and no collisions, so F R+ reproduces every code. The A+ "
        f"printed in the source comes out of the PDF as 27 numbers with the matrix layout "
        f"lost; read row by row (3 x 9) A+ R differs from F by up to {err_row:g}, read column "
        f"by column by up to {err_col:g}, and its entries (four -1, four -0.5, eleven 0, two "
        f"0.5, six 1) are not those of the Moore-Penrose A+ above. Since Table 5 has full "
        f"column rank any left inverse reproduces F, so the source may have used another one; "
        f"as extracted it cannot be checked, and we use the computed one.")

    diag = pd.DataFrame([
        {"signatures": "source Table 5", "kept": 9, "rank": src_iso.rank, "cond": src_iso.cond,
         "collisions": "; ".join(" = ".join(g) for g in src_iso.collisions) or "none",
         "own signatures isolated correctly": f"{sum(src_iso.self_isolation[c] == c for c in CODES)}/7"},
        {"signatures": "ours, whole run (source's rule)", "kept": len(iso_w.kept),
         "rank": iso_w.rank, "cond": iso_w.cond,
         "collisions": "; ".join(" = ".join(g) for g in iso_w.collisions) or "none",
         "own signatures isolated correctly": f"{sum(iso_w.self_isolation[c] == c for c in CODES)}/7"},
        {"signatures": "ours, 0.5 s from the alarm", "kept": len(iso.kept), "rank": iso.rank,
         "cond": iso.cond,
         "collisions": "; ".join(" = ".join(g) for g in iso.collisions) or "none",
         "own signatures isolated correctly": f"{sum(iso.self_isolation[c] == c for c in CODES)}/7"},
    ]).set_index("signatures")
    diag.to_csv(out_dir / "signature_diagnostics.csv", float_format="%.6g")
    rep.table("Signature matrices: kept characteristics, rank, condition number (inf when "
              "rank-deficient), codes with identical signatures, and how many codes' own "
              "signatures A+ maps back to themselves.", diag)
    rep.text(
        "Rank below 7 does not by itself stop isolation: the decision takes the candidate "
        "code vector nearest to A+ R, and distinct signatures can still map to distinct "
        "nearest codes (last column). Identical signatures cannot be separated by any A+. "
        "Over the whole run, where the aircraft is after 25 s matters more than how the "
        "fault starts, and "
        + ("the codes " + "; ".join(" and ".join(g) for g in iso_w.collisions) + " collide"
           if iso_w.collisions else "no codes collide")
        + "; over 0.5 s from the alarm, the characteristics record the first response of "
        "each surface, which is what tells the codes apart.")

    # ---------------------------------------------------------------- held-out accuracy
    specs = make_specs(SEED_HELD, n_held, list(CODES), ("lock",), onsets, mags,
                       duration_s=cfg.duration_s, residual="open-loop")
    df = run_fdi_campaign(cfg, cal, specs, progress=progress)
    dfw = run_fdi_campaign(cfg_whole, cal_whole, specs, progress=progress)
    dfk = run_fdi_campaign(cfg, cal, [replace(s, residual="kalman") for s in specs],
                           progress=progress)
    df.to_csv(out_dir / "held_out_runs.csv", index=False, float_format="%.6g")
    acc = pd.DataFrame(index=pd.Index(CODES, name="fault"))
    overall = {}
    for label, d in (("0.5 s, open-loop alarm", df), ("0.5 s, Kalman alarm", dfk),
                     ("whole run (source)", dfw)):
        summ_iso = isolation_summary(d).set_index("fault_code")
        acc[f"{label}: accuracy"] = summ_iso["isolation_accuracy"].reindex(CODES).to_numpy()
        acc[f"{label}: 95% low"] = summ_iso["accuracy_lo"].reindex(CODES).to_numpy()
        overall[f"{label}: accuracy"] = float((d["isolated_as"] == d["fault_code"]).mean())
    acc.loc["all"] = [overall.get(c, float("nan")) for c in acc.columns]
    acc.to_csv(out_dir / "isolation_accuracy.csv", float_format="%.6g")
    n_runs = len(specs) // len(CODES)
    rep.table(f"Held-out isolation accuracy per code: {n_runs} runs per code (seeds "
              f"{n_held} x onsets {', '.join(f'{o:g}' for o in onsets)} s x stuck positions "
              f"{', '.join(f'{m:g}' for m in mags)} of the upper limit), none of them the "
              f"training runs' (seed, onset 5 s, 0.9); exact 95% lower bounds. Alarms from the "
              f"open-loop or the Kalman test; characteristics always from the open-loop "
              f"residual (as the source).", acc)
    det_h = detection_summary(df).set_index("fault_code")
    cm = confusion_matrix(df)
    cmw = confusion_matrix(dfw)
    cm.to_csv(out_dir / "confusion_0p5s.csv")
    cmw.to_csv(out_dir / "confusion_whole_run.csv")
    rep.table("Confusion matrix, characteristics over 0.5 s from the alarm (rows: injected, "
              "columns: isolated).", cm)
    rep.table("Confusion matrix, whole-run characteristics (the source's rule).", cmw)
    fig = _confusion_figure([cm, cmw], ["0.5 s from the alarm", "whole run (source)"])
    rep.savefig("Confusion matrices of the held-out lock-in-place runs (shading: fraction of "
                "the row).", fig, out_dir, "confusion.png")
    plt.close(fig)
    by_mag = df.assign(correct=df["isolated_as"] == df["fault_code"]).groupby("magnitude")[
        "correct"].mean().to_frame("accuracy (0.5 s)")
    by_mag["accuracy (whole run)"] = dfw.assign(
        correct=dfw["isolated_as"] == dfw["fault_code"]).groupby("magnitude")["correct"].mean()
    by_mag.index.name = "stuck position (fraction of the upper limit)"
    rep.table("Held-out accuracy by stuck position.", by_mag)
    a_all = float((df["isolated_as"] == df["fault_code"]).mean())
    worst = acc["0.5 s, open-loop alarm: accuracy"].drop("all").idxmin()
    rep.text(
        f"Over all {len(df)} held-out lock runs, {a_all:.1%} are isolated correctly from "
        f"characteristics over 0.5 s from the alarm (worst code {worst}: "
        f"{acc.loc[worst, '0.5 s, open-loop alarm: accuracy']:.1%}); the target is 95% "
        f"per code. With whole-run characteristics (the source's rule) "
        f"{float((dfw['isolated_as'] == dfw['fault_code']).mean()):.1%}. Every held-out fault "
        f"is detected: {int(det_h['detected'].sum())}/{int(det_h['runs'].sum())}, median "
        f"delay {df.loc[df['detected'].astype(bool), 'delay_s'].median():.2f} s.")
    wrong = df[df["isolated_as"] != df["fault_code"]]
    wrong_k = dfk[dfk["isolated_as"] != dfk["fault_code"]]
    if len(wrong):
        rep.text(
            f"**Where the misisolations come from.** {int(wrong['early_alarm'].sum())} of the "
            f"{len(wrong)} misisolated open-loop runs had a false alarm before the onset "
            f"(against {df['early_alarm'].mean():.0%} of all held-out runs). Isolation "
            f"starts at each up-crossing of the threshold: when the fault arrives while a "
            f"false-alarm episode of the open-loop test is still going on there is no new "
            f"up-crossing, so the characteristics are taken over the 0.5 s after the false "
            f"alarm, mostly before the fault, and point to 'none' (or, when they catch the "
            f"fault's first samples, to a code with fewer surfaces). The innovations test "
            f"seldom alarms falsely, and with its alarms "
            f"{float((dfk['isolated_as'] == dfk['fault_code']).mean()):.1%} of the same runs "
            f"are isolated correctly ({len(wrong_k)} wrong).")

    # ---------------------------------------------------------------- fault-free runs
    ff = run_fdi_campaign(cfg, cal, fault_free_specs(SEED_FREE, n_free, cfg.duration_s,
                                                     "open-loop", start_index=1000),
                          progress=progress)
    n_alarm = int((ff["alarm_episodes"] > 0).sum())
    n_dismissed = int(((ff["alarm_episodes"] > 0) & (ff["isolated_as"] == "none")).sum())
    rep.text(
        f"Fault-free runs: {n_alarm} of {len(ff)} open-loop runs raise at least one false "
        f"alarm; isolation dismisses {n_dismissed} of them (no characteristic crosses the "
        f"thresholds within 0.5 s of any alarm, so A+ R is nearest to 'no fault').")

    # ---------------------------------------------------------------- other fault types
    variants = (("float", float("nan")), ("hardover", 1.0), ("hardover", -1.0),
                ("loe", 0.5), ("loe", 0.0), ("lock", -0.9))
    frames = []
    start = 0
    for ftype, mag in variants:
        sp = make_specs(SEED_TYPES, n_types, list(CODES), (ftype,), (5.0,), (mag,),
                        duration_s=cfg.duration_s, residual="open-loop", start_index=start)
        start += len(sp)
        frames.append(run_fdi_campaign(cfg, cal, sp, progress=progress))
    dft = pd.concat(frames, ignore_index=True)
    dft.to_csv(out_dir / "fault_types_runs.csv", index=False, float_format="%.6g")
    rows = []
    for (ftype, mag), d in zip(variants, frames):
        for code in CODES:
            g = d[d["fault_code"] == code]
            det = g["detected"].astype(bool)
            f_true = np.array(FAULT_CODES[code])
            f_est = np.rint(g[["f1_hat", "f2_hat", "f3_hat"]].to_numpy()).clip(0, 1)
            label = {"float": "float (to 0)", "hardover": f"hard-over {'+' if mag > 0 else '-'}",
                     "loe": f"loss of effectiveness, gain {mag:g}",
                     "lock": f"lock at {mag:g} of the limit (not trained)"}[ftype]
            rows.append({"fault type": label, "fault": code, "runs": len(g),
                         "detection rate": float(det.mean()),
                         "median delay (s)": float(g.loc[det, "delay_s"].median()) if det.any() else float("nan"),
                         "isolated correctly": float((g["isolated_as"] == code).mean()),
                         "elevator flag right": float((f_est[:, 0] == f_true[0]).mean()),
                         "most often isolated as": g["isolated_as"].mode().iloc[0]})
    types = pd.DataFrame(rows).set_index(["fault type", "fault"])
    types.to_csv(out_dir / "fault_types.csv", float_format="%.6g")
    tr = cal.trim
    rep.table(f"Float, hard-over, loss of effectiveness and lock at negative positions "
              f"({n_types} runs per code, onset 5 s), isolated with the A+ trained on "
              f"lock-in-place at +0.9 of the limit.", types)
    rep.text(
        f"**What the other fault types show.** At this trim the aileron and rudder sit at "
        f"{tr['aileron_deg']:.1g} and {tr['rudder_deg']:.1g} deg and the elevator at "
        f"{tr['elevator_deg']:.2f} deg. A float (to 0 deg) or a loss of effectiveness (a gain "
        f"on the position) therefore changes only the elevator, and only by about "
        f"{abs(tr['elevator_deg']):.1f} deg or less: aileron and rudder float and loss of "
        f"effectiveness faults have no effect at all here (not detectable, so not isolable, "
        f"by any residual; the late 'detections' of F2, F3 and F6 of these types in the "
        f"table, seconds after the onset, are false alarms of the open-loop test, which "
        f"alarms in most 30 s runs), and F4, F5, F7 of these types are physically the same "
        f"fault as F1. The column 'elevator flag right' shows whether the elevator component of "
        f"A+ R is right for those. A hard-over to the upper limit resembles the training "
        f"fault (lock at +0.9) and is isolated like it; a hard-over to the lower limit, or a "
        f"lock at a negative position, flips the signs of the residuals and so their "
        f"characteristics: signatures trained on positive stuck positions do not isolate "
        f"them. They need signatures of their own: the next table adds a second signature "
        f"bank trained on negative stuck positions.")

    # ---------------------------------------------------------------- second bank
    neg = _negative_bank(cfg, cal, names12)
    tests = (("lock", 0.65), ("lock", 0.95), ("lock", -0.65), ("lock", -0.95), ("hardover", -1.0))
    rows, start = [], 0
    for ftype, mag in tests:
        sp = make_specs(SEED_BANK_TEST, n_types, list(CODES), (ftype,), (7.77,), (mag,),
                        duration_s=cfg.duration_s, residual="open-loop", start_index=start)
        start += len(sp)
        one = _isolate_with_banks(cfg, cal, [iso], sp)
        two = _isolate_with_banks(cfg, cal, [iso, neg], sp)
        truth = [x.fault_code for x in sp]
        rows.append({"fault": f"{ftype} at {mag:+g}" if ftype == "lock" else f"hard-over {mag:+g}",
                     "runs": len(sp),
                     "positive bank only": float(np.mean([a == b for a, b in zip(one, truth)])),
                     "positive and negative banks": float(np.mean([a == b for a, b in zip(two, truth)]))})
    banks = pd.DataFrame(rows).set_index("fault")
    banks.to_csv(out_dir / "signature_banks.csv", float_format="%.6g")
    rep.table(f"Isolation where signatures allow: a second signature bank trained on locks at "
              f"-0.9 of the limit ({cfg.training_runs} runs per code, seeds of its own; "
              f"rank {neg.rank}, collisions: "
              f"{'; '.join(' = '.join(g) for g in neg.collisions) or 'none'}). Accuracy over "
              f"{n_types} runs per code and row (onset 7.77 s) with the positive bank alone and "
              f"with both banks (at each alarm the bank whose A+ R lies nearest a code wins).",
              banks)

    # ---------------------------------------------------------------- identification
    ident = _identification(cfg, cal, n_ident)
    ident.to_csv(out_dir / "identification_runs.csv", index=False, float_format="%.6g")
    summ = ident.assign(abs_err=ident["error (deg)"].abs()).groupby(
        ["onset used", "surface"]).agg(runs=("abs_err", "size"),
                                       true_stuck_deg=("true stuck (deg)", "first"),
                                       median_estimate_deg=("estimated (deg)", "median"),
                                       median_abs_error_deg=("abs_err", "median"),
                                       max_abs_error_deg=("abs_err", "max"))
    summ.to_csv(out_dir / "identification.csv", float_format="%.6g")
    rep.table(f"Fault identification: stuck positions (deg) estimated by generalised least "
              f"squares on the step responses of the linearisation (with actuators) over "
              f"{IDENT_HORIZON_S:g} s, for locks at 0.7 of the upper limit from 6.37 s, all "
              f"seven codes, {n_ident} seeds each, faulty surfaces taken as known (from "
              f"isolation); onset known, or estimated as the sample of the alarm's window that "
              f"fits best.", summ)
    rep.text(
        "The aileron and rudder positions come out within a few degrees, with the onset "
        "known or estimated from the alarm alike; the elevator is "
        "under-estimated, because the linearisation moves the surface at its first-order "
        "actuator rate while the real actuator is rate-limited (60 deg/s, about 0.3 s to "
        "its stuck position), and because the pitch response turns nonlinear within the "
        "fit span (likely). This is a first estimate, not a calibrated identifier.")

    # ---------------------------------------------------------------- second condition
    spans = (0.5,) if quick else (0.3, 0.5, 1.0, 2.0, None)
    rows = []
    cfg2 = FDIConfig(vt_fps=SECOND_CONDITION[0], alt_ft=SECOND_CONDITION[1], **sizes)
    for span in spans:
        c2 = replace(cfg2, isolation_span_s=span)
        cal2 = calibrate(c2)
        sp = make_specs(SEED_SECOND, 1 if quick else 2, list(CODES), ("lock",), onsets[:2],
                        mags[:2], duration_s=c2.duration_s, residual="open-loop")
        d2 = run_fdi_campaign(c2, cal2, sp, progress=progress)
        i2 = cal2.isolator
        rows.append({"characteristics": "whole run" if span is None else f"{span:g} s from the alarm",
                     "kept": len(i2.kept), "rank": i2.rank, "cond": i2.cond,
                     "collisions": "; ".join(" = ".join(g) for g in i2.collisions) or "none",
                     "held-out runs": len(d2),
                     "held-out accuracy": float((d2["isolated_as"] == d2["fault_code"]).mean()),
                     "detected": float(d2["detected"].mean())})
    sec = pd.DataFrame(rows).set_index("characteristics")
    sec.to_csv(out_dir / "second_condition.csv", float_format="%.6g")
    rep.table(f"The pipeline from a fresh trim at {cfg2.vt_fps:g} ft/s, {cfg2.alt_ft:g} ft: "
              f"signature diagnostics and held-out accuracy (lock faults, "
              f"{sec['held-out runs'].iloc[0] // len(CODES)} runs per code at stuck positions "
              f"{', '.join(f'{m:g}' for m in mags[:2])}) for several characteristic spans.", sec)
    rep.text(
        f"At {cfg2.vt_fps:g} ft/s and {cfg2.alt_ft:g} ft the calibration, thresholds and A+ "
        f"are rebuilt from the fresh trim with no change to the code. The training "
        f"signatures of F2 (aileron) and F6 (aileron and rudder) coincide there for the "
        f"spans shown: within the span the rudder adds no crossing of a threshold that the "
        f"aileron has not already caused. The held-out accuracy can still exceed what a "
        f"collision allows when the held-out runs' characteristics (other stuck positions "
        f"and onsets) differ from the training majority; with a few runs per code it is "
        f"indicative only. Isolation, unlike detection, depends on the flight condition "
        f"through the signatures, and a characteristic span chosen at one condition need "
        f"not suit another.")

    # ---------------------------------------------------------------- differences
    rep.difference(
        "**Characteristics over 0.5 s from the alarm.** The source takes r_iH, r_iL over the "
        "whole 30 s run. Here that makes "
        + ("; ".join(" and ".join(g) for g in iso_w.collisions) + " identical"
           if iso_w.collisions else "the signatures less distinct")
        + f" (whole-run held-out accuracy "
        f"{float((dfw['isolated_as'] == dfw['fault_code']).mean()):.1%}); characteristics "
        f"over 0.5 s from each alarm (an alarm whose characteristics point to no fault is "
        f"dismissed and the next one tried) separate the codes ({a_all:.1%}). Both are shown.")
    rep.difference(
        f"**Thresholds and kept characteristics.** Ours come from {cfg.calibration_runs} "
        f"fault-free runs (max/min plus {cfg.threshold_margin:.0%}), the source's from one run; "
        f"we keep {len(iso.kept)} characteristics by a stated rule, the source 9 unnamed. Our "
        f"signatures therefore differ from Table 5 in length and pattern; the comparison is "
        f"of the method, not of the bits.")
    rep.difference(
        "**A+.** Computed by SVD pseudo-inverse (equal to the source's (4.6) when R has full "
        "rank); the source's printed A+ cannot be checked as extracted (see above).")
    return rep


def main(argv=None) -> int:
    return study_main(run, "python -m studies.fdi_isolation", __doc__, argv)


if __name__ == "__main__":
    from toolbox.cli import guarded

    raise SystemExit(guarded(main))
