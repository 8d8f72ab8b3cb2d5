"""Residual generation for F-16 actuator-fault studies.

The source's set-up (ch. 3): a *plant* (the nonlinear F-16 with white noise on its
control inputs and actuator faults) runs beside a *nominal model* (the same aircraft,
noise-free, fed the trim inputs). The residual is plant minus model on six outputs.

* :meth:`FDIPlant.open_loop_residuals`: the source's residual, phi, theta, psi (deg) and
  p, q, r (deg/s). The open-loop residual integrates the input noise through the
  aircraft's dynamics, so it is neither white nor stationary.
* :meth:`FDIPlant.innovations`: the innovations of a steady-state Kalman filter designed
  on the CasADi linearisation (with actuators) at the operating point: white, with the
  known covariance ``S``, which is what the chi-square test assumes.

Noise: the surfaces' commands carry zero-mean Gaussian noise, a new draw every
``NoiseModel.sample_s`` seconds (band-limited white noise, held in between, as a
Simulink band-limited white-noise block does). With ``surface_std_deg=None`` the standard
deviation is calibrated on the linearisation so that the fault-free phi residual stays
within +-``band_deg`` (the source's +-2 deg) at ``band_sigma`` standard deviations at the
end of the run; the same rule gives every flight condition the same band.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Iterable, Optional, Sequence

import numpy as np

from models.f16.parameters import RAD2DEG
from toolbox.errors import InputError
from toolbox.fdi.thesis.faults import ActuatorFault, fault_input
from toolbox.flight.simulate import get_simulator, time_grid
from toolbox.lazy import lazy_module

sla = lazy_module("scipy.linalg")

#: the six residual outputs, their plant-state indices and units
RESIDUAL_OUTPUTS = ("phi", "theta", "psi", "p", "q", "r")
RESIDUAL_UNITS = ("deg", "deg", "deg", "deg/s", "deg/s", "deg/s")
_STATE_INDEX = (3, 4, 5, 9, 10, 11)


@dataclass(frozen=True)
class NoiseModel:
    """Noise of the plant.

    Parameters
    ----------
    surface_std_deg : float, optional
        Standard deviation of the noise on each surface command (elevator, aileron,
        rudder), deg. ``None`` calibrates it to ``band_deg`` (see the module docstring).
    band_deg, band_sigma : float
        Calibration target: the fault-free phi residual's ``band_sigma`` standard
        deviations at the end of the run equal ``band_deg``.
    thrust_std_lbf : float
        Noise on the thrust command, lbf (default 0).
    measurement_std : float
        White measurement noise on each of the six outputs (deg, deg/s); default 0.01.
    sample_s : float
        The input noise is redrawn every ``sample_s`` seconds and held in between.
    """

    surface_std_deg: Optional[float] = None
    band_deg: float = 2.0
    band_sigma: float = 3.0
    thrust_std_lbf: float = 0.0
    measurement_std: float = 0.01
    sample_s: float = 0.1

    def __post_init__(self):
        for name in ("band_deg", "band_sigma", "sample_s"):
            if not getattr(self, name) > 0:
                raise InputError(f"NoiseModel.{name} must be positive, got {getattr(self, name)}")
        for name in ("thrust_std_lbf", "measurement_std"):
            if not getattr(self, name) >= 0:
                raise InputError(f"NoiseModel.{name} must be non-negative")
        if self.surface_std_deg is not None and not self.surface_std_deg >= 0:
            raise InputError(f"surface_std_deg must be non-negative, got {self.surface_std_deg}")


def _discrete(sys, dt: float):
    n = sys.nstates
    m = sys.ninputs
    M = sla.expm(np.block([[sys.A, sys.B], [np.zeros((m, n + m))]]) * dt)
    return M[:n, :n], M[:n, n:]


class FDIPlant:
    """A noisy, faultable F-16 plant and its nominal model at one operating point.

    Parameters
    ----------
    op : OperatingPoint
        The trim (any flight condition).
    duration_s, dt_s : float
        Run length and RK4 step, s.
    noise : NoiseModel
    """

    def __init__(self, op, duration_s: float = 30.0, dt_s: float = 0.01,
                 noise: NoiseModel = NoiseModel()):
        self.op = op
        self.model = op.model
        self.noise = noise
        self.dt_s = float(dt_s)
        self.duration_s = float(duration_s)
        t = time_grid(duration_s, dt_s)
        self._t_steps = t
        ratio = noise.sample_s / self.dt_s
        self.hold = int(round(ratio))
        if self.hold < 1 or abs(self.hold - ratio) > 1e-9:
            raise InputError(f"noise sample time {noise.sample_s} s must be a whole number of "
                             f"{dt_s} s steps")
        n = t.size - 1
        if n % self.hold:
            raise InputError(f"duration {duration_s} s must be a whole number of noise samples "
                             f"of {noise.sample_s} s")
        self.n_steps = n
        self.n_samples = n // self.hold
        self.sample_s = noise.sample_s
        #: sample times of the residuals (s): the end of every noise interval
        self.time_s = (np.arange(self.n_samples) + 1) * self.sample_s
        self._sim = get_simulator(self.model, "rk4")
        # the nominal model: noise-free, fed the trim inputs (computed once)
        z = self._sim.states(op.z, np.tile(op.u, (n, 1)), None, dt_s)
        self.nominal = self._measure(z[None])[0]

    # ----------------------------------------------------------------- noise
    @cached_property
    def linear(self):
        """The actuator-augmented linearisation at the operating point."""
        from toolbox.flight.linearize import linearize

        return linearize(self.op, with_actuators=True)

    @cached_property
    def surface_std_deg(self) -> float:
        """Noise standard deviation on each surface command (deg), calibrated if not given."""
        if self.noise.surface_std_deg is not None:
            return float(self.noise.surface_std_deg)
        sd = self._output_std_per_unit()[0]  # phi, deg per deg of surface noise
        return float(self.noise.band_deg / (self.noise.band_sigma * sd))

    def _output_std_per_unit(self) -> np.ndarray:
        """Std of the six outputs at the end of the run per unit surface noise std."""
        sys = self.linear
        Ad, Bd = _discrete(sys, self.sample_s)
        G = Bd[:, 1:4]
        Q = G @ G.T
        P = np.zeros_like(Ad)
        for _ in range(self.n_samples):
            P = Ad @ P @ Ad.T + Q
        idx = [sys.state_labels.index(s) for s in RESIDUAL_OUTPUTS]
        return np.sqrt(np.diag(P)[idx]) * RAD2DEG

    def noise_std(self) -> np.ndarray:
        """Std of the noise on the four commands (thrust lbf, surfaces deg)."""
        s = self.surface_std_deg
        return np.array([self.noise.thrust_std_lbf, s, s, s])

    # --------------------------------------------------------------- running
    def _measure(self, Z: np.ndarray) -> np.ndarray:
        """Six outputs (deg, deg/s) at the sample times from states (B, n + 1, nz)."""
        zs = Z[:, self.hold::self.hold][:, :, list(_STATE_INDEX)]
        return zs * RAD2DEG

    def draw(self, rng: np.random.Generator):
        """One run's input noise (n_steps, 4) and measurement noise (n_samples, 6)."""
        w = rng.standard_normal((self.n_samples, 4)) * self.noise_std()
        v = rng.standard_normal((self.n_samples, 6)) * self.noise.measurement_std
        return np.repeat(w, self.hold, axis=0), v

    def measurements(self, rngs: Sequence[np.random.Generator],
                     faults: Sequence[Iterable[ActuatorFault]], with_alpha_beta: bool = False,
                     commands: Optional[np.ndarray] = None):
        """Measured outputs (B, n_samples, 6) of B plant runs (deg, deg/s).

        Each run draws its noise from its own generator, in a fixed order, so a run
        depends only on its generator. With ``with_alpha_beta`` also the true alpha and
        beta (rad) at the sample times, shape (B, n_samples, 2). ``commands``
        (n_samples, 4) or (B, n_samples, 4) are known command deviations from trim
        (thrust lbf, elevator, aileron, rudder deg; a manoeuvre, a test input), each
        held over its sample interval; the nominal model (:attr:`nominal`) does not
        include them.
        """
        if len(rngs) != len(faults):
            raise InputError("give one generator and one fault list per run")
        B = len(rngs)
        U = self.command_steps(commands, B)
        t = self._t_steps[:-1]
        cmd = np.empty((B, self.n_steps, 4))
        flt = np.empty((B, self.n_steps, 12))
        V = np.empty((B, self.n_samples, 6))
        for b, (rng, f) in enumerate(zip(rngs, faults)):
            w, v = self.draw(rng)
            cmd[b] = self.op.u + w + U[b]
            V[b] = v
            flt[b] = fault_input(tuple(f), t, self.model.channels)
            for fa in f:
                if fa.onset_s >= self.duration_s:
                    raise InputError(f"fault onset {fa.onset_s} s is not before the end of "
                                     f"the {self.duration_s} s run")
        with np.errstate(all="ignore"):
            Z = self._sim.states_batch(self.op.z, cmd, flt, self.dt_s)
            Y = self._measure(Z) + V
        if with_alpha_beta:
            return Y, Z[:, self.hold::self.hold][:, :, [7, 8]]
        return Y

    def command_steps(self, commands: Optional[np.ndarray], runs: int = 1) -> np.ndarray:
        """Known command deviations per sample (n_samples, 4) or (runs, n_samples, 4),
        checked, as (runs, n_steps, 4) held over each sample interval (zeros if None)."""
        if commands is None:
            return np.zeros((runs, self.n_steps, 4))
        U = np.asarray(commands, float)
        if U.ndim == 2:
            U = np.broadcast_to(U, (runs,) + U.shape)
        if U.shape != (runs, self.n_samples, 4):
            raise InputError(f"commands must be (n_samples, 4) = ({self.n_samples}, 4) or "
                             f"({runs}, {self.n_samples}, 4), got {np.shape(commands)}")
        if not np.all(np.isfinite(U)):
            raise InputError("commands must be finite")
        return np.repeat(U, self.hold, axis=1)

    def open_loop_residuals(self, Y: np.ndarray) -> np.ndarray:
        """The source's residual: plant minus nominal model."""
        return np.asarray(Y) - self.nominal

    # ---------------------------------------------------------------- filter
    @cached_property
    def kalman(self):
        """Steady-state Kalman filter on the linearisation (designed once)."""
        from toolbox.fdi.residuals.kalman import design_kalman, observable_subsystem

        sys = self.linear
        idx = [sys.state_labels.index(s) for s in RESIDUAL_OUTPUTS]
        import control as ct

        # north and east position feed nothing and are never measured: drop them
        keep = [i for i, s in enumerate(sys.state_labels) if s not in ("npos", "epos")]
        C = np.zeros((6, sys.nstates))
        C[np.arange(6), idx] = RAD2DEG
        meas = ct.ss(sys.A[np.ix_(keep, keep)], sys.B[keep], C[:, keep],
                     np.zeros((6, sys.ninputs)),
                     states=[sys.state_labels[i] for i in keep], inputs=sys.input_labels,
                     outputs=list(RESIDUAL_OUTPUTS))
        red, _ = observable_subsystem(meas)
        std = self.noise_std()
        noisy = [i for i in range(4) if std[i] > 0]
        return design_kalman(red, self.sample_s, input_noise_cov=np.diag(std[noisy] ** 2),
                             noise_inputs=noisy,
                             meas_noise_cov=max(self.noise.measurement_std, 1e-6) ** 2)

    def innovations(self, Y: np.ndarray):
        """Kalman innovations of measured outputs (B, n, 6) or (n, 6), deviation from
        trim; returns the filter's InnovationResult."""
        return self.kalman.run(np.asarray(Y) - self.nominal[None if np.ndim(Y) == 3 else ...])

    def residual_output_system(self):
        """The actuator-augmented linearisation with the six residual outputs (deg, deg/s)
        as outputs: a ``control.StateSpace`` from the actuator commands."""
        import control as ct

        sys = self.linear
        idx = [sys.state_labels.index(s) for s in RESIDUAL_OUTPUTS]
        C = np.zeros((len(idx), sys.nstates))
        C[np.arange(len(idx)), idx] = RAD2DEG
        return ct.ss(sys.A, sys.B, C, np.zeros((len(idx), sys.ninputs)))
