"""The benchmark's campaign: the scenario every run flies and the fault each run gets.

:func:`default_campaign` is the shipped default (``faultcast fdi benchmark`` without
``--scenario``): 30 s runs at 500 ft/s and 15,000 ft, closed loop (altitude, heading,
airspeed holds), moderate turbulence with a 25 kt wind, a pitch doublet (1 g, from 4 s)
and a roll doublet (30 deg/s, from 14 s), the default plant uncertainty (the true
aircraft is a mismatched F-16 drawn per run), the lo-fi designer's model; 3,700
fault-free runs (30.8 flight hours) and 750 faulted runs (150 per actuator failure kind,
whose time before onset adds about 3.1 fault-free hours): a design with no false alarm
in the about 33.9 hours has a one-sided 95% upper bound of 2.996 / 33.9 = 0.088 per hour,
under the 0.1 target (one alarm would need 47.4 hours).

A faulted run's fault is drawn from its own generator
(``run_rng(seed + FAULT_STREAM, index)``: the numbers do not depend on the workers, and
the range's own draws - uncertainty, turbulence, sensor errors from ``run_rng(seed,
index)`` - do not depend on the fault): kind (jam, runaway, float, loe, oscillatory in
turn, so each has the same count), surface (elevator, aileron, rudder, uniform), onset
(uniform in ``onset_s``) and size and sign:

* ``jam``: the surface runs to ``offset`` deg from its position at onset (where the FCS
  had it) at its rate limit and sticks (:class:`toolbox.flight.failures.ActuatorFailure`
  ``offset_deg``); ``|offset|`` uniform in ``jam_offset_deg`` (at least 2 deg and the
  designer's minimum detectable fault), sign +-1. Size: ``|offset|`` deg.
* ``runaway``: hard-over to the upper or lower limit (sign); size: the travel from the
  position at onset to that limit, deg (from the truth).
* ``float``: the surface goes to 0 deg; size: ``|position at onset|`` deg (from the truth;
  a float of a surface near 0 deg is no fault to speak of, and is left out of the targets'
  ">= 2 deg" subset).
* ``loe``: the remaining effectiveness uniform in ``loe_effectiveness``; size: 1 minus it.
* ``oscillatory``: added to the command, amplitude uniform in ``osc_amplitude_deg``,
  frequency in ``osc_frequency_hz``; size: the amplitude, deg.

A scenario file (``--scenario``) replaces the flight (condition, manoeuvres, turbulence,
aircraft, sensors, run length); its own failures are dropped, the drawn ones fly instead;
the fault-free runs are as many as give the default's 30.8 fault-free hours, the onsets
span the same fractions of the run.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.flight.failures import ACTUATOR_KINDS, SURFACES, ActuatorFailure

__all__ = ["BenchmarkCampaign", "FaultDraw", "default_range_config", "default_campaign",
           "campaign_from_scenario", "draw_fault", "FAULT_STREAM"]

#: added to the campaign seed for the faults' generators (a stream apart from the range's)
FAULT_STREAM = 1_000_003


def default_range_config():
    """The default benchmark flight (see the module docstring)."""
    from toolbox.flight.manoeuvres import Manoeuvre
    from toolbox.flight.range import RangeConfig
    from toolbox.flight.turbulence import Turbulence, Wind

    return RangeConfig(
        vt_fps=500.0, alt_ft=15000.0, heading_deg=0.0, duration_s=30.0, dt_s=0.01,
        manoeuvres=(Manoeuvre("doublet", 4.0, "nz_g", 1.0, width_s=1.0),
                    Manoeuvre("doublet", 14.0, "p_dps", 30.0, width_s=1.0)),
        turbulence=Turbulence(severity="moderate"), wind=Wind(speed_kt=25.0, from_deg=270.0),
        name="fdi benchmark (default)")


@dataclass(frozen=True)
class BenchmarkCampaign:
    """A benchmark campaign: the flight, how many runs, and the fault draws' ranges.

    Runs ``0 .. fault_free_runs - 1`` are fault free, the next ``faulted_runs`` carry one
    drawn actuator failure each.
    """

    rcfg: object = field(default_factory=default_range_config)
    fault_free_runs: int = 3700
    faulted_runs: int = 750
    seed: int = 0
    kinds: Tuple[str, ...] = ACTUATOR_KINDS
    surfaces: Tuple[str, ...] = SURFACES
    onset_s: Tuple[float, float] = (8.0, 22.0)
    jam_offset_deg: Tuple[float, float] = (2.0, 10.0)
    loe_effectiveness: Tuple[float, float] = (0.1, 0.7)
    osc_amplitude_deg: Tuple[float, float] = (1.0, 5.0)
    osc_frequency_hz: Tuple[float, float] = (0.5, 4.0)
    name: str = "default"
    #: fault-free flights of their own stream for the designs that calibrate
    #: (:func:`toolbox.fdi.benchmark.runner.calibration_flights`)
    calibration_runs: int = 420

    def __post_init__(self):
        if int(self.calibration_runs) != self.calibration_runs or self.calibration_runs < 1:
            raise InputError(f"calibration_runs must be a whole number >= 1, got "
                             f"{self.calibration_runs}")
        for k in ("fault_free_runs", "faulted_runs"):
            v = getattr(self, k)
            if int(v) != v or v < 0:
                raise InputError(f"{k} must be a whole number >= 0, got {v}")
        if self.runs < 1:
            raise InputError("a benchmark needs at least one run")
        if int(self.seed) != self.seed or self.seed < 0:
            raise InputError(f"seed must be a non-negative whole number, got {self.seed}")
        for k in self.kinds:
            if k not in ACTUATOR_KINDS:
                raise InputError(f"unknown failure kind {k!r}; choose from {', '.join(ACTUATOR_KINDS)}")
        for s in self.surfaces:
            if s not in SURFACES:
                raise InputError(f"unknown surface {s!r}; choose from {', '.join(SURFACES)}")
        if not self.kinds or not self.surfaces:
            raise InputError("a benchmark needs at least one failure kind and one surface")
        dur = float(self.rcfg.duration_s)
        lo, hi = self.onset_s
        if not (0 < lo <= hi < dur):
            raise InputError(f"onsets {lo:g}..{hi:g} s must lie inside the {dur:g} s runs")
        for k in ("jam_offset_deg", "loe_effectiveness", "osc_amplitude_deg", "osc_frequency_hz"):
            a, b = getattr(self, k)
            if not (np.isfinite(a) and np.isfinite(b) and 0 < a <= b):
                raise InputError(f"{k} must be a range 0 < low <= high, got {a}, {b}")
        if self.loe_effectiveness[1] >= 1:
            raise InputError("loe_effectiveness must stay below 1")

    @property
    def runs(self) -> int:
        return int(self.fault_free_runs + self.faulted_runs)

    def scaled(self, runs: int) -> "BenchmarkCampaign":
        """The campaign with ``runs`` runs in all, fault-free and faulted in the same
        proportion (at least one of each when ``runs >= 2``)."""
        if int(runs) != runs or runs < 1:
            raise InputError(f"runs must be a whole number >= 1, got {runs}")
        runs = int(runs)
        frac = self.faulted_runs / self.runs
        k = int(round(runs * frac))
        if runs >= 2:
            k = min(max(k, 1), runs - 1)
        return replace(self, faulted_runs=k, fault_free_runs=runs - k)


def default_campaign(seed: int = 0) -> BenchmarkCampaign:
    """The shipped default campaign (see the module docstring)."""
    return BenchmarkCampaign(seed=int(seed))


def campaign_from_scenario(path, seed: Optional[int] = None, **kw) -> BenchmarkCampaign:
    """A campaign flying a scenario file's flight (its failures dropped); the seed is the
    file's unless given. The onset range is scaled to the scenario's run length."""
    from toolbox.flight.scenario import load_scenario

    rcfg, file_seed = load_scenario(str(path))
    rcfg = replace(rcfg, actuator_failures=(), sensor_failures=())
    dur = float(rcfg.duration_s)
    if "onset_s" not in kw:
        kw["onset_s"] = (round(dur * 8 / 30, 6), round(dur * 22 / 30, 6))
    if "fault_free_runs" not in kw:
        kw["fault_free_runs"] = max(1, int(np.ceil(3700 * 30.0 / dur)))
    return BenchmarkCampaign(rcfg=rcfg, seed=int(file_seed if seed is None else seed),
                             name=str(rcfg.name), **kw)


@dataclass(frozen=True)
class FaultDraw:
    """One run's drawn fault (``kind`` None: a fault-free run)."""

    index: int
    kind: Optional[str] = None
    surface: Optional[str] = None
    onset_s: float = float("nan")
    sign: float = 0.0
    #: jam offset deg, loe remaining effectiveness, oscillation amplitude deg / frequency Hz
    parameter: float = float("nan")
    frequency_hz: float = float("nan")

    @property
    def faulty(self) -> bool:
        return self.kind is not None

    @property
    def label(self) -> Optional[str]:
        from toolbox.fdi.benchmark.design import fault_label

        return None if self.kind is None else fault_label(self.kind, self.surface)

    def failures(self):
        """``(actuator_failures, sensor_failures)`` for the range."""
        if self.kind is None:
            return ((), ())
        k, s, t = self.kind, (self.surface,), float(self.onset_s)
        if k == "jam":
            f = ActuatorFailure("jam", s, onset_s=t, offset_deg=float(self.sign * self.parameter))
        elif k == "runaway":
            f = ActuatorFailure("runaway", s, onset_s=t, direction=float(self.sign))
        elif k == "float":
            f = ActuatorFailure("float", s, onset_s=t)
        elif k == "loe":
            f = ActuatorFailure("loe", s, onset_s=t, effectiveness=float(self.parameter))
        else:
            f = ActuatorFailure("oscillatory", s, onset_s=t, amplitude_deg=float(self.parameter),
                                frequency_hz=float(self.frequency_hz))
        return ((f,), ())


def draw_fault(campaign: BenchmarkCampaign, index: int) -> FaultDraw:
    """The fault of run ``index`` (see the module docstring)."""
    from toolbox.parallel import run_rng

    index = int(index)
    if index < campaign.fault_free_runs:
        return FaultDraw(index)
    j = index - campaign.fault_free_runs
    rng = run_rng(int(campaign.seed) + FAULT_STREAM, index)
    kind = campaign.kinds[j % len(campaign.kinds)]
    # every draw is made for every kind, so streams stay aligned
    surface = campaign.surfaces[int(rng.integers(len(campaign.surfaces)))]
    onset = float(rng.uniform(*campaign.onset_s))
    sign = 1.0 if rng.uniform() < 0.5 else -1.0
    u_jam = rng.uniform(*campaign.jam_offset_deg)
    u_loe = rng.uniform(*campaign.loe_effectiveness)
    u_amp = rng.uniform(*campaign.osc_amplitude_deg)
    u_frq = rng.uniform(*campaign.osc_frequency_hz)
    onset = round(onset / campaign.rcfg.dt_s) * campaign.rcfg.dt_s
    par = {"jam": u_jam, "loe": u_loe, "oscillatory": u_amp}.get(kind, float("nan"))
    return FaultDraw(index, kind, surface, float(onset), sign, float(par),
                     float(u_frq) if kind == "oscillatory" else float("nan"))
