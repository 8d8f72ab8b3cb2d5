"""Pilot manoeuvres as command scripts for the flight control system.

A script is a sequence of :class:`Manoeuvre` applied in order over a run's time grid;
it gives the pilot commands (:data:`~toolbox.flight.control.PILOT_NAMES`) and the mode
flags (:data:`~toolbox.flight.control.MODE_NAMES`) at every step. Without manoeuvres
the aircraft holds its initial altitude, heading and airspeed (with the base modes).

Kinds (``amplitude`` in the command's unit):

* ``step``: ``command`` changes by ``amplitude`` at ``start_s`` (for ``duration_s``, or
  to the end);
* ``doublet``: +amplitude for ``width_s`` then -amplitude for ``width_s``;
* ``3211``: +, -, +, - pulses of 3, 2, 1, 1 times ``width_s``;
* ``turn``: a coordinated turn to a new heading, ``amplitude`` deg from the initial one
  (heading hold; the bank is limited to 30 deg);
* ``bank``: hold ``amplitude`` deg of bank for ``duration_s`` (heading hold off);
* ``climb``: change altitude by ``amplitude`` ft at ``rate`` ft/s (default 50), with the
  vertical-speed feed-forward and a smooth (raised-cosine, 8 s) entry and exit;
* ``speed``: change the airspeed reference by ``amplitude`` ft/s (autothrottle);
* ``windup``: a wind-up turn over ``duration_s``: the load factor rises linearly from 1
  to ``amplitude`` g with the bank of a level turn at that load factor
  (``acos(1/nz)``), altitude hold off.

While a manoeuvre on a command is active the modes follow it: ``nz_g`` turns altitude
hold off, ``p_dps`` turns heading and bank hold off (roll-rate command), ``phi_deg``
turns heading hold off and bank hold on, ``thrust_lbf`` turns the autothrottle off,
``alt_ft``/``psi_deg``/``vt_fps`` turn their holds on.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.flight.control import MODE_NAMES, PILOT_NAMES

KINDS = ("step", "doublet", "3211", "turn", "bank", "climb", "speed", "windup")
COMMANDS = ("nz_g", "p_dps", "phi_deg", "beta_deg", "alt_ft", "psi_deg", "vt_fps",
            "thrust_lbf")
#: mode flags forced while a manoeuvre on that command is active
MODE_OVERRIDES = {"nz_g": {"alt_hold": 0}, "p_dps": {"hdg_hold": 0, "bank_hold": 0},
                  "phi_deg": {"hdg_hold": 0, "bank_hold": 1}, "beta_deg": {},
                  "alt_ft": {"alt_hold": 1}, "psi_deg": {"hdg_hold": 1},
                  "vt_fps": {"autothrottle": 1}, "thrust_lbf": {"autothrottle": 0}}
#: largest absolute amplitude accepted per command (beyond, the aircraft leaves the data)
AMPLITUDE_LIMITS = {"nz_g": 6.0, "p_dps": 180.0, "phi_deg": 80.0, "beta_deg": 10.0,
                    "alt_ft": 20000.0, "psi_deg": 180.0, "vt_fps": 400.0,
                    "thrust_lbf": 15000.0}


@dataclass(frozen=True)
class Manoeuvre:
    """One pilot manoeuvre (see the module docstring)."""

    kind: str
    start_s: float = 5.0
    command: Optional[str] = None
    amplitude: float = 0.0
    width_s: float = 1.0
    duration_s: Optional[float] = None
    rate: Optional[float] = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InputError(f"unknown manoeuvre {self.kind!r}; choose one of {', '.join(KINDS)}")
        if not (np.isfinite(self.start_s) and self.start_s >= 0):
            raise InputError(f"manoeuvre start_s must be a non-negative time, got {self.start_s}")
        if not np.isfinite(self.amplitude):
            raise InputError("manoeuvre amplitude must be finite")
        if self.kind in ("step", "doublet", "3211"):
            if self.command not in COMMANDS:
                raise InputError(f"a {self.kind} needs a command, one of {', '.join(COMMANDS)}; "
                                 f"got {self.command!r}")
            if abs(self.amplitude) > AMPLITUDE_LIMITS[self.command]:
                raise InputError(f"{self.kind} amplitude {self.amplitude:g} on {self.command} "
                                 f"exceeds {AMPLITUDE_LIMITS[self.command]:g}")
        elif self.command is not None:
            raise InputError(f"a {self.kind} manoeuvre takes no command")
        if not (np.isfinite(self.width_s) and self.width_s > 0):
            raise InputError(f"manoeuvre width_s must be positive, got {self.width_s}")
        if self.duration_s is not None and not (np.isfinite(self.duration_s)
                                                and self.duration_s > 0):
            raise InputError(f"manoeuvre duration_s must be positive, got {self.duration_s}")
        if self.kind in ("bank", "windup") and self.duration_s is None:
            raise InputError(f"a {self.kind} manoeuvre needs duration_s")
        if self.kind == "windup" and not (1.0 < self.amplitude <= 6.0):
            raise InputError(f"a wind-up turn's final load factor (amplitude) must be within "
                             f"(1, 6] g, got {self.amplitude}")
        if self.kind == "bank" and abs(self.amplitude) > 80:
            raise InputError(f"bank amplitude must be within +-80 deg, got {self.amplitude}")
        if self.kind == "turn" and abs(self.amplitude) > 180:
            raise InputError(f"turn amplitude must be within +-180 deg, got {self.amplitude}")
        if self.rate is not None and not (np.isfinite(self.rate) and 0 < self.rate <= 500):
            raise InputError(f"climb rate must be within (0, 500] ft/s, got {self.rate}")

    def window(self, end_s: float) -> Tuple[float, float]:
        s = self.start_s
        if self.kind == "doublet":
            return s, s + 2 * self.width_s
        if self.kind == "3211":
            return s, s + 7 * self.width_s
        if self.duration_s is not None:
            return s, s + self.duration_s
        if self.kind == "climb":
            r = self.rate or 50.0
            return s, s + abs(self.amplitude) / r + min(CLIMB_BLEND_S, abs(self.amplitude) / r)
        return s, end_s


#: the climb profile's smooth entry and exit, s
CLIMB_BLEND_S = 8.0


def climb_profile(tau: np.ndarray, dh_ft: float, rate_fps: float) -> np.ndarray:
    """Vertical speed of a climb of ``dh_ft`` at ``rate_fps`` started at ``tau = 0``:
    raised-cosine entry and exit over :data:`CLIMB_BLEND_S` (shorter for small climbs),
    so the climb's area is exactly ``dh_ft``."""
    blend = min(CLIMB_BLEND_S, dh_ft / rate_fps)
    T = dh_ft / rate_fps + blend           # total duration (entry and exit each lose blend/2)
    tau = np.asarray(tau, float)
    up = 0.5 * (1 - np.cos(np.pi * np.clip(tau / blend, 0, 1)))
    down = 0.5 * (1 - np.cos(np.pi * np.clip((T - tau) / blend, 0, 1)))
    return rate_fps * np.where((tau >= 0) & (tau <= T), np.minimum(up, down), 0.0)


def pilot_script(manoeuvres: Sequence[Manoeuvre], t: np.ndarray, alt_ft: float,
                 psi_deg: float, vt_fps: float, base_modes: Sequence[float]
                 ) -> Tuple[np.ndarray, np.ndarray]:
    """Pilot commands ``(n, 9)`` and mode flags ``(n, 4)`` at the times ``t``."""
    t = np.asarray(t, float)
    n = t.size
    P = {k: np.zeros(n) for k in PILOT_NAMES}
    P["nz_g"][:] = 1.0
    P["alt_ft"][:] = alt_ft
    P["psi_deg"][:] = psi_deg
    P["vt_fps"][:] = vt_fps
    M = {k: np.full(n, float(v)) for k, v in zip(MODE_NAMES, base_modes)}
    end = float(t[-1]) + 1.0 if n else 0.0
    for m in manoeuvres:
        a, b = m.window(end)
        win = (t >= a - 1e-12) & (t < b - 1e-12)
        after = t >= a - 1e-12
        tau = t - a
        if m.kind in ("step", "doublet", "3211"):
            if m.kind == "step":
                sig = np.where(win, m.amplitude, 0.0)
            else:
                w = m.width_s
                edges = ([0, 1, 2] if m.kind == "doublet" else [0, 3, 5, 6, 7])
                sig = np.zeros(n)
                for j in range(len(edges) - 1):
                    on = (tau >= edges[j] * w - 1e-12) & (tau < edges[j + 1] * w - 1e-12)
                    sig[on] = m.amplitude * (1 if j % 2 == 0 else -1)
            P[m.command] += sig
            for k, v in MODE_OVERRIDES[m.command].items():
                M[k][win] = v
        elif m.kind == "turn":
            P["psi_deg"][after] += m.amplitude
            M["hdg_hold"][after] = 1.0
        elif m.kind == "bank":
            P["phi_deg"][win] = m.amplitude
            M["hdg_hold"][win] = 0.0
            M["bank_hold"][win] = 1.0
        elif m.kind == "climb":
            hdot = climb_profile(tau, abs(m.amplitude), m.rate or 50.0) * np.sign(m.amplitude)
            dh = np.concatenate([[0.0], np.cumsum(0.5 * (hdot[1:] + hdot[:-1]) * np.diff(t))])
            dh -= np.interp(a, t, dh) if n else 0.0
            P["alt_ft"][after] += dh[after]
            P["hdot_fps"] += hdot
            M["alt_hold"][after] = 1.0
        elif m.kind == "speed":
            P["vt_fps"][after] += m.amplitude
            M["autothrottle"][after] = 1.0
        elif m.kind == "windup":
            nz = 1.0 + (m.amplitude - 1.0) * np.clip(tau / m.duration_s, 0.0, 1.0)
            P["nz_g"][win] = nz[win]
            P["phi_deg"][win] = np.degrees(np.arccos(1.0 / nz[win]))
            for k, v in (("alt_hold", 0), ("hdg_hold", 0), ("bank_hold", 1)):
                M[k][win] = v
    pilot = np.column_stack([P[k] for k in PILOT_NAMES])
    modes = np.column_stack([M[k] for k in MODE_NAMES])
    return pilot, modes
