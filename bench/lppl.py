"""Benchmark of the LPPLS fits: one window (S&P 500 1985-01-02..1987-10-02) and the
confidence-indicator grid (S&P 500 1985-01-02..1987-10-16, window 250, smallest 50,
steps 10 and 10: 920 fits), side by side with the ``lppls`` package when it is
installed (the optional extra ``bench``).

Run ``python -m bench.lppl [--json] [--quick] [--engine-only] [--filter PRESET]
[--reference-cache CSV]``; the
engine's figures are measured with the preset's filters in its search box (default
``sornette2015`` in the wide box; ``legacy`` gives the earlier box and grid), and
``filter``, ``search_box``, ``engine_share_on_search_edge`` and
``qualified_on_search_edge`` (on the first chunk) say which.

Figures (seconds are wall-clock medians on the machine that runs it):

- ``fit_s``: one multi-start fit (screening + IPOPT polish, solver already built);
  ``fit_sse``, ``fit_tc_date``, ``fit_m``, ``fit_omega``: its optimum;
  ``fit_all_starts_s`` and ``fit_all_starts_at_optimum``: IPOPT from every one of the
  60 grid starts, and how many end at the optimum.
- ``indicator_s``: the 920-fit grid on one core (workers=1), solvers already built;
  ``indicator_cold_s``: the same including the one-off solver builds;
  ``indicator_fits_per_s_per_core``: its fits per CPU-second of the one process.
- the batched engine (:mod:`toolbox.markets.lppl.engine`) on the DJIA with the
  multi-scale windows 125..750 step 5 (126 fits a day): ``engine_fits_per_s_per_core``,
  the median over ``engine_chunks`` chunks of ``engine_days_per_chunk`` consecutive end
  dates spread over the history (as the indicator runs them) of fits per CPU-second of
  one process, ``engine_fits_per_s_wall``; ``engine_ipopt_polish_fits_per_s_per_core``:
  the same screen with the previous IPOPT polish (``method="ipopt"``) on one end date;
  beside them ``indicator_fits_per_s_per_core`` (the multi-start indicator on the
  920-fit grid, the same measure; the comparison with ``lppls`` below is measured its
  way, on wall clock); ``engine_share_at_optimum``: on
  ``engine_share_windows`` (200; 20 with ``--quick``) randomly drawn DJIA windows, the
  share whose engine SSE is at most 1e-6 relative above the global reference optimum
  (:func:`~toolbox.markets.lppl.reference.share_at_optimum`: a dense grid of the
  profiled cost over the whole box, with a cell in every gap between observations
  before t2, its 64 best local minima polished; the final reference is the lower of it
  and the engine's optimum; ``engine_share_reference`` names its settings), with
  ``engine_share_max_rel_excess``, ``engine_share_within_1e-4`` and ``..._1e-2``, and
  ``engine_share_below_reference`` (the engine more than 1e-6 below the dense search's
  own optimum: how often that search alone was not global),
  ``engine_share_at_optimum_reference_inside``
  and ``engine_share_at_optimum_both_inside`` (the same share over the windows whose
  reference optimum, or both optima, lie inside the box: an optimum on the box's edge
  never qualifies, so these are the fits whose verdict the search decides;
  ``--reference-cache`` keeps the reference optima between runs, since they do not
  depend on the engine);
  ``engine_projected_djia_minutes_1_core``, ``engine_projected_djia_minutes_2_cores``
  and ``engine_projected_djia_hours_2_cores``: the full DJIA history at every trading
  day (``djia_fits_full_history`` = days with 750 days of history x 126 windows) over
  the measured rate (fits per CPU-second of one process, on chunks of 20 end dates as
  the indicator runs them, warm-start chains included), on 2 cores = 2 workers each
  given a whole core; ``engine_polish`` and ``engine_polish_sides`` (the screen minima
  polished, and whether the best of each side of t2 is added), ``engine_cold_days`` and
  ``engine_hops`` (gaps, starts, rounds; ``engine_warm_hop_starts`` on a warm day)
  name the warm starts and the basin hops of tc; ``engine_kernel_build``: which build of the compiled kernels
  ran (``simd``: AVX2 with glibc's vector math, ``scalar``, or ``numpy`` without a
  compiler), and ``engine_fits_per_s_per_core_by_build``: the simd, scalar and numpy
  paths on the same three chunks, interleaved in one process (null for a build this
  machine lacks); ``load_average_1min``: the machine's load when it ended (the machine is
  shared: read the rates with it). ``--engine-only`` prints just these.
- without ``lppls`` (the optional extra ``bench``) ``lppls_comparison`` says the
  comparison was skipped (also on stderr) and the figures above are reported; with
  ``lppls``: ``lppls_fit_s`` (a loop the bench builds: 25 single-search ``fit(1)``
  calls keeping the lowest cost, median over seeds; the package's own ``fit(25)`` returns
  the first converged search, not the best of 25),
  ``lppls_fit_best_sse``, ``lppls_default_sse_median`` and
  ``lppls_default_share_above_2x_opt`` (its default ``fit(25)`` over 20 seeds),
  ``lppls_indicator_s`` (its ``mp_compute_nested_fits`` on 2 workers), and
  ``lppls_fits_per_s_per_core`` (its fits per 2 x wall clock, pool start-up included);
  ours measured the same ways: ``fit_with_build_s`` (one fit with its solver build,
  wall clock, median of 5) and ``indicator_fits_per_s_per_core_2_workers_wall`` (the
  920-fit grid on 2 workers, fits per 2 x wall clock, pool start-up and solver builds
  included), with ``fit_speedup_vs_lppls_best_of_25`` (lppls's time over
  ``fit_with_build_s``; ``..._solver_prebuilt`` over ``fit_s``) and
  ``indicator_speedup_vs_lppls_2_workers_wall``; and
  ``share_sse_le_lppls``: the share of the 920 windows where our SSE is at or below
  lppls's (relative tolerance 1e-6, IPOPT's accuracy), with
  ``share_sse_le_lppls_in_box`` restricted to the windows where lppls's optimum lies in
  our search box (lppls's Nelder-Mead is unbounded and uses |tc - t|, so most of its fits
  have tc before t2, m > 1 or omega outside [6, 13]; those are not comparable).
"""
from __future__ import annotations

import argparse
import contextlib
import os
import random
import statistics
import sys
import time

import numpy as np
import pandas as pd

from toolbox.markets.data import load_index
from toolbox.markets.lppl import IndicatorOptions, LpplsOptions, confidence_indicator, fit_lppls, prepare_window
from toolbox.markets.lppl.lppls import _LpplsProblem, _fit_problem

FIT_WINDOW = ("1985-01-02", "1987-10-02")
IND_WINDOW = ("1985-01-02", "1987-10-16")


def _our_fit_with_build(s, repeats):
    """Wall-clock seconds of one fit including the build of its solvers (the caches
    cleared before each), measured as the ``lppls`` package's fits are: everything a
    first fit in a fresh process does."""
    from toolbox.markets.lppl import lppls as ours

    times = []
    for _ in range(repeats):
        ours._lppls_solver.cache_clear()
        ours._lppls_screen.cache_clear()
        t0 = time.perf_counter()
        fit_lppls(s, *FIT_WINDOW)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _our_fit(s, repeats):
    fit_lppls(s, *FIT_WINDOW)  # builds the solver
    times, f = [], None
    for _ in range(repeats):
        f = fit_lppls(s, *FIT_WINDOW)
        times.append(f.seconds)
    opts = LpplsOptions(polish=None)
    win = prepare_window(s, *FIT_WINDOW)
    prob = _LpplsProblem(win, opts.bounds)
    t0 = time.perf_counter()
    _, best, _, pol = _fit_problem(prob, opts)
    all_s = time.perf_counter() - t0
    at_opt = int(np.sum(np.abs(pol[:, 7] - best) <= 1e-6 * best))
    return f, statistics.median(times), all_s, at_opt, pol.shape[0]


def _lppls_obs(s, start, end):
    w = s.loc[start:end]
    t = np.array([d.toordinal() for d in w.index], dtype=float)
    return np.vstack([t, np.log(w.to_numpy())])


def _lppls_fit(s, seeds, sse_opt):
    from lppls import lppls as lp

    obs = _lppls_obs(s, *FIT_WINDOW)
    model = lp.LPPLS(observations=obs)
    best_times, best_sses, default_sses = [], [], []
    for seed in range(seeds):
        random.seed(seed)
        np.random.seed(seed)
        t0 = time.perf_counter()
        best = np.inf
        for _ in range(25):  # best of 25 searches
            try:
                tc, m, w, *_ = model.fit(1)
            except Exception:
                continue
            if tc == 0:
                continue
            best = min(best, model.func_restricted(np.array([tc, m, w]), obs))
        best_times.append(time.perf_counter() - t0)
        best_sses.append(best)
        random.seed(1000 + seed)
        np.random.seed(1000 + seed)
        tc, m, w, *_ = model.fit(25)  # its default: first success of up to 25 searches
        default_sses.append(model.func_restricted(np.array([tc, m, w]), obs) if tc != 0 else np.inf)
    d = np.array(default_sses)
    return {
        "lppls_fit_s": statistics.median(best_times),
        "lppls_fit_best_sse": float(np.min(best_sses)),
        "lppls_fit_median_best_of_25_sse": float(np.median(best_sses)),
        "lppls_default_sse_median": float(np.median(d)),
        "lppls_default_share_above_2x_opt": float(np.mean(d > 2 * sse_opt)) if sse_opt else None,
        "lppls_seeds": seeds,
    }


def _lppls_indicator(s, ours: pd.DataFrame, bounds):
    from lppls import lppls as lp

    obs = _lppls_obs(s, *IND_WINDOW)
    model = lp.LPPLS(observations=obs)
    random.seed(0)
    np.random.seed(0)
    t0 = time.perf_counter()
    res = model.mp_compute_nested_fits(workers=2, window_size=250, smallest_window_size=50,
                                       outer_increment=10, inner_increment=10, max_searches=25)
    secs = time.perf_counter() - t0
    rows = []
    for r in res:
        for f in r["res"]:
            t1, t2 = f["t1"], f["t2"]
            sel = (obs[0] >= t1) & (obs[0] <= t2)
            sub = obs[:, sel]
            sse = model.func_restricted(np.array([f["tc"], f["m"], f["w"]]), sub) if f["tc"] != 0 else np.inf
            span = t2 - t1
            # our box: tc in [t2 + tc_gap_days, t2 + tc_frac_max span] (ordinal days here)
            in_box = (t2 + bounds.tc_gap_days <= f["tc"] <= t2 + bounds.tc_frac_max * span
                      and bounds.m[0] <= f["m"] <= bounds.m[1] and bounds.omega[0] <= f["w"] <= bounds.omega[1])
            tc_first_day = t2 < f["tc"] < t2 + bounds.tc_gap_days
            rows.append({"end": pd.Timestamp.fromordinal(int(t2)), "n_obs": int(sel.sum()), "lppls_sse": sse,
                         "lppls_in_box": bool(in_box), "lppls_tc_first_day": bool(tc_first_day)})
    lp_df = pd.DataFrame(rows)
    # lppls anchors its end dates at the first date, ours at the last: fit ours on its windows
    fopts = IndicatorOptions().fit
    ours_sse = []
    for r in rows:
        w = s.loc[:r["end"]].iloc[-r["n_obs"]:]
        ours_sse.append(fit_lppls(w, options=fopts).sse if len(w) == r["n_obs"] else np.nan)
    m = lp_df.assign(sse=ours_sse).dropna(subset=["sse"])
    if not len(m):
        raise BenchError(f"none of lppls's {len(lp_df)} windows could be cut from the S&P 500 closes "
                         f"(ends {lp_df['end'].min().date()}..{lp_df['end'].max().date()})")
    le = m["sse"] <= m["lppls_sse"] * (1 + 1e-6)
    inb = m["lppls_in_box"]
    return {
        "lppls_indicator_s": secs,
        "lppls_indicator_fits": int(len(lp_df)),
        "lppls_fits_per_s_per_core": len(lp_df) / (2 * secs),
        "compared_windows": int(len(m)),
        "share_sse_le_lppls": float(le.mean()),
        "share_sse_le_lppls_in_box": float(le[inb].mean()) if inb.any() else "no lppls optimum lies in our box",
        "lppls_share_in_box": float(inb.mean()),
        "lppls_share_tc_within_a_day_after_t2": float(m["lppls_tc_first_day"].mean()),
        "lppls_share_tc_before_t2": float(np.mean([r["tc"] <= r["t2"] for x in res for r in x["res"]])),
        "median_sse_ratio_ours_over_lppls": float(np.median(m["sse"] / m["lppls_sse"])),
    }


class BenchError(Exception):
    """A comparison that cannot be made (its reason)."""


def _engine(quick: bool, preset: str = "sornette2015", reference_cache=None) -> dict:
    from toolbox.markets.lppl import decimal_year
    from toolbox.errors import FitError
    from toolbox.markets.lppl import native
    from toolbox.markets.lppl.engine import EngineOptions, fit_end_dates
    from toolbox.markets.lppl.reference import ReferenceOptions, share_at_optimum

    dj = load_index("djia")
    lengths = list(range(750, 124, -5))
    opts = EngineOptions.preset(preset)
    t = decimal_year(dj.index)
    p = dj.to_numpy()
    # chunks of the indicator's size (MultiScaleOptions.chunk_days): with warm starts a
    # chunk that starts inside a week fits the days since its cold day too, as there
    n_chunks, days = (2, 20) if quick else (8, 20)
    starts = np.linspace(800, dj.size - 3 * days, n_chunks).astype(int)
    # the chunks as the indicator cuts them (toolbox.markets.lppl.scale.chunk_ends): with
    # warm starts each begins on a cold day and runs to the first cold day after `days`
    from toolbox.markets.lppl.scale import chunk_ends

    spans = [chunk_ends(np.arange(s0, dj.size), days, dj.index, opts.cold_days)[1 if opts.cold_days else 0]
             for s0 in starts]
    fit_end_dates(dj.index, p, t, [starts[0]], lengths, opts)  # warm-up (imports, allocations)
    rates, n, cpu_all, wall_all = [], 0, 0.0, 0.0
    for span in spans:  # chunks of consecutive end dates, as the indicator runs them
        c0, w0 = time.process_time(), time.perf_counter()
        k = len(fit_end_dates(dj.index, p, t, span, lengths, opts))
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        rates.append(k / cpu)
        n += k
        cpu_all += cpu
        wall_all += wall
    rate = statistics.median(rates)
    # the builds side by side on the same three chunks (one process, interleaved)
    by_build = {}
    sub = starts[1::3][:3]
    for _ in range(2 if not quick else 1):
        for name in ("simd", "scalar", "numpy"):
            o = EngineOptions.preset(preset, kernel="numpy") if name == "numpy" else opts
            try:
                ctx = native.forced_build(name) if name != "numpy" else contextlib.nullcontext()
                with ctx:
                    for s0 in sub:
                        c0 = time.process_time()
                        k = len(fit_end_dates(dj.index, p, t, np.arange(s0, s0 + 5), lengths, o))
                        by_build.setdefault(name, []).append(k / (time.process_time() - c0))
            except FitError:
                by_build[name] = None  # that build does not exist where the benchmark ran
    # the same screen with the IPOPT polish (the previous engine), on one end date
    iopts = EngineOptions.preset(preset, method="ipopt")
    e = int(starts[len(starts) // 2])
    fit_end_dates(dj.index, p, t, [e], lengths[:3], iopts)  # builds solvers for the first lengths
    c0 = time.process_time()
    k = len(fit_end_dates(dj.index, p, t, [e], lengths, iopts))
    ipopt_rate = k / (time.process_time() - c0)
    total = (dj.size - 749) * len(lengths)
    n_win = 20 if quick else 200
    df = share_at_optimum(dj, lengths, n_windows=n_win, seed=0, options=opts, reference_cache=reference_cache)
    rows = fit_end_dates(dj.index, p, t, spans[0], lengths, opts)
    edge = np.array([r["on_edge"] for r in rows])
    qual = np.array([r["qualified"] for r in rows])
    return {"filter": preset, "search_box": opts.bounds.describe(),
            "engine_share_on_search_edge": float(edge.mean()),
            "qualified_on_search_edge": int((edge & qual).sum()), "engine_qualified_fits": int(qual.sum()),
            "engine_fits": n, "engine_chunks": int(n_chunks), "engine_days_per_chunk": float(np.mean([len(s) for s in spans])),
            "engine_fits_per_s_per_core": rate, "engine_fits_per_s_per_core_chunks": [round(r, 1) for r in rates],
            "engine_fits_per_s_wall": n / wall_all,
            "engine_ipopt_polish_fits_per_s_per_core": ipopt_rate,
            "engine_share_at_optimum": float(df["at_optimum"].mean()),
            "engine_share_windows": int(len(df)), "engine_share_max_rel_excess": float(df["rel_excess"].max()),
            # the engine below the reference search's own optimum (the final reference is
            # the lower of the two): how often the dense search alone was not global
            "engine_share_below_reference": float(df["engine_below_dense"].mean()),
            "engine_share_within_1e-4": float((df["rel_excess"] <= 1e-4).mean()),
            "engine_share_within_1e-2": float((df["rel_excess"] <= 1e-2).mean()),
            "engine_share_reference": "dense_reference: " + ReferenceOptions().key(opts.bounds),
            # the windows whose reference optimum lies inside the box (where a fit can qualify)
            "engine_share_windows_reference_inside": int((~df["reference_on_edge"]).sum()),
            "engine_share_at_optimum_reference_inside": float(df.loc[~df["reference_on_edge"], "at_optimum"].mean()),
            "engine_share_at_optimum_both_inside": float(
                df.loc[~df["reference_on_edge"] & ~df["engine_on_edge"], "at_optimum"].mean()),
            "engine_kernel_build": native.build(),
            "engine_fits_per_s_per_core_by_build": {k: (None if v is None else statistics.median(v))
                                                    for k, v in by_build.items()},
            "engine_polish": opts.polish, "engine_polish_sides": opts.polish_sides, "engine_neighbours": opts.neighbours,
            "engine_cold_days": opts.cold_days,
            "engine_hops": [opts.hop_gaps, opts.hop_starts, opts.hop_rounds], "engine_warm_hop_starts": opts.warm_hop_starts,
            "engine_grid": [opts.n_tc, opts.n_m, opts.n_omega],
            "djia_fits_full_history": int(total),
            "engine_projected_djia_minutes_1_core": total / rate / 60,
            "engine_projected_djia_hours_2_cores": total / (2 * rate) / 3600,
            "engine_projected_djia_minutes_2_cores": total / (2 * rate) / 60,
            "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}


def measure(quick: bool = False, engine_only: bool = False, preset: str = "sornette2015",
            reference_cache=None) -> dict:
    """The benchmark figures (see the module docstring)."""
    from toolbox.markets.lppl.common import filter_preset

    filter_preset(preset)  # an unknown name fails before any work
    if engine_only:
        return _engine(quick, preset, reference_cache)
    s = load_index("sp500")
    out = {}
    f, fit_s, all_s, at_opt, n_all = _our_fit(s, 3 if quick else 15)
    out.update({"fit_s": fit_s, "fit_sse": f.sse, "fit_tc": f.tc, "fit_tc_date": str(f.tc_date.date()),
                "fit_m": f.m, "fit_omega": f.omega, "fit_n_starts": f.n_starts, "fit_n_polished": f.n_polished,
                "fit_all_starts_s": all_s, "fit_all_starts_at_optimum": f"{at_opt}/{n_all}"})
    opts = IndicatorOptions()
    t0 = time.perf_counter()
    ind = confidence_indicator(s, *IND_WINDOW, options=opts, workers=1, progress=False)
    out["indicator_cold_s"] = time.perf_counter() - t0
    c0 = time.process_time()
    ind = confidence_indicator(s, *IND_WINDOW, options=opts, workers=1, progress=False)
    out["indicator_s"] = ind.seconds
    out["indicator_fits"] = int(len(ind.fits))
    out["indicator_fits_per_s_per_core"] = len(ind.fits) / (time.process_time() - c0)
    out.update(_engine(quick, preset, reference_cache))
    if quick:
        out["lppls_comparison"] = "not run with --quick (it needs the lppls package and minutes)"
        return out
    # measured as the lppls package is below: a first fit with its solver build, and the
    # grid on 2 worker processes, fits per (2 x wall clock) including the pool's start-up
    out["fit_with_build_s"] = _our_fit_with_build(s, 5)
    t0 = time.perf_counter()
    ind2 = confidence_indicator(s, *IND_WINDOW, options=opts, workers=2, progress=False)
    wall2 = time.perf_counter() - t0
    out["indicator_2_workers_s"] = wall2
    out["indicator_fits_per_s_per_core_2_workers_wall"] = len(ind2.fits) / (2 * wall2)
    try:
        import lppls  # noqa: F401
    except ImportError:
        out["lppls_comparison"] = LPPLS_MISSING
        print(f"bench.lppl: {LPPLS_MISSING}", file=sys.stderr)
        return out
    out.update(_lppls_fit(s, 20, f.sse))
    out.update(_lppls_indicator(s, ind.fits, opts.fit.bounds))
    out["lppls_comparison"] = "run"
    # like for like: both times include everything a fit does (our solver build too)
    out["fit_speedup_vs_lppls_best_of_25"] = out["lppls_fit_s"] / out["fit_with_build_s"]
    out["fit_speedup_vs_lppls_best_of_25_solver_prebuilt"] = out["lppls_fit_s"] / out["fit_s"]
    out["indicator_speedup_vs_lppls_2_workers_wall"] = (
        out["indicator_fits_per_s_per_core_2_workers_wall"] / out["lppls_fits_per_s_per_core"])
    return out


#: what the figures say when the optional ``lppls`` package is missing
LPPLS_MISSING = ("comparison with the lppls package skipped: it is not installed "
                 "(pip install -e '.[bench]'); our own figures are above")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.lppl", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--quick", action="store_true", help="fewer repeats and windows, no lppls comparison")
    ap.add_argument("--engine-only", action="store_true", help="only the batched engine's figures")
    ap.add_argument("--filter", default="sornette2015", metavar="PRESET",
                    help="the engine's filter preset and its search box (sornette2015, lppls, legacy)")
    ap.add_argument("--reference-cache", default=None, metavar="CSV",
                    help="reference optima of the share at the optimum, read where present and "
                         "written back (the dense-grid reference does not depend on the engine)")
    args = ap.parse_args(argv)
    from toolbox.errors import InputError

    try:
        res = measure(args.quick, args.engine_only, args.filter, args.reference_cache)
    except (BenchError, InputError) as exc:
        print(f"bench.lppl: {exc}", file=sys.stderr)
        return 2
    if args.json:
        from toolbox.cli import emit_json

        emit_json(res)
    else:
        for k, v in res.items():
            print(f"{k:40s} {v:.6g}" if isinstance(v, float) else f"{k:40s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
