"""Flying the range: a configuration in, a run (or a batch of runs) out.

:class:`RangeConfig` names the true aircraft (aerodynamics, uncertainty ranges), the
designer's model, the flight condition, the base FCS modes, the manoeuvres, the
turbulence and wind, the sensors, the failures and the run length (a TOML scenario reads
into one, :mod:`toolbox.flight.scenario`). :func:`fly` flies one seed and returns a
:class:`RangeResult` (``to_pandas()``, ``plot()``); :func:`simulate_scenario_batch` flies
many seeds through the campaign machinery (:func:`toolbox.parallel.parallel_map`, seeds
from :func:`toolbox.parallel.run_rng`, so the numbers do not depend on the workers) and
returns the measurements and the truth an FDI campaign needs.

Each run draws, in this order from ``run_rng(seed, index)``: the true aircraft's
uncertainty, the turbulence, the sensor biases and noise, then its sensor units (scale
factors, noise levels, delays: :meth:`toolbox.flight.sensors.SensorSuite.draw_run`) and
its actuator units (bandwidth, rate limit, load effect:
:class:`toolbox.flight.actuators.ActuatorRange`). The unit draws come last, so the
earlier streams are those of a range without them; with ``actuators.enabled = false``
and the sensors' tolerances zero (:meth:`SensorSuite.without_draws`) a run is the same
to the last bit as one of a range that does not draw units.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Dict, Optional, Tuple

import numpy as np

from models.f16 import F16Model, get_model
from toolbox.errors import InputError
from toolbox.flight.actuators import ActuatorRange
from toolbox.flight.control import (DESIGN_POINTS, MEAS_NAMES, MODE_NAMES, PILOT_NAMES,
                                    get_design, reference_vector)
from toolbox.flight.failures import (SURFACES, ActuatorFailure, SensorFailure,
                                     actuator_inputs, sensor_inputs)
from toolbox.flight.manoeuvres import Manoeuvre, pilot_script
from toolbox.flight.sensors import DISPLAY_UNITS, TO_MODEL, SensorSuite
from toolbox.flight.truth import NOMINAL_UNC, UNC_NAMES
from toolbox.flight.turbulence import Turbulence, Wind
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")

AERO_MODELS = ("lofi", "hifi")
#: default uncertainty of the true aircraft (uniform, +- half-widths about nominal)
DEFAULT_UNCERTAINTY = {"mass_scale": 0.05, "jx_scale": 0.10, "jy_scale": 0.10,
                       "jz_scale": 0.10, "jxz_scale": 0.10, "dxcg": 0.02,
                       "cx_scale": 0.05, "cy_scale": 0.05, "cz_scale": 0.05,
                       "cl_scale": 0.10, "cm_scale": 0.10, "cn_scale": 0.10}
#: what a run may not leave: (variable, lower, upper, unit, what)
FLIGHT_LIMITS = (("vt", 150.0, 1500.0, "ft/s", "the flight envelope flown here"),
                 ("alt", 0.0, 50000.0, "ft", "the atmosphere and engine tables"))


@dataclass(frozen=True)
class Uncertainty:
    """Half-widths of the uniform draws about nominal (see :data:`DEFAULT_UNCERTAINTY`);
    ``enabled=False`` flies the nominal aircraft (the designer's model)."""

    half_widths: Tuple[Tuple[str, float], ...] = tuple(DEFAULT_UNCERTAINTY.items())
    enabled: bool = True

    def __post_init__(self):
        for k, v in self.half_widths:
            if k not in UNC_NAMES:
                raise InputError(f"unknown uncertainty {k!r}; choose one of {', '.join(UNC_NAMES)}")
            lim = 0.1 if k == "dxcg" else 0.5
            if not (np.isfinite(v) and 0 <= v <= lim):
                raise InputError(f"uncertainty {k} half-width must be within 0..{lim}, got {v}")

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        hw = dict(self.half_widths)
        w = np.array([hw.get(k, 0.0) for k in UNC_NAMES])
        u = rng.uniform(-1.0, 1.0, len(UNC_NAMES))   # always drawn: streams stay aligned
        return NOMINAL_UNC + (w * u if self.enabled else 0.0)


@dataclass(frozen=True)
class RangeConfig:
    """Everything a range run needs (units in the names)."""

    vt_fps: float = 500.0
    alt_ft: float = 15000.0
    heading_deg: float = 0.0
    duration_s: float = 30.0
    dt_s: float = 0.01
    aero: str = "lofi"
    design_aero: str = "lofi"
    #: hi-fi only: the true aircraft's leading-edge flap follows its dynamic law or holds
    #: its trim value
    lef: str = "dynamic"
    modes: Tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    manoeuvres: Tuple[Manoeuvre, ...] = ()
    turbulence: Turbulence = field(default_factory=Turbulence)
    wind: Wind = field(default_factory=Wind)
    sensors: SensorSuite = field(default_factory=SensorSuite)
    actuator_failures: Tuple[ActuatorFailure, ...] = ()
    sensor_failures: Tuple[SensorFailure, ...] = ()
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    design_points: Tuple[Tuple[float, float], ...] = DESIGN_POINTS
    name: str = "range run"
    #: the actuators' stated tolerances, drawn per run (:mod:`toolbox.flight.actuators`)
    actuators: ActuatorRange = field(default_factory=ActuatorRange)

    def __post_init__(self):
        for a in (self.aero, self.design_aero):
            if a not in AERO_MODELS:
                raise InputError(f"unknown aerodynamic model {a!r}; choose lofi or hifi")
        if self.lef not in ("dynamic", "hold"):
            raise InputError(f"unknown leading-edge-flap mode {self.lef!r}; choose dynamic or hold")
        if self.lef == "hold" and self.aero != "hifi":
            raise InputError("lef = 'hold' needs the hi-fi aircraft (aero = 'hifi')")
        if not (np.isfinite(self.duration_s) and 0 < self.duration_s <= 3600):
            raise InputError(f"duration_s must be within (0, 3600] s, got {self.duration_s}")
        if not (np.isfinite(self.dt_s) and 0 < self.dt_s <= 0.02):
            raise InputError(f"dt_s must be within (0, 0.02] s, got {self.dt_s}")
        if self.duration_s < 2 * self.dt_s:
            raise InputError(f"duration_s must cover at least two steps of {self.dt_s} s")
        if not (np.isfinite(self.heading_deg) and -360 <= self.heading_deg <= 360):
            raise InputError(f"heading_deg must be within -360..360, got {self.heading_deg}")
        if len(self.modes) != len(MODE_NAMES) or any(m not in (0, 1) for m in self.modes):
            raise InputError(f"modes must be {len(MODE_NAMES)} flags 0/1 ({', '.join(MODE_NAMES)})")

    @property
    def steps(self) -> int:
        return int(round(self.duration_s / self.dt_s))


def aircraft_model(aero: str, lef: str = "dynamic") -> F16Model:
    """The thrust-engine F-16 with actuators and the given aerodynamics (hi-fi: with the
    leading-edge flap ``lef`` "dynamic" or "hold")."""
    if aero == "lofi":
        return get_model()
    try:
        return get_model(aero=aero, lef=lef)
    except TypeError:
        raise InputError(f"the {aero} aerodynamics are not available in this build") from None


class _Prepared:
    """The per-configuration pieces shared by all seeds: models, design, trim, inputs."""

    def __init__(self, cfg: RangeConfig):
        from toolbox.flight.closed_loop import get_closed_loop
        from toolbox.flight.trim import trim

        self.cfg = cfg
        self.design_model = aircraft_model(cfg.design_aero)
        self.true_model = aircraft_model(cfg.aero, cfg.lef)
        self.design = get_design(self.design_model, cfg.design_points)
        op = trim(cfg.vt_fps, cfg.alt_ft, model=self.design_model)
        self.op = op
        x0 = op.x.copy()
        x0[5] = np.radians(cfg.heading_deg)
        self.x0, self.u0 = x0, op.u.copy()
        self.sim = get_closed_loop(self.true_model, cfg.dt_s)
        n = cfg.steps
        self.t = np.arange(n + 1) * cfg.dt_s
        self.pilot, self.modes = pilot_script(cfg.manoeuvres, self.t[:-1], cfg.alt_ft,
                                              cfg.heading_deg, cfg.vt_fps, cfg.modes)
        self.act, self.act_flags = actuator_inputs(cfg.actuator_failures, self.t[:-1],
                                                   self.true_model.channels)
        self.p_fixed = (reference_vector(op), self.design.schedule_vector(),
                        cfg.wind.vector())
        self.sim.delay_weights(cfg.sensors.delay_steps(cfg.dt_s))  # delays must fit
        cfg.sensors.period_steps(cfg.dt_s)  # rates must divide the simulation rate

    def run_inputs(self, seed: int, index: int, failures=None, out=None):
        """One run's initial state, step inputs, parameters, uncertainty, sensor flags and
        units (``{"actuators": (3, 4), "sensor_scale", "sensor_noise", "sensor_delay_steps":
        (16,)}``); ``failures`` ``(actuator_failures, sensor_failures)`` replaces the
        configuration's for this run (the random draws are the same either way); ``out``,
        optional: the ``(n, NU)`` array the step inputs are written to (returned as
        ``U``)."""
        from toolbox.flight.closed_loop import MAX_DELAY_STEPS, NU, U_SLICES
        from toolbox.parallel import run_rng

        cfg = self.cfg
        rng = run_rng(seed, index)
        unc = cfg.uncertainty.draw(rng)
        n = cfg.steps
        gust = cfg.turbulence.sequence(n, cfg.dt_s, cfg.vt_fps, cfg.alt_ft, rng)
        if failures is None:
            s_fail, act = cfg.sensor_failures, self.act
        else:
            a_fail, s_fail = failures
            act = actuator_inputs(a_fail, self.t[:-1], self.true_model.channels)[0]
        s_add, s_upd, s_flags, s_gain, units = sensor_inputs(
            s_fail, self.t[:-1], cfg.sensors, cfg.dt_s, rng, MAX_DELAY_STEPS)
        a_unit = cfg.actuators.draw(rng)
        U = np.empty((n, NU)) if out is None else out
        for name, arr in (("pilot", self.pilot), ("modes", self.modes), ("gust", gust),
                          ("sensor_add", s_add), ("sensor_update", s_upd),
                          ("actuator", act), ("sensor_gain", s_gain)):
            a, b = U_SLICES[name]
            U[:, a:b] = arr
        a, b = U_SLICES["gust_step"]      # each step's gust increment (none at the first)
        U[0, a:b] = 0.0
        np.subtract(gust[1:], gust[:-1], out=U[1:, a:b])
        ref, sched, wind = self.p_fixed
        P = np.r_[ref, sched, unc, wind, self.sim.delay_weights(units["sensor_delay_steps"]),
                  cfg.actuators.run_vector(a_unit)]
        X0 = self.sim.initial_state(self.x0, self.u0, P)
        units = dict(units, actuators=a_unit)
        return X0, U, P, unc, s_flags, units


def _check(model: F16Model, t: np.ndarray, alpha, beta, vt, alt, label: str = "") -> None:
    """Raise InputError at the first sample that diverges or leaves the data."""
    a_lo, a_hi = getattr(model, "alpha_range_deg", (-10.0, 45.0))
    b_lo, b_hi = getattr(model, "beta_range_deg", (-30.0, 30.0))
    checks = [("alpha", np.degrees(alpha), a_lo, a_hi, "deg", f"the {model_aero(model)} aerodynamic data"),
              ("beta", np.degrees(beta), b_lo, b_hi, "deg", f"the {model_aero(model)} aerodynamic data"),
              ("vt", vt, *FLIGHT_LIMITS[0][1:]), ("alt", alt, *FLIGHT_LIMITS[1][1:])]
    first = None
    for var, v, lo, hi, unit, what in checks:
        bad = ~np.isfinite(v) | (v < lo) | (v > hi)
        if bad.any():
            i = int(np.argmax(bad))
            if first is None or i < first[0]:
                first = (i, var, v[i], lo, hi, unit, what)
    if first is None:
        return
    i, var, val, lo, hi, unit, what = first
    where = f"{label}t = {t[min(i, t.size - 1)]:.2f} s"
    if not np.isfinite(val):
        raise InputError(f"the run diverged at {where}: {var} is not finite")
    side = f"below {lo:g}" if val < lo else f"above {hi:g}"
    raise InputError(f"the run left {what} at {where}: {var} = {val:.4g} {unit}, {side} {unit}")


def model_aero(model: F16Model) -> str:
    return getattr(model, "aero", "lofi")


@dataclass(frozen=True)
class RangeResult:
    """One range run: time grid, closed-loop states, the per-step record and flags."""

    config: RangeConfig
    seed: int
    time_s: np.ndarray
    states: np.ndarray
    record: np.ndarray
    pilot: np.ndarray
    modes: np.ndarray
    actuator_flags: np.ndarray
    sensor_flags: np.ndarray
    uncertainty: np.ndarray
    model: F16Model = field(repr=False)

    def to_pandas(self) -> pd.DataFrame:
        """Every state, command, surface, sensor and fault flag, indexed by time (s).

        One row per step (the record is taken at each step's start). Columns: the true aircraft
        (``alt_ft``, ``phi_deg``... air-relative ``vt_fps``, ``alpha_deg``, ``beta_deg``;
        ``nx_g``...), effective surfaces (``thrust_lbf``, ``elevator_deg``...), actuator
        positions (``elevator_pos_deg``...), commands (``cmd_*``), measurements as the
        FCS sees them (``meas_*``, display units), pilot commands (``pilot_*``), modes
        (``mode_*``), air velocity (``air_u_fps``...), fault flags (``fault_<surface>``:
        0 healthy, 1 jam, 2 runaway, 3 float, 4 loe, 5 oscillatory; ``fault_meas_<signal>``:
        1 bias, 2 drift, 3 stuck, 4 noise, 5 scale).
        """
        from models.f16 import OUTPUT_NAMES

        R = self.record
        n = R.shape[0]
        cols: Dict[str, np.ndarray] = {}
        units = {"npos": "ft", "epos": "ft", "alt": "ft", "vt": "fps", "nx": "g", "ny": "g",
                 "nz": "g", "qbar": "psf", "ps": "psf", "mach": ""}
        for j, name in enumerate(OUTPUT_NAMES):
            v = R[:, j]
            if name in ("phi", "theta", "psi", "alpha", "beta"):
                cols[f"{name}_deg"] = np.degrees(v)
            elif name in ("p", "q", "r"):
                cols[f"{name}_dps"] = np.degrees(v)
            else:
                u = units.get(name, "")
                cols[f"{name}_{u}" if u else name] = v
        for j, name in enumerate(("thrust_lbf", "elevator_deg", "aileron_deg", "rudder_deg")):
            cols[name] = R[:, 18 + j]
        m = self.model
        for ch, s in zip((1, 2, 3), SURFACES):
            cols[f"{s}_pos_deg"] = self.states[:n, m.nx + list(m.lagged).index(ch)]
        for j, name in enumerate(MEAS_NAMES):
            suffix = {"deg/s": "dps", "deg": "deg", "ft/s": "fps", "ft": "ft", "g": "g"}[DISPLAY_UNITS[name]]
            cols[f"meas_{name}_{suffix}"] = R[:, 22 + j] / TO_MODEL[name]
        for j, name in enumerate(("thrust_lbf", "elevator_deg", "aileron_deg", "rudder_deg")):
            cols[f"cmd_{name}"] = R[:, 22 + len(MEAS_NAMES) + j]
        for j, name in enumerate(("u", "v", "w")):
            cols[f"air_{name}_fps"] = R[:, 26 + len(MEAS_NAMES) + j]
        pil = self.pilot
        for j, name in enumerate(PILOT_NAMES):
            cols[f"pilot_{name}"] = pil[:, j]
        mod = self.modes
        for j, name in enumerate(MODE_NAMES):
            cols[f"mode_{name}"] = mod[:, j]
        af = self.actuator_flags
        for j, s in enumerate(SURFACES):
            cols[f"fault_{s}"] = af[:, j]
        sf = self.sensor_flags
        for j, name in enumerate(MEAS_NAMES):
            cols[f"fault_meas_{name}"] = sf[:, j]
        return pd.DataFrame(cols, index=pd.Index(self.time_s[:n], name="time_s"))

    def plot(self, path=None):
        """Altitude, airspeed, attitude, rates, surfaces (position and command), gusts,
        with failure windows shaded; returns the figure (saved to ``path`` if given)."""
        from toolbox.flight.range_plot import plot_result

        return plot_result(self, path)


def fly(cfg: RangeConfig, seed: int = 0, index: int = 0,
        prepared: Optional[_Prepared] = None) -> RangeResult:
    """Fly one run of a configuration (run ``index`` of a campaign seeded ``seed``)."""
    prep = prepared if prepared is not None else _Prepared(cfg)
    X0, U, P, unc, s_flags, _ = prep.run_inputs(seed, index)
    def check(k0, rows):   # stop at the first chunk that diverges or leaves the data
        _check(prep.true_model, prep.t[k0:], rows[:, 7], rows[:, 8], rows[:, 6], rows[:, 2])

    X, R = prep.sim.run(X0, U, P, full=True, check=check)
    return RangeResult(cfg, int(seed), prep.t, X, R, prep.pilot, prep.modes, prep.act_flags,
                       s_flags, unc, prep.true_model)


def _check_failures(failures, runs: int):
    """Per-run failures as a list of ``(actuator_failures, sensor_failures)`` tuples."""
    out = []
    if len(failures) != runs:
        raise InputError(f"per-run failures: {len(failures)} entries for {runs} runs")
    for k, f in enumerate(failures):
        try:
            a, s = f
        except (TypeError, ValueError):
            raise InputError(f"per-run failures[{k}] must be a pair (actuator failures, "
                             "sensor failures)") from None
        a, s = tuple(a), tuple(s)
        if not all(isinstance(x, ActuatorFailure) for x in a) or not all(
                isinstance(x, SensorFailure) for x in s):
            raise InputError(f"per-run failures[{k}]: expected ActuatorFailure and "
                             "SensorFailure objects")
        out.append((a, s))
    return out


#: this process's seconds flying, per stage: ``{stage: [wall_s, cpu_s]}`` (see
#: :func:`fly_seconds`)
_FLY_SECONDS: Dict[str, list] = {}


def _clocked(stage: str, w0: float, c0: float) -> Tuple[float, float]:
    w, c = time.perf_counter(), time.process_time()
    acc = _FLY_SECONDS.setdefault(stage, [0.0, 0.0])
    acc[0] += w - w0
    acc[1] += c - c0
    return w, c


def fly_seconds(reset: bool = True) -> Dict[str, Tuple[float, float]]:
    """Wall and CPU seconds this process has spent flying batches of runs since the last
    reset, per stage: ``inputs`` (each run's draws: uncertainty, turbulence, sensor
    errors and units, failure inputs), ``simulate`` (the compiled closed loop),
    ``checks`` (departures from the data, the truth's flags and units)."""
    out = {k: (v[0], v[1]) for k, v in _FLY_SECONDS.items()}
    if reset:
        _FLY_SECONDS.clear()
    return out


def _batch_worker(job):
    cfg, seed, indices = job[:3]
    fails = job[3] if len(job) > 3 else None
    w0, c0 = time.perf_counter(), time.process_time()
    prep = _cached_prepared(cfg)
    from toolbox.flight.closed_loop import NU

    U = np.empty((len(indices), cfg.steps, NU))       # each run's inputs written in place
    parts = [prep.run_inputs(seed, i, None if fails is None else fails[b], out=U[b])
             for b, i in enumerate(indices)]
    X0 = np.stack([p[0] for p in parts])
    P = np.stack([p[2] for p in parts])
    hold = len(job) > 4 and job[4] == "hold"
    w0, c0 = _clocked("inputs", w0, c0)
    with np.errstate(all="ignore"):
        _, R = prep.sim.run_batch(X0, U, P, full=True, keep_states=False)
    w0, c0 = _clocked("simulate", w0, c0)
    dep = np.full(len(indices), np.nan)
    for b, i in enumerate(indices):
        try:
            _check(prep.true_model, prep.t, R[b, :, 7], R[b, :, 8], R[b, :, 6], R[b, :, 2],
                   label=f"run {i} (seed {seed}), ")
        except InputError:
            if not hold:
                raise
            k = _first_bad(prep.true_model, R[b])
            dep[b] = prep.t[k]
            R[b, k:] = R[b, k - 1] if k > 0 else R[b, 0]
    units = {k: np.stack([p[5][k] for p in parts]) for k in parts[0][5]}
    flags = None
    if fails is not None:
        flags = np.stack([actuator_inputs(f[0], prep.t[:-1], prep.true_model.channels)[1]
                          for f in fails])
    _clocked("checks", w0, c0)
    return (R, np.stack([p[4] for p in parts]), np.stack([p[3] for p in parts]), dep, flags,
            units)


def _first_bad(model: F16Model, rec: np.ndarray) -> int:
    """The first step of a record where the run diverged or left the data."""
    a_lo, a_hi = getattr(model, "alpha_range_deg", (-10.0, 45.0))
    b_lo, b_hi = getattr(model, "beta_range_deg", (-30.0, 30.0))
    a, b = np.degrees(rec[:, 7]), np.degrees(rec[:, 8])
    vt, alt = rec[:, 6], rec[:, 2]
    ok = (np.isfinite(rec).all(axis=1) & (a >= a_lo) & (a <= a_hi) & (b >= b_lo) & (b <= b_hi)
          & (vt >= FLIGHT_LIMITS[0][1]) & (vt <= FLIGHT_LIMITS[0][2])
          & (alt >= FLIGHT_LIMITS[1][1]) & (alt <= FLIGHT_LIMITS[1][2]))
    return int(np.argmax(~ok)) if (~ok).any() else rec.shape[0]


_PREP_CACHE: Dict[RangeConfig, _Prepared] = {}


def _cached_prepared(cfg: RangeConfig) -> _Prepared:
    """The prepared pieces of a configuration, kept per process (a worker flying many
    blocks of one configuration trims and builds once)."""
    prep = _PREP_CACHE.get(cfg)
    if prep is None:
        if len(_PREP_CACHE) >= 4:
            _PREP_CACHE.clear()
        prep = _PREP_CACHE[cfg] = _Prepared(cfg)
    return prep


def simulate_scenario_batch(cfg: RangeConfig, seed: int = 0, runs: int = 8, *,
                            workers: Optional[int] = 1, executor=None, block: int = 8,
                            progress: Optional[bool] = None, failures=None,
                            first_index: int = 0, on_departure: str = "raise"
                            ) -> Tuple[np.ndarray, Dict[str, np.ndarray]]:
    """Fly ``runs`` runs of a configuration (runs ``first_index..first_index+runs-1`` of
    campaign ``seed``).

    ``failures``, optional: one ``(actuator_failures, sensor_failures)`` pair per run, which
    replaces the configuration's failures for that run (each run of the batch fails its
    own way; the random draws of a run do not depend on its failures, and a run equals
    :func:`fly` of the configuration with its failures). Then ``truth["actuator_flags"]``
    is ``(runs, n, 3)``.

    ``on_departure``: ``"raise"`` (InputError at the first run that diverges or leaves the
    aerodynamic data or the envelope) or ``"hold"`` (that run's record is held at its last
    valid step from there on, and ``truth["departure_s"]`` gives the time, NaN for runs
    that stayed inside).

    For FDI campaigns: the measurements are what the FCS saw, the truth is what
    happened. Runs are vectorised ``block`` at a time (memory: about 1 kB per step per
    run) and the blocks spread over ``workers`` processes or an ``executor``; the
    numbers do not depend on either.

    Returns
    -------
    measurements : ndarray (runs, n, 16)
        The held sensor outputs (model units: rad, rad/s, ft/s, ft, g, surfaces deg) in
        :data:`~toolbox.flight.control.MEAS_NAMES` order, plus nothing else.
    truth : dict of ndarray
        ``time_s`` (n,), ``meas_names`` (the measurements' order), ``commands`` (runs, n, 4: thrust lbf, elevator, aileron, rudder
        deg, the FCS's), ``surfaces`` (runs, n, 4, effective), ``outputs`` (runs, n, 18,
        the true aircraft's), ``actuator_flags`` (n, 3), ``sensor_flags`` (runs, n, 16), ``pilot`` (n, 9) and
        ``modes`` (n, 4) (the same for every run),
        ``uncertainty`` (runs, 12), the runs' units: ``actuators`` (runs, 3, 4: per
        surface :data:`toolbox.flight.actuators.ACT_PARAM_NAMES`), ``sensor_scale``,
        ``sensor_noise`` (runs, 16: scale factors, noise-sd factors) and
        ``sensor_delay_steps`` (runs, 16).
    """
    from toolbox.parallel import parallel_map

    if runs < 1:
        raise InputError("a batch needs at least one run")
    if int(first_index) < 0:
        raise InputError(f"first_index must be >= 0, got {first_index}")
    if on_departure not in ("raise", "hold"):
        raise InputError(f"on_departure must be 'raise' or 'hold', got {on_departure!r}")
    fails = None if failures is None else _check_failures(failures, runs)
    prep = _cached_prepared(cfg)  # validate (and fail) before spreading work
    i0 = int(first_index)
    jobs = []
    for i in range(0, runs, block):
        j = min(i + block, runs)
        job = (cfg, int(seed), list(range(i0 + i, i0 + j)),
               None if fails is None else fails[i:j], on_departure)
        jobs.append(job)
    parts = parallel_map(_batch_worker, jobs, executor=executor, workers=workers, chunksize=1,
                         desc="range", progress=progress)
    R = np.concatenate([p[0] for p in parts])
    nm = len(MEAS_NAMES)
    truth = {"time_s": np.arange(cfg.steps) * cfg.dt_s, "meas_names": MEAS_NAMES,
             "outputs": R[:, :, :18],
             "surfaces": R[:, :, 18:22], "commands": R[:, :, 22 + nm:26 + nm],
             "actuator_flags": (actuator_inputs(cfg.actuator_failures,
                                                np.arange(cfg.steps) * cfg.dt_s,
                                                aircraft_model(cfg.aero, cfg.lef).channels)[1]
                                if fails is None else np.concatenate([p[4] for p in parts])),
             "sensor_flags": np.concatenate([p[1] for p in parts]),
             "pilot": prep.pilot, "modes": prep.modes,
             "uncertainty": np.concatenate([p[2] for p in parts])}
    for k in parts[0][5]:
        truth[k] = np.concatenate([p[5][k] for p in parts])
    if on_departure == "hold":
        truth["departure_s"] = np.concatenate([p[3] for p in parts])
    return R[:, :, 22:22 + nm], truth


def prepare(cfg: RangeConfig) -> _Prepared:
    """The shared pieces of a configuration (reuse across :func:`fly` calls)."""
    return _Prepared(cfg)


def batch_summary(cfg: RangeConfig, measurements: np.ndarray, truth: Dict[str, np.ndarray],
                  seed: int) -> pd.DataFrame:
    """One row per run of :func:`simulate_scenario_batch`: the largest altitude, heading
    and airspeed errors against the references, the alpha range and the uncertainty."""
    y = truth["outputs"]
    pil = truth["pilot"]
    ref = {k: pil[:, PILOT_NAMES.index(k)] for k in ("alt_ft", "psi_deg", "vt_fps")}
    dpsi = (np.degrees(y[:, :, 5]) - ref["psi_deg"] + 180.0) % 360.0 - 180.0
    df = pd.DataFrame({
        "seed": seed, "run": np.arange(y.shape[0]),
        "max_alt_error_ft": np.abs(y[:, :, 2] - ref["alt_ft"]).max(axis=1),
        "max_heading_error_deg": np.abs(dpsi).max(axis=1),
        "max_vt_error_fps": np.abs(y[:, :, 6] - ref["vt_fps"]).max(axis=1),
        "min_alpha_deg": np.degrees(y[:, :, 7]).min(axis=1),
        "max_alpha_deg": np.degrees(y[:, :, 7]).max(axis=1),
        "max_abs_beta_deg": np.degrees(np.abs(y[:, :, 8])).max(axis=1),
    })
    for j, k in enumerate(UNC_NAMES):
        df[k] = truth["uncertainty"][:, j]
    return df.set_index("run")


def select_measurements(measurements: np.ndarray, names=("phi", "theta", "psi", "p", "q", "r"),
                        every: int = 1, display_units: bool = True) -> np.ndarray:
    """Some measured signals of :func:`simulate_scenario_batch`, every ``every``-th step,
    in display units (deg, deg/s, ft/s, ft, g) by default: e.g. the FDI residual
    generators' outputs ``(phi, theta, psi, p, q, r)`` in deg and deg/s, shape
    ``(runs, n // every, len(names))``."""
    idx = []
    for nme in names:
        if nme not in MEAS_NAMES:
            raise InputError(f"unknown measured signal {nme!r}; choose from {', '.join(MEAS_NAMES)}")
        idx.append(MEAS_NAMES.index(nme))
    if int(every) < 1:
        raise InputError(f"every must be a positive whole number, got {every}")
    out = np.asarray(measurements, float)[:, int(every) - 1::int(every)][:, :, idx]
    if display_units:
        out = out / np.array([TO_MODEL[n] for n in names])
    return out
