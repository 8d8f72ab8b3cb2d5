"""Sensors of the range: noise, bias, scale factor, sample rate and delay of every
measured signal.

Each signal is delayed (a shift register of whole simulation steps), scaled by its
scale factor, sampled at its rate (sample-and-hold; the rate must divide the simulation
rate) and corrupted by a bias drawn once per run (normal, ``bias_sd``) and white noise
on every sample. A run's sensor is one unit of its specification: per run and signal
(:meth:`SensorSuite.draw_run`) the scale factor is ``1 + s``, ``s`` uniform in
``+-scale_tolerance``; the noise's standard deviation is ``noise_sd (1 + e)``, ``e``
uniform in ``+-noise_tolerance``; the delay is a whole number of steps drawn uniformly
between ``delay_s - delay_tolerance_s`` and ``delay_s + delay_tolerance_s`` (rounded,
within ``0 .. MAX_DELAY_S``). The values are typical of a fighter's flight-control
sensor set, chosen as follows:

==========  =========  ========  ==========  ========  =====  =====================================
signal      unit       noise sd  bias sd     rate Hz   delay  rationale
==========  =========  ========  ==========  ========  =====  =====================================
p, q, r     deg/s      0.03      0.05        100       10 ms  FCS rate gyros / ring-laser IMU:
                                                              ~0.01-0.05 deg/s noise, a few
                                                              deg/h to 0.1 deg/s bias, 100+ Hz
phi, theta  deg        0.02      0.05        50        20 ms  INS attitude: 0.01-0.05 deg
psi         deg        0.05      0.2         50        20 ms  INS heading: a few tenths of a deg
alpha       deg        0.1       0.2         50        20 ms  conical / vane air-data probes,
beta        deg        0.1       0.2         50        20 ms  pneumatic lag and filtering
vt          ft/s       1.0       2.0         25        40 ms  air-data computer: ~1 kt, filtered
alt         ft         5.0       20.0        20        50 ms  baro altitude: 1-10 ft noise,
                                                              tens of ft error, slow update
nx, ny, nz  g          0.005     0.005       100       10 ms  FCS accelerometers (mg class)
surfaces    deg        0.05      0.05        100       10 ms  actuator position transducers (LVDT)
==========  =========  ========  ==========  ========  =====  =====================================

The tolerances (scale, noise, delay; :data:`DEFAULT_TOLERANCES`):

===========  =====  =====  ========  ==============================================
signal       scale  noise  delay     rationale
===========  =====  =====  ========  ==============================================
p, q, r      0.5 %  20 %   +-10 ms   FCS rate gyros: scale factor 0.1-1 %, filter
                                     and bus latency vary between units
phi..psi     0      20 %   +-10 ms   INS attitude: no scale factor of its own
alpha, beta  2 %    20 %   +-10 ms   vane / probe calibration and local-flow
                                     (upwash) corrections of a few per cent
vt           0.5 %  20 %   +-10 ms   pitot-static position error
alt          0.1 %  20 %   +-10 ms   static-source error, ~15 ft at 15,000 ft
nx, ny, nz   0.3 %  20 %   +-10 ms   accelerometer scale factor (mg at 1 g)
surfaces     1 %    20 %   +-10 ms   LVDT rigging and gain
===========  =====  =====  ========  ==============================================

Delays are rounded to whole steps of the simulation (at most :data:`MAX_DELAY_S`).
:meth:`SensorSuite.without_draws` states exact sensors (every tolerance zero).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Dict, Mapping, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.flight.control import MEAS_NAMES

DEG = np.pi / 180.0
MAX_DELAY_S = 0.05
#: display unit of each signal, and the factor from display to model units
DISPLAY_UNITS = {"p": "deg/s", "q": "deg/s", "r": "deg/s", "phi": "deg", "theta": "deg",
                 "psi": "deg", "alpha": "deg", "beta": "deg", "vt": "ft/s", "alt": "ft",
                 "nx": "g", "ny": "g", "nz": "g", "elevator": "deg", "aileron": "deg",
                 "rudder": "deg"}
TO_MODEL = {k: (DEG if u.startswith("deg") and k not in ("elevator", "aileron", "rudder")
                else 1.0) for k, u in DISPLAY_UNITS.items()}


@dataclass(frozen=True)
class SensorSpec:
    """One sensor, in display units (deg, deg/s, ft/s, ft, g)."""

    noise_sd: float
    bias_sd: float
    rate_hz: float
    delay_s: float
    #: a unit's scale factor lies within 1 +- scale_tolerance
    scale_tolerance: float = 0.0
    #: a unit's noise sd lies within noise_sd (1 +- noise_tolerance)
    noise_tolerance: float = 0.0
    #: a unit's delay lies within delay_s +- delay_tolerance_s (whole steps, >= 0)
    delay_tolerance_s: float = 0.0

    def __post_init__(self):
        for k in ("noise_sd", "bias_sd"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"sensor {k} must be a non-negative number, got {v}")
        for k, hi in (("scale_tolerance", 0.5), ("noise_tolerance", 1.0),
                      ("delay_tolerance_s", MAX_DELAY_S)):
            v = getattr(self, k)
            if not (np.isfinite(v) and 0 <= v <= hi):
                raise InputError(f"sensor {k} must be within 0..{hi:g}, got {v}")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise InputError(f"sensor rate_hz must be positive, got {self.rate_hz}")
        if not (np.isfinite(self.delay_s) and 0 <= self.delay_s <= MAX_DELAY_S):
            raise InputError(f"sensor delay_s must be within 0..{MAX_DELAY_S} s, got "
                             f"{self.delay_s}")


#: per signal: scale_tolerance, noise_tolerance, delay_tolerance_s (see the module notes)
DEFAULT_TOLERANCES: Dict[str, Tuple[float, float, float]] = dict(
    {k: (0.005, 0.2, 0.01) for k in ("p", "q", "r")},
    **{k: (0.0, 0.2, 0.01) for k in ("phi", "theta", "psi")},
    **{k: (0.02, 0.2, 0.01) for k in ("alpha", "beta")},
    vt=(0.005, 0.2, 0.01), alt=(0.001, 0.2, 0.01),
    **{k: (0.003, 0.2, 0.01) for k in ("nx", "ny", "nz")},
    **{k: (0.01, 0.2, 0.01) for k in ("elevator", "aileron", "rudder")})
_GYRO = SensorSpec(0.03, 0.05, 100.0, 0.01)
_ATT = SensorSpec(0.02, 0.05, 50.0, 0.02)
_AIR = SensorSpec(0.1, 0.2, 50.0, 0.02)
_ACC = SensorSpec(0.005, 0.005, 100.0, 0.01)
_POS = SensorSpec(0.05, 0.05, 100.0, 0.01)
_NOMINAL: Dict[str, SensorSpec] = {
    "p": _GYRO, "q": _GYRO, "r": _GYRO, "phi": _ATT, "theta": _ATT,
    "psi": SensorSpec(0.05, 0.2, 50.0, 0.02), "alpha": _AIR, "beta": _AIR,
    "vt": SensorSpec(1.0, 2.0, 25.0, 0.04), "alt": SensorSpec(5.0, 20.0, 20.0, 0.05),
    "nx": _ACC, "ny": _ACC, "nz": _ACC, "elevator": _POS, "aileron": _POS, "rudder": _POS,
}
DEFAULT_SPECS: Dict[str, SensorSpec] = {
    k: replace(v, scale_tolerance=DEFAULT_TOLERANCES[k][0], noise_tolerance=DEFAULT_TOLERANCES[k][1],
               delay_tolerance_s=DEFAULT_TOLERANCES[k][2]) for k, v in _NOMINAL.items()}
PERFECT = SensorSpec(0.0, 0.0, 100.0, 0.0)


@dataclass(frozen=True)
class SensorSuite:
    """The sensors of every measured signal (:data:`toolbox.flight.control.MEAS_NAMES`)."""

    specs: Tuple[Tuple[str, SensorSpec], ...] = field(
        default_factory=lambda: tuple(DEFAULT_SPECS.items()))

    def __post_init__(self):
        names = [n for n, _ in self.specs]
        if sorted(names) != sorted(MEAS_NAMES):
            raise InputError("a sensor suite needs one spec per measured signal")

    @classmethod
    def perfect(cls) -> "SensorSuite":
        """Noise- and delay-free sensors sampled every 10 ms (for checks)."""
        return cls(tuple((n, PERFECT) for n in MEAS_NAMES))

    def without_draws(self) -> "SensorSuite":
        """The suite with every tolerance zero: each run's sensors are the specification's
        exactly (biases and noise still drawn)."""
        return SensorSuite(tuple((n, replace(s, scale_tolerance=0.0, noise_tolerance=0.0,
                                             delay_tolerance_s=0.0)) for n, s in self.specs))

    @classmethod
    def with_overrides(cls, overrides: Mapping[str, Mapping[str, float]],
                       base: "SensorSuite | None" = None) -> "SensorSuite":
        """The default (or ``base``) suite with some fields of some sensors replaced."""
        d = dict((base or cls()).specs)
        for name, fields in overrides.items():
            if name not in d:
                raise InputError(f"unknown sensor {name!r}; choose one of {', '.join(MEAS_NAMES)}")
            d[name] = replace(d[name], **dict(fields))
        return cls(tuple((n, d[n]) for n in MEAS_NAMES))

    def spec(self, name: str) -> SensorSpec:
        return dict(self.specs)[name]

    def ordered(self):
        d = dict(self.specs)
        return [d[n] for n in MEAS_NAMES]

    def delay_steps(self, dt_s: float) -> np.ndarray:
        return np.array([int(round(s.delay_s / dt_s)) for s in self.ordered()])

    def period_steps(self, dt_s: float) -> np.ndarray:
        out = []
        for n, s in zip(MEAS_NAMES, self.ordered()):
            m = 1.0 / (s.rate_hz * dt_s)
            if m < 1 - 1e-9 or abs(m - round(m)) > 1e-6:
                raise InputError(f"sensor {n}: rate {s.rate_hz:g} Hz must divide the "
                                 f"simulation rate {1 / dt_s:g} Hz")
            out.append(int(round(m)))
        return np.array(out)

    def noise_sd_model(self) -> np.ndarray:
        return np.array([s.noise_sd * TO_MODEL[n] for n, s in zip(MEAS_NAMES, self.ordered())])

    def draw_bias(self, rng: np.random.Generator) -> np.ndarray:
        """One run's biases, model units."""
        sd = np.array([s.bias_sd * TO_MODEL[n] for n, s in zip(MEAS_NAMES, self.ordered())])
        return sd * rng.standard_normal(sd.size)

    def draw_run(self, rng: np.random.Generator, dt_s: float, max_delay_steps: int
                 ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One run's units (see the module notes): scale factors ``(16,)``, noise-sd
        factors ``(16,)`` and delays in whole steps ``(16,)`` (48 uniform draws, always
        made, in that order)."""
        u = rng.uniform(-1.0, 1.0, (3, len(MEAS_NAMES)))
        specs = self.ordered()
        scale = 1.0 + np.array([s.scale_tolerance for s in specs]) * u[0]
        noise = 1.0 + np.array([s.noise_tolerance for s in specs]) * u[1]
        top = min(int(max_delay_steps), int(np.floor(MAX_DELAY_S / dt_s + 1e-9)))
        delay = self.delay_steps(dt_s)
        for i, s in enumerate(specs):
            if s.delay_tolerance_s > 0:
                lo = max(0, int(round((s.delay_s - s.delay_tolerance_s) / dt_s)))
                hi = max(lo, min(top, int(round((s.delay_s + s.delay_tolerance_s) / dt_s))))
                delay[i] = lo + min(int((u[2, i] + 1.0) / 2.0 * (hi - lo + 1)), hi - lo)
        return scale, noise, delay

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame([dict(signal=n, unit=DISPLAY_UNITS[n], noise_sd=s.noise_sd,
                                  bias_sd=s.bias_sd, rate_hz=s.rate_hz, delay_s=s.delay_s,
                                  scale_tolerance=s.scale_tolerance,
                                  noise_tolerance=s.noise_tolerance,
                                  delay_tolerance_s=s.delay_tolerance_s)
                             for n, s in zip(MEAS_NAMES, self.ordered())]).set_index("signal")
