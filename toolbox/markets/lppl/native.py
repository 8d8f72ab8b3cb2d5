"""Compiled kernels of the batched LPPLS engine: the screen's moment sums and the Newton
polish's moments, one pass over the data in C instead of a dozen numpy passes.

The two loops that dominate the engine are written here in plain C, compiled once with
the system compiler (:func:`toolbox.codegen.build_shared`, cached on disk) and called
through :mod:`ctypes`:

- ``fc_lppl_screen``: for one end date and every ``tc`` cell, the running sums of the
  LPPLS regressors over the points backwards from the end date, read off at every
  window length, and the slaved cost of each ``(m, omega)`` cell by the same centred
  3 x 3 Cholesky as :func:`toolbox.markets.lppl.engine.screen_end_date`'s numpy path.
- ``fc_lppl_best_minima``: per window the best local minima of the screen (the
  starts of the polish), one pass over the cells with an early exit.
- ``fc_lppl_moments``: per polish problem the sums ``sum w E {1, r, L, r^2, rL, L^2}``
  of the eleven channels (or the channel sums alone), as
  :func:`toolbox.markets.lppl.newton._moments` computes them in numpy.

The arithmetic is the numpy path's; only the order of the additions differs (running
sums instead of blocked products), so results agree to rounding
(tests/test_lppl_native.py). Without a compiler, or with ``kernel="numpy"``, the numpy
path runs.
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import threading
from typing import Dict, Optional

import numpy as np

from toolbox.errors import FitError

__all__ = ["KERNELS", "use_native", "build", "forced_build", "screen_sse", "best_minima", "moments"]

#: the engine's kernel choices
KERNELS = ("auto", "c", "numpy")

_SRC = r"""
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* FC_SIMD: the loops over blocks of points call the vector forms of log, exp, cos and
   sin (glibc's libmvec, through OpenMP simd declarations; -fopenmp-simd -mavx2 -mfma);
   otherwise the scalar libm. */
#ifdef FC_SIMD
#pragma omp declare simd notinbranch
extern double log(double);
#pragma omp declare simd notinbranch
extern double exp(double);
#pragma omp declare simd notinbranch
extern double cos(double);
#pragma omp declare simd notinbranch
extern double sin(double);
extern double sqrt(double);
#define INFINITY (__builtin_inf())
int fc_lppl_simd(void) { return 1; }
#else
#include <math.h>
int fc_lppl_simd(void) { return 0; }
#endif

/* whether this processor runs the FC_SIMD build (AVX2 and FMA) */
int fc_lppl_cpu_avx2(void)
{
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
    return 0;
#endif
}

#define PB 64 /* points per block */
/* |tc - t| + FC_TINY: the literature's form for tc on either side of t, finite when tc
   falls on an observation (models.lppl.TINY) */
#define FC_TINY 1e-12

/* cos and sin of ph[0..n) (two loops: a merged sincos has no vector form) */
static void fc_cos_sin(int64_t n, const double *restrict ph, double *restrict c, double *restrict s)
{
#pragma omp simd
    for (int64_t i = 0; i < n; ++i) c[i] = cos(ph[i]);
#pragma omp simd
    for (int64_t i = 0; i < n; ++i) s[i] = sin(ph[i]);
}

/* One end date. gap[n] = t2 - t(n-th point backwards from the end date), yy the log
   prices (same order, centred on the last), dtc the tc - t2 cells, mm and om the m and
   omega cells; lengths[order[p]] ascending; valid (K, T) or NULL: the tc cells inside
   each window's box (the others are not read off). Output sse (K, T, M, W), left as
   given outside valid; NaN where the centred Gram matrix is not positive definite. */
int fc_lppl_screen(int64_t N, const double *gap, const double *yy,
                   int64_t T, const double *dtc, int64_t M, const double *mm,
                   int64_t W, const double *om, int64_t K, const int64_t *lengths,
                   const int64_t *order, const uint8_t *valid, double *sse)
{
    const int64_t MW = M * W;
    double *acc = malloc(sizeof(double) * (size_t)(8 * MW + 3 * M + PB * (1 + 2 * M + 6 * W)));
    if (!acc) return 1;
    double *restrict am = acc + 8 * MW;      /* s_f, s_ff, s_yf: 3 M */
    double *restrict lgb = am + 3 * M;       /* ln(tc - t) of the block's points: PB */
    double *restrict ea = lgb + PB;          /* m ln(tc - t), then e1: PB M */
    double *restrict e1b = ea + PB * M;
    double *restrict ph = e1b + PB * M;      /* omega ln(tc - t): PB W */
    double *restrict cb = ph + PB * W, *restrict sb = cb + PB * W;
    double *restrict c2b = sb + PB * W, *restrict s2b = c2b + PB * W;
    const double ridge = 1.0 + 1e-12;
    for (int64_t it = 0; it < T; ++it) {
        memset(acc, 0, sizeof(double) * (size_t)(8 * MW + 3 * M));
        double sy = 0.0, syy = 0.0;
        int64_t p = 0;
        const double d = dtc[it];
        for (int64_t n0 = 0; n0 < N && p < K; n0 += PB) {
            const int64_t nb = N - n0 < PB ? N - n0 : PB;
#pragma omp simd
            for (int64_t q = 0; q < nb; ++q) lgb[q] = log(__builtin_fabs(d + gap[n0 + q]) + FC_TINY);
            for (int64_t q = 0; q < nb; ++q) {
                for (int64_t i = 0; i < M; ++i) ea[q * M + i] = mm[i] * lgb[q];
                for (int64_t j = 0; j < W; ++j) ph[q * W + j] = om[j] * lgb[q];
            }
#pragma omp simd
            for (int64_t q = 0; q < nb * M; ++q) e1b[q] = exp(ea[q]);
            fc_cos_sin(nb * W, ph, cb, sb);
#pragma omp simd
            for (int64_t q = 0; q < nb * W; ++q) {
                c2b[q] = cb[q] * cb[q] - sb[q] * sb[q];
                s2b[q] = 2.0 * sb[q] * cb[q];
            }
            for (int64_t q = 0; q < nb && p < K; ++q) {
                const int64_t n = n0 + q;
                const double y = yy[n];
                const double *restrict tc = cb + q * W, *restrict ts = sb + q * W;
                const double *restrict tc2 = c2b + q * W, *restrict ts2 = s2b + q * W;
                sy += y;
                syy += y * y;
                for (int64_t i = 0; i < M; ++i) {
                    const double e1 = e1b[q * M + i], e2 = e1 * e1, ye = e1 * y;
                    double *restrict a = acc + i * W;
                    am[i] += e1;
                    am[M + i] += e2;
                    am[2 * M + i] += ye;
#pragma omp simd
                    for (int64_t j = 0; j < W; ++j) {
                        a[j] += e1 * tc[j];
                        a[MW + j] += e1 * ts[j];
                        a[2 * MW + j] += e2 * tc[j];
                        a[3 * MW + j] += e2 * ts[j];
                        a[4 * MW + j] += e2 * tc2[j];
                        a[5 * MW + j] += e2 * ts2[j];
                        a[6 * MW + j] += ye * tc[j];
                        a[7 * MW + j] += ye * ts[j];
                    }
                }
                while (p < K && lengths[order[p]] == n + 1) {
                    const int64_t k = order[p++];
                    if (valid && !valid[k * T + it]) continue;   /* outside this window's box */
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
    }
    free(acc);
    return 0;
}

/* Per window k of sse (K, T, M, W; +inf or NaN where a cell is out of the window's box
   or singular): the n best local minima (finite cells no larger than any of their 26
   grid neighbours), ordered by value then flat index, into cells (K, n) with ok (K, n)
   saying which exist; a window without any gets its best finite cell (its first, the
   first cell when none is finite) as its only start. */
int fc_lppl_best_minima(int64_t K, int64_t T, int64_t M, int64_t W, const double *sse, int64_t n,
                        int64_t *cells, uint8_t *ok)
{
    const int64_t C = T * M * W;
    double *bv = malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
    if (!bv) return 1;
    for (int64_t k = 0; k < K; ++k) {
        const double *a = sse + k * C;
        int64_t *bc = cells + k * n;
        uint8_t *bo = ok + k * n;
        int64_t cnt = 0, first = 0;
        double fbest = INFINITY;
        for (int64_t c = 0; c < C; ++c) {
            const double v = a[c];
            if (!(v < INFINITY)) continue;            /* inf and NaN: never a minimum */
            if (v < fbest) { fbest = v; first = c; }
            if (cnt == n && !(v < bv[n - 1])) continue; /* cannot enter the n best */
            const int64_t it = c / (M * W), im = (c / W) % M, iw = c % W;
            int minimum = 1;
            for (int64_t dt = -1; dt <= 1 && minimum; ++dt) {
                const int64_t jt = it + dt;
                if (jt < 0 || jt >= T) continue;
                for (int64_t dm = -1; dm <= 1 && minimum; ++dm) {
                    const int64_t jm = im + dm;
                    if (jm < 0 || jm >= M) continue;
                    const double *row = a + (jt * M + jm) * W;
                    for (int64_t dw = -1; dw <= 1; ++dw) {
                        const int64_t jw = iw + dw;
                        if (jw < 0 || jw >= W) continue;
                        if (row[jw] < v) { minimum = 0; break; }
                    }
                }
            }
            if (!minimum) continue;
            int64_t q = cnt < n ? cnt++ : n - 1;      /* insert, ties after (later index) */
            while (q > 0 && v < bv[q - 1]) { bv[q] = bv[q - 1]; bc[q] = bc[q - 1]; --q; }
            bv[q] = v;
            bc[q] = c;
        }
        for (int64_t q = 0; q < n; ++q) bo[q] = q < cnt;
        for (int64_t q = cnt; q < n; ++q) bc[q] = 0;
        if (cnt == 0 && n > 0) { bc[0] = first; bo[0] = 1; }
    }
    free(bv);
    return 0;
}

static double fc_dot(int64_t n, const double *restrict a, const double *restrict b)
{
    double s = 0.0;
#pragma omp simd reduction(+:s)
    for (int64_t i = 0; i < n; ++i) s += a[i] * b[i];
    return s;
}

static double fc_sum(int64_t n, const double *restrict a)
{
    double s = 0.0;
#pragma omp simd reduction(+:s)
    for (int64_t i = 0; i < n; ++i) s += a[i];
    return s;
}

/* Per problem b (data row rows[b], or b) at x[b] = (s_c, m, omega): the sums over the
   points up to the last nonzero weight of the eleven channels w e1 {1, cos, sin},
   e2 {1, cos, sin, cos 2, sin 2}, w e1 y {1, cos, sin} (e1 = exp(m L), L = ln(s_c - s),
   e2 = e1^2, w is 0 or 1), times the factors {1, r, L, r^2, r L, L^2}
   (r = 1 / (s_c - s)) when nfac is 6 (out (B, 6, 11)), or alone when nfac is 1
   (out (B, 11)). */
int fc_lppl_moments(int64_t B, int64_t N, const double *x, const double *s, const double *y,
                    const double *w, const int64_t *rows, int64_t nfac, double *out)
{
    double fac[5][PB], ch[11][PB], ph[PB];
    for (int64_t b = 0; b < B; ++b) {
        const int64_t r = rows ? rows[b] : b;
        const double *restrict sb = s + r * N, *restrict yb = y + r * N, *restrict wb = w + r * N;
        const double sc = x[3 * b], m = x[3 * b + 1], om = x[3 * b + 2];
        double acc[66];
        memset(acc, 0, sizeof acc);
        int64_t nz = N;
        while (nz > 0 && wb[nz - 1] == 0.0) --nz; /* the padding at the end */
        for (int64_t n0 = 0; n0 < nz; n0 += PB) {
            const int64_t nb = nz - n0 < PB ? nz - n0 : PB;
            double *restrict L = fac[1], *restrict ri = fac[0];
#pragma omp simd
            for (int64_t i = 0; i < nb; ++i) {
                const double dt = sc - sb[n0 + i], ad = __builtin_fabs(dt) + FC_TINY;
                L[i] = log(ad);
                ri[i] = __builtin_copysign(1.0, dt) / ad;
                ph[i] = om * L[i];
            }
            double *restrict we1 = ch[0];
#pragma omp simd
            for (int64_t i = 0; i < nb; ++i) we1[i] = exp(m * L[i]) * wb[n0 + i];
            fc_cos_sin(nb, ph, ch[1], ch[2]); /* cos, sin; times w e1 below */
#pragma omp simd
            for (int64_t i = 0; i < nb; ++i) {
                const double c = ch[1][i], sn = ch[2][i], e1 = we1[i], e2 = e1 * e1, yn = yb[n0 + i];
                ch[1][i] = e1 * c;
                ch[2][i] = e1 * sn;
                ch[3][i] = e2;
                ch[4][i] = e2 * c;
                ch[5][i] = e2 * sn;
                ch[6][i] = e2 * (c * c - sn * sn);
                ch[7][i] = 2.0 * (ch[5][i] * c);
                ch[8][i] = e1 * yn;
                ch[9][i] = ch[1][i] * yn;
                ch[10][i] = ch[2][i] * yn;
            }
            for (int q = 0; q < 11; ++q) acc[q] += fc_sum(nb, ch[q]);
            if (nfac != 1) {
#pragma omp simd
                for (int64_t i = 0; i < nb; ++i) {
                    const double rr = ri[i], l = L[i];
                    fac[2][i] = rr * rr;
                    fac[3][i] = rr * l;
                    fac[4][i] = l * l;
                }
                for (int k = 0; k < 5; ++k)
                    for (int q = 0; q < 11; ++q) acc[11 * (k + 1) + q] += fc_dot(nb, fac[k], ch[q]);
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

#: the vector build's extra flags (AVX2 and FMA, OpenMP simd loops) and libraries
SIMD_FLAGS = ("-fopenmp-simd", "-mavx2", "-mfma")
SIMD_LIBS = ("-lmvec", "-lm")


def _load(so) -> Optional[ctypes.CDLL]:
    try:
        lib = ctypes.CDLL(str(so))
        i64, ptr = ctypes.c_int64, ctypes.c_void_p
        lib.fc_lppl_screen.argtypes = [i64, ptr, ptr, i64, ptr, i64, ptr, i64, ptr, i64, ptr, ptr, ptr, ptr]
        lib.fc_lppl_screen.restype = ctypes.c_int
        lib.fc_lppl_moments.argtypes = [i64, i64, ptr, ptr, ptr, ptr, ptr, i64, ptr]
        lib.fc_lppl_moments.restype = ctypes.c_int
        lib.fc_lppl_best_minima.argtypes = [i64, i64, i64, i64, ptr, i64, ptr, ptr]
        lib.fc_lppl_best_minima.restype = ctypes.c_int
        return lib
    except (OSError, AttributeError):
        return None


_builds: Dict[str, Optional[ctypes.CDLL]] = {}


def _compiled(which: str) -> Optional[ctypes.CDLL]:
    """The ``"scalar"`` or ``"simd"`` build (compiled on first use, then cached on disk),
    or None when it does not compile or load (the simd build also needs AVX2 and FMA)."""
    if which not in _builds:
        from toolbox.codegen import LOOP_FLAGS, build_shared

        if which == "scalar":
            so = build_shared("fc_lppl", _SRC)
            _builds[which] = _load(so) if so is not None else None
        else:
            base = _compiled("scalar")
            lib = None
            if base is not None and base.fc_lppl_cpu_avx2():
                flags = LOOP_FLAGS[:-2] + SIMD_FLAGS + LOOP_FLAGS[-2:]
                so = build_shared("fc_lppl_simd", "#define FC_SIMD 1\n" + _SRC, flags, SIMD_LIBS, quiet=True)
                lib = _load(so) if so is not None else None
                if lib is not None and not lib.fc_lppl_simd():
                    lib = None
            _builds[which] = lib
    return _builds[which]


def _library() -> Optional[ctypes.CDLL]:
    """The compiled kernels, or None without a compiler: the vector build
    (:data:`SIMD_FLAGS`, glibc's vector math library) on a processor with AVX2 and FMA
    when it compiles and loads, else the scalar build (``FAULTCAST_LPPL_SIMD=0`` keeps
    the scalar build)."""
    global _lib, _tried
    with _lock:
        if not _tried:
            _tried = True
            want_simd = os.environ.get("FAULTCAST_LPPL_SIMD", "1") != "0"
            lib = _compiled("simd") if want_simd else None
            _lib = lib if lib is not None else _compiled("scalar")
            _note(want_simd)
        return _lib


def _note(want_simd: bool) -> None:
    """Say which build runs (:func:`toolbox.codegen.note_build`): a fallback once on
    stderr, with its reason."""
    from toolbox.codegen import LAST_ERROR, NO_COMPILER, compiler, note_build

    part = "LPPLS kernels"
    if _lib is None:
        why = NO_COMPILER if compiler() is None else \
            f"compiling them failed ({LAST_ERROR.get('fc_lppl', 'they did not load')})"
        note_build(part, "numpy", why)
    elif _lib.fc_lppl_simd():
        note_build(part, "simd")
    elif not want_simd:
        note_build(part, "scalar")           # asked for (FAULTCAST_LPPL_SIMD=0)
    elif not _lib.fc_lppl_cpu_avx2():
        note_build(part, "scalar")           # the processor has no AVX2/FMA: nothing lost
    else:
        note_build(part, "scalar", "the vector build (AVX2, libmvec) failed "
                   f"({LAST_ERROR.get('fc_lppl_simd', 'it did not load')})")


@contextlib.contextmanager
def forced_build(which: str):
    """Run the kernels of one build (``"simd"`` or ``"scalar"``) inside the block, for
    benchmarks that set the builds side by side; a :class:`FitError` when that build is
    not available here."""
    global _lib, _tried
    if which not in ("simd", "scalar"):
        raise FitError(f"build must be 'simd' or 'scalar', got {which!r}")
    with _lock:
        lib = _compiled(which)
    if lib is None:
        raise FitError(f"the {which} build of the LPPLS kernels is not available here")
    old = (_lib, _tried)
    _lib, _tried = lib, True
    try:
        yield lib
    finally:
        _lib, _tried = old


def build() -> str:
    """Which build of the kernels runs: ``"simd"`` (AVX2 vector math), ``"scalar"`` or
    ``"numpy"`` (none compiled)."""
    lib = _library()
    return "numpy" if lib is None else ("simd" if lib.fc_lppl_simd() else "scalar")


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
               lengths: np.ndarray, valid: Optional[np.ndarray] = None) -> np.ndarray:
    """The screen's slaved cost (K, T, M, W) of one end date (NaN where singular, and
    outside ``valid``, (K, T) booleans: the tc cells inside each window's box, when
    given); the points ordered backwards from the end date (``gap = t2 - t``, ``yy``
    centred prices)."""
    lib = _library()
    gap, yy, dtc, m, om = (_f64(a) for a in (gap, yy, dtc, m, om))
    lengths = np.ascontiguousarray(lengths, dtype=np.int64)
    order = np.ascontiguousarray(np.argsort(lengths, kind="stable"), dtype=np.int64)
    K, T, M, W = lengths.size, dtc.size, m.size, om.size
    if int(lengths.max()) > gap.size or int(lengths.min()) < 1:
        raise FitError("window lengths must lie between 1 and the number of points")
    out = np.full((K, T, M, W), np.nan)
    ok = None if valid is None else np.ascontiguousarray(valid, dtype=np.uint8)
    if ok is not None and ok.shape != (K, T):
        raise ValueError("valid must have one row per window length and one column per tc cell")
    if lib.fc_lppl_screen(gap.size, gap.ctypes.data, yy.ctypes.data, T, dtc.ctypes.data, M, m.ctypes.data, W,
                          om.ctypes.data, K, lengths.ctypes.data, order.ctypes.data,
                          None if ok is None else ok.ctypes.data, out.ctypes.data) != 0:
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


def best_minima(sse: np.ndarray, n: int):
    """Per window (first axis of ``sse``, (K, T, M, W), inf or NaN where a cell is not
    valid) the flat cell indices (K, n) of its ``n`` best local minima (no larger than
    any of the 26 neighbours), ordered by value then index, and which exist (K, n); a
    window without any gets its best finite cell as its one start. The compiled form of
    :func:`toolbox.markets.lppl.polish._best_cells` on
    :func:`toolbox.markets.lppl.engine._local_minima`."""
    lib = _library()
    a = _f64(sse)
    K, T, M, W = a.shape
    n = int(n)
    cells = np.zeros((K, n), dtype=np.int64)
    ok = np.zeros((K, n), dtype=np.uint8)
    if lib.fc_lppl_best_minima(K, T, M, W, a.ctypes.data, n, cells.ctypes.data, ok.ctypes.data) != 0:
        raise MemoryError("fc_lppl_best_minima: out of memory")
    return cells, ok.astype(bool)
