"""The augmented Kalman filter: time-varying gains computed once, runs filtered in batch.

The model is linear and the same for every run, so the Kalman gains, the innovation
covariances and their whitening matrices depend only on the step and on which signals
are fresh at it (sample and hold: a signal is used at the steps its sensor updates,
``k % period == 0``). :class:`AugmentedFilter` computes them once for the run length
(the Riccati recursion from the model's initial covariance) and then filters a batch of
runs at once, numpy over the run axis: per step one prediction, one innovation and one
update of a ``(runs, nx)`` array. A measurement that is missing (NaN: a signal a source
does not have, or the record after a run left the aerodynamic data) is not used; from
the first step at which any used signal is missing the run's innovations are NaN.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toolbox.errors import InputError
from toolbox.fdi.augmented.actuators import actuator_positions
from toolbox.fdi.augmented.model import SIGNALS, AugmentedModel

__all__ = ["AugmentedFilter", "FilterOutput"]


@dataclass(frozen=True, eq=False)
class FilterOutput:
    """Innovations of a batch.

    ``innovations`` (runs, n, 9) model units, 0 for a signal not fresh at a step;
    ``whitened`` (runs, n, 9): ``L_k^-1`` times them (``S_k = L_k L_k'``), so a fault-free
    run's fresh entries are unit white noise under the model; ``valid`` (runs, n) bool;
    ``positions`` (runs, n + 1, 4) the nominal actuators' positions (thrust lbf, surfaces
    deg) the filter was fed. ``whitened`` adds, run by run, what the sensors' stated
    delay and scale tolerances make of the measured motion (the detection's);
    ``whitened_nominal`` uses ``S_k`` alone (the isolation's, as its signatures).
    """

    innovations: np.ndarray
    whitened: np.ndarray
    valid: np.ndarray
    positions: np.ndarray
    whitened_nominal: np.ndarray = None
    #: per run, step and signal: ``sqrt(S / (S + extra))`` of the tolerances' part (the
    #: isolation's weights)
    weights: np.ndarray = None


class AugmentedFilter:
    """The filter of an :class:`~toolbox.fdi.augmented.model.AugmentedModel` for runs of
    ``n_steps`` steps (gains computed here, once)."""

    def __init__(self, model: AugmentedModel, n_steps: int, activity=None, rates=None):
        if int(n_steps) < 1:
            raise InputError(f"a run needs at least one step, got {n_steps}")
        self.model = model
        self.n_steps = n = int(n_steps)
        m = model
        nx, ns = m.nx, len(SIGNALS)
        k = np.arange(n)
        self.fresh = (k[:, None] % m.period[None, :]) == 0          # (n, ns)
        self.K = np.zeros((n, nx, ns))
        self.W = np.zeros((n, ns, ns))
        self.S = np.zeros((n, ns, ns))
        P = m.P0.copy()
        F, Q, H, R = m.F, m.Q, m.H, m.R
        nd = 0 if m.Q_dist is None else m.Q_dist.shape[0]
        act = np.zeros((n, 2)) if activity is None else np.asarray(activity, float)[:n]
        grp = np.asarray(m.dist_groups, int)
        dv = np.zeros(ns) if m.delay_var is None else m.delay_var
        #: the noise covariance's scheduled part: delay tolerance times expected rate^2
        self.R_extra = (np.zeros((n, ns)) if rates is None
                        else dv * np.asarray(rates, float)[:n] ** 2)
        I = np.eye(nx)
        # per pattern of fresh signals (a few, repeating): its indices, rows and blocks
        patterns = {}
        for i in range(n):
            key = self.fresh[i].tobytes()
            pat = patterns.get(key)
            if pat is None:
                f = np.flatnonzero(self.fresh[i])
                ixf = np.ix_(f, f)
                pat = patterns[key] = (f, H[f], R[ixf], ixf)
            f, Hf, Rff, ixf = pat
            Rf = Rff + np.diag(self.R_extra[i, f])
            S = Hf @ P @ Hf.T + Rf
            S = 0.5 * (S + S.T)
            L = np.linalg.cholesky(S)
            Kf = np.linalg.solve(S, Hf @ P).T
            self.K[i][:, f] = Kf
            self.W[i][ixf] = np.linalg.inv(L)
            self.S[i][ixf] = S
            IKH = I - Kf @ Hf
            P = IKH @ P @ IKH.T + Kf @ Rf @ Kf.T
            Qk = Q
            if nd:
                w = 1.0 + m.manoeuvre_scale * act[i, grp] ** 2
                Qk = Q + np.tensordot(w, m.Q_dist, axes=1)
            P = F @ P @ F.T + Qk
            P = 0.5 * (P + P.T)
        self.dof = self.fresh.sum(axis=1)                            # (n,)
        self.P_end = P

    def impulse_responses(self, n_lags: int, at_step: int = None) -> np.ndarray:
        """The whitened innovations' response ``(2, 12, n_lags, 9)`` to a unit impulse
        at a step of parity 0 or 1 (at ``at_step`` or the step after it; default as late
        in the run as the lags allow) on
        each fault input: a surface's position (elevator, aileron, rudder, deg; through
        the model's input columns) and each measured signal (additive, model units).
        From the designer's model only: the fault signatures of the isolation."""
        m = self.model
        M = int(n_lags)
        n = self.n_steps
        if M + 4 > n:
            raise InputError(f"{M} lags do not fit in a run of {n} steps")
        ns = len(SIGNALS)
        out = np.zeros((2, 3 + ns, M, ns))
        last = n - M - 2
        base = last if at_step is None else min(max(int(at_step), 0), last)
        base -= base % 2
        ni = 3 + ns
        # every input side by side: a stack of matrix-vector products, each the one a
        # single input's recursion makes (the same numbers)
        for par in (0, 1):
            j0 = base + par
            e = np.zeros((ni, m.nx, 1))
            for lag in range(M):
                k = j0 + lag
                nu = np.matmul(m.H, e)
                if lag == 0:
                    nu[:3, :, 0] = nu[:3, :, 0] + m.Dn[:, 1:4].T
                    nu[3 + np.arange(ns), np.arange(ns), 0] += 1.0
                nu = np.where(self.fresh[k][:, None], nu, 0.0)
                out[par, :, lag] = np.matmul(self.W[k], nu)[:, :, 0]
                e = np.matmul(m.F, e - np.matmul(self.K[k], nu))
                if lag == 0:
                    e[:3, :, 0] = e[:3, :, 0] + m.Bm[:, 1:4].T + m.Bn[:, 1:4].T
        return out

    def _kinematics(self, x: np.ndarray, out: np.ndarray = None) -> np.ndarray:
        """The step's change of (phi, theta) by the exact Euler kinematics less the
        linearisation's, at the estimate ``x`` (the manoeuvres bank to 30 deg: the linear
        ``theta_dot = q`` misses ``-r sin(phi)`` of the coordinated turn). ``out``: a
        ``(runs, 2)`` array to write the exact kinematics into (the same numbers)."""
        m = self.model
        xt = m.x_trim
        phi, th = x[:, 0] + xt[0], x[:, 1] + xt[1]
        p, q, r = x[:, 5] + xt[5], x[:, 6] + xt[6], x[:, 7] + xt[7]
        sp, cp = np.sin(phi), np.cos(phi)
        nl = np.empty((x.shape[0], 2)) if out is None else out
        np.add(p, np.tan(th) * (q * sp + r * cp), out=nl[:, 0])
        np.subtract(q * cp, r * sp, out=nl[:, 1])
        return m.dt_s * (nl - x[:, :8] @ m.A_kin.T)

    def run(self, measurements: np.ndarray, commands: np.ndarray,
            valid_steps=None) -> FilterOutput:
        """Filter a batch: ``measurements`` (runs, n, 9) in :data:`SIGNALS` order, model
        units; ``commands`` (runs, n, 4) the FCS's (thrust lbf, surfaces deg)."""
        m = self.model
        Y = np.asarray(measurements, float)
        runs, n = Y.shape[:2]
        if n > self.n_steps:
            raise InputError(f"the filter was built for {self.n_steps} steps, the runs have {n}")
        pos = actuator_positions(commands[:, :n], m.u_trim, m.actuators, m.dt_s)
        du = pos - m.u_trim
        um = 0.5 * (du[:, :-1] + du[:, 1:])
        un = du[:, :-1]
        dY = Y - m.y_trim
        bad = ~np.isfinite(dY)
        if valid_steps is not None:
            vs = np.asarray(valid_steps, int).reshape(-1)
            bad |= np.arange(n)[None, :, None] >= vs[:, None, None]
        # a run is lost from the first step any used signal is missing
        lost = np.cumsum(bad.any(axis=2), axis=1) > 0                # (runs, n)
        dY = np.where(bad, 0.0, dY) - un @ m.Dn.T
        dY[:, ~self.fresh[:n]] = 0.0
        Ub = um @ m.Bm.T + un @ m.Bn.T                               # (runs, n, nx)
        x = np.zeros((runs, m.nx))
        nu = np.empty((runs, n, len(SIGNALS)))
        FT, HT = m.F.T, m.H.T
        HTm = HT[None] * self.fresh[:n, None, :]                     # masked output rows
        ext = bool(m.extended)
        nl = np.empty((runs, 2))
        K = self.K
        for k in range(n):
            e = dY[:, k] - x @ HTm[k]
            nu[:, k] = e
            x += e @ K[k].T
            if ext:
                corr = self._kinematics(x, nl)
                x = x @ FT
                x += Ub[:, k]
                x[:, :2] += corr
            else:
                x = x @ FT
                x += Ub[:, k]
        z = np.einsum("rkc,kdc->rkd", nu, self.W[:n])
        za, wt = self._adaptive_whitening(nu, np.where(bad, 0.0, Y - m.y_trim), n)
        for a in (nu, z, za):
            a[lost] = np.nan
        return FilterOutput(nu, za, ~lost, pos, z, wt)

    def _adaptive_whitening(self, nu: np.ndarray, dY: np.ndarray, n: int) -> np.ndarray:
        """The innovations whitened with the covariance ``S_k`` plus, per run, step and
        signal, what the sensors' stated tolerances add: ``delay_var * rate^2 +
        scale_var * deviation^2`` (the rate from the signal's own samples four updates
        apart, the deviation from the trim): a unit's delay and scale factor within
        specification move a manoeuvring signal by that much."""
        m = self.model
        if m.delay_var is None or (not np.any(m.delay_var) and not np.any(m.scale_var)):
            return np.einsum("rkc,kdc->rkd", nu, self.W[:n]), np.ones_like(nu)
        runs = nu.shape[0]
        span = 4 * m.period
        rate = np.zeros_like(dY)
        for c in range(dY.shape[2]):
            P = int(span[c])
            rate[:, P:, c] = (dY[:, P:, c] - dY[:, :-P, c]) / (P * m.dt_s)
        # the rates' timing error: on the attitudes only (a gyro's or an accelerometer's
        # is followed by the filter's own states and disturbances; an attitude's is not)
        att = np.isin(np.array(SIGNALS), ("phi", "theta")).astype(float)
        extra = att * np.maximum(m.delay_var * rate ** 2 - self.R_extra[None, :n], 0.0) \
            + m.scale_var * dY ** 2
        fresh = self.fresh[:n]
        out = np.empty_like(nu)
        d = np.arange(nu.shape[-1])
        for a in range(0, n, 250):                 # in slices of steps: memory
            b = min(n, a + 250)
            S = np.broadcast_to(self.S[a:b], (runs,) + self.S[a:b].shape).copy()
            S[:, :, d, d] += (np.where(fresh[None, a:b], extra[:, a:b], 0.0)
                              + np.where(fresh[None, a:b], 0.0, 1.0))
            L = np.linalg.cholesky(S)
            out[:, a:b] = np.linalg.solve(L, nu[:, a:b, :, None])[..., 0]
        Sd = np.diagonal(self.S[:n], axis1=1, axis2=2)[None]
        with np.errstate(divide="ignore", invalid="ignore"):
            wt = np.where(fresh[None], np.sqrt(Sd / (Sd + extra)), 1.0)
        return out, np.nan_to_num(wt, nan=1.0)
