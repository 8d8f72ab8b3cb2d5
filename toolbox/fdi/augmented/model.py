"""The augmented filter's model: the designer's linearisation with gust, disturbance,
sensor-bias and sensor-delay states, discretised at the range's step.

Everything here comes from what a designer knows (:func:`designer_view`): the nominal
model trimmed at the stated flight condition, the nominal actuators, the sensor
specification, the stated turbulence level and the stated uncertainty bounds.

State (deviations from the trim):

* aircraft: ``phi theta vt alpha beta p q r`` (air-relative ``vt, alpha, beta``; the
  navigation states and the altitude are left out: they do not feed back measurably
  within a run);
* gusts (``gust_states``): the Dryden shaping filters at the stated severity, ``u_g``
  first order, ``v_g`` and ``w_g`` second order (:mod:`toolbox.flight.turbulence`'s law);
  a gust changes the air-relative velocity, so ``d(vt, alpha, beta)/dt`` loses
  ``J dg/dt`` (``J`` the Jacobian of the air angles in body velocity at the trim);
* disturbances (``disturbance_states``): six random walks added to the derivatives of
  ``vt alpha beta p q r``: the trim offset and the mismatch the stated uncertainty
  bounds allow (their initial spread is the trim offset those bounds give; their
  intensity the mismatch at typical manoeuvre states, over a 1 s correlation time), and
  two on the measured specific forces ``ny nz`` (the force scalings act on them
  directly);
* sensor biases (``bias_states``): one constant per measured signal, spread the
  specification's bias;
* delay lines: each measured signal's output held ``round(delay_s / dt_s)`` steps, as
  the specification states.

The surfaces and thrust are inputs: the FCS's commands through the nominal actuators
(:func:`toolbox.fdi.augmented.actuators.actuator_positions`), the step's mean position
driving the dynamics and the position at the step's start feeding the outputs that depend on it directly (``ny``,
``nz``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple

import numpy as np

from toolbox.errors import InputError
from toolbox.lazy import lazy_module

sla = lazy_module("scipy.linalg")

__all__ = ["SIGNALS", "DesignerView", "designer_view", "AugmentedModel", "build_model",
           "corrected_linear", "FilterOptions", "manoeuvre_activity", "expected_rates"]

#: the motion sensors the filter reads, in its measurement order
SIGNALS = ("p", "q", "r", "phi", "theta", "alpha", "beta", "ny", "nz")
#: their rows in the linearisation's 18 outputs
_OUT_ROW = {"p": 9, "q": 10, "r": 11, "phi": 3, "theta": 4, "alpha": 7, "beta": 8,
            "ny": 13, "nz": 14}
#: aircraft states kept, as indices of the 12-state model
AIRCRAFT_STATES = ("phi", "theta", "vt", "alpha", "beta", "p", "q", "r")
_STATE_IDX = (3, 4, 6, 7, 8, 9, 10, 11)
#: states the disturbances act on (indices into AIRCRAFT_STATES)
DISTURBED = ("vt", "alpha", "beta", "p", "q", "r")
#: measured signals with an output disturbance (the specific forces scale with the
#: aerodynamic force uncertainty directly)
OUTPUT_DISTURBED = ("ny", "nz")
CORRELATION_S = 1.0


@dataclass(frozen=True)
class FilterOptions:
    """What the augmented filter models, and its process-noise scalings.

    ``gust_scale`` multiplies the Dryden intensity's variance, ``disturbance_scale`` the
    disturbances' random-walk intensity; both are set by calibration.
    """

    gust_states: bool = True
    bias_states: bool = True
    disturbance_states: bool = True
    gust_scale: float = 1.0
    disturbance_scale: float = 1.0
    #: add the exact Euler kinematics (phi_dot, theta_dot) to the linear prediction
    extended: bool = True
    #: the disturbances' intensity grows by ``manoeuvre_scale * activity^2`` during the
    #: FCS's manoeuvres (:func:`manoeuvre_activity`)
    manoeuvre_scale: float = 0.0

    def __post_init__(self):
        for k in ("gust_scale", "disturbance_scale"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"{k} must be a positive number, got {v}")
        if not (np.isfinite(self.manoeuvre_scale) and self.manoeuvre_scale >= 0):
            raise InputError(f"manoeuvre_scale must be >= 0, got {self.manoeuvre_scale}")


@dataclass(frozen=True)
class DesignerView:
    """The designer's knowledge the filter is built from (nominal values only)."""

    vt_fps: float
    alt_ft: float
    dt_s: float
    duration_s: float
    design_aero: str
    severity: str
    #: per signal name: (noise_sd, bias_sd, rate_hz, delay_s, noise_tolerance,
    #: scale_tolerance, delay_tolerance_s), display units
    sensors: Tuple[Tuple[str, Tuple[float, ...]], ...]
    #: stated uncertainty half-widths of the true aircraft
    half_widths: Tuple[Tuple[str, float], ...]
    #: per surface and thrust: (min, max, rate limit per s, bandwidth rad/s)
    actuators: Tuple[Tuple[str, Tuple[float, float, float, float]], ...]
    #: the FCS's configuration: the pilot's manoeuvres, the base modes, the heading
    manoeuvres: tuple = ()
    modes: Tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    heading_deg: float = 0.0
    #: the stated turbulence's Dryden intensities (ft/s) and scale lengths (ft), u v w
    gust_sigma_fps: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_scale_ft: Tuple[float, float, float] = (1750.0, 1750.0, 1750.0)
    #: a linear model identified from fault-free flights
    #: (:class:`~toolbox.fdi.benchmark.knowledge.ModelCorrection`), used in place of the
    #: linearisation's aircraft rows and trim (:func:`corrected_linear`); None: nominal
    correction: object = None


#: manoeuvre activity's decay time (s) and the disturbance groups it inflates
ACTIVITY_DECAY_S = 1.0
_GROUP = {"vt": 0, "alpha": 0, "q": 0, "nz": 0, "beta": 1, "p": 1, "r": 1, "ny": 1}


def expected_rates(view: DesignerView, n_steps: int) -> np.ndarray:
    """The attitude rates the FCS's own manoeuvres should produce ``(n, 9)`` (rad/s, in
    :data:`SIGNALS` order; zero but for phi and theta): the roll-rate command, and the
    pitch rate of the load-factor command ``g/V (nz - 1)``, each through a 0.3 s lag
    (the closed loop's response). The filter's noise covariance adds the sensors'
    delay tolerance times their square, so its gains expect the timing errors a unit
    within specification makes during a manoeuvre."""
    from toolbox.flight.manoeuvres import pilot_script

    t = np.arange(int(n_steps)) * view.dt_s
    pilot, _ = pilot_script(view.manoeuvres, t, view.alt_ft, view.heading_deg, view.vt_fps,
                            view.modes)
    raw = np.zeros((t.size, len(SIGNALS)))
    raw[:, SIGNALS.index("phi")] = np.radians(pilot[:, 1])
    raw[:, SIGNALS.index("theta")] = 32.17 / view.vt_fps * (pilot[:, 0] - 1.0)
    a = np.exp(-view.dt_s / 0.3)
    out = np.zeros_like(raw)
    acc = np.zeros(len(SIGNALS))
    for k in range(t.size):
        acc = a * acc + (1 - a) * raw[k]
        out[k] = acc
    return np.abs(out)


def manoeuvre_activity(view: DesignerView, n_steps: int) -> np.ndarray:
    """How hard the FCS's own manoeuvres drive the aircraft at each step ``(n, 2)``:
    longitudinal (the load-factor command's jumps, g) and lateral (the roll-rate, bank
    and sideslip commands' jumps, rad/s and rad), each jump decaying over
    :data:`ACTIVITY_DECAY_S`. The model mismatch the uncertainty bounds allow scales with
    the moments a manoeuvre asks for, so the disturbances' intensity follows it."""
    from toolbox.flight.manoeuvres import pilot_script

    t = np.arange(int(n_steps)) * view.dt_s
    pilot, _ = pilot_script(view.manoeuvres, t, view.alt_ft, view.heading_deg, view.vt_fps,
                            view.modes)
    D2R = np.pi / 180
    jumps = np.abs(np.diff(pilot, axis=0, prepend=pilot[:1]))
    lon = jumps[:, 0]
    lat = jumps[:, 1] * D2R + jumps[:, 2] * D2R + jumps[:, 3] * D2R
    decay = np.exp(-view.dt_s / ACTIVITY_DECAY_S)
    out = np.zeros((t.size, 2))
    acc = np.zeros(2)
    for k in range(t.size):
        acc = acc * decay + np.array([lon[k], lat[k]])
        out[k] = acc
    return out


def designer_view(knowledge) -> DesignerView:
    """Read the designer's knowledge (:class:`toolbox.fdi.benchmark.knowledge.DesignerKnowledge`)
    into a :class:`DesignerView`; anything else (a range configuration, a truth) is
    refused with :class:`~toolbox.fdi.benchmark.knowledge.TruthLeakError`."""
    from toolbox.fdi.benchmark.knowledge import check_knowledge
    from toolbox.flight.range import aircraft_model
    from toolbox.flight.turbulence import Turbulence

    k = check_knowledge(knowledge, "the augmented filter")
    sens = tuple((n, (s.noise_sd, s.bias_sd, s.rate_hz, s.delay_s,
                      float(getattr(s, "noise_tolerance", 0.0)),
                      float(getattr(s, "scale_tolerance", 0.0)),
                      float(getattr(s, "delay_tolerance_s", 0.0))))
                 for n, s in k.sensors.specs)
    thrust = aircraft_model(k.design_aero).channels[0]
    acts = [("thrust", (thrust.min_pos, thrust.max_pos, thrust.rate_limit, thrust.gain_per_s))]
    for s in ("elevator", "aileron", "rudder"):
        a = k.actuator(s)
        acts.append((s, (float(a.min_deg), float(a.max_deg), float(a.rate_limit_dps),
                         float(a.bandwidth_rad_s))))
    turb = Turbulence(k.turbulence_severity, k.turbulence_sigma_fps, k.turbulence_scale_ft)
    sig, L = turb.parameters(k.alt_ft)
    return DesignerView(float(k.vt_fps), float(k.alt_ft), float(k.dt_s), float(k.duration_s),
                        str(k.design_aero), str(k.turbulence_severity), sens,
                        tuple(k.uncertainty_half_widths),
                        tuple((n, tuple(float(x) for x in v)) for n, v in acts),
                        tuple(k.manoeuvres), tuple(float(v) for v in k.modes),
                        float(k.heading_deg), tuple(float(x) for x in sig),
                        tuple(float(x) for x in L), getattr(k, "model_correction", None))


def _step_variance(tol_s: float, dt: float) -> float:
    """Variance (s^2) of a delay error drawn as whole steps uniformly within +-tol_s."""
    m = int(round(tol_s / dt))
    if m <= 0:
        return 0.0
    k = np.arange(-m, m + 1)
    return float(np.mean((k * dt) ** 2))


def _worst_step(tol_s: float, dt: float) -> float:
    """The largest delay error (s) of whole steps within +-tol_s."""
    return int(round(tol_s / dt)) * dt


def _van_loan(A, G, Qc, dt):
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = G @ Qc @ G.T
    M[n:, n:] = A.T
    E = sla.expm(M * dt)
    F = E[n:, n:].T
    Q = F @ E[:n, n:]
    return F, 0.5 * (Q + Q.T)


def _zoh(A, B, dt):
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * dt)
    return E[:n, :n], E[:n, n:]


@dataclass(frozen=True, eq=False)
class AugmentedModel:
    """The discrete augmented model ``x+ = F x + Bm um + Bn un + w``,
    ``y = H x + Dn un + v`` (deviations from the trim; ``um`` the step's mean surface
    position, ``un`` the position at its start; model units)."""

    F: np.ndarray
    Bm: np.ndarray
    Bn: np.ndarray
    H: np.ndarray
    Dn: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P0: np.ndarray
    #: update period of each signal, in steps (sample and hold)
    period: np.ndarray
    y_trim: np.ndarray
    u_trim: np.ndarray
    state_names: Tuple[str, ...]
    #: signal noise sd and bias sd in model units
    noise_sd: np.ndarray
    bias_sd: np.ndarray
    #: per signal: model units per display unit
    to_model: np.ndarray
    dt_s: float
    #: per actuator (thrust, elevator, aileron, rudder): (min, max, rate limit, bandwidth)
    actuators: Tuple[Tuple[str, Tuple[float, float, float, float]], ...]
    #: the trim of the aircraft states, and the linear rows of phi_dot, theta_dot (for the
    #: exact Euler kinematics the filter's prediction adds, ``extended=True``)
    x_trim: np.ndarray = None
    A_kin: np.ndarray = None
    extended: bool = True
    #: the disturbances' discrete noise, one (nx, nx) part each (``Q`` excludes them),
    #: their groups (0 longitudinal, 1 lateral) and the manoeuvre scaling: at step k the
    #: filter adds ``(1 + manoeuvre_scale * activity_k[group]^2)`` times each part
    Q_dist: np.ndarray = None
    dist_groups: Tuple[int, ...] = ()
    manoeuvre_scale: float = 0.0
    #: per signal: the delay tolerance's variance (s^2) and the scale tolerance's
    #: (fraction^2): the whitening adds ``delay_var * rate^2 + scale_var * deviation^2``
    delay_var: np.ndarray = None
    scale_var: np.ndarray = None

    @property
    def nx(self) -> int:
        return int(self.F.shape[0])


def _dryden(view: DesignerView):
    """Continuous shaping filters of the three gusts with unit white noise inputs:
    (A, B, C) block diagonal, C scaled so each gust's stationary sd is its intensity."""
    sig, L = np.asarray(view.gust_sigma_fps, float), np.asarray(view.gust_scale_ft, float)
    blocks = []
    for i in range(3):
        tau = L[i] / view.vt_fps
        if i == 0:
            A, B, C = np.array([[-1 / tau]]), np.array([[1.0]]), np.array([[1.0]])
        else:
            A = np.array([[0.0, 1.0], [-1 / tau ** 2, -2 / tau]])
            B = np.array([[0.0], [1.0]])
            C = np.array([[1 / tau ** 2, np.sqrt(3) / tau]])
        P = sla.solve_continuous_lyapunov(A, -B @ B.T)
        sd = float(np.sqrt((C @ P @ C.T)[0, 0]))
        blocks.append((A, B, C * (sig[i] / sd if sd > 0 else 0.0)))
    n = sum(b[0].shape[0] for b in blocks)
    A, B, C = np.zeros((n, n)), np.zeros((n, 3)), np.zeros((3, n))
    k = 0
    for i, (a, b, c) in enumerate(blocks):
        m = a.shape[0]
        A[k:k + m, k:k + m], B[k:k + m, i:i + 1], C[i:i + 1, k:k + m] = a, b, c
        k += m
    return A, B, C


def _uncertainty_effects(model, op, half_widths, perturbations):
    """The sd (uniform draws within the half-widths) of the change the uncertainty causes
    in the derivatives of ``vt alpha beta p q r`` and in the outputs ``ny nz``, at the
    trim and at perturbed states: one row per perturbation."""
    import casadi as ca

    from toolbox.flight.truth import NOMINAL_UNC, UNC_NAMES, dcm, true_plant

    hw = dict(half_widths)
    w = np.array([hw.get(k, 0.0) for k in UNC_NAMES])
    z = ca.SX.sym("z", model.nz)
    unc = ca.SX.sym("unc", len(UNC_NAMES))
    cmd = ca.SX.sym("cmd", 4)
    fault = ca.DM(np.r_[np.zeros(8), np.ones(4)])
    zd, y, _ = true_plant(model, z, cmd, fault, ca.DM.zeros(6), unc, dcm(z[3], z[4], z[5]))
    f = ca.vertcat(zd[6], zd[7], zd[8], zd[9], zd[10], zd[11], y[13], y[14])
    J = ca.Function("unc_jac", [z, cmd, unc], [ca.jacobian(f, unc)])
    out = []
    for dx, du in perturbations:
        x = op.x + dx
        u = op.u + du
        zz = model.plant_state(x, u)
        Jn = np.asarray(J(zz, u, NOMINAL_UNC))
        out.append(np.sqrt(((Jn * w) ** 2).sum(axis=1) / 3.0))   # uniform: var = w^2 / 3
    return np.array(out)


def corrected_linear(correction, Aa, Ba, Ca, Da, x_trim, u_trim, y_trim):
    """The aircraft part of the model with an identified correction: its ``A``, ``B``
    and trim replace the linearisation's for the states it names, its ``C``, ``D`` rows
    and trim the outputs it names (in :data:`SIGNALS`); the rest stays nominal."""
    c = correction
    Aa, Ba, Ca, Da = Aa.copy(), Ba.copy(), Ca.copy(), Da.copy()
    x_trim, u_trim, y_trim = x_trim.copy(), u_trim.copy(), y_trim.copy()
    si = [AIRCRAFT_STATES.index(s) for s in c.states]
    Aa[np.ix_(si, si)] = c.matrix("A")
    Ba[si] = c.matrix("B")
    x_trim[si] = c.matrix("x_trim")
    u_trim[:] = c.matrix("u_trim")
    oi = [SIGNALS.index(s) for s in c.outputs]
    Ca[np.ix_(oi, si)] = c.matrix("C")
    Da[oi] = c.matrix("D")
    y_trim[oi] = c.matrix("y_trim")
    return Aa, Ba, Ca, Da, x_trim, u_trim, y_trim


def build_model(view: DesignerView, opts: FilterOptions = FilterOptions()) -> AugmentedModel:
    """The augmented model of a designer's view (see the module docstring)."""
    from toolbox.flight.linearize import linearize
    from toolbox.flight.range import aircraft_model
    from toolbox.flight.sensors import TO_MODEL
    from toolbox.flight.trim import trim

    model = aircraft_model(view.design_aero)
    op = trim(view.vt_fps, view.alt_ft, model=model)
    lin = linearize(op)
    A0, B0, C0, D0 = (np.asarray(m, float) for m in (lin.A, lin.B, lin.C, lin.D))
    si = list(_STATE_IDX)
    Aa, Ba = A0[np.ix_(si, si)], B0[si]
    rows = [_OUT_ROW[s] for s in SIGNALS]
    Ca, Da = C0[np.ix_(rows, si)], D0[rows]
    na, ns = len(si), len(SIGNALS)
    x_trim = op.x[si].copy()
    u_trim = op.u.copy()
    y_trim = np.array([op.y[_OUT_ROW[s]] for s in SIGNALS])
    if getattr(view, "correction", None) is not None:
        Aa, Ba, Ca, Da, x_trim, u_trim, y_trim = corrected_linear(
            view.correction, Aa, Ba, Ca, Da, x_trim, u_trim, y_trim)

    # continuous part: aircraft, gusts, disturbances
    blocks_A, names = [Aa], list(AIRCRAFT_STATES)
    nc = na
    Ag = Bg = Cg = None
    if opts.gust_states:
        Ag, Bg, Cg = _dryden(view)
        nc += Ag.shape[0]
        names += ["ug"] + ["vg", "vg_dot"] + ["wg", "wg_dot"]
    dist_names = DISTURBED + OUTPUT_DISTURBED
    nd = len(dist_names) if opts.disturbance_states else 0
    nc += nd
    names += [f"d_{s}" for s in dist_names][:nd]
    A = np.zeros((nc, nc))
    A[:na, :na] = Aa
    B = np.zeros((nc, 4))
    B[:na] = Ba
    nw = (3 if opts.gust_states else 0) + nd
    G = np.zeros((nc, nw))
    Qc = np.zeros((nw, nw))
    k = na
    if opts.gust_states:
        ng = Ag.shape[0]
        # Jacobian of (vt, alpha, beta) in body velocity at the trim
        vt, al, be = op.x[6], op.x[7], op.x[8]
        u, v, w = vt * np.cos(al) * np.cos(be), vt * np.sin(be), vt * np.sin(al) * np.cos(be)
        J = np.array([[u / vt, v / vt, w / vt],
                      [-w / (u * u + w * w), 0.0, u / (u * u + w * w)],
                      [-u * v / (vt ** 2 * np.sqrt(u * u + w * w)),
                       np.sqrt(u * u + w * w) / vt ** 2,
                       -v * w / (vt ** 2 * np.sqrt(u * u + w * w))]])
        air = [AIRCRAFT_STATES.index(s) for s in ("vt", "alpha", "beta")]
        A[k:k + ng, k:k + ng] = Ag
        A[np.ix_(air, range(k, k + ng))] = -J @ Cg @ Ag
        G[k:k + ng, :3] = Bg
        G[air, :3] = -J @ Cg @ Bg
        Qc[:3, :3] = np.eye(3) * opts.gust_scale
        k += ng
    P0c = np.zeros((nc, nc))
    P0c[:na, :na] = np.diag(np.full(na, 1e-10))
    if opts.gust_states:
        Pg = sla.solve_continuous_lyapunov(Ag, -Bg @ Bg.T * opts.gust_scale)
        P0c[na:k, na:k] = Pg
    if nd:
        dist = [AIRCRAFT_STATES.index(s) for s in DISTURBED]
        for j, i in enumerate(dist):
            A[i, k + j] = 1.0
        for j in range(nd):
            G[k + j, nw - nd + j] = 1.0
        D2R = np.pi / 180
        pert = [(np.zeros(12), np.zeros(4))]
        for dx in ((("alpha", 3 * D2R), ("q", 10 * D2R)), (("p", 60 * D2R),),
                   (("beta", 2 * D2R), ("r", 10 * D2R))):
            x = np.zeros(12)
            for nme, val in dx:
                x[("npos", "epos", "alt", "phi", "theta", "psi", "vt", "alpha", "beta",
                   "p", "q", "r").index(nme)] = val
            pert.append((x, np.zeros(4)))
        for s, dd in ((1, 5.0), (2, 5.0), (3, 5.0)):
            du = np.zeros(4)
            du[s] = dd
            pert.append((np.zeros(12), du))
        eff = _uncertainty_effects(model, op, view.half_widths, pert)
        trim_sd = eff[0]
        man_sd = eff.max(axis=0)
        P0c[k:, k:] = np.diag(trim_sd ** 2 + 1e-12)
        Qc[nw - nd:, nw - nd:] = np.diag(opts.disturbance_scale * man_sd ** 2 / CORRELATION_S
                                         + 1e-14)
    # outputs of the continuous part
    Cc = np.zeros((ns, nc))
    Cc[:, :na] = Ca
    if nd:
        for j, sname in enumerate(OUTPUT_DISTURBED):
            Cc[SIGNALS.index(sname), k + len(DISTURBED) + j] = 1.0
    dt = view.dt_s
    # the disturbances' noise, one part per disturbance (scaled per step by the filter)
    Qc_dist = np.zeros_like(Qc)
    Q_parts = []
    for j in range(nd):
        e = np.zeros_like(Qc)
        i = nw - nd + j
        e[i, i] = Qc[i, i]
        Q_parts.append(_van_loan(A, G, e, dt)[1])
    Qc_base = Qc.copy()
    if nd:
        Qc_base[nw - nd:, nw - nd:] = 0.0
    Fc, Qd = _van_loan(A, G, Qc_base, dt)
    corr = getattr(view, "correction", None)
    if corr is not None and len(getattr(corr, "rate_noise", ())):
        # the identified model's unexplained white disturbance on the aircraft states
        E = np.zeros((nc, len(corr.states)))
        for j, s in enumerate(corr.states):
            E[AIRCRAFT_STATES.index(s), j] = 1.0
        Qd = Qd + _van_loan(A, E, np.diag(corr.matrix("rate_noise")), dt)[1]
    _, Bd = _zoh(A, B, dt)

    # sensors
    spec = dict(view.sensors)
    to_model = np.array([TO_MODEL[s] for s in SIGNALS])
    # a unit's noise is up to (1 + noise_tolerance) times the nominal: R at that bound
    noise = np.array([spec[s][0] * (1.0 + spec[s][4]) for s in SIGNALS]) * to_model
    if corr is not None and len(getattr(corr, "output_noise", ())):
        # what the identified model leaves unexplained in a measurement
        extra = dict(zip(corr.outputs, corr.output_noise))
        noise = np.sqrt(noise ** 2 + np.array([extra.get(s, 0.0) for s in SIGNALS]) ** 2)
    # a unit's delay is off by up to delay_tolerance_s (whole steps, uniform) and its
    # scale by up to scale_tolerance (uniform): variances per (signal rate)^2 and per
    # (signal deviation)^2, which the detection's whitening adds run by run
    delay_var = np.array([_step_variance(spec[s][6], dt) for s in SIGNALS])
    # an attitude is compared with its gyro's integral: the two units' timing errors
    # add, and they stay for the run (not noise): their worst case, squared
    for att, gyro in (("phi", "p"), ("theta", "q")):
        delay_var[SIGNALS.index(att)] = _worst_step(spec[att][6], dt) + _worst_step(
            spec[gyro][6], dt)
        delay_var[SIGNALS.index(att)] **= 2
    scale_var = np.array([spec[s][5] ** 2 / 3.0 for s in SIGNALS])
    bias = np.array([spec[s][1] for s in SIGNALS]) * to_model
    period = np.array([int(round(1.0 / (spec[s][2] * dt))) for s in SIGNALS])
    delay = np.array([int(round(spec[s][3] / dt)) for s in SIGNALS])
    nb = ns if opts.bias_states else 0
    nl = int(delay.sum())
    nx = nc + nb + nl
    F = np.zeros((nx, nx))
    Bm = np.zeros((nx, 4))
    Bn = np.zeros((nx, 4))
    H = np.zeros((ns, nx))
    Dn = np.zeros((ns, 4))
    Q = np.zeros((nx, nx))
    F[:nc, :nc] = Fc
    Bm[:nc] = Bd
    Q[:nc, :nc] = Qd
    if nb:
        F[nc:nc + nb, nc:nc + nb] = np.eye(nb)
        Q[nc:nc + nb, nc:nc + nb] = np.diag((bias * 1e-3) ** 2 * dt)
        H[:, nc:nc + nb] = np.eye(nb)
        names += [f"b_{s}" for s in SIGNALS]
    # delay lines: the first cell takes the output of the current step
    T = np.zeros((nx, nc))             # each state as a function of the continuous part
    T[:nc] = np.eye(nc)
    j = nc + nb
    for i, s in enumerate(SIGNALS):
        d = int(delay[i])
        if d == 0:
            H[i, :nc] += Cc[i]
            Dn[i] = Da[i]
            continue
        F[j, :nc] = Cc[i]
        Bn[j] = Da[i]
        T[j] = Cc[i]
        for m in range(1, d):
            F[j + m, j + m - 1] = 1.0
            T[j + m] = Cc[i]
        H[i, j + d - 1] = 1.0
        names += [f"{s}_delay{m + 1}" for m in range(d)]
        j += d
    P0 = T @ P0c @ T.T
    Q_dist = np.zeros((nd, nx, nx))
    for j in range(nd):
        Q_dist[j, :nc, :nc] = Q_parts[j]
    groups = tuple(_GROUP[s] for s in dist_names[:nd])
    if nb:
        P0[nc:nc + nb, nc:nc + nb] = np.diag(bias ** 2 + 1e-16)
    R = np.diag(noise ** 2 + 1e-16)
    return AugmentedModel(F, Bm, Bn, H, Dn, Q, R, P0, period, y_trim, u_trim,
                          tuple(names), noise, bias, to_model, dt, view.actuators,
                          x_trim, Aa[:2].copy(), opts.extended,
                          Q_dist, groups, float(opts.manoeuvre_scale), delay_var, scale_var)
