"""The contract between the FDI benchmark and the designs it scores.

A design is built for a false-alarm budget (alarms per fault-free flight hour), prepared
once from the designer's knowledge (:meth:`Design.prepare` with a
:class:`~toolbox.fdi.benchmark.knowledge.DesignerKnowledge`: the nominal specification of the
aircraft, actuators, sensors and flight; filters, thresholds, hypothesis banks built
here, never per run), calibrated if it says so (:attr:`Design.needs_calibration`,
:meth:`Design.calibrate` on :class:`~toolbox.fdi.benchmark.knowledge.FaultFreeFlights` only) and
then diagnoses batches of range runs (:meth:`Design.diagnose`). It sees only what the
aircraft's computers see - the sensors' outputs and the flight control system's own
commands - never the truth nor a run's draws; the benchmark keeps those and scores the
verdicts. Handed anything but the designer's knowledge, a design refuses it
(:class:`~toolbox.fdi.benchmark.knowledge.TruthLeakError`).

A run that leaves the aerodynamic data (or the flight envelope) ends there: its
measurements and commands are NaN from ``valid_steps[i]`` on (no simulator's held
record reaches a design).

Fault labels (:func:`fault_label`): ``"<surface>:<kind>"`` for actuator failures
(surfaces ``elevator``, ``aileron``, ``rudder``; kinds ``jam``, ``runaway``, ``float``,
``loe``, ``oscillatory``) and ``"sensor:<signal>:<kind>"`` for sensor failures (kinds
``bias``, ``drift``, ``stuck``, ``noise``, ``scale``). A verdict's ``estimate`` is the chosen
hypothesis's parameter in the unit its label implies: jam and float positions in deg,
loss-of-effectiveness as the remaining effectiveness (0..1), a runaway's direction
(+1 / -1), an oscillation's amplitude in deg, a sensor bias in display units.
"""
from __future__ import annotations

import functools
import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.fdi.benchmark.knowledge import (CalibrationError, DesignerKnowledge, FaultFreeFlights,
                                   TruthLeakError, check_knowledge)

__all__ = ["RunBatch", "Verdict", "Design", "DESIGNS", "make_design", "register_design",
           "unregister_design", "fault_label",
           "DesignerKnowledge", "FaultFreeFlights", "TruthLeakError", "CalibrationError",
           "SURFACE_SENSORS"]

#: the surface-position sensors in the analysis' names (:mod:`toolbox.fdi.analysis.diagnosability`)
SURFACE_SENSORS = ("elevator_pos", "aileron_pos", "rudder_pos")


def fault_label(kind: str, where: str, sensor: bool = False) -> str:
    """The label of an actuator failure (``where`` a surface) or a sensor failure
    (``where`` a measured signal, ``sensor=True``)."""
    return f"sensor:{where}:{kind}" if sensor else f"{where}:{kind}"


@dataclass(frozen=True, eq=False)
class RunBatch:
    """What a design sees of a batch of range runs.

    Attributes
    ----------
    knowledge : DesignerKnowledge
        The designer's knowledge of the benchmark's flight (the same for every run of
        the batch): flight condition, ``dt_s``, the FCS's modes and manoeuvres, the
        nominal actuators and sensors.
    measurements : ndarray (runs, n_steps, 16)
        The held sensor outputs in :data:`toolbox.flight.control.MEAS_NAMES` order and
        model units (rad, rad/s, ft/s, ft, g; surface positions in deg), NaN for a
        signal a source does not have and from ``valid_steps[i]`` on.
    commands : ndarray (runs, n_steps, 4)
        The FCS's commands: thrust lbf, elevator, aileron, rudder deg (NaN from
        ``valid_steps[i]`` on).
    time_s : ndarray (n_steps,)
    valid_steps : ndarray (runs,) of int
        Steps recorded per run: ``n_steps`` unless the run left the aerodynamic data or
        the envelope, where it is cut.
    """

    knowledge: DesignerKnowledge
    measurements: np.ndarray
    commands: np.ndarray
    time_s: np.ndarray
    valid_steps: Optional[np.ndarray] = None

    def __post_init__(self):
        check_knowledge(self.knowledge, "a RunBatch")
        M = np.asarray(self.measurements)
        if M.ndim != 3:
            raise InputError(f"measurements must be (runs, steps, signals), got shape {M.shape}")
        v = (np.full(M.shape[0], M.shape[1], int) if self.valid_steps is None
             else np.asarray(self.valid_steps))
        if v.shape != (M.shape[0],) or not np.all((v >= 0) & (v <= M.shape[1])) \
                or not np.all(v == np.round(v)):
            raise InputError(f"valid_steps must be one whole number 0..{M.shape[1]} per run")
        object.__setattr__(self, "valid_steps", v.astype(int))

    @property
    def runs(self) -> int:
        return int(self.measurements.shape[0])

    def valid_samples(self, every: int) -> np.ndarray:
        """Per run, how many whole samples of ``every`` steps are recorded."""
        return self.valid_steps // int(every)

    @classmethod
    def from_simulation(cls, knowledge: DesignerKnowledge, measurements: np.ndarray,
                        truth: dict) -> "RunBatch":
        """The batch of :func:`toolbox.flight.range.simulate_scenario_batch`'s output: the
        FCS's commands and the time grid taken from ``truth``, and every run cut where it
        left the data (``truth["departure_s"]``, from ``on_departure="hold"``). Nothing
        else of the truth reaches the batch."""
        M = np.array(measurements, float)
        C = np.array(truth["commands"], float)
        t = np.asarray(truth["time_s"], float)
        n = M.shape[1]
        dep = np.asarray(truth.get("departure_s", np.full(M.shape[0], np.nan)), float)
        dt = float(knowledge.dt_s)
        valid = np.where(np.isfinite(dep), np.clip(np.round(dep / dt), 0, n), n).astype(int)
        for i, k in enumerate(valid):
            M[i, k:] = np.nan
            C[i, k:] = np.nan
        return cls(knowledge, M, C, t, valid)


@dataclass(frozen=True)
class Verdict:
    """A design's verdict on one run.

    ``alarm_starts_s``: the time of every alarm episode's start over the whole run (the
    benchmark splits them into false alarms and detections); ``isolated``: the chosen
    fault label after the first alarm (None without an alarm or when the design does not
    isolate); ``estimate`` and ``interval``: its parameter (see the module notes);
    ``runner_up``: the second hypothesis when the two are close.
    """

    alarm_starts_s: Tuple[float, ...] = ()
    isolated: Optional[str] = None
    estimate: Optional[float] = None
    interval: Optional[Tuple[float, float]] = None
    runner_up: Optional[str] = None


def _guard_prepare(fun):
    @functools.wraps(fun)
    def prepare(self, knowledge, *args, **kw):
        check_knowledge(knowledge, f"design {getattr(self, 'name', '') or type(self).__name__}"
                                   ".prepare")
        return fun(self, knowledge, *args, **kw)

    prepare._knowledge_guard = True
    return prepare


def _guard_calibrate(fun):
    @functools.wraps(fun)
    def calibrate(self, flights, *args, **kw):
        if not isinstance(flights, FaultFreeFlights):
            raise CalibrationError(
                f"design {getattr(self, 'name', '') or type(self).__name__} calibrates on "
                "FaultFreeFlights.from_labelled(batches, labels) only, not a "
                f"{type(flights).__name__}")
        return fun(self, flights, *args, **kw)

    calibrate._knowledge_guard = True
    return calibrate


def _guard_diagnose(fun):
    @functools.wraps(fun)
    def diagnose(self, batch, *args, **kw):
        if not isinstance(batch, RunBatch):
            raise TruthLeakError(f"design {getattr(self, 'name', '') or type(self).__name__}"
                                 f".diagnose takes a RunBatch, not a {type(batch).__name__}")
        return fun(self, batch, *args, **kw)

    diagnose._knowledge_guard = True
    return diagnose


class Design(ABC):
    """A fault detection and isolation design scored by the benchmark.

    Parameters
    ----------
    false_alarms_per_hour : float
        The budget the design sets its thresholds for (alarms per fault-free flight hour).

    Subclasses implement :meth:`prepare` and :meth:`diagnose` (and :meth:`calibrate`
    with ``needs_calibration = True``); every subclass's ``prepare`` refuses anything
    but a :class:`DesignerKnowledge`, its ``calibrate`` anything but
    :class:`FaultFreeFlights` and its ``diagnose`` anything but a :class:`RunBatch`
    (the base class wraps them). A design that calibrates must pickle after
    calibrating: the benchmark calibrates once and ships it to its workers.
    """

    #: the name the scoreboard and ``--designs`` use
    name: str = ""
    #: one line for the scoreboard's legend
    description: str = ""
    #: the measured signals the design uses, named as :func:`toolbox.fdi.analysis.diagnosability.fault_model`
    #: names sensors (``phi theta psi p q r alpha beta vt alt nx ny nz`` and
    #: ``elevator_pos`` ...; in ``RunBatch.measurements`` the surface positions are the
    #: columns ``elevator``, ``aileron``, ``rudder``): the benchmark asks the analysis which
    #: surfaces these make isolable and scores isolation on those
    sensors: Tuple[str, ...] = ("phi", "theta", "psi", "p", "q", "r")
    #: True: the benchmark calls :meth:`calibrate` with fault-free flights before scoring
    needs_calibration: bool = False

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        for attr, guard in (("prepare", _guard_prepare), ("calibrate", _guard_calibrate),
                            ("diagnose", _guard_diagnose)):
            f = cls.__dict__.get(attr)
            if f is not None and not getattr(f, "_knowledge_guard", False):
                setattr(cls, attr, guard(f))

    def __init__(self, false_alarms_per_hour: float = 0.01):
        if not (np.isfinite(false_alarms_per_hour) and false_alarms_per_hour > 0):
            raise InputError(f"the false-alarm budget must be a positive number of alarms per "
                             f"flight hour, got {false_alarms_per_hour}")
        self.false_alarms_per_hour = float(false_alarms_per_hour)

    @property
    def uses_surface_positions(self) -> bool:
        """Whether the design reads a surface-position sensor (from :attr:`sensors`)."""
        return any(s in SURFACE_SENSORS for s in self.sensors)

    @abstractmethod
    def prepare(self, knowledge: DesignerKnowledge) -> None:
        """Build everything that does not depend on the runs (called once)."""

    @_guard_calibrate
    def calibrate(self, flights: FaultFreeFlights) -> None:
        """Set what the design cannot derive from the knowledge, from fault-free flights
        only (called once after :meth:`prepare` when :attr:`needs_calibration`); the
        default does nothing."""
        return None

    @abstractmethod
    def diagnose(self, batch: RunBatch) -> List[Verdict]:
        """One :class:`Verdict` per run of the batch, in order."""


#: design name -> "module:Class" (imported on first use); the shipped designs, one module
#: each in :mod:`toolbox.fdi.designs`; others join with :func:`register_design`
DESIGNS: Dict[str, str] = {
    "thesis": "toolbox.fdi.designs.baselines:ThesisDesign",
    "kalman": "toolbox.fdi.designs.baselines:KalmanDesign",
    "ekf": "toolbox.fdi.designs.baselines:EKFDesign",
    "monitor": "toolbox.fdi.designs.monitor:MonitorDesign",
    "augmented_kf": "toolbox.fdi.designs.augmented_kf:AugmentedKFDesign",
}


def make_design(name: str, false_alarms_per_hour: float = 0.01) -> Design:
    """A design by name (see :data:`DESIGNS`)."""
    if name not in DESIGNS:
        raise InputError(f"unknown design {name!r}; choose from {', '.join(DESIGNS)}")
    module, cls = DESIGNS[name].split(":")
    return getattr(importlib.import_module(module), cls)(false_alarms_per_hour)


def register_design(name: str, design, *, replace: bool = False) -> str:
    """Make a design known to the benchmark (``--designs``, :func:`make_design`) by name.

    Parameters
    ----------
    name : str
        The scoreboard's name for it (letters, digits, ``_`` and ``-``).
    design : type or str
        A :class:`Design` subclass defined at module level, or its ``"module:Class"``.
        The registry keeps the ``"module:Class"`` text: processes that score runs import
        the class by it, so the module must be importable there and, for workers that do
        not inherit the parent's memory (spawned processes, a dask cluster), register the
        design when it is imported.
    replace : bool
        Allow a name already registered to point elsewhere.

    Returns
    -------
    str
        The ``"module:Class"`` registered.
    """
    if not (isinstance(name, str) and name and all(c.isalnum() or c in "_-" for c in name)):
        raise InputError(f"a design name is letters, digits, '_' and '-', got {name!r}")
    if isinstance(design, type):
        if not issubclass(design, Design):
            raise InputError(f"{design.__name__} is not a toolbox.fdi.benchmark.design.Design")
        if "." in design.__qualname__:
            raise InputError(f"design class {design.__qualname__} must be defined at module "
                             "level (the benchmark imports it by name)")
        target = f"{design.__module__}:{design.__qualname__}"
    elif isinstance(design, str) and design.count(":") == 1 and all(design.split(":")):
        target = design
    else:
        raise InputError(f"register a Design subclass or 'module:Class', got {design!r}")
    if not replace and DESIGNS.get(name, target) != target:
        raise InputError(f"design {name!r} is already registered as {DESIGNS[name]}")
    DESIGNS[name] = target
    return target


def unregister_design(name: str) -> None:
    """Forget a design registered by :func:`register_design` (a no-op for unknown names)."""
    DESIGNS.pop(name, None)
