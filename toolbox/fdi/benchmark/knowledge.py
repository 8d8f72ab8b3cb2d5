"""What an FDI design may know: the designer's knowledge, and fault-free flights for
calibration.

A design works from the specification of the aircraft it monitors, never from the
particular aircraft a run flies. :class:`DesignerKnowledge` is that specification: the
flight condition and run length, the designer's model (``design_aero``), the flight
control system's own configuration (its modes, manoeuvres and design points), the
nominal actuators with their stated tolerances (:class:`ActuatorSpec`), the nominal
sensors (the :class:`~toolbox.flight.sensors.SensorSuite` specification), the stated
turbulence level and mean wind and the stated bounds of the aircraft's uncertainty.
:meth:`DesignerKnowledge.from_range` is the one bridge from a range configuration, and
it copies the nominal specification only: a run's draws (its aircraft, actuators,
sensor errors, gusts), its failures and the simulator's internals stay with the range.

A design handed anything else - a :class:`~toolbox.flight.range.RangeConfig`, a truth
dictionary - refuses it with :class:`TruthLeakError` (the benchmark's
:class:`~toolbox.fdi.benchmark.design.Design` checks every ``prepare`` and every batch).

:class:`FaultFreeFlights` carries the flights a design may calibrate on. It is built
only by :meth:`FaultFreeFlights.from_labelled`, which reads every run's label and
refuses the set (:class:`CalibrationError`, naming the first faulted run) unless every
run is fault free.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Optional, Sequence, Tuple

import numpy as np

from toolbox.errors import InputError

__all__ = ["ActuatorSpec", "ModelCorrection", "DesignerKnowledge", "TruthLeakError", "CalibrationError",
           "FaultFreeFlights", "check_knowledge", "SURFACES"]

SURFACES = ("elevator", "aileron", "rudder")


class TruthLeakError(InputError):
    """A design was handed something other than the designer's knowledge (the range's
    configuration, a run's truth, ...)."""


class CalibrationError(InputError):
    """A calibration set holds a run that is not fault free (or is no calibration set)."""


def check_knowledge(obj, what: str = "a design") -> "DesignerKnowledge":
    """``obj`` if it is a :class:`DesignerKnowledge`, else :class:`TruthLeakError`."""
    if not isinstance(obj, DesignerKnowledge):
        raise TruthLeakError(
            f"{what} takes the designer's knowledge (toolbox.fdi.benchmark.knowledge.DesignerKnowledge, "
            f"e.g. DesignerKnowledge.from_range(rcfg)), not a {type(obj).__name__}: a design "
            "never sees the range's configuration, a run's draws or its truth")
    return obj


@dataclass(frozen=True)
class ActuatorSpec:
    """One surface's actuator as specified: the nominal first-order law (bandwidth, rate
    limit, travel) and the stated tolerances a built unit stays within (see
    :mod:`toolbox.flight.actuators`).

    Attributes
    ----------
    surface : str
    bandwidth_rad_s, rate_limit_dps, min_deg, max_deg : float
        The nominal law.
    bandwidth_tolerance, rate_limit_tolerance : float
        A unit's bandwidth and rate limit lie within ``nominal * (1 +- tolerance)``.
    load_position_loss, load_rate_loss, qbar_ref_psf : float
        The load effect's bounds: at dynamic pressure ``qbar``, the surface settles at
        no less than ``command / (1 + load_position_loss * qbar / qbar_ref_psf)``, and
        its rate limit falls by at most ``load_rate_loss * qbar / qbar_ref_psf *
        |deflection| / max_deg``.
    """

    surface: str
    bandwidth_rad_s: float
    rate_limit_dps: float
    min_deg: float
    max_deg: float
    bandwidth_tolerance: float = 0.15
    rate_limit_tolerance: float = 0.10
    load_position_loss: float = 0.10
    load_rate_loss: float = 0.30
    qbar_ref_psf: float = 1000.0

    def __post_init__(self):
        if self.surface not in SURFACES:
            raise InputError(f"unknown surface {self.surface!r}; choose from {', '.join(SURFACES)}")
        for k in ("bandwidth_rad_s", "rate_limit_dps", "qbar_ref_psf"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"actuator {k} must be positive, got {v}")
        if not (self.min_deg < self.max_deg):
            raise InputError(f"actuator travel {self.min_deg}..{self.max_deg} deg is empty")
        for k in ("bandwidth_tolerance", "rate_limit_tolerance", "load_position_loss",
                  "load_rate_loss"):
            v = getattr(self, k)
            if not (np.isfinite(v) and 0 <= v <= 1):
                raise InputError(f"actuator {k} must be within 0..1, got {v}")


@dataclass(frozen=True)
class ModelCorrection:
    """A linear model of the aircraft identified from fault-free flights (commands and
    motion-sensor responses), replacing the designer's linearisation about its trim.

    Knowledge learned from fault-free data only (:mod:`toolbox.flightlog.identify`), in
    the model's units (rad, rad/s, ft/s, g; thrust lbf, surfaces deg). Matrices are
    tuples of rows (so the knowledge stays comparable and hashable).

    Attributes
    ----------
    states : tuple of str
        The aircraft states, in the order of ``x_trim`` and of ``A``'s rows and columns.
    inputs : tuple of str
        The inputs (thrust, elevator, aileron, rudder), ``u_trim`` and ``B``'s columns.
    outputs : tuple of str
        The measured outputs whose rows are identified (``C``, ``D``, ``y_trim``).
    x_trim, u_trim, y_trim : tuple of float
        The trim: states, actuator positions and those outputs.
    A, B, C, D : tuple of tuples
        ``dx/dt = A (x - x_trim) + B (u - u_trim)``, ``y = y_trim + C (x - x_trim) + D (u
        - u_trim)``.
    rate_noise : tuple of float
        Per state, the intensity (power spectral density, model units^2 per s) of a
        white disturbance on its derivative that the identified model leaves unexplained
        (e.g. the turbulence's rotary part); empty: none.
    output_noise : tuple of float
        Per output, the standard deviation (model units) of what the identified model
        leaves unexplained in that measurement, beyond the sensor's noise; empty: none.
    source : str
        What it was identified from (for the record).
    """

    states: Tuple[str, ...]
    inputs: Tuple[str, ...]
    outputs: Tuple[str, ...]
    x_trim: Tuple[float, ...]
    u_trim: Tuple[float, ...]
    y_trim: Tuple[float, ...]
    A: Tuple[Tuple[float, ...], ...]
    B: Tuple[Tuple[float, ...], ...]
    C: Tuple[Tuple[float, ...], ...]
    D: Tuple[Tuple[float, ...], ...]
    rate_noise: Tuple[float, ...] = ()
    output_noise: Tuple[float, ...] = ()
    source: str = ""

    def __post_init__(self):
        ns, nu, no = len(self.states), len(self.inputs), len(self.outputs)
        shapes = {"x_trim": (ns,), "u_trim": (nu,), "y_trim": (no,), "A": (ns, ns),
                  "B": (ns, nu), "C": (no, ns), "D": (no, nu)}
        if len(self.rate_noise):
            shapes["rate_noise"] = (ns,)
        if len(self.output_noise):
            shapes["output_noise"] = (no,)
        for k, shape in shapes.items():
            a = np.asarray(getattr(self, k), float)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise InputError(f"ModelCorrection.{k} must be {shape} finite numbers, got "
                                 f"shape {a.shape}")
        if len(self.rate_noise) and min(self.rate_noise) < 0:
            raise InputError("ModelCorrection.rate_noise must be >= 0")

    def matrix(self, name: str) -> np.ndarray:
        """``A``, ``B``, ``C``, ``D``, ``x_trim``, ``u_trim`` or ``y_trim`` as an array."""
        return np.asarray(getattr(self, name), float)


@dataclass(frozen=True)
class DesignerKnowledge:
    """Everything a design may know (see the module docstring). Units in the names.

    Attributes
    ----------
    vt_fps, alt_ft, heading_deg : float
        The flight condition the runs start trimmed at.
    dt_s, duration_s : float
        The record's step and a run's length.
    design_aero : str
        The designer's aerodynamic model (``lofi``/``hifi``).
    modes, manoeuvres, design_points
        The flight control system's own configuration: its base modes, the pilot's
        manoeuvres it flies and the design points of its gain schedule.
    actuators : tuple of (surface, ActuatorSpec)
        The nominal actuators and their tolerances (:meth:`actuator`).
    sensors : SensorSuite
        The sensors' specification (noise, bias, rate, delay and their stated
        tolerances; not a run's draws).
    turbulence_severity : str
        The stated turbulence level (``none``, ``light``, ``moderate``, ``severe``);
        ``turbulence_sigma_fps`` / ``turbulence_scale_ft`` when the scenario states the
        intensity or scale length itself (else None: the Dryden law's at the altitude).
    wind_kt, wind_from_deg : float
        The stated mean wind.
    uncertainty_half_widths : tuple of (name, float)
        The stated bounds of the aircraft's uncertainty (uniform half-widths about
        nominal, :data:`toolbox.flight.range.DEFAULT_UNCERTAINTY`); empty when the
        aircraft flown is stated to be the nominal one.
    model_correction : ModelCorrection or None
        A linear model identified from fault-free flights of the aircraft flown
        (:mod:`toolbox.flightlog.identify`), for the designs that use one in place of the
        designer's linearisation; None: the designer's model alone.
    """

    vt_fps: float = 500.0
    alt_ft: float = 15000.0
    heading_deg: float = 0.0
    dt_s: float = 0.01
    duration_s: float = 30.0
    design_aero: str = "lofi"
    modes: Tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    manoeuvres: Tuple[object, ...] = ()
    design_points: Tuple[Tuple[float, float], ...] = ()
    actuators: Tuple[Tuple[str, ActuatorSpec], ...] = ()
    sensors: object = None
    turbulence_severity: str = "none"
    turbulence_sigma_fps: Optional[float] = None
    turbulence_scale_ft: Optional[float] = None
    wind_kt: float = 0.0
    wind_from_deg: float = 0.0
    uncertainty_half_widths: Tuple[Tuple[str, float], ...] = ()
    model_correction: Optional[ModelCorrection] = None

    def __post_init__(self):
        from toolbox.flight.sensors import SensorSuite

        if not isinstance(self.sensors, SensorSuite):
            raise InputError("DesignerKnowledge.sensors must be a SensorSuite specification")
        names = [n for n, _ in self.actuators]
        if sorted(names) != sorted(SURFACES):
            raise InputError("DesignerKnowledge.actuators needs one ActuatorSpec per surface "
                             f"({', '.join(SURFACES)})")
        for n, a in self.actuators:
            if not isinstance(a, ActuatorSpec) or a.surface != n:
                raise InputError(f"DesignerKnowledge.actuators: {n!r} needs its ActuatorSpec")
        if self.model_correction is not None and not isinstance(self.model_correction,
                                                                ModelCorrection):
            raise InputError("DesignerKnowledge.model_correction must be a ModelCorrection")

    @property
    def steps(self) -> int:
        """Simulation steps per run."""
        return int(round(self.duration_s / self.dt_s))

    def actuator(self, surface: str) -> ActuatorSpec:
        """The specification of one surface's actuator."""
        d = dict(self.actuators)
        if surface not in d:
            raise InputError(f"unknown surface {surface!r}; choose from {', '.join(SURFACES)}")
        return d[surface]

    @classmethod
    def from_range(cls, rcfg) -> "DesignerKnowledge":
        """The designer's knowledge of a range configuration: its nominal specification
        only (no failure, no draw, no true aerodynamics)."""
        from toolbox.flight.actuators import ActuatorRange
        from toolbox.flight.range import RangeConfig, aircraft_model
        from toolbox.flight.sensors import SensorSuite

        if not isinstance(rcfg, RangeConfig):
            raise InputError(f"DesignerKnowledge.from_range takes a RangeConfig, not a "
                             f"{type(rcfg).__name__}")
        tol = getattr(rcfg, "actuators", None)
        tol = tol if isinstance(tol, ActuatorRange) else ActuatorRange()
        if not tol.enabled:        # the range states its actuators are the nominal law
            tol = ActuatorRange(0.0, 0.0, 0.0, 0.0, tol.qbar_ref_psf, enabled=False)
        channels = aircraft_model(rcfg.design_aero).channels
        acts = tuple((s, ActuatorSpec(s, float(c.gain_per_s), float(c.rate_limit),
                                      float(c.min_pos), float(c.max_pos),
                                      tol.bandwidth_tolerance, tol.rate_limit_tolerance,
                                      tol.load_position_loss, tol.load_rate_loss,
                                      tol.qbar_ref_psf))
                     for s, c in zip(SURFACES, channels[1:4]))
        sensors = SensorSuite(tuple(rcfg.sensors.specs))       # the specification, copied
        unc = rcfg.uncertainty
        hw = tuple((str(k), float(v)) for k, v in unc.half_widths) if unc.enabled else ()
        turb = rcfg.turbulence
        return cls(vt_fps=float(rcfg.vt_fps), alt_ft=float(rcfg.alt_ft),
                   heading_deg=float(rcfg.heading_deg), dt_s=float(rcfg.dt_s),
                   duration_s=float(rcfg.duration_s), design_aero=str(rcfg.design_aero),
                   modes=tuple(float(m) for m in rcfg.modes),
                   manoeuvres=tuple(rcfg.manoeuvres),
                   design_points=tuple(tuple(map(float, p)) for p in rcfg.design_points),
                   actuators=acts, sensors=sensors,
                   turbulence_severity=str(turb.severity),
                   turbulence_sigma_fps=None if turb.sigma_fps is None else float(turb.sigma_fps),
                   turbulence_scale_ft=None if turb.scale_ft is None else float(turb.scale_ft),
                   wind_kt=float(rcfg.wind.speed_kt), wind_from_deg=float(rcfg.wind.from_deg),
                   uncertainty_half_widths=hw)


_TOKEN = object()


class FaultFreeFlights:
    """Fault-free flights a design calibrates on (see the module docstring): the
    :class:`~toolbox.fdi.benchmark.design.RunBatch` es, all of one designer's knowledge.

    Build with :meth:`from_labelled` only.
    """

    def __init__(self, batches, _token=None):
        if _token is not _TOKEN:
            raise CalibrationError("FaultFreeFlights are built by FaultFreeFlights.from_labelled"
                                   "(batches, labels), which checks every run is fault free")
        self._batches = tuple(batches)

    @classmethod
    def from_labelled(cls, batches, labels) -> "FaultFreeFlights":
        """The flights of ``batches`` (RunBatch es) after checking their labels.

        ``labels``: one fault label per run (None or ``""`` for a fault-free run), either
        flat over the batches' runs in order or one sequence per batch. Raises
        :class:`CalibrationError` naming the first run whose label is a fault, when the
        labels do not match the runs, or when the batches disagree on the knowledge.
        """
        from toolbox.fdi.benchmark.design import RunBatch

        if isinstance(batches, RunBatch):
            batches = [batches]
        batches = list(batches)
        if not batches:
            raise CalibrationError("a calibration needs at least one fault-free flight")
        for b in batches:
            if not isinstance(b, RunBatch):
                raise CalibrationError(f"calibration flights are RunBatch es, not a "
                                       f"{type(b).__name__}")
        runs = [b.runs for b in batches]
        labels = list(labels)
        if len(labels) == len(batches) and all(
                not isinstance(x, str) and x is not None and hasattr(x, "__len__")
                for x in labels):
            nested = [list(x) for x in labels]
            if [len(x) for x in nested] != runs:
                raise CalibrationError(f"the labels ({[len(x) for x in nested]} per batch) "
                                       f"do not match the runs ({runs} per batch)")
            flat = [x for part in nested for x in part]
        else:
            flat = labels
        if len(flat) != sum(runs):
            raise CalibrationError(f"{len(flat)} labels for {sum(runs)} calibration runs")
        k = 0
        for bi, b in enumerate(batches):
            for i in range(b.runs):
                lab = flat[k]
                if lab is not None and lab != "":
                    raise CalibrationError(f"calibration run {k} (batch {bi}, run {i}) is "
                                           f"labelled {lab!r}: a design calibrates on "
                                           "fault-free flights only")
                k += 1
        kn = batches[0].knowledge
        if any(b.knowledge != kn for b in batches[1:]):
            raise CalibrationError("calibration flights of different designer's knowledge")
        return cls(batches, _token=_TOKEN)

    @property
    def batches(self) -> Tuple[object, ...]:
        return self._batches

    def __iter__(self) -> Iterator[object]:
        return iter(self._batches)

    def __len__(self) -> int:
        return len(self._batches)

    @property
    def knowledge(self) -> DesignerKnowledge:
        return self._batches[0].knowledge

    @property
    def runs(self) -> int:
        return int(sum(b.runs for b in self._batches))

    @property
    def flight_hours(self) -> float:
        """The recorded (valid) flight time, hours."""
        dt = float(self.knowledge.dt_s)
        return float(sum(np.asarray(b.valid_steps).sum() for b in self._batches)) * dt / 3600.0
