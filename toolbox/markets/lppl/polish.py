"""The polish stage of the batched engine: the Newton problems of each window (its
best screen cells), batched by padded length, and the restarts from neighbouring
window lengths."""
from __future__ import annotations

from typing import Dict, List, Tuple

import numpy as np

from toolbox.markets.lppl.lppls import _pad
from toolbox.markets.lppl.native import best_minima, use_native
from toolbox.markets.lppl.newton import newton_polish, profile_value, tc_var


class Interrupted(Exception):
    """Raised between IPOPT solves when the caller's ``should_stop`` says so."""


def _best_cells(sse: np.ndarray, lmin: np.ndarray, n: int) -> Tuple[np.ndarray, np.ndarray]:
    """Per window (first axis) the flat indices of its ``n`` best local minima in rank
    order (ties by index, as a stable sort) and which of them exist; a window without
    any interior minimum gets its best cell."""
    K = sse.shape[0]
    F = np.where(lmin, sse, np.inf).reshape(K, -1)
    n = min(n, F.shape[1])
    part = np.argpartition(F, n - 1, axis=1)[:, :n] if n < F.shape[1] else np.tile(np.arange(n), (K, 1))
    vals = np.take_along_axis(F, part, axis=1)
    order = np.lexsort((part, vals), axis=1)
    cells = np.take_along_axis(part, order, axis=1)
    ok = np.isfinite(np.take_along_axis(vals, order, axis=1))
    none = ~ok[:, 0]
    if none.any():
        G = np.where(np.isfinite(sse), sse, np.inf).reshape(K, -1)
        cells[none, 0] = np.argmin(G[none], axis=1)
        ok[none, 0] = True
    return cells, ok


def _newton_windows(e, t, y, lengths, sel, sse, lmin, axes, opts):
    """The polish problems of one end date: per selected window its scaled data, box and
    the starts (its best screen cells; ``lmin`` the local-minimum mask, or None for the
    compiled search of :func:`~toolbox.markets.lppl.native.best_minima`)."""
    dtc, m, om = axes
    T, Mm, W = sse.shape[1:]
    sel = list(sel)
    if lmin is None:  # the compiled search (the same cells as the numpy one, ties by index)
        cells, ok = best_minima(sse[sel], opts.polish)
    else:
        cells, ok = _best_cells(sse[sel], lmin[sel], opts.polish)
    nb = int(np.searchsorted(dtc, 0.0))      # tc cells before t2
    if getattr(opts, "polish_sides", False) and 0 < nb < T:
        cells, ok = _with_sides(sse[sel], None if lmin is None else lmin[sel], nb, cells, ok)
    it, im, iw = np.unravel_index(cells, (T, Mm, W))
    out = []
    te, ye = t[:e + 1], y[:e + 1]
    for q, k in enumerate(sel):
        L = int(lengths[k])
        tw, yw = te[-L:], ye[-L:]
        span = float(tw[-1] - tw[0])
        ymean = float(yw.mean())
        lb, ub = opts.bounds.box(span)
        c = ok[q]
        X0 = np.column_stack([dtc[it[q, c]] / span, m[im[q, c]], om[iw[q, c]]])
        out.append({"e": e, "k": k, "L": L, "span": span, "ymean": ymean, "s": (tw - tw[-1]) / span,
                    "y": yw - ymean, "sums": _window_sums(yw - ymean), "lb": lb, "ub": ub, "x0": X0})
    return out


def _with_sides(sse, lmin, nb, cells, ok):
    """``cells``/``ok`` (K, n) of each window's starts, with the best local minimum of
    each side of t2 (the tc cells ``[:nb]`` before it, ``[nb:]`` after it; a minimum of
    a side alone, its cut edge open) appended where it is not among them already."""
    K, T, M, W = sse.shape
    extra = []
    for lo, hi in ((0, nb), (nb, T)):
        part = np.ascontiguousarray(sse[:, lo:hi])
        if lmin is None:
            c, o = best_minima(part, 1)
        else:
            c, o = _best_cells(part, _side_minima(part), 1)
        it, im, iw = np.unravel_index(c[:, 0], (hi - lo, M, W))
        flat = np.ravel_multi_index((it + lo, im, iw), (T, M, W))
        have = (cells == flat[:, None]) & ok
        fin = np.isfinite(sse.reshape(K, -1)[np.arange(K), flat])
        extra.append((flat, o[:, 0] & fin & ~have.any(1)))
    cells = np.column_stack([cells] + [f for f, _ in extra])
    ok = np.column_stack([ok] + [o for _, o in extra])
    return cells, ok


def _side_minima(part):
    """The local-minimum mask of one side's cells (numpy path)."""
    from toolbox.markets.lppl.engine import _local_minima

    return _local_minima(part)


def _window_sums(yc):
    """``(sum w, sum w y, sum w y^2)`` of a window's centred prices (weights 1)."""
    return float(yc.size), float(yc.sum()), float((yc * yc).sum())


def _run_newton(wins, opts, should_stop):
    """Polish every window's starts in batches of similar (padded) length; per window the
    best converged start (else the best reached): (x, sse, beta, converged)."""
    groups = _groups([wn["L"] for wn in wins], opts)
    best = [None] * len(wins)
    for npad in sorted(groups):
        members = groups[npad]
        cap = _NATIVE_BATCH if use_native(opts.kernel) else max(1, _BATCH_POINTS // npad)  # problems per batch
        batch, count = [], 0
        for pos, i in enumerate(members):
            batch.append(i)
            count += len(wins[i]["x0"])
            if count < cap and pos < len(members) - 1:
                continue
            if should_stop is not None and should_stop():
                raise Interrupted("stopped between polish batches")
            _newton_batch([wins[j] for j in batch], batch, npad, opts, best)
            batch, count = [], 0
    return best


def _groups(lengths, opts) -> Dict[int, list]:
    """Problems (by their window lengths) grouped by padded length. The compiled kernels
    skip a problem's trailing zero weights, so there every problem shares one group
    padded to the longest (a problem's sums, and so its iterations, do not depend on its
    padding): fewer, larger batches and fewer numpy calls per Newton iteration."""
    groups: Dict[int, list] = {}
    if use_native(opts.kernel) and len(lengths):
        groups[max(_pad(L, opts.pad_bucket) for L in lengths)] = list(range(len(lengths)))
        return groups
    for i, L in enumerate(lengths):
        groups.setdefault(_pad(L, opts.pad_bucket), []).append(i)
    return groups


def _newton_batch(items, ids, npad, opts, best):
    S, Yb, Wb, X0, LB, UB, owner, rows = _stack(items, npad)
    res = newton_polish(X0, LB, UB, S, Yb, Wb, rtol=opts.newton_rtol, max_iter=opts.newton_max_iter,
                        native=use_native(opts.kernel), sums=_data_sums(items, owner), data_rows=rows)
    for q, wid in enumerate(ids):
        j = np.flatnonzero(owner == q)
        ok = j[res.converged[j]]
        pick = ok if ok.size else j
        b = int(pick[np.argmin(res.sse[pick])])
        best[wid] = (res.x[b], float(res.sse[b]), res.beta[b], bool(ok.size))


def _data_sums(items, owner):
    """Per problem ``(sum w, sum w y, sum w y^2)`` over its window's own points (not its
    padded row), so that its numbers do not depend on the batch it shares."""
    per = np.array([it["sums"] if "sums" in it else
                    (float(it["L"]), float(it["y"].sum()), float((it["y"] * it["y"]).sum())) for it in items])
    per = per[owner]
    return per[:, 0], per[:, 1], per[:, 2]


def share_rows(wins, opts) -> None:
    """With the compiled kernels: stack the data rows of all the windows ``wins`` once
    (padded to the longest; the kernels skip a row's zero padding) and let every polish
    problem of them (starts, neighbour restarts, hops) read its window's row there, instead
    of copying the rows again for each batch. The same numbers either way."""
    if not wins or not use_native(opts.kernel):
        return
    npad = max(_pad(wn["L"], opts.pad_bucket) for wn in wins)
    S = np.empty((len(wins), npad))
    Yb = np.zeros((len(wins), npad))
    Wb = np.zeros((len(wins), npad))
    for q, wn in enumerate(wins):
        L = wn["L"]
        S[q, :L] = wn["s"]
        S[q, L:] = wn["s"][0]
        Yb[q, :L] = wn["y"]
        Wb[q, :L] = 1.0
        wn["_data"], wn["_row"] = (S, Yb, Wb), q


def _stack(items, npad):
    """The windows as padded data rows (one per window) and their starts as problems:
    data, starts, boxes, each problem's item (window) and each problem's data row (its
    window's row: in the rows of :func:`share_rows` when the items carry them)."""
    nprob = sum(len(it["x0"]) for it in items)
    shared = items[0].get("_data") if items else None
    if shared is not None and all(it.get("_data") is shared for it in items):
        X0, LB, UB = np.empty((nprob, 3)), np.empty((nprob, 3)), np.empty((nprob, 3))
        owner = np.empty(nprob, np.int64)
        rows = np.empty(nprob, np.int64)
        i = 0
        for q, it in enumerate(items):
            n = len(it["x0"])
            X0[i:i + n], LB[i:i + n], UB[i:i + n] = it["x0"], it["lb"], it["ub"]
            owner[i:i + n] = q
            rows[i:i + n] = it["_row"]
            i += n
        return shared[0], shared[1], shared[2], X0, LB, UB, owner, rows
    S = np.empty((len(items), npad))
    Yb = np.zeros((len(items), npad))
    Wb = np.zeros((len(items), npad))
    X0, LB, UB = np.empty((nprob, 3)), np.empty((nprob, 3)), np.empty((nprob, 3))
    owner = np.empty(nprob, np.int64)
    i = 0
    for q, it in enumerate(items):
        n, L = len(it["x0"]), it["L"]
        S[q, :L] = it["s"]
        S[q, L:] = it["s"][0]  # padding: weight 0, still before tc
        Yb[q, :L] = it["y"]
        Wb[q, :L] = 1.0
        X0[i:i + n], LB[i:i + n], UB[i:i + n] = it["x0"], it["lb"], it["ub"]
        owner[i:i + n] = q
        i += n
    return S, Yb, Wb, X0, LB, UB, owner, owner


def _near(lengths, k, n) -> List[int]:
    """Indices of the ``n`` window lengths on each side of ``lengths[k]`` (by length)."""
    if n <= 0:
        return []
    order = np.argsort(np.asarray(lengths), kind="stable")
    r = int(np.flatnonzero(order == k)[0])
    return [int(order[j]) for j in range(max(0, r - n), min(len(order), r + n + 1)) if j != r]


def _vunit(X, lb, ub):
    """Starts (P, 3) in the box-scaled units of the polish (tc direction in logarithm)."""
    lo = np.column_stack([tc_var(lb[:, 0]), lb[:, 1], lb[:, 2]])
    hi = np.column_stack([tc_var(ub[:, 0]), ub[:, 1], ub[:, 2]])
    return (np.column_stack([tc_var(X[:, 0]), X[:, 1], X[:, 2]]) - lo) / (hi - lo)


def _from_neighbours(wins, best, lengths, opts, should_stop):
    """Second pass: each wanted window tries the optima of the ``neighbours`` nearest
    lengths on each side at the same end date (the same tc, m and omega, clipped into its
    own box). Those not within ``neighbour_sep`` (box units) of its own optimum are
    evaluated; those whose cost is below ``1 + neighbour_margin`` times its optimum's are
    polished, and a better converged result replaces the window's."""
    rank = np.empty(len(lengths), int)
    rank[np.argsort(np.asarray(lengths), kind="stable")] = np.arange(len(lengths))
    at = {(wn["e"], int(rank[wn["k"]])): i for i, wn in enumerate(wins)}
    I, J = [], []
    for i, wn in enumerate(wins):
        if not wn["want"]:
            continue
        r = int(rank[wn["k"]])
        for d in range(1, opts.neighbours + 1):
            for j in (at.get((wn["e"], r - d)), at.get((wn["e"], r + d))):
                if j is not None:
                    I.append(i)
                    J.append(j)
    if not I:
        return best
    I, J = np.array(I), np.array(J)
    X = np.array([b[0] for b in best])
    F = np.array([b[1] for b in best])
    span = np.array([wn["span"] for wn in wins])
    LB = np.array([wn["lb"] for wn in wins])
    UB = np.array([wn["ub"] for wn in wins])
    C = np.clip(np.column_stack([X[J, 0] * span[J] / span[I], X[J, 1], X[J, 2]]), LB[I], UB[I])
    far = np.abs(_vunit(C, LB[I], UB[I]) - _vunit(X[I], LB[I], UB[I])).max(1) > opts.neighbour_sep
    I, C = I[far], C[far]
    if not I.size:
        return best
    f0 = np.empty(I.size)
    for npad, qs in _groups([wins[i]["L"] for i in I], opts).items():
        items = [dict(wins[I[q]], x0=C[q:q + 1]) for q in qs]
        S, Yb, Wb, X0, _, _, owner, rows = _stack(items, npad)
        f0[qs] = profile_value(X0, S, Yb, Wb, native=use_native(opts.kernel), data_sums=_data_sums(items, owner),
                               rows=rows)
    better = f0 < F[I] * (1 + opts.neighbour_margin)
    if not better.any():
        return best
    again, owner = [], []
    for i in np.unique(I[better]):
        again.append(dict(wins[i], x0=C[better & (I == i)]))
        owner.append(int(i))
    best2 = _run_newton(again, opts, should_stop)
    out = list(best)
    for i, b2 in zip(owner, best2):
        if b2[3] and (b2[1] < out[i][1] or not out[i][3]):
            out[i] = b2
    return out


#: points (problems x padded length) per Newton batch: large enough to amortise numpy's
#: per-call overhead, small enough to stay in cache
_BATCH_POINTS = 400_000
#: problems per Newton batch with the compiled kernels (each problem's points are
#: streamed in blocks, so the batch's size is bounded by its per-problem arrays only)
_NATIVE_BATCH = 4096


def _gap_hops(wins, best, opts, should_stop, gaps=None, starts=None, rounds=None):
    """Basin hops of tc across the observations: with ``|tc - t|`` the cost has a kink
    wherever tc crosses an observation, so for tc inside the window every gap between
    two consecutive observations can hold its own local minimum, and a polish ends in
    the gap it started in or next to it. For each wanted window whose best optimum has
    tc before t2, the cost is evaluated at the midpoints of the ``gaps`` gaps on each
    side of the optimum's (inside the box; the optimum's m and omega), the ``starts``
    lowest are polished, and a better converged result replaces the window's; repeated
    ``rounds`` times from the windows that improved."""
    G = opts.hop_gaps if gaps is None else gaps
    S = opts.hop_starts if starts is None else starts
    R = opts.hop_rounds if rounds is None else rounds
    out = list(best)
    todo = [i for i, wn in enumerate(wins) if wn.get("want", True)]
    for _ in range(R if G > 0 and S > 0 else 0):
        items, owner = [], []
        for i in todo:
            x = out[i][0]
            if not x[0] < 0:
                continue
            s = wins[i]["s"]
            mids = 0.5 * (s[:-1] + s[1:])
            g = int(np.searchsorted(s, x[0])) - 1          # s[g] < s_c <= s[g + 1]
            js = [j for j in range(g - G, g + G + 1) if j != g and 0 <= j < mids.size and mids[j] >= wins[i]["lb"][0]]
            if not js:
                continue
            C = np.column_stack([mids[js], np.full(len(js), x[1]), np.full(len(js), x[2])])
            items.append(dict(wins[i], x0=C))
            owner.append(i)
        if not items:
            break
        if should_stop is not None and should_stop():
            raise Interrupted("stopped between polish batches")
        vals = [None] * len(items)
        for npad, qs in _groups([it["L"] for it in items], opts).items():
            grp = [items[q] for q in qs]
            Sb, Yb, Wb, X0, _, _, own, rows = _stack(grp, npad)
            f0 = profile_value(X0, Sb, Yb, Wb, native=use_native(opts.kernel), data_sums=_data_sums(grp, own), rows=rows)
            for r, q in enumerate(qs):
                vals[q] = f0[own == r]
        again = []
        for it, v in zip(items, vals):
            v = np.where(np.isfinite(v), v, np.inf)
            pick = np.argsort(v, kind="stable")[:S]
            again.append(dict(it, x0=it["x0"][pick]))
        best2 = _run_newton(again, opts, should_stop)
        todo = []
        for i, b2 in zip(owner, best2):
            if b2[3] and b2[1] < out[i][1] * (1 - 1e-12):
                out[i] = b2
                todo.append(i)
        if not todo:
            break
    return out
