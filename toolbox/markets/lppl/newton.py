"""A batched, bounded Newton polish of the slaved LPPLS cost, in numpy.

Many problems (window x start) are refined at once. Each problem is one window's data in
scaled time ``s = (t - t2) / span`` (``s`` in [-1, 0]), centred log prices ``y`` and
weights ``w`` (0 on padding), padded to a common length; the unknowns are the three
nonlinear parameters ``(s_c, m, omega)`` (``s_c = (tc - t2) / span``) and the linear
ones ``(A, B, C1, C2)`` are concentrated out exactly (variable projection): the cost is
the same ``sse(s_c, m, omega) = min_beta sum w (y - X beta)^2`` as
:func:`models.lppl.lppls_profile`, the box the same as the IPOPT fit's.

Value, gradient and Hessian come in closed form from moment sums, as in
:func:`models.lppl.lppls_profile_derivatives`: with ``L = ln(s_c - s)``, ``r = 1 / (s_c - s)``
and ``E_kj = exp((k m + i j omega) L)``, every Gram and right-hand-side sum and each of its
first and second derivatives is a combination of the moments ``sum w E_kj {1, r, L, r^2,
r L, L^2}`` (eleven weighted channels times six factors: one batched matrix product), and
the envelope theorem gives the derivatives of the concentrated cost.

The iteration is a Levenberg-Marquardt-damped Newton method in the transformed, box-scaled
variables ``u = ((asinh(s_c / a), m, omega) - lo) / (hi - lo)`` in [0, 1]^3 (the tc
direction nearly logarithmic away from t2, where the cost changes fastest, and smooth
through t2 for a box that lets tc fall before it; ``|tc - t|`` as in the literature). Bounds are handled by an active set (a
variable on its bound whose gradient points outwards is held) and projection of each
step onto the box; the damping is raised until the Hessian on the free variables is
positive definite and the step lowers the cost. A problem stops when its Newton
decrement on the free variables falls below ``rtol`` times its cost (the cost can then
drop by at most about that share), and is reported unconverged after ``max_iter``
iterations or when the damping runs away.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.lppl import TINY
from toolbox.markets.lppl import native as _native

__all__ = ["NewtonResult", "profile_derivatives", "profile_value", "newton_polish", "linear_parameters"]

# channel columns: (weight, k, j) -> first column (re) [, im]
_KEYS = ((0, 1, 0), (0, 1, 1), (0, 2, 0), (0, 2, 1), (0, 2, 2), (1, 1, 0), (1, 1, 1))
_K = np.array([k for _, k, _ in _KEYS], float)
_J = np.array([j for _, _, j in _KEYS], float)
_COLS = ((0, None), (1, 2), (3, None), (4, 5), (6, 7), (8, None), (9, 10))


@dataclass(frozen=True)
class NewtonResult:
    """Per problem: the optimum (scaled ``s_c, m, omega``), its cost, the linear
    parameters there (A, B, C1, C2 of the scaled problem), whether it converged, and the
    iterations taken."""
    x: np.ndarray
    sse: np.ndarray
    beta: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray


#: points per block of the moment sums (the block's work arrays stay in cache)
_BLOCK_POINTS = 12_000


def _fill_channels(ch, we1, c1, s1, yb):
    """Channels 1..10 of a block from ``we1`` (channel 0: w e1), ``c1``, ``s1`` (cos and
    sin of omega L; they may live in channels the fill overwrites after their last use)
    and the prices ``yb``: w e1 cos, w e1 sin, w e1^2 (w is 0/1), w e1^2 cos, w e1^2 sin,
    w e1^2 cos 2 omega L, w e1^2 sin 2 omega L, and channels 0..2 times y."""
    mul = np.multiply
    we2 = mul(we1, we1, out=ch[:, 3])
    mul(we1, c1, out=ch[:, 1])
    mul(we1, s1, out=ch[:, 2])
    mul(we2, c1, out=ch[:, 4])
    mul(we2, s1, out=ch[:, 5])
    c2 = mul(c1, c1, out=ch[:, 6])
    c2 -= s1 * s1
    mul(ch[:, 5], c1, out=ch[:, 7])    # w e2 sin(omega L) cos(omega L)
    ch[:, 7] *= 2.0                    # w e2 sin(2 omega L)
    mul(we2, c2, out=ch[:, 6])         # w e2 cos(2 omega L)
    mul(ch[:, 0], yb, out=ch[:, 8])
    mul(ch[:, 1], yb, out=ch[:, 9])
    mul(ch[:, 2], yb, out=ch[:, 10])


def _moments(x: np.ndarray, s: np.ndarray, y: np.ndarray, w: np.ndarray, rows=None, native: bool = False) -> np.ndarray:
    """Complex moments (B, 6, 7): factors {1, r, L, r^2, rL, L^2} x the seven channels, for
    the problems ``rows`` of the data (all when None), in blocks of problems (``native``:
    the real moments from the compiled kernel, :func:`toolbox.markets.lppl.native.moments`)."""
    if native:
        return _complex(_native.moments(x, s, y, w, rows))
    N = s.shape[1]
    B = x.shape[0]
    cb = max(1, min(B, _BLOCK_POINTS // N))
    fac_all = np.empty((cb, 6, N))
    ch_all = np.empty((cb, 11, N))
    mom = np.empty((B, 6, 11))
    mul = np.multiply
    for i0 in range(0, B, cb):
        i1 = min(B, i0 + cb)
        nb = i1 - i0
        sel = slice(i0, i1) if rows is None else rows[i0:i1]
        sb, yb, wb, xb = s[sel], y[sel], w[sel], x[i0:i1]
        fac, ch = fac_all[:nb], ch_all[:nb]
        dt = np.subtract(xb[:, 0:1], sb, out=fac[:, 0])           # scratch row, set to 1 below
        ad = np.abs(dt, out=fac[:, 3])                             # |tc - t| (scratch row)
        ad += TINY
        L = np.log(ad, out=fac[:, 2])
        r = np.divide(np.copysign(1.0, dt), ad, out=fac[:, 1])
        mul(r, r, out=fac[:, 3])
        mul(r, L, out=fac[:, 4])
        mul(L, L, out=fac[:, 5])
        fac[:, 0] = 1.0
        we1 = np.exp(mul(xb[:, 1:2], L, out=ch[:, 3]), out=ch[:, 0])
        mul(we1, wb, out=we1)
        ph = mul(xb[:, 2:3], L, out=ch[:, 6])
        c1 = np.cos(ph, out=ch[:, 7])
        s1 = np.sin(ph, out=ch[:, 8])
        _fill_channels(ch, we1, c1, s1, yb)
        np.matmul(fac, ch.transpose(0, 2, 1), out=mom[i0:i1])   # (nb, 6, 11)
    return _complex(mom)


def _complex(mom: np.ndarray) -> np.ndarray:
    """The seven complex channels (B, 6, 7) of the eleven real ones (B, 6, 11)."""
    B = mom.shape[0]
    out = np.empty((B, 6, 7), complex)
    for c, (re, im) in enumerate(_COLS):
        out[:, :, c] = mom[:, :, re] if im is None else mom[:, :, re] + 1j * mom[:, :, im]
    return out


def profile_derivatives(x: np.ndarray, s: np.ndarray, y: np.ndarray, w: np.ndarray, sums=None, rows=None,
                        native: bool = False):
    """The concentrated cost at ``x`` (B, 3 = s_c, m, omega) with its gradient (B, 3),
    Hessian (B, 3, 3) and linear parameters (B, 4 = A, B, C1, C2; y as given). With
    ``rows``, problem ``i`` uses the data rows ``rows[i]`` (and ``sums`` are theirs)."""
    sw, swy, swyy = sums if sums is not None else (w.sum(1), (w * y).sum(1), (w * y * y).sum(1))
    Mc = _moments(x, s, y, w, rows, native)
    m, om = x[:, 1:2], x[:, 2:3]
    a = _K * m + 1j * _J * om                                     # (B, 7)
    F1, FR, FL, FR2, FRL, FL2 = (Mc[:, i] for i in range(6))
    q = FR + a * FRL
    ij = 1j * _J
    D = np.stack([F1, a * FR, _K * FL, ij * FL, a * (a - 1) * FR2, _K * q, ij * q,
                  _K * _K * FL2, 1j * _K * _J * FL2, -_J * _J * FL2], axis=1)    # (B, 10, 7)
    Z10, Z11, Z20, Z21, Z22, Y10, Y11 = (D[:, :, c] for c in range(7))
    B = x.shape[0]
    M = np.empty((B, 10, 4, 4))
    M[:, :, 0, 0] = 0.0
    M[:, 0, 0, 0] = sw
    M[:, :, 0, 1] = M[:, :, 1, 0] = Z10.real
    M[:, :, 0, 2] = M[:, :, 2, 0] = Z11.real
    M[:, :, 0, 3] = M[:, :, 3, 0] = Z11.imag
    M[:, :, 1, 1] = Z20.real
    M[:, :, 1, 2] = M[:, :, 2, 1] = Z21.real
    M[:, :, 1, 3] = M[:, :, 3, 1] = Z21.imag
    M[:, :, 2, 2] = 0.5 * (Z20.real + Z22.real)
    M[:, :, 2, 3] = M[:, :, 3, 2] = 0.5 * Z22.imag
    M[:, :, 3, 3] = 0.5 * (Z20.real - Z22.real)
    b = np.empty((B, 10, 4))
    b[:, :, 0] = 0.0
    b[:, 0, 0] = swy
    b[:, :, 1] = Y10.real
    b[:, :, 2] = Y11.real
    b[:, :, 3] = Y11.imag
    M0, b0 = M[:, 0], b[:, 0]
    # unit-diagonal scaling for the solves (conditioning)
    d = np.sqrt(np.maximum(np.einsum("bii->bi", M0), 1e-300))
    M0s = M0 / (d[:, :, None] * d[:, None, :])
    beta = np.linalg.solve(M0s, (b0 / d)[..., None])[..., 0] / d
    sse = swyy - np.einsum("bi,bi->b", b0, beta)
    dM, db = M[:, 1:4], b[:, 1:4]                                 # (B, 3, 4, 4), (B, 3, 4)
    dMb = np.einsum("bkij,bj->bki", dM, beta)
    grad = -2.0 * np.einsum("bki,bi->bk", db, beta) + np.einsum("bi,bki->bk", beta, dMb)
    U = db - dMb                                                  # (B, 3, 4)
    MiU = np.linalg.solve(M0s, (U / d[:, None, :]).transpose(0, 2, 1)).transpose(0, 2, 1) / d[:, None, :]
    UMU = np.einsum("bki,bli->bkl", U, MiU)
    d2M, d2b = M[:, 4:], b[:, 4:]                                 # (B, 6, ...)
    h6 = (-2.0 * np.einsum("bdi,bi->bd", d2b, beta)
          + np.einsum("bi,bdij,bj->bd", beta, d2M, beta))
    H = -2.0 * UMU
    for n, (k, l) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        H[:, k, l] += h6[:, n]
        if k != l:
            H[:, l, k] += h6[:, n]
    return sse, grad, H, beta


def profile_value(x: np.ndarray, s: np.ndarray, y: np.ndarray, w: np.ndarray, native: bool = False,
                  data_sums=None, rows=None) -> np.ndarray:
    """The concentrated cost alone at ``x`` (B, 3): the eleven channel sums, no
    derivative factors (about half the work of :func:`profile_derivatives`);
    ``data_sums`` as ``sums`` in :func:`newton_polish`; ``rows``: problem ``i`` on the
    data row ``rows[i]`` (one row per problem when None)."""
    if data_sums is None and rows is not None:
        data_sums = tuple(v[rows] for v in (w.sum(1), (w * y).sum(1), (w * y * y).sum(1)))
    if native:
        return _value_from_sums(_native.moments(x, s, y, w, rows, factors=False), y, w, data_sums)
    if rows is not None:
        s, y, w = s[rows], y[rows], w[rows]
    B, N = s.shape
    cb = max(1, min(B, _BLOCK_POINTS // N))
    sums = np.empty((B, 11))
    ch_all = np.empty((cb, 11, N))
    mul = np.multiply
    for i0 in range(0, B, cb):
        i1 = min(B, i0 + cb)
        xb, sb, yb, wb = x[i0:i1], s[i0:i1], y[i0:i1], w[i0:i1]
        ch = ch_all[:i1 - i0]
        L = np.log(np.abs(np.subtract(xb[:, 0:1], sb, out=ch[:, 10]), out=ch[:, 10]) + TINY, out=ch[:, 10])
        we1 = np.exp(mul(xb[:, 1:2], L, out=ch[:, 0]), out=ch[:, 0])
        mul(we1, wb, out=we1)
        ph = mul(xb[:, 2:3], L, out=ch[:, 10])
        c1 = np.cos(ph, out=ch[:, 8])
        s1 = np.sin(ph, out=ch[:, 9])
        _fill_channels(ch, we1, c1, s1, yb)
        sums[i0:i1] = ch.sum(-1)
    return _value_from_sums(sums, y, w, data_sums)


def _value_from_sums(sums: np.ndarray, y: np.ndarray, w: np.ndarray, data_sums=None) -> np.ndarray:
    """The concentrated cost from the eleven channel sums (B, 11) (and ``data_sums``,
    ``(sum w, sum w y, sum w y^2)``, computed from ``w`` and ``y`` when None)."""
    B = sums.shape[0]
    sw, swy, swyy = data_sums if data_sums is not None else (w.sum(1), (w * y).sum(1), (w * y * y).sum(1))
    f, gg, hh, ff, fg, fh, c2s, s2s, yf, yg, yh = sums.T
    M = np.empty((B, 4, 4))
    M[:, 0, 0] = sw
    M[:, 0, 1] = M[:, 1, 0] = f
    M[:, 0, 2] = M[:, 2, 0] = gg
    M[:, 0, 3] = M[:, 3, 0] = hh
    M[:, 1, 1] = ff
    M[:, 1, 2] = M[:, 2, 1] = fg
    M[:, 1, 3] = M[:, 3, 1] = fh
    M[:, 2, 2] = 0.5 * (ff + c2s)
    M[:, 2, 3] = M[:, 3, 2] = 0.5 * s2s
    M[:, 3, 3] = 0.5 * (ff - c2s)
    b = np.column_stack([swy, yf, yg, yh])
    d = np.sqrt(np.maximum(np.einsum("bii->bi", M), 1e-300))
    beta = np.linalg.solve(M / (d[:, :, None] * d[:, None, :]), (b / d)[..., None])[..., 0] / d
    return swyy - np.einsum("bi,bi->b", b, beta)


def linear_parameters(x, s, y, w):
    """The cost and (A, B, C1, C2) at ``x`` (scaled time; ``y`` as given)."""
    sse, _, _, beta = profile_derivatives(x, s, y, w)
    return sse, beta


#: the tc direction of the polish is ``asinh(s_c / TC_SCALE)``: about ``ln s_c`` away from
#: t2 (the cost changes fastest near t2), smooth through ``s_c = 0`` (a tc before t2)
TC_SCALE = 1e-3


def tc_var(sc):
    """The polish's tc variable of scaled tc values ``sc``."""
    return np.arcsinh(np.asarray(sc, float) / TC_SCALE)


def _to_u(x, lo, hi):
    v = np.column_stack([tc_var(x[:, 0]), x[:, 1], x[:, 2]])
    return np.clip((v - lo) / (hi - lo), 0.0, 1.0)


def _from_u(u, lo, hi):
    v = lo + u * (hi - lo)
    return np.column_stack([TC_SCALE * np.sinh(v[:, 0]), v[:, 1], v[:, 2]])


def _eval_u(u, lo, hi, s, y, w, sums, rows=None, native=False):
    """Cost, gradient and Hessian in the box-scaled u variables."""
    x = _from_u(u, lo, hi)
    sse, g, H, beta = profile_derivatives(x, s, y, w, sums, rows, native)
    sc = x[:, 0]
    # chain rule to v = (asinh(s_c / a), m, omega): ds_c/dv0 = hypot(a, s_c), d2s_c/dv0^2 = s_c
    jac = np.hypot(TC_SCALE, sc)
    gv = g.copy()
    gv[:, 0] *= jac
    Hv = H.copy()
    Hv[:, 0, :] *= jac[:, None]
    Hv[:, :, 0] *= jac[:, None]
    Hv[:, 0, 0] += sc * g[:, 0]
    D = hi - lo
    gu = gv * D
    Hu = Hv * D[:, :, None] * D[:, None, :]
    return sse, gu, Hu, beta


def newton_polish(x0: np.ndarray, lb: np.ndarray, ub: np.ndarray, s: np.ndarray, y: np.ndarray, w: np.ndarray,
                  rtol: float = 1e-10, max_iter: int = 60, native: bool = False, sums=None,
                  data_rows=None) -> NewtonResult:
    """Refine every problem from ``x0`` (B, 3 scaled ``s_c, m, omega``) inside its box
    ``[lb, ub]`` (B, 3; tc on either side of t2) on its data ``s, y, w`` (B, N).
    ``sums``: ``(sum w, sum w y, sum w y^2)`` per problem (B each), computed from the
    rows when None; given from the unpadded data, a problem's numbers do not depend on
    how far its rows are padded. ``data_rows``: problem ``i`` runs on the data row
    ``data_rows[i]`` (several starts of one window share its row; one row per problem
    when None; ``sums`` are then required).

    Returns
    -------
    NewtonResult
        ``converged`` false where the decrement test was not met within ``max_iter``
        iterations (or the damping ran away); ``x`` is then the best point reached.
    """
    B = x0.shape[0]
    lo = np.column_stack([tc_var(lb[:, 0]), lb[:, 1], lb[:, 2]])
    hi = np.column_stack([tc_var(ub[:, 0]), ub[:, 1], ub[:, 2]])
    if sums is None:
        if data_rows is not None:
            raise ValueError("newton_polish: data_rows needs the per-problem sums")
        sums = (w.sum(1), (w * y).sum(1), (w * y * y).sum(1))
    dr = None if data_rows is None else np.asarray(data_rows, np.int64)
    u = _to_u(np.clip(x0, lb, ub), lo, hi)
    f, g, H, beta = _eval_u(u, lo, hi, s, y, w, sums, dr, native=native)
    lam = np.full(B, 1e-4)
    conv = np.zeros(B, bool)
    dead = np.zeros(B, bool)
    iters = np.zeros(B, int)
    eye = np.eye(3)
    for _ in range(int(max_iter)):
        act = np.flatnonzero(~conv & ~dead)
        if act.size == 0:
            break
        ua, ga, Ha, fa = u[act], g[act], H[act], f[act]
        held = ((ua <= 0.0) & (ga > 0)) | ((ua >= 1.0) & (ga < 0))
        free = ~held
        Fm = free[:, :, None] & free[:, None, :]
        Hm = np.where(Fm, Ha, 0.0) + eye * held[:, :, None]
        gm = np.where(free, ga, 0.0)
        ev, V = np.linalg.eigh(Hm)
        # decrement test on the free variables, where the Hessian is positive definite
        scale = np.maximum(np.abs(ev).max(1), 1e-300)
        pd = ev[:, 0] > 1e-12 * scale
        gv = np.einsum("bji,bj->bi", V, gm)
        dec = 0.5 * np.sum(gv * gv / np.where(ev > 0, ev, np.inf), axis=1)
        done = pd & (dec <= rtol * np.maximum(fa, 1e-300))
        conv[act[done]] = True
        keep = ~done
        if not keep.any():
            break
        act, ua, ga, Ha, fa, ev, V, gv, scale, held = (a[keep] for a in (act, ua, ga, Ha, fa, ev, V, gv, scale, held))
        shift = np.maximum(0.0, -ev[:, 0]) + lam[act] * scale
        step = -np.einsum("bij,bj->bi", V, gv / (ev + shift[:, None]))
        step = np.where(held, 0.0, step)
        un = np.clip(ua + step, 0.0, 1.0)
        du = un - ua
        pred = -(np.einsum("bi,bi->b", ga, du) + 0.5 * np.einsum("bi,bij,bj->b", du, Ha, du))
        fn, gn, Hn, bn = _eval_u(un, lo[act], hi[act], s, y, w, tuple(v[act] for v in sums),
                                act if dr is None else dr[act], native)
        ok = np.isfinite(fn) & (fn <= fa) & np.isfinite(gn).all(1) & np.isfinite(Hn).all((1, 2))
        iters[act] += 1
        rho = np.where(pred > 0, (fa - fn) / np.where(pred > 0, pred, 1.0), 0.0)
        acc = act[ok]
        u[acc], f[acc], g[acc], H[acc], beta[acc] = un[ok], fn[ok], gn[ok], Hn[ok], bn[ok]
        lam_a = lam[act]
        lam_a = np.where(ok, np.where(rho > 0.75, lam_a * 0.2, np.where(rho > 0.25, lam_a, lam_a * 2.0)), lam_a * 8.0)
        lam[act] = np.maximum(lam_a, 1e-12)
        # a step that cannot lower the cost any more: at the optimum to rounding
        tiny = ~ok & (np.abs(du).max(1) <= 1e-13)
        conv[act[tiny & (np.abs(fa - fn) <= 1e-12 * np.abs(fa))]] = True
        dead[act[lam[act] > 1e10]] = True
    return NewtonResult(x=_from_u(u, lo, hi), sse=f, beta=beta, converged=conv, iterations=iters)
