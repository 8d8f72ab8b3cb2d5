"""Source ch. 5: crash-time forecasts with the log-periodic formula.

Cases: S&P 500 before Black Monday (19 Oct 1987), DJIA before the autumn-2008 falls,
and the Straits Times Index before the dot-com crash (3 Jan 2000) when its CSV is
given (STI closes are not shipped with faultcast: pass a CSV with ``--sti-csv``). For each case
the source's three-step method (``thesis``) is run with bounded NLPs and its
parameters are tabled beside the source's; the field's standard ``lppls`` fit is run
on the same windows, and on the S&P 500 1985-01-02..1987-10-02 window compared with
a dense-grid optimum over the same search box. The S&P 500 confidence indicator over
1985-01-02..1987-10-16 closes the study.

Run ``python -m studies.lppl_forecast --out DIR [--quick] [--sti-csv FILE
--sti-date-column C --sti-value-column C]``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional

import numpy as np
import pandas as pd

from toolbox.markets.data import load_csv, load_index
from toolbox.markets.lppl import (IndicatorOptions, ThesisOptions, confidence_indicator, decimal_year, fit_lppls,
                          fit_thesis, from_decimal_year, tc_profile)
from toolbox.report.document import StudyReport

TITLE = "LPPL crash-time forecasts: S&P 500 1987, DJIA 2008, STI 2000 (source ch. 5)"

#: the source's figures (the thesis, ch. 5); times as decimal years (two-digit years made four)
SOURCE = {
    "sp500": dict(A=317.8275, B=-78.9302, tc=1987.5703, z=0.6764, f_hat=1.95, omega_fft=12.246,
                  C=-7.6722, m=0.5000, tc_osc=1987.4443, omega=13.0280, phi=3.3849),
    "sti": dict(A=3829.6, B=-1271.2, tc=2001.0874, z=0.9, f_hat=2.9, omega_fft=18.212,
                C=145.8252, m=0.1, tc_osc=2000.1357, omega=7.7284, phi=1.2467),
    "djia": dict(A=9583.1, B=4827.7, tc=2008.6088, z=-1.3708, f_hat=0.688, omega_fft=4.32,
                 C=144.5417, m=-0.1327, tc_osc=2008.1492, omega=10.2878, phi=-0.623),
}

CASES = {
    "sp500": dict(label="S&P 500, Black Monday 1987", start="1985-01-02", end="1987-10-16",
                  crash="1987-10-19"),
    "djia": dict(label="DJIA, 2008 crisis", start="2004-01-02", end="2008-09-12", crash="2008-09-15"),
    "sti": dict(label="Straits Times Index, dot-com 2000", start="1998-09-04", end="1999-12-31",
                crash="2000-01-03"),
}

LPPLS_REF = dict(start="1985-01-02", end="1987-10-02", sse=0.52624, tc_date="1987-12-26", m=0.623, omega=8.58)


def _source_sse(src: dict, t: np.ndarray, price: np.ndarray) -> float:
    """SSE of the source's parameterised formula on our closes. The source's tc and tc'
    fall inside its own window, where (tc - t)^z is not real; its printed formula uses
    (t - tc), so we evaluate with |tc - t|."""
    d1 = np.abs(src["tc"] - t)
    d2 = np.abs(src["tc_osc"] - t)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = src["A"] + src["B"] * d1 ** src["z"] + src["C"] * d2 ** src["m"] * np.cos(
            src["omega"] * np.log(d2) + src["phi"])
    ok = np.isfinite(p)
    return float(np.sum((price[ok] - p[ok]) ** 2))


def _param_table(src: dict, g, sse_src: float, wide=None) -> pd.DataFrame:
    def d(t):
        return str(from_decimal_year(t).date())

    tab = _param_rows(src, g, sse_src, d)
    if wide is not None:
        tab["faultcast, z and m in [-2, 2]"] = _param_rows(src, wide, sse_src, d)["faultcast"]
    return tab


def _param_rows(src, g, sse_src, d) -> pd.DataFrame:
    rows = [
        ("power law A (points)", src["A"], g.A),
        ("power law B (points / year^z)", src["B"], g.B),
        ("power law tc (decimal year)", src["tc"], g.tc_power),
        ("power law tc (date)", d(src["tc"]), d(g.tc_power)),
        ("power law z", src["z"], g.z),
        ("FFT f-hat", src["f_hat"], g.f_hat),
        ("FFT omega-hat = 2 pi f-hat", src["omega_fft"], g.omega_fft),
        ("oscillation C (points / year^m)", src["C"], g.C),
        ("oscillation m", src["m"], g.m),
        ("oscillation tc' = forecast (decimal year)", src["tc_osc"], g.tc),
        ("oscillation tc' (date)", d(src["tc_osc"]), d(g.tc)),
        ("oscillation omega", src["omega"], g.omega),
        ("oscillation phi (rad)", src["phi"], g.phi),
        ("SSE of p1 + p2 on our closes (points^2)", sse_src, g.sse),
        ("active bounds", "not stated", ", ".join(g.active_bounds) or "none"),
    ]
    return pd.DataFrame(rows, columns=["parameter", "source", "faultcast"]).set_index("parameter")


def _lppls_row(name, f, prof=None) -> dict:
    r = {"case": name, "window": f"{f.start.date()}..{f.end.date()}", "n_obs": f.n_obs,
         "tc (decimal year)": round(f.tc, 4), "tc date": str(f.tc_date.date()), "m": round(f.m, 4),
         "omega": round(f.omega, 4), "B": f.B, "SSE (log-price^2)": f.sse, "RMSE": f.rmse,
         "oscillations O": f.filters["oscillations"], "damping D": f.filters["damping"],
         "qualified": f.qualified, "active bounds": ", ".join(f.active_bounds) or "none",
         "starts at optimum": f"{f.n_at_best}/{f.n_polished} polished of {f.n_starts}", "seconds": f.seconds}
    if prof is not None:
        r["tc 95% profile interval"] = (f"{prof.low_date.date()}..{prof.high_date.date()}"
                                        + (" (cut by the box)" if prof.low_at_bound or prof.high_at_bound else ""))
    return r


def run(out_dir: Path, quick: bool = False, progress=None, sti_csv: Optional[str] = None,
        sti_date_column: str = "Date", sti_value_column: str = "Close") -> StudyReport:
    """Reproduce the source's ch. 5 (see the module docstring); writes CSV and PNG files."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rep = StudyReport("lppl_forecast", TITLE)
    rep.text(
        "The source fits p(t) = A + B (tc - t)^z + C (tc - t)^z cos(omega ln(tc - t) + phi) in three steps: "
        "(1) the power law A + B (tc - t)^z by bounded least squares, (2) the FFT of its residual, whose "
        "low-frequency peak gives omega-hat = 2 pi f-hat, (3) the oscillation C (tc' - t)^m cos(omega "
        "ln(tc' - t) + phi) fitted to the residual from (tc, z, omega-hat) with random C and phi; tc' is the "
        "forecast. faultcast runs each step as a bounded CasADi/IPOPT NLP (method `thesis`) and, beside it, "
        "the field's standard LPPLS fit on log prices with the linear parameters slaved (Filimonov & "
        "Sornette 2013; method `lppls`).\n\n"
        "**FFT rule.** The residual (mean removed) is zero-padded to the next power of two nfft, its "
        "single-sided amplitude spectrum 2|FFT|/n is read at f_k = k fs/nfft; the DC bin and every bin above "
        "fs/4 (the high-frequency, day-to-day noise part the source ignores) are skipped and the largest "
        "remaining amplitude is the peak. The source's spectra carry the title and axes of the MATLAB FFT "
        "example (\"Single-Sided Amplitude Spectrum of y(t)\", \"Frequency (Hz)\" up to ~400), i.e. "
        "fs = 1000: with the S&P's ~700 closes, nfft = 1024, and bin 2 is f = 1.953, omega = 12.27, which "
        "is the source's f-hat = 1.95, omega-hat = 12.246. We use that convention (fs = 1000) to reproduce "
        "the step; note that omega-hat so defined depends on fs and nfft, not on the log-periodicity.\n\n"
        "**Bounds.** tc and tc' in (t2, t2 + (t2 - t1)] (the formula is real only for t < tc), z and m in "
        "[0.1, 0.9], omega in [1, 20]. The source's own fits leave these ranges: its S&P tc = 1987.57 and "
        "tc' = 1987.44 fall inside its data window (before the last close), its DJIA fit has z = -1.37 and "
        "m = -0.13, and its STI z = 0.9 and m = 0.1 sit on what look like the same [0.1, 0.9] bounds. So our "
        "step-1 optimum differs from the source's wherever the source's tc lies inside the window, and "
        "every later step inherits that difference; we do not tune anything to match. The last column "
        "re-runs the method with z and m free in [-2, 2] (the source's DJIA exponents are negative): the "
        "power law then runs to the edges of the box (z < 0 for the S&P 500, tc on a bound), which shows "
        "how weakly the three-step problem pins its parameters down.")

    s_sp = load_index("sp500")
    s_dj = load_index("djia")
    series = {"sp500": s_sp, "djia": s_dj}
    if sti_csv:
        series["sti"] = load_csv(sti_csv, sti_date_column, sti_value_column, name="sti")
    else:
        rep.text("**STI 2000.** STI closes are not shipped with faultcast, so the STI case was "
                 "not run. Give a CSV of daily STI closes to run it: "
                 "`python -m studies.lppl_forecast --out DIR --sti-csv FILE --sti-date-column C "
                 "--sti-value-column C` (or `faultcast lppl fit --input FILE ...`). The source's STI "
                 "figures are listed in the last table for reference.")

    lppls_rows = []
    for key in ("sp500", "djia", "sti"):
        case = CASES[key]
        src = SOURCE[key]
        if key not in series:
            continue
        s = series[key]
        g = fit_thesis(s, case["start"], case["end"])
        wide = fit_thesis(s, case["start"], case["end"], ThesisOptions(z=(-2.0, 2.0), m=(-2.0, 2.0)))
        win = s.loc[case["start"]:case["end"]]
        t = decimal_year(win.index)
        tab = _param_table(src, g, _source_sse(src, t, win.to_numpy()), wide)
        tab.to_csv(out_dir / f"thesis_{key}.csv")
        rep.table(f"{case['label']}: the source's three-step parameters beside ours "
                  f"(closes {win.index[0].date()}..{win.index[-1].date()}, n = {len(win)}; crash {case['crash']})",
                  tab)
        axes = g.plot()
        fig = np.asarray(axes).ravel()[0].figure
        fig.suptitle(f"{case['label']}: thesis method (bounded NLPs)")
        fig.tight_layout()
        fig.savefig(out_dir / f"thesis_{key}.png", dpi=110)
        plt.close(fig)
        rep.figure(f"{case['label']}: price with the power law and the full fit, power-law residual, its "
                   "spectrum, oscillation fitted to the residual", f"thesis_{key}.png")
        lead = (pd.Timestamp(case["crash"]) - g.tc_date).days
        rep.text(f"{case['label']}: our forecast tc' = {g.tc:.4f} ({g.tc_date.date()}), "
                 f"{abs(lead)} days {'before' if lead > 0 else 'after'} the crash of {case['crash']}; "
                 f"the source's tc' = {src['tc_osc']:.4f} ({from_decimal_year(src['tc_osc']).date()}). "
                 f"Power law: z = {g.z:.3f} (source {src['z']}), tc = {g.tc_power:.4f} (source {src['tc']}); "
                 f"active bounds: {', '.join(g.active_bounds) or 'none'}.")
        f = fit_lppls(s, case["start"], case["end"])
        lppls_rows.append(_lppls_row(case["label"], f, None if quick else tc_profile(s, f, n_grid=15)))

    # the reference window (a dense-grid optimum over the box)
    f = fit_lppls(s_sp, LPPLS_REF["start"], LPPLS_REF["end"])
    prof = tc_profile(s_sp, f, n_grid=11 if quick else 31)
    lppls_rows.insert(0, _lppls_row("S&P 500 reference window", f, prof))
    ref = pd.DataFrame([
        ("SSE (log-price^2)", LPPLS_REF["sse"], f.sse),
        ("tc (date)", LPPLS_REF["tc_date"], str(f.tc_date.date())),
        ("m", LPPLS_REF["m"], f.m),
        ("omega", LPPLS_REF["omega"], f.omega),
    ], columns=["quantity", "dense-grid reference (issue)", "faultcast lppls"]).set_index("quantity")
    ref.to_csv(out_dir / "lppls_reference.csv")
    rep.table("S&P 500 1985-01-02..1987-10-02, method lppls (box m in [0.1, 0.9], omega in [6, 13], "
              "tc in (t2, t2 + 0.2 (t2 - t1)]) against the dense-grid box optimum", ref)
    lp = pd.DataFrame(lppls_rows).set_index("case")
    lp.to_csv(out_dir / "lppls_fits.csv")
    rep.table("LPPLS fits (Filimonov & Sornette 2013) on the same windows; the tc interval is a profile-"
              "likelihood interval under i.i.d. residuals (optimistic for autocorrelated daily data)", lp)
    fig, ax = plt.subplots(1, 2, figsize=(12, 4))
    f.plot(ax[0])
    ax[0].set_title("S&P 500 1985-01-02..1987-10-02, LPPLS fit")
    prof.plot(ax[1])
    ax[1].set_title("profile of the cost over tc")
    fig.tight_layout()
    fig.savefig(out_dir / "lppls_sp500.png", dpi=110)
    plt.close(fig)
    rep.figure("S&P 500 LPPLS fit and the profile of its cost over tc", "lppls_sp500.png")

    # confidence indicator (S&P 500, the lppls package's grid: 920 fits)
    opts = IndicatorOptions(outer_step=30 if quick else 10)
    ind = confidence_indicator(s_sp, "1985-01-02", "1987-10-16", options=opts, workers=1, progress=progress)
    ind.table.to_csv(out_dir / "indicator_sp500.csv")
    ax = ind.plot(s_sp)
    ax.set_title("S&P 500 LPPLS confidence indicator (windows 250..60 closes)")
    ax.figure.tight_layout()
    ax.figure.savefig(out_dir / "indicator_sp500.png", dpi=110)
    plt.close(ax.figure)
    rep.figure(f"S&P 500 LPPLS confidence indicator: {len(ind.fits)} fits in {ind.seconds:.1f} s on one core; "
               "share of qualified fits (B < 0 up, B > 0 down)", "indicator_sp500.png")
    last = ind.table.tail(8)
    rep.table("Confidence indicator, last end dates before Black Monday", last)

    if "sti" not in series:
        src = SOURCE["sti"]
        rep.table("Straits Times Index 2000, the source's figures (not run: pass STI closes with --sti-csv)",
                  pd.DataFrame({"source": pd.Series(src)}))
    rep.text(
        "**Why we differ from the source.** (i) Its critical times lie inside its own data windows (S&P "
        "tc = 1987.57 and tc' = 1987.44 before the October 1987 closes it fits; DJIA tc = 2008.61, "
        "tc' = 2008.15 before September 2008), where (tc - t)^z is complex; the source does not say how it "
        "handled that (its printed formula uses (t - tc)). We require tc > t2, so the constrained optimum "
        "is elsewhere, typically with z on its lower bound. (ii) Its exponents leave the usual range "
        "(DJIA z = -1.37, m = -0.13); ours are boxed in [0.1, 0.9]. (iii) Step 3 starts from random C and "
        "phi; we take the best of seeded starts, the source one unknown draw. (iv) Its omega-hat depends on "
        "an FFT convention (fs = 1000, nfft a power of two), not on the data's log-periodicity. The SSE row "
        "evaluates the source's printed formula (with |tc - t|) on our closes, beside ours. The standard "
        "LPPLS fit is the credible forecast: on 1985-01-02..1987-10-02 it puts tc at the end of December "
        "1987, about ten weeks after the crash.")
    return rep


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.lppl_forecast", description=TITLE)
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--quick", action="store_true", help="coarser profile and indicator grids")
    ap.add_argument("--sti-csv", help="CSV of daily Straits Times Index closes (not shipped)")
    ap.add_argument("--sti-date-column", default="Date")
    ap.add_argument("--sti-value-column", default="Close")
    args = ap.parse_args(argv)
    rep = run(args.out, args.quick, sti_csv=args.sti_csv, sti_date_column=args.sti_date_column,
              sti_value_column=args.sti_value_column)
    for b in rep.blocks:
        if hasattr(b, "frame"):
            print(f"\n## {b.caption}\n{b.frame.to_string()}")
        elif hasattr(b, "markdown"):
            print("\n" + b.markdown)
        else:
            print(f"\n[figure] {b.caption}: {args.out / b.path}")
    return 0


if __name__ == "__main__":
    from toolbox.cli import guarded

    sys.exit(guarded(main))
