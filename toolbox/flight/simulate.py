"""Simulation of the F-16 plant (aircraft plus actuators, with fault inputs).

Two integrators built from the same CasADi model:

* ``rk4``: fixed-step classical Runge-Kutta. One step is a CasADi Function; a chunk of
  ``CHUNK`` steps is its ``mapaccum``, compiled to C once (cached on disk; interpreted
  where no C compiler exists). A run calls the chunk repeatedly; a batch of runs uses the
  chunk's ``map``.
* ``cvodes``: SUNDIALS CVODES (adaptive BDF), one integrator over a sample interval,
  ``mapaccum``-ed over the run; inputs are held constant over each interval.

Commands are absolute (thrust lbf or throttle, surfaces deg) at every sample; the fault
input comes from :func:`toolbox.fdi.thesis.faults.fault_input`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, Iterable, Optional, Sequence, Tuple

import casadi as ca
import numpy as np

from models.f16 import N_FAULT, NO_FAULT, F16Model, get_model
from models.f16.parameters import RAD2DEG
from toolbox.codegen import compile_function
from toolbox import interrupt
from toolbox.errors import InputError, SimulationError
from toolbox.fdi.thesis.faults import ActuatorFault, fault_input
from toolbox.flight.validity import (cvodes_message, extrapolation_allowed, quiet_native_output,
                                     run_departure, run_violation)
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")

CHUNK = 50
#: CVODES integrates this many samples per call, checking the run between calls
CVODES_SEGMENT = 100
METHODS = ("rk4", "cvodes")
#: the most steps one run may take (memory: states, outputs and surfaces per step)
MAX_STEPS = 2_000_000
#: the longest RK4 step accepted (the actuator lag's stability limit is 2.785 / 20.2 s)
MAX_RK4_DT_S = 0.05


@dataclass(frozen=True)
class Schedule:
    """Piecewise-constant command offsets: row k holds from ``time_s[k]`` to the next row.

    Parameters
    ----------
    time_s : sequence of float
        Increasing switching times, s.
    offsets : array (n, 4)
        Offsets from the trimmed command (thrust lbf or throttle, elevator, aileron,
        rudder deg); before the first time the offset is zero.
    """

    time_s: Tuple[float, ...]
    offsets: Tuple[Tuple[float, float, float, float], ...]

    def __post_init__(self):
        t = np.asarray(self.time_s, float)
        o = np.asarray(self.offsets, float)
        if t.ndim != 1 or o.shape != (t.size, 4):
            raise InputError(f"a schedule needs n times and an (n, 4) offset table, got "
                             f"{t.shape} and {o.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(o))):
            raise InputError("schedule times and offsets must be finite")
        if np.any(np.diff(t) <= 0):
            raise InputError("schedule times must be strictly increasing")

    @classmethod
    def doublet(cls, channel: int = 1, amplitude: float = 1.0, start_s: float = 1.0,
                width_s: float = 1.0) -> "Schedule":
        """A doublet on one channel: +amplitude for ``width_s``, then -amplitude, then 0.

        ``channel`` is 0 (thrust or throttle), 1 (elevator), 2 (aileron) or 3 (rudder).
        """
        if isinstance(channel, bool) or not isinstance(channel, (int, np.integer)) \
                or not 0 <= int(channel) <= 3:
            raise InputError(f"channel must be 0 (thrust), 1 (elevator), 2 (aileron) or "
                             f"3 (rudder), got {channel!r}")
        if not (np.isfinite(width_s) and width_s > 0):
            raise InputError(f"width_s must be positive, got {width_s}")
        rows = np.zeros((3, 4))
        rows[0, channel] = amplitude
        rows[1, channel] = -amplitude
        return cls((start_s, start_s + width_s, start_s + 2 * width_s),
                   tuple(map(tuple, rows)))

    def sample(self, time_s: np.ndarray) -> np.ndarray:
        t = np.asarray(time_s, float)
        tk = np.asarray(self.time_s, float)
        idx = np.searchsorted(tk, t + 1e-12, side="right") - 1
        out = np.zeros((t.size, 4))
        ok = idx >= 0
        out[ok] = np.asarray(self.offsets, float)[idx[ok]]
        return out


_UNITS = {"deg": "deg", "dps": "deg/s", "fps": "ft/s", "ft": "ft", "lbf": "lbf", "g": "g",
          "psf": "psf", "percent": "%", "s": "s"}


def column_label(column: str) -> str:
    """An axis label with its unit from a column name (``q_dps`` -> ``q (deg/s)``)."""
    name, _, unit = column.rpartition("_")
    if name and unit in _UNITS:
        return f"{name.replace('_', ' ')} ({_UNITS[unit]})"
    return column.replace("_", " ")


@dataclass(frozen=True)
class SimulationResult:
    """A simulated run on the time grid ``time_s`` (n + 1 samples).

    ``z`` holds the plant state (aircraft and actuator positions), ``y`` the 18 outputs,
    ``surfaces`` the effective control positions, ``commands`` the commands (the last
    sample repeats the final command). ``extrapolated`` is True for a run that left the
    aerodynamic data and was completed (``simulate(..., envelope="warn")``, or "auto" on
    the lo-fi model); ``envelope_note`` then says where it first left them.
    """

    time_s: np.ndarray
    z: np.ndarray
    y: np.ndarray
    surfaces: np.ndarray
    commands: np.ndarray
    model: F16Model = field(repr=False)
    extrapolated: bool = False
    envelope_note: Optional[str] = None

    def to_pandas(self) -> pd.DataFrame:
        """Outputs and actuator positions in display units, indexed by time (s)."""
        y = self.y
        cols: Dict[str, np.ndarray] = {
            "npos_ft": y[:, 0], "epos_ft": y[:, 1], "alt_ft": y[:, 2],
            "phi_deg": y[:, 3] * RAD2DEG, "theta_deg": y[:, 4] * RAD2DEG,
            "psi_deg": y[:, 5] * RAD2DEG, "vt_fps": y[:, 6], "alpha_deg": y[:, 7] * RAD2DEG,
            "beta_deg": y[:, 8] * RAD2DEG, "p_dps": y[:, 9] * RAD2DEG,
            "q_dps": y[:, 10] * RAD2DEG, "r_dps": y[:, 11] * RAD2DEG,
            "nx_g": y[:, 12], "ny_g": y[:, 13], "nz_g": y[:, 14], "mach": y[:, 15],
            "qbar_psf": y[:, 16], "ps_psf": y[:, 17],
        }
        first = "throttle" if self.model.engine == "stevens-lewis" else "thrust_lbf"
        for name, j in ((first, 0), ("elevator_deg", 1), ("aileron_deg", 2), ("rudder_deg", 3)):
            cols[name] = self.surfaces[:, j]
        if self.model.engine == "stevens-lewis":
            cols["power_percent"] = self.z[:, 12]
        if getattr(self.model, "lef_index", None) is not None:
            cols["lef_deg"] = self.z[:, self.model.lef_index]
        return pd.DataFrame(cols, index=pd.Index(self.time_s, name="time_s"))

    def plot(self, columns: Sequence[str] = ("vt_fps", "alpha_deg", "theta_deg", "q_dps",
                                             "elevator_deg", "alt_ft"), ax=None):
        """Plot selected columns of :meth:`to_pandas` against time; returns the figure."""
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        df = self.to_pandas()
        n = len(columns)
        fig, axes = plt.subplots(n, 1, figsize=(7, 1.7 * n), sharex=True)
        axes = np.atleast_1d(axes)
        for a, c in zip(axes, columns):
            a.plot(df.index, df[c], lw=1.2)
            a.set_ylabel(column_label(c))
            a.set_xlabel("time (s)", fontsize=7)
            a.grid(alpha=0.3)
        axes[-1].set_xlabel("time (s)")
        fig.tight_layout()
        return fig


class Simulator:
    """Integrators of one model, built (and compiled) once and reused.

    Parameters
    ----------
    model : F16Model
    method : {"rk4", "cvodes"}
    compiled : bool
        Compile the RK4 chunk to C (default True; falls back cleanly without a compiler).
    rtol, atol : float
        CVODES tolerances.
    """

    def __init__(self, model: Optional[F16Model] = None, method: str = "rk4",
                 compiled: bool = True, rtol: float = 1e-10, atol: float = 1e-10):
        if method not in METHODS:
            raise InputError(f"unknown integration method {method!r}; choose rk4 or cvodes")
        self.model = model if model is not None else get_model()
        self.method = method
        m = self.model
        nz = m.nz
        z = ca.MX.sym("z", nz)
        cmd = ca.MX.sym("cmd", 4)
        flt = ca.MX.sym("fault", N_FAULT)
        dt = ca.MX.sym("dt")
        f = lambda zz: m.plant(zz, cmd, flt)[0]  # noqa: E731
        if method == "rk4":
            k1, y1, s1 = m.plant(z, cmd, flt)  # outputs at the step's start share k1's work
            k2 = f(z + dt / 2 * k1)
            k3 = f(z + dt / 2 * k2)
            k4 = f(z + dt * k3)
            znext = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            step = ca.Function("f16_rk4_step", [z, cmd, flt, dt], [znext],
                               ["z", "cmd", "fault", "dt"], ["z_next"])
            step_full = ca.Function("f16_rk4_step_outputs", [z, cmd, flt, dt], [znext, y1, s1],
                                    ["z", "cmd", "fault", "dt"], ["z_next", "y", "surfaces"])
            zk = ca.MX.sym("z0", nz)
            U = ca.MX.sym("cmd", 4, CHUNK)
            F = ca.MX.sym("fault", N_FAULT, CHUNK)
            DT = ca.repmat(dt, 1, CHUNK)
            Z = step.mapaccum("acc", CHUNK, [0], [0])(zk, U, F, DT)
            chunk = ca.Function("f16_rk4_chunk", [zk, U, F, dt], [Z],
                                ["z0", "cmd", "fault", "dt"], ["z"])
            # the same chunk with the outputs and surfaces at the start of every step
            Zf, Y, S = step_full.mapaccum("acc_full", CHUNK, [0], [0])(zk, U, F, DT)
            chunk_full = ca.Function("f16_rk4_chunk_outputs", [zk, U, F, dt], [Zf, Y, S],
                                     ["z0", "cmd", "fault", "dt"], ["z", "y", "surfaces"])
            self._chunk = compile_function(chunk, compiled)
            self._chunk_full = compile_function(chunk_full, compiled)
            self.compiled = self._chunk is not chunk
        else:
            self._cv_cache: Dict[Tuple[float, int], ca.Function] = {}
            self._cv_dae = {"x": z, "p": ca.vertcat(cmd, flt), "ode": f(z)}
            self._cv_opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 100000}
            self.compiled = False
        zz = ca.SX.sym("z", nz)
        cc = ca.SX.sym("cmd", 4)
        ff = ca.SX.sym("fault", N_FAULT)
        _, y, s = m.plant(zz, cc, ff)
        self._out = ca.Function("f16_outputs", [zz, cc, ff], [y, s], ["z", "cmd", "fault"],
                                ["y", "surfaces"])
        self._batch_cache: Dict[int, ca.Function] = {}
        self._out_cache: Dict[int, ca.Function] = {}

    # -------------------------------------------------------------- low level
    def _cvodes(self, dt: float, n: int) -> ca.Function:
        key = (dt, n)
        fun = self._cv_cache.get(key)
        if fun is None:
            integ = ca.integrator("f16_cvodes", "cvodes", self._cv_dae, 0.0, dt, self._cv_opts)
            fun = self._cv_cache[key] = integ.mapaccum("f16_cvodes_run", n)
        return fun

    def states(self, z0, commands, faults=None, dt_s: float = 0.01,
               extrapolate: bool = False) -> np.ndarray:
        """Plant states at the n + 1 samples, for commands ``(n, 4)``; faults ``(n, 12)``
        (CVODES stops where the run leaves the aerodynamic data unless ``extrapolate``)."""
        cmd, flt = self._check(z0, commands, faults, dt_s)
        n = cmd.shape[0]
        z0 = np.asarray(z0, float).ravel()
        if self.method == "cvodes":
            return self._cvodes_run(z0, cmd, flt, float(dt_s), extrapolate)
        return self._rk4(z0, cmd, flt, dt_s, outputs=False)[0]

    def _cvodes_run(self, z0, cmd, flt, dt_s, extrapolate: bool = False):
        """CVODES in segments of :data:`CVODES_SEGMENT` samples: between segments the
        run is checked (it stops with a :class:`SimulationError` where it leaves the
        aerodynamic data, unless ``extrapolate``, or diverges) and an interrupt is
        honoured; a CVODES failure is one line, CasADi's dumps are kept off the
        terminal."""
        n = cmd.shape[0]
        Z = np.empty((n + 1, z0.size))
        Z[0] = z0
        P = np.vstack([cmd.T, flt.T])
        t = np.arange(n + 1) * dt_s
        for a in range(0, n, CVODES_SEGMENT):
            interrupt.check()
            b = min(n, a + CVODES_SEGMENT)
            fun = self._cvodes(dt_s, b - a)
            with quiet_native_output() as captured:
                try:
                    res = fun(x0=Z[a], p=P[:, a:b])
                except RuntimeError as exc:
                    err = exc
                else:
                    err = None
            if err is not None:
                interrupt.check()
                raise SimulationError(cvodes_message(captured(), str(err), t[a], t[b]))
            Z[a + 1:b + 1] = np.asarray(res["xf"]).T
            if extrapolate:
                msg = run_departure(self.model, t[:b + 1], Z[:b + 1])[1]
            else:
                msg = run_violation(self.model, t[:b + 1], Z[:b + 1])
            if msg is not None:
                raise SimulationError(msg)
        return Z

    def run(self, z0, commands, faults=None, dt_s: float = 0.01, extrapolate: bool = False):
        """States ``(n + 1, nz)``, outputs ``(n + 1, 18)`` and surfaces ``(n + 1, 4)``;
        the last sample's outputs use the last command."""
        cmd, flt = self._check(z0, commands, faults, dt_s)
        z0 = np.asarray(z0, float).ravel()
        cmd_full = np.vstack([cmd, cmd[-1:]])
        flt_full = np.vstack([flt, flt[-1:]])
        if self.method == "cvodes":
            z = self.states(z0, cmd, flt, dt_s, extrapolate)
            y, s = self.outputs(z, cmd_full, flt_full)
            return z, y, s
        z, y, s = self._rk4(z0, cmd, flt, dt_s, outputs=True)
        yl, sl = self.outputs(z[-1:], cmd_full[-1:], flt_full[-1:])
        return z, np.vstack([y, yl]), np.vstack([s, sl])

    def _rk4(self, z0, cmd, flt, dt_s, outputs):
        # numpy arrays are handed to the compiled chunk as its own memory (CasADi
        # buffers, column-major (rows, n) = numpy (n, rows)): no conversions per chunk
        n = cmd.shape[0]
        nch = -(-n // CHUNK)
        pad = nch * CHUNK - n
        U = np.ascontiguousarray(np.vstack([cmd, np.repeat(cmd[-1:], pad, axis=0)]))
        F = np.ascontiguousarray(np.vstack([flt, np.repeat(flt[-1:], pad, axis=0)]))
        Z = np.empty((nch * CHUNK + 1, self.model.nz))
        Z[0] = z0
        dt = np.array([float(dt_s)])
        fun = self._chunk_full if outputs else self._chunk
        buf, run = fun.buffer()
        buf.set_arg(3, memoryview(dt))
        if outputs:
            Y = np.empty((nch * CHUNK, self.model.ny))
            S = np.empty((nch * CHUNK, 4))
        for c in range(nch):
            if c % 20 == 0:
                interrupt.check()
            a, b = c * CHUNK, (c + 1) * CHUNK
            buf.set_arg(0, memoryview(Z[a]))
            buf.set_arg(1, memoryview(U[a:b]))
            buf.set_arg(2, memoryview(F[a:b]))
            buf.set_res(0, memoryview(Z[a + 1:b + 1]))
            if outputs:
                buf.set_res(1, memoryview(Y[a:b]))
                buf.set_res(2, memoryview(S[a:b]))
            run()
        if outputs:
            return Z[:n + 1], Y[:n], S[:n]
        return Z[:n + 1], None, None

    def states_batch(self, z0, commands, faults=None, dt_s: float = 0.01) -> np.ndarray:
        """Batched RK4: commands ``(B, n, 4)``, faults ``(B, n, 12)`` or None, z0 ``(nz,)``
        or ``(B, nz)``; returns states ``(B, n + 1, nz)``."""
        if self.method != "rk4":
            raise InputError("batched simulation uses the rk4 method")
        cmd = np.asarray(commands, float)
        if cmd.ndim != 3 or cmd.shape[2] != 4:
            raise InputError(f"batched commands must be (runs, steps, 4), got {cmd.shape}")
        B, n, _ = cmd.shape
        flt = (np.broadcast_to(NO_FAULT, (B, n, N_FAULT)) if faults is None
               else np.asarray(faults, float))
        if flt.shape != (B, n, N_FAULT):
            raise InputError(f"batched faults must be (runs, steps, {N_FAULT}), got {flt.shape}")
        z0 = np.broadcast_to(np.asarray(z0, float), (B, self.model.nz))
        self._check(z0[0], cmd[0], flt[0], dt_s)
        fun = self._batch_cache.get(B)
        if fun is None:
            fun = self._batch_cache[B] = self._chunk.map(B)
        nch = -(-n // CHUNK)
        pad = nch * CHUNK - n
        if pad:
            cmd = np.concatenate([cmd, np.repeat(cmd[:, -1:], pad, axis=1)], axis=1)
            flt = np.concatenate([flt, np.repeat(flt[:, -1:], pad, axis=1)], axis=1)
        nz = self.model.nz
        out = np.empty((B, n + 1, nz))
        out[:, 0] = z0
        # CasADi map layout: runs side by side along the columns, i.e. numpy
        # (B, CHUNK, k) C-contiguous blocks; handed over as buffers
        zk = np.ascontiguousarray(z0)
        Zc = np.empty((B, CHUNK, nz))
        dt = np.full(B, float(dt_s))
        buf, run = fun.buffer()
        buf.set_arg(3, memoryview(dt))
        buf.set_res(0, memoryview(Zc))
        for c in range(nch):
            if c % 20 == 0:
                interrupt.check()
            k0 = c * CHUNK
            Uc = np.ascontiguousarray(cmd[:, k0:k0 + CHUNK])
            Fc = np.ascontiguousarray(flt[:, k0:k0 + CHUNK])
            buf.set_arg(0, memoryview(zk))
            buf.set_arg(1, memoryview(Uc))
            buf.set_arg(2, memoryview(Fc))
            run()
            m = min(CHUNK, n - k0)
            out[:, 1 + k0:1 + k0 + m] = Zc[:, :m]
            zk = np.ascontiguousarray(Zc[:, -1])
        return out

    def outputs(self, z, commands, faults=None) -> Tuple[np.ndarray, np.ndarray]:
        """Outputs ``(n, 18)`` and surface positions ``(n, 4)`` at states ``z (n, nz)``."""
        z = np.asarray(z, float)
        cmd = np.asarray(commands, float)
        flt = (np.broadcast_to(NO_FAULT, (z.shape[0], N_FAULT)) if faults is None
               else np.asarray(faults, float))
        n = z.shape[0]
        fun = self._out_cache.get(n)
        if fun is None:
            fun = self._out_cache[n] = self._out.map(n)
        y, s = fun(z.T, cmd.T, flt.T)
        return np.asarray(y).T, np.asarray(s).T

    def _check(self, z0, commands, faults, dt_s):
        z0 = np.asarray(z0, float).ravel()
        if z0.size != self.model.nz:
            raise InputError(f"initial plant state must have {self.model.nz} entries, "
                             f"got {z0.size}")
        cmd = np.asarray(commands, float)
        if cmd.ndim != 2 or cmd.shape[1] != 4 or cmd.shape[0] < 1:
            raise InputError(f"commands must be an (n, 4) array with n >= 1, got {cmd.shape}")
        flt = (np.tile(NO_FAULT, (cmd.shape[0], 1)) if faults is None
               else np.asarray(faults, float))
        if flt.shape != (cmd.shape[0], N_FAULT):
            raise InputError(f"faults must be ({cmd.shape[0]}, {N_FAULT}), got {flt.shape}")
        if not (np.all(np.isfinite(cmd)) and np.all(np.isfinite(flt)) and np.isfinite(z0).all()):
            raise InputError("initial state, commands and faults must be finite")
        if not (dt_s > 0 and np.isfinite(dt_s)):
            raise InputError(f"time step must be positive, got {dt_s}")
        return cmd, flt


_SIMULATORS: Dict[Tuple[int, str, bool], Tuple[F16Model, Simulator]] = {}


def get_simulator(model: Optional[F16Model] = None, method: str = "rk4",
                  compiled: bool = True) -> Simulator:
    """A shared simulator per (model, method): integrators are built once."""
    model = model if model is not None else get_model()
    key = (id(model), method, compiled)
    hit = _SIMULATORS.get(key)
    if hit is None or hit[0] is not model:
        hit = _SIMULATORS[key] = (model, Simulator(model, method, compiled))
    return hit[1]


def time_grid(duration_s: float, dt_s: float) -> np.ndarray:
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise InputError(f"duration must be positive, got {duration_s}")
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise InputError(f"time step must be positive, got {dt_s}")
    n_float = duration_s / dt_s
    if n_float > MAX_STEPS:
        raise InputError(f"a run of {duration_s:g} s at {dt_s:g} s is {n_float:.3g} steps, more "
                         f"than the {MAX_STEPS:,} one run may take (about "
                         f"{MAX_STEPS * 29 * 8 / 1e9:.1f} GB of results); split it into "
                         f"shorter runs")
    n = int(round(n_float))
    if n < 1 or abs(n * dt_s - duration_s) > 1e-9 * max(1.0, duration_s):
        raise InputError(f"duration {duration_s} s is not a whole number of {dt_s} s steps")
    return np.arange(n + 1) * dt_s


def simulate(op, duration_s: float = 30.0, dt_s: float = 0.01, *,
             inputs: Optional[Schedule] = None, offsets: Optional[np.ndarray] = None,
             faults: Iterable[ActuatorFault] = (), method: str = "rk4",
             simulator: Optional[Simulator] = None,
             check_envelope: bool = True, envelope: str = "strict") -> SimulationResult:
    """Simulate the plant from a trimmed operating point.

    Parameters
    ----------
    op : OperatingPoint
        Start (aircraft at trim, actuators at the trim positions).
    duration_s, dt_s : float
        Length of the run and sample (and RK4 step) interval, s.
    inputs : Schedule, optional
        Piecewise-constant offsets from the trimmed command.
    offsets : array (n, 4), optional
        Command offsets at each of the n = duration / dt samples (added to ``inputs``).
    faults : iterable of ActuatorFault
    method : {"rk4", "cvodes"}
    simulator : Simulator, optional
        Reuse this one (default: the shared simulator of ``op.model``).

    check_envelope : bool
        Stop with an error where the run leaves the aerodynamic data or diverges
        (default True; False returns the run as computed).
    envelope : {"strict", "warn", "auto"}
        Outside the aerodynamic data (with ``check_envelope``): "strict" (default)
        raises; "warn" completes the run with ``extrapolated`` True and the place in
        ``envelope_note``; "auto" warns on the lo-fi model (the textbook defines its
        tables' linear extrapolation) and raises on the hi-fi model (which holds the
        coefficients at the tables' edges). A diverged run raises whatever the policy
        (:data:`toolbox.flight.validity.ENVELOPE_POLICIES`).

    Raises
    ------
    SimulationError (an InputError)
        When the run leaves the aerodynamic data (lo-fi: alpha outside -10..45 deg, beta
        outside -30..30 deg; hi-fi: alpha -20..45 deg, where the flap tables end, beta
        -30..30 deg, elevator -25..25 deg) or a state becomes non-finite: the message
        names the variable, the limit and the time. CVODES failures are one line too.
    """
    t = time_grid(duration_s, dt_s)
    n = t.size - 1
    if method == "rk4" and dt_s > MAX_RK4_DT_S:
        raise InputError(f"time step {dt_s:g} s is too long for fixed-step RK4: the actuators' "
                         f"20.2 1/s lag makes RK4 unstable beyond {2.785 / 20.2:.3f} s and "
                         f"inaccurate well before; use dt <= {MAX_RK4_DT_S:g} s or --method cvodes")
    sim = simulator if simulator is not None else get_simulator(op.model, method)
    if sim.model is not op.model:
        raise InputError("the simulator was built for another model than the operating point's")
    cmd = np.tile(np.asarray(op.u, float), (n, 1))
    if inputs is not None:
        cmd = cmd + inputs.sample(t[:-1])
    if offsets is not None:
        off = np.asarray(offsets, float)
        if off.shape != (n, 4):
            raise InputError(f"offsets must be ({n}, 4) for {duration_s} s at {dt_s} s, "
                             f"got {off.shape}")
        cmd = cmd + off
    flt = fault_input(tuple(faults), t[:-1], op.model.channels)
    extrapolate = check_envelope and extrapolation_allowed(op.model, envelope)
    z, y, s = sim.run(op.z, cmd, flt, dt_s, extrapolate=extrapolate)
    note = None
    if check_envelope:
        # a diverged run is NaN: an error, never rows. Outside the tables the hi-fi
        # model holds its coefficients at the edges (no model defines that) and the
        # lo-fi model extrapolates them linearly (as its textbook does): refused unless
        # the policy lets the run go on, flagged then
        outside, diverged = run_departure(op.model, t, z, s)
        if outside is not None and not extrapolate:
            hint = ("; --envelope warn completes it anyway" if envelope != "strict" else "")
            raise SimulationError(f"the simulation left the aerodynamic data: {outside}; the "
                                  f"model is not valid beyond (shorten --duration or reduce "
                                  f"the inputs{hint})")
        if diverged is not None:
            raise SimulationError(diverged)
        note = outside
    return SimulationResult(t, z, y, s, np.vstack([cmd, cmd[-1:]]), op.model,
                            extrapolated=note is not None, envelope_note=note)


def _batch_worker(job):
    params, engine, actuators, aero, lef, z0, cmd, flt, dt_s = job
    sim = get_simulator(get_model(params, engine, actuators, aero, lef), "rk4")
    return sim.states_batch(z0, cmd, flt, dt_s)


def simulate_batch(op, duration_s: float = 30.0, dt_s: float = 0.01, *,
                   offsets: Optional[np.ndarray] = None,
                   faults: Optional[Sequence[Iterable[ActuatorFault]]] = None,
                   runs: Optional[int] = None, workers: Optional[int] = 1, executor=None,
                   block: int = 64, progress: Optional[bool] = None) -> np.ndarray:
    """Many RK4 runs from one operating point in one call; returns states ``(B, n + 1, nz)``.

    Runs are vectorised in blocks of ``block`` (a CasADi ``map`` of the compiled chunk)
    and the blocks spread over processes (``workers``) or any ``executor``. Results do
    not depend on the number of workers or the block size.

    Parameters
    ----------
    offsets : array (B, n, 4), optional
        Command offsets per run and sample (e.g. input noise).
    faults : sequence of B fault lists, optional
    runs : int, optional
        Number of runs when neither offsets nor faults give it.
    """
    from toolbox.parallel import parallel_map

    t = time_grid(duration_s, dt_s)
    n = t.size - 1
    if offsets is not None:
        offsets = np.asarray(offsets, float)
        if offsets.ndim != 3 or offsets.shape[1:] != (n, 4):
            raise InputError(f"offsets must be (runs, {n}, 4), got {offsets.shape}")
    sizes = {len(offsets) if offsets is not None else None,
             len(faults) if faults is not None else None, runs}
    sizes.discard(None)
    if len(sizes) != 1:
        raise InputError("give the number of runs through offsets, faults or runs, consistently")
    B = sizes.pop()
    if B < 1:
        raise InputError("a batch needs at least one run")
    model = op.model
    cmd = np.broadcast_to(np.asarray(op.u, float), (B, n, 4)).copy()
    if offsets is not None:
        cmd += offsets
    flt = np.empty((B, n, 12))
    for b in range(B):
        flt[b] = fault_input(tuple(faults[b]) if faults is not None else (), t[:-1],
                             model.channels)
    jobs = [(model.params, model.engine, model.with_actuators, model.aero,
             model.lef_mode or "dynamic", op.z, cmd[i:i + block],
             flt[i:i + block], dt_s) for i in range(0, B, block)]
    parts = parallel_map(_batch_worker, jobs, executor=executor, workers=workers, chunksize=1,
                         desc="simulate", progress=progress)
    return np.concatenate(parts, axis=0)
