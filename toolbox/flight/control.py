"""A gain-scheduled flight control system for the F-16, designed from its linearisations.

Structure (every loop runs at the simulation step, 100 Hz by default; the F-16's own
digital flight control computer runs at 64 Hz):

Longitudinal
    *Pitch-rate / normal-acceleration command* (always on): the elevator acts on
    ``alpha - alpha_ref`` (the trim alpha plus the alpha the commanded load factor
    needs, ``-g/(V Z_alpha)`` per g from the linearisation), ``q - q_ref`` and an
    integrator (rate command, attitude hold); gains by LQR on the short-period model
    plus the integrator. The pilot's load-factor command ``nz_g`` becomes
    ``q_ref = g/V (nz - cos(phi) cos(theta))``, the pitch rate of a steady pull-up or
    level turn at that load factor, and the integrator also sees the load-factor error
    ``g/V (nz_meas - nz)``, so the load factor follows its command while alpha builds.
    *Altitude hold*: ``gamma_cmd = (k_h (h_ref - h) + k_ih int(h_ref - h) + hdot_ref) / V``
    (clipped to +-15 deg; ``k_ih = k_h^2 / 4``, its share limited to 3 deg, integrating
    only while holding within 100 ft of the reference),
    ``nz = cos(gamma_cmd) / cos(phi) + k_gamma V/g (gamma_cmd - gamma)``; ``k_gamma`` and
    ``k_h`` are the largest gains whose loops (broken at the command) keep 60 deg of phase
    margin and 10 dB of gain margin on the linear model with the inner loops closed.
    *Airspeed hold with autothrottle*: a PI on ``vt_ref - vt`` placed from the model's speed
    damping and thrust effectiveness (0.2 rad/s, damping 1).

Lateral-directional
    *Roll-rate command, bank hold and yaw damper with turn coordination*: aileron and
    rudder act on ``beta - beta_ref``, ``phi - phi_ref`` (bank hold only), ``p - p_ref``
    and ``r - r_ref`` with ``r_ref = g/V sin(phi) cos(theta)`` (the yaw rate of a
    coordinated turn), gains by LQR on the lateral model. In roll-rate mode the pilot's
    ``p_dps`` is scaled for unit steady-state gain.
    *Heading hold*: ``phi_ref = k_psi wrap(psi_ref - psi)`` (clipped to +-30 deg), ``k_psi``
    chosen as ``k_gamma``.

Every LQR's control weight is raised until its loops, with the actuators' lag and a 25 ms
delay, keep 8 dB and 50 deg at each actuator (:func:`_robust_lqr`).

Scheduling: designs at a few trimmed points (:data:`DESIGN_POINTS`), interpolated
linearly in dynamic pressure (from the measured airspeed and altitude), held beyond the
ends. The lo-fi and hi-fi F-16 data have no Mach dependence in the subsonic envelope
flown here, so dynamic pressure is the one scheduling variable.

The law is one CasADi Function (:func:`fcs_function`) with named ports
``(meas, pilot, modes, xc, schedule, ref, dt) -> (u, xc_next)``; the gain table and the
trim references are inputs, so one compiled closed loop serves every design.
:func:`loop_analysis` linearises that very Function with the plant (actuators, sample
rate and sensor delays included, discrete time) and reports the margins at each actuator
with :func:`control.stability_margins`, and the closed-loop modes.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Dict, Optional, Sequence, Tuple

import casadi as ca
import numpy as np

from models.f16 import F16Model, get_model
from models.f16.atmosphere import air_data
from toolbox.errors import InputError
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")


class _LazyControl:
    """python-control, imported on first use: only the design of the control laws needs
    it, and importing it (with matplotlib and scipy.signal) costs seconds."""

    def __getattr__(self, name):
        import control

        return getattr(control, name)


ct = _LazyControl()

G_FPS2 = 32.17
DEG = np.pi / 180.0

#: measured signals, in this order (model units: rad, rad/s, ft/s, ft, g, surfaces deg)
MEAS_NAMES = ("p", "q", "r", "phi", "theta", "psi", "alpha", "beta", "vt", "alt",
              "nx", "ny", "nz", "elevator", "aileron", "rudder")
MEAS_UNITS = ("rad/s", "rad/s", "rad/s", "rad", "rad", "rad", "rad", "rad", "ft/s", "ft",
              "g", "g", "g", "deg", "deg", "deg")
#: where each measured signal sits in the plant outputs ``y`` (surfaces: in ``surfaces``)
MEAS_Y_INDEX = (9, 10, 11, 3, 4, 5, 7, 8, 6, 2, 12, 13, 14)
#: the pilot's commands to the control system
PILOT_NAMES = ("nz_g", "p_dps", "phi_deg", "beta_deg", "alt_ft", "hdot_fps", "psi_deg",
               "vt_fps", "thrust_lbf")
#: mode flags (0/1): altitude hold (else nz command), heading hold, bank hold (else roll
#: rate command), autothrottle (else the pilot's thrust offset)
MODE_NAMES = ("alt_hold", "hdg_hold", "bank_hold", "autothrottle")
GAIN_NAMES = ("k_alpha", "k_q", "k_xi_q", "k_gamma", "k_h", "k_v", "k_xi_v", "k_psi", "n_p",
              "a_beta", "a_phi", "a_p", "a_r", "r_beta", "r_phi", "r_p", "r_r", "alpha_per_g")
#: trim references the law works about
REF_NAMES = ("thrust_lbf", "elevator_deg", "aileron_deg", "rudder_deg", "alpha_rad",
             "theta_rad")
N_XC = 3
#: the altitude integrator's gain, as a fraction of k_h^2 (its zero a quarter of the
#: altitude loop's bandwidth), and the most flight-path angle it may command
K_IH_FRACTION = 0.25
GAMMA_I_MAX = 3 * np.pi / 180.0
#: the altitude integrator runs only within this distance of the reference
H_INTEGRATE_FT = 100.0
#: number of schedule points the compiled law takes (fewer designs are padded)
N_SCHEDULE = 4
#: (vt ft/s, alt ft): qbar about 102, 187, 371, 656 psf
DESIGN_POINTS = ((400.0, 20000.0), (500.0, 15000.0), (650.0, 10000.0), (800.0, 5000.0))
GAMMA_MAX = 15 * DEG
PHI_HDG_MAX = 30 * DEG
NZ_RANGE = (-2.0, 7.5)
#: weight of the load-factor error in the pitch integrator (0: pure pitch-rate command)
NZ_BLEND = 1.0
#: minimum margins the design is checked against (tests, report)
MIN_GAIN_MARGIN_DB = 6.0
MIN_PHASE_MARGIN_DEG = 45.0


@dataclass(frozen=True)
class PointDesign:
    """The gains at one design point (see :data:`GAIN_NAMES`) and its trim."""

    vt_fps: float
    alt_ft: float
    qbar_psf: float
    mach: float
    gains: Tuple[float, ...]

    def as_dict(self) -> Dict[str, float]:
        return dict(zip(GAIN_NAMES, self.gains))


@dataclass(frozen=True)
class FCSDesign:
    """A gain schedule: designs sorted by dynamic pressure."""

    points: Tuple[PointDesign, ...]
    model: F16Model = field(repr=False, compare=False)

    def schedule_vector(self) -> np.ndarray:
        """The ``schedule`` input of :func:`fcs_function`: N breakpoints, then N gain rows."""
        pts = list(self.points)
        q = [p.qbar_psf for p in pts]
        gains = [p.gains for p in pts]
        while len(q) < N_SCHEDULE:  # pad with copies (no effect on the interpolation)
            q.append(q[-1] + 1.0)
            gains.append(gains[-1])
        return np.r_[np.asarray(q, float), np.asarray(gains, float).ravel()]

    def gains_at(self, qbar_psf: float) -> Dict[str, float]:
        """Interpolated gains at a dynamic pressure (held beyond the ends)."""
        q = np.array([p.qbar_psf for p in self.points])
        g = np.array([p.gains for p in self.points])
        return {n: float(np.interp(qbar_psf, q, g[:, i])) for i, n in enumerate(GAIN_NAMES)}

    def to_pandas(self) -> pd.DataFrame:
        rows = [dict(vt_fps=p.vt_fps, alt_ft=p.alt_ft, qbar_psf=p.qbar_psf, mach=p.mach,
                     **p.as_dict()) for p in self.points]
        return pd.DataFrame(rows)


def reference_vector(op) -> np.ndarray:
    """The ``ref`` input of the law from an operating point (trim controls, alpha, theta)."""
    return np.r_[np.asarray(op.u, float), op.x[7], op.x[4]]


# ----------------------------------------------------------------------------- the law
def _clip(v, lo, hi):
    return ca.fmin(ca.fmax(v, lo), hi)


def _scheduled(schedule, qbar):
    """Gains linearly interpolated in dynamic pressure (held beyond the ends): hat-function
    weights of the breakpoints, then one weighted sum per gain."""
    bp = [schedule[j] for j in range(N_SCHEDULE)]
    ng = len(GAIN_NAMES)
    qc = _clip(qbar, bp[0], bp[-1])
    # s_j: how far qc is past breakpoint j towards j + 1 (0..1)
    sj = [_clip((qc - bp[j]) / (bp[j + 1] - bp[j]), 0.0, 1.0) for j in range(N_SCHEDULE - 1)]
    w = [1.0 - sj[0]] + [sj[j - 1] - sj[j] for j in range(1, N_SCHEDULE - 1)] + [sj[-1]]
    base = N_SCHEDULE
    return [sum(w[j] * schedule[base + j * ng + i] for j in range(N_SCHEDULE))
            for i in range(ng)]


def fcs_expressions(meas, pilot, modes, xc, schedule, ref, dt):
    """The control law on CasADi symbols: returns ``(u, xc_next)``."""
    p, q, r, phi, theta, psi, alpha, beta, vt, h = (meas[i] for i in range(10))
    (nz_cmd_p, p_cmd_dps, phi_cmd_deg, beta_cmd_deg, h_ref, hdot_ref, psi_ref_deg, vt_ref,
     thrust_off) = (pilot[i] for i in range(len(PILOT_NAMES)))
    alt_hold, hdg_hold, bank_hold, auto_t = (modes[i] for i in range(len(MODE_NAMES)))
    t0, el0, ail0, rud0, alpha0, _theta0 = (ref[i] for i in range(len(REF_NAMES)))
    xi_q, xi_v, xi_h = xc[0], xc[1], xc[2]
    _, qbar, _, _ = air_data(vt, h)
    (k_alpha, k_q, k_xi_q, k_gamma, k_h, k_v, k_xi_v, k_psi, n_p,
     a_beta, a_phi, a_p, a_r, r_beta, r_phi, r_p, r_r, alpha_per_g) = _scheduled(schedule, qbar)
    V = ca.fmax(vt, 100.0)
    g = G_FPS2
    sa, ca_, sb, cb = ca.sin(alpha), ca.cos(alpha), ca.sin(beta), ca.cos(beta)
    sph, cph, sth, cth = ca.sin(phi), ca.cos(phi), ca.sin(theta), ca.cos(theta)
    gamma = ca.asin(_clip(ca_ * cb * sth - (sph * sb + cph * sa * cb) * cth, -1.0, 1.0))
    # altitude hold -> load factor
    e_h = h_ref - h
    k_ih = K_IH_FRACTION * k_h ** 2
    xi_h_lim = GAMMA_I_MAX * V / ca.fmax(k_ih, 1e-9)
    # conditional integration: holding (no vertical-speed command) and near the reference
    integrate = ca.logic_and(alt_hold > 0.5, ca.logic_and(ca.fabs(hdot_ref) < 0.5,
                                                          ca.fabs(e_h) < H_INTEGRATE_FT))
    xi_h_next = ca.if_else(integrate, _clip(xi_h + dt * e_h, -xi_h_lim, xi_h_lim), xi_h)
    gamma_cmd = _clip((k_h * e_h + k_ih * xi_h + hdot_ref) / V, -GAMMA_MAX, GAMMA_MAX)
    n_ap = ca.cos(gamma_cmd) / ca.fmax(cph, 0.34) + k_gamma * V / g * (gamma_cmd - gamma)
    nz_c = _clip(ca.if_else(alt_hold > 0.5, n_ap, nz_cmd_p), *NZ_RANGE)
    q_ref = g / V * (nz_c - cph * cth)
    e_q = q - q_ref
    xi_q_lim = 25.0 / ca.fmax(ca.fabs(k_xi_q), 1e-6)
    # the integrator also sees the load-factor error (as a pitch rate): in a pull-up the
    # load factor lags the pitch rate while alpha builds; in steady flight both agree
    nz_meas = meas[12]
    e_int = e_q + NZ_BLEND * g / V * (nz_meas - nz_c)
    xi_q_next = _clip(xi_q + dt * e_int, -xi_q_lim, xi_q_lim)
    alpha_ref = alpha0 + alpha_per_g * (nz_c - cph * cth)   # the alpha the load factor needs
    el = el0 - k_alpha * (alpha - alpha_ref) - k_q * e_q - k_xi_q * xi_q
    # airspeed with autothrottle
    e_v = vt_ref - vt
    xi_v_lim = 15000.0 / ca.fmax(ca.fabs(k_xi_v), 1e-9)
    xi_v_next = ca.if_else(auto_t > 0.5, _clip(xi_v + dt * e_v, -xi_v_lim, xi_v_lim), xi_v)
    thrust = ca.if_else(auto_t > 0.5, t0 + k_v * e_v + k_xi_v * xi_v, t0 + thrust_off)
    # lateral-directional
    dpsi = psi_ref_deg * DEG - psi
    psi_err = ca.atan2(ca.sin(dpsi), ca.cos(dpsi))
    phi_ref = ca.if_else(hdg_hold > 0.5, _clip(k_psi * psi_err, -PHI_HDG_MAX, PHI_HDG_MAX),
                         phi_cmd_deg * DEG)
    bank = ca.fmax(hdg_hold, bank_hold) > 0.5
    e_phi = ca.if_else(bank, phi - phi_ref, 0.0)
    p_ref = ca.if_else(bank, 0.0, n_p * p_cmd_dps * DEG)
    r_ref = g / V * sph * cth
    e_beta = beta - beta_cmd_deg * DEG
    ail = ail0 - (a_beta * e_beta + a_phi * e_phi + a_p * (p - p_ref) + a_r * (r - r_ref))
    rud = rud0 - (r_beta * e_beta + r_phi * e_phi + r_p * (p - p_ref) + r_r * (r - r_ref))
    return ca.vertcat(thrust, el, ail, rud), ca.vertcat(xi_q_next, xi_v_next, xi_h_next)


@lru_cache(maxsize=1)
def fcs_function() -> ca.Function:
    """The control law as a CasADi Function (SX), ports
    ``(meas[16], pilot[9], modes[4], xc[3], schedule, ref[6], dt) -> (u[4], xc_next[3])``;
    ``u`` = thrust (lbf), elevator, aileron, rudder (deg) commands."""
    meas = ca.SX.sym("meas", len(MEAS_NAMES))
    pilot = ca.SX.sym("pilot", len(PILOT_NAMES))
    modes = ca.SX.sym("modes", len(MODE_NAMES))
    xc = ca.SX.sym("xc", N_XC)
    sched = ca.SX.sym("schedule", N_SCHEDULE * (1 + len(GAIN_NAMES)))
    ref = ca.SX.sym("ref", len(REF_NAMES))
    dt = ca.SX.sym("dt")
    u, xn = fcs_expressions(meas, pilot, modes, xc, sched, ref, dt)
    return ca.Function("f16_fcs", [meas, pilot, modes, xc, sched, ref, dt], [u, xn],
                       ["meas", "pilot", "modes", "xc", "schedule", "ref", "dt"],
                       ["u", "xc_next"])


# --------------------------------------------------------------------------- design
def _largest_gain(loop_of_gain, candidates, pm_min=60.0, gm_min_db=10.0,
                  wc_max=np.inf) -> float:
    """The largest candidate gain whose closed loop is stable with the required margins
    (and gain crossover below ``wc_max`` rad/s)."""
    best = candidates[0]
    for k in candidates:
        L = loop_of_gain(k)
        gm, pm, _, _, wgc, _ = ct.stability_margins(L)
        gm_db = 20 * np.log10(gm) if np.isfinite(gm) and gm > 0 else np.inf
        stable = np.all(np.real(ct.poles(ct.feedback(L, 1))) < 0)
        if (stable and np.isfinite(pm) and pm >= pm_min and gm_db >= gm_min_db
                and not (np.isfinite(wgc) and wgc > wc_max)):
            best = k
        else:
            break
    return float(best)


#: actuator bandwidth and loop delay the state-feedback designs are checked with
ACTUATOR_RAD_S = 20.2
DESIGN_DELAY_S = 0.025
DESIGN_MIN_GM_DB = 8.0
DESIGN_MIN_PM_DEG = 50.0


def _actuated_margins(A, B, K):
    """Worst gain (dB) and phase (deg) margins of ``u = -K x`` with the actuator lag and a
    second-order Pade delay in every channel, each loop broken with the others closed."""
    m = B.shape[1]
    num, den = ct.pade(DESIGN_DELAY_S, 2)
    one = ct.ss(ct.tf([ACTUATOR_RAD_S], [1, ACTUATOR_RAD_S]) * ct.tf(num, den))
    act = one
    for _ in range(m - 1):
        act = ct.append(act, one)
    lol = ct.series(act, ct.ss(A, B, K, 0))
    Al, Bl, Cl = (np.asarray(v) for v in (lol.A, lol.B, lol.C))
    worst = (np.inf, np.inf)
    w = np.geomspace(1e-2, 3e2, 250)
    for i in range(m):
        S = np.eye(m)
        S[i, i] = 0.0
        Ai = Al - Bl @ S @ Cl
        if np.any(np.linalg.eigvals(Al - Bl @ Cl).real >= 0):
            return -np.inf, -np.inf
        eye = np.eye(Ai.shape[0])
        resp = np.array([Cl[i] @ np.linalg.solve(1j * wk * eye - Ai, Bl[:, i]) for wk in w])
        gm, pm, *_ = ct.stability_margins(ct.frd(resp, w))
        gm_db = 20 * np.log10(gm) if np.isfinite(gm) and gm > 0 else np.inf
        worst = (min(worst[0], gm_db), min(worst[1], pm if np.isfinite(pm) else np.inf))
    return worst


def _robust_lqr(A, B, Q, R):
    """LQR gains, with the control weight raised until the actuated loops keep
    :data:`DESIGN_MIN_GM_DB` and :data:`DESIGN_MIN_PM_DEG`."""
    for rho in np.geomspace(1.0, 1e4, 25):
        K, _, _ = ct.lqr(A, B, Q, R * rho)
        gm, pm = _actuated_margins(A, B, K)
        if gm >= DESIGN_MIN_GM_DB and pm >= DESIGN_MIN_PM_DEG:
            return np.asarray(K)
    raise InputError("no LQR weight met the design margins at this operating point")


def design_point(op) -> PointDesign:
    """Gains at one trimmed operating point (see the module docstring for the method)."""
    from toolbox.flight.linearize import linearize

    sys = linearize(op)
    lab = list(sys.state_labels)
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    i_vt, i_a, i_th, i_q, i_h = (lab.index(n) for n in ("vt", "alpha", "theta", "q", "alt"))
    i_b, i_ph, i_p, i_r = (lab.index(n) for n in ("beta", "phi", "p", "r"))
    V = float(op.x[6])
    # --- pitch SAS: LQR on [alpha, q, xi = int q]
    sp = [i_a, i_q]
    A3 = np.zeros((3, 3))
    A3[:2, :2] = A[np.ix_(sp, sp)]
    A3[2, 1] = 1.0
    B3 = np.r_[B[sp, 1], 0.0].reshape(3, 1)
    Q3 = np.diag([1 / (2 * DEG) ** 2, 1 / (10 * DEG) ** 2, 1 / (3 * DEG) ** 2])
    K3 = _robust_lqr(A3, B3, Q3, np.array([[1 / 5.0 ** 2]]))
    k_alpha, k_q, k_xi_q = (float(v) for v in K3.ravel())
    # --- autothrottle PI from the speed damping and thrust effectiveness
    x_v, b_vt = A[i_vt, i_vt], B[i_vt, 0]
    w_v, z_v = 0.2, 1.0
    k_v = max((2 * z_v * w_v + x_v) / b_vt, 0.0)
    k_xi_v = w_v ** 2 / b_vt
    # --- longitudinal model [vt, alpha, theta, q, h, xi_q, xi_v], SAS and autothrottle
    # closed, input q_ref
    lon = [i_vt, i_a, i_th, i_q, i_h]
    Al = np.zeros((7, 7))
    Al[:5, :5] = A[np.ix_(lon, lon)]
    Al[5, 3] = 1.0                                 # xi_q_dot = q - q_ref
    Al[6, 0] = -1.0                                # xi_v_dot = vt_ref - vt
    bel = np.r_[B[lon, 1], 0.0, 0.0]
    bth = np.r_[B[lon, 0], 0.0, 0.0]
    Kel = np.zeros(7)
    Kel[1], Kel[3], Kel[5] = k_alpha, k_q, k_xi_q
    Kth = np.zeros(7)
    Kth[0], Kth[6] = k_v, -k_xi_v                  # thrust = -k_v dvt + k_xi_v xi_v
    Acl = Al - np.outer(bel, Kel) - np.outer(bth, Kth)
    bq = bel * k_q
    bq[5] -= 1.0
    c_gamma = np.array([0, -1.0, 1.0, 0, 0, 0, 0])  # gamma = theta - alpha (wings level)
    keep = [0, 1, 2, 3, 5, 6]                      # the altitude does not act back here
    G_gq = ct.ss(Acl[np.ix_(keep, keep)], bq[keep].reshape(-1, 1),
                 c_gamma[keep].reshape(1, -1), 0)
    k_gamma = _largest_gain(lambda k: k * G_gq, np.geomspace(0.05, 5.0, 40))
    # gamma loop closed (input gamma_cmd), altitude loop: gamma_cmd = k_h dh / V
    Ag = Acl - k_gamma * np.outer(bq, c_gamma)
    bg = k_gamma * bq
    c_h = np.zeros(7)
    c_h[4] = 1.0 / V
    G_hg = ct.ss(Ag, bg.reshape(-1, 1), c_h.reshape(1, -1), 0)
    k_h = _largest_gain(lambda k: k * G_hg, np.geomspace(0.01, max(k_gamma / 3, 0.02), 30))
    # --- lateral LQR on [beta, phi, p, r], inputs aileron, rudder (deg)
    lat = [i_b, i_ph, i_p, i_r]
    Aa = A[np.ix_(lat, lat)]
    Ba = B[np.ix_(lat, [2, 3])]
    Qa = np.diag([1 / (1 * DEG) ** 2, 1 / (5 * DEG) ** 2, 1 / (20 * DEG) ** 2,
                  1 / (5 * DEG) ** 2])
    Ka = _robust_lqr(Aa, Ba, Qa, np.diag([1 / 15.0 ** 2, 1 / 15.0 ** 2]))
    cth = np.cos(op.x[4])
    # r_ref = g/V sin(phi) cos(theta): the phi column the law really applies
    Keff = Ka.copy()
    Keff[:, 1] = Ka[:, 1] - Ka[:, 3] * G_FPS2 / V * cth
    # roll-rate mode: unit steady gain p/p_ref on [beta, p, r] (phi not fed back)
    s3 = [0, 2, 3]
    K3l = Ka[:, s3].copy()
    K3l[:, 2] = Ka[:, 3]
    A3l = Aa[np.ix_(s3, s3)] - Ba[s3] @ K3l
    b3l = Ba[s3] @ Ka[:, 2]
    dc = float(-(np.linalg.solve(A3l, b3l))[1])
    n_p = 1.0 / dc if abs(dc) > 1e-6 else 1.0
    # heading loop: phi_ref = k_psi dpsi; psi_dot = r / cos(theta)
    A5 = np.zeros((5, 5))
    A5[:4, :4] = Aa - Ba @ Keff
    A5[4, 3] = 1.0 / cth
    b5 = np.r_[Ba @ Ka[:, 1], 0.0]
    G_psi = ct.ss(A5, b5.reshape(5, 1), np.eye(5)[4:5], 0)
    k_psi = _largest_gain(lambda k: k * G_psi, np.geomspace(0.05, 3.0, 30), wc_max=0.2)
    # alpha feed-forward: steady pull-up alpha_dot = Z_a da + q = 0, dnz = V q / g
    alpha_per_g = float(-G_FPS2 / (V * A[i_a, i_a]))
    gains = (k_alpha, k_q, k_xi_q, k_gamma, k_h, k_v, k_xi_v, k_psi, n_p,
             *(float(v) for v in Ka[0]), *(float(v) for v in Ka[1]), alpha_per_g)
    return PointDesign(V, float(op.x[2]), float(op.y[16]), float(op.y[15]), gains)


def design_fcs(model: Optional[F16Model] = None,
               points: Sequence[Tuple[float, float]] = DESIGN_POINTS) -> FCSDesign:
    """Trim the designer's model at ``points`` (vt ft/s, alt ft) and design at each.

    The designer's model is the nominal one (lo-fi by default; any :class:`F16Model`
    with the thrust engine, e.g. the hi-fi aerodynamics, plugs in the same way).
    """
    from toolbox.flight.trim import trim

    model = model if model is not None else get_model()
    if model.engine != "thrust":
        raise InputError("the flight control system is designed for the thrust engine "
                         "(thrust in lbf as the first control)")
    pts = list(points)
    if not 1 <= len(pts) <= N_SCHEDULE:
        raise InputError(f"give 1 to {N_SCHEDULE} design points, got {len(pts)}")
    designs = [design_point(trim(float(v), float(h), model=model)) for v, h in pts]
    designs.sort(key=lambda d: d.qbar_psf)
    if any(b.qbar_psf - a.qbar_psf < 1.0 for a, b in zip(designs, designs[1:])):
        raise InputError("design points must differ in dynamic pressure by at least 1 psf")
    return FCSDesign(tuple(designs), model)


_DESIGNS: Dict[Tuple[int, Tuple], Tuple[F16Model, FCSDesign]] = {}


def _disk_key(model: F16Model, points) -> str:
    import hashlib
    from pathlib import Path

    src = Path(__file__).read_bytes()
    desc = repr((model.params, model.engine, getattr(model, "aero", "lofi"),
                 getattr(model, "lef_mode", None), tuple(map(tuple, points))))
    # the model's equations themselves (a changed table or equation redesigns)
    try:
        eq = model.dynamics.serialize().encode()
    except Exception:  # pragma: no cover - serialisation unavailable: never reuse
        eq = repr(id(model)).encode()
    return hashlib.sha256(src + desc.encode() + eq).hexdigest()[:16]


def get_design(model: Optional[F16Model] = None,
               points: Sequence[Tuple[float, float]] = DESIGN_POINTS) -> FCSDesign:
    """A cached :func:`design_fcs` per model and design points (in memory, and as JSON
    in the compiled-code cache folder, keyed by this module's source and the model)."""
    import json

    from toolbox.codegen import cache_dir

    model = model if model is not None else get_model()
    key = (id(model), tuple(map(tuple, points)))
    hit = _DESIGNS.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    design = None
    try:
        path = cache_dir() / f"fcs_design_{_disk_key(model, points)}.json"
        if path.exists():
            rows = json.loads(path.read_text())
            design = FCSDesign(tuple(PointDesign(r["vt_fps"], r["alt_ft"], r["qbar_psf"],
                                                 r["mach"], tuple(r["gains"])) for r in rows),
                               model)
    except (OSError, ValueError, KeyError, TypeError):
        path, design = None, None
    if design is None:
        design = design_fcs(model, points)
        if path is not None:
            try:
                tmp = path.with_suffix(f".{__import__('os').getpid()}.tmp")
                tmp.write_text(json.dumps([dict(vt_fps=p.vt_fps, alt_ft=p.alt_ft,
                                                qbar_psf=p.qbar_psf, mach=p.mach,
                                                gains=list(p.gains)) for p in design.points]))
                tmp.replace(path)
            except OSError:
                pass
    _DESIGNS[key] = (model, design)
    return design


# the loop analysis lives in its own module; re-exported here
from toolbox.flight.control_analysis import (ANALYSIS_CONFIGS, design_report,  # noqa: E402,F401
                                             loop_analysis)
