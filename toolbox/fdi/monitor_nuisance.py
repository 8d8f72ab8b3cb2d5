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

(bias; scale factor and a constant authority loss; the load effect's deflection term;
bandwidth; rate limit; one step more or less delay), the sensitivities taken from the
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

#: regressors: bias, scale, load, bandwidth, rate, delay (one step more, one step less)
N_NUISANCE = 7
_EPS = 0.05


@dataclass(frozen=True)
class Tolerances:
    """Stated half-widths the monitor is robust to (fractions of nominal unless named).

    ``load``: the load effect's largest fractional loss of rate and deflection authority
    at dynamic pressure ``qbar_ref_psf`` and full deflection; ``scale``: the position
    sensor's scale factor; ``delay_steps``: the position sensor's delay beyond its
    nominal one, simulation steps (either way); ``bias_sd``: the sensor's bias, deg (its
    nominal specification when None).
    """

    bandwidth: float = 0.15
    rate: float = 0.10
    load: float = 0.10
    qbar_ref_psf: float = 400.0
    scale: float = 0.02
    delay_steps: float = 1.0


def nuisance_regressors(targets: np.ndarray, x0, law, dt_s: float, ks: np.ndarray,
                        delay: int, qbar_psf: float, tol: Tolerances):
    """The nominal replica at the sensor's instants ``(R, m)`` and the regressors
    ``(R, m, N_NUISANCE)`` of one surface driven by ``targets`` ``(R, n)``; the prior
    standard deviations ``(N_NUISANCE,)`` come from :func:`prior_sd`."""
    from dataclasses import replace

    from toolbox.fdi.monitor_residual import actuator_replica

    T = np.asarray(targets, float)[:, :, None]
    rep = lambda lw: actuator_replica(T, x0, (lw,), dt_s, fast=True)[:, :, 0]   # noqa: E731
    x = rep(law)
    n1 = x.shape[1]
    xg = (rep(replace(law, gain_per_s=law.gain_per_s * (1 + _EPS)))
          - rep(replace(law, gain_per_s=law.gain_per_s * (1 - _EPS)))) / (2 * _EPS)
    xr = (rep(replace(law, rate_limit=law.rate_limit * (1 + _EPS)))
          - rep(replace(law, rate_limit=law.rate_limit * (1 - _EPS)))) / (2 * _EPS)
    i0 = np.clip(ks - delay, 0, n1 - 1)
    im, ip = np.clip(i0 - 1, 0, n1 - 1), np.clip(i0 + 1, 0, n1 - 1)
    xs = x[:, i0]
    travel = max(abs(law.min_pos), abs(law.max_pos))
    load = -(qbar_psf / tol.qbar_ref_psf) * xs * np.abs(xs) / travel
    phi = np.stack([np.ones_like(xs), xs, load, xg[:, i0], xr[:, i0],
                    x[:, im] - xs, x[:, ip] - xs], axis=-1)
    return xs, phi


def prior_sd(tol: Tolerances, bias_sd: float) -> np.ndarray:
    """The prior standard deviation of each regressor's coefficient."""
    return np.array([bias_sd, tol.scale + tol.load, tol.load, tol.bandwidth, tol.rate,
                     tol.delay_steps, tol.delay_steps])


def _posterior(phi, r, sigma, prior, guard):
    """Per sample ``k``: the estimate and covariance from samples ``0 .. k - guard``."""
    R, m, p = phi.shape
    A = np.concatenate([np.zeros((R, 1, p, p)),
                        np.cumsum(phi[..., :, None] * phi[..., None, :], axis=1)], axis=1)
    b = np.concatenate([np.zeros((R, 1, p)), np.cumsum(phi * r[..., None], axis=1)], axis=1)
    n_used = np.clip(np.arange(m) - guard + 1, 0, None)
    prec = A[:, n_used] / sigma ** 2 + np.diag(1.0 / np.maximum(prior, 1e-300) ** 2)
    C = np.linalg.inv(prec)
    C = 0.5 * (C + np.swapaxes(C, -1, -2))
    th = np.einsum("rmij,rmj->rmi", C, b[:, n_used] / sigma ** 2)
    return th, C


def nuisance_glr(r: np.ndarray, phi: np.ndarray, sigma: float, prior: np.ndarray,
                 guard: int, windows: Sequence[int], freeze=None):
    """Window-limited GLR of residuals ``r`` ``(R, m)`` with the nuisance regression
    (see the module docstring). Returns ``(g, theta, C, z)``: the statistic, the estimate
    and covariance in force at each sample (frozen from ``freeze[i]`` on when given) and
    the one-sample standardised residual."""
    th, C = _posterior(phi, r, sigma, prior, guard)
    if freeze is not None:
        for i, f in enumerate(freeze):
            if f >= 0:
                th[i, f:] = th[i, f]
                C[i, f:] = C[i, f]
    R, m, p = phi.shape
    cr = np.concatenate([np.zeros((R, 1)), np.cumsum(r, axis=1)], axis=1)
    cp = np.concatenate([np.zeros((R, 1, p)), np.cumsum(phi, axis=1)], axis=1)
    g = np.zeros((R, m))
    k = np.arange(m)
    for w in windows:
        a = np.clip(k - int(w) + 1, 0, None)
        ww = (k - a + 1).astype(float)
        sr = cr[:, k + 1] - cr[:, a]
        sp = cp[:, k + 1] - cp[:, a]
        num = sr - np.einsum("rmi,rmi->rm", sp, th)
        var = ww * sigma ** 2 + np.einsum("rmi,rmij,rmj->rm", sp, C, sp)
        np.maximum(g, num * num / (2.0 * var), out=g)
    z = (r - np.einsum("rmi,rmi->rm", phi, th)) / sigma
    return g, th, C, z
