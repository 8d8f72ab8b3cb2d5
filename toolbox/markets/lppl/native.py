"""Compiled kernels of the batched LPPLS engine: the screen's moment sums and the Newton
polish's moments, one pass over the data in C instead of a dozen numpy passes.

The two loops that dominate the engine are written here in plain C, compiled once with
the system compiler (:func:`toolbox.codegen.build_shared`, cached on disk) and called
through :mod:`ctypes`:

- ``fc_lppl_screen``: for one end date and every ``tc`` cell, the running sums of the
  LPPLS regressors over the points backwards from the end date, read off at every
  window length, and the slaved cost of each ``(m, omega)`` cell by the same centred
  3 x 3 Cholesky as :func:`toolbox.markets.lppl.engine.screen_end_date`'s numpy path.
- ``fc_lppl_moments``: per polish problem the sums ``sum w E {1, r, L, r^2, rL, L^2}``
  of the eleven channels (or the channel sums alone), as
  :func:`toolbox.markets.lppl.newton._moments` computes them in numpy.

The arithmetic is the numpy path's; only the order of the additions differs (running
sums instead of blocked products), so results agree to rounding
(tests/test_lppl_native.py). Without a compiler, or with ``kernel="numpy"``, the numpy
path runs.
"""
from __future__ import annotations

import ctypes
import threading
from typing import Optional

import numpy as np

from toolbox.errors import FitError

__all__ = ["KERNELS", "use_native", "screen_sse", "moments"]

#: the engine's kernel choices
KERNELS = ("auto", "c", "numpy")

_SRC = r"""
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* One end date. gap[n] = t2 - t(n-th point backwards from the end date), yy the log
   prices (same order, centred on the last), dtc the tc - t2 cells, mm and om the m and
   omega cells; lengths[order[p]] ascending. Output sse (K, T, M, W); NaN where the
   centred Gram matrix is not positive definite. */
int fc_lppl_screen(int64_t N, const double *gap, const double *yy,
                   int64_t T, const double *dtc, int64_t M, const double *mm,
                   int64_t W, const double *om, int64_t K, const int64_t *lengths,
                   const int64_t *order, double *sse)
{
    const int64_t MW = M * W;
    double *acc = malloc(sizeof(double) * (size_t)(8 * MW + 6 * M + 4 * W));
    if (!acc) return 1;
    double *am = acc + 8 * MW;     /* s_f, s_ff, s_yf: 3 M */
    double *ev = am + 3 * M;       /* e1, e2, y e1 of the point: 3 M */
    double *tw = ev + 3 * M;       /* cos, sin, cos 2, sin 2 of the point: 4 W */
    const double ridge = 1.0 + 1e-12;
    for (int64_t it = 0; it < T; ++it) {
        memset(acc, 0, sizeof(double) * (size_t)(8 * MW + 3 * M));
        double sy = 0.0, syy = 0.0;
        int64_t p = 0;
        for (int64_t n = 0; n < N && p < K; ++n) {
            const double lg = log(dtc[it] + gap[n]);
            const double y = yy[n];
            sy += y;
            syy += y * y;
            for (int64_t i = 0; i < M; ++i) {
                const double e1 = exp(mm[i] * lg);
                ev[i] = e1;
                ev[M + i] = e1 * e1;
                ev[2 * M + i] = e1 * y;
                am[i] += e1;
                am[M + i] += e1 * e1;
                am[2 * M + i] += e1 * y;
            }
            for (int64_t j = 0; j < W; ++j) {
                const double ph = om[j] * lg;
                const double c = cos(ph), s = sin(ph);
                tw[j] = c;
                tw[W + j] = s;
                tw[2 * W + j] = c * c - s * s;
                tw[3 * W + j] = 2.0 * s * c;
            }
            for (int64_t i = 0; i < M; ++i) {
                const double e1 = ev[i], e2 = ev[M + i], ye = ev[2 * M + i];
                double *a = acc + i * W;
                for (int64_t j = 0; j < W; ++j) {
                    a[j] += e1 * tw[j];
                    a[MW + j] += e1 * tw[W + j];
                    a[2 * MW + j] += e2 * tw[j];
                    a[3 * MW + j] += e2 * tw[W + j];
                    a[4 * MW + j] += e2 * tw[2 * W + j];
                    a[5 * MW + j] += e2 * tw[3 * W + j];
                    a[6 * MW + j] += ye * tw[j];
                    a[7 * MW + j] += ye * tw[W + j];
                }
            }
            while (p < K && lengths[order[p]] == n + 1) {
                const int64_t k = order[p++];
                const double nn = (double)(n + 1);
                const double ym = sy / nn, syyc = syy - sy * ym;
                double *out = sse + (k * T + it) * MW;
                for (int64_t i = 0; i < M; ++i) {
                    const double sf = am[i], sff = am[M + i], syf = am[2 * M + i];
                    const double fm = sf / nn;
                    const double a11 = sff - sf * fm, b1 = syf - sf * ym;
                    const double l11 = sqrt(a11 * ridge);
                    const double z1 = b1 / l11;
                    const double *a = acc + i * W;
                    for (int64_t j = 0; j < W; ++j) {
                        const double sg = a[j], sh = a[MW + j];
                        const double gm = sg / nn, hm = sh / nn;
                        const double a12 = a[2 * MW + j] - sf * gm, a13 = a[3 * MW + j] - sf * hm;
                        const double a22 = 0.5 * (sff + a[4 * MW + j]) - sg * gm;
                        const double a23 = 0.5 * a[5 * MW + j] - sg * hm;
                        const double a33 = 0.5 * (sff - a[4 * MW + j]) - sh * hm;
                        const double b2 = a[6 * MW + j] - sg * ym, b3 = a[7 * MW + j] - sh * ym;
                        const double l21 = a12 / l11, l31 = a13 / l11;
                        const double l22 = sqrt(a22 * ridge - l21 * l21);
                        const double l32 = (a23 - l31 * l21) / l22;
                        const double l33 = sqrt(a33 * ridge - l31 * l31 - l32 * l32);
                        const double z2 = (b2 - l21 * z1) / l22;
                        const double z3 = (b3 - l31 * z1 - l32 * z2) / l33;
                        out[i * W + j] = syyc - (z1 * z1 + z2 * z2 + z3 * z3);
                    }
                }
            }
        }
    }
    free(acc);
    return 0;
}

/* Per problem b (data row rows[b], or b) at x[b] = (s_c, m, omega): the sums over the
   points with w != 0 of the eleven channels w e1 {1, cos, sin}, e2 {1, cos, sin, cos 2,
   sin 2}, w e1 y {1, cos, sin} (e1 = exp(m L), L = ln(s_c - s), e2 = e1^2), times the
   factors {1, r, L, r^2, r L, L^2} (r = 1 / (s_c - s)) when nfac is 6 (out (B, 6, 11)),
   or alone when nfac is 1 (out (B, 11)). */
int fc_lppl_moments(int64_t B, int64_t N, const double *x, const double *s, const double *y,
                    const double *w, const int64_t *rows, int64_t nfac, double *out)
{
    for (int64_t b = 0; b < B; ++b) {
        const int64_t r = rows ? rows[b] : b;
        const double *sb = s + r * N, *yb = y + r * N, *wb = w + r * N;
        const double sc = x[3 * b], m = x[3 * b + 1], om = x[3 * b + 2];
        double acc[66];
        memset(acc, 0, sizeof acc);
        for (int64_t n = 0; n < N; ++n) {
            const double wn = wb[n];
            if (wn == 0.0) continue;
            const double dt = sc - sb[n];
            const double L = log(dt);
            const double we1 = exp(m * L) * wn;
            const double ph = om * L;
            const double c = cos(ph), sn = sin(ph);
            const double we2 = we1 * we1;
            const double yn = yb[n];
            double ch[11];
            ch[0] = we1;
            ch[1] = we1 * c;
            ch[2] = we1 * sn;
            ch[3] = we2;
            ch[4] = we2 * c;
            ch[5] = we2 * sn;
            ch[6] = we2 * (c * c - sn * sn);
            ch[7] = 2.0 * (ch[5] * c);
            ch[8] = we1 * yn;
            ch[9] = ch[1] * yn;
            ch[10] = ch[2] * yn;
            if (nfac == 1) {
                for (int q = 0; q < 11; ++q) acc[q] += ch[q];
            } else {
                const double ri = 1.0 / dt;
                const double f[6] = {1.0, ri, L, ri * ri, ri * L, L * L};
                for (int k = 0; k < 6; ++k)
                    for (int q = 0; q < 11; ++q) acc[11 * k + q] += f[k] * ch[q];
            }
        }
        memcpy(out + b * 11 * nfac, acc, sizeof(double) * (size_t)(11 * nfac));
    }
    return 0;
}
"""

_lock = threading.Lock()
_lib: Optional[ctypes.CDLL] = None
_tried = False


def _library() -> Optional[ctypes.CDLL]:
    """The compiled kernels (built on first use, then cached), or None without a compiler."""
    global _lib, _tried
    with _lock:
        if not _tried:
            _tried = True
            from toolbox.codegen import build_shared

            so = build_shared("fc_lppl", _SRC)
            if so is not None:
                try:
                    lib = ctypes.CDLL(str(so))
                    i64, ptr = ctypes.c_int64, ctypes.c_void_p
                    lib.fc_lppl_screen.argtypes = [i64, ptr, ptr, i64, ptr, i64, ptr, i64, ptr, i64, ptr, ptr, ptr]
                    lib.fc_lppl_screen.restype = ctypes.c_int
                    lib.fc_lppl_moments.argtypes = [i64, i64, ptr, ptr, ptr, ptr, ptr, i64, ptr]
                    lib.fc_lppl_moments.restype = ctypes.c_int
                    _lib = lib
                except (OSError, AttributeError):
                    _lib = None
        return _lib


def use_native(kernel: str) -> bool:
    """Whether ``kernel`` (one of :data:`KERNELS`) runs the compiled path: ``"auto"`` when
    the kernels compile, ``"c"`` always (a :class:`FitError` without a compiler),
    ``"numpy"`` never."""
    if kernel == "numpy":
        return False
    if kernel not in KERNELS:
        raise FitError(f"kernel must be one of {', '.join(KERNELS)}, got {kernel!r}")
    ok = _library() is not None
    if kernel == "c" and not ok:
        raise FitError("the compiled LPPLS kernels are not available (no working C compiler; "
                       "set CC, or use kernel='numpy')")
    return ok


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def screen_sse(gap: np.ndarray, yy: np.ndarray, dtc: np.ndarray, m: np.ndarray, om: np.ndarray,
               lengths: np.ndarray) -> np.ndarray:
    """The screen's slaved cost (K, T, M, W) of one end date (NaN where singular); the
    points ordered backwards from the end date (``gap = t2 - t``, ``yy`` centred prices)."""
    lib = _library()
    gap, yy, dtc, m, om = (_f64(a) for a in (gap, yy, dtc, m, om))
    lengths = np.ascontiguousarray(lengths, dtype=np.int64)
    order = np.ascontiguousarray(np.argsort(lengths, kind="stable"), dtype=np.int64)
    K, T, M, W = lengths.size, dtc.size, m.size, om.size
    if int(lengths.max()) > gap.size or int(lengths.min()) < 1:
        raise FitError("window lengths must lie between 1 and the number of points")
    out = np.full((K, T, M, W), np.nan)
    if lib.fc_lppl_screen(gap.size, gap.ctypes.data, yy.ctypes.data, T, dtc.ctypes.data, M, m.ctypes.data, W,
                          om.ctypes.data, K, lengths.ctypes.data, order.ctypes.data, out.ctypes.data) != 0:
        raise MemoryError("fc_lppl_screen: out of memory")
    return out


def moments(x: np.ndarray, s: np.ndarray, y: np.ndarray, w: np.ndarray, rows=None, factors: bool = True) -> np.ndarray:
    """Real moments (B, 6, 11) of the channels times the factors (``factors``), or the
    channel sums (B, 11), of the problems ``x`` (B, 3) on the data rows ``rows`` (all when
    None) of ``s, y, w``."""
    lib = _library()
    x, s, y, w = (_f64(a) for a in (x, s, y, w))
    B, N = x.shape[0], s.shape[1]
    if rows is not None:
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        if rows.size != B:
            raise ValueError("one data row per problem")
    elif s.shape[0] != B:
        raise ValueError("one data row per problem")
    nfac = 6 if factors else 1
    out = np.empty((B, 6, 11) if factors else (B, 11))
    lib.fc_lppl_moments(B, N, x.ctypes.data, s.ctypes.data, y.ctypes.data, w.ctypes.data,
                        None if rows is None else rows.ctypes.data, nfac, out.ctypes.data)
    return out
