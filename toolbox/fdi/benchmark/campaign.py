"""The benchmark's campaign: the scenario every run flies and the fault each run gets.

:func:`default_campaign` is the shipped default (``faultcast fdi benchmark`` without
``--scenario``): 30 s runs at 500 ft/s and 15,000 ft, closed loop (altitude, heading,
airspeed holds), moderate turbulence with a 25 kt wind, a pitch doublet (1 g, from 4 s)
and a roll doublet (30 deg/s, from 14 s), the default plant uncertainty (the true
aircraft is a mismatched F-16 drawn per run, with its own actuator and sensor units:
:mod:`toolbox.flight.actuators`, :mod:`toolbox.flight.sensors`), the lo-fi designer's
model; 3,700 fault-free runs (30.8 flight hours), 750 runs with an actuator failure (150
per kind) and 430 with a sensor failure (10 per sensor and kind, below), whose time
before onset adds about 4.9 fault-free hours: a design with no false alarm in the about
35.7 hours has a one-sided 95% upper bound of 2.996 / 35.7 = 0.084 per hour, under the
0.1 target (one alarm would need 47.4 hours).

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

A sensor-faulted run's (signal, kind) takes its turn in :data:`SENSOR_FAULTS` (43 pairs,
so each has the same count); onset as above; size uniform in the pair's range
(:data:`SENSOR_SIZES`, display units), sign +-1 where it has one:

=========================  ============================  ==================  ===========
sensors                    kinds                         bias (drift /s)     MDF
=========================  ============================  ==================  ===========
rate gyros p, q, r         bias, drift, stuck, noise,    0.5..2 deg/s        0.16 deg/s
                           scale                         (0.1..0.5 deg/s/s)
alpha, beta vanes          stuck (frozen), bias, drift   1.2..4 deg          0.53 deg
                                                         (0.16..0.4 deg/s)
vt, alt (air data)         drift, stuck                  vt 1.5..4 ft/s/s,   5.2 ft/s,
                                                         alt 8..20 ft/s      26 ft
nx, ny, nz accelerometers  bias, drift, stuck            0.06..0.25 g        0.026 g
                                                         (0.01..0.05 g/s)
surface positions          bias, drift, stuck            0.6..2 deg          0.26-0.29 deg
                                                         (0.1..0.5 deg/s)
=========================  ============================  ==================  ===========

``noise``: the noise sd times 5..20; ``scale``: the gyro's gain 1 +- (0.2..0.5). The
MDF column is the minimum detectable step (bias) fault of ``faultcast fdi analyse
--range-sensors --sensors p,q,r,phi,theta,psi,alpha,beta,vt,alt,nx,ny,nz,elevator_pos,
aileron_pos,rudder_pos --false-alarms-per-hour 0.01`` (the designer's linearisation at
the campaign's trim, the sensors' stated noise, pd 0.99; the range's biases, turbulence
and mismatch make real detection harder): every bias range starts at more than twice
it, every drift passes twice it within 7 s of its onset (the gyros' within 3.2 s, the
accelerometers' and surface positions' within 5.3 s).
Sizes: ``|bias|``, ``|drift|`` per second, the noise factor, ``|gain - 1|``; a stuck
sensor's size is how far the true signal moves from the frozen value after the onset
(from the truth, display units).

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
from toolbox.flight.failures import (ACTUATOR_KINDS, SENSOR_KINDS, SURFACES, ActuatorFailure,
                                     SensorFailure)

__all__ = ["BenchmarkCampaign", "FaultDraw", "default_range_config", "default_campaign",
           "campaign_from_scenario", "draw_fault", "FAULT_STREAM", "SENSOR_FAULTS",
           "SENSOR_SIZES", "campaign_variant", "TRUTHS"]

#: the true aircraft a campaign variant may fly
TRUTHS = ("lofi", "hifi")

#: added to the campaign seed for the faults' generators (a stream apart from the range's)
FAULT_STREAM = 1_000_003

_GYROS, _VANES, _ACC, _POS = ("p", "q", "r"), ("alpha", "beta"), ("nx", "ny", "nz"), \
    ("elevator", "aileron", "rudder")
#: the default campaign's sensor failures: (measured signal, kind)
SENSOR_FAULTS = tuple(
    [(s, k) for s in _GYROS for k in ("bias", "drift", "stuck", "noise", "scale")]
    + [(s, k) for s in _VANES for k in ("stuck", "bias", "drift")]
    + [(s, k) for s in ("vt", "alt") for k in ("drift", "stuck")]
    + [(s, k) for s in _ACC for k in ("bias", "drift", "stuck")]
    + [(s, k) for s in _POS for k in ("bias", "drift", "stuck")])
#: size ranges (display units; drift per second, noise a factor, scale the gain minus 1, in absolute value)
SENSOR_SIZES = {
    **{(s, "bias"): (0.5, 2.0) for s in _GYROS}, **{(s, "drift"): (0.1, 0.5) for s in _GYROS},
    **{(s, "noise"): (5.0, 20.0) for s in _GYROS}, **{(s, "scale"): (0.2, 0.5) for s in _GYROS},
    **{(s, "bias"): (1.2, 4.0) for s in _VANES}, **{(s, "drift"): (0.16, 0.4) for s in _VANES},
    ("vt", "drift"): (1.5, 4.0), ("alt", "drift"): (8.0, 20.0),
    **{(s, "bias"): (0.06, 0.25) for s in _ACC}, **{(s, "drift"): (0.01, 0.05) for s in _ACC},
    **{(s, "bias"): (0.6, 2.0) for s in _POS}, **{(s, "drift"): (0.1, 0.5) for s in _POS}}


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
    drawn actuator failure each, the next ``sensor_faulted_runs`` one drawn sensor
    failure each (of ``sensor_faults``, sizes in ``sensor_sizes``).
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
    calibration_runs: int = 1260
    sensor_faulted_runs: int = 430
    sensor_faults: Tuple[Tuple[str, str], ...] = SENSOR_FAULTS
    sensor_sizes: Tuple[Tuple[Tuple[str, str], Tuple[float, float]], ...] = tuple(
        SENSOR_SIZES.items())

    def __post_init__(self):
        if int(self.calibration_runs) != self.calibration_runs or self.calibration_runs < 1:
            raise InputError(f"calibration_runs must be a whole number >= 1, got "
                             f"{self.calibration_runs}")
        from toolbox.flight.control import MEAS_NAMES

        for k in ("fault_free_runs", "faulted_runs", "sensor_faulted_runs"):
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
        if self.sensor_faulted_runs and not self.sensor_faults:
            raise InputError("sensor-faulted runs need at least one (signal, kind)")
        sizes = dict(self.sensor_sizes)
        for sig, kind in self.sensor_faults:
            if sig not in MEAS_NAMES:
                raise InputError(f"unknown measured signal {sig!r}; choose from {', '.join(MEAS_NAMES)}")
            if kind not in SENSOR_KINDS:
                raise InputError(f"unknown sensor failure {kind!r}; choose from {', '.join(SENSOR_KINDS)}")
            if kind != "stuck":
                lo, hi = sizes.get((sig, kind), (np.nan, np.nan))
                if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
                    raise InputError(f"sensor failure {sig}:{kind} needs a size range "
                                     f"0 < low <= high, got {lo}, {hi}")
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
        return int(self.fault_free_runs + self.faulted_runs + self.sensor_faulted_runs)

    def scaled(self, runs: int) -> "BenchmarkCampaign":
        """The campaign with ``runs`` runs in all, fault-free, actuator-faulted and
        sensor-faulted in the same proportions (largest remainders; at least one of each
        group the campaign has when ``runs`` allows)."""
        if int(runs) != runs or runs < 1:
            raise InputError(f"runs must be a whole number >= 1, got {runs}")
        runs = int(runs)
        parts = np.array([self.fault_free_runs, self.faulted_runs, self.sensor_faulted_runs],
                         float)
        share = parts / parts.sum() * runs
        k = np.floor(share).astype(int)
        for i in np.argsort(-(share - k), kind="stable")[:runs - int(k.sum())]:
            k[i] += 1
        # every group the campaign has keeps at least one run, taken from the largest
        for i in np.flatnonzero((parts > 0) & (k == 0)):
            j = int(np.argmax(k))
            if k[j] > 1:
                k[j] -= 1
                k[i] += 1
        return replace(self, fault_free_runs=int(k[0]), faulted_runs=int(k[1]),
                       sensor_faulted_runs=int(k[2]))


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


def campaign_variant(campaign: BenchmarkCampaign, turbulence: Optional[str] = None,
                     truth: Optional[str] = None) -> BenchmarkCampaign:
    """The campaign in another turbulence (``light``, ``moderate``, ``severe``: the
    Dryden law's intensity at that level, the stated level the designs are told) and/or
    with another true aircraft (``hifi``: the hi-fi F-16 with its dynamic leading-edge
    flap flown, the designer's model and FCS unchanged). Everything else - runs, seeds,
    faults - is the campaign's; designs that calibrate do so on fault-free flights of the
    variant (:func:`toolbox.fdi.benchmark.runner.calibration_flights`)."""
    from toolbox.flight.turbulence import Turbulence

    rcfg, tags = campaign.rcfg, []
    if turbulence is not None:
        if turbulence not in ("light", "moderate", "severe"):
            raise InputError(f"unknown turbulence {turbulence!r}; choose light, moderate or severe")
        rcfg = replace(rcfg, turbulence=Turbulence(severity=turbulence))
        tags.append(f"{turbulence} turbulence")
    if truth is not None:
        if truth not in TRUTHS:
            raise InputError(f"unknown truth {truth!r}; choose {' or '.join(TRUTHS)}")
        if truth != rcfg.aero:
            from toolbox.flight.range import aircraft_model

            aircraft_model(truth)           # this build has it, or a one-line InputError
        rcfg = replace(rcfg, aero=truth, lef="dynamic")
        tags.append(f"{truth} truth")
    if not tags:
        return campaign
    return replace(campaign, rcfg=replace(rcfg, name=f"{rcfg.name} ({', '.join(tags)})"),
                   name=f"{campaign.name} ({', '.join(tags)})")


@dataclass(frozen=True)
class FaultDraw:
    """One run's drawn fault (``kind`` None: a fault-free run); a sensor failure
    (``sensor``) names its measured signal in ``surface``."""

    index: int
    kind: Optional[str] = None
    surface: Optional[str] = None
    onset_s: float = float("nan")
    sign: float = 0.0
    #: jam offset deg, loe remaining effectiveness, oscillation amplitude deg / frequency Hz
    parameter: float = float("nan")
    frequency_hz: float = float("nan")
    sensor: bool = False

    @property
    def faulty(self) -> bool:
        return self.kind is not None

    @property
    def label(self) -> Optional[str]:
        from toolbox.fdi.benchmark.design import fault_label

        return None if self.kind is None else fault_label(self.kind, self.surface, self.sensor)

    def failures(self):
        """``(actuator_failures, sensor_failures)`` for the range."""
        if self.kind is None:
            return ((), ())
        if self.sensor:
            size = {"stuck": 0.0, "noise": self.parameter,
                    "scale": 1.0 + self.sign * self.parameter}.get(self.kind,
                                                                   self.sign * self.parameter)
            return ((), (SensorFailure(self.kind, self.surface, onset_s=float(self.onset_s),
                                       size=float(size)),))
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
    if not 0 <= index < campaign.runs:
        raise InputError(f"run {index} is not in the campaign's {campaign.runs} runs")
    j = index - campaign.fault_free_runs
    rng = run_rng(int(campaign.seed) + FAULT_STREAM, index)
    if j >= campaign.faulted_runs:
        return _draw_sensor_fault(campaign, index, j - campaign.faulted_runs, rng)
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


def _draw_sensor_fault(campaign: BenchmarkCampaign, index: int, j: int, rng) -> FaultDraw:
    """A sensor-faulted run's draw (see the module docstring): every draw made for every
    pair, so streams stay aligned."""
    signal, kind = campaign.sensor_faults[j % len(campaign.sensor_faults)]
    onset = float(rng.uniform(*campaign.onset_s))
    sign = 1.0 if rng.uniform() < 0.5 else -1.0
    u = float(rng.uniform())
    lo, hi = dict(campaign.sensor_sizes).get((signal, kind), (np.nan, np.nan))
    par = float("nan") if kind == "stuck" else float(lo + u * (hi - lo))
    onset = round(onset / campaign.rcfg.dt_s) * campaign.rcfg.dt_s
    return FaultDraw(index, kind, signal, float(onset), 0.0 if kind in ("stuck", "noise") else sign,
                     par, float("nan"), sensor=True)
