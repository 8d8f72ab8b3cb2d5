"""The log-periodic power law (LPPL) price model as CasADi Functions with named ports.

Two parameterisations are provided.

* The field's standard (Filimonov & Sornette 2013), on log prices::

      y(t) = A + B f + C1 g + C2 h,   f = (tc - t)^m,
      g = f cos(omega ln(tc - t)),    h = f sin(omega ln(tc - t)).

  For fixed (tc, m, omega) the four linear parameters solve a 4 x 4 least-squares
  problem exactly; :func:`lppls_profile` builds that solution *inside* the CasADi graph
  (normal equations, closed form), so the sum of squared residuals is an explicit,
  twice-differentiable function of (tc, m, omega) only.

* The source's form (thesis eq. 5.1-5.3), on prices::

      p(t)  = A + B (tc - t)^z + C (tc - t)^z cos(omega ln(tc - t) + phi)      (5.1)
      p1(t) = A + B (tc - t)^z                                                  (5.2)
      p2(t) = C (tc' - t)^m cos(omega ln(tc' - t) + phi)                        (5.3)

Time ``t`` and ``tc`` are in any linear unit (faultcast uses decimal years). The LPPLS
Functions use ``|tc - t|`` (the literature's treatment of a tc before the last
observation: the window then extends past the critical time, e.g. Filimonov & Sornette
2013, the ``lppls`` package); the source's Functions require ``tc > t``. Each Function
is built once (cached) and reused.
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca

__all__ = ["lppls_price", "power_law", "oscillation", "thesis_price", "lppls_design",
           "lppls_profile", "power_law_sse", "oscillation_sse"]


@lru_cache(maxsize=None)
def lppls_price() -> ca.Function:
    """Scalar LPPLS log-price ``y(t; tc, m, omega, A, B, C1, C2)``.

    Ports: inputs ``t, tc, m, omega, A, B, C1, C2``; output ``y``. Use ``.map(n)`` for
    vectors of times.
    """
    t, tc, m, om, A, B, C1, C2 = (ca.SX.sym(n) for n in ("t", "tc", "m", "omega", "A", "B", "C1", "C2"))
    lg = _abs_log(tc - t)[0]
    f = ca.exp(m * lg)
    y = A + B * f + C1 * f * ca.cos(om * lg) + C2 * f * ca.sin(om * lg)
    return ca.Function("lppls_price", [t, tc, m, om, A, B, C1, C2], [y],
                       ["t", "tc", "m", "omega", "A", "B", "C1", "C2"], ["y"])


@lru_cache(maxsize=None)
def power_law() -> ca.Function:
    """Thesis eq. (5.2): ``p1 = A + B (tc - t)^z``. Inputs ``t, A, B, tc, z``; output ``p1``."""
    t, A, B, tc, z = (ca.SX.sym(n) for n in ("t", "A", "B", "tc", "z"))
    p1 = A + B * (tc - t) ** z
    return ca.Function("power_law", [t, A, B, tc, z], [p1], ["t", "A", "B", "tc", "z"], ["p1"])


@lru_cache(maxsize=None)
def oscillation() -> ca.Function:
    """Thesis eq. (5.3): ``p2 = C (tc - t)^m cos(omega ln(tc - t) + phi)``.

    Inputs ``t, C, tc, m, omega, phi``; output ``p2``.
    """
    t, C, tc, m, om, phi = (ca.SX.sym(n) for n in ("t", "C", "tc", "m", "omega", "phi"))
    dt = tc - t
    p2 = C * dt ** m * ca.cos(om * ca.log(dt) + phi)
    return ca.Function("oscillation", [t, C, tc, m, om, phi], [p2],
                       ["t", "C", "tc", "m", "omega", "phi"], ["p2"])


@lru_cache(maxsize=None)
def thesis_price() -> ca.Function:
    """Thesis eq. (5.1) with one critical time. Inputs ``t, A, B, C, tc, z, omega, phi``."""
    t, A, B, C, tc, z, om, phi = (ca.SX.sym(n) for n in ("t", "A", "B", "C", "tc", "z", "omega", "phi"))
    dt = tc - t
    p = A + B * dt ** z + C * dt ** z * ca.cos(om * ca.log(dt) + phi)
    return ca.Function("thesis_price", [t, A, B, C, tc, z, om, phi], [p],
                       ["t", "A", "B", "C", "tc", "z", "omega", "phi"], ["p"])


@lru_cache(maxsize=None)
def lppls_design(n: int) -> ca.Function:
    """The LPPLS regressors ``[1, f, g, h]`` at ``n`` times.

    Inputs ``tc, m, omega, t`` (``t`` an n-vector); output ``X`` (n x 4).
    """
    tc, m, om = ca.SX.sym("tc"), ca.SX.sym("m"), ca.SX.sym("omega")
    t = ca.SX.sym("t", n)
    X = _regressors(tc, m, om, t)
    return ca.Function(f"lppls_design_{n}", [tc, m, om, t], [X], ["tc", "m", "omega", "t"], ["X"])


#: added to |tc - t| in the LPPLS graphs (scaled or year units): a tc exactly on an
#: observation gives finite numbers (that point's regressors ~0) instead of NaN
TINY = 1e-12


def _abs_log(dt):
    """``ln |dt|`` and ``1 / dt`` of the LPPLS form for tc on either side of t (the
    literature's ``|tc - t|``): d/dtc of ``|tc - t|^m`` is ``m |tc - t|^m / (tc - t)``."""
    a = ca.fabs(dt) + TINY
    return ca.log(a), ca.sign(dt) / a


def _regressors(tc, m, om, t):
    dt = tc - t
    lg = _abs_log(dt)[0]
    f = ca.exp(m * lg)
    return ca.horzcat(ca.SX.ones(t.shape[0], 1), f, f * ca.cos(om * lg), f * ca.sin(om * lg))


@lru_cache(maxsize=None)
def lppls_profile(n: int) -> ca.Function:
    """SSE of the LPPLS fit with the linear parameters slaved, at ``n`` (padded) points.

    Inputs ``tc, m, omega`` (scalars), ``t, y, w`` (n-vectors: times, log prices and
    weights; weight 0 masks padding, a padded time must still satisfy ``t < tc``).
    Outputs ``sse`` = min over beta of sum w (y - X beta)^2 and ``A, B, C1, C2`` = beta.

    beta solves the weighted normal equations ``(X' W X) beta = X' W y`` in closed form
    inside the graph, so ``sse`` is an explicit function of ``(tc, m, omega)`` with exact
    first and second derivatives. The Gram matrix is assembled from eleven weighted sums
    (using ``g^2 = f^2 (1 + cos 2 omega L) / 2`` etc., ``L = ln(tc - t)``), and
    ``sse = y'Wy - b' beta`` with ``b = X'Wy``: this keeps the graph (and its Hessian)
    small.

    ``y`` should be centred (its weighted mean removed) for conditioning; the caller adds
    the mean back to ``A``.
    """
    tc, m, om = ca.SX.sym("tc"), ca.SX.sym("m"), ca.SX.sym("omega")
    t, y, w = ca.SX.sym("t", n), ca.SX.sym("y", n), ca.SX.sym("w", n)
    lg = _abs_log(tc - t)[0]
    e1 = ca.exp(m * lg)
    e2 = e1 * e1
    c1, s1 = ca.cos(om * lg), ca.sin(om * lg)
    c2, s2 = c1 * c1 - s1 * s1, 2 * s1 * c1
    we1, we2 = w * e1, w * e2
    wy = w * y
    S = lambda v: ca.sum1(v)  # noqa: E731
    s_w, s_f, s_g, s_h = S(w), S(we1), S(we1 * c1), S(we1 * s1)
    s_ff, s_fg, s_fh = S(we2), S(we2 * c1), S(we2 * s1)
    s_c2, s_s2 = S(we2 * c2), S(we2 * s2)
    s_gg, s_hh, s_gh = 0.5 * (s_ff + s_c2), 0.5 * (s_ff - s_c2), 0.5 * s_s2
    b = ca.vertcat(S(wy), S(wy * e1), S(wy * e1 * c1), S(wy * e1 * s1))
    M = ca.blockcat([[s_w, s_f, s_g, s_h],
                     [s_f, s_ff, s_fg, s_fh],
                     [s_g, s_fg, s_gg, s_gh],
                     [s_h, s_fh, s_gh, s_hh]])
    beta = ca.solve(M, b)
    sse = S(wy * y) - ca.dot(b, beta)
    return ca.Function(f"lppls_profile_{n}", [tc, m, om, t, y, w],
                       [sse, beta[0], beta[1], beta[2], beta[3]],
                       ["tc", "m", "omega", "t", "y", "w"], ["sse", "A", "B", "C1", "C2"])


@lru_cache(maxsize=None)
def power_law_sse(n: int) -> ca.Function:
    """SSE of eq. (5.2) at ``n`` points. Inputs ``A, B, tc, z, t, p, w``; output ``sse``."""
    A, B, tc, z = (ca.SX.sym(k) for k in ("A", "B", "tc", "z"))
    t, p, w = ca.SX.sym("t", n), ca.SX.sym("p", n), ca.SX.sym("w", n)
    r = p - (A + B * ca.exp(z * ca.log(tc - t)))
    return ca.Function(f"power_law_sse_{n}", [A, B, tc, z, t, p, w], [ca.sum1(w * r * r)],
                       ["A", "B", "tc", "z", "t", "p", "w"], ["sse"])


@lru_cache(maxsize=None)
def oscillation_sse(n: int) -> ca.Function:
    """SSE of eq. (5.3) fitted to a residual ``r``. Inputs ``C, tc, m, omega, phi, t, r, w``."""
    C, tc, m, om, phi = (ca.SX.sym(k) for k in ("C", "tc", "m", "omega", "phi"))
    t, r, w = ca.SX.sym("t", n), ca.SX.sym("r", n), ca.SX.sym("w", n)
    lg = ca.log(tc - t)
    e = r - C * ca.exp(m * lg) * ca.cos(om * lg + phi)
    return ca.Function(f"oscillation_sse_{n}", [C, tc, m, om, phi, t, r, w], [ca.sum1(w * e * e)],
                       ["C", "tc", "m", "omega", "phi", "t", "r", "w"], ["sse"])


# ---------------------------------------------------------------------------
# Analytic derivatives of the slaved LPPLS cost through moment sums.
#
# With L = ln(tc - t), r = 1/(tc - t) and E_kj = exp((k m + i j omega) L), every sum in
# the Gram matrix and right-hand side is the real or imaginary part of a weighted sum of
# some E_kj (k = 1, 2; j = 0, 1, 2), and every first and second derivative of such a sum
# is a combination of the six moments sum w E_kj {1, r, L, r^2, r L, L^2} with scalar
# coefficients in (k, j, m, omega). The cost's gradient and Hessian then follow from the
# envelope theorem for the slaved linear parameters beta = M^-1 b:
#   dSSE/dx_k      = -2 beta' db_k + beta' dM_k beta
#   d2SSE/dx_k dx_l = -2 beta' d2b_kl + beta' d2M_kl beta - 2 u_k' M^-1 u_l,
#   u_k = db_k - dM_k beta.
# This is the same cost as :func:`lppls_profile` with the same exact derivatives, at a
# fraction of the cost of generic forward-over-reverse AD on the n-point graph.

def _cmul(a, b):
    return (a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


def _cscale(c, a):
    return (c * a[0], c * a[1])


def _cadd(a, b):
    return (a[0] + b[0], a[1] + b[1])


@lru_cache(maxsize=None)
def lppls_profile_derivatives(n: int) -> ca.Function:
    """The slaved LPPLS cost with its exact gradient and Hessian in closed form.

    Inputs as :func:`lppls_profile` (``tc, m, omega, t, y, w``); outputs ``sse``,
    ``grad`` (3-vector, d/d(tc, m, omega)), ``hess`` (3 x 3) and ``A, B, C1, C2``.
    """
    tc, m, om = ca.SX.sym("tc"), ca.SX.sym("m"), ca.SX.sym("omega")
    t, y, w = ca.SX.sym("t", n), ca.SX.sym("y", n), ca.SX.sym("w", n)
    L, r = _abs_log(tc - t)
    e1 = ca.exp(m * L)
    c1, s1 = ca.cos(om * L), ca.sin(om * L)
    E = {(1, 0): (e1, None), (1, 1): (e1 * c1, e1 * s1), (2, 0): (e1 * e1, None)}
    E[(2, 1)] = (E[(2, 0)][0] * c1, E[(2, 0)][0] * s1)
    E[(2, 2)] = (E[(2, 0)][0] * (c1 * c1 - s1 * s1), E[(2, 0)][0] * 2 * s1 * c1)
    # channels: weighted series whose moments we need
    keys = [("w", 1, 0), ("w", 1, 1), ("w", 2, 0), ("w", 2, 1), ("w", 2, 2), ("wy", 1, 0), ("wy", 1, 1)]
    wy = w * y
    cols, index = [], {}
    for key in keys:
        wt = w if key[0] == "w" else wy
        re, im = E[key[1:]]
        index[key] = (len(cols), None if im is None else len(cols) + 1)
        cols.append(wt * re)
        if im is not None:
            cols.append(wt * im)
    Chan = ca.horzcat(*cols)                                   # n x 11
    Fac = ca.horzcat(ca.SX.ones(n, 1), r, L, r * r, r * L, L * L)  # n x 6
    Mom = ca.mtimes(Fac.T, Chan)                               # 6 x 11 moment sums
    F1, FR, FL, FR2, FRL, FL2 = range(6)

    def mom(key, f):
        i_re, i_im = index[key]
        return (Mom[f, i_re], Mom[f, i_im] if i_im is not None else ca.SX(0))

    # value, gradient (3) and Hessian (6, upper: 00 01 02 11 12 22) of each complex sum
    D = {}
    for key in keys:
        k, j = key[1], key[2]
        a = (k * m, j * om)
        v = mom(key, F1)
        g_sc = _cmul(a, mom(key, FR))
        g_m = _cscale(k, mom(key, FL))
        g_om = _cmul((0, j), mom(key, FL))
        am1 = (a[0] - 1, a[1])
        h_scsc = _cmul(_cmul(a, am1), mom(key, FR2))
        q = _cadd(mom(key, FR), _cmul(a, mom(key, FRL)))
        h_scm = _cscale(k, q)
        h_scom = _cmul((0, j), q)
        l2 = mom(key, FL2)
        h_mm = _cscale(k * k, l2)
        h_mom = _cmul((0, k * j), l2)
        h_omom = _cscale(-j * j, l2)
        D[key] = [v, g_sc, g_m, g_om, h_scsc, h_scm, h_scom, h_mm, h_mom, h_omom]

    sw, swy, swyy = ca.sum1(w), ca.sum1(wy), ca.sum1(wy * y)

    def assemble(d, const):
        Z10, Z11, Z20, Z21, Z22 = (D[("w",) + kj][d] for kj in ((1, 0), (1, 1), (2, 0), (2, 1), (2, 2)))
        Y10, Y11 = D[("wy", 1, 0)][d], D[("wy", 1, 1)][d]
        c0 = sw if const else ca.SX(0)
        M = ca.blockcat([[c0, Z10[0], Z11[0], Z11[1]],
                         [Z10[0], Z20[0], Z21[0], Z21[1]],
                         [Z11[0], Z21[0], 0.5 * (Z20[0] + Z22[0]), 0.5 * Z22[1]],
                         [Z11[1], Z21[1], 0.5 * Z22[1], 0.5 * (Z20[0] - Z22[0])]])
        b = ca.vertcat(swy if const else ca.SX(0), Y10[0], Y11[0], Y11[1])
        return M, b

    M, b = assemble(0, True)
    dM, db = zip(*(assemble(d, False) for d in (1, 2, 3)))
    hidx = {(0, 0): 4, (0, 1): 5, (0, 2): 6, (1, 1): 7, (1, 2): 8, (2, 2): 9}
    beta = ca.solve(M, b)
    sse = swyy - ca.dot(b, beta)
    grad = ca.vertcat(*(-2 * ca.dot(db[k], beta) + ca.dot(beta, ca.mtimes(dM[k], beta)) for k in range(3)))
    U = ca.horzcat(*(db[k] - ca.mtimes(dM[k], beta) for k in range(3)))
    MiU = ca.solve(M, U)
    H = ca.SX(3, 3)
    for (k, l), d in hidx.items():
        d2M, d2b = assemble(d, False)
        hkl = -2 * ca.dot(d2b, beta) + ca.dot(beta, ca.mtimes(d2M, beta)) - 2 * ca.dot(U[:, k], MiU[:, l])
        H[k, l] = hkl
        H[l, k] = hkl
    return ca.Function(f"lppls_profile_derivatives_{n}", [tc, m, om, t, y, w],
                       [sse, grad, H, beta[0], beta[1], beta[2], beta[3]],
                       ["tc", "m", "omega", "t", "y", "w"], ["sse", "grad", "hess", "A", "B", "C1", "C2"])
