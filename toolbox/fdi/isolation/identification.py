"""Fault identification from a linear model: least-squares input offsets (stuck surface
positions) from a residual after a known or unknown onset.

The residual of a fault that offsets inputs ``inputs`` by constant amounts from
``onset_s`` is, on the linearisation, the sum of the step responses of those inputs:
:func:`step_response_matrix` builds them, :func:`identify_input_offsets` fits the offsets
by (whitened) least squares, and :func:`identify_with_unknown_onset` scores every
candidate onset in the alarm's test window and keeps the best.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from toolbox.errors import InputError

__all__ = ["step_response_matrix", "input_response", "IdentificationResult",
           "identify_input_offsets", "identify_with_unknown_onset"]


def _ss_matrices(sys):
    A = np.atleast_2d(np.asarray(sys.A, float))
    B = np.atleast_2d(np.asarray(sys.B, float))
    C = np.atleast_2d(np.asarray(sys.C, float))
    D = np.atleast_2d(np.asarray(sys.D, float))
    return A, B, C, D


def step_response_matrix(sys, dt_s: float, n_steps: int, inputs: Sequence[int]) -> np.ndarray:
    """Sampled unit-step responses, from zero state, of the outputs to each listed input.

    A continuous model is discretised by zero-order hold (exact for a step held from
    sample 0). Returns ``(n_steps, p, len(inputs))``; sample 0 is the step instant.
    """
    from toolbox.fdi.residuals.kalman import discretize_zoh

    A, B, C, D = _ss_matrices(sys)
    m = B.shape[1]
    idx = [int(i) for i in inputs]
    if not idx or any(i < 0 or i >= m for i in idx):
        raise InputError(f"inputs must be indices in 0..{m - 1}, got {list(inputs)}")
    sys_dt = getattr(sys, "dt", 0)
    if sys_dt in (0, None, False):
        Ad, Bd = discretize_zoh(A, B, dt_s)
    else:
        if not np.isclose(dt_s, sys_dt):
            raise InputError(f"dt_s = {dt_s} does not match the discrete model's dt = {sys_dt}")
        Ad, Bd = A, B
    n = A.shape[0]
    X = np.zeros((n, len(idx)))
    out = np.empty((int(n_steps), C.shape[0], len(idx)))
    for k in range(int(n_steps)):
        out[k] = C @ X + D[:, idx]
        X = Ad @ X + Bd[:, idx]
    return out


def input_response(sys, U: np.ndarray, dt_s: float) -> np.ndarray:
    """Sampled output response, from zero state, to inputs ``U`` (n, m), each held over
    its sample interval (zero-order hold): row ``k`` is the output at the end of
    interval ``k``, as the plant's measurements are sampled."""
    from toolbox.fdi.residuals.kalman import discretize_zoh

    A, B, C, D = _ss_matrices(sys)
    U = np.asarray(U, float)
    if U.ndim != 2 or U.shape[1] != B.shape[1]:
        raise InputError(f"inputs must be (n, {B.shape[1]}), got {U.shape}")
    Ad, Bd = discretize_zoh(A, B, dt_s)
    x = np.zeros(A.shape[0])
    out = np.empty((U.shape[0], C.shape[0]))
    for k, u in enumerate(U):
        x = Ad @ x + Bd @ u
        out[k] = C @ x + D @ u
    return out


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """Least-squares estimate of constant input offsets after a fault onset.

    Attributes
    ----------
    inputs : tuple of int
        Indices of the inputs estimated.
    offset : ndarray
        Estimated input deviation ``delta_u`` (input units) of each listed input.
    std_error : ndarray
        Standard errors assuming the residual noise white with covariance ``V``
        (optimistic when it is not).
    rms_fit : float
        Root-mean-square of the whitened fit residual (about 1 when the model explains
        the residual down to noise).
    """

    inputs: Tuple[int, ...]
    offset: np.ndarray
    std_error: np.ndarray
    rms_fit: float

    def stuck_position(self, operating_input: Sequence[float]) -> np.ndarray:
        """Stuck positions ``u0 + delta_u`` (for lock-in-place, float, hard-over)."""
        u0 = np.asarray(operating_input, float)[list(self.inputs)]
        return u0 + self.offset

    def effectiveness(self, operating_input: Sequence[float]) -> np.ndarray:
        """Remaining gain ``k = 1 + delta_u / u0`` (loss of effectiveness on a constant command)."""
        u0 = np.asarray(operating_input, float)[list(self.inputs)]
        if np.any(u0 == 0):
            raise InputError("loss of effectiveness is not identifiable for an input with zero command")
        return 1.0 + self.offset / u0

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame({"input": self.inputs, "offset": self.offset, "std_error": self.std_error})


def identify_input_offsets(sys, residuals: np.ndarray, *, dt_s: float, onset_s: float,
                           inputs: Sequence[int], V: Optional[np.ndarray] = None,
                           t0_s: float = 0.0, horizon_s: Optional[float] = None) -> IdentificationResult:
    """Estimate constant actuator offsets from a plant-minus-model residual.

    With a linear model of the plant about its operating point and the nominal model
    fed the operating inputs, a fault holding input ``i`` at ``u0_i + delta_i`` from
    ``onset_s`` on gives the residual ``r(t) = sum_i delta_i s_i(t - onset) + noise``,
    ``s_i`` the step response to input ``i``. ``delta`` is the generalised least-squares
    fit (weight ``V^-1``) over ``[onset_s, onset_s + horizon_s]``. Works for unstable
    models over a horizon short enough to stay near the linear regime.

    Parameters
    ----------
    sys : control.StateSpace
        Linear model whose outputs match the residual channels.
    residuals : array ``(n_steps, p)``
    dt_s, onset_s, t0_s : float
        Sample time, fault onset and time of sample 0 (s).
    inputs : sequence of int
        Faulty inputs (e.g. from isolation).
    V : array ``(p, p)``, optional
        Residual noise covariance (default identity).
    horizon_s : float, optional
        Length of the fit span (default: to the end of the run).
    """
    from toolbox.fdi.decision.detection import as_residuals

    r = as_residuals(residuals)
    if r.ndim != 2:
        raise InputError("identify_input_offsets takes one run (n_steps, p)")
    n_steps, p = r.shape
    A, B, C, D = _ss_matrices(sys)
    if C.shape[0] != p:
        raise InputError(f"model has {C.shape[0]} outputs, residuals {p} channels")
    k0 = int(np.ceil((onset_s - t0_s) / dt_s - 1e-9))
    if k0 < 0 or k0 >= n_steps:
        raise InputError(f"onset {onset_s} s is outside the run [{t0_s}, {t0_s + (n_steps - 1) * dt_s}] s")
    k1 = n_steps if horizon_s is None else min(n_steps, k0 + int(round(horizon_s / dt_s)) + 1)
    n = k1 - k0
    if n * p <= len(inputs):
        raise InputError("too few samples after the onset to identify the offsets")
    Sresp = step_response_matrix(sys, dt_s, n, inputs)          # (n, p, q)
    Vm = np.eye(p) if V is None else np.asarray(V, float)
    Lc = np.linalg.cholesky(Vm)
    Wr = np.linalg.solve(Lc, r[k0:k1].T).T                      # whitened residual (n, p)
    Ws = np.einsum("ij,kjq->kiq", np.linalg.inv(Lc), Sresp)     # whitened regressors
    X = Ws.reshape(n * p, -1)
    y = Wr.reshape(-1)
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    XtX = X.T @ X
    if np.linalg.matrix_rank(XtX) < XtX.shape[0]:
        raise InputError("the listed inputs have indistinguishable effects on the residuals")
    cov = np.linalg.inv(XtX)
    fit = y - X @ coef
    return IdentificationResult(tuple(int(i) for i in inputs), coef, np.sqrt(np.diag(cov)),
                                float(np.sqrt(np.mean(fit ** 2))))


def identify_with_unknown_onset(sys, r: np.ndarray, V: np.ndarray, *, dt_s: float, t0_s: float,
                                window: int, alarm_s: float, horizon_s: float,
                                inputs: Sequence[int]) -> "IdentificationResult":
    """Input offsets with the onset unknown: every sample of the alarm's test window is a
    candidate onset; each is scored by the whitened squared error over the same span (from
    the window's start to ``horizon_s`` after the alarm; the model predicts no change
    before its onset), and the best fit is returned.

    Parameters
    ----------
    sys : control.StateSpace
        Linear model from the inputs to the residual outputs.
    r : ndarray (n_samples, n_outputs)
        Residual of one run, sampled every ``dt_s`` from ``t0_s``.
    V : ndarray (n_outputs, n_outputs)
        Fault-free residual covariance (whitening).
    window : int
        Samples of the detection test's window.
    alarm_s, horizon_s : float
        Alarm time and how long after it the fit looks, s.
    inputs : sequence of int
        The inputs whose offsets are fitted.
    """
    dt, t0 = dt_s, t0_s
    Linv = np.linalg.inv(np.linalg.cholesky(V))
    z = r @ Linv.T
    k_start = max(0, int(np.ceil((alarm_s - window * dt - t0) / dt - 1e-9)))
    t_end = alarm_s + horizon_s
    best, best_sse = None, np.inf
    for j in range(window + 1):
        cand = alarm_s - j * dt
        if cand < t0:
            break
        fit = identify_input_offsets(sys, r, dt_s=dt, onset_s=cand, inputs=inputs, V=V,
                                     t0_s=t0, horizon_s=t_end - cand)
        k0 = int(np.ceil((cand - t0) / dt - 1e-9))
        k1 = min(r.shape[0], k0 + int(round((t_end - cand) / dt)) + 1)
        sse = fit.rms_fit ** 2 * (k1 - k0) * r.shape[1] + float((z[k_start:k0] ** 2).sum())
        if sse < best_sse:
            best, best_sse = fit, sse
    return best
