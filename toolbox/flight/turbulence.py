"""Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797), steady wind and a linear shear.

Turbulence
    Three gust velocities ``u_g, v_g, w_g`` (ft/s, body axes) from shaping filters driven
    by white noise, with the Dryden forms ``H_u = 1/(1 + tau_u s)`` and
    ``H_v,w = (1 + sqrt(3) tau s)/(1 + tau s)^2``, ``tau = L / V``. Each filter is
    discretised exactly (Van Loan: the zero-order-hold transition and the covariance of
    the integrated noise over a step) and scaled so that its stationary standard
    deviation is the intensity ``sigma``; it runs 20 correlation times before the run, so it is stationary from the first sample. The
    coefficients are frozen at the run's initial airspeed and altitude (Taylor's frozen
    field), and the whole sequence is generated before the run from a seed (the same
    seed gives the same gusts). Rotational gusts (p_g, q_g, r_g) are not modelled.

Scale lengths and intensities
    - Low altitude (h <= 1000 ft): ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``;
      ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``,
      with the wind speed at 20 ft ``W20`` = 15 / 30 / 45 kt for light / moderate /
      severe (h held at 10 ft or above).
    - Medium/high altitude (h >= 2000 ft): ``L_u = L_v = L_w = 1750 ft``;
      ``sigma_u = sigma_v = sigma_w`` from the MIL-F-8785C exceedance curves
      (:data:`HIGH_ALT_SIGMA_FPS`): light 1e-2, moderate 1e-3, severe 1e-5 probability
      of exceedance, interpolated in altitude.
    - Between 1000 and 2000 ft: linear interpolation of both.

    The gusts are applied in body axes at every altitude (the specification's low-altitude
    axes follow the mean wind; the difference is a rotation of the u/v components).

Wind
    A steady wind (speed, the direction it blows *from*) with a linear shear in altitude,
    both in the horizontal (north-east) plane, as the inertial velocity of the air mass.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.lazy import lazy_module

sla = lazy_module("scipy.linalg")

KT_TO_FPS = 1.6878098571
SEVERITIES = ("none", "light", "moderate", "severe")
W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
#: altitudes (ft) of the MIL-F-8785C high-altitude intensity curves
HIGH_ALT_FT = np.array([500, 1750, 3750, 7500, 15000, 25000, 35000, 45000, 55000, 65000,
                        75000, 80000], float)
#: sigma (ft/s) by severity at :data:`HIGH_ALT_FT` (probability of exceedance 1e-2,
#: 1e-3 and 1e-5)
HIGH_ALT_SIGMA_FPS = {
    "light": np.array([6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0, 0, 0, 0, 0]),
    "moderate": np.array([8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0, 0, 0]),
    "severe": np.array([15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1]),
}
HIGH_ALT_SCALE_FT = 1750.0
#: the filters run this many correlation times (L/V) before the run starts, so the
#: gusts are stationary from the first sample
BURN_IN_TAUS = 20


def _low(alt_ft: float, severity: str):
    h = max(float(alt_ft), 10.0)
    f = 0.177 + 0.000823 * h
    sw = 0.1 * W20_KT[severity] * KT_TO_FPS
    su = sw / f ** 0.4
    return np.array([su, su, sw]), np.array([h / f ** 1.2, h / f ** 1.2, h])


def _high(alt_ft: float, severity: str):
    s = float(np.interp(alt_ft, HIGH_ALT_FT, HIGH_ALT_SIGMA_FPS[severity]))
    return np.full(3, s), np.full(3, HIGH_ALT_SCALE_FT)


def dryden_parameters(alt_ft: float, severity: str) -> Tuple[np.ndarray, np.ndarray]:
    """Intensities ``(sigma_u, sigma_v, sigma_w)`` ft/s and scale lengths ``(L_u, L_v, L_w)``
    ft at an altitude (see the module docstring)."""
    if severity not in SEVERITIES:
        raise InputError(f"unknown turbulence severity {severity!r}; choose one of "
                         f"{', '.join(SEVERITIES)}")
    if not (np.isfinite(alt_ft) and alt_ft >= 0):
        raise InputError(f"turbulence altitude must be a non-negative number, got {alt_ft}")
    if severity == "none":
        return np.zeros(3), np.full(3, HIGH_ALT_SCALE_FT)
    if alt_ft <= 1000.0:
        return _low(alt_ft, severity)
    if alt_ft >= 2000.0:
        return _high(alt_ft, severity)
    w = (alt_ft - 1000.0) / 1000.0
    (s1, l1), (s2, l2) = _low(1000.0, severity), _high(2000.0, severity)
    return (1 - w) * s1 + w * s2, (1 - w) * l1 + w * l2


def _shaping(tau: float, first_order: bool):
    if first_order:
        return np.array([[-1.0 / tau]]), np.array([[1.0]]), np.array([[1.0]])
    A = np.array([[0.0, 1.0], [-1.0 / tau ** 2, -2.0 / tau]])
    return A, np.array([[0.0], [1.0]]), np.array([[1.0 / tau ** 2, np.sqrt(3.0) / tau]])


def _discretise(A, B, dt):
    """Exact ZOH transition and integrated unit-intensity noise covariance (Van Loan)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = B @ B.T
    M[n:, n:] = A.T
    F = sla.expm(M * dt)
    Phi = F[n:, n:].T
    Q = Phi @ F[:n, n:]
    return Phi, 0.5 * (Q + Q.T)


@lru_cache(maxsize=64)
def _filters(tau: float, first_order: bool, dt_s: float):
    """Per white-noise input, the (b, a) of the exact discrete filter, and the filter's
    stationary output standard deviation for unit-intensity noise."""
    from scipy.signal import ss2tf

    A, B, C = _shaping(tau, first_order)
    Phi, Q = _discretise(A, B, dt_s)
    P = sla.solve_discrete_lyapunov(Phi, Q)
    Lq = np.linalg.cholesky(Q + 1e-300 * np.eye(Q.shape[0]))
    out = []
    for i in range(A.shape[0]):
        b, a = ss2tf(Phi, Lq[:, i:i + 1], C, np.zeros((1, 1)))
        out.append((b.ravel(), a))
    return tuple(out), float(np.sqrt((C @ P @ C.T)[0, 0]))


@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence of a severity, optionally with explicit intensity / scale.

    Parameters
    ----------
    severity : {"none", "light", "moderate", "severe"}
    sigma_fps : float, optional
        Override the intensity (all three axes), ft/s.
    scale_ft : float, optional
        Override the scale length (all three axes), ft.
    """

    severity: str = "none"
    sigma_fps: float | None = None
    scale_ft: float | None = None

    def __post_init__(self):
        if self.severity not in SEVERITIES:
            raise InputError(f"unknown turbulence severity {self.severity!r}; choose one of "
                             f"{', '.join(SEVERITIES)}")
        if self.sigma_fps is not None and not (np.isfinite(self.sigma_fps)
                                               and 0 <= self.sigma_fps <= 100):
            raise InputError(f"turbulence sigma_fps must be within 0..100 ft/s, got "
                             f"{self.sigma_fps}")
        if self.scale_ft is not None and not (np.isfinite(self.scale_ft)
                                              and 1 <= self.scale_ft <= 1e5):
            raise InputError(f"turbulence scale_ft must be within 1..1e5 ft, got {self.scale_ft}")

    def parameters(self, alt_ft: float):
        sig, L = dryden_parameters(alt_ft, self.severity)
        if self.sigma_fps is not None:
            sig = np.full(3, float(self.sigma_fps))
        if self.scale_ft is not None:
            L = np.full(3, float(self.scale_ft))
        return sig, L

    def sequence(self, n: int, dt_s: float, vt_fps: float, alt_ft: float,
                 rng: np.random.Generator) -> np.ndarray:
        """``n`` samples of the body-axis gusts ``(u_g, v_g, w_g)`` ft/s, shape ``(n, 3)``."""
        if not vt_fps > 0:
            raise InputError(f"turbulence needs a positive airspeed, got {vt_fps}")
        sig, L = self.parameters(alt_ft)
        from scipy.signal import lfilter

        out = np.zeros((n, 3))
        # one draw from the run's stream seeds the gusts, so the draws after it (sensor
        # noise) do not depend on the turbulence settings
        sub = np.random.default_rng(int(rng.integers(2 ** 63)))
        for axis in range(3):
            if sig[axis] == 0.0:
                continue
            tau = L[axis] / vt_fps
            filters, unit_sd = _filters(float(tau), axis == 0, float(dt_s))
            nb = int(np.ceil(BURN_IN_TAUS * tau / dt_s))
            ee = sub.standard_normal((nb + n, 2))
            y = np.zeros(ee.shape[0])
            for i, (b, a) in enumerate(filters):
                y += lfilter(b, a, ee[:, i])
            out[:, axis] = sig[axis] / unit_sd * y[nb:]
        return out


@dataclass(frozen=True)
class Wind:
    """Steady wind blowing from ``from_deg`` (true, clockwise from north) at ``speed_kt``,
    with a linear shear ``shear_kt_per_kft`` (speed change per 1000 ft above
    ``ref_alt_ft``, same direction)."""

    speed_kt: float = 0.0
    from_deg: float = 0.0
    shear_kt_per_kft: float = 0.0
    ref_alt_ft: float = 0.0

    def __post_init__(self):
        for k in ("speed_kt", "from_deg", "shear_kt_per_kft", "ref_alt_ft"):
            if not np.isfinite(getattr(self, k)):
                raise InputError(f"wind {k} must be a finite number")
        if not 0 <= self.speed_kt <= 200:
            raise InputError(f"wind speed_kt must be within 0..200 kt, got {self.speed_kt}")
        if abs(self.shear_kt_per_kft) > 50:
            raise InputError(f"wind shear_kt_per_kft must be within -50..50, got "
                             f"{self.shear_kt_per_kft}")

    def vector(self) -> np.ndarray:
        """``[w_n, w_e, w_d, shear_n, shear_e, ref_alt]`` (ft/s, ft/s per ft, ft): the
        closed loop's wind parameters."""
        d = np.radians(self.from_deg)
        to = -np.array([np.cos(d), np.sin(d)])   # blowing from d means moving towards d+180
        w = self.speed_kt * KT_TO_FPS * to
        s = self.shear_kt_per_kft * KT_TO_FPS / 1000.0 * to
        return np.array([w[0], w[1], 0.0, s[0], s[1], self.ref_alt_ft])
