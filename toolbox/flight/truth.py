"""The true aircraft of a range run: any :class:`~models.f16.F16Model` plant flown through
moving air, with its mass, inertias, centre of gravity and aerodynamics off nominal.

Both effects wrap the model's ``plant`` (z, cmd, fault) -> (zdot, y, surfaces) without
changing it, so the lo-fi and the hi-fi aerodynamics plug in alike:

* Wind. The state's ``vt, alpha, beta`` describe the aircraft's *inertial* velocity
  ``V`` (body axes). The air moves with ``W`` (steady wind and shear in the north-east
  plane, rotated into body axes, plus the body-axis gusts), so the plant is evaluated at
  the air-relative velocity ``V - W``: forces, moments, the flap law and the air data
  come from the air-relative alpha, beta and airspeed. The plant's ``vt_dot, alpha_dot,
  beta_dot`` are turned back into the body acceleration it implies, corrected for the
  transport term (``dV/dt = a_air - omega x W``), and the positions move with ``V``.
  With no wind the plant's derivatives are returned unchanged.
* Uncertainty (per run, parameters): ``mass_scale``, inertia scales (``jx, jy, jz,
  jxz``), ``dxcg`` (true minus nominal centre of gravity, fraction of the chord) and
  scalings of the total aerodynamic force (X, Y, Z) and moment (l, m, n) per body axis.
  The nominal aerodynamic force is recovered from the plant's specific forces
  (``m (nx, ny, -nz) g`` less the thrust), the nominal aerodynamic moment from its
  angular accelerations (``I w_dot + w x (I w + h_engine)``); the true aircraft's are
  scaled, the centre-of-gravity shift moves the pitching and yawing moments by the
  lever arm, and the true mass and inertia give the accelerations. Thrust is the first
  control (the thrust engine).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

UNC_NAMES = ("mass_scale", "jx_scale", "jy_scale", "jz_scale", "jxz_scale", "dxcg",
             "cx_scale", "cy_scale", "cz_scale", "cl_scale", "cm_scale", "cn_scale")
NOMINAL_UNC = np.array([1, 1, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1], float)
WIND_NAMES = ("wind_n_fps", "wind_e_fps", "wind_d_fps", "shear_n_per_ft", "shear_e_per_ft",
              "shear_ref_alt_ft")


def _dcm(phi, theta, psi):
    """Rotation from north-east-down to body axes."""
    cph, sph, cth, sth, cps, sps = (ca.cos(phi), ca.sin(phi), ca.cos(theta), ca.sin(theta),
                                    ca.cos(psi), ca.sin(psi))
    return ca.vertcat(
        ca.horzcat(cth * cps, cth * sps, -sth),
        ca.horzcat(sph * sth * cps - cph * sps, sph * sth * sps + cph * cps, sph * cth),
        ca.horzcat(cph * sth * cps + sph * sps, cph * sth * sps - sph * cps, cph * cth))


def _uvw(vt, alpha, beta):
    return ca.vertcat(vt * ca.cos(alpha) * ca.cos(beta), vt * ca.sin(beta),
                      vt * ca.sin(alpha) * ca.cos(beta))


def _uvw_dot(vt, alpha, beta, vt_d, al_d, be_d):
    ca_, sa, cb, sb = ca.cos(alpha), ca.sin(alpha), ca.cos(beta), ca.sin(beta)
    return ca.vertcat(vt_d * ca_ * cb - vt * sa * cb * al_d - vt * ca_ * sb * be_d,
                      vt_d * sb + vt * cb * be_d,
                      vt_d * sa * cb + vt * ca_ * cb * al_d - vt * sa * sb * be_d)


def _air_angles(v):
    vt = ca.sqrt(ca.sumsqr(v))
    return vt, ca.atan2(v[2], v[0]), ca.asin(v[1] / vt)


def _polar_rates(v, a):
    """(vt_dot, alpha_dot, beta_dot) of body velocity ``v`` with acceleration ``a``."""
    u, vv, w = v[0], v[1], v[2]
    vt = ca.sqrt(ca.sumsqr(v))
    vt_d = (u * a[0] + vv * a[1] + w * a[2]) / vt
    dum = u ** 2 + w ** 2
    al_d = (u * a[2] - w * a[0]) / dum
    be_d = (vt * a[1] - vv * vt_d) * ca.sqrt(dum) / vt / dum
    return vt_d, al_d, be_d


def _inertia(jx, jy, jz, jxz):
    return ca.vertcat(ca.horzcat(jx, 0, -jxz), ca.horzcat(0, jy, 0), ca.horzcat(-jxz, 0, jz))


def true_plant(model, z, cmd, fault, gust_b, wind, unc):
    """Symbolic true-aircraft derivatives and outputs: ``(zdot, y, surfaces, w_body)``.

    ``y`` carries the air-relative ``vt, alpha, beta`` (what air-data sensors see) and
    the true specific forces ``nx, ny, nz``.
    """
    prm = model.params
    g = prm.g_fps2
    phi, theta, psi = z[3], z[4], z[5]
    Rb = _dcm(phi, theta, psi)
    h = z[2]
    w_ned = ca.vertcat(wind[0] + wind[3] * (h - wind[5]), wind[1] + wind[4] * (h - wind[5]),
                       wind[2])
    w_b = ca.mtimes(Rb, w_ned) + gust_b
    v_b = _uvw(z[6], z[7], z[8])
    va = v_b - w_b
    vta, ala, bea = _air_angles(va)
    za = ca.vertcat(z[:6], vta, ala, bea, z[9:])
    zd_a, y_a, surf = model.plant(za, cmd, fault)
    a_air = _uvw_dot(vta, ala, bea, zd_a[6], zd_a[7], zd_a[8])
    f_nom = g * ca.vertcat(y_a[12], y_a[13], -y_a[14])
    m_nom = prm.mass_slug
    thrust = ca.vertcat(surf[0], 0, 0)
    f_aero_nom = m_nom * f_nom - thrust
    kf = ca.vertcat(unc[6], unc[7], unc[8])
    f_aero = kf * f_aero_nom
    m_true = m_nom * unc[0]
    f_true = (f_aero + thrust) / m_true
    a_true = a_air - f_nom + f_true
    w = z[9:12]
    w_b_cross = ca.cross(w, w_b)
    vdot = a_true - w_b_cross
    vt_d, al_d, be_d = _polar_rates(v_b, vdot)
    # moments
    he = ca.vertcat(prm.heng_slugft2_s, 0, 0)
    I_nom = _inertia(prm.jx_slugft2, prm.jy_slugft2, prm.jz_slugft2, prm.jxz_slugft2)
    wd_nom = zd_a[9:12]
    m_aero_nom = ca.mtimes(I_nom, wd_nom) + ca.cross(w, ca.mtimes(I_nom, w) + he)
    km = ca.vertcat(unc[9], unc[10], unc[11])
    dx = unc[5]
    m_cg = ca.vertcat(0, -prm.cbar_ft * f_aero[2] * dx, prm.cbar_ft * f_aero[1] * dx)
    m_true_vec = km * m_aero_nom + m_cg
    jx, jy = prm.jx_slugft2 * unc[1], prm.jy_slugft2 * unc[2]
    jz, jxz = prm.jz_slugft2 * unc[3], prm.jxz_slugft2 * unc[4]
    rhs = m_true_vec - ca.cross(w, ca.mtimes(_inertia(jx, jy, jz, jxz), w) + he)
    gam = jx * jz - jxz ** 2                      # the inertia matrix's inverse, explicitly
    wd_true = ca.vertcat((jz * rhs[0] + jxz * rhs[2]) / gam, rhs[1] / jy,
                         (jxz * rhs[0] + jx * rhs[2]) / gam)
    pos_w = ca.mtimes(Rb.T, w_b)                       # positions move with V = Va + W
    zdot = ca.vertcat(zd_a[0] + pos_w[0], zd_a[1] + pos_w[1], zd_a[2] - pos_w[2],
                      zd_a[3:6], vt_d, al_d, be_d, wd_true, zd_a[12:])
    y = ca.vertcat(y_a[:12], f_true[0] / g, f_true[1] / g, -f_true[2] / g, y_a[15:])
    return zdot, y, surf, w_b


def inertial_state(x, wind, gust_b) -> np.ndarray:
    """The state ``x`` (model units) with ``vt, alpha, beta`` changed from air-relative to
    inertial, for the wind parameters ``wind`` and body gusts ``gust_b`` at ``x``
    (numbers): a run starts with the trimmed air-relative velocity."""
    x = np.asarray(x, float).copy()
    phi, theta, psi, h = x[3], x[4], x[5], x[2]
    R = np.asarray(ca.DM(_dcm(phi, theta, psi)))
    w_ned = np.array([wind[0] + wind[3] * (h - wind[5]), wind[1] + wind[4] * (h - wind[5]),
                      wind[2]])
    va = np.asarray(ca.DM(_uvw(x[6], x[7], x[8]))).ravel()
    v = va + R @ w_ned + np.asarray(gust_b, float)
    x[6] = np.linalg.norm(v)
    x[7] = np.arctan2(v[2], v[0])
    x[8] = np.arcsin(v[1] / x[6])
    return x
