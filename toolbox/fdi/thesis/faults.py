"""Actuator and sensor faults.

Actuator faults attach to the actuator block of the plant through its ``fault`` input
(per channel: override flag, override value, effectiveness; see :mod:`models.f16.model`):

* ``lock``: lock-in-place, the surface is driven (at its rate limit) to a stuck position
  and stays there; by default near the actuator's limit, as in the source;
* ``float``: the surface floats to zero deflection (the source's definition);
* ``hardover``: the surface is driven to a position limit;
* ``loe``: loss of effectiveness, the surface acts with ``gain`` (< 1) times its position.

Sensor faults act on measured outputs: ``bias``, ``drift`` (a ramp) and ``stuck`` (the
output freezes at its value at onset).

The source's fault codes F1..F7 (Table 3) name subsets of (elevator, aileron, rudder).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Iterable, Optional, Sequence, Tuple

import numpy as np

from toolbox.errors import InputError

ACTUATOR_FAULT_TYPES = ("lock", "float", "hardover", "loe")
SENSOR_FAULT_TYPES = ("bias", "drift", "stuck")
CHANNELS = ("thrust", "elevator", "aileron", "rudder")
#: Table 3 of the source: which of (elevator, aileron, rudder) are faulty
FAULT_CODES: Dict[str, Tuple[int, int, int]] = {
    "F1": (1, 0, 0), "F2": (0, 1, 0), "F3": (0, 0, 1), "F4": (1, 1, 0),
    "F5": (1, 0, 1), "F6": (0, 1, 1), "F7": (1, 1, 1),
}
SURFACE_CHANNELS = ("elevator", "aileron", "rudder")
#: default stuck position of a lock-in-place fault, as a fraction of the limit
DEFAULT_LOCK_FRACTION = 0.9
DEFAULT_LOE_GAIN = 0.5


@dataclass(frozen=True)
class ActuatorFault:
    """A fault of one actuator channel from ``onset_s`` on.

    Parameters
    ----------
    channel : {"thrust", "elevator", "aileron", "rudder"}
    kind : {"lock", "float", "hardover", "loe"}
    onset_s : float
        Time the fault starts, s.
    value : float, optional
        ``lock``: stuck position (deg, or lbf); default 90 % of the upper limit.
        ``hardover``: +1 or -1 for the upper or lower limit (default +1).
        ``loe``: remaining effectiveness in [0, 1) (default 0.5).
    duration_s : float, optional
        An intermittent fault ends after this long (default: permanent).
    """

    channel: str
    kind: str = "lock"
    onset_s: float = 5.0
    value: Optional[float] = None
    duration_s: Optional[float] = None

    def __post_init__(self):
        if self.channel not in CHANNELS:
            raise InputError(f"unknown actuator channel {self.channel!r}; choose one of "
                             f"{', '.join(CHANNELS)}")
        if self.kind not in ACTUATOR_FAULT_TYPES:
            raise InputError(f"unknown actuator fault type {self.kind!r}; choose one of "
                             f"{', '.join(ACTUATOR_FAULT_TYPES)}")
        if not np.isfinite(self.onset_s) or self.onset_s < 0:
            raise InputError(f"fault onset must be a non-negative time, got {self.onset_s}")
        if self.duration_s is not None and not self.duration_s > 0:
            raise InputError(f"fault duration must be positive, got {self.duration_s}")
        if self.kind == "loe" and self.value is not None and not (0 <= self.value < 1):
            raise InputError(f"loss-of-effectiveness gain must be in [0, 1), got {self.value}")
        if self.kind == "hardover" and self.value is not None and self.value not in (1, -1):
            raise InputError(f"hard-over direction must be +1 or -1, got {self.value}")


@dataclass(frozen=True)
class SensorFault:
    """A fault of one measured output from ``onset_s`` on: ``bias`` adds ``value``,
    ``drift`` adds ``value`` per second since onset, ``stuck`` freezes the output."""

    output: str
    kind: str = "bias"
    onset_s: float = 5.0
    value: float = 0.0

    def __post_init__(self):
        if self.kind not in SENSOR_FAULT_TYPES:
            raise InputError(f"unknown sensor fault type {self.kind!r}; choose one of "
                             f"{', '.join(SENSOR_FAULT_TYPES)}")
        if not np.isfinite(self.onset_s) or self.onset_s < 0:
            raise InputError(f"fault onset must be a non-negative time, got {self.onset_s}")


def code_faults(code: str, kind: str = "lock", onset_s: float = 5.0,
                value: Optional[float] = None, duration_s: Optional[float] = None,
                ) -> Tuple[ActuatorFault, ...]:
    """The actuator faults of a source fault code F1..F7 (``"none"`` gives none)."""
    if code in (None, "none"):
        return ()
    if code not in FAULT_CODES:
        raise InputError(f"unknown fault code {code!r}; choose one of "
                         f"{', '.join(FAULT_CODES)} or none")
    return tuple(ActuatorFault(ch, kind, onset_s, value, duration_s)
                 for ch, on in zip(SURFACE_CHANNELS, FAULT_CODES[code]) if on)


def fault_input(faults: Iterable[ActuatorFault], time_s: np.ndarray, channels) -> np.ndarray:
    """The plant's fault input at each time: array (len(time_s), 12).

    ``channels`` are the model's :class:`~models.f16.ActuatorChannel` (for the limits).
    """
    t = np.asarray(time_s, float)
    out = np.zeros((t.size, 12))
    out[:, 8:12] = 1.0
    names = [c.name for c in channels]
    for f in faults:
        name = "throttle" if (f.channel == "thrust" and "throttle" in names) else f.channel
        i = names.index(name)
        ch = channels[i]
        active = t >= f.onset_s - 1e-12
        if f.duration_s is not None:
            active &= t < f.onset_s + f.duration_s - 1e-12
        if f.kind == "loe":
            out[active, 8 + i] = DEFAULT_LOE_GAIN if f.value is None else f.value
            continue
        if f.kind == "float":
            target = 0.0 if ch.min_pos <= 0.0 <= ch.max_pos else ch.min_pos
        elif f.kind == "hardover":
            target = ch.min_pos if (f.value == -1) else ch.max_pos
        else:
            target = DEFAULT_LOCK_FRACTION * ch.max_pos if f.value is None else float(f.value)
            if not (ch.min_pos <= target <= ch.max_pos):
                raise InputError(f"lock position {target} of the {ch.name} is outside its "
                                 f"limits {ch.min_pos:g}..{ch.max_pos:g} {ch.unit}")
        if not np.isfinite(target):
            raise InputError(f"the {ch.name} has no finite limit to drive a {f.kind} fault to "
                             "(actuators switched off?)")
        out[active, i] = 1.0
        out[active, 4 + i] = target
    return out


def apply_sensor_faults(y: np.ndarray, time_s: np.ndarray, output_names: Sequence[str],
                        faults: Iterable[SensorFault]) -> np.ndarray:
    """Measured outputs with sensor faults applied (returns a new array)."""
    y = np.array(y, float, copy=True)
    t = np.asarray(time_s, float)
    names = list(output_names)
    for f in faults:
        if f.output not in names:
            raise InputError(f"unknown output {f.output!r} for a sensor fault; outputs are "
                             f"{', '.join(names)}")
        j = names.index(f.output)
        act = t >= f.onset_s - 1e-12
        if not act.any():
            continue
        if f.kind == "bias":
            y[act, j] += f.value
        elif f.kind == "drift":
            y[act, j] += f.value * (t[act] - f.onset_s)
        else:
            y[act, j] = y[np.argmax(act), j]
    return y
