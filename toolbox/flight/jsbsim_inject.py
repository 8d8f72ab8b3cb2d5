"""Actuator failures injected into JSBSim's surface properties, and the envelope a JSBSim
record is cut at (the pieces of :func:`toolbox.flight.jsbsim_truth.fly_jsbsim` that act
on each step).

A failed surface's aerodynamic property (``fcs/elevator-pos-rad`` ...) is
write-protected against the FCS from onset and set by the failure law: a jam, runaway
or float moves the surface at faultcast's actuator rate limit (:data:`RATE_LIMIT_DPS`);
a loss of effectiveness or an oscillation acts on the position the FCS computed. The
property is written only when its value changes.
"""
from __future__ import annotations

import numpy as np

from toolbox.errors import InputError

__all__ = ["RATE_LIMIT_DPS"]

#: faultcast's actuator rate limits (deg/s): how fast a failed surface moves
RATE_LIMIT_DPS = {"elevator": 60.0, "aileron": 80.0, "rudder": 120.0}


def _active(f, t: float) -> bool:
    if t < f.onset_s - 1e-9:
        return False
    if f.duration_s is None:
        return True
    s = t - f.onset_s
    if f.period_s is not None:
        s = s % f.period_s
    return s < f.duration_s - 1e-9


def _outside(V: np.ndarray) -> np.ndarray:
    """Per recorded sample: outside the designer's aerodynamic data (alpha -10..45 deg,
    beta +-30 deg) or the envelope (150..1500 ft/s, 0..50,000 ft)."""
    a, b, vt, h = V[:, 6], V[:, 7], V[:, 8], V[:, 9]
    return ~((a >= np.radians(-10.0)) & (a <= np.radians(45.0)) & (np.abs(b) <= np.radians(30.0))
             & (vt >= 150.0) & (vt <= 1500.0) & (h >= 0.0) & (h <= 50000.0))


class _Injector:
    """Sets the failed surfaces' aerodynamic properties for each step, writing a property
    only when its value changes (a held surface stays write-protected in between)."""

    def __init__(self, ex, fails, dt: float, consts: np.ndarray):
        from toolbox.flight.failures import SURFACES

        self.ex, self.fails, self.dt = ex, tuple(fails), float(dt)
        self.index = {s: j for j, s in enumerate(SURFACES)}
        self.sign = {s: float(consts[j, 1]) for j, s in enumerate(SURFACES)}
        self.lim = {s: float(consts[j, 0]) for j, s in enumerate(SURFACES)}
        self.held = {}       # surface -> its failed position (textbook deg), locked
        self.aux = {}        # (surface, what, onset) -> a failure's fixed figures

    def step(self, t: float, v, intended=None) -> None:
        """Apply the failures active at ``t`` given this step's record ``v`` (and the
        positions the FCS's actuators hold, textbook deg, when the FCS is not JSBSim's)."""
        r2d = 180.0 / np.pi
        held = self.held
        active = set()
        for f in self.fails:
            if not _active(f, t):
                continue
            for s in f.surfaces:
                j = self.index[s]
                sign, lim = self.sign[s], self.lim[s]
                pos_deg = sign * v[13 + j] * r2d
                cur = held.get(s, pos_deg)
                rate = (f.rate_dps or RATE_LIMIT_DPS[s]) * self.dt
                kind = f.kind
                if kind in ("jam", "runaway", "float"):
                    if kind == "jam":
                        key = (s, "jam_target", f.onset_s)
                        if key not in self.aux:
                            self.aux[key] = min(max(pos_deg + (f.offset_deg or 0.0), -lim), lim)
                        target = self.aux[key]
                    elif kind == "runaway":
                        target = lim if f.direction > 0 else -lim
                    else:
                        target = 0.0
                    new = cur + min(max(target - cur, -rate), rate)
                elif kind in ("loe", "oscillatory"):
                    if intended is not None:
                        base = float(intended[j])
                    else:    # the position JSBSim's FCS computed this step (its sign, norm)
                        norm = v[20] if s == "elevator" else v[21] if s == "rudder" else v[17]
                        base = sign * min(max(norm, -1.0), 1.0) * lim
                    if kind == "loe":
                        new = f.effectiveness * base
                    else:
                        osc = f.amplitude_deg * np.sin(2 * np.pi * f.frequency_hz * (t - f.onset_s))
                        new = osc + (base if f.mode == "add" else
                                     self.aux.setdefault((s, "osc0", f.onset_s), pos_deg))
                else:
                    raise InputError(f"unknown actuator failure {kind!r}")
                new = min(max(float(new), -lim), lim)
                if held.get(s) != new:
                    self.ex.lock(s, new * (np.pi / 180.0) * sign)
                held[s] = new
                active.add(s)
        for s in [s for s in held if s not in active]:
            self.ex.unlock(s)
            held.pop(s)
