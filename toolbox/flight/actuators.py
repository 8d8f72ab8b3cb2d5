"""The range's actuators as built: each run's elevator, aileron and rudder differ from the
nominal first-order law within a stated tolerance, and lose rate and position authority
under aerodynamic load.

The nominal actuator (:data:`models.f16.NLPLANT_ACTUATORS`) is a command saturation, a
first-order lag of bandwidth ``gain_per_s`` (rad/s) and a rate limit. A run's actuator
(per surface, drawn once per run by :meth:`ActuatorRange.draw`):

* bandwidth ``omega = omega_nom (1 + b)``, ``b`` uniform in ``+-bandwidth_tolerance``;
* rate limit ``R = R_nom (1 + r)``, ``r`` uniform in ``+-rate_limit_tolerance``;
* load effect, in the hinge moment's terms (dynamic pressure times deflection), with the
  normalised dynamic pressure ``q = qbar / qbar_ref_psf``:

  - position authority: the surface settles at ``command / (1 + k_pos q)`` (a servo of
    finite stiffness blown back by the hinge moment), ``k_pos`` uniform in
    ``0 .. load_position_loss``;
  - rate authority: the rate limit falls to ``R (1 - k_rate q |delta| / delta_max)``
    (never below :data:`MIN_RATE_FRACTION` of ``R``), ``k_rate`` uniform in
    ``0 .. load_rate_loss``.

The closed loop applies the load's position effect to the commanded path only: a failure
that overrides the command (jam, runaway, float, an oscillation replacing it) sets the
surface's target itself. The rate limit, bandwidth and load-rate effect act always.

Defaults and why: the +-15 % bandwidth and +-10 % rate limit are the spread of
electro-hydraulic servo-actuators between units, temperatures and supply pressures
(hydraulic fluid viscosity, valve gain); ``qbar_ref_psf`` = 1000 psf is about the F-16's
dynamic pressure at 600 kt at sea level, where the hinge moments approach the actuators'
stall load; there the surfaces lose up to 10 % of their deflection
(``load_position_loss`` 0.10) and up to 30 % of their rate at full deflection
(``load_rate_loss`` 0.30). At the default benchmark's 187 psf the load effects are a
fifth of that.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toolbox.errors import InputError

__all__ = ["ActuatorRange", "ACT_PARAM_NAMES", "N_ACT_PARAMS", "MIN_RATE_FRACTION",
           "nominal_parameters", "unit_actuator_rates"]

#: per surface, the run parameters of the closed loop: bandwidth and rate-limit scales,
#: load coefficients of position and rate
ACT_PARAM_NAMES = ("bandwidth_scale", "rate_limit_scale", "load_position", "load_rate")
N_ACT_PARAMS = len(ACT_PARAM_NAMES)
#: the load never takes the rate limit below this fraction of the unloaded one
MIN_RATE_FRACTION = 0.2


def nominal_parameters() -> np.ndarray:
    """The nominal actuators' run parameters ``(3, 4)`` (scales 1, no load effect)."""
    return np.tile(np.array([1.0, 1.0, 0.0, 0.0]), (3, 1))


@dataclass(frozen=True)
class ActuatorRange:
    """The stated tolerances of the range's actuators (see the module docstring);
    ``enabled=False`` flies the nominal actuators (the draws are still made, so the other
    random streams stay aligned)."""

    bandwidth_tolerance: float = 0.15
    rate_limit_tolerance: float = 0.10
    load_position_loss: float = 0.10
    load_rate_loss: float = 0.30
    qbar_ref_psf: float = 1000.0
    enabled: bool = True

    def __post_init__(self):
        for k, hi in (("bandwidth_tolerance", 0.5), ("rate_limit_tolerance", 0.5),
                      ("load_position_loss", 1.0), ("load_rate_loss", 1.0 - MIN_RATE_FRACTION)):
            v = getattr(self, k)
            if not (np.isfinite(v) and 0 <= v <= hi):
                raise InputError(f"actuator {k} must be within 0..{hi:g}, got {v}")
        if not (np.isfinite(self.qbar_ref_psf) and self.qbar_ref_psf > 0):
            raise InputError(f"actuator qbar_ref_psf must be positive, got {self.qbar_ref_psf}")

    def run_vector(self, params: np.ndarray) -> np.ndarray:
        """The closed loop's per-run actuator parameters (12,): per surface the bandwidth
        and rate-limit scales and the load coefficients per psf (``k / qbar_ref_psf``)."""
        p = np.array(params, float).reshape(3, N_ACT_PARAMS)
        p[:, 2:] /= self.qbar_ref_psf
        return p.ravel()

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """One run's actuator parameters ``(3, 4)``: per surface (elevator, aileron,
        rudder) the :data:`ACT_PARAM_NAMES` (12 uniform draws, always made)."""
        u = rng.uniform(-1.0, 1.0, (3, N_ACT_PARAMS))
        if not self.enabled:
            return nominal_parameters()
        return np.column_stack([1.0 + self.bandwidth_tolerance * u[:, 0],
                                1.0 + self.rate_limit_tolerance * u[:, 1],
                                self.load_position_loss * 0.5 * (1.0 + u[:, 2]),
                                self.load_rate_loss * 0.5 * (1.0 + u[:, 3])])


def unit_actuator_rates(model, zd, z, cmd, fault, qbar, unit):
    """The plant's state derivatives ``zd`` with the surfaces' actuator rates replaced by
    the run's units' (symbolic; ``unit`` the 12 parameters of
    :meth:`ActuatorRange.run_vector`, ``qbar`` psf). With the nominal parameters the
    rates are the nominal law's to the last bit."""
    import casadi as ca

    from models.f16.model import N_CHANNELS

    lag = list(model.lagged)
    rows = [zd[i] for i in range(zd.shape[0])]
    for j, ch in enumerate((1, 2, 3)):
        if ch not in lag:
            continue
        c = model.channels[ch]
        k = model.nx + lag.index(ch)
        bw, rs, kp, kr = (unit[N_ACT_PARAMS * j + i] for i in range(N_ACT_PARAMS))
        o, v = fault[ch], fault[N_CHANNELS + ch]
        x = z[k]
        held = (1 - o) * ca.fmin(ca.fmax(cmd[ch], c.min_pos), c.max_pos) / (1 + kp * qbar)
        rate = (c.gain_per_s * bw) * (held + o * v - x)
        reach = max(abs(c.min_pos), abs(c.max_pos))
        lim = c.rate_limit * rs * ca.fmax(MIN_RATE_FRACTION, 1 - kr * qbar * ca.fabs(x) / reach)
        rows[k] = ca.fmin(ca.fmax(rate, -lim), lim)
    return ca.vertcat(*rows)
