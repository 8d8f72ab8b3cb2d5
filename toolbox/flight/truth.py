"""The true aircraft of a range run: any :class:`~models.f16.F16Model` plant flown through
moving air, with its mass, inertias, centre of gravity and aerodynamics off nominal.

Both effects wrap the model's ``plant`` (z, cmd, fault) -> (zdot, y, surfaces) without
changing it, so the lo-fi and the hi-fi aerodynamics plug in alike:

* Wind. The state's ``vt, alpha, beta`` are the plant's own: the velocity *relative to
  the air* ``Va = V - W`` (body axes), so forces, moments, the flap law and the air data
  come from them directly. With ``W = R W_ned(h) + gust``, the body-axis equations for
  ``Va`` are the plant's (``dVa/dt = f + g - omega x Va``) less the air's own
  acceleration ``R dW_ned/dt`` (the shear's ``dW/dh * hdot``; a steady wind needs no
  term at all), less ``omega x gust`` (body-axis gusts held over a step turn with the
  body) and less the gust's change: the gusts are held over each step, so the
  closed loop subtracts each step's gust increment from ``Va`` at the step's start (the
  inertial velocity stays continuous). The positions move with ``V = Va + W``. With no
  wind the plant's derivatives are returned unchanged.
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


def dcm(phi, theta, psi):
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


def _air_angles(v):
    vt = ca.sqrt(ca.sumsqr(v))
    return vt, ca.atan2(v[2], v[0]), ca.asin(v[1] / vt)


def _inertia(jx, jy, jz, jxz):
    return ca.vertcat(ca.horzcat(jx, 0, -jxz), ca.horzcat(0, jy, 0), ca.horzcat(-jxz, 0, jz))


def _polar_delta(vt, alpha, beta, da):
    """Changes of (vt_dot, alpha_dot, beta_dot) for a change ``da`` of the body
    acceleration (the polar rates are linear in the acceleration)."""
    u, v, w = (vt * ca.cos(alpha) * ca.cos(beta), vt * ca.sin(beta),
               vt * ca.sin(alpha) * ca.cos(beta))
    dvt = (u * da[0] + v * da[1] + w * da[2]) / vt
    dum = u ** 2 + w ** 2
    dal = (u * da[2] - w * da[0]) / dum
    dbe = (vt * da[1] - v * dvt) * ca.cos(beta) / dum
    return dvt, dal, dbe


def true_plant(model, z, cmd, fault, wind, unc, rot, gust=None, act_unit=None):
    """Symbolic true-aircraft derivatives and outputs: ``(zdot, y, surfaces)``.

    ``z`` is the plant state with the air-relative velocity; ``rot`` the north-east-down
    to body rotation used for the shear's term (the attitude at the step's start),
    ``gust`` the body-axis gusts held over the step, ``act_unit`` (optional) the run's
    actuator parameters (:func:`toolbox.flight.actuators.unit_actuator_rates`).
    ``y`` carries the true specific forces ``nx, ny, nz``.
    """
    prm = model.params
    g = prm.g_fps2
    h = z[2]
    zd, y_a, surf = model.plant(z, cmd, fault)
    if act_unit is not None:
        from toolbox.flight.actuators import unit_actuator_rates

        zd = unit_actuator_rates(model, zd, z, cmd, fault, y_a[16], act_unit)
    f_nom = g * ca.vertcat(y_a[12], y_a[13], -y_a[14])
    m_nom = prm.mass_slug
    thrust = ca.vertcat(surf[0], 0, 0)
    f_aero_nom = m_nom * f_nom - thrust
    f_aero = ca.vertcat(unc[6], unc[7], unc[8]) * f_aero_nom
    f_true = (f_aero + thrust) / (m_nom * unc[0])
    # the air's acceleration (shear), followed at the inertial climb rate
    w_d = wind[2]
    hdot = zd[2] - w_d
    air_acc = ca.mtimes(rot, ca.vertcat(wind[3] * hdot, wind[4] * hdot, 0))
    w = z[9:12]
    if gust is not None:    # body-axis gusts turn with the body: their transport term
        air_acc = air_acc + ca.cross(w, gust)
    dvt, dal, dbe = _polar_delta(z[6], z[7], z[8], f_true - f_nom - air_acc)
    # moments
    he = ca.vertcat(prm.heng_slugft2_s, 0, 0)
    I_nom = _inertia(prm.jx_slugft2, prm.jy_slugft2, prm.jz_slugft2, prm.jxz_slugft2)
    m_aero_nom = ca.mtimes(I_nom, zd[9:12]) + ca.cross(w, ca.mtimes(I_nom, w) + he)
    dx = unc[5]
    m_cg = ca.vertcat(0, -prm.cbar_ft * f_aero[2] * dx, prm.cbar_ft * f_aero[1] * dx)
    m_true = ca.vertcat(unc[9], unc[10], unc[11]) * m_aero_nom + m_cg
    jx, jy = prm.jx_slugft2 * unc[1], prm.jy_slugft2 * unc[2]
    jz, jxz = prm.jz_slugft2 * unc[3], prm.jxz_slugft2 * unc[4]
    rhs = m_true - ca.cross(w, ca.mtimes(_inertia(jx, jy, jz, jxz), w) + he)
    gam = jx * jz - jxz ** 2                      # the inertia matrix's inverse, explicitly
    wd_true = ca.vertcat((jz * rhs[0] + jxz * rhs[2]) / gam, rhs[1] / jy,
                         (jxz * rhs[0] + jx * rhs[2]) / gam)
    zdot = ca.vertcat(zd[0] + wind[0] + wind[3] * (h - wind[5]),
                      zd[1] + wind[1] + wind[4] * (h - wind[5]), zd[2] - w_d,
                      zd[3:6], zd[6] + dvt, zd[7] + dal, zd[8] + dbe, wd_true, zd[12:])
    y = ca.vertcat(y_a[:12], f_true[0] / g, f_true[1] / g, -f_true[2] / g, y_a[15:])
    return zdot, y, surf


def gust_jump(z, dgust):
    """The state after the air-relative velocity lost a gust increment ``dgust`` (body
    axes, ft/s): the inertial velocity is continuous across the step boundary."""
    va = _uvw(z[6], z[7], z[8]) - dgust
    vt, al, be = _air_angles(va)
    return ca.vertcat(z[:6], vt, al, be, z[9:])


def air_in_body(z, wind, gust):
    """The air's velocity in body axes (ft/s) at state ``z``: wind, shear and gusts."""
    h = z[2]
    w_ned = ca.vertcat(wind[0] + wind[3] * (h - wind[5]), wind[1] + wind[4] * (h - wind[5]),
                       wind[2])
    return ca.mtimes(dcm(z[3], z[4], z[5]), w_ned) + gust
