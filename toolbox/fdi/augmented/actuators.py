"""The designer's nominal actuators driven by the FCS's commands, as the augmented
filter and the identification from flight logs use them: saturation, a first-order lag
at the stated bandwidth and the rate limit, integrated by RK4 at the range's step, in
one compiled loop (or in numpy without a compiler, to the same numbers)."""
from __future__ import annotations

import numpy as np

__all__ = ["actuator_positions"]


def actuator_positions(commands: np.ndarray, u0: np.ndarray, actuators, dt_s: float
                       ) -> np.ndarray:
    """The nominal actuators' positions ``(runs, n_steps + 1, 4)`` driven by the FCS's
    commands ``(runs, n_steps, 4)`` from the trim ``u0``: saturation, first-order lag at
    the bandwidth, rate limit, integrated by RK4 at ``dt_s`` (as the range integrates).

    The steps run in one compiled loop (:func:`toolbox.codegen.compile_step_loop`; the
    same operations in the same order as the numpy loop :func:`_actuator_positions_numpy`,
    so the same numbers to the last bit, tested), or in numpy without a compiler."""
    cmd = np.asarray(commands, float)
    actuators = [a[1] if isinstance(a[0], str) else a for a in actuators]
    lo = np.array([a[0] for a in actuators])
    hi = np.array([a[1] for a in actuators])
    rate = np.array([a[2] for a in actuators])
    gain = np.array([a[3] for a in actuators])
    runs, n = cmd.shape[:2]
    a0 = np.broadcast_to(np.asarray(u0, float), (runs, 4))
    tgt_all = np.clip(np.nan_to_num(cmd, nan=0.0), lo, hi)
    loop = _actuator_loop()
    if loop is None or not (np.all(np.isfinite(tgt_all)) and np.all(np.isfinite(a0))):
        return _actuator_positions_numpy(tgt_all, a0, rate, gain, float(dt_s))
    P = np.tile(np.r_[gain, rate, float(dt_s)], (runs, 1))
    X, _ = loop(a0, tgt_all, P, keep_states=True)
    return X


def _actuator_positions_numpy(tgt_all, a0, rate, gain, h) -> np.ndarray:
    """:func:`actuator_positions`' steps in numpy (targets already saturated)."""
    runs, n = tgt_all.shape[:2]
    out = np.empty((runs, n + 1, 4))
    a = np.array(a0, float)
    out[:, 0] = a
    for k in range(n):
        tgt = tgt_all[:, k]
        k1 = np.clip(gain * (tgt - a), -rate, rate)
        k2 = np.clip(gain * (tgt - a - h / 2 * k1), -rate, rate)
        k3 = np.clip(gain * (tgt - a - h / 2 * k2), -rate, rate)
        k4 = np.clip(gain * (tgt - a - h * k3), -rate, rate)
        a = a + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[:, k + 1] = a
    return out


_ACTUATOR_LOOP: list = []


def _actuator_loop():
    """The compiled RK4 step of the four nominal actuators (targets saturated
    beforehand), written as the numpy loop computes it, or None without a compiler."""
    if _ACTUATOR_LOOP:
        return _ACTUATOR_LOOP[0]
    import casadi as ca

    from toolbox.codegen import compile_step_loop

    x = ca.SX.sym("x", 4)
    tgt = ca.SX.sym("u", 4)
    p = ca.SX.sym("p", 9)
    gain, rate, h = p[:4], p[4:8], p[8]

    def clip(v):
        return ca.fmin(ca.fmax(v, -rate), rate)

    k1 = clip(gain * (tgt - x))
    k2 = clip(gain * (tgt - x - h / 2 * k1))
    k3 = clip(gain * (tgt - x - h / 2 * k2))
    k4 = clip(gain * (tgt - x - h * k3))
    step = ca.Function("fc_nominal_actuators", [x, tgt, p],
                       [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), x])
    loops = compile_step_loop([step], "fc_nominal_actuators")
    _ACTUATOR_LOOP.append(None if loops is None else loops[step.name()])
    return _ACTUATOR_LOOP[0]
