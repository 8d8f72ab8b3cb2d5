"""System identification from fault-free flight logs: the trim and a linear model of the
aircraft the logs were flown on, from its commands and its motion sensors' responses.

A design built on the designer's linearisation meets an aircraft whose trim and control
power differ from it (JSBSim's F-16 trims at another alpha and elevator; its aileron and
rudder power are about a third and a half of the textbook's). :func:`identify_logs`
learns those differences from fault-free logs only, as the knowledge a design may use
(:class:`~toolbox.fdi.benchmark.knowledge.ModelCorrection`):

* **trim**: each log's mean state, actuator command and outputs over its first
  ``trim_s`` (the flights start trimmed, before the first manoeuvre); the model's trim
  is their median over the logs;
* **inputs**: the commands through the nominal actuators
  (:func:`toolbox.fdi.augmented.actuators.actuator_positions`, from the log's trim), the
  step's mean position - what the design itself feeds its model;
* **measurements**: the aircraft states ``phi theta vt alpha beta p q r`` and the
  specific forces ``ny nz``, each shifted back by its sensor's stated delay, as
  deviations from the log's own trim (which also removes each run's constant sensor
  biases);
* **method**: equation error. The step differences of the states, the states at
  mid-step and the inputs are smoothed by one triangular filter (two boxes of
  ``block_s``) and taken every ``block_s``; for a linear aircraft ``dx/dt = A x + B u + c``
  the smoothed difference over ``dt`` equals ``A`` times the smoothed states plus ``B``
  times the smoothed inputs, exactly, so every row of ``vt alpha beta p q r`` is a
  linear regression on the eight states, the four inputs and a constant (the trim's
  residual offset). Rows ``ny nz`` regress the smoothed outputs on the same states and
  the positions at the step's start. Each row is a Bayesian least-squares fit with the
  designer's linearisation as the prior mean (prior sd the nominal entry's size - or,
  where the designer has a zero, the row's largest entry of its kind - times
  ``prior_scale``: weak where the flights excite an entry, so the data decide wherever the flights excite them, the nominal model where they do not:
  the control table's ``by_data`` says where the posterior sd is under half the prior's);
  the noise variance is the fit's residual variance, and the covariance is inflated by
  ``(1 + rho) / (1 - rho)``, ``rho`` the residuals' lag-one correlation (turbulence
  makes them coloured). The kinematic rows ``phi theta`` stay the designer's.
* **check**: fitted on all but every ``holdout_every``-th log and evaluated on those
  held out: the one-step (``block_s``) error of the rate equations and the multi-step
  error of the linear model flown open loop from the measured state over
  ``horizon_s`` windows driven by the measured commands, nominal beside identified.
  The correction returned is fitted on every log.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from toolbox.errors import DataError, InputError

__all__ = ["IdentifyOptions", "Identification", "identify_logs", "match_noise", "nominal_linear",
           "DYNAMIC_ROWS", "FORCE_ROWS", "INPUTS", "STATE_COLUMNS"]

#: the aircraft states (the augmented filter's order) and the log columns they come from
STATES = ("phi", "theta", "vt", "alpha", "beta", "p", "q", "r")
STATE_COLUMNS = ("phi_deg", "theta_deg", "vt_fps", "alpha_deg", "beta_deg", "p_dps",
                 "q_dps", "r_dps")
#: the rows identified: the force and moment equations, and the measured specific forces
DYNAMIC_ROWS = ("vt", "alpha", "beta", "p", "q", "r")
#: the rows whose unexplained part becomes the correction's white disturbance: the
#: moment equations (the designer's gust model acts on the air-relative velocity only)
NOISE_ROWS = ("p", "q", "r")
FORCE_ROWS = ("ny", "nz")
FORCE_COLUMNS = ("ny_g", "nz_g")
INPUTS = ("thrust", "elevator", "aileron", "rudder")
INPUT_COLUMNS = ("throttle", "elevator_cmd_deg", "aileron_cmd_deg", "rudder_cmd_deg")
#: the regressors of each identified row: the longitudinal rows on the longitudinal
#: states, the lateral ones on the lateral (the state coupling terms stay the
#: designer's: in the closed loop they are confounded with the FCS's own coupling), every
#: row on all four inputs (a surface may act beyond its own axis: JSBSim's ailerons
#: change the lift)
LONGITUDINAL = (("vt", "alpha", "q", "nz"), ("theta", "vt", "alpha", "q"))
LATERAL = (("beta", "p", "r", "ny"), ("phi", "beta", "p", "r"))


def _regressors(row: str) -> np.ndarray:
    """The columns (8 states, then 4 inputs) a row is fitted on."""
    rows, st = LONGITUDINAL if row in LONGITUDINAL[0] else LATERAL
    return np.array([s in st for s in STATES] + [True] * len(INPUTS))


@dataclass(frozen=True)
class IdentifyOptions:
    """How :func:`identify_logs` works (see the module docstring); seconds in the names."""

    trim_s: float = 2.0
    block_s: float = 0.1
    prior_scale: float = 1.0
    holdout_every: int = 4
    horizon_s: float = 1.0

    def __post_init__(self):
        for k in ("trim_s", "block_s", "prior_scale", "horizon_s"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"{k} must be a positive number, got {v}")
        if int(self.holdout_every) < 2:
            raise InputError(f"holdout_every must be at least 2, got {self.holdout_every}")


@dataclass(frozen=True, eq=False)
class Identification:
    """What :func:`identify_logs` found.

    ``correction`` the identified model (the knowledge a design uses); ``nominal`` the
    designer's linearisation (``A B C D`` over :data:`STATES`, :data:`INPUTS` and the
    outputs, ``x_trim u_trim y_trim``); ``sd`` the identified entries' standard
    deviations (same keys, 0 where not identified; ``sd["prior"]`` the prior's);
    ``offset`` each identified row's
    constant (model units per s for the rates, g for the forces); ``residual_sd`` per row;
    ``holdout`` per row: the one-step and multi-step RMS errors on the held-out logs,
    nominal and identified.
    """

    correction: object
    nominal: Dict[str, np.ndarray]
    sd: Dict[str, np.ndarray]
    offset: Dict[str, float]
    residual_sd: Dict[str, float]
    holdout: Optional[pd.DataFrame]
    logs: int
    held_out_logs: int
    samples: int
    seconds: float = 0.0
    options: IdentifyOptions = field(default_factory=IdentifyOptions)

    def control_table(self) -> pd.DataFrame:
        """The control-effectiveness columns: per surface and identified row, the
        nominal and identified entry, its sd and their ratio (rates per s per deg; g per
        deg for the forces)."""
        c = self.correction
        rows = []
        for j, inp in enumerate(INPUTS[1:], start=1):
            for r in DYNAMIC_ROWS:
                i = STATES.index(r)
                nom, idf = self.nominal["B"][i, j], c.matrix("B")[i, j]
                rows.append({"input": inp, "row": f"d{r}/dt", "nominal": nom,
                             "identified": idf, "sd": self.sd["B"][i, j],
                             "ratio": idf / nom if abs(nom) > 1e-12 else np.nan,
                             "by_data": bool(self.sd["B"][i, j]
                                             < 0.5 * self.sd["prior"]["B"][i, j])})
            for r in FORCE_ROWS:
                i = c.outputs.index(r)
                nom, idf = self.nominal["D"][i, j], c.matrix("D")[i, j]
                rows.append({"input": inp, "row": r, "nominal": nom, "identified": idf,
                             "sd": self.sd["D"][i, j],
                             "ratio": idf / nom if abs(nom) > 1e-12 else np.nan,
                             "by_data": bool(self.sd["D"][i, j]
                                             < 0.5 * self.sd["prior"]["D"][i, j])})
        return pd.DataFrame(rows).set_index(["input", "row"])

    def trim_table(self) -> pd.DataFrame:
        """The trim, nominal beside identified (display units: deg, ft/s, lbf, g)."""
        c = self.correction
        rows = []
        for s, x0, x1 in zip(STATES, self.nominal["x_trim"], c.matrix("x_trim")):
            k = 1.0 if s == "vt" else 180 / np.pi
            unit = "fps" if s == "vt" else ("deg" if s in ("phi", "theta", "alpha", "beta")
                                            else "dps")
            rows.append({"quantity": f"{s}_{unit}", "nominal": x0 * k, "identified": x1 * k})
        for s, u0, u1 in zip(INPUTS, self.nominal["u_trim"], c.matrix("u_trim")):
            rows.append({"quantity": f"{s}_{'lbf' if s == 'thrust' else 'deg'}",
                         "nominal": u0, "identified": u1})
        for s in FORCE_ROWS:
            i = c.outputs.index(s)
            rows.append({"quantity": f"{s}_g", "nominal": self.nominal["y_trim"][i],
                         "identified": c.matrix("y_trim")[i]})
        return pd.DataFrame(rows).set_index("quantity")

    def summary(self) -> Dict[str, object]:
        """JSON-ready figures (the calibration folder keeps them)."""
        ct = self.control_table().reset_index()
        out = {"method": "equation error, Bayesian least squares about the designer's "
                         "linearisation, triangular smoothing", "logs": self.logs,
               "held_out_logs": self.held_out_logs, "samples": self.samples,
               "options": {k: getattr(self.options, k) for k in
                           ("trim_s", "block_s", "prior_scale", "holdout_every", "horizon_s")},
               "trim": self.trim_table()["identified"].to_dict(),
               "trim_nominal": self.trim_table()["nominal"].to_dict(),
               "control": ct.to_dict(orient="records"),
               "offset": dict(self.offset), "residual_sd": dict(self.residual_sd),
               "rate_noise": dict(zip(STATES, self.correction.rate_noise)),
               "seconds": self.seconds}
        if self.holdout is not None:
            out["holdout"] = self.holdout.reset_index().to_dict(orient="records")
        return out


def nominal_linear(knowledge):
    """The designer's linearisation at the knowledge's flight condition, restricted to
    :data:`STATES` and the outputs of the augmented filter: ``(A, B, C, D, x_trim,
    u_trim, y_trim, outputs)``."""
    from toolbox.fdi.augmented.model import _OUT_ROW, _STATE_IDX, SIGNALS
    from toolbox.flight.linearize import linearize
    from toolbox.flight.range import aircraft_model
    from toolbox.flight.trim import trim

    op = trim(knowledge.vt_fps, knowledge.alt_ft, model=aircraft_model(knowledge.design_aero))
    lin = linearize(op)
    A0, B0, C0, D0 = (np.asarray(m, float) for m in (lin.A, lin.B, lin.C, lin.D))
    si = list(_STATE_IDX)
    rows = [_OUT_ROW[s] for s in SIGNALS]
    return (A0[np.ix_(si, si)], B0[si], C0[np.ix_(rows, si)], D0[rows], op.x[si].copy(),
            op.u.copy(), np.array([op.y[r] for r in rows]), tuple(SIGNALS))


def _smooth(a: np.ndarray, m: int) -> np.ndarray:
    """Triangular smoothing (two boxes of ``m`` samples, 'valid'), taken every ``m``."""
    from scipy.signal import convolve

    k = np.convolve(np.ones(m), np.ones(m)) / (m * m)
    out = convolve(a, k[:, None], mode="valid")
    return out[::m]


@dataclass
class _LogData:
    x0: np.ndarray        # (8,) the log's trim states
    u0: np.ndarray        # (4,) its trim positions
    y0: np.ndarray        # (9,) its trim outputs (SIGNALS order)
    X: np.ndarray         # (n, 8) state deviations at the samples
    U: np.ndarray         # (n, 4) the step's mean position deviation (step k -> k + 1)
    Us: np.ndarray        # (n, 4) the position at the step's start, deviation
    Yf: np.ndarray        # (n, 2) ny nz deviations
    # regression rows
    phi: np.ndarray       # (nb, 12) smoothed states and inputs
    rate: np.ndarray      # (nb, 8) smoothed state derivative
    phi_out: np.ndarray   # (nb, 12) smoothed states and start positions
    out: np.ndarray       # (nb, 2) smoothed ny nz


def _raw(log, knowledge, view, opts: IdentifyOptions):
    """A log's delayed-back states and forces ``(n, 10)``, commands ``(n, 4)`` and its
    trim (states, commands, the outputs in SIGNALS order)."""
    from toolbox.fdi.augmented.model import SIGNALS
    from toolbox.flight.control import MEAS_NAMES
    from toolbox.flightlog.convert import log_commands, log_measurements

    log.require(STATE_COLUMNS + FORCE_COLUMNS + INPUT_COLUMNS, "the identification reads it")
    dt = float(knowledge.dt_s)
    M = log_measurements(log)
    C = log_commands(log, knowledge.vt_fps, knowledge.alt_ft)
    spec = dict(view.sensors)
    names = STATES + FORCE_ROWS
    delays = {s: int(round(spec[s][3] / dt)) for s in names + tuple(SIGNALS)}
    n = log.steps - max(delays.values())
    k_trim = int(round(opts.trim_s / dt))
    m = max(1, int(round(opts.block_s / dt)))
    if n < max(k_trim, 4 * m) + 2:
        raise DataError(f"log {log.source}: {log.duration_s:.2f} s is too short to identify "
                        f"(needs more than {max(opts.trim_s, 4 * opts.block_s):g} s)")
    raw = np.column_stack([M[delays[s]:delays[s] + n, MEAS_NAMES.index(s)] for s in names])
    if not np.all(np.isfinite(raw)) or not np.all(np.isfinite(C[:n])):
        raise DataError(f"log {log.source}: a state, force or command is missing (NaN)")
    y0 = np.array([float(np.mean(M[delays[s]:delays[s] + k_trim, MEAS_NAMES.index(s)]))
                   for s in SIGNALS])
    cmd = C[:n]
    return raw, cmd, raw[:k_trim, :8].mean(axis=0), cmd[:k_trim].mean(axis=0), y0


def _log_data(raw, cmd, pos, x0, u0, y0, k_trim: int, m: int, dt: float) -> _LogData:
    X = raw[:, :8] - x0
    Yf = raw[:, 8:] - raw[:k_trim, 8:].mean(axis=0)
    U = 0.5 * (pos[:-1] + pos[1:]) - u0
    Us = pos[:-1] - u0
    dX = np.diff(X, axis=0) / dt
    Xh = 0.5 * (X[1:] + X[:-1])
    phi = _smooth(np.hstack([Xh, U[:-1]]), m)
    rate = _smooth(dX, m)
    phi_out = _smooth(np.hstack([X, Us]), m)
    out = _smooth(Yf, m)
    return _LogData(x0, u0, y0, X, U, Us, Yf, phi, rate, phi_out, out)


def _logs_data(logs, knowledge, view, opts: IdentifyOptions) -> List[_LogData]:
    """Every log's regression rows; the nominal actuators run once over all logs."""
    from toolbox.fdi.augmented.actuators import actuator_positions

    dt = float(knowledge.dt_s)
    parts = [_raw(l, knowledge, view, opts) for l in logs]
    n = max(p[0].shape[0] for p in parts)
    cmds = np.stack([np.vstack([p[1], np.repeat(p[1][-1:], n - p[1].shape[0], axis=0)])
                     for p in parts])
    pos = actuator_positions(cmds, np.stack([p[3] for p in parts]), view.actuators, dt)
    k_trim = int(round(opts.trim_s / dt))
    m = max(1, int(round(opts.block_s / dt)))
    return [_log_data(raw, cmd, pos[i, :raw.shape[0] + 1], x0, u0, y0, k_trim, m, dt)
            for i, (raw, cmd, x0, u0, y0) in enumerate(parts)]


def _fit_row(P1: np.ndarray, y: np.ndarray, prior: np.ndarray, row: str, scale: float):
    """One row's fit on its regressors (:func:`_regressors`, and the constant); the
    others held at the prior: ``(theta, sd, residual_sd)`` over all 13 columns."""
    use = np.r_[_regressors(row), True]
    yy = y - P1[:, ~use] @ prior[~use]
    P = P1[:, use]
    psd = _prior_sd(prior, yy, scale)[use]
    th, cov, s, _ = _bayes_row(P, yy, prior[use], psd)
    theta, sd, full = prior.copy(), np.zeros(prior.size), np.zeros(prior.size)
    theta[use], sd[use], full[use] = th, np.sqrt(np.diag(cov)), psd
    return theta, sd, s, full


def _bayes_row(P: np.ndarray, y: np.ndarray, prior: np.ndarray, prior_sd: np.ndarray
               ) -> Tuple[np.ndarray, np.ndarray, float, float]:
    """Posterior mean and covariance of ``y = P theta + e`` under ``theta ~ N(prior,
    diag(prior_sd^2))``, the noise variance from the residuals (three passes), the
    covariance inflated for the residuals' lag-one correlation. Returns ``(theta, cov,
    residual_sd, rho)``."""
    lam = 1.0 / prior_sd ** 2
    PtP, Pty = P.T @ P, P.T @ y
    s2 = float(np.var(y - P @ prior)) + 1e-30
    for _ in range(3):
        Hm = PtP / s2 + np.diag(lam)
        cov = np.linalg.inv(Hm)
        theta = cov @ (Pty / s2 + lam * prior)
        res = y - P @ theta
        s2 = float(np.mean(res ** 2)) + 1e-30
    rho = float(np.corrcoef(res[1:], res[:-1])[0, 1]) if res.size > 3 else 0.0
    rho = float(np.clip(np.nan_to_num(rho), 0.0, 0.99))
    cov = cov * (1.0 + rho) / (1.0 - rho)
    return theta, cov, float(np.sqrt(s2)), rho


def _prior_sd(prior: np.ndarray, y: np.ndarray, scale: float) -> np.ndarray:
    """The prior's sd over (8 states, 4 inputs, the constant): ``scale`` times the
    nominal entry's size, or for an entry the designer has at zero the largest nominal
    entry of its kind (states, inputs) in the row; the constant practically free."""
    sd = np.abs(prior).astype(float)
    for a, b in ((0, 8), (8, 12)):
        part = sd[a:b]
        top = float(part.max()) if part.size else 0.0
        sd[a:b] = np.where(part > 1e-9 * max(top, 1e-300), part, top)
    sd *= scale
    sd[-1] = max(10.0 * float(np.std(y)), 1e-12)
    return np.maximum(sd, 1e-12)


def _stacked(data: Sequence[_LogData]):
    """The logs' regressors, state rates, output regressors and outputs, stacked."""
    return (np.vstack([d.phi for d in data]), np.vstack([d.rate for d in data]),
            np.vstack([d.phi_out for d in data]), np.vstack([d.out for d in data]))


def _fit(data: Sequence[_LogData], nom, opts: IdentifyOptions):
    """The identified rows on ``data``: dict of arrays (A, B, C, D and their sd, the
    offsets and residual sds)."""
    A0, B0, C0, D0 = nom[:4]
    outputs = nom[7]
    P, R, Po, Yo = _stacked(data)
    ones = np.ones((P.shape[0], 1))
    P1, Po1 = np.hstack([P, ones]), np.hstack([Po, ones])
    A, B, C, D = A0.copy(), B0.copy(), C0.copy(), D0.copy()
    sd = {k: np.zeros_like(v) for k, v in (("A", A0), ("B", B0), ("C", C0), ("D", D0))}
    psd = {k: np.zeros_like(v) for k, v in sd.items()}
    offset, res_sd = {}, {}
    for r in DYNAMIC_ROWS:
        i = STATES.index(r)
        prior = np.r_[A0[i], B0[i], 0.0]
        th, e, s, ps = _fit_row(P1, R[:, i], prior, r, opts.prior_scale)
        A[i], B[i], sd["A"][i], sd["B"][i] = th[:8], th[8:12], e[:8], e[8:12]
        psd["A"][i], psd["B"][i] = ps[:8], ps[8:12]
        offset[r], res_sd[r] = float(th[12]), s
    for j, r in enumerate(FORCE_ROWS):
        i = outputs.index(r)
        prior = np.r_[C0[i], D0[i], 0.0]
        th, e, s, ps = _fit_row(Po1, Yo[:, j], prior, r, opts.prior_scale)
        C[i], D[i], sd["C"][i], sd["D"][i] = th[:8], th[8:12], e[:8], e[8:12]
        psd["C"][i], psd["D"][i] = ps[:8], ps[8:12]
        offset[r], res_sd[r] = float(th[12]), s
    sd["prior"] = psd
    return {"A": A, "B": B, "C": C, "D": D}, sd, offset, res_sd, int(P.shape[0])


def _multi_step(data: Sequence[_LogData], A, B, c, dt: float, H: int) -> np.ndarray:
    """RMS error per state of the linear model flown open loop over windows of ``H``
    steps from the measured state, driven by the measured positions (``c``: a constant
    rate offset)."""
    from toolbox.fdi.augmented.model import _zoh

    Bc = np.hstack([B, c[:, None]])
    F, G = _zoh(A, Bc, dt)
    X0, Xs, Us = [], [], []
    for d in data:
        n = d.X.shape[0] - 1
        for a in range(0, n - H, H):
            X0.append(d.X[a])
            Xs.append(d.X[a + 1:a + H + 1])
            Us.append(d.U[a:a + H])
    if not X0:
        return np.full(A.shape[0], np.nan)
    x = np.array(X0)
    Xs, Us = np.array(Xs), np.array(Us)
    err = np.zeros((len(X0), H, A.shape[0]))
    one = np.ones((len(X0), 1))
    for k in range(H):
        x = x @ F.T + np.hstack([Us[:, k], one]) @ G.T
        err[:, k] = x - Xs[:, k]
    return np.sqrt(np.mean(err ** 2, axis=(0, 1)))


def _holdout_table(test: Sequence[_LogData], nom, fit, offset, dt, opts) -> pd.DataFrame:
    A0, B0, C0, D0 = nom[:4]
    outputs = nom[7]
    P, R, Po, Yo = _stacked(test)
    H = max(1, int(round(opts.horizon_s / dt)))
    c = np.array([offset.get(s, 0.0) for s in STATES])
    ms_nom = _multi_step(test, A0, B0, np.zeros(8), dt, H)
    ms_id = _multi_step(test, fit["A"], fit["B"], c, dt, H)
    rows = []
    for r in DYNAMIC_ROWS:
        i = STATES.index(r)
        e0 = R[:, i] - P @ np.r_[A0[i], B0[i]]
        e1 = R[:, i] - P @ np.r_[fit["A"][i], fit["B"][i]] - offset[r]
        rows.append({"row": r, "one_step_rms_nominal": float(np.sqrt(np.mean(e0 ** 2))),
                     "one_step_rms_identified": float(np.sqrt(np.mean(e1 ** 2))),
                     "multi_step_rms_nominal": float(ms_nom[i]),
                     "multi_step_rms_identified": float(ms_id[i])})
    for j, r in enumerate(FORCE_ROWS):
        i = outputs.index(r)
        e0 = Yo[:, j] - Po @ np.r_[C0[i], D0[i]]
        e1 = Yo[:, j] - Po @ np.r_[fit["C"][i], fit["D"][i]] - offset[r]
        rows.append({"row": r, "one_step_rms_nominal": float(np.sqrt(np.mean(e0 ** 2))),
                     "one_step_rms_identified": float(np.sqrt(np.mean(e1 ** 2))),
                     "multi_step_rms_nominal": np.nan, "multi_step_rms_identified": np.nan})
    df = pd.DataFrame(rows).set_index("row")
    # display units: deg/s^2, deg/s (rates of angles), ft/s^2, ft/s; g
    k = pd.Series({r: (1.0 if r in ("vt",) + FORCE_ROWS else 180 / np.pi) for r in df.index})
    return df.mul(k, axis=0)


def identify_logs(logs: Sequence, knowledge, options: IdentifyOptions = IdentifyOptions()
                  ) -> Identification:
    """The trim and the identified linear model of the aircraft fault-free ``logs`` were
    flown on (see the module docstring); ``knowledge`` the designer's at the logs' flight
    condition (:func:`toolbox.flightlog.fdi.logs_knowledge`). A labelled faulted log is
    refused (:class:`~toolbox.fdi.benchmark.knowledge.CalibrationError`)."""
    from toolbox.fdi.augmented.model import SIGNALS, designer_view
    from toolbox.fdi.benchmark.knowledge import CalibrationError, ModelCorrection

    t0 = time.perf_counter()
    logs = list(logs)
    if not logs:
        raise InputError("identification needs at least one fault-free log")
    for l in logs:
        if l.label is not None and l.label.faulty:
            raise CalibrationError(f"log {l.source} is labelled {l.label.label!r}: the "
                                   "identification takes fault-free logs only")
    view = designer_view(knowledge)
    nom = nominal_linear(knowledge)
    data = _logs_data(logs, knowledge, view, options)
    rows = sum(d.phi.shape[0] for d in data)
    if rows < 60:
        raise DataError(f"{rows} smoothed samples in the logs: the identification needs at "
                        "least 60 (longer or more logs)")
    dt = float(knowledge.dt_s)
    every = int(options.holdout_every)
    test = [d for i, d in enumerate(data) if i % every == every - 1]
    train = [d for i, d in enumerate(data) if i % every != every - 1]
    holdout = None
    if test and sum(d.phi.shape[0] for d in train) >= 60:
        fit_t, _, off_t, _, _ = _fit(train, nom, options)
        holdout = _holdout_table(test, nom, fit_t, off_t, dt, options)
    fit, sd, offset, res_sd, samples = _fit(data, nom, options)
    x_trim = np.median([d.x0 for d in data], axis=0)
    u_trim = np.median([d.u0 for d in data], axis=0)
    y_trim = np.median([d.y0 for d in data], axis=0)

    def tup(a):
        a = np.asarray(a, float)
        return tuple(tuple(float(v) for v in r) for r in a) if a.ndim == 2 else tuple(
            float(v) for v in a)

    # the rows' residual as a white disturbance's intensity: a white w of intensity q on
    # dx/dt adds q / dt * sum(k^2) to the triangular filter's (weights k) smoothed rate
    m = max(1, int(round(options.block_s / dt)))
    k = np.convolve(np.ones(m), np.ones(m)) / (m * m)
    noise = tuple(float(res_sd[s] ** 2 * dt / np.sum(k ** 2)) if s in NOISE_ROWS else 0.0
                  for s in STATES)
    corr = ModelCorrection(STATES, INPUTS, tuple(SIGNALS), tup(x_trim), tup(u_trim),
                           tup(y_trim), tup(fit["A"]), tup(fit["B"]), tup(fit["C"]),
                           tup(fit["D"]), rate_noise=noise,
                           source=f"{len(logs)} fault-free logs, "
                                  f"{sum(l.duration_s for l in logs) / 3600:.3f} h")
    nominal = dict(zip(("A", "B", "C", "D", "x_trim", "u_trim", "y_trim"), nom[:7]))
    return Identification(corr, nominal, sd, offset, res_sd, holdout, len(logs), len(test),
                          samples, time.perf_counter() - t0, options)


def match_noise(correction, knowledge, logs: Sequence, passes: int = 2, options=None):
    """The correction with its unexplained parts matched to the design's own filter
    (prediction error): the augmented filter (:mod:`toolbox.fdi.augmented`, ``options``
    default its design's) is built on the correction and run over the fault-free
    ``logs``; each signal's whitened innovations should have unit RMS. For ``p q r`` the
    white disturbance's intensity is scaled by their mean square; for the other signals
    whose RMS exceeds 1, the measurement's unexplained sd is set so the innovation
    variance accounts for it. ``passes`` rounds."""
    from dataclasses import replace

    from toolbox.fdi.augmented.filter import AugmentedFilter
    from toolbox.fdi.augmented.model import SIGNALS, build_model, designer_view
    from toolbox.fdi.designs.augmented_kf import DEFAULT_OPTIONS, _select
    from toolbox.flightlog.fdi import logs_batch

    opts = DEFAULT_OPTIONS if options is None else options
    c = correction
    kn = replace(knowledge, model_correction=c)
    batch = logs_batch(list(logs), kn)
    Y = _select(batch.measurements)
    n = int(round(kn.duration_s / kn.dt_s))
    for _ in range(int(passes)):
        kn = replace(knowledge, model_correction=c)
        model = build_model(designer_view(kn), opts)
        filt = AugmentedFilter(model, n)
        out = filt.run(Y, batch.commands, batch.valid_steps)
        w = out.whitened_nominal if out.whitened_nominal is not None else out.whitened
        fresh = np.broadcast_to(filt.fresh[None], w.shape)
        ms = np.array([np.nanmean(np.where(fresh[..., i], w[..., i], np.nan) ** 2)
                       for i in range(len(SIGNALS))])
        S = np.array([np.mean(filt.S[filt.fresh[:, i], i, i]) for i in range(len(SIGNALS))])
        rate = np.array(c.rate_noise if len(c.rate_noise) else np.zeros(len(c.states)))
        for s in NOISE_ROWS:
            rate[c.states.index(s)] *= ms[SIGNALS.index(s)]
        outn = dict(zip(c.outputs, c.output_noise if len(c.output_noise)
                        else np.zeros(len(c.outputs))))
        for i, s in enumerate(SIGNALS):
            if s in NOISE_ROWS or s not in outn or not np.isfinite(ms[i]):
                continue
            outn[s] = float(np.sqrt(max(outn[s] ** 2 + (ms[i] - 1.0) * S[i], 0.0)))
        c = replace(c, rate_noise=tuple(float(v) for v in rate),
                    output_noise=tuple(float(outn[s]) for s in c.outputs))
    return c


def main(argv=None) -> int:
    """``python -m toolbox.flightlog.identify``: fly fault-free JSBSim flights of the
    benchmark's scenario (or read logs) and print the identified trim, the control
    columns and the held-out check."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m toolbox.flightlog.identify",
                                 description="identify the trim and control effectiveness "
                                             "from fault-free flight logs")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--logs", nargs="+", metavar="PATH", help="fault-free logs or folders")
    g.add_argument("--jsbsim", type=int, metavar="RUNS",
                   help="fly RUNS fault-free JSBSim flights of the benchmark's scenario")
    ap.add_argument("--seed", type=int, default=11, help="the JSBSim flights' seed")
    ap.add_argument("--turbulence", default="moderate",
                    choices=("none", "light", "moderate", "severe"))
    args = ap.parse_args(argv)
    from toolbox.flightlog.fdi import logs_knowledge

    if args.logs:
        from toolbox.flightlog.format import read_logs

        logs = read_logs(args.logs)
    else:
        from dataclasses import replace

        from toolbox.fdi.benchmark.campaign import default_campaign
        from toolbox.flightlog.jsbsim_bench import jsbsim_logs

        if args.jsbsim < 1:
            raise InputError(f"--jsbsim needs at least one flight, got {args.jsbsim}")
        cfg = replace(default_campaign().rcfg, actuator_failures=(), sensor_failures=())
        logs = jsbsim_logs(cfg, args.seed, range(args.jsbsim))
    kn = logs_knowledge(logs, args.turbulence)
    ident = identify_logs(logs, kn)
    pd.set_option("display.width", 140)
    print(f"identified on {ident.logs} log(s), {ident.samples} smoothed samples, "
          f"{ident.held_out_logs} held out; {ident.seconds:.1f} s")
    print("\n## trim\n" + ident.trim_table().round(4).to_string())
    print("\n## control effectiveness (per deg)\n" + ident.control_table().to_string(
        float_format=lambda v: f"{v:.4g}"))
    if ident.holdout is not None:
        print("\n## held-out logs: RMS error (deg/s^2 | deg/s for angle rates, ft/s^2 | ft/s, g)\n"
              + ident.holdout.to_string(float_format=lambda v: f"{v:.4g}"))
    return 0


if __name__ == "__main__":
    import sys

    from toolbox.cli import guarded

    sys.exit(guarded(main))
