"""Equations of motion of the low-fidelity F-16: rigid body, flat earth, 6 DOF.

Standard Stevens & Lewis forms (the source's extracted text carries typos in three of
them; see DIGEST.md): ``w_dot = q u - p v + g cos(phi) cos(theta) + Fz/m``,
``phi_dot = p + tan(theta) (q sin phi + r cos phi)``,
``psi_dot = (q sin phi + r cos phi) / cos(theta)``.

State order (nlplant): npos, epos, alt (ft), phi, theta, psi (rad), vt (ft/s), alpha,
beta (rad), p, q, r (rad/s), and with the Stevens & Lewis engine a 13th state, engine
power (percent). Controls: thrust (lbf) or throttle (0..1), elevator, aileron, rudder (deg).

The same equations carry either aerodynamic model: the lo-fi textbook tables
(:mod:`models.f16.aero`) or the hi-fi NASA TP-1538 tables (:mod:`models.f16.hifi`),
as nlplant does.
"""
from __future__ import annotations

import casadi as ca

from models.f16 import aero, engine, hifi
from models.f16.atmosphere import air_data
from models.f16.parameters import RAD2DEG, F16Parameters


def derivatives(x, u, prm: F16Parameters, engine_model: str, aero_model: str = "lofi",
                lef_deg=None, lookup=None):
    """State derivative and the 18 outputs for symbolic (or numeric) ``x`` and ``u``.

    Parameters
    ----------
    x, u : casadi expression
        State and controls (see the module docstring).
    prm : F16Parameters
    engine_model : {"thrust", "stevens-lewis"}
    aero_model : {"lofi", "hifi"}
        Stevens & Lewis textbook tables, or the NASA TP-1538 tables
        (:mod:`models.f16.hifi`).
    lef_deg : casadi expression, optional
        Hi-fi only: the leading-edge-flap deflection, deg; default the steady flap law
        at ``x`` (:func:`models.f16.hifi.lef_steady_deg`).
    lookup : callable, optional
        Lo-fi only: ``lookup(table, args)`` in place of each table look-up
        (:func:`models.f16.aero.coefficients`).

    Returns
    -------
    tuple
        ``(xdot, y)``; ``y`` = the 12 rigid-body states, then nx, ny, nz (g), Mach,
        qbar (psf), ps (psf).
    """
    npos, epos, alt, phi, theta, psi, vt, alpha, beta, p, q, r = (x[i] for i in range(12))
    power_or_thrust, el, ail, rud = u[0], u[1], u[2], u[3]
    c1, c2, c3, c4, c5, c6, c7, c8, c9 = prm.inertia_constants()
    g = prm.g_fps2
    hx = prm.heng_slugft2_s

    mach, qbar, ps, _ = air_data(vt, alt)
    if engine_model == "thrust":
        thrust = power_or_thrust
        extra = []
    else:
        power = x[12]
        extra = [engine.pdot(power, engine.tgear(power_or_thrust))]
        thrust = engine.thrust(power, alt, mach)

    alpha_deg = alpha * RAD2DEG
    beta_deg = beta * RAD2DEG
    if aero_model == "hifi":
        if lef_deg is None:
            lef_deg = hifi.lef_steady_deg(alpha_deg, qbar, ps)
        cxt, cyt, czt, clt, cmt, cnt = hifi.totals(
            alpha_deg, beta_deg, el, ail, rud, lef_deg, p, q, r, vt, prm.xcg,
            b_ft=prm.b_ft, cbar_ft=prm.cbar_ft, xcg_ref=prm.xcg_ref)
    else:
        cx, cy, cz, cl, cm, cn, d = aero.coefficients(alpha_deg, beta_deg, el, ail, rud,
                                                     lookup=lookup)
        tvt = 0.5 / vt
        b2v = prm.b_ft * tvt
        cq = prm.cbar_ft * q * tvt
        cxt = cx + cq * d[0]
        cyt = cy + b2v * (d[1] * r + d[2] * p)
        czt = cz + cq * d[3]
        clt = cl + b2v * (d[4] * r + d[5] * p)
        cmt = cm + cq * d[6] + czt * (prm.xcg_ref - prm.xcg)
        cnt = (cn + b2v * (d[7] * r + d[8] * p)
               - cyt * (prm.xcg_ref - prm.xcg) * prm.cbar_ft / prm.b_ft)

    cbta = ca.cos(beta)
    u_b = vt * ca.cos(alpha) * cbta
    v_b = vt * ca.sin(beta)
    w_b = vt * ca.sin(alpha) * cbta
    sth, cth = ca.sin(theta), ca.cos(theta)
    sph, cph = ca.sin(phi), ca.cos(phi)
    spsi, cpsi = ca.sin(psi), ca.cos(psi)

    qs = qbar * prm.s_ft2
    qsb = qs * prm.b_ft
    m = prm.mass_slug
    ax = (qs * cxt + thrust) / m          # specific forces, ft/s^2
    ay = qs * cyt / m
    az = qs * czt / m
    udot = r * v_b - q * w_b - g * sth + ax
    vdot = p * w_b - r * u_b + g * cth * sph + ay
    wdot = q * u_b - p * v_b + g * cth * cph + az
    dum = u_b ** 2 + w_b ** 2
    vt_dot = (u_b * udot + v_b * vdot + w_b * wdot) / vt
    alpha_dot = (u_b * wdot - w_b * udot) / dum
    beta_dot = (vt * vdot - v_b * vt_dot) * cbta / dum

    phi_dot = p + (sth / cth) * (q * sph + r * cph)
    theta_dot = q * cph - r * sph
    psi_dot = (q * sph + r * cph) / cth

    roll = qsb * clt
    pitch = qs * prm.cbar_ft * cmt
    yaw = qsb * cnt
    p_dot = (c2 * p + c1 * r + c4 * hx) * q + c3 * roll + c4 * yaw
    q_dot = (c5 * p - c7 * hx) * r + c6 * (r ** 2 - p ** 2) + c7 * pitch
    r_dot = (c8 * p - c2 * r + c9 * hx) * q + c4 * roll + c9 * yaw

    t1 = sph * cpsi
    t2 = cph * sth
    t3 = sph * spsi
    s1 = cth * cpsi
    s2 = cth * spsi
    s3 = t1 * sth - cph * spsi
    s4 = t3 * sth + cph * cpsi
    s5 = sph * cth
    s6 = t2 * cpsi + t3
    s7 = t2 * spsi - t1
    s8 = cph * cth
    npos_dot = u_b * s1 + v_b * s3 + w_b * s6
    epos_dot = u_b * s2 + v_b * s4 + w_b * s7
    alt_dot = u_b * sth - v_b * s5 - w_b * s8

    xdot = ca.vertcat(npos_dot, epos_dot, alt_dot, phi_dot, theta_dot, psi_dot,
                      vt_dot, alpha_dot, beta_dot, p_dot, q_dot, r_dot, *extra)
    nx = ax / g
    ny = ay / g
    nz = -az / g
    y = ca.vertcat(npos, epos, alt, phi, theta, psi, vt, alpha, beta, p, q, r,
                   nx, ny, nz, mach, qbar, ps)
    return xdot, y
