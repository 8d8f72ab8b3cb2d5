"""F-16 actuator-fault detection and isolation campaigns (source ch. 3-4).

Plugs the F-16 plant (:mod:`toolbox.fdi.residuals.plant`) into the model-independent harness
(:mod:`toolbox.fdi.thesis.campaign`), the chi-square test (:mod:`toolbox.fdi.decision.detection`) and signature
isolation (:mod:`toolbox.fdi.isolation.signatures`).

Workflow::

    cfg = FDIConfig(vt_fps=500, alt_ft=15000)          # the flight condition and test
    cal = calibrate(cfg)                               # fault-free V, thresholds, A+
    df = run_fdi_campaign(cfg, cal, make_specs(...))   # one row per run

:func:`calibrate` uses seeds of its own (never a campaign's): fault-free runs give the
open-loop residual covariance ``V`` (the source estimates it the same way) and the
isolation thresholds tau_h, tau_l (max and min over the runs plus a margin); *training*
runs of each fault code (lock-in-place at the default stuck position, onset 5 s) give
the signatures from which ``A+`` is built. Campaign runs use other seeds, onsets and
stuck positions.

Where the aircraft leaves the aerodynamic data's range (alpha outside -10..45 deg or
``|beta|`` > 30 deg) the model is no longer valid; from there on the measurements are held
at their last valid value and the run records its ``departure_s``.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache, partial
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from models.f16.parameters import RAD2DEG
from toolbox.fdi.thesis.campaign import (NO_FAULT, RunOutcome, RunSpec, fault_free_specs, make_specs, outcome_from_detection, run_campaign)
from toolbox.fdi.decision.detection import chi2_detect, estimate_covariance
from toolbox.errors import InputError
from toolbox.fdi.thesis.faults import (ACTUATOR_FAULT_TYPES, DEFAULT_LOCK_FRACTION, FAULT_CODES,
                            SENSOR_FAULT_TYPES, SensorFault, apply_sensor_faults, code_faults)
from toolbox.fdi.isolation.signatures import (ResidualThresholds, build_isolator, characteristics,
                               signatures_from_runs, thresholds_from_fault_free)
from toolbox.parallel import run_rng
from toolbox.fdi.residuals.plant import RESIDUAL_OUTPUTS, FDIPlant, NoiseModel
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")

RESIDUAL_KINDS = ("open-loop", "kalman")
CALIBRATION_SEED = 2 ** 31 - 1
TRAINING_SEED = 2 ** 31 - 2
ALPHA_VALID_DEG = (-10.0, 45.0)
BETA_VALID_DEG = 30.0


@dataclass(frozen=True)
class FDIConfig:
    """Flight condition, simulation and test settings of a fault study.

    Parameters
    ----------
    vt_fps, alt_ft, xcg, engine : flight condition and model (default: the source's)
    gamma_deg, turn_rate_dps, pull_up_dps, heng_slugft2_s : further trim conditions and
        the engine's angular momentum (see :func:`toolbox.flight.trim.trim`)
    duration_s, dt_s : run length and RK4 step, s
    noise : NoiseModel
        Plant noise (input noise calibrated to the source's +-2 deg phi band by default;
        its ``sample_s`` is also the residual sample time).
    window : int
        Window of the chi-square statistic in samples (the source's N = 5, giving
        N p = 30 degrees of freedom).
    pf : float
        False-alarm probability of one test (the source's 0.001).
    calibration_runs, training_runs : int
        Fault-free runs for ``V`` and the thresholds; runs per code for the signatures.
    threshold_margin : float
        Isolation thresholds: fault-free max (min) plus this fraction of the range.
    isolation_span_s : float or None
        Residual characteristics over the ``isolation_span_s`` seconds from the detection
        time (None: the whole run, as the source; see the isolation study for why a
        short span separates the codes better).
    keep : str
        Rule for the kept characteristics (see :func:`toolbox.fdi.isolation.signatures.build_isolator`).
    negative_bank : bool
        Also train signatures on locks at -0.9 of the limit (a second bank, for faults
        at negative positions and hard-overs to the lower limit). At each alarm every
        bank isolates; among banks that name a fault the nearest (``A+ R`` closest to a
        code) decides.
    decision : {"chi2", "cusum", "glr"}
        Decision rule on the residual (:mod:`toolbox.fdi.decision.rules`); ``window`` is the
        chi-square window or the GLR's longest window.
    false_alarms_per_hour : float, optional
        Budget of alarm episodes per fault-free flight hour: the threshold follows from
        the residual's law and the test rate (one test per sample). Required for
        ``cusum`` and ``glr``; for ``chi2`` it replaces ``pf``. The budget holds for
        white residuals (Kalman innovations); the open-loop residual is not white.
    aero, lef : str
        The aircraft of the plant and of the designer's model: ``"lofi"`` (the source's)
        or ``"hifi"`` (NASA TP-1538 with the leading-edge flap, ``lef`` dynamic or hold).
    isolation : {"signatures", "fit"}
        ``signatures``: the source's residual signatures and ``A+`` (trained on locks);
        ``fit``: one bounded fit per fault hypothesis through the nonlinear model at the
        first alarm (:mod:`toolbox.fdi.isolation.hypotheses`; nothing trained on faults; a few
        seconds per alarm).
    """

    vt_fps: float = 500.0
    alt_ft: float = 15000.0
    xcg: float = 0.30
    engine: str = "thrust"
    gamma_deg: float = 0.0
    turn_rate_dps: float = 0.0
    pull_up_dps: float = 0.0
    heng_slugft2_s: float = 160.0
    duration_s: float = 30.0
    dt_s: float = 0.01
    noise: NoiseModel = field(default_factory=NoiseModel)
    window: int = 5
    pf: float = 0.001
    calibration_runs: int = 200
    training_runs: int = 20
    threshold_margin: float = 0.1
    isolation_span_s: Optional[float] = 0.5
    keep: str = "distinct"
    negative_bank: bool = False
    decision: str = "chi2"
    false_alarms_per_hour: Optional[float] = None
    isolation: str = "signatures"
    aero: str = "lofi"
    lef: str = "dynamic"

    def __post_init__(self):
        if int(self.window) != self.window or self.window < 1:
            raise InputError(f"window must be a positive number of samples, got {self.window}")
        if not (0 < self.pf < 1):
            raise InputError(f"pf must be in (0, 1), got {self.pf}")
        if self.window * self.noise.sample_s > self.duration_s:
            raise InputError(f"a window of {self.window} samples ({self.window * self.noise.sample_s:g} s) "
                             f"is longer than the {self.duration_s:g} s run")
        if self.calibration_runs < 10 or self.training_runs < 1:
            raise InputError("need at least 10 calibration runs and 1 training run per code")
        if self.isolation_span_s is not None and not self.isolation_span_s > 0:
            raise InputError(f"isolation_span_s must be positive, got {self.isolation_span_s}")
        from toolbox.fdi.decision.rules import RULES

        if self.decision not in RULES:
            raise InputError(f"unknown decision rule {self.decision!r}; choose one of {', '.join(RULES)}")
        if self.false_alarms_per_hour is not None and not (
                np.isfinite(self.false_alarms_per_hour) and self.false_alarms_per_hour > 0):
            raise InputError(f"the false-alarm budget must be a positive number per hour, "
                             f"got {self.false_alarms_per_hour}")
        if self.isolation not in ("signatures", "fit"):
            raise InputError(f"unknown isolation {self.isolation!r}; choose signatures or fit")
        if self.decision != "chi2" and self.false_alarms_per_hour is None:
            raise InputError(f"the {self.decision} decision needs a false-alarm budget per hour")

    @property
    def sample_s(self) -> float:
        return self.noise.sample_s


def chi2_decision(cfg: FDIConfig, n_channels: int) -> Tuple[float, float]:
    """The chi2 rule's per-test false-alarm probability and the threshold it gives for
    ``n_channels`` at the configuration's budget (``cfg.decision == "chi2"``, a budget per
    hour): what :func:`detect_residuals` tests with, for a design to compute once (SciPy's
    statistics and a root search) and keep."""
    from toolbox.fdi.decision.detection import chi2_threshold
    from toolbox.fdi.decision.rules import Decision
    from scipy import stats

    p = int(n_channels)
    rule = Decision(cfg.decision, float(cfg.false_alarms_per_hour), cfg.sample_s, int(cfg.window))
    eta = rule.threshold(p)
    pf = float(stats.chi2.sf(eta, cfg.window * p))
    if not pf > 0:
        raise InputError(f"a budget of {cfg.false_alarms_per_hour:g} false alarms per hour "
                         "gives a test probability below what a float can hold")
    return pf, float(chi2_threshold(pf, int(cfg.window) * p))


def detect_residuals(cfg: FDIConfig, residuals: np.ndarray, V: np.ndarray, *,
                     arm_time_s: float = 0.0, decision: Optional[Tuple[float, float]] = None):
    """The configuration's decision rule on residuals ``(n, p)`` or ``(B, n, p)``.

    Returns a :class:`toolbox.fdi.decision.detection.DetectionResult` for every rule (for CUSUM
    and GLR ``dof`` is the number of channels and ``pf`` the per-sample false-alarm
    probability the budget implies), so isolation and the campaign summaries treat all
    rules alike. ``decision``: the chi2 rule's ``(pf, threshold)`` for these residuals'
    channels as :func:`chi2_decision` gives them, if computed already.
    """
    from toolbox.fdi.decision.rules import Decision
    from toolbox.fdi.decision.detection import DetectionResult, as_residuals

    if cfg.false_alarms_per_hour is None:
        return chi2_detect(residuals, V, dt_s=cfg.sample_s, window=cfg.window, pf=cfg.pf,
                           t0_s=cfg.sample_s, arm_time_s=arm_time_s)
    r = as_residuals(residuals, missing=True)
    p = r.shape[-1]
    if cfg.decision == "chi2":
        pf, eps = chi2_decision(cfg, p) if decision is None else decision
        return chi2_detect(residuals, V, dt_s=cfg.sample_s, window=cfg.window, pf=pf,
                           t0_s=cfg.sample_s, arm_time_s=arm_time_s, threshold=eps)
    rule = Decision(cfg.decision, float(cfg.false_alarms_per_hour), cfg.sample_s, int(cfg.window))
    res = rule.detect(residuals, V, arm_time_s=arm_time_s, t0_s=cfg.sample_s)
    alarms = np.atleast_2d(res.alarms)
    first = np.array([int(np.argmax(a)) if a.any() else -1 for a in alarms])
    t_first = np.where(first >= 0, cfg.sample_s + cfg.sample_s * first, np.nan)
    pf = float(cfg.false_alarms_per_hour) * cfg.sample_s / 3600.0
    one = np.ndim(res.alarms) == 1
    return DetectionResult(res.statistic, float(res.threshold), int(p), pf,
                           1 if cfg.decision == "cusum" else int(cfg.window), cfg.sample_s,
                           cfg.sample_s, float(arm_time_s),
                           bool(first[0] >= 0) if one else first >= 0,
                           int(first[0]) if one else first,
                           float(t_first[0]) if one else t_first)


# ------------------------------------------------------------------ plant per process
@lru_cache(maxsize=8)
def plant_for(cfg: FDIConfig) -> FDIPlant:
    """The trimmed plant of a configuration (built once per process)."""
    from models.f16 import F16Parameters, get_model
    from toolbox.flight.trim import trim

    model = get_model(F16Parameters(xcg=cfg.xcg, heng_slugft2_s=cfg.heng_slugft2_s),
                      cfg.engine, True, cfg.aero, cfg.lef)
    op = trim(cfg.vt_fps, cfg.alt_ft, gamma_deg=cfg.gamma_deg, turn_rate_dps=cfg.turn_rate_dps,
              pull_up_dps=cfg.pull_up_dps, model=model)
    return FDIPlant(op, cfg.duration_s, cfg.dt_s, cfg.noise)


def spec_faults(spec: RunSpec):
    """The actuator faults of a run specification.

    ``magnitude`` means: lock, the stuck position as a fraction of the actuator's upper
    limit (negative: of the lower limit; NaN: the default 0.9); hard-over, the direction
    (+1 or -1; NaN: +1); loss of effectiveness, the remaining gain (NaN: 0.5); float,
    nothing.
    """
    if spec.fault_code == NO_FAULT or spec.fault_type in SENSOR_FAULT_TYPES:
        return ()
    if spec.fault_type not in ACTUATOR_FAULT_TYPES:
        raise InputError(f"unknown fault type {spec.fault_type!r}; choose one of "
                         f"{', '.join(ACTUATOR_FAULT_TYPES + SENSOR_FAULT_TYPES)}")
    mag = spec.magnitude
    faults = code_faults(spec.fault_code, spec.fault_type, spec.onset_s)
    if spec.fault_type == "lock":
        frac = DEFAULT_LOCK_FRACTION if np.isnan(mag) else float(mag)
        if not (-1.0 <= frac <= 1.0):
            raise InputError(f"lock magnitude is a fraction of the limit in [-1, 1], got {frac}")
        lim = {"elevator": 25.0, "aileron": 21.5, "rudder": 30.0}
        faults = tuple(replace(f, value=frac * lim[f.channel]) for f in faults)
    elif spec.fault_type == "hardover":
        d = 1.0 if np.isnan(mag) else float(np.sign(mag) or 1.0)
        faults = tuple(replace(f, value=d) for f in faults)
    elif spec.fault_type == "loe":
        g = 0.5 if np.isnan(mag) else float(mag)
        faults = tuple(replace(f, value=g) for f in faults)
    return faults


def spec_sensor_faults(spec: RunSpec):
    """The sensor fault of a run: ``fault_code`` names the output (phi, theta, psi, p, q,
    r) and ``magnitude`` is the bias (deg, deg/s; NaN: 1) or the drift rate (per s; NaN:
    0.1); ``stuck`` freezes the output at its value at onset."""
    if spec.fault_type not in SENSOR_FAULT_TYPES:
        return ()
    if spec.fault_code not in RESIDUAL_OUTPUTS:
        raise InputError(f"a sensor fault names one of the outputs {', '.join(RESIDUAL_OUTPUTS)}, "
                         f"got {spec.fault_code!r}")
    default = {"bias": 1.0, "drift": 0.1, "stuck": 0.0}[spec.fault_type]
    mag = default if np.isnan(spec.magnitude) else float(spec.magnitude)
    return (SensorFault(spec.fault_code, spec.fault_type, spec.onset_s, mag),)


def _valid_measurements(plant: FDIPlant, Y: np.ndarray, Z_alpha_beta: np.ndarray):
    """Hold measurements after the aircraft leaves the data range; departure times."""
    a, b = Z_alpha_beta[..., 0], Z_alpha_beta[..., 1]
    lo, hi = getattr(plant.model, "alpha_range_deg", ALPHA_VALID_DEG)
    b_lo, b_hi = getattr(plant.model, "beta_range_deg", (-BETA_VALID_DEG, BETA_VALID_DEG))
    bad = ~(np.isfinite(Y).all(axis=-1) & (a >= lo) & (a <= hi) & (b >= b_lo) & (b <= b_hi))
    dep = np.full(Y.shape[0], np.nan)
    for i in np.nonzero(bad.any(axis=1))[0]:
        k = int(np.argmax(bad[i]))
        dep[i] = plant.time_s[k]
        Y[i, k:] = Y[i, k - 1] if k > 0 else plant.nominal[0]
    return Y, dep


def simulate_runs(cfg: FDIConfig, specs: Sequence[RunSpec]):
    """Measured outputs (B, n, 6), open-loop residuals and departure times of runs."""
    plant = plant_for(cfg)
    for s in specs:
        if abs(s.duration_s - cfg.duration_s) > 1e-9:
            raise InputError(f"run duration {s.duration_s} s differs from the study's "
                             f"{cfg.duration_s} s")
    rngs = [run_rng(s.seed, s.index) for s in specs]
    faults = [spec_faults(s) for s in specs]
    Y, ab = plant.measurements(rngs, faults, with_alpha_beta=True)
    Y, dep = _valid_measurements(plant, Y, ab * RAD2DEG)
    for i, s in enumerate(specs):
        sf = spec_sensor_faults(s)
        if sf:
            Y[i] = apply_sensor_faults(Y[i], plant.time_s, RESIDUAL_OUTPUTS, sf)
    return Y, plant.open_loop_residuals(Y), dep


# ------------------------------------------------------------------ calibration
@dataclass(frozen=True, eq=False)
class FDICalibration:
    """Everything a campaign needs that comes from calibration runs (picklable)."""

    config: FDIConfig
    V_open_loop: np.ndarray
    S_kalman: np.ndarray
    thresholds: ResidualThresholds
    signatures: Dict[str, np.ndarray]
    isolator: Any
    surface_std_deg: float
    trim: Dict[str, float]
    #: further signature banks (negative stuck positions) when ``config.negative_bank``
    extra_isolators: tuple = ()

    @property
    def isolators(self) -> tuple:
        return (self.isolator,) + tuple(self.extra_isolators)

    def V(self, residual: str) -> np.ndarray:
        if residual == "open-loop":
            return self.V_open_loop
        if residual == "kalman":
            return self.S_kalman
        raise InputError(f"unknown residual generator {residual!r}; choose open-loop or kalman")

    def thresholds_frame(self) -> pd.DataFrame:
        return pd.DataFrame({"tau_h": self.thresholds.tau_h, "tau_l": self.thresholds.tau_l},
                            index=pd.Index(RESIDUAL_OUTPUTS, name="residual"))


def _r_all(cfg: FDIConfig, thresholds, R: np.ndarray, start_s) -> np.ndarray:
    """Residual characteristics of one run (or a batch with one start time): over the
    ``isolation_span_s`` seconds from ``start_s`` (the detection time), or the whole run."""
    if start_s is None or np.isnan(start_s):
        return characteristics(R, thresholds)
    to = None if cfg.isolation_span_s is None else start_s + cfg.isolation_span_s
    return characteristics(R, thresholds, dt_s=cfg.sample_s, from_s=start_s, to_s=to,
                           t0_s=cfg.sample_s)


def _residual_block(job):
    cfg, specs = job
    return simulate_runs(cfg, specs)[1]


def calibrate(cfg: FDIConfig = FDIConfig(), progress: Optional[bool] = None,
              workers: Optional[int] = 1) -> FDICalibration:
    """Fault-free covariance, isolation thresholds and A+ for one configuration.

    The result depends only on ``cfg`` (its own seeds), not on ``workers``; it is cached
    per configuration within a process.
    """
    return _calibrate(cfg, 1 if workers is None else int(workers), progress)


@lru_cache(maxsize=8)
def _calibrate(cfg: FDIConfig, workers: int, progress: Optional[bool]) -> FDICalibration:
    from toolbox.parallel import parallel_map

    plant = plant_for(cfg)
    free = fault_free_specs(CALIBRATION_SEED, cfg.calibration_runs, cfg.duration_s)
    blocks = [(cfg, free[i:i + 50]) for i in range(0, len(free), 50)]
    R = np.concatenate(parallel_map(_residual_block, blocks, workers=workers, chunksize=1,
                                    desc="calibration", progress=progress,
                                    weights=[len(b[1]) for b in blocks], unit="run"))
    V = estimate_covariance(R, names=RESIDUAL_OUTPUTS)
    thr = thresholds_from_fault_free(R, margin=cfg.threshold_margin, names=RESIDUAL_OUTPUTS)
    names12 = [f"{n}{hl}" for hl in ("H", "L") for n in RESIDUAL_OUTPUTS]
    sig, iso = _signature_bank(cfg, V, thr, 0.9, TRAINING_SEED, names12)
    extra = ()
    if cfg.negative_bank:
        extra = (_signature_bank(cfg, V, thr, -0.9, TRAINING_SEED - 1, names12)[1],)
    op = plant.op
    return FDICalibration(cfg, V, np.asarray(plant.kalman.S), thr, sig, iso,
                          plant.surface_std_deg, op.summary(), extra)


def _signature_bank(cfg: FDIConfig, V, thr, stuck_fraction: float, seed: int, names12):
    """Signatures of every code from training locks at ``stuck_fraction`` of the limit
    (onset 5 s; characteristics from the first alarm after it) and their isolator."""
    train = make_specs(seed, cfg.training_runs, list(FAULT_CODES), ("lock",), (5.0,),
                       (stuck_fraction,), duration_s=cfg.duration_s)
    _, Rt, _ = simulate_runs(cfg, train)
    det = detect_residuals(cfg, Rt, V, arm_time_s=5.0)
    ra = np.stack([_r_all(cfg, thr, Rt[i], det.detection_time_s[i]) for i in range(len(train))])
    by_code = {c: ra[[i for i, s in enumerate(train) if s.fault_code == c]] for c in FAULT_CODES}
    sig = signatures_from_runs(by_code)
    return sig, build_isolator(sig, keep=cfg.keep, names=names12)


# ------------------------------------------------------------------ runs
def alarm_times(det, every: Optional[int] = None) -> np.ndarray:
    """Times (s) at which a single run's statistic crosses the threshold upwards; with
    ``every``, also every ``every`` samples while it stays above (a long alarm episode
    is re-examined, so a fault that starts during a false alarm is not missed)."""
    st = np.nan_to_num(det.statistic, nan=-np.inf) > det.threshold
    up = st & ~np.r_[False, st[:-1]]
    if every is None:
        k = np.nonzero(up)[0]
    else:
        k = []
        last = -np.inf
        for i in np.nonzero(st)[0]:
            if up[i] or i - last >= every:
                k.append(i)
                last = i
        k = np.asarray(k, int)
    return det.t0_s + det.dt_s * k


def _isolate_alarms(cfg: FDIConfig, cal: FDICalibration, R_open: np.ndarray, det):
    """Isolation after each alarm in turn: characteristics over ``isolation_span_s`` from
    the alarm; an alarm whose characteristics point to no fault is dismissed (a false
    alarm) and the next one is tried (within a long alarm episode, every window).
    Returns (R_all, IsolationResult, time)."""
    times = alarm_times(det, every=cfg.window)
    ra = iso = None
    for t in times:
        ra = _r_all(cfg, cal.thresholds, R_open, t)
        results = [b.isolate(ra) for b in cal.isolators]
        named = [r for r in results if r.code not in (NO_FAULT, "ambiguous")]
        if named:
            return ra, min(named, key=lambda r: r.distance), t
        iso = results[0]
    if iso is None:
        ra = _r_all(cfg, cal.thresholds, R_open, None)
        iso = cal.isolator.isolate(ra)
    return ra, iso, np.nan


@lru_cache(maxsize=4)
def hypothesis_bank_for(cfg: FDIConfig):
    """The hypothesis-fit isolator of a configuration (built once per process)."""
    from toolbox.fdi.isolation.hypothesis_fit import HypothesisBank

    return HypothesisBank(plant_for(cfg))


#: fault codes of the lock hypotheses (the source's Table 3 subsets)
_LOCK_CODES = {tuple(s for s, on in zip(("elevator", "aileron", "rudder"), v) if on): c
               for c, v in FAULT_CODES.items()}


def fit_isolation(cfg: FDIConfig, Y: np.ndarray, det) -> Dict[str, Any]:
    """Hypothesis-fit isolation of one run at its first alarm that leaves room for the
    fit's window: the chosen hypothesis (as a source fault code where it is a lock), its
    parameters with standard deviations, the runner-up and the log Bayes factor between
    them, and the plausible hypotheses (evidence within the margin of the best's); when
    more than one is plausible, ``ambiguous`` is true and the run is isolated as
    ``"ambiguous"``."""
    bank = hypothesis_bank_for(cfg)
    for t in alarm_times(det):
        k0, k1 = bank.window(t)
        if k0 >= 1 and k1 <= Y.shape[0]:
            res = bank.fit(Y, t)
            h = res.best.hypothesis
            code = _LOCK_CODES.get(h.targets, h.name) if h.kind == "lock" else h.name
            runner = res.runner_up
            return {"isolated_as": "ambiguous" if res.ambiguous else code,
                    "hypothesis": h.name, "params": list(res.best.params),
                    "params_std": list(res.best.params_std), "onset_s": res.best.onset_s,
                    "runner_up": None if runner is None else runner.hypothesis.name,
                    "log_likelihood_ratio": res.log_likelihood_ratio,
                    "ambiguous": res.ambiguous,
                    "plausible": [f.hypothesis.name for f in res.plausible],
                    "ambiguity_margin": res.ambiguity_margin,
                    "glr_vs_none": res.glr_vs_none, "isolation_time_s": float(t)}
    return {"isolated_as": NO_FAULT, "hypothesis": None, "isolation_time_s": float("nan")}


def run_batch(cfg: FDIConfig, cal: FDICalibration, specs: Sequence[RunSpec], *,
              fits: Optional[List[Dict[str, Any]]] = None) -> List[RunOutcome]:
    """Campaign batch function: simulate, detect and isolate every run of ``specs``.

    With ``isolation="fit"``, each run's full hypothesis-fit result
    (:func:`fit_isolation`) is appended to ``fits`` when a list is given."""
    Y, R_open, dep = simulate_runs(cfg, specs)
    plant = plant_for(cfg)
    out: List[RunOutcome] = []
    kinds = {s.residual for s in specs}
    bad = kinds - set(RESIDUAL_KINDS)
    if bad:
        raise InputError(f"unknown residual generator {sorted(bad)[0]!r}; choose open-loop or kalman")
    innov = plant.innovations(Y).innovations if "kalman" in kinds else None
    for i, s in enumerate(specs):
        r = R_open[i] if s.residual == "open-loop" else innov[i]
        det = detect_residuals(cfg, r, cal.V(s.residual))
        onset = s.onset_s if s.faulty else None
        ra, iso, t_iso = _isolate_alarms(cfg, cal, R_open[i], det)
        vals_iso_time = t_iso
        vals = {"departure_s": float(dep[i]), "isolation_time_s": float(vals_iso_time)}
        f_hat = np.asarray(iso.f_hat).ravel()
        for name, v in zip(("f1_hat", "f2_hat", "f3_hat"), f_hat):
            vals[name] = float(v)
        vals["margin"] = float(iso.margin)
        code = str(iso.code)
        if cfg.isolation == "fit":
            fit = fit_isolation(cfg, Y[i], det)
            if fits is not None:
                fits.append(fit)
            code = fit["isolated_as"]
            vals["isolation_time_s"] = fit["isolation_time_s"]
            if fit["hypothesis"] is not None:
                vals["fit_param"] = fit["params"][0] if fit["params"] else float("nan")
                vals["fit_param_std"] = fit["params_std"][0] if fit["params_std"] else float("nan")
                vals["fit_log_lr"] = fit["log_likelihood_ratio"]
        out.append(outcome_from_detection(det, onset, r_all=ra, isolated_as=code, values=vals))
    return out


def run_fdi_campaign(cfg: FDIConfig, cal: FDICalibration, specs: Sequence[RunSpec], *,
                     executor=None, workers: Optional[int] = None, batch_size: int = 50,
                     progress: Optional[bool] = None, store=None) -> pd.DataFrame:
    """Run a campaign of F-16 fault runs; one tidy row per run (see
    :func:`toolbox.fdi.thesis.campaign.run_campaign`; ``store`` streams each finished batch to
    disk and resumes, see :func:`campaign_store`)."""
    return run_campaign(partial(run_batch, cfg, cal), specs, executor=executor,
                        workers=workers, batch_size=batch_size, progress=progress,
                        desc="fault runs", store=store)


def campaign_store(path, cfg: FDIConfig, specs: Sequence[RunSpec], config: Dict[str, Any],
                   resume: bool = False, batch_size: int = 50):
    """A :class:`toolbox.parallel.ChunkStore` for :func:`run_fdi_campaign`: a new folder,
    or (``resume``) the folder of an interrupted run of the same configuration and specs.

    ``config`` (JSON-serialisable: the flags and seed) is kept in the manifest.
    """
    from toolbox.fdi.thesis.campaign import campaign_chunks
    from toolbox.parallel import ChunkStore, fingerprint

    specs = list(specs)
    n_chunks = len(campaign_chunks(specs, batch_size))
    fp = fingerprint((cfg, specs, batch_size))
    if resume:
        return ChunkStore.open(path, fp, n_chunks)
    return ChunkStore.create(path, config, fp, n_chunks, kind="fdi study")
