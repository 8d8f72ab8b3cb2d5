"""The extended Kalman filter of :mod:`toolbox.fdi.residuals.ekf` over many runs in compiled code.

One sample of the filter - the prediction (the chained RK4 substeps and their
Jacobians), the covariance prediction ``Phi P Phi' + Gamma Qw Gamma'``, the innovation and
its covariance ``S = H P H' + R``, the lower Cholesky factor of ``S``, the gain, the Joseph
update - is one CasADi Function ``(X, U, P) -> (X_next, rec)`` with the filter's state
``X = [z; P]``, the sample's inputs ``U = [cmd; y]`` and the constants ``P = [R; Qw]``.
:func:`toolbox.codegen.compile_step_loop` compiles it with a loop in C that walks the
samples of every run of a batch, so a batch of runs is one call (no Python per sample).

The arithmetic is :meth:`toolbox.fdi.residuals.ekf.ExtendedKalman.run`'s, written out: the
Cholesky factor by the textbook recurrence, the gain ``K = P H' S^-1`` through that factor
(two triangular solves) instead of LAPACK's general solve. The numbers agree to rounding
(a test holds them to 1e-9 of the interpreted filter's).

A run whose filter loses itself (``S`` not positive definite or a state that is not
finite: the interpreted filter's ``LinAlgError``) is flagged; its whitened innovations
are NaN from there on.
"""
from __future__ import annotations

from typing import Dict, Tuple

import casadi as ca
import numpy as np

__all__ = ["get_ekf_step", "EKFStep"]

_CACHE: Dict[Tuple, "EKFStep"] = {}


def _chol_lower(S):
    """Lower Cholesky factor of a symmetric SX matrix (NaN where not positive definite)."""
    p = S.shape[0]
    L = [[ca.SX(0) for _ in range(p)] for _ in range(p)]
    for j in range(p):
        d = S[j, j]
        for k in range(j):
            d = d - L[j][k] * L[j][k]
        L[j][j] = ca.sqrt(d)
        for i in range(j + 1, p):
            s = S[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s / L[j][j]
    return L


def _forward(L, B):
    """``L^-1 B`` for a lower-triangular ``L`` (list of lists) and an SX matrix ``B``."""
    p = len(L)
    rows = []
    for i in range(p):
        r = B[i, :]
        for k in range(i):
            r = r - L[i][k] * rows[k]
        rows.append(r / L[i][i])
    return ca.vertcat(*rows)


def _backward(L, B):
    """``L^-T B``."""
    p = len(L)
    rows = [None] * p
    for i in reversed(range(p)):
        r = B[i, :]
        for k in range(i + 1, p):
            r = r - L[k][i] * rows[k]
        rows[i] = r / L[i][i]
    return ca.vertcat(*rows)


class EKFStep:
    """One sample of the filter as a step Function, and its compiled loop (or None)."""

    def __init__(self, pred: ca.Function, nz: int, keep: np.ndarray, p: int, compiled: bool):
        from toolbox.codegen import compile_step_loop

        keep = [int(i) for i in keep]
        nk = len(keep)
        self.nz, self.nk, self.p = nz, nk, p
        # the update in scalar code
        zn = ca.SX.sym("zn", nz)
        Phi_f = ca.SX.sym("Phi", nz, nz)
        Gam_f = ca.SX.sym("Gam", nz, 4)
        yh = ca.SX.sym("yh", p)
        H_f = ca.SX.sym("H", p, nz)
        Pc = ca.SX.sym("P", nk, nk)
        y = ca.SX.sym("y", p)
        Rd = ca.SX.sym("R", p)
        Qw = ca.SX.sym("Qw", 4, 4)
        Phi = Phi_f[keep, keep]
        Gam = Gam_f[keep, :]
        Pm = ca.mtimes([Phi, Pc, Phi.T]) + ca.mtimes([Gam, Qw, Gam.T])
        H = H_f[:, keep]
        e = y - yh
        R = ca.diag(Rd)
        S = ca.mtimes([H, Pm, H.T]) + R
        S = 0.5 * (S + S.T)
        L = _chol_lower(S)
        HP = ca.mtimes(H, Pm)
        K = _backward(L, _forward(L, HP)).T                 # (S^-1 H P)'
        w = _forward(L, e)
        nis = ca.dot(w, w)
        zk = ca.SX(zn)
        zk[keep] = zn[keep] + ca.mtimes(K, e)
        A = ca.SX.eye(nk) - ca.mtimes(K, H)
        Pp = ca.mtimes([A, Pm, A.T]) + ca.mtimes([K, R, K.T])
        upd = ca.Function("f16_ekf_update", [zn, Phi_f, Gam_f, yh, H_f, Pc, y, Rd, Qw],
                          [zk, ca.vec(Pp), ca.vertcat(e, w, nis, ca.vec(S))])
        # the sample: prediction then update, states and records as dense columns
        X = ca.MX.sym("X", nz + nk * nk)
        U = ca.MX.sym("U", 4 + p)
        Pr = ca.MX.sym("Pr", p + 16)
        z = X[:nz]
        zp, Phim, Gamm, yhm, Hm = pred(z, U[:4])
        zk_m, Pv, rec = upd(zp, Phim, Gamm, yhm, Hm, ca.reshape(X[nz:], nk, nk), U[4:],
                            Pr[:p], ca.reshape(Pr[p:], 4, 4))
        self.n_rec = p + p + 1 + p * p + nz
        self.step = ca.Function("f16_ekf_sample", [X, U, Pr],
                                [ca.vertcat(zk_m, Pv), ca.vertcat(rec, zp)],
                                ["X", "U", "P"], ["X_next", "rec"])
        loops = compile_step_loop([self.step], "f16_ekf_sample", compiled) if compiled else None
        self.loop = None if loops is None else loops["f16_ekf_sample"]

    def run(self, Y: np.ndarray, U: np.ndarray, z0: np.ndarray, P0: np.ndarray,
            R: np.ndarray, Qw: np.ndarray):
        """Filter ``B`` runs: ``Y`` (B, n, p), ``U`` (B, n, 4), ``z0`` (B, nz), ``P0``
        (nk, nk). Returns ``(innovations, normalized, S, z_prior, nis, lost)``."""
        B, n, p = Y.shape
        nz, nk = self.nz, self.nk
        X0 = np.empty((B, nz + nk * nk))
        X0[:, :nz] = z0
        X0[:, nz:] = np.asarray(P0, float).reshape(-1, order="F")
        Uin = np.concatenate([U, Y], axis=2)
        Pin = np.tile(np.r_[np.diag(R), np.asarray(Qw, float).reshape(-1, order="F")], (B, 1))
        if self.loop is not None:
            with np.errstate(all="ignore"):
                _, rec = self.loop(X0, Uin, Pin, keep_states=False)
        else:                            # no compiler: the step's mapaccum per run
            acc = self.step.mapaccum("f16_ekf_acc", n, [0], [0])
            rec = np.empty((B, n, self.n_rec))
            for b in range(B):
                _, r = acc(X0[b], Uin[b].T, np.tile(Pin[b][:, None], (1, n)))
                rec[b] = np.asarray(r).T
        e = rec[:, :, :p]
        w = rec[:, :, p:2 * p]
        nis = rec[:, :, 2 * p]
        S = rec[:, :, 2 * p + 1:2 * p + 1 + p * p].reshape(B, n, p, p).transpose(0, 1, 3, 2)
        zp = rec[:, :, 2 * p + 1 + p * p:]
        lost = ~(np.all(np.isfinite(w), axis=(1, 2)) & np.all(np.isfinite(zp), axis=(1, 2))
                 & np.all(np.isfinite(S), axis=(1, 2, 3)))
        return e, w, S, zp, nis, lost


def get_ekf_step(pred: ca.Function, nz: int, keep, p: int, compiled: bool) -> EKFStep:
    """The (cached) :class:`EKFStep` of a prediction Function."""
    key = (pred.name(), id(pred), int(nz), tuple(int(i) for i in keep), int(p), bool(compiled))
    hit = _CACHE.get(key)
    if hit is None or hit[0] is not pred:
        hit = (pred, EKFStep(pred, nz, keep, p, compiled))
        _CACHE[key] = hit
    return hit[1]
