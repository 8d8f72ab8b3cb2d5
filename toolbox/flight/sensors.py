"""Sensors of the range: noise, bias, sample rate and delay of every measured signal.

Each signal is delayed (a shift register of whole simulation steps), sampled at its rate
(sample-and-hold; the rate must divide the simulation rate) and corrupted by a bias drawn
once per run (normal, ``bias_sd``) and white noise (``noise_sd``) on every sample. The
values are typical of a fighter's flight-control sensor set, chosen as follows:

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

Delays are rounded to whole steps of the simulation (at most :data:`MAX_DELAY_S`).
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

    def __post_init__(self):
        for k in ("noise_sd", "bias_sd"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"sensor {k} must be a non-negative number, got {v}")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise InputError(f"sensor rate_hz must be positive, got {self.rate_hz}")
        if not (np.isfinite(self.delay_s) and 0 <= self.delay_s <= MAX_DELAY_S):
            raise InputError(f"sensor delay_s must be within 0..{MAX_DELAY_S} s, got "
                             f"{self.delay_s}")


_GYRO = SensorSpec(0.03, 0.05, 100.0, 0.01)
_ATT = SensorSpec(0.02, 0.05, 50.0, 0.02)
_AIR = SensorSpec(0.1, 0.2, 50.0, 0.02)
_ACC = SensorSpec(0.005, 0.005, 100.0, 0.01)
_POS = SensorSpec(0.05, 0.05, 100.0, 0.01)
DEFAULT_SPECS: Dict[str, SensorSpec] = {
    "p": _GYRO, "q": _GYRO, "r": _GYRO, "phi": _ATT, "theta": _ATT,
    "psi": SensorSpec(0.05, 0.2, 50.0, 0.02), "alpha": _AIR, "beta": _AIR,
    "vt": SensorSpec(1.0, 2.0, 25.0, 0.04), "alt": SensorSpec(5.0, 20.0, 20.0, 0.05),
    "nx": _ACC, "ny": _ACC, "nz": _ACC, "elevator": _POS, "aileron": _POS, "rudder": _POS,
}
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

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame([dict(signal=n, unit=DISPLAY_UNITS[n], noise_sd=s.noise_sd,
                                  bias_sd=s.bias_sd, rate_hz=s.rate_hz, delay_s=s.delay_s)
                             for n, s in zip(MEAS_NAMES, self.ordered())]).set_index("signal")
