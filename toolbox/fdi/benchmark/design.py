"""The contract between the FDI benchmark and the designs it scores.

A design is built for a false-alarm budget (alarms per fault-free flight hour), prepared
once for the benchmark's flight condition (:meth:`Design.prepare`: filters, thresholds,
hypothesis banks built here, never per run) and then diagnoses batches of range runs
(:meth:`Design.diagnose`). It sees only what the aircraft's computers see - the sensors'
outputs and the flight control system's own commands - never the truth; the benchmark
keeps the truth and scores the verdicts.

Fault labels (:func:`fault_label`): ``"<surface>:<kind>"`` for actuator failures
(surfaces ``elevator``, ``aileron``, ``rudder``; kinds ``jam``, ``runaway``, ``float``,
``loe``, ``oscillatory``) and ``"sensor:<signal>:<kind>"`` for sensor failures (kinds
``bias``, ``drift``, ``stuck``, ``noise``). A verdict's ``estimate`` is the chosen
hypothesis's parameter in the unit its label implies: jam and float positions in deg,
loss-of-effectiveness as the remaining effectiveness (0..1), a runaway's direction
(+1 / -1), an oscillation's amplitude in deg, a sensor bias in display units.
"""
from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np

from toolbox.errors import InputError

__all__ = ["RunBatch", "Verdict", "Design", "DESIGNS", "make_design", "fault_label"]


def fault_label(kind: str, where: str, sensor: bool = False) -> str:
    """The label of an actuator failure (``where`` a surface) or a sensor failure
    (``where`` a measured signal, ``sensor=True``)."""
    return f"sensor:{where}:{kind}" if sensor else f"{where}:{kind}"


@dataclass(frozen=True)
class RunBatch:
    """What a design sees of a batch of range runs.

    Attributes
    ----------
    rcfg : toolbox.flight.range.RangeConfig
        The benchmark's scenario without its failures (flight condition, ``dt_s``, the
        FCS's modes and manoeuvres, the sensors): the same for every run of the batch.
    measurements : ndarray (runs, n_steps, 16)
        The held sensor outputs in :data:`toolbox.flight.control.MEAS_NAMES` order and
        model units (rad, rad/s, ft/s, ft, g; surface positions in deg), as
        :func:`toolbox.flight.range.simulate_scenario_batch` returns them.
    commands : ndarray (runs, n_steps, 4)
        The FCS's commands: thrust lbf, elevator, aileron, rudder deg.
    time_s : ndarray (n_steps,)
    """

    rcfg: object
    measurements: np.ndarray
    commands: np.ndarray
    time_s: np.ndarray

    @property
    def runs(self) -> int:
        return int(self.measurements.shape[0])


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


class Design(ABC):
    """A fault detection and isolation design scored by the benchmark.

    Parameters
    ----------
    false_alarms_per_hour : float
        The budget the design sets its thresholds for (alarms per fault-free flight hour).
    """

    #: the name the scoreboard and ``--designs`` use
    name: str = ""
    #: one line for the scoreboard's legend
    description: str = ""
    #: the measured signals the design uses, named as :func:`toolbox.fdi.analysis.fault_model`
    #: names sensors (``phi theta psi p q r alpha beta vt alt nx ny nz`` and
    #: ``elevator_pos`` ...; in ``RunBatch.measurements`` the surface positions are the
    #: columns ``elevator``, ``aileron``, ``rudder``): the benchmark asks the analysis which
    #: surfaces these make isolable and scores isolation on those
    sensors: Tuple[str, ...] = ("phi", "theta", "psi", "p", "q", "r")

    def __init__(self, false_alarms_per_hour: float = 0.01):
        if not (np.isfinite(false_alarms_per_hour) and false_alarms_per_hour > 0):
            raise InputError(f"the false-alarm budget must be a positive number of alarms per "
                             f"flight hour, got {false_alarms_per_hour}")
        self.false_alarms_per_hour = float(false_alarms_per_hour)

    @abstractmethod
    def prepare(self, rcfg) -> None:
        """Build everything that does not depend on the runs (called once)."""

    @abstractmethod
    def diagnose(self, batch: RunBatch) -> List[Verdict]:
        """One :class:`Verdict` per run of the batch, in order."""


#: design name -> "module:Class" (imported on first use)
DESIGNS: Dict[str, str] = {
    "thesis": "toolbox.fdi.benchmark.baselines:ThesisDesign",
    "kalman": "toolbox.fdi.benchmark.baselines:KalmanDesign",
    "ekf": "toolbox.fdi.benchmark.baselines:EKFDesign",
    "monitor": "toolbox.fdi.monitor:MonitorDesign",
}


def make_design(name: str, false_alarms_per_hour: float = 0.01) -> Design:
    """A design by name (see :data:`DESIGNS`)."""
    if name not in DESIGNS:
        raise InputError(f"unknown design {name!r}; choose from {', '.join(DESIGNS)}")
    module, cls = DESIGNS[name].split(":")
    return getattr(importlib.import_module(module), cls)(false_alarms_per_hour)
