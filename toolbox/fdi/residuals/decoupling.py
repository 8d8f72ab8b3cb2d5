"""A bank of fault-decoupling residuals by parity-space (nullspace) design.

From the discrete linear fault model at one flight condition (ZOH at the residual sample
time, observable part, outputs scaled by their noise std), the outputs over a window of
``s + 1`` samples are::

    Y(k) = O x(k - s) + T_u U(k) + T_f F(k) + noise,     O = [C; C Ad; ...; C Ad^s]

with ``T_u``, ``T_f`` the block-Toeplitz matrices of the inputs and faults (``D`` on the
diagonal, ``C Ad^(i-1-j) B`` below). A residual blind to a set ``B`` of faults is
``r(k) = W (Y(k) - T_u U(k))`` with the rows of ``W`` an orthonormal basis of the left
nullspace of ``[O, T_f[B]]``: it cancels every initial state and every signal (any shape,
any size) of the faults in ``B``, exactly up to round-off, and reacts to a fault ``j``
outside ``B`` unless ``W T_f[j] = 0`` (then ``j`` cannot be separated from ``B`` at this
window; compare :mod:`toolbox.fdi.analysis.diagnosability`).

The bank (default: one residual blind to each fault) gives a *structure matrix* (residual
x fault): 0 where the residual is blind. After a fault, the residuals that fire and those
that stay quiet name the fault: :meth:`ResidualBank.isolate` returns the faults whose
column matches the alarm pattern.

Noise: the residual's covariance is ``W (T_w Qw T_w' + I (x) R) W'`` (command noise held over
each sample, white measurement noise); :meth:`ResidualBank.residuals` whitens with it. The
whitened residual is a moving average of order ``s`` in time (successive windows overlap);
:meth:`ResidualBank.window_statistics` stacks ``N`` of them with the covariance of that
overlap (lags ``0..s``, pseudo-inverse on its range), so it is exactly chi-square at each
sample, and :meth:`ResidualBank.diagnose` tests it with a threshold that bounds each
residual's false alarms per hour (exceedance rate = budget; measured episodes: 5-7 per
hour at a budget of 10 on the F-16's fault-free runs).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from toolbox.errors import InputError

__all__ = ["ParityResidual", "ResidualBank", "design_bank", "toeplitz"]


def toeplitz(Ad: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, s: int) -> np.ndarray:
    """Block-Toeplitz map of an input over ``s + 1`` samples to the stacked outputs."""
    p, m = C.shape[0], B.shape[1]
    marks = [D]
    M = B
    for _ in range(s):
        marks.append(C @ M)
        M = Ad @ M
    T = np.zeros(((s + 1) * p, (s + 1) * m))
    for i in range(s + 1):
        for j in range(i + 1):
            T[i * p:(i + 1) * p, j * m:(j + 1) * m] = marks[i - j]
    return T


def _observability(Ad: np.ndarray, C: np.ndarray, s: int) -> np.ndarray:
    blocks, M = [], C
    for _ in range(s + 1):
        blocks.append(M)
        M = M @ Ad
    return np.vstack(blocks)


def _left_null(M: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    if M.shape[1] == 0:
        return np.eye(M.shape[0])
    U, sv, _ = np.linalg.svd(M, full_matrices=True)
    r = int((sv > rtol * sv[0]).sum()) if sv.size and sv[0] > 0 else 0
    return U[:, r:].T


@dataclass(frozen=True, eq=False)
class ParityResidual:
    """One residual of the bank: ``r = W (Y - T_u U)`` blind to the faults ``blind``."""

    name: str
    blind: Tuple[str, ...]
    W: np.ndarray
    cov: np.ndarray
    whitener: np.ndarray      # L^-1 with cov = L L'
    lag_cov: Tuple[np.ndarray, ...] = ()   # E[z(k) z(k-l)'], l = 0..s, of the whitened residual

    def window_cov(self, N: int) -> np.ndarray:
        """Covariance of ``N`` stacked successive whitened residuals (oldest first)."""
        d, s = self.dim, len(self.lag_cov) - 1
        out = np.zeros((N * d, N * d))
        for a in range(N):
            for b in range(N):
                lag = a - b
                if abs(lag) > s:
                    continue
                blk = self.lag_cov[lag] if lag >= 0 else self.lag_cov[-lag].T
                out[a * d:(a + 1) * d, b * d:(b + 1) * d] = blk
        return 0.5 * (out + out.T)

    @property
    def dim(self) -> int:
        return self.W.shape[0]


class ResidualBank:
    """A bank of parity residuals on a discrete linear fault model (see the module docstring).

    Built by :func:`design_bank`. Signals are deviations from trim in display units;
    outputs are scaled by ``sensor_std`` inside.
    """

    def __init__(self, Ad, Bd, Bfd, C, Du, Df, sensor_std, faults, fault_units, window: int,
                 residuals: List[ParityResidual], dt_s: float):
        self.Ad, self.Bd, self.Bfd, self.C, self.Du, self.Df = Ad, Bd, Bfd, C, Du, Df
        self.sensor_std = np.asarray(sensor_std, float)
        self.faults = tuple(faults)
        self.fault_units = tuple(fault_units)
        self.s = int(window)
        self.bank = residuals
        self.dt_s = float(dt_s)
        w = 1.0 / self.sensor_std
        self._Cs, self._Dus, self._Dfs = C * w[:, None], Du * w[:, None], Df * w[:, None]
        self.Tu = toeplitz(Ad, Bd, self._Cs, self._Dus, self.s)
        self.Tf = toeplitz(Ad, Bfd, self._Cs, self._Dfs, self.s)

    # -------------------------------------------------------------- structure
    def _fault_cols(self, j: int) -> np.ndarray:
        nf = len(self.faults)
        return np.arange(self.s + 1) * nf + j

    def sensitivity(self) -> pd.DataFrame:
        """Noncentrality per sample of each whitened residual to a unit step fault held
        over the window (residual x fault; 0 where blind by design)."""
        out = np.zeros((len(self.bank), len(self.faults)))
        for i, r in enumerate(self.bank):
            for j in range(len(self.faults)):
                v = r.whitener @ (r.W @ self.Tf[:, self._fault_cols(j)].sum(axis=1))
                out[i, j] = float(v @ v)
        return pd.DataFrame(out, index=[r.name for r in self.bank], columns=list(self.faults))

    def relative_gain(self) -> pd.DataFrame:
        """``|W T_f[j]| / |T_f[j]|`` (Frobenius): how much of fault ``j``'s effect over the
        window the residual keeps (residual x fault; round-off level where blind)."""
        out = np.zeros((len(self.bank), len(self.faults)))
        for i, r in enumerate(self.bank):
            for j in range(len(self.faults)):
                T = self.Tf[:, self._fault_cols(j)]
                nt = np.linalg.norm(T)
                out[i, j] = np.linalg.norm(r.W @ T) / nt if nt > 0 else 0.0
        return pd.DataFrame(out, index=[r.name for r in self.bank], columns=list(self.faults))

    def structure(self, rtol: float = 1e-3) -> pd.DataFrame:
        """0/1 structure matrix: 1 when the residual reacts to the fault, i.e. keeps more than
        ``rtol`` of its effect (:meth:`relative_gain`; blind entries sit at round-off,
        ~1e-16; a fault the sensors cannot separate from the blind set sits in between)."""
        return (self.relative_gain() > rtol).astype(int)

    # -------------------------------------------------------------- running
    def residuals(self, y: np.ndarray, u: Optional[np.ndarray] = None) -> Dict[str, np.ndarray]:
        """Whitened residuals per bank member, ``(n, dim)`` each (NaN for the first ``s``
        samples), from outputs ``y`` ``(n, p)`` and known inputs ``u`` ``(n, m)`` (deviations)."""
        y = np.asarray(y, float)
        p = self.C.shape[0]
        if y.ndim != 2 or y.shape[1] != p:
            raise InputError(f"y must have shape (n, {p}), got {y.shape}")
        n = y.shape[0]
        m = self.Bd.shape[1]
        u = np.zeros((n, m)) if u is None else np.asarray(u, float)
        if u.shape != (n, m):
            raise InputError(f"u must have shape ({n}, {m}), got {u.shape}")
        s = self.s
        if n <= s:
            raise InputError(f"{n} samples do not fill a window of {s + 1}")
        ys = y / self.sensor_std
        # stacked windows: row k holds samples k-s .. k
        idx = np.arange(s, n)[:, None] + np.arange(-s, 1)[None, :]
        Ystack = ys[idx].reshape(n - s, -1)
        Ustack = u[idx].reshape(n - s, -1)
        E = Ystack - Ustack @ self.Tu.T
        out = {}
        for r in self.bank:
            v = np.full((n, r.dim), np.nan)
            v[s:] = E @ (r.whitener @ r.W).T
            out[r.name] = v
        return out

    def window_statistics(self, y: np.ndarray, u: Optional[np.ndarray] = None,
                          window: int = 5) -> Dict[str, np.ndarray]:
        """Per residual, ``I(k) = Z' Sigma_N^-1 Z`` over the last ``window`` whitened
        residuals ``Z`` with their covariance including the overlap of successive parity
        windows (:meth:`ParityResidual.window_cov`, pseudo-inverse on its range):
        chi-square(:meth:`window_dof`) at every ``k`` without fault, exactly (Gaussian noise,
        linear model). NaN until full."""
        N = int(window)
        if N < 1:
            raise InputError(f"window must be at least 1 sample, got {window}")
        R = self.residuals(y, u)
        out = {}
        for r in self.bank:
            z = R[r.name]
            n, d = z.shape
            P = self._window_projector(r, N)
            I = np.full(n, np.nan)
            start = self.s + N - 1
            if start < n:
                idx = np.arange(start, n)[:, None] + np.arange(-N + 1, 1)[None, :]
                Z = z[idx].reshape(idx.shape[0], N * d)
                X = Z @ P.T
                I[start:] = np.einsum("ij,ij->i", X, X)
            out[r.name] = I
        return out

    def window_dof(self, r: "ParityResidual", window: int) -> int:
        """Degrees of freedom of :meth:`window_statistics` (rank of the stacked covariance)."""
        return self._window_projector(r, int(window)).shape[0]

    def _window_projector(self, r: "ParityResidual", N: int) -> np.ndarray:
        """``Lambda^-1/2 V'`` on the range of the stacked covariance: successive parity
        windows share samples, so ``N`` stacked residuals span fewer dimensions than
        ``N dim``; the statistic is chi-square with the covariance's rank."""
        key = (r.name, N)
        cache = self.__dict__.setdefault("_proj_cache", {})
        if key not in cache:
            lam, V = np.linalg.eigh(r.window_cov(N))
            keep = lam > 1e-9 * lam.max()
            cache[key] = (V[:, keep] / np.sqrt(lam[keep])).T
        return cache[key]

    def diagnose(self, y: np.ndarray, u: Optional[np.ndarray] = None,
                 false_alarms_per_hour: float = 0.1, window: int = 5, pattern_s: float = 0.5,
                 t0_s: Optional[float] = None) -> dict:
        """Detect and isolate on one run.

        Each residual's :meth:`window_statistics` is tested every sample against
        ``chi2.isf(a, dof)`` (``dof`` from :meth:`window_dof`) with ``a = budget * dt / 3600`` per residual and test:
        the episode rate of a test is at most its exceedance rate, so this *bounds* each
        residual's false alarms per hour by the budget whatever the correlation of
        successive tests (the overlapping parity windows rule out the exact law of
        :mod:`toolbox.fdi.decision.rules`). The residuals that alarm within ``pattern_s`` of the
        first alarm form the pattern, and :meth:`isolate` names the faults it fits.

        ``t0_s`` is the time of sample 0 (default one sample: measurements at the ends of
        the samples). Returns ``{"first_alarm_s", "fired", "candidates"}`` (NaN and no
        candidates without an alarm). The decoupling is exact on the linear model; on the
        nonlinear plant a large fault eventually leaks into the residual blind to it, which
        is why only the pattern right after the first alarm is used.
        """
        from scipy import stats

        from toolbox.fdi.decision.rules import _check_budget

        a = _check_budget(false_alarms_per_hour) * self.dt_s / 3600.0
        t0 = self.dt_s if t0_s is None else float(t0_s)
        first = {}
        stat = self.window_statistics(y, u, window)
        for r in self.bank:
            I = stat[r.name]
            eta = stats.chi2.isf(a, self.window_dof(r, window))
            hit = np.flatnonzero(np.nan_to_num(I, nan=-np.inf) > eta)
            first[r.name] = t0 + self.dt_s * hit[0] if hit.size else np.nan
        vals = np.array(list(first.values()), float)
        if not np.isfinite(vals).any():
            return {"first_alarm_s": np.nan, "fired": {n: False for n in first}, "candidates": []}
        t1 = float(np.nanmin(vals))
        fired = {n: bool(np.isfinite(t) and t <= t1 + pattern_s + 1e-9) for n, t in first.items()}
        return {"first_alarm_s": t1, "fired": fired, "candidates": self.isolate(fired)}

    def isolate(self, fired: Dict[str, bool]) -> List[str]:
        """Faults whose structure column matches the alarm pattern ``{residual: fired}``."""
        st = self.structure()
        names = [r.name for r in self.bank]
        miss = [n for n in names if n not in fired]
        if miss:
            raise InputError(f"alarm pattern lacks residual(s) {', '.join(miss)}")
        pat = np.array([bool(fired[n]) for n in names])
        return [f for f in self.faults if np.array_equal(st[f].values.astype(bool), pat)]


def design_bank(sys, sensors: Sequence[str] = ("phi", "theta", "psi", "p", "q", "r"),
                faults: Optional[Sequence[str]] = None,
                blind_sets: Optional[Sequence[Sequence[str]]] = None,
                window: Optional[int] = None, noise=None, max_window: int = 12) -> ResidualBank:
    """Design a bank of parity residuals from a linearisation with actuators.

    Parameters
    ----------
    sys : control.StateSpace
        ``linearize(op, with_actuators=True)``.
    sensors, faults
        As in :func:`toolbox.fdi.analysis.diagnosability.fault_model` (default faults: the actuators).
    blind_sets : sequence of sequences of fault names, optional
        Faults each residual is blind to (default: each fault alone).
    window : int, optional
        ``s``: the residual uses ``s + 1`` samples; default the smallest ``s`` (up to
        ``max_window``) at which the most residuals keep at least 1 % of the effect of each
        fault outside their blind set.
    noise : NoiseModel, optional
        Command noise and sample time (default ``NoiseModel()``).
    """
    from toolbox.fdi.analysis.diagnosability import actuator_faults, fault_model
    from toolbox.fdi.residuals.kalman import discretize_zoh, observable_subsystem
    from toolbox.fdi.analysis.mdf import calibrated_surface_std
    from toolbox.fdi.residuals.plant import NoiseModel
    import control as ct

    noise = noise if noise is not None else NoiseModel()
    faults = tuple(actuator_faults(sys) if faults is None else faults)
    fm = fault_model(sys, sensors, faults)
    if blind_sets is None:
        blind_sets = [(f,) for f in faults]
    blind_sets = [tuple(b) for b in blind_sets]
    for b in blind_sets:
        fm.fault_index(b)
    keep = [i for i, n in enumerate(fm.states) if n not in ("npos", "epos")]
    red, To = observable_subsystem(ct.ss(fm.A[np.ix_(keep, keep)], fm.Bu[keep], fm.C[:, keep], fm.Du))
    A_r = np.asarray(red.A)
    Ad, Bd = discretize_zoh(A_r, np.asarray(red.B), noise.sample_s)
    _, Bfd = discretize_zoh(A_r, To.T @ fm.Bf[keep], noise.sample_s)
    C, Du, Df = np.asarray(red.C), fm.Du, fm.Df
    std = np.asarray(fm.sensor_std)
    sdev = calibrated_surface_std(sys, noise)
    w_std = np.array([noise.thrust_std_lbf, sdev, sdev, sdev])
    noisy = [i for i in range(Bd.shape[1]) if w_std[i] > 0]
    Cs, Dus, Dfs = C / std[:, None], Du / std[:, None], Df / std[:, None]
    p, nf = C.shape[0], len(faults)

    def build(s):
        O = _observability(Ad, Cs, s)
        Tf = toeplitz(Ad, Bfd, Cs, Dfs, s)
        Tw = toeplitz(Ad, Bd[:, noisy], Cs, Dus[:, noisy], s)
        Qw = np.kron(np.eye(s + 1), np.diag(w_std[noisy] ** 2))
        noise_cov = Tw @ Qw @ Tw.T + np.eye((s + 1) * p)
        kn = len(noisy)
        Qnu = np.diag(np.r_[w_std[noisy] ** 2, np.ones(p)])
        bank = []
        for b in blind_sets:
            jb = fm.fault_index(b)
            cols = [t * nf + j for t in range(s + 1) for j in jb]
            M = np.hstack([O, Tf[:, cols]])
            # scale columns so that a fault in lbf weighs like one in deg (same nullspace)
            nrm = np.linalg.norm(M, axis=0)
            W = _left_null(M / np.where(nrm > 0, nrm, 1.0))
            if W.shape[0] == 0:
                return None, "+".join(b)
            cov = W @ noise_cov @ W.T
            L = np.linalg.cholesky(0.5 * (cov + cov.T))
            Li = np.linalg.inv(L)
            # r(k) = sum_i M_i nu(k - s + i) with nu = [command noise; measurement noise]
            Mi = [Li @ W @ np.hstack([Tw[:, t * kn:(t + 1) * kn], np.eye((s + 1) * p)[:, t * p:(t + 1) * p]])
                  for t in range(s + 1)]
            lag = tuple(sum(Mi[i] @ Qnu @ Mi[i + l].T for i in range(s + 1 - l)) for l in range(s + 1))
            bank.append(ParityResidual("blind_" + "+".join(b), b, W, cov, Li, lag))
        return ResidualBank(Ad, Bd, Bfd, C, Du, Df, std, faults, fm.fault_units, s, bank,
                            noise.sample_s), None

    if window is not None:
        if int(window) != window or window < 0:
            raise InputError(f"window must be a non-negative whole number, got {window}")
        bank, bad = build(int(window))
        if bank is None:
            raise InputError(f"a window of {int(window) + 1} samples leaves no residual blind to "
                             f"{bad}; lengthen it")
        return bank
    # default: the shortest window at which the most (residual, fault outside its blind set)
    # pairs keep at least 1 % of the fault's effect
    best, best_score = None, -1
    for s in range(0, int(max_window) + 1):
        bank, _ = build(s)
        if bank is None:
            continue
        g = bank.relative_gain().values
        off = np.array([[f not in r.blind for f in faults] for r in bank.bank])
        score = int((g[off] >= 1e-2).sum())
        if score > best_score:
            best, best_score = bank, score
        if score == off.sum():
            break
    if best is None:
        raise InputError(f"no window up to {max_window + 1} samples gives every residual of the bank")
    return best


class BankSchedule:
    """Parity-residual banks scheduled over the envelope: one bank per trimmed point of a
    (vt, alt) grid, the nearest in use at any flight condition.

    Parameters
    ----------
    vt_fps, alt_ft : sequences of float
        The grid.
    sensors, faults, blind_sets, window, noise
        As in :func:`design_bank` (the same for every point).
    model : F16Model, optional
    gamma_deg : float
        Flight-path angle of the trims.

    Notes
    -----
    Nearest is measured in ``(vt / 100 ft/s, alt / 5,000 ft)``; untrimmable points are
    listed in :attr:`points` with their reason and never chosen.
    """

    VT_SCALE_FPS = 100.0
    ALT_SCALE_FT = 5000.0

    def __init__(self, vt_fps, alt_ft, sensors: Sequence[str] = ("phi", "theta", "psi", "p", "q", "r"),
                 faults: Optional[Sequence[str]] = None, blind_sets=None, window: Optional[int] = None,
                 noise=None, model=None, gamma_deg: float = 0.0):
        from models.f16 import get_model
        from toolbox.errors import TrimError
        from toolbox.flight.linearize import linearize
        from toolbox.flight.trim import trim

        vts = np.atleast_1d(np.asarray(vt_fps, float))
        alts = np.atleast_1d(np.asarray(alt_ft, float))
        if vts.ndim != 1 or alts.ndim != 1 or not vts.size or not alts.size:
            raise InputError("give one-dimensional, non-empty speed and altitude grids")
        model = model if model is not None else get_model()
        rows, self._banks = [], []
        for h in alts:
            for v in vts:
                row = {"vt_fps": float(v), "alt_ft": float(h)}
                try:
                    op = trim(float(v), float(h), gamma_deg=gamma_deg, model=model)
                except TrimError as exc:
                    row.update(trimmed=False, reason=str(exc))
                    rows.append(row)
                    continue
                bank = design_bank(linearize(op, with_actuators=True), sensors, faults, blind_sets,
                                   window, noise)
                g = bank.relative_gain().values
                off = np.array([[f not in r.blind for f in bank.faults] for r in bank.bank])
                st = bank.structure().values
                distinct = len({tuple(c) for c in st.T}) == st.shape[1]
                row.update(trimmed=True, reason="", window_samples=bank.s + 1,
                           min_relative_gain=float(g[off].min()) if off.any() else np.nan,
                           isolating=bool(distinct))
                rows.append(row)
                self._banks.append((float(v), float(h), op, bank))
        #: one row per grid point: trimmed, reason, window, smallest gain of a fault outside
        #: a residual's blind set, and whether the structure columns are all distinct
        self.points = pd.DataFrame(rows)
        if not self._banks:
            raise InputError("no point of the grid can be trimmed")

    def bank_at(self, vt_fps: float, alt_ft: float):
        """``(bank, operating point)`` of the nearest trimmed grid point."""
        if not (np.isfinite(vt_fps) and np.isfinite(alt_ft)):
            raise InputError("the flight condition must be finite")
        d = [((v - vt_fps) / self.VT_SCALE_FPS) ** 2 + ((h - alt_ft) / self.ALT_SCALE_FT) ** 2
             for v, h, _, _ in self._banks]
        _, _, op, bank = self._banks[int(np.argmin(d))]
        return bank, op
