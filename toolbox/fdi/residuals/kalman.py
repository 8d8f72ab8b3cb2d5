"""Steady-state Kalman filter innovations as a residual generator.

From a linear model (a python-control :class:`control.StateSpace`, continuous or
discrete; deviations from an operating point)::

    x' = A x + B (u + w),     y = C x + D (u + w) + v

with white noise ``w`` on (some of) the inputs and measurement noise ``v``, the filter
is discretised at ``dt_s`` with a zero-order hold and its steady-state gain comes from
the discrete algebraic Riccati equation. Its innovations
``e(k) = y(k) - C xhat(k|k-1) - D u(k)`` are, in steady state and without fault, white
Gaussian with covariance ``S = C P C' + R_d``: the windowed chi-square statistic on them
has its nominal chi-square(``N p``) distribution.

Noise models
    ``"zoh"`` (default): each input-noise sample is held over one sample interval with
    covariance ``input_noise_cov`` (a simulator adding a fresh draw each step does this;
    a band-limited white noise of power spectral density ``PSD`` has ``cov = PSD / dt``).
    ``"continuous"``: ``w`` is continuous white noise of intensity ``input_noise_cov``
    (units^2 s); the discrete process noise is computed by Van Loan's method.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from toolbox.errors import InputError
from toolbox.lazy import lazy_module

linalg = lazy_module("scipy.linalg")

__all__ = ["discretize_zoh", "observable_subsystem", "undetectable_modes", "SteadyStateKalman",
           "InnovationResult", "design_kalman"]


def discretize_zoh(A: np.ndarray, B: np.ndarray, dt_s: float):
    """Zero-order-hold discretisation ``(Ad, Bd)`` by one matrix exponential."""
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * dt_s
    M[:n, n:] = B * dt_s
    E = linalg.expm(M)
    return E[:n, :n], E[:n, n:]


def _obs_basis(A: np.ndarray, C: np.ndarray, rtol: float):
    n = A.shape[0]
    # the observable subspace does not change when A is scaled or a block row of the
    # observability matrix is rescaled; both keep fast modes (large |eig|) from
    # swamping the slow ones in the rank decision
    a = np.abs(A).max()
    As = A / a if a > 0 else A
    blocks, M = [], C.copy()
    for _ in range(n):
        nm = np.abs(M).max()
        blocks.append(M / nm if nm > 0 else M)
        M = M @ As
    O = np.vstack(blocks)
    _, s, Vt = np.linalg.svd(O)
    tol = rtol * (s[0] if s.size and s[0] > 0 else 1.0)
    r = int((s > tol).sum())
    return Vt[:r].T, Vt[r:].T          # observable directions, unobservable subspace


def _state_names(sys, n: int):
    names = getattr(sys, "state_labels", None)
    return list(names) if names is not None and len(names) == n else [f"x[{i}]" for i in range(n)]


def observable_subsystem(sys, rtol: float = 1e-9):
    """The observable part of a state-space model (same input-output behaviour).

    The unobservable subspace ``U`` (null space of the observability matrix) is
    ``A``-invariant and ``C U = 0``; with an orthonormal basis ``T_o`` of its orthogonal
    complement, ``(T_o' A T_o, T_o' B, C T_o, D)`` has the same transfer function and is
    observable. Use it before :func:`design_kalman` when some states never reach the
    outputs (e.g. the F-16's north and east positions for attitude and rate outputs).

    Returns
    -------
    (control.StateSpace, ndarray)
        The reduced model and ``T_o`` (``x ~ T_o z``).
    """
    import control

    A = np.atleast_2d(np.asarray(sys.A, float))
    B = np.atleast_2d(np.asarray(sys.B, float))
    C = np.atleast_2d(np.asarray(sys.C, float))
    D = np.atleast_2d(np.asarray(sys.D, float))
    To, _ = _obs_basis(A, C, rtol)
    if To.shape[1] == 0:
        raise InputError("no state of the model is observable from its outputs")
    kw = {}
    for attr, key in (("input_labels", "inputs"), ("output_labels", "outputs")):
        lab = getattr(sys, attr, None)
        if lab is not None:
            kw[key] = list(lab)
    dt = getattr(sys, "dt", 0)
    red = control.ss(To.T @ A @ To, To.T @ B, C @ To, D, dt, **kw)
    return red, To


def undetectable_modes(A: np.ndarray, C: np.ndarray, discrete: bool, names=None, rtol: float = 1e-9):
    """Unobservable eigenvalues that are not asymptotically stable, with the states they involve.

    Returns a list of ``(eigenvalue, [state names])``; empty when ``(A, C)`` is detectable.
    """
    n = A.shape[0]
    names = list(names) if names is not None else [f"x[{i}]" for i in range(n)]
    _, Tu = _obs_basis(A, C, rtol)
    if Tu.shape[1] == 0:
        return []
    Au = Tu.T @ A @ Tu
    lam, W = np.linalg.eig(Au)
    out = []
    for i, li in enumerate(lam):
        unstable = abs(li) >= 1 - 1e-9 if discrete else li.real >= -1e-9
        if unstable:
            v = np.abs(Tu @ W[:, i])
            involved = [names[j] for j in np.flatnonzero(v > 0.1 * v.max())]
            out.append((complex(li), involved))
    return out


def _van_loan(A: np.ndarray, G: np.ndarray, Qc: np.ndarray, dt_s: float) -> np.ndarray:
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A * dt_s
    M[:n, n:] = G @ Qc @ G.T * dt_s
    M[n:, n:] = A.T * dt_s
    E = linalg.expm(M)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    return 0.5 * (Qd + Qd.T)


def _as_cov(X, m: int, name: str) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim == 0:
        X = np.full(m, float(X))
    if X.ndim == 1:
        if X.shape != (m,):
            raise InputError(f"{name} must have {m} entries (or be {m}x{m}), got shape {X.shape}")
        X = np.diag(X)
    if X.shape != (m, m):
        raise InputError(f"{name} must be {m}x{m}, got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise InputError(f"{name} contains non-finite values")
    if not np.allclose(X, X.T):
        raise InputError(f"{name} is not symmetric")
    if m and np.linalg.eigvalsh(X)[0] < -1e-12 * max(1.0, np.abs(X).max()):
        raise InputError(f"{name} is not positive semi-definite")
    return X


@dataclass(frozen=True, eq=False)
class InnovationResult:
    """Innovations of a filter run.

    Attributes
    ----------
    innovations : ndarray ``(..., n_steps, p)``
        ``e(k)``.
    normalized : ndarray ``(..., n_steps, p)``
        ``S^{-1/2} e(k)`` (Cholesky factor), white with identity covariance.
    S : ndarray ``(p, p)``
        Innovation covariance.
    state_estimates : ndarray ``(..., n_steps, n)``
        ``xhat(k|k-1)``.
    dt_s : float
    """

    innovations: np.ndarray
    normalized: np.ndarray
    S: np.ndarray
    state_estimates: np.ndarray
    dt_s: float

    def to_pandas(self, output_names: Optional[Sequence[str]] = None):
        """Long table: run, time_s and one column per innovation channel."""
        import pandas as pd

        e = self.innovations
        e3 = e[None] if e.ndim == 2 else e
        p = e3.shape[-1]
        names = list(output_names) if output_names is not None else [f"e{i}" for i in range(p)]
        n_runs, n_steps = e3.shape[:2]
        df = pd.DataFrame(e3.reshape(-1, p), columns=names)
        df.insert(0, "time_s", np.tile(self.dt_s * np.arange(n_steps), n_runs))
        df.insert(0, "run", np.repeat(np.arange(n_runs), n_steps))
        return df

    def plot(self, output_names: Optional[Sequence[str]] = None, run: int = 0):
        """One panel per channel: innovation of one run with +-3 sqrt(S_ii); returns the figure."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        e = self.innovations if self.innovations.ndim == 2 else self.innovations[run]
        p = e.shape[-1]
        names = list(output_names) if output_names is not None else [f"e{i}" for i in range(p)]
        t = self.dt_s * np.arange(e.shape[0])
        fig, axes = plt.subplots(p, 1, figsize=(7, 1.6 * p + 0.5), sharex=True, squeeze=False)
        for i, ax in enumerate(axes[:, 0]):
            sd = np.sqrt(self.S[i, i])
            ax.plot(t, e[:, i], lw=0.7)
            ax.axhline(3 * sd, color="k", ls="--", lw=0.8)
            ax.axhline(-3 * sd, color="k", ls="--", lw=0.8)
            ax.set_ylabel(names[i])
        axes[-1, 0].set_xlabel("time (s)")
        fig.tight_layout()
        return fig


@dataclass(frozen=True, eq=False)
class SteadyStateKalman:
    """A steady-state one-step predictor ``xhat(k+1|k) = Ad xhat + Bd u + L e``.

    Attributes
    ----------
    Ad, Bd, C, D : ndarray
        Discrete model (sample time ``dt_s``).
    Qd : ndarray ``(n, n)``
        Discrete process-noise covariance.
    Rd : ndarray ``(p, p)``
        Discrete measurement-noise covariance (includes noise fed through ``D``).
    Nd : ndarray ``(n, p)``
        Cross covariance of process and measurement noise.
    P : ndarray ``(n, n)``
        Steady prior error covariance (DARE solution).
    L : ndarray ``(n, p)``
        Predictor gain.
    S : ndarray ``(p, p)``
        Innovation covariance ``C P C' + Rd``.
    dt_s : float
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Qd: np.ndarray
    Rd: np.ndarray
    Nd: np.ndarray
    P: np.ndarray
    L: np.ndarray
    S: np.ndarray
    dt_s: float

    @property
    def n_states(self) -> int:
        return self.Ad.shape[0]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.Bd.shape[1]

    def spectral_radius(self) -> float:
        """Largest eigenvalue modulus of the error dynamics ``Ad - L C`` (< 1 when stable)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.Ad - self.L @ self.C))))

    def _modal(self, cond_max: float = 1e6):
        """Eigen-decomposition of ``F = Ad - L C`` for the modal run (None if ill-conditioned)."""
        cached = getattr(self, "_modal_cache", None)
        if cached is not None:
            return cached[0]
        F = self.Ad - self.L @ self.C
        lam, W = np.linalg.eig(F)
        out = None
        if np.linalg.cond(W) < cond_max:
            out = (lam, W, np.linalg.inv(W))
        object.__setattr__(self, "_modal_cache", (out,))
        return out

    def _states_modal(self, Y, U, x0a, modal):
        """Priors ``xhat(k|k-1)`` by first-order recursions per eigenmode (scipy lfilter)."""
        from scipy.signal import lfilter

        lam, W, Winv = modal
        n_runs, n_steps, _ = Y.shape
        b = Y @ self.L.T                                   # (runs, steps, n)
        if U is not None:
            b = b + U @ (self.Bd - self.L @ self.D).T
        c = b.astype(complex) @ Winv.T                     # modal inputs (complex; BLAS path)
        z0 = x0a.astype(complex) @ Winv.T
        Z = np.empty((n_runs, n_steps, lam.size), dtype=complex)
        Z[:, 0] = z0
        for i, li in enumerate(lam):
            if n_steps > 1:
                g, _ = lfilter([1.0], [1.0, -li], c[:, :-1, i], axis=-1, zi=(li * z0[:, i])[:, None])
                Z[:, 1:, i] = g
        return (Z @ W.T).real

    def _run_loop(self, Y, U, x0a):
        n_runs, n_steps, p = Y.shape
        n = self.n_states
        x = x0a
        AdT, CT, LT, BdT, DT = self.Ad.T, self.C.T, self.L.T, self.Bd.T, self.D.T
        E = np.empty((n_runs, n_steps, p))
        X = np.empty((n_runs, n_steps, n))
        for k in range(n_steps):
            X[:, k] = x
            yhat = x @ CT
            if U is not None:
                yhat = yhat + U[:, k] @ DT
            e = Y[:, k] - yhat
            E[:, k] = e
            x = x @ AdT + e @ LT
            if U is not None:
                x = x + U[:, k] @ BdT
        return E, X

    def run(self, y: np.ndarray, u: Optional[np.ndarray] = None,
            x0: Optional[np.ndarray] = None, method: str = "auto") -> InnovationResult:
        """Filter measurement arrays and return the innovations.

        Parameters
        ----------
        y : array ``(n_steps, p)`` or ``(n_runs, n_steps, p)``
            Measured outputs (deviations from the operating point).
        u : array, optional
            Known inputs (deviations), shape ``(n_steps, m)`` or ``(n_runs, n_steps, m)``
            or ``(m,)`` constant; default zero (held at the operating point).
        x0 : array ``(n,)`` or ``(n_runs, n)``, optional
            Initial prior estimate (default zero: starting at the operating point).
        method : {"auto", "modal", "loop"}
            ``"modal"`` runs the linear recursion mode by mode with
            :func:`scipy.signal.lfilter` (fast; needs ``Ad - L C`` well diagonalisable),
            ``"loop"`` steps through time in numpy over the whole batch; ``"auto"`` picks
            modal for fewer than 16 runs (when possible) and the loop for larger batches,
            the faster of the two measured on 2 cores (about 0.9-1.6 ms against 11 ms for
            one run of 3000 steps, 9 states; 0.6 ms against 1.8 ms per run in batches of 100).
        """
        y = np.asarray(y, dtype=float)
        if y.ndim not in (2, 3) or y.shape[-1] != self.n_outputs:
            raise InputError(f"y must have shape (n_steps, {self.n_outputs}) or "
                             f"(n_runs, n_steps, {self.n_outputs}), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise InputError("measurements y contain non-finite values")
        single = y.ndim == 2
        Y = y[None] if single else y
        n_runs, n_steps, p = Y.shape
        m = self.n_inputs
        if u is None:
            U = None
        else:
            U = np.asarray(u, dtype=float)
            if U.ndim == 1:
                if U.shape != (m,):
                    raise InputError(f"constant u must have {m} entries, got {U.shape}")
                U = np.broadcast_to(U, (n_runs, n_steps, m))
            elif U.ndim == 2:
                if U.shape != (n_steps, m):
                    raise InputError(f"u must have shape ({n_steps}, {m}), got {U.shape}")
                U = np.broadcast_to(U, (n_runs, n_steps, m))
            elif U.shape != (n_runs, n_steps, m):
                raise InputError(f"u must have shape ({n_runs}, {n_steps}, {m}), got {U.shape}")
            if not np.all(np.isfinite(U)):
                raise InputError("inputs u contain non-finite values")
        n = self.n_states
        if x0 is None:
            x0a = np.zeros((n_runs, n))
        else:
            x0a = np.broadcast_to(np.asarray(x0, dtype=float), (n_runs, n)).copy()
        if method not in ("auto", "modal", "loop"):
            raise InputError(f"method must be 'auto', 'modal' or 'loop', got {method!r}")
        use_modal = method == "modal" or (method == "auto" and n_runs < 16)
        modal = self._modal() if use_modal else None
        if method == "modal" and modal is None:
            raise InputError("the error dynamics Ad - L C are not well diagonalisable; use method='loop'")
        if modal is not None:
            X = self._states_modal(Y, U, x0a, modal)
            E = Y - X @ self.C.T
            if U is not None:
                E = E - U @ self.D.T
        else:
            E, X = self._run_loop(Y, U, x0a)
        Lc = np.linalg.cholesky(self.S)
        Z = E @ np.linalg.inv(Lc).T
        if single:
            E, Z, X = E[0], Z[0], X[0]
        return InnovationResult(E, Z, self.S, X, self.dt_s)


def design_kalman(sys, dt_s: Optional[float] = None, *, input_noise_cov=None,
                  noise_inputs: Optional[Sequence[int]] = None, meas_noise_cov=None,
                  noise_model: str = "zoh", cond_max: float = 1e10) -> SteadyStateKalman:
    """Steady-state Kalman predictor for a python-control state-space model.

    Parameters
    ----------
    sys : control.StateSpace
        Linear model (deviations). Continuous (``sys.dt == 0``) models are discretised
        at ``dt_s`` by zero-order hold; a discrete model is used as it is (``dt_s`` must
        then match ``sys.dt`` if given).
    dt_s : float
        Sample time (s), required for a continuous model.
    input_noise_cov : scalar, (k,) or (k, k)
        Covariance (``"zoh"``) or intensity (``"continuous"``) of the noise on the
        inputs listed in ``noise_inputs``, in the inputs' units.
    noise_inputs : sequence of int, optional
        Which inputs carry noise (default: all).
    meas_noise_cov : scalar, (p,) or (p, p), optional
        Measurement-noise covariance (default zero).
    noise_model : {"zoh", "continuous"}
        See the module docstring (``"continuous"`` needs ``D`` zero on the noisy inputs).
    cond_max : float
        Largest accepted condition number of the innovation covariance ``S``.

    Raises
    ------
    InputError
        Shapes, missing sample time, no noise at all, a Riccati equation without
        stabilising solution, or a singular / ill-conditioned innovation covariance.
    """
    A = np.atleast_2d(np.asarray(sys.A, dtype=float))
    B = np.atleast_2d(np.asarray(sys.B, dtype=float))
    C = np.atleast_2d(np.asarray(sys.C, dtype=float))
    D = np.atleast_2d(np.asarray(sys.D, dtype=float))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    sys_dt = getattr(sys, "dt", 0)
    continuous = sys_dt is None or sys_dt == 0 or sys_dt is False
    if continuous:
        if dt_s is None or not np.isfinite(dt_s) or dt_s <= 0:
            raise InputError(f"a continuous model needs a positive dt_s, got {dt_s}")
    else:
        if sys_dt is True:
            raise InputError("discrete model without a numeric sample time")
        if dt_s is not None and not np.isclose(dt_s, sys_dt):
            raise InputError(f"dt_s = {dt_s} does not match the discrete model's dt = {sys_dt}")
        dt_s = float(sys_dt)
    idx = list(range(m)) if noise_inputs is None else [int(i) for i in noise_inputs]
    if any(i < 0 or i >= m for i in idx) or len(set(idx)) != len(idx):
        raise InputError(f"noise_inputs must be distinct indices in 0..{m - 1}, got {noise_inputs}")
    k = len(idx)
    Qw = _as_cov(0.0 if input_noise_cov is None else input_noise_cov, k, "input_noise_cov")
    Rv = _as_cov(0.0 if meas_noise_cov is None else meas_noise_cov, p, "meas_noise_cov")
    if noise_model not in ("zoh", "continuous"):
        raise InputError(f"noise_model must be 'zoh' or 'continuous', got {noise_model!r}")
    G, Dw = B[:, idx], D[:, idx]
    if continuous:
        Ad, Bd = discretize_zoh(A, B, dt_s)
    else:
        Ad, Bd = A, B
    if noise_model == "zoh":
        Gd = Bd[:, idx]
        Qd = Gd @ Qw @ Gd.T
        Nd = Gd @ Qw @ Dw.T
        Rd = Rv + Dw @ Qw @ Dw.T
    else:
        if not continuous:
            raise InputError("noise_model 'continuous' needs a continuous-time model")
        if np.any(Dw != 0):
            raise InputError("noise_model 'continuous' with noise fed through D is not defined; use 'zoh'")
        Qd = _van_loan(A, G, Qw, dt_s)
        Nd = np.zeros((n, p))
        Rd = Rv
    Qd = 0.5 * (Qd + Qd.T)
    Rd = 0.5 * (Rd + Rd.T)
    if not np.any(Qd) and not np.any(Rd):
        raise InputError("no noise given: input_noise_cov and meas_noise_cov are both zero")
    bad = undetectable_modes(Ad, C, True, _state_names(sys, n))
    if bad:
        desc = "; ".join(f"eigenvalue {lam.real:.4g}{lam.imag:+.3g}j in {', '.join(st)}" for lam, st in bad)
        raise InputError(f"(A, C) is not detectable: unobservable modes not stable ({desc}); "
                         f"reduce the model with observable_subsystem() or measure these states")
    try:
        P = linalg.solve_discrete_are(Ad.T, C.T, Qd, Rd, s=Nd)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InputError(f"the filter Riccati equation has no stabilising solution ({exc}); "
                         f"check detectability of (A, C) and add measurement noise") from exc
    P = 0.5 * (P + P.T)
    S = C @ P @ C.T + Rd
    S = 0.5 * (S + S.T)
    w = np.linalg.eigvalsh(S)
    cond = w[-1] / w[0] if w[0] > 0 else np.inf
    if w[0] <= 0 or cond > cond_max:
        raise InputError(f"singular or ill-conditioned innovation covariance S (condition number "
                         f"{cond:.3g}); add measurement noise or remove redundant outputs")
    L = np.linalg.solve(S, (Ad @ P @ C.T + Nd).T).T
    return SteadyStateKalman(Ad, Bd, C, D, Qd, Rd, Nd, P, L, S, float(dt_s))
