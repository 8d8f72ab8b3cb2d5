"""The actuator monitors on nominal specifications only: a per-run estimate of what the
stated tolerances leave unknown.

A design knows the actuators and the position sensors only by their nominal values and
stated tolerances (bandwidth, rate limit, a load effect: rate and deflection authority
falling with hinge moment; the sensor's scale factor, bias and delay). The true surface
then differs from the nominal replica :math:`x` by an amount that is, to first order,
linear in the unknown deviations:

.. math::

    y_k - x_{k-d} \\approx \\varphi_k^\\top \\theta + e_k, \\qquad
    \\varphi_k = [1,\\; x,\\; \\tfrac{q}{q_{ref}} x |x| / x_{max},\\;
    \\partial x / \\partial \\ln\\omega,\\; \\partial x / \\partial \\ln R,\\;
    -\\partial x / \\partial k]

(bias; the sensor's scale factor and the load's loss of deflection; bandwidth; rate
limit; the load's loss of rate, growing with the deflection; one step more or less delay), the sensitivities taken from the
replica itself (central differences of the replica at ``(1 +- eps)`` times the nominal
gain and rate; half the replica's two-step difference for the delay). Each run's
:math:`\\theta` is estimated online by Bayesian least squares (a Gaussian prior with
standard deviation the stated half-width of each tolerance, the generalisation of the
nominal monitor's shrunk bias estimate) from the samples at least ``guard`` before the
sample tested, so a fresh failure stays out of it. Between manoeuvres the prior keeps
the unexcited directions at their stated size: the window statistic's variance carries
the estimate's whole covariance,

.. math::

    g_w(k) = \\frac{(\\sum_W r_i - (\\sum_W \\varphi_i)^\\top \\hat\\theta_k)^2}
               {2 (w \\sigma^2 + (\\sum_W \\varphi_i)^\\top C_k (\\sum_W \\varphi_i))}

so a manoeuvre the run has not yet shown raises the threshold in proportion to what the
tolerances could make of it, and once shown, the estimate absorbs it. After a surface's
first alarm its estimate is frozen (a standing failure is not learnt).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["Tolerances", "nuisance_regressors", "nuisance_glr", "N_NUISANCE"]

#: regressors: bias, scale, bandwidth (first, second order), rate limit (first, second
#: order), their cross term, the load's rate loss, delay (one step more, one step less)
N_NUISANCE = 10
_EPS = 0.05


@dataclass(frozen=True)
class Tolerances:
    """One surface's stated half-widths the monitor is robust to.

    Attributes
    ----------
    bandwidth, rate : float
        The actuator's bandwidth and rate limit, fractions of nominal.
    position_loss, rate_loss : float
        The load effect at the flight condition's dynamic pressure: the largest fraction of
        deflection lost (the surface settles at ``command / (1 + position_loss)``) and of
        rate lost at full deflection.
    scale : float
        The position sensor's scale factor, fraction.
    delay_steps : float
        The position sensor's delay beyond or short of its nominal one, simulation steps.
    noise : float
        The position sensor's noise sd above its nominal one, fraction.
    """

    bandwidth: float = 0.15
    rate: float = 0.10
    position_loss: float = 0.0
    rate_loss: float = 0.0
    scale: float = 0.0
    delay_steps: float = 0.0
    noise: float = 0.0

    @classmethod
    def from_knowledge(cls, knowledge, surface: str) -> "Tolerances":
        """The tolerances a :class:`~toolbox.fdi.benchmark.knowledge.DesignerKnowledge` states for
        one surface, the load's at the knowledge's flight condition."""
        from models.f16.atmosphere import air_data

        a = knowledge.actuator(surface)
        s = knowledge.sensors.spec(surface)
        q = float(air_data(float(knowledge.vt_fps), float(knowledge.alt_ft))[1]) / a.qbar_ref_psf
        return cls(a.bandwidth_tolerance, a.rate_limit_tolerance, a.load_position_loss * q,
                   a.load_rate_loss * q, s.scale_tolerance,
                   s.delay_tolerance_s / float(knowledge.dt_s), s.noise_tolerance)


_BANKS = {}


def _bank_loop(k: int):
    """A compiled loop of ``k`` first-order actuators with their own gains and rate limits
    driven by one target: the range's step (RK4, the target held), or None."""
    if k in _BANKS:
        return _BANKS[k]
    import casadi as ca

    from toolbox.codegen import compile_step_loop

    x = ca.SX.sym("x", k)
    u = ca.SX.sym("u", 1)
    p = ca.SX.sym("p", 2 * k + 1)
    g, r, h = p[:k], p[k:2 * k], p[2 * k]

    def f(xx):
        return ca.fmin(ca.fmax(g * (u - xx), -r), r)

    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    step = ca.Function(f"fc_actuator_bank{k}", [x, u, p],
                       [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), x])
    loops = compile_step_loop([step], f"fc_actuator_bank{k}")
    _BANKS[k] = None if loops is None else loops[step.name()]
    return _BANKS[k]


def replica_bank(targets: np.ndarray, x0: float, law, variants, dt_s: float) -> np.ndarray:
    """The replica of one surface (``targets`` ``(R, n)``, saturated to the travel here)
    for each ``(gain_scale, rate_scale)`` of ``variants``: ``(len(variants), R, n + 1)``.
    All variants in one compiled call (else :func:`actuator_replica` for each)."""
    from dataclasses import replace

    from toolbox.fdi.monitor.residual import actuator_replica

    T = np.clip(np.asarray(targets, float), law.min_pos, law.max_pos)
    R, n = T.shape
    k = len(variants)
    loop = _bank_loop(k)
    if loop is None:
        return np.stack([actuator_replica(T[:, :, None], x0, (replace(
            law, gain_per_s=law.gain_per_s * a, rate_limit=law.rate_limit * b),), dt_s,
            fast=True)[:, :, 0] for a, b in variants])
    P = np.r_[[law.gain_per_s * a for a, _ in variants],
              [law.rate_limit * b for _, b in variants], float(dt_s)]
    X, _ = loop(np.full((R, k), float(x0)), T[:, :, None], np.tile(P, (R, 1)),
                keep_states=True)
    return np.moveaxis(X, 2, 0)


def nuisance_regressors(targets: np.ndarray, x0, law, dt_s: float, ks: np.ndarray,
                        delay: int, tol: Tolerances):
    """The nominal replica at the sensor's instants ``(R, m)``, the regressors
    ``(R, m, N_NUISANCE)`` of one surface driven by ``targets`` ``(R, n)`` and their
    coefficients' prior standard deviations (see :func:`prior_sd`). NaN commands (after
    a run's cut) are taken as 0: the samples there carry no data.

    The actuator's terms are differences of replicas at the tolerances' ends: with
    ``x(a, b)`` the replica at bandwidth ``(1 + a T_w)`` and rate limit ``(1 + b T_R)``
    times nominal, ``(x(1,0) - x(-1,0)) / 2`` and ``(x(1,0) + x(-1,0) - 2 x) / 2``
    (coefficients ``u`` and ``u^2`` of the unit's ``u`` in -1..1; exact at the ends for a
    response quadratic in ``u``), the same for the rate limit, the cross term
    ``(x(1,1) - x(1,-1) - x(-1,1) + x(-1,-1)) / 4``, and the load's rate loss as the
    rate term at the stated loss weighted by ``|x| / x_max``."""
    T = np.nan_to_num(np.asarray(targets, float))
    tb, tr = tol.bandwidth, tol.rate
    variants = [(1.0, 1.0), (1 + tb, 1.0), (1 - tb, 1.0), (1.0, 1 + tr), (1.0, 1 - tr),
                (1 + tb, 1 + tr), (1 + tb, 1 - tr), (1 - tb, 1 + tr), (1 - tb, 1 - tr),
                (1.0, 1 - tol.rate_loss)]
    bank = replica_bank(T, x0, law, variants, dt_s)
    x = bank[0]
    n1 = x.shape[1]
    i0 = np.clip(ks - delay, 0, n1 - 1)
    im, ip = np.clip(i0 - 1, 0, n1 - 1), np.clip(i0 + 1, 0, n1 - 1)
    xs = x[:, i0]
    wp, wm, rp, rm, pp, pm, mp, mm, lr = (v[:, i0] for v in bank[1:])
    cols = [np.ones_like(xs), xs, (wp - wm) / 2, (wp + wm - 2 * xs) / 2, (rp - rm) / 2,
            (rp + rm - 2 * xs) / 2, (pp - pm - mp + mm) / 4]
    travel = max(abs(law.min_pos), abs(law.max_pos))
    cols.append((lr - xs) * np.abs(xs) / travel)
    cols += [x[:, im] - xs, x[:, ip] - xs]
    return xs, np.stack(cols, axis=-1)


def prior_sd(tol: Tolerances, bias_sd: float) -> np.ndarray:
    """The prior standard deviation of each regressor's coefficient: the bias's and the
    scale's (the sensor's scale factor and the load's loss of deflection) in deg and
    fractions, the actuator's terms in units of the stated tolerance (1: its end), the
    delay's in steps; a zero means the term is stated absent."""
    return np.array([bias_sd, tol.scale + tol.position_loss, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
                     tol.delay_steps, tol.delay_steps])


def _posterior(phi, r, sigma, prior, guard, every):
    """Per sample ``k``: the estimate and covariance from the samples up to the last
    multiple of ``every`` at or before ``k - guard`` (updated every ``every`` samples)."""
    R, m, p = phi.shape
    nb = -(-m // every)
    pad = nb * every - m
    P = np.concatenate([phi, np.zeros((R, pad, p))], axis=1).reshape(R, nb, every, p)
    rr = np.concatenate([r, np.zeros((R, pad))], axis=1).reshape(R, nb, every)
    A = np.concatenate([np.zeros((R, 1, p, p)),
                        np.cumsum(np.einsum("rbki,rbkj->rbij", P, P), axis=1)], axis=1)
    b = np.concatenate([np.zeros((R, 1, p)), np.cumsum(np.einsum("rbki,rbk->rbi", P, rr),
                                                       axis=1)], axis=1)
    prec = A / sigma ** 2 + np.diag(1.0 / prior ** 2)
    C = np.linalg.inv(prec)
    C = 0.5 * (C + np.swapaxes(C, -1, -2))
    th = np.einsum("rbij,rbj->rbi", C, b / sigma ** 2)
    return th, C


def _per_sample(m, guard, every, nb):
    """Block index in force at each sample: the whole blocks at or before ``k - guard``."""
    return np.clip((np.arange(m) - guard + 1) // every, 0, nb)


def _quad(sp, Cb, guard, every, blocks=None):
    """``sp_k' C_(b(k)) sp_k`` per sample, one matrix product per block of samples;
    ``blocks``: :func:`_quad_blocks` of ``Cb`` (the same for every window: taken once)."""
    R, m, p = sp.shape
    head, nfull, Cs, b = _quad_blocks(Cb, m, guard, every) if blocks is None else blocks
    out = np.empty((R, m))
    out[:, :head] = (np.matmul(sp[:, :head], Cb[:, 0]) * sp[:, :head]).sum(axis=-1)
    if nfull > 0:
        lo, hi = head, head + nfull * every
        blk = sp[:, lo:hi].reshape(R, nfull, every, p)
        out[:, lo:hi] = (np.matmul(blk, Cs) * blk).sum(axis=-1).reshape(R, -1)
    rest = head + nfull * every
    if rest < m:
        out[:, rest:] = (np.matmul(sp[:, rest:], Cb[:, b]) * sp[:, rest:]).sum(axis=-1)
    return out


def _quad_blocks(Cb, m, guard, every):
    """:func:`_quad`'s blocks: the samples before the first update, the number of whole
    blocks after them, each whole block's covariance ``(R, nfull, p, p)`` and the
    covariance of the samples after the last whole block."""
    nb1 = Cb.shape[1]
    off = guard - 1
    head = min(off + every, m)                    # samples before the first update: block 0
    nfull = (m - head) // every
    Cs = Cb[:, np.clip(np.arange(1, nfull + 1), 0, nb1 - 1)] if nfull > 0 else None
    return head, nfull, Cs, min(1 + nfull, nb1 - 1)


def _window_sums(c: np.ndarray, w: int) -> np.ndarray:
    """``c[:, k + 1] - c[:, max(k - w + 1, 0)]`` for every ``k`` of ``c`` ``(R, m + 1,
    ...)`` (running sums with a leading zero): the sums over windows of ``w`` samples
    (fewer at the start), from slices (the same subtractions as the gathered indices)."""
    m = c.shape[1] - 1
    out = np.empty((c.shape[0], m) + c.shape[2:])
    head = min(w - 1, m)                 # samples whose window starts at the run's start
    np.subtract(c[:, 1:head + 1], c[:, :1], out=out[:, :head])
    if head < m:
        np.subtract(c[:, w:], c[:, :m + 1 - w], out=out[:, head:])
    return out


def nuisance_glr(r: np.ndarray, phi: np.ndarray, sigma: float, prior: np.ndarray,
                 guard: int, windows: Sequence[int], freeze=None, every: int = 10,
                 sigma_ends: float = 0.0):
    """Window-limited GLR of residuals ``r`` ``(R, m)`` with the nuisance regression
    (see the module docstring). Returns ``(g, theta, C, z)``: the statistic, the estimate
    in force at each sample (frozen from ``freeze[i]`` on when given), the covariance of
    each update (every ``every`` samples) and the one-sample standardised residual.

    ``sigma_ends``: a part of each sample's noise that telescopes over a window (a
    residual made of a signal's differences: its noise enters a window's sum only at the
    window's two ends), so a window of ``w`` samples has the noise variance
    ``w sigma^2 + sigma_ends^2`` rather than ``w (sigma^2 + sigma_ends^2)``."""
    bad = ~(np.isfinite(r) & np.all(np.isfinite(phi), axis=-1))
    if bad.any():                       # after a run's cut: no data, no statistic
        r = np.where(bad, 0.0, r)
        phi = np.where(bad[..., None], 0.0, phi)
    keep = np.flatnonzero(np.asarray(prior) > 0)      # a term stated absent is left out
    phi, prior = phi[..., keep], np.asarray(prior, float)[keep]
    if guard < max(int(w) for w in windows) + every:
        raise ValueError("the guard must exceed the longest window plus the update period")
    s1 = float(np.sqrt(sigma ** 2 + sigma_ends ** 2))      # one sample's noise sd
    thb, Cb = _posterior(phi, r, s1, prior, guard, every)
    R, m, p = phi.shape
    bid = _per_sample(m, guard, every, thb.shape[1] - 1)
    if freeze is not None:             # the estimate in force at the first alarm, kept
        for i, f in enumerate(freeze):
            if f >= 0:
                b = bid[f]
                thb[i, b:] = thb[i, b]
                Cb[i, b:] = Cb[i, b]
    th = thb[:, bid]
    cr = np.concatenate([np.zeros((R, 1)), np.cumsum(r, axis=1)], axis=1)
    cp = np.concatenate([np.zeros((R, 1, p)), np.cumsum(phi, axis=1)], axis=1)
    g = np.zeros((R, m))
    k = np.arange(m)
    blocks = _quad_blocks(Cb, m, guard, every)
    for w in windows:
        a = np.clip(k - int(w) + 1, 0, None)
        ww = (k - a + 1).astype(float)
        sr = _window_sums(cr, int(w))
        sp = _window_sums(cp, int(w))
        num = sr - (sp * th).sum(axis=-1)
        var = ww * sigma ** 2 + sigma_ends ** 2 + _quad(sp, Cb, guard, every, blocks)
        np.maximum(g, num * num / (2.0 * var), out=g)
    z = (r - (phi * th).sum(axis=-1)) / s1
    g[bad] = 0.0
    return g, th, Cb, z
