"""Closed-loop simulation on the range: true aircraft + actuators + FCS + turbulence +
sensors + failures, compiled with CasADi.

One step (``dt_s``, 100 Hz by default) is a single SX Function:

1. the step's gust increment leaves the air-relative velocity (the inertial velocity is
   continuous), then the true aircraft's outputs at the step's start (:func:`toolbox.flight.truth.true_plant`)
   give the true measured signals (surface positions from the actuator states);
2. each signal goes through its delay line (the run's delay), is scaled by its gain (the
   run's scale factor, scale failures) and is sampled and held at its rate with its
   additive error (bias, noise, sensor failures; stuck signals are not updated);
3. the control law (:func:`toolbox.flight.control.fcs_function`) computes the commands;
4. the actuator failures turn commands into the plant's fault input (override, value,
   effectiveness per channel); jams, runaways and "replace" oscillations start from the
   surface position latched at onset;
5. classical RK4 integrates the true aircraft with the commands, the gusts and the wind
   held over the step; the surfaces' actuators are the run's units
   (:mod:`toolbox.flight.actuators`: bandwidth, rate limit, load effect).

Compiled, the step is C (CasADi's code generation) run by a loop written in C
(:func:`toolbox.codegen.compile_step_loop`): the loop walks the steps of each run and
writes states and records straight into the result arrays, once per plant model.
Without a C compiler a chunk of :data:`CHUNK` steps is the step's ``mapaccum``, evaluated
by CasADi's virtual machine, and a batch of runs the chunk's ``map`` (the same
expressions, so the same numbers to round-off). Everything that changes between runs
(gains, trim references, wind, uncertainty, sensor delays, failure and command
histories) is an input, so nothing recompiles.

Layouts (per step ``U``): pilot commands, mode flags, gusts (3) and their increments from
the previous step (3), sensor additive errors
(16), sensor update flags (16), actuator-failure inputs (24), sensor gains (16). Per run
``P``: trim references, gain schedule, uncertainty, wind, sensor delay selection, the
actuators' unit parameters (12).
"""
from __future__ import annotations

from functools import lru_cache
from typing import Dict, Optional, Tuple

import casadi as ca
import numpy as np

from models.f16 import F16Model, get_model
from toolbox.codegen import compile_step_loop
from toolbox.errors import InputError
from toolbox.flight.control import (MEAS_NAMES, MEAS_Y_INDEX, MODE_NAMES, N_SCHEDULE, N_XC,
                                    GAIN_NAMES, PILOT_NAMES, REF_NAMES, fcs_function)
from toolbox.flight.actuators import N_ACT_PARAMS
from toolbox.flight.failures import ACT_FIELDS, N_ACT, SURFACES
from toolbox.flight.truth import UNC_NAMES, WIND_NAMES, air_in_body, dcm, gust_jump, true_plant

CHUNK = 50
#: longest sensor delay, in steps (0.05 s at the default 0.01 s step)
MAX_DELAY_STEPS = 5
NM = len(MEAS_NAMES)
U_BLOCKS = (("pilot", len(PILOT_NAMES)), ("modes", len(MODE_NAMES)), ("gust", 3), ("gust_step", 3),
            ("sensor_add", NM), ("sensor_update", NM), ("actuator", N_ACT), ("sensor_gain", NM))
P_BLOCKS = (("ref", len(REF_NAMES)), ("schedule", N_SCHEDULE * (1 + len(GAIN_NAMES))),
            ("uncertainty", len(UNC_NAMES)), ("wind", len(WIND_NAMES)),
            ("delay", NM * (MAX_DELAY_STEPS + 1)), ("actuator_unit", len(SURFACES) * N_ACT_PARAMS))
#: recorded per step: true outputs (18), effective surfaces (4), measurements as held
#: (16), commands (4), air velocity in body axes (3)
N_REC = 18 + 4 + NM + 4 + 3
#: the light record (``full=False``): alpha, beta, vt (air-relative), alt
LIGHT_RECORDS = (7, 8, 6, 2)


def _offsets(blocks):
    out, k = {}, 0
    for name, n in blocks:
        out[name] = (k, k + n)
        k += n
    return out, k


U_SLICES, NU = _offsets(U_BLOCKS)
P_SLICES, NP = _offsets(P_BLOCKS)


def _blk(v, slices, name):
    a, b = slices[name]
    return v[a:b]


class ClosedLoopSimulator:
    """Compiled closed-loop chunks of one true-aircraft model (built once, reused).

    Parameters
    ----------
    model : F16Model
        The true aircraft's plant (thrust engine, actuators on); its uncertainty, the
        wind and the gusts are run inputs.
    dt_s : float
        Step, s (sensor rates must divide its rate).
    """

    def __init__(self, model: Optional[F16Model] = None, dt_s: float = 0.01,
                 compiled: bool = True):
        self.model = model if model is not None else get_model()
        m = self.model
        if m.engine != "thrust" or not m.with_actuators:
            raise InputError("the range flies the thrust-engine model with its actuators")
        if not (0 < dt_s <= 0.02):
            raise InputError(f"the closed-loop step must be within (0, 0.02] s, got {dt_s}")
        self.dt_s = float(dt_s)
        self.nz = m.nz
        self.lagged = list(m.lagged)
        self.nx_total = m.nz + N_XC + NM + NM * MAX_DELAY_STEPS + len(SURFACES)
        X = ca.SX.sym("X", self.nx_total)
        U = ca.SX.sym("U", NU)
        P = ca.SX.sym("P", NP)
        Xn, rec = self._step(X, U, P)
        # the measurement pass and the first RK4 stage share the outputs' expressions
        Xn, rec = ca.cse([Xn, rec])
        self.step = ca.Function("range_step", [X, U, P], [Xn, rec], ["X", "U", "P"],
                                ["X_next", "rec"])
        loops = compile_step_loop([self.step], "range_step", compiled)
        self.compiled = loops is not None
        if self.compiled:
            self._loop = loops["range_step"]
        else:
            light = ca.vertcat(*[rec[i] for i in LIGHT_RECORDS])
            step_l = ca.Function("range_step_light", [X, U, P], [Xn, light],
                                 ["X", "U", "P"], ["X_next", "rec"])
            self._full, self._lite = (self._chunk(f) for f in (self.step, step_l))
        self._maps: Dict[Tuple[str, int], ca.Function] = {}
        zz = ca.SX.sym("z", m.nz)
        ff = ca.SX.sym("f", 12)
        uu = ca.SX.sym("unc", len(UNC_NAMES))
        ww = ca.SX.sym("wind", len(WIND_NAMES))
        _, y, _ = true_plant(m, zz, ca.DM([3000.0, 0, 0, 0]), ff, ww, uu, ca.DM.eye(3))
        self._meas0 = ca.Function("range_meas", [zz, ff, uu, ww], [y])

    def _chunk(self, step: ca.Function) -> ca.Function:
        """:data:`CHUNK` steps as one (interpreted) Function, the step's ``mapaccum``."""
        Xk = ca.MX.sym("X0", self.nx_total)
        Uc = ca.MX.sym("U", NU, CHUNK)
        Pk = ca.MX.sym("P", NP)
        Xs, R = step.mapaccum(f"{step.name()}_acc", CHUNK, [0], [0])(
            Xk, Uc, ca.repmat(Pk, 1, CHUNK))
        return ca.Function(f"{step.name()}_chunk", [Xk, Uc, Pk], [Xs, R],
                           ["X0", "U", "P"], ["X", "rec"])

    # ------------------------------------------------------------------ the step
    def _step(self, X, U, P):
        m = self.model
        dt = self.dt_s
        nz = self.nz
        k = 0
        z = X[k:k + nz]; k += nz
        xc = X[k:k + N_XC]; k += N_XC
        held = X[k:k + NM]; k += NM
        buf = ca.reshape(X[k:k + NM * MAX_DELAY_STEPS], NM, MAX_DELAY_STEPS)
        k += NM * MAX_DELAY_STEPS
        mem = X[k:k + len(SURFACES)]
        pilot, modes, gust, dgust = (_blk(U, U_SLICES, n) for n in
                                     ("pilot", "modes", "gust", "gust_step"))
        s_add, s_upd = _blk(U, U_SLICES, "sensor_add"), _blk(U, U_SLICES, "sensor_update")
        s_gain = _blk(U, U_SLICES, "sensor_gain")
        a_unit = _blk(P, P_SLICES, "actuator_unit")
        act = ca.reshape(_blk(U, U_SLICES, "actuator"), len(ACT_FIELDS), len(SURFACES))
        ref, sched, unc, wind = (_blk(P, P_SLICES, n) for n in
                                 ("ref", "schedule", "uncertainty", "wind"))
        W = ca.reshape(_blk(P, P_SLICES, "delay"), NM, MAX_DELAY_STEPS + 1)
        z = gust_jump(z, dgust)
        R0 = dcm(z[3], z[4], z[5])
        # positions of the surfaces (actuator states) and their effectiveness
        pos = []
        for ch in (1, 2, 3):
            pos.append(z[m.nx + self.lagged.index(ch)] if ch in self.lagged else 0.0)
        pos = ca.vertcat(*pos)
        eff = ca.vertcat(1.0, act[4, 0], act[4, 1], act[4, 2])
        f_out = ca.vertcat(ca.DM.zeros(8), eff)
        _, y0, _ = true_plant(m, z, ca.DM.zeros(4), f_out, wind, unc, R0, gust)
        m_true = ca.vertcat(*[y0[i] for i in MEAS_Y_INDEX], pos)
        lines = ca.horzcat(m_true, buf)                      # (NM, D + 1): now, 1, 2.. ago
        m_del = ca.sum2(W * lines) * s_gain
        held_n = s_upd * (m_del + s_add) + (1 - s_upd) * held
        u, xc_n = fcs_function()(held_n, pilot, modes, xc, sched, ref, dt)
        # actuator failures -> plant fault input
        over, value = [0.0], [0.0]
        latch = []
        for j, ch in enumerate((1, 2, 3)):
            c = m.channels[ch]
            jam, run, run_off, flt, _, oadd, orep, oval = (act[i, j] for i in range(8))
            v_run = ca.fmin(ca.fmax(mem[j] + run_off, c.min_pos), c.max_pos)
            v = ca.if_else(jam > 0.5, mem[j], ca.if_else(run > 0.5, v_run, ca.if_else(
                flt > 0.5, 0.0, ca.if_else(orep > 0.5, mem[j] + oval, u[ch] + oval))))
            v = ca.fmin(ca.fmax(v, c.min_pos), c.max_pos)   # the surface's travel
            o = ca.fmax(ca.fmax(jam, run), ca.fmax(flt, ca.fmax(orep, oadd)))
            over.append(o)
            value.append(v)
            latch.append(ca.fmax(jam, ca.fmax(run, orep)))
        fault = ca.vertcat(*over, *value, eff)
        latch = ca.vertcat(*latch)

        def f(zz):
            return true_plant(m, zz, u, fault, wind, unc, R0, gust, a_unit)[0]

        k1, y1, s1 = true_plant(m, z, u, fault, wind, unc, R0, gust, a_unit)
        wb = air_in_body(z, wind, gust)
        k2 = f(z + dt / 2 * k1)
        k3 = f(z + dt / 2 * k2)
        k4 = f(z + dt * k3)
        z_n = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        # the latch holds through a failure; otherwise it follows the surface, so a failure
        # starting next step starts from the position it is at then
        pos_n = ca.vertcat(*[z_n[m.nx + self.lagged.index(ch)] for ch in (1, 2, 3)])
        mem_n = latch * mem + (1 - latch) * pos_n
        buf_n = ca.horzcat(m_true, buf[:, :MAX_DELAY_STEPS - 1])
        Xn = ca.vertcat(z_n, xc_n, held_n, ca.reshape(buf_n, -1, 1), mem_n)
        rec = ca.vertcat(y1, s1, held_n, u, wb)
        return Xn, rec

    # ------------------------------------------------------------------ helpers
    def initial_state(self, x, u, P) -> np.ndarray:
        """Closed-loop state at the aircraft state ``x`` with the actuators at ``u``:
        integrators zero, sensors and delay lines holding the true (error-free) signals."""
        z0 = self.model.plant_state(x, u)
        unc = P[P_SLICES["uncertainty"][0]:P_SLICES["uncertainty"][1]]
        f = np.r_[np.zeros(8), np.ones(4)]
        wind = P[P_SLICES["wind"][0]:P_SLICES["wind"][1]]
        y = np.asarray(self._meas0(z0, f, unc, wind)).ravel()
        m0 = np.r_[y[list(MEAS_Y_INDEX)], np.asarray(u, float)[1:4]]
        return np.r_[z0, np.zeros(N_XC), m0, np.tile(m0, MAX_DELAY_STEPS), np.asarray(u)[1:4]]

    @staticmethod
    def delay_weights(delay_steps) -> np.ndarray:
        d = np.asarray(delay_steps, int)
        if d.shape != (NM,) or d.min() < 0 or d.max() > MAX_DELAY_STEPS:
            raise InputError(f"sensor delays must be 0..{MAX_DELAY_STEPS} simulation steps "
                             f"per signal (at most {MAX_DELAY_STEPS} x dt_s)")
        W = np.zeros((NM, MAX_DELAY_STEPS + 1))
        W[np.arange(NM), d] = 1.0
        return W.ravel(order="F")

    # ------------------------------------------------------------------ runs
    def run(self, X0, U, P, full: bool = True, check=None) -> Tuple[np.ndarray, np.ndarray]:
        """One run: ``U`` (n, NU), ``P`` (NP,); returns states (n + 1, NX) and the record
        (n, N_REC) (``full``) or (n, 4): alpha, beta (air), vt (air), alt.

        ``check(first_step, record_rows)``, if given, is called after every
        :data:`CHUNK` steps (it may raise to stop a run that diverges or leaves the
        data)."""
        U = np.asarray(U, float)
        n = U.shape[0]
        if self.compiled:
            loop, sel = self._loop, (None if full else LIGHT_RECORDS)
            Xs = np.empty((n + 1, self.nx_total))
            Xs[0] = X0
            R = np.empty((n, N_REC if full else len(LIGHT_RECORDS)))
            Pc = np.asarray(P, float)[None]
            step = n if check is None else CHUNK
            for a in range(0, n, step):
                b = min(a + step, n)
                loop(Xs[a:a + 1].copy(), U[None, a:b], Pc, True,
                     (Xs[None, a:b + 1], R[None, a:b]), sel)
                if check is not None:
                    check(a, R[a:b])
            return Xs, R
        nch = -(-n // CHUNK)
        pad = nch * CHUNK - n
        Uc = np.ascontiguousarray(np.vstack([U, np.repeat(U[-1:], pad, axis=0)]))
        Xs = np.empty((nch * CHUNK + 1, self.nx_total))
        Xs[0] = X0
        nrec = N_REC if full else 4
        R = np.empty((nch * CHUNK, nrec))
        fun = self._full if full else self._lite
        buf, run = fun.buffer()
        Pc = np.ascontiguousarray(np.asarray(P, float))
        buf.set_arg(2, memoryview(Pc))
        for c in range(nch):
            a, b = c * CHUNK, (c + 1) * CHUNK
            buf.set_arg(0, memoryview(Xs[a]))
            buf.set_arg(1, memoryview(Uc[a:b]))
            buf.set_res(0, memoryview(Xs[a + 1:b + 1]))
            buf.set_res(1, memoryview(R[a:b]))
            run()
            if check is not None:
                check(a, R[a:min(b, n)])
        return Xs[:n + 1], R[:n]

    #: runs per call of the compiled loop (a batch stays interruptible between calls)
    RUNS_PER_CALL = 16

    def run_batch(self, X0, U, P, full: bool = False,
                  keep_states: bool = True) -> Tuple[np.ndarray, np.ndarray]:
        """Runs side by side: ``X0`` (B, NX), ``U`` (B, n, NU), ``P`` (B, NP); returns
        states (B, n + 1, NX) (``keep_states``; else only the last ones, (B, NX)) and
        records (B, n, N_REC or 4)."""
        U = np.asarray(U, float)
        B, n, _ = U.shape
        if self.compiled:
            sel = None if full else LIGHT_RECORDS
            X0 = np.ascontiguousarray(X0, float)
            P = np.ascontiguousarray(P, float)
            Xo = np.empty((B, n + 1, self.nx_total) if keep_states else (B, self.nx_total))
            Ro = np.empty((B, n, N_REC if full else len(LIGHT_RECORDS)))
            for a in range(0, B, self.RUNS_PER_CALL):
                b = min(a + self.RUNS_PER_CALL, B)
                self._loop(X0[a:b], U[a:b], P[a:b], keep_states, (Xo[a:b], Ro[a:b]), sel)
            return Xo, Ro
        key = ("full" if full else "lite", B)
        fun = self._maps.get(key)
        if fun is None:
            fun = self._maps[key] = (self._full if full else self._lite).map(B)
        nch = -(-n // CHUNK)
        pad = nch * CHUNK - n
        if pad:
            U = np.concatenate([U, np.repeat(U[:, -1:], pad, axis=1)], axis=1)
        nrec = N_REC if full else 4
        Xo = np.empty((B, n + 1, self.nx_total))
        Ro = np.empty((B, n, nrec))
        Xo[:, 0] = X0
        xk = np.ascontiguousarray(X0, float)
        Xc = np.empty((B, CHUNK, self.nx_total))
        Rc = np.empty((B, CHUNK, nrec))
        Pc = np.ascontiguousarray(np.asarray(P, float))
        buf, run = fun.buffer()
        buf.set_arg(2, memoryview(Pc))
        buf.set_res(0, memoryview(Xc))
        buf.set_res(1, memoryview(Rc))
        for c in range(nch):
            k0 = c * CHUNK
            Uk = np.ascontiguousarray(U[:, k0:k0 + CHUNK])
            buf.set_arg(0, memoryview(xk))
            buf.set_arg(1, memoryview(Uk))
            run()
            mm = min(CHUNK, n - k0)
            Xo[:, 1 + k0:1 + k0 + mm] = Xc[:, :mm]
            Ro[:, k0:k0 + mm] = Rc[:, :mm]
            xk = np.ascontiguousarray(Xc[:, -1])
        return (Xo if keep_states else Xo[:, -1].copy()), Ro


@lru_cache(maxsize=8)
def get_closed_loop(model: Optional[F16Model] = None, dt_s: float = 0.01) -> ClosedLoopSimulator:
    """A shared, cached closed-loop simulator per true-aircraft model and step."""
    return ClosedLoopSimulator(model if model is not None else get_model(), dt_s)
