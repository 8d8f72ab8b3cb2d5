"""JSBSim's F-16 as the true aircraft: an aircraft no one here wrote.

The open flight dynamics engine JSBSim (PyPI ``jsbsim``, LGPL) ships an F-16
(``aircraft/f16``, GPL), loaded here at run time from the installed package - never
copied. A run (:func:`fly_jsbsim`) flies a :class:`~toolbox.flight.range.RangeConfig`:

* the flight condition: JSBSim's own trim (``do_trim``, full, gear up) at ``vt_fps``,
  ``alt_ft`` and the heading, with the scenario's mean wind (its shear is not modelled);
* JSBSim's Milspec turbulence (``atmosphere/turb-type`` 3) at the scenario's severity
  (light, moderate, severe: probability of exceedance 1e-2, 1e-3, 1e-5; wind at 20 ft
  15, 30, 45 kt), seeded per run (``simulation/randomseed`` from
  :func:`toolbox.parallel.run_rng`);
* the scenario's manoeuvres through JSBSim's own fly-by-wire FCS (``fcs="jsbsim"``): a
  pilot (:class:`JSBSimPilot`) turns the range's pilot script - altitude, heading, bank
  and airspeed holds, load-factor and roll-rate commands - into JSBSim's stick and
  throttle inputs (normalised stick: about -4 g per unit of pitch stick and 130 deg/s
  per unit of roll stick, both measured on this aircraft), at 50 Hz; or through
  faultcast's own FCS and actuators writing JSBSim's surfaces (``fcs="faultcast"``,
  :mod:`toolbox.flight.jsbsim_fcs`);
* faultcast's actuator failures (jam, runaway, float, loss of effectiveness,
  oscillatory) injected into the very properties JSBSim's aerodynamics reads -
  ``fcs/elevator-pos-rad``, ``fcs/aileron-pos-rad``, ``fcs/rudder-pos-rad``: from
  onset each is write-protected against the FCS and set by the failure law every step.
  A jam, runaway or float moves the surface at faultcast's actuator rate limit; a loss
  of effectiveness or an oscillation acts on the position the FCS computed one step
  before (0.01 s), since the FCS writes its surfaces inside JSBSim's step;
* faultcast's sensors (:class:`~toolbox.flight.sensors.SensorSuite`: bias, noise, rate,
  delay per signal, drawn from the run's generator) on JSBSim's states.

Sign conventions: JSBSim's elevator and rudder follow the textbook (positive elevator
pitches nose down, positive rudder yaws left); its aileron is the opposite (positive
rolls right), so the aileron changes sign on the way to faultcast's units
(:data:`SURFACE_PROPS`; checked in the tests against JSBSim's own responses).

The log of a run (:meth:`JSBSimRun.to_log`) is in the flight log format
(:mod:`toolbox.flightlog.format`): the commands are those of JSBSim's FCS to its
surfaces (the inputs of its surface actuators), the throttle JSBSim's.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from itertools import chain
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from toolbox.errors import InputError
from toolbox.flight.jsbsim_inject import RATE_LIMIT_DPS, _Injector, _outside  # noqa: F401

__all__ = ["jsbsim_available", "JSBSimF16", "JSBSimPilot", "JSBSimRun", "fly_jsbsim",
           "jsbsim_trim", "SURFACE_PROPS", "TURBULENCE_LEVELS"]

#: surface -> (property the aerodynamics reads, the FCS's unlimited command (norm),
#: the FCS's position before the aerodynamics' property (norm), full deflection rad,
#: sign from JSBSim to the textbook)
SURFACE_PROPS: Dict[str, Tuple[str, str, str, float, float]] = {
    "elevator": ("fcs/elevator-pos-rad", "fcs/pitch-scheduler-switch", "fcs/elevator-pos-norm",
                 0.436, 1.0),
    "aileron": ("fcs/aileron-pos-rad", "fcs/roll-rate-command", "fcs/roll-rate-command",
                0.375, -1.0),
    "rudder": ("fcs/rudder-pos-rad", "fcs/yaw-scheduler", "fcs/rudder-pos-norm", 0.524, 1.0),
}
#: severity -> (Milspec probability-of-exceedance index, wind at 20 ft, kt)
TURBULENCE_LEVELS = {"none": (0, 0.0), "light": (3, 15.0), "moderate": (4, 30.0),
                     "severe": (6, 45.0)}
KT_TO_FPS = 1.6878098571


def jsbsim_available() -> Optional[str]:
    """None when the jsbsim package imports, else the reason."""
    try:
        import jsbsim  # noqa: F401
    except ImportError as exc:
        return f"the jsbsim package is not installed (pip install 'faultcast[jsbsim]'): {exc}"
    return None


def _require():
    why = jsbsim_available()
    if why is not None:
        raise InputError(why)
    import jsbsim

    return jsbsim


#: JSBSim property of each measured signal (MEAS_NAMES order up to nz) and the factor to
#: faultcast's model units
STATE_PROPS = (("p", "velocities/p-rad_sec"), ("q", "velocities/q-rad_sec"),
               ("r", "velocities/r-rad_sec"), ("phi", "attitude/phi-rad"),
               ("theta", "attitude/theta-rad"), ("psi", "attitude/psi-rad"),
               ("alpha", "aero/alpha-rad"), ("beta", "aero/beta-rad"),
               ("vt", "velocities/vt-fps"), ("alt", "position/h-sl-ft"),
               ("nx", "accelerations/Nx"), ("ny", "accelerations/Ny"),
               ("nz", "accelerations/Nz"))


def _reader(getters):
    """One function returning ``tuple(g() for g in getters)``, its calls written out."""
    names = [f"g{i}" for i in range(len(getters))]
    src = (f"lambda {', '.join(f'{n}={n}' for n in names)}: "
           f"({', '.join(n + '()' for n in names)},)")
    return eval(src, {"__builtins__": {}}, dict(zip(names, getters)))   # noqa: S307


class JSBSimF16:
    """One JSBSim executive with the installed F-16 loaded (reused across runs).

    Parameters
    ----------
    dt_s : float
        JSBSim's integration step and the sample interval of the record.
    """

    def __init__(self, dt_s: float = 0.01):
        jsbsim = _require()
        self.jsbsim = jsbsim
        old = os.environ.get("JSBSIM_DEBUG")
        os.environ["JSBSIM_DEBUG"] = "0"     # no start-up banner on stdout
        try:
            fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
        finally:
            if old is None:
                os.environ.pop("JSBSIM_DEBUG", None)
            else:
                os.environ["JSBSIM_DEBUG"] = old
        fdm.set_debug_level(0)
        if not fdm.load_model("f16"):
            raise InputError("JSBSim could not load its f16 aircraft from "
                             f"{jsbsim.get_default_root_dir()}")
        fdm.set_dt(float(dt_s))
        self.fdm = fdm
        self.dt_s = float(dt_s)
        pm = fdm.get_property_manager()
        self.nodes = {s: pm.get_node(p[0]) for s, p in SURFACE_PROPS.items()}
        for s, node in self.nodes.items():
            if node is None:
                raise InputError(f"JSBSim's f16 has no property {SURFACE_PROPS[s][0]}")
        # the per-step reads and writes by node (a name lookup costs more than the step),
        # the reads as bound methods; the record's columns: 0-12 the states (STATE_PROPS),
        # 13-15 the aerodynamics' surface positions (rad), 16-18 the FCS's commands (norm),
        # 19 the thrust, 20-21 the FCS's elevator and rudder positions (norm; the
        # aileron's is its command), read only when a failure may hold a surface
        names = [p for _, p in STATE_PROPS] + [SURFACE_PROPS[s][0] for s in SURFACE_PROPS] + [
            SURFACE_PROPS[s][1] for s in SURFACE_PROPS] + [
            "propulsion/engine/thrust-lbs", "fcs/elevator-pos-norm", "fcs/rudder-pos-norm"]
        self.read_nodes = [pm.get_node(p) for p in names]
        self.hdot_node = pm.get_node("velocities/h-dot-fps")
        self.write_nodes = [pm.get_node(p) for p in ("fcs/elevator-cmd-norm",
                                                    "fcs/aileron-cmd-norm",
                                                    "fcs/throttle-cmd-norm")]
        if any(nd is None for nd in self.read_nodes + self.write_nodes + [self.hdot_node]):
            raise InputError("JSBSim's f16 lacks a property this adapter reads")
        self.getters = [nd.get_double_value for nd in self.read_nodes]
        # the whole record of a step in one call, as a tuple (20 or 22 bound reads
        # without a loop or a list in between: this call is most of the adapter's cost)
        self.read_all = _reader(self.getters)
        self.read_free = _reader(self.getters[:20])
        self.read_names = tuple(names)

    def read_by_name(self) -> None:
        """Make this executive's step loop read its record property by property by name
        (``fdm[name]``, JSBSim's own lookup) instead of by the cached nodes: slower, the
        reference the node reads are checked against (bench.jsbsim, the tests)."""
        fdm, names = self.fdm, self.read_names
        self.read_all = lambda: tuple(fdm[p] for p in names)
        self.read_free = lambda: tuple(fdm[p] for p in names[:20])

    # ------------------------------------------------------------------ set-up
    def reset(self, vt_fps: float, alt_ft: float, heading_deg: float = 0.0,
              wind_ne_fps=(0.0, 0.0), turbulence: str = "none", seed: int = 0) -> Dict[str, float]:
        """Trim at the condition (gear up, engine running) and set the atmosphere; the
        trim's figures (alpha, elevator, thrust, throttle, weight, cg)."""
        fdm = self.fdm
        self.unlock_all()
        if turbulence not in TURBULENCE_LEVELS:
            raise InputError(f"unknown turbulence severity {turbulence!r} for JSBSim; choose "
                             f"one of {', '.join(TURBULENCE_LEVELS)}")
        fdm["simulation/randomseed"] = int(seed) % (2 ** 31 - 1)
        fdm["atmosphere/turb-type"] = 0
        fdm["atmosphere/wind-north-fps"] = float(wind_ne_fps[0])
        fdm["atmosphere/wind-east-fps"] = float(wind_ne_fps[1])
        fdm["ic/h-sl-ft"] = float(alt_ft)
        fdm["ic/vt-fps"] = float(vt_fps)
        fdm["ic/gamma-deg"] = 0.0
        fdm["ic/psi-true-deg"] = float(heading_deg) % 360.0
        for k in ("fcs/elevator-cmd-norm", "fcs/aileron-cmd-norm", "fcs/rudder-cmd-norm"):
            fdm[k] = 0.0
        fdm["gear/gear-cmd-norm"] = 0.0
        fdm["gear/gear-pos-norm"] = 0.0
        fdm.run_ic()
        fdm.get_propulsion().init_running(-1)
        fdm["gear/gear-cmd-norm"] = 0.0
        fdm["gear/gear-pos-norm"] = 0.0
        try:
            fdm.do_trim(1)
        except Exception as exc:    # jsbsim.TrimFailureError
            raise InputError(f"JSBSim's F-16 does not trim at {vt_fps:g} ft/s, {alt_ft:g} ft: "
                             f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
        level, w20 = TURBULENCE_LEVELS[turbulence]
        if level:
            fdm["atmosphere/turb-type"] = 3
            fdm["atmosphere/turbulence/milspec/severity"] = level
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_ft_sec"] = w20 * KT_TO_FPS
        return self.trim_figures()

    def trim_figures(self) -> Dict[str, float]:
        f = self.fdm
        return {"alpha_deg": f["aero/alpha-deg"],
                "elevator_deg": float(np.degrees(f["fcs/elevator-pos-rad"])),
                "thrust_lbf": f["propulsion/engine/thrust-lbs"],
                "throttle": f["fcs/throttle-cmd-norm"], "weight_lbf": f["inertia/weight-lbs"],
                "cg_x_in": f["inertia/cg-x-in"],
                "cg_chord": (f["inertia/cg-x-in"] - f["metrics/aero-rp-x-in"]) / 12.0
                / f["metrics/cbarw-ft"],
                "mach": f["velocities/mach"], "theta_deg": f["attitude/theta-deg"]}

    # ------------------------------------------------------------------ surfaces
    def lock(self, surface: str, value_rad: float) -> None:
        """Hold the aerodynamics' surface property at ``value_rad`` (JSBSim's sign),
        write-protected against the FCS."""
        node = self.nodes[surface]
        attr = self.jsbsim.Attribute.WRITE
        node.set_attribute(attr, True)
        node.set_double_value(float(value_rad))
        node.set_attribute(attr, False)

    def unlock(self, surface: str) -> None:
        self.nodes[surface].set_attribute(self.jsbsim.Attribute.WRITE, True)

    def unlock_all(self) -> None:
        for s in self.nodes:
            self.unlock(s)

    def command_deg(self, surface: str) -> float:
        """The FCS's command to the surface's actuator, textbook deg."""
        _, cmd, _, full, sign = SURFACE_PROPS[surface]
        return float(sign * np.degrees(np.clip(self.fdm[cmd], -1.0, 1.0) * full))

    def intended_rad(self, surface: str) -> float:
        """The surface position JSBSim's FCS computed this step (JSBSim's sign, rad)."""
        _, _, pos, full, _ = SURFACE_PROPS[surface]
        return float(np.clip(self.fdm[pos], -1.0, 1.0) * full)

    def position_deg(self, surface: str) -> float:
        """The position the aerodynamics reads, textbook deg."""
        return float(SURFACE_PROPS[surface][4] * np.degrees(self.fdm[SURFACE_PROPS[surface][0]]))


@dataclass(frozen=True)
class JSBSimPilot:
    """The pilot flying JSBSim's FCS through the range's pilot script: gains of the
    outer loops (units in the names) and the stick scalings measured on JSBSim's F-16."""

    g_per_stick: float = -4.0
    p_dps_per_stick: float = 130.0
    k_alt_g_per_ft: float = 0.003
    k_hdot_g_per_fps: float = 0.02
    k_phi_per_s: float = 2.0
    k_psi_bank_per_deg: float = 1.5
    max_bank_deg: float = 30.0
    k_vt_per_fps: float = 0.01
    ki_vt_per_fps_s: float = 0.002
    #: the rate of the pilot's outer loops (JSBSim's FCS runs at every step)
    pilot_hz: float = 50.0

    def commands(self, state: Dict[str, float], pilot, modes, trim_throttle: float,
                 vt_integral: float) -> Tuple[float, float, float]:
        """(pitch stick, roll stick, throttle) from the state (faultcast units: deg,
        deg/s, ft, ft/s, g) and the pilot's commands/modes at this step."""
        nz_c, p_c, phi_c, _, alt_c, hdot_c, psi_c, vt_c, _ = pilot
        alt_hold, hdg_hold, bank_hold, athr = modes
        if alt_hold:
            nz_c = 1.0 + self.k_alt_g_per_ft * (alt_c - state["alt"]) + self.k_hdot_g_per_fps * (
                hdot_c - state["hdot"])
        nz_c = max(-2.0, min(7.0, nz_c))
        pitch = max(-1.0, min(1.0, (nz_c - state["nz_trim"]) / self.g_per_stick))
        if hdg_hold:
            dpsi = (psi_c - state["psi"] + 180.0) % 360.0 - 180.0
            phi_c = max(-self.max_bank_deg, min(self.max_bank_deg,
                                                self.k_psi_bank_per_deg * dpsi))
        if hdg_hold or bank_hold:
            p_c = self.k_phi_per_s * (phi_c - state["phi"])
        roll = max(-1.0, min(1.0, p_c / self.p_dps_per_stick))
        th = trim_throttle
        if athr:
            th = trim_throttle + self.k_vt_per_fps * (vt_c - state["vt"]) + vt_integral
        return pitch, roll, max(0.0, min(1.0, th))


@dataclass(frozen=True, eq=False)
class JSBSimRun:
    """One JSBSim run: the record in faultcast's units and what it took."""

    config: object
    seed: int
    index: int
    time_s: np.ndarray
    truth: np.ndarray          # (n, 13) JSBSim's states in STATE_PROPS order, model units
    measurements: np.ndarray   # (n, 16) MEAS_NAMES order, model units (surfaces deg)
    commands: np.ndarray       # (n, 4) throttle, elevator, aileron, rudder deg (FCS)
    positions: np.ndarray      # (n, 3) true surface positions, textbook deg
    thrust_lbf: np.ndarray     # (n,) JSBSim's thrust
    failures: Tuple = ()
    trim: Dict[str, float] = field(default_factory=dict)
    step_s: float = 0.0        # seconds inside JSBSim's own stepping
    total_s: float = 0.0       # seconds for the whole run
    #: when the run left the designer's aerodynamic data (alpha -10..45, beta +-30 deg)
    #: or the envelope (150..1500 ft/s, 0..50,000 ft); the record stops there
    departure_s: Optional[float] = None
    load_s: float = 0.0        # seconds loading the aircraft (JSBSim's own)
    trim_s: float = 0.0        # seconds in JSBSim's trim (its own)
    #: (n, 3) the positions JSBSim's FCS computed at each step (textbook deg): what the
    #: aerodynamics reads unless a failure holds the surface
    intended: Optional[np.ndarray] = None

    @property
    def jsbsim_s(self) -> float:
        """JSBSim's own time: loading, trimming and stepping."""
        return self.load_s + self.trim_s + self.step_s

    def to_log(self, extras: bool = True) -> pd.DataFrame:
        """The run in the flight log format (plus, with ``extras``, JSBSim's states, surface
        positions and thrust as ``jsbsim_`` columns)."""
        from toolbox.flight.control import MEAS_NAMES
        from toolbox.flight.failures import SURFACES
        from toolbox.flightlog.convert import DEG_SIGNALS, failure_label_columns
        from toolbox.flightlog.format import POSITION_COLUMNS, SENSOR_COLUMNS

        out = {"time_s": self.time_s}
        inv = {v: k for k, v in SENSOR_COLUMNS.items()}
        for j, name in enumerate(MEAS_NAMES[:13]):
            v = self.measurements[:, j]
            out[inv[name]] = np.degrees(v) if name in DEG_SIGNALS else v
        out["throttle"] = self.commands[:, 0]
        for j, s in enumerate(SURFACES):
            out[f"{s}_cmd_deg"] = self.commands[:, 1 + j]
        for j, (col, name) in enumerate(POSITION_COLUMNS.items()):
            out[col] = self.measurements[:, MEAS_NAMES.index(name)]
        dt = float(self.config.dt_s)
        fin = {s: float(self.positions[-1, j]) for j, s in enumerate(SURFACES)}
        at_onset = {}
        for f in self.failures:
            k = max(int(round(f.onset_s / dt)) - 1, 0)
            for s in f.surfaces:
                at_onset[s] = float(self.positions[min(k, len(self.positions) - 1),
                                                   SURFACES.index(s)])
        lim = {s: (-np.degrees(SURFACE_PROPS[s][3]), np.degrees(SURFACE_PROPS[s][3]))
               for s in SURFACES}
        onset, kind, target, size, value = failure_label_columns(self.failures, (), fin,
                                                                 at_onset, lim)
        n = self.time_s.size
        out.update({"fault_onset_s": np.full(n, np.nan if onset is None else onset),
                    "fault_kind": [kind or ""] * n, "fault_target": [target or ""] * n,
                    "fault_size": np.full(n, np.nan if size is None else size),
                    "fault_value": np.full(n, np.nan if value is None else value)})
        if not extras:
            return pd.DataFrame(out)
        for j, (name, _) in enumerate(STATE_PROPS):
            v = self.truth[:, j]
            out[f"jsbsim_{name}"] = v
        for j, s in enumerate(SURFACES):
            out[f"jsbsim_{s}_pos_deg"] = self.positions[:, j]
        out["jsbsim_thrust_lbf"] = self.thrust_lbf
        return pd.DataFrame(out)


def _record(rows, width: int) -> np.ndarray:
    """The step loop's tuples as one ``(steps, width)`` array."""
    return np.fromiter(chain.from_iterable(rows), float, len(rows) * width).reshape(-1, width)


def jsbsim_trim(vt_fps: float = 500.0, alt_ft: float = 15000.0) -> Dict[str, float]:
    """JSBSim's F-16 trimmed level at a condition (still air): alpha, elevator, thrust,
    throttle, weight, cg (inches and fraction of the chord behind the reference point)."""
    return JSBSimF16(0.01).reset(vt_fps, alt_ft)


def fly_jsbsim(cfg, seed: int = 0, index: int = 0, *, failures: Optional[Sequence] = None,
               fcs: str = "jsbsim", pilot: JSBSimPilot = JSBSimPilot(),
               executive: Optional[JSBSimF16] = None) -> JSBSimRun:
    """Fly one run of ``cfg`` (run ``index`` of campaign ``seed``) on JSBSim's F-16.

    ``failures``: actuator failures replacing the configuration's (sensor failures are
    not flown on JSBSim). ``fcs``: ``"jsbsim"`` (JSBSim's own FCS) or ``"faultcast"``
    (faultcast's law and actuators writing JSBSim's surfaces:
    :mod:`toolbox.flight.jsbsim_fcs`).
    ``executive``: by default a new one (a reused executive carries its FCS's state
    from the previous run).
    """
    from toolbox.flight.control import MEAS_NAMES
    from toolbox.flight.failures import SURFACES
    from toolbox.flight.manoeuvres import pilot_script
    from toolbox.parallel import run_rng

    t_start = time.perf_counter()
    if fcs not in ("jsbsim", "faultcast"):
        raise InputError(f"--fcs {fcs}: JSBSim flies with its own FCS (--fcs jsbsim) or "
                         "faultcast's (--fcs faultcast)")
    fails = tuple(cfg.actuator_failures if failures is None else failures)
    if failures is None and cfg.sensor_failures:
        raise InputError("sensor failures are not flown on JSBSim; leave them out of the "
                         "scenario or fly --truth range")
    t0 = time.perf_counter()
    # a fresh executive per run: JSBSim's FCS keeps state (integrators, lags) across a
    # reset, so only a new one makes a run depend on its seed alone
    ex = executive or JSBSimF16(cfg.dt_s)
    load_s = time.perf_counter() - t0
    if abs(ex.dt_s - cfg.dt_s) > 1e-12:
        raise InputError("the JSBSim executive's step differs from the scenario's dt_s")
    rng = run_rng(seed, index)
    jseed = int(rng.integers(1, 2 ** 31 - 1))
    wind = cfg.wind.vector()[:2]
    sev = getattr(cfg.turbulence, "severity", "none")
    t0 = time.perf_counter()
    trim = ex.reset(cfg.vt_fps, cfg.alt_ft, cfg.heading_deg, wind, sev, jseed)
    trim_s = time.perf_counter() - t0
    n = cfg.steps
    t = np.arange(n) * cfg.dt_s
    P, M = pilot_script(cfg.manoeuvres, t, cfg.alt_ft, cfg.heading_deg, cfg.vt_fps, cfg.modes)
    # sensors: biases then noise from the run's generator
    specs = cfg.sensors.ordered()
    delay = cfg.sensors.delay_steps(cfg.dt_s)
    period = cfg.sensors.period_steps(cfg.dt_s)
    nm = len(MEAS_NAMES)
    bias = rng.standard_normal(nm) * np.array([s.bias_sd for s in specs])
    noise = rng.standard_normal((n, nm)) * np.array([s.noise_sd for s in specs])
    fdm = ex.fdm
    th_trim = trim["throttle"]
    nz_trim = fdm["accelerations/Nz"]
    step_s = 0.0
    # without a failure the aerodynamics reads the FCS's positions: no need to read both
    getters = ex.getters if fails else ex.getters[:20]
    read = ex.read_all if fails else ex.read_free
    hdot = ex.hdot_node.get_double_value
    w_pitch, w_roll, w_th = (nd.set_double_value for nd in ex.write_nodes)
    consts = np.array([[np.degrees(SURFACE_PROPS[s][3]), SURFACE_PROPS[s][4]] for s in SURFACES])
    r2d = 180.0 / np.pi
    dt = float(cfg.dt_s)
    pl = pilot
    kh, khd, gps, kphi, kpsi = (pl.k_alt_g_per_ft, pl.k_hdot_g_per_fps, pl.g_per_stick,
                                pl.k_phi_per_s, pl.k_psi_bank_per_deg)
    bmax, pps, kv, kiv = pl.max_bank_deg, pl.p_dps_per_stick, pl.k_vt_per_fps, pl.ki_vt_per_fps_s
    every = max(1, int(round(1.0 / (pl.pilot_hz * dt))))
    nr = len(getters)
    rec = []                                 # the record: each step's tuple of reads
    put = rec.append                         # (flattened once after the run)
    ths = []                                 # the throttle of each pilot step
    vt_int = 0.0
    th = th_trim
    last_pitch = last_roll = last_th = None  # the pilot's last writes (write on change)
    run = fdm.run
    clock = time.perf_counter
    a_lo, a_hi, b_hi = np.radians(-10.0), np.radians(45.0), np.radians(30.0)
    departure = None
    fc = None
    if fcs == "faultcast":
        from toolbox.flight.jsbsim_fcs import fly_faultcast_loop

        fc = fly_faultcast_loop(ex, cfg, trim, P, M, fails, bias, noise, delay, period)
        V, step_s = fc["V"], fc["step_s"]
    else:
        # per pilot step the commands and modes it reads, as one flat tuple
        script = iter(list(zip(*[P[::every, j].tolist() for j in (0, 1, 2, 4, 5, 6, 7)],
                               *[M[::every, j].tolist() for j in range(4)])))
        injector = _Injector(ex, fails, dt, consts) if fails else None
        m = n                                    # samples recorded
        for k in range(n):
            v = read()
            put(v)
            if not k % every:
                # the envelope (checked at the pilot's rate; the record is cut at the first
                # sample outside it below)
                if not (a_lo <= v[6] <= a_hi and -b_hi <= v[7] <= b_hi and 150.0 <= v[8] <= 1500.0
                        and 0.0 <= v[9] <= 50000.0):
                    m = k + 1
                    break
                # the pilot (JSBSimPilot's loops, inlined: this loop is the adapter's cost)
                (nz_c, p_c, phi_c, alt_c, hdot_c, psi_c, vt_c, alt_hold, hdg_hold, bank_hold,
                 athr) = next(script)
                if alt_hold:
                    nz_c = 1.0 + kh * (alt_c - v[9]) + khd * (hdot_c - hdot())
                pitch = (nz_c - nz_trim) / gps
                pitch = 1.0 if pitch > 1.0 else -1.0 if pitch < -1.0 else pitch
                if hdg_hold:
                    dpsi = (psi_c - v[5] * r2d + 180.0) % 360.0 - 180.0
                    phi_c = kpsi * dpsi
                    phi_c = bmax if phi_c > bmax else -bmax if phi_c < -bmax else phi_c
                if hdg_hold or bank_hold:
                    p_c = kphi * (phi_c - v[3] * r2d)
                roll = p_c / pps
                roll = 1.0 if roll > 1.0 else -1.0 if roll < -1.0 else roll
                th = th_trim
                if athr:
                    th = th_trim + kv * (vt_c - v[8]) + vt_int
                    vt_int += kiv * (vt_c - v[8]) * dt * every
                    vt_int = 0.5 if vt_int > 0.5 else -0.5 if vt_int < -0.5 else vt_int
                th = 1.0 if th > 1.0 else 0.0 if th < 0.0 else th
                if pitch != last_pitch:
                    w_pitch(pitch)
                    last_pitch = pitch
                if roll != last_roll:
                    w_roll(roll)
                    last_roll = roll
                if th != last_th:
                    w_th(th)
                    last_th = th
                ths.append(th)
            # failures act on the step about to be flown (t[k] .. t[k] + dt)
            if injector is not None:
                injector.step(t[k], v)
            t0 = clock()
            ok = run()
            step_s += clock() - t0
            if not ok:
                m = k + 1
                if _outside(_record(rec, nr)).any():
                    break
                raise InputError(f"JSBSim stopped at t = {t[k]:.2f} s")
        V = _record(rec, nr)[:m]
    bad = _outside(V)
    if bad.any():
        departure = int(np.argmax(bad))
        n = departure
        t = t[:n]
        V = V[:n]
        if n < 2:
            raise InputError("the JSBSim run left the aerodynamic data at t = 0 s")
    truth = V[:, :13].copy()
    sgn, full_deg = consts[:, 1], consts[:, 0]
    pos = sgn * np.degrees(V[:, 13:16])
    if fc is not None:        # faultcast's law: its commands, its actuators' positions
        cmd = np.column_stack([fc["throttle"][:n], fc["commands"][:n]])
        intended = fc["intended"][:n].copy()
    elif fails:
        thr = np.repeat(np.asarray(ths, float), every)[:n]
        cmd = np.column_stack([thr, sgn * np.clip(V[:, 16:19], -1, 1) * full_deg])
        intended = sgn * np.clip(V[:, [20, 17, 21]], -1, 1) * full_deg
    else:       # JSBSim's surface scale: the position is the FCS's (norm x full deflection)
        thr = np.repeat(np.asarray(ths, float), every)[:n]
        cmd = np.column_stack([thr, sgn * np.clip(V[:, 16:19], -1, 1) * full_deg])
        intended = pos.copy()
    thrust = V[:, 19].copy()
    # JSBSim's heading runs 0..360 deg: continuous about the initial heading
    h0 = np.radians(cfg.heading_deg)
    truth[:, 5] = np.unwrap(truth[:, 5])
    truth[:, 5] -= 2 * np.pi * np.round((truth[0, 5] - h0) / (2 * np.pi))
    ex.unlock_all()
    # sensors: delay (whole steps), sample-and-hold at their rate, bias and noise
    true_meas = np.column_stack([truth, pos])
    rows = np.arange(n)[:, None]
    held_at = (rows // period[None, :]) * period[None, :]     # sample-and-hold
    src = np.maximum(held_at - delay[None, :], 0)               # then the delay
    cols = np.arange(nm)[None, :]
    scale = np.array([np.radians(1.0) if name in ("p", "q", "r", "phi", "theta", "psi",
                                                  "alpha", "beta") else 1.0
                      for name in MEAS_NAMES])
    meas = true_meas[src, cols] + (bias[None, :] + noise[held_at, cols]) * scale
    return JSBSimRun(cfg, int(seed), int(index), t, truth, meas, cmd, pos, thrust, fails, trim,
                     step_s, time.perf_counter() - t_start,
                     None if departure is None else float(departure * dt), load_s, trim_s,
                     intended)
