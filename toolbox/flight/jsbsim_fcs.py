"""faultcast's FCS flying JSBSim's F-16 (``fly --truth jsbsim --fcs faultcast``).

Instead of JSBSim's own fly-by-wire, faultcast's control law
(:func:`toolbox.flight.control.fcs_function`, its gains scheduled from the designer's
model as on the range) flies the scenario's pilot script at every step, fed faultcast's
sensors on JSBSim's states; its commands drive faultcast's nominal actuators (a
first-order lag at the actuator's bandwidth, its rate limit and travel: the designer's
model's channels), whose positions are written into the very properties JSBSim's
aerodynamics reads (``fcs/elevator-pos-rad`` ..., write-protected against JSBSim's FCS,
which keeps running with its sticks centred). The law's references are JSBSim's own trim
(thrust, surfaces, alpha, pitch): the FCS is trimmed on the aircraft it flies. Its thrust
command becomes JSBSim's throttle in proportion to the trim (``throttle = trim throttle x
thrust / trim thrust``, within 0..1).

Units and signs: the law's commands and the actuators are faultcast's (textbook deg:
positive elevator pitches nose down, positive aileron rolls left, positive rudder yaws
left); each surface changes to JSBSim's sign and radians on the way in
(:data:`toolbox.flight.jsbsim_truth.SURFACE_PROPS`). Failures act on the actuators'
positions as with JSBSim's FCS (:mod:`toolbox.flight.jsbsim_inject`).
"""
from __future__ import annotations

import time
from functools import lru_cache
from typing import Dict, Sequence

import numpy as np

from toolbox.errors import InputError

__all__ = ["fly_faultcast_loop", "ACTUATOR_CHANNELS"]

#: the actuated surfaces' channel in the designer's model (thrust is channel 0)
ACTUATOR_CHANNELS = {"elevator": 1, "aileron": 2, "rudder": 3}
DEG_SIGNALS = ("p", "q", "r", "phi", "theta", "psi", "alpha", "beta")


@lru_cache(maxsize=1)
def _law():
    """The control law with its ports in one vector, ``[meas, pilot, modes, xc, schedule,
    ref, dt] -> [u, xc_next]`` (one conversion per step), compiled to C once (interpreted
    without a compiler)."""
    import casadi as ca

    from toolbox.codegen import compile_function
    from toolbox.flight.control import fcs_function

    law = fcs_function()
    sizes = [law.size1_in(i) for i in range(law.n_in())]
    x = ca.SX.sym("x", sum(sizes))
    parts, k = [], 0
    for n in sizes:
        parts.append(x[k:k + n])
        k += n
    u, xn = law(*parts)
    return compile_function(ca.Function("jsbsim_fcs_law", [x], [ca.vertcat(u, xn)]))


def fly_faultcast_loop(ex, cfg, trim: Dict[str, float], P: np.ndarray, M: np.ndarray,
                       fails: Sequence, bias: np.ndarray, noise: np.ndarray,
                       delay: np.ndarray, period: np.ndarray) -> Dict[str, object]:
    """Fly one run's steps with faultcast's FCS (see the module docstring).

    Returns ``V`` (samples, 20: JSBSim's record, :class:`JSBSimF16`'s first 20 columns),
    ``commands`` (samples, 3: the law's surface commands, textbook deg), ``throttle``
    (samples,), ``intended`` (samples, 3: the actuators' positions, textbook deg),
    ``thrust_cmd_lbf`` (samples,) and ``step_s`` (seconds inside JSBSim's stepping).
    """
    from toolbox.flight.control import MEAS_NAMES, get_design
    from toolbox.flight.failures import SURFACES
    from toolbox.flight.jsbsim_inject import _Injector, _outside
    from toolbox.flight.jsbsim_truth import SURFACE_PROPS
    from toolbox.flight.range import aircraft_model

    model = aircraft_model(cfg.design_aero)
    design = get_design(model, cfg.design_points)
    sched = design.schedule_vector()
    pos0 = [ex.position_deg(s) for s in SURFACES]
    thrust0 = float(trim["thrust_lbf"])
    if not thrust0 > 0:
        raise InputError("JSBSim's trim has no thrust to scale faultcast's thrust command by")
    ref = np.r_[thrust0, pos0, np.radians(trim["alpha_deg"]), np.radians(trim["theta_deg"])]
    law = _law()
    dt = float(cfg.dt_s)
    chans = [model.channels[ACTUATOR_CHANNELS[s]] for s in SURFACES]
    consts = np.array([[np.degrees(SURFACE_PROPS[s][3]), SURFACE_PROPS[s][4]] for s in SURFACES])
    # the surface's travel: the actuator's and JSBSim's, whichever is narrower
    lo = [max(c.min_pos, -consts[j, 0]) for j, c in enumerate(chans)]
    hi = [min(c.max_pos, consts[j, 0]) for j, c in enumerate(chans)]
    lag = [1.0 - np.exp(-c.gain_per_s * dt) for c in chans]
    rate = [c.rate_limit * dt for c in chans]
    d2r = np.pi / 180.0
    sign = consts[:, 1]
    n = P.shape[0]
    nm = len(MEAS_NAMES)
    scale = np.array([d2r if m in DEG_SIGNALS else 1.0 for m in MEAS_NAMES])
    per = np.asarray(period, int)
    dly = np.asarray(delay, int)
    getters = ex.getters[:20]
    th_trim = float(trim["throttle"])
    w_th = ex.write_nodes[2].set_double_value
    injector = _Injector(ex, fails, dt, consts) if fails else None
    V = np.empty((n, 20))
    true_meas = np.empty((n, nm))
    cmds = np.empty((n, 3))
    thr = np.empty(n)
    tcmd = np.empty(n)
    act_rec = np.empty((n, 3))
    act = list(pos0)
    fixed = np.r_[sched, ref, dt]
    xc = np.zeros(3)
    held = true_meas[0]
    run = ex.fdm.run
    clock = time.perf_counter
    step_s = 0.0
    m = n
    t = np.arange(n) * dt
    for k in range(n):
        v = [g() for g in getters]
        V[k] = v
        true_meas[k, :13] = v[:13]
        true_meas[k, 13:] = sign * np.degrees(v[13:16])
        if not k % 2 and _outside(V[k:k + 1])[0]:
            m = k + 1
            break
        # faultcast's sensors: sample-and-hold at their rate, delay, bias and noise
        at = (k // per) * per
        meas = true_meas[np.maximum(at - dly, 0), np.arange(nm)] + (bias + noise[at, np.arange(nm)]) * scale
        held = meas
        out = law(np.concatenate((held, P[k], M[k], xc, fixed))).full().ravel()
        u, xc = out[:4], out[4:]
        cmds[k] = u[1:4]
        tcmd[k] = u[0]
        th = min(max(th_trim * u[0] / thrust0, 0.0), 1.0)
        thr[k] = th
        act_rec[k] = act
        if injector is not None:
            injector.step(t[k], v, act)
        for j, s in enumerate(SURFACES):
            if injector is None or s not in injector.held:
                ex.lock(s, act[j] * d2r * sign[j])
        w_th(th)
        # the actuators move over the step towards the law's commands
        for j in range(3):
            target = min(max(u[1 + j], lo[j]), hi[j])
            step = min(max((target - act[j]) * lag[j], -rate[j]), rate[j])
            act[j] = min(max(act[j] + step, lo[j]), hi[j])
        t0 = clock()
        ok = run()
        step_s += clock() - t0
        if not ok:
            m = k + 1
            if _outside(V[:m]).any():
                break
            raise InputError(f"JSBSim stopped at t = {t[k]:.2f} s")
    return {"V": V[:m], "commands": cmds[:m], "throttle": thr[:m], "intended": act_rec[:m],
            "thrust_cmd_lbf": tcmd[:m], "step_s": step_s}
