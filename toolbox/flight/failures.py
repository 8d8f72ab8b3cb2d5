"""Failures on the range, as aircraft fail: actuators and sensors, any subset, intermittent.

Actuator failures (on elevator, aileron, rudder; each on any subset of them):

* ``jam``: the surface stops where it is at onset (the position is latched in the
  closed loop) and stays there while the failure lasts; with ``offset_deg`` it first
  runs to ``offset_deg`` from its position at onset (at ``rate_dps``, default the
  actuator's rate limit, through the actuator's lag) and sticks there - a jam a stated
  distance from where the FCS had it (the benchmark's jams);
* ``runaway``: the surface runs from its position at onset towards a limit
  (``direction`` +1 upper, -1 lower) and stays there: by default the actuator is driven
  to the limit (it moves at its rate limit until the last ``rate/gain`` ~ 4 deg, where
  its first-order lag takes over); with ``rate_dps`` the command ramps at that rate;
* ``float``: the surface goes to zero hinge moment, modelled as 0 deg deflection (the
  actuator drives it there at its rate limit; trailing with the local flow is not
  modelled);
* ``loe``: loss of effectiveness, the surface acts with ``effectiveness`` (< 1) times its
  position (its position sensor still reads the real position);
* ``oscillatory``: a sinusoid of ``amplitude_deg`` and ``frequency_hz`` is added to the
  command (``mode="add"``, a "liquid" failure) or replaces it, about the position at
  onset (``mode="replace"``, "solid").

Several failures may act on one surface at once; the priority is jam, runaway, float,
oscillatory replace, oscillatory add, and loss of effectiveness multiplies whatever
results. Sensor failures on any measured signal: ``bias`` (``size`` in display units),
``drift`` (``size`` per second from onset), ``stuck`` (the output holds its last value),
``noise`` (the noise standard deviation times ``size``) and ``scale`` (the signal, before
bias and noise, times ``size``: 1.2 reads 20 % high, a gyro or accelerometer whose gain
changed).

Timing: active from ``onset_s`` for ``duration_s`` (default: to the end); with
``period_s`` the pattern repeats (intermittent: on for ``duration_s`` every
``period_s``). These are the range's failures; the thesis reproduction keeps
:mod:`toolbox.fdi.thesis.faults` (lock, float, hard-over, LOE at fixed values).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.flight.control import MEAS_NAMES

SURFACES = ("elevator", "aileron", "rudder")
ACTUATOR_KINDS = ("jam", "runaway", "float", "loe", "oscillatory")
SENSOR_KINDS = ("bias", "drift", "stuck", "noise", "scale")
#: per surface, the closed loop's failure inputs at every step
ACT_FIELDS = ("jam", "runaway", "runaway_offset", "float", "effectiveness", "osc_add",
              "osc_replace", "osc_value")
N_ACT = len(SURFACES) * len(ACT_FIELDS)
KIND_CODE = {k: i + 1 for i, k in enumerate(ACTUATOR_KINDS)}
SENSOR_CODE = {k: i + 1 for i, k in enumerate(SENSOR_KINDS)}


def _check_timing(what, onset_s, duration_s, period_s):
    if not (np.isfinite(onset_s) and onset_s >= 0):
        raise InputError(f"{what}: onset_s must be a non-negative time, got {onset_s}")
    if duration_s is not None and not (np.isfinite(duration_s) and duration_s > 0):
        raise InputError(f"{what}: duration_s must be positive, got {duration_s}")
    if period_s is not None:
        if duration_s is None:
            raise InputError(f"{what}: an intermittent failure (period_s) needs duration_s")
        if not (np.isfinite(period_s) and period_s > duration_s):
            raise InputError(f"{what}: period_s must exceed duration_s, got {period_s}")


def active_windows(t: np.ndarray, onset_s, duration_s=None, period_s=None):
    """``(active, time since the current window opened)`` at times ``t``."""
    t = np.asarray(t, float)
    since = t - onset_s
    if period_s is not None:
        since = np.where(since >= 0, np.mod(since, period_s), since)
    active = since >= -1e-12
    if duration_s is not None:
        active &= since < duration_s - 1e-12
    return active, np.where(active, np.maximum(since, 0.0), 0.0)


@dataclass(frozen=True)
class ActuatorFailure:
    """An actuator failure on one or more surfaces (see the module docstring)."""

    kind: str
    surfaces: Tuple[str, ...]
    onset_s: float = 5.0
    duration_s: Optional[float] = None
    period_s: Optional[float] = None
    direction: float = 1.0
    rate_dps: Optional[float] = None
    effectiveness: float = 0.5
    amplitude_deg: float = 2.0
    frequency_hz: float = 1.0
    mode: str = "add"
    offset_deg: Optional[float] = None

    def __post_init__(self):
        if self.kind not in ACTUATOR_KINDS:
            raise InputError(f"unknown actuator failure {self.kind!r}; choose one of "
                             f"{', '.join(ACTUATOR_KINDS)}")
        surf = (self.surfaces,) if isinstance(self.surfaces, str) else tuple(self.surfaces)
        object.__setattr__(self, "surfaces", surf)
        if not surf:
            raise InputError("an actuator failure needs at least one surface")
        for s in surf:
            if s not in SURFACES:
                raise InputError(f"unknown surface {s!r} (this aircraft has "
                                 f"{', '.join(SURFACES)})")
        _check_timing(f"{self.kind} failure", self.onset_s, self.duration_s, self.period_s)
        if self.direction not in (1, -1, 1.0, -1.0):
            raise InputError(f"runaway direction must be +1 or -1, got {self.direction}")
        if self.rate_dps is not None and not (np.isfinite(self.rate_dps) and self.rate_dps > 0):
            raise InputError(f"runaway rate_dps must be positive, got {self.rate_dps}")
        if not (0 <= self.effectiveness < 1):
            raise InputError(f"loss-of-effectiveness effectiveness must be in [0, 1), got "
                             f"{self.effectiveness}")
        if not (np.isfinite(self.amplitude_deg) and 0 < self.amplitude_deg <= 30):
            raise InputError(f"oscillatory amplitude_deg must be within (0, 30], got "
                             f"{self.amplitude_deg}")
        if not (np.isfinite(self.frequency_hz) and 0 < self.frequency_hz <= 20):
            raise InputError(f"oscillatory frequency_hz must be within (0, 20] (the "
                             f"simulation samples at 100 Hz), got {self.frequency_hz}")
        if self.offset_deg is not None:
            if self.kind != "jam":
                raise InputError(f"offset_deg is for jams only, not {self.kind}")
            if not (np.isfinite(self.offset_deg) and abs(self.offset_deg) <= 60):
                raise InputError(f"jam offset_deg must be within -60..60 deg, got {self.offset_deg}")
        if self.mode not in ("add", "replace"):
            raise InputError(f"oscillatory mode must be 'add' or 'replace', got {self.mode!r}")


@dataclass(frozen=True)
class SensorFailure:
    """A sensor failure on one measured signal (see the module docstring)."""

    kind: str
    signal: str
    onset_s: float = 5.0
    duration_s: Optional[float] = None
    period_s: Optional[float] = None
    size: float = 1.0

    def __post_init__(self):
        if self.kind not in SENSOR_KINDS:
            raise InputError(f"unknown sensor failure {self.kind!r}; choose one of "
                             f"{', '.join(SENSOR_KINDS)}")
        if self.signal not in MEAS_NAMES:
            raise InputError(f"unknown measured signal {self.signal!r}; choose one of "
                             f"{', '.join(MEAS_NAMES)}")
        _check_timing(f"{self.kind} failure of {self.signal}", self.onset_s,
                      self.duration_s, self.period_s)
        if not np.isfinite(self.size):
            raise InputError(f"sensor failure size must be finite, got {self.size}")
        if self.kind == "noise" and not self.size >= 0:
            raise InputError(f"noise failure size (a multiplier) must be >= 0, got {self.size}")
        if self.kind == "scale" and not 0 <= self.size <= 10:
            raise InputError(f"scale failure size (the signal's gain) must be within 0..10, "
                             f"got {self.size}")


def actuator_inputs(failures: Sequence[ActuatorFailure], t: np.ndarray, channels
                    ) -> Tuple[np.ndarray, np.ndarray]:
    """The closed loop's actuator-failure inputs ``(n, N_ACT)`` at times ``t`` and the
    fault flags ``(n, 3)`` (0 healthy, else :data:`KIND_CODE` of the active failure)."""
    n = len(t)
    arr = np.zeros((n, len(SURFACES), len(ACT_FIELDS)))
    arr[:, :, ACT_FIELDS.index("effectiveness")] = 1.0
    flags = np.zeros((n, len(SURFACES)))
    for f in failures:
        act, since = active_windows(t, f.onset_s, f.duration_s, f.period_s)
        for s in f.surfaces:
            j = SURFACES.index(s)
            flags[act, j] = np.maximum(flags[act, j], KIND_CODE[f.kind])
            a = arr[:, j]
            if f.kind == "jam" and f.offset_deg is not None:
                # driven from the latched position to the offset, then held there
                rate = f.rate_dps if f.rate_dps is not None else channels[j + 1].rate_limit
                a[act, 1] = 1.0
                a[act, 2] = np.sign(f.offset_deg) * np.minimum(rate * since[act],
                                                               abs(f.offset_deg))
            elif f.kind == "jam":
                a[act, 0] = 1.0
            elif f.kind == "runaway":
                a[act, 1] = 1.0
                if f.rate_dps is None:     # hard-over: driven to the limit at the rate limit
                    a[act, 2] = f.direction * 1e3
                else:                      # a slower runaway: a ramping command
                    a[act, 2] = f.direction * f.rate_dps * since[act]
            elif f.kind == "float":
                a[act, 3] = 1.0
            elif f.kind == "loe":
                a[act, 4] *= f.effectiveness
            else:
                a[act, 5 if f.mode == "add" else 6] = 1.0
                a[act, 7] += f.amplitude_deg * np.sin(2 * np.pi * f.frequency_hz * since[act])
    return arr.reshape(n, -1), flags


def sensor_inputs(failures: Sequence[SensorFailure], t: np.ndarray, suite, dt_s: float,
                  rng: np.random.Generator, max_delay_steps: int = 5):
    """The closed loop's sensor inputs at times ``t``: additive errors ``(n, 16)`` (bias
    of the run, noise, failure bias and drift; model units), update flags ``(n, 16)``
    (sample instants, not stuck), the sensor fault flags ``(n, 16)``, the signals' gains
    ``(n, 16)`` (the run's scale factors times any scale failure) and the run's sensor
    units ``{"sensor_scale", "sensor_noise", "sensor_delay_steps"}`` (16 each: scale
    factors, noise-sd factors, delays in whole steps).

    Draws from ``rng`` in this order: the biases, the white noise, then the run's units
    (:meth:`toolbox.flight.sensors.SensorSuite.draw_run`)."""
    from toolbox.flight.sensors import TO_MODEL

    n = len(t)
    nm = len(MEAS_NAMES)
    bias = suite.draw_bias(rng)
    white = rng.standard_normal((n, nm))
    unit_scale, unit_noise, delay = suite.draw_run(rng, dt_s, max_delay_steps)
    # the noise-scale and stuck arrays only where a failure needs them (a scale of 1 and
    # no stuck step change nothing: the same numbers)
    scale, stuck = None, None
    gain = np.tile(unit_scale, (n, 1))
    add = np.zeros((n, nm))
    flags = np.zeros((n, nm))
    upd = _update_pattern(n, tuple(int(p) for p in suite.period_steps(dt_s)))
    for f in failures:
        i = MEAS_NAMES.index(f.signal)
        act, since = active_windows(t, f.onset_s, f.duration_s, f.period_s)
        flags[act, i] = np.maximum(flags[act, i], SENSOR_CODE[f.kind])
        u = TO_MODEL[f.signal]
        if f.kind == "bias":
            add[act, i] += f.size * u
        elif f.kind == "drift":
            add[act, i] += f.size * u * since[act]
        elif f.kind == "stuck":
            stuck = np.zeros((n, nm), bool) if stuck is None else stuck
            stuck[act, i] = True
        elif f.kind == "scale":
            gain[act, i] *= f.size
        else:
            scale = np.ones((n, nm)) if scale is None else scale
            scale[act, i] *= f.size
    noise = white if scale is None else white * scale
    noise *= (suite.noise_sd_model() * unit_noise)[None, :]
    noise += bias[None, :]
    add += noise
    units = {"sensor_scale": unit_scale, "sensor_noise": unit_noise,
             "sensor_delay_steps": np.asarray(delay, int)}
    return add, (upd if stuck is None else upd * ~stuck), flags, gain, units


_UPDATES: dict = {}


def _update_pattern(n: int, period: Tuple[int, ...]) -> np.ndarray:
    """The sample instants (1.0) of signals sampled every ``period`` steps, ``(n, 16)``
    (a fresh copy of a cached pattern)."""
    key = (int(n), period)
    pat = _UPDATES.get(key)
    if pat is None:
        if len(_UPDATES) > 8:
            _UPDATES.clear()
        k = np.arange(n)
        pat = _UPDATES[key] = ((k[:, None] % np.asarray(period)[None, :]) == 0).astype(float)
    return pat.copy()
