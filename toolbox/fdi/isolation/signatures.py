"""Fault isolation by residual characteristics and a signature pseudo-inverse (source ch. 4);
least-squares identification of the fault's size is in :mod:`toolbox.fdi.isolation.identification`.

Residual characteristics (eq. 4.1)
    For residual ``r_i`` with thresholds ``tau_h[i] > tau_l[i]`` set on fault-free runs,
    ``r_iH = 1`` if ``r_i`` exceeds ``tau_h[i]`` at some sample of the run (or of a time
    span), ``r_iL = 1`` if it falls below ``tau_l[i]``; ``R_all = [r_1H..r_pH, r_1L..r_pL]``.

Signature matrix and ``A+`` (eq. 4.2-4.7)
    With one signature ``R^j`` (``n`` kept characteristics) per fault code ``F^j``
    (``m``-vector of 0/1, Table 3), ``Rmat = [R^1..R^c]`` (n x c), ``Fmat = [F^1..F^c]``
    (m x c), ``A+ = Fmat Rmat^+`` (Moore-Penrose pseudo-inverse by SVD; it equals the
    source's (4.6a)/(4.6b) when ``Rmat`` has full rank) and ``F_hat = A+ R``.
    If ``Rmat`` has full column rank (``rank = c``), every signature maps exactly back to
    its code. Codes with identical signatures can never be separated ("collisions");
    with ``rank < c`` some distinct signatures may still map to a wrong code: both are
    reported by :class:`SignatureIsolator`.

Decision
    ``F_hat`` is compared with every candidate code vector (the fault codes, and the
    no-fault vector 0 unless excluded); the nearest in Euclidean distance is the
    isolated code (for 0/1 candidates covering all vectors this is component-wise
    rounding at 0.5). The decision margin is the distance to the second-nearest
    candidate minus the distance to the nearest; below ``min_margin`` the result is
    ``"ambiguous"``.

Choice of kept characteristics (``keep="distinct"``)
    Drop characteristics that are zero for every fault code (they never fire, add
    nothing to ``Rmat``) and keep only the first of characteristics identical across
    all codes (a duplicate row adds no rank and only re-weights the least squares).
    This rule never lowers the rank of ``Rmat``. ``keep="varying"`` additionally drops
    characteristics constant across codes (all ones): they do not help to tell codes
    apart, but an all-ones row acts as a bias in ``A+ R`` and can be needed for full
    rank (Table 5 has rank 7 with it and 6 without). An explicit index list may be given.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from toolbox.errors import InputError

__all__ = [
    "FAULT_CODES", "fault_vector", "ResidualThresholds", "thresholds_from_fault_free",
    "characteristics", "characteristic_names", "select_characteristics",
    "signatures_from_runs", "SignatureIsolator", "IsolationResult", "build_isolator",
]

#: Table 3 of the source: fault vector (elevator, aileron, rudder) of each code.
FAULT_CODES: Dict[str, Tuple[int, int, int]] = {
    "F1": (1, 0, 0), "F2": (0, 1, 0), "F3": (0, 0, 1), "F4": (1, 1, 0),
    "F5": (1, 0, 1), "F6": (0, 1, 1), "F7": (1, 1, 1),
}
NO_FAULT = "none"


def fault_vector(code: str, codes: Mapping[str, Sequence[int]] = FAULT_CODES) -> np.ndarray:
    """The 0/1 fault vector of ``code`` (``"none"`` gives zeros)."""
    if code == NO_FAULT:
        return np.zeros(len(next(iter(codes.values()))), dtype=int)
    if code not in codes:
        raise InputError(f"unknown fault code {code!r}; known: {', '.join(codes)} or 'none'")
    return np.asarray(codes[code], dtype=int)


# --------------------------------------------------------------------------- characteristics
@dataclass(frozen=True, eq=False)
class ResidualThresholds:
    """Upper and lower residual thresholds ``tau_h``, ``tau_l`` (one per channel)."""

    tau_h: np.ndarray
    tau_l: np.ndarray
    names: Tuple[str, ...]

    def __post_init__(self):
        th = np.asarray(self.tau_h, dtype=float).ravel()
        tl = np.asarray(self.tau_l, dtype=float).ravel()
        if th.shape != tl.shape or th.size == 0:
            raise InputError(f"tau_h and tau_l must have the same positive length, "
                             f"got {th.size} and {tl.size}")
        if not (np.all(np.isfinite(th)) and np.all(np.isfinite(tl))):
            raise InputError("thresholds must be finite")
        bad = [i for i in range(th.size) if not th[i] > tl[i]]
        names = tuple(self.names) if self.names else tuple(f"r{i + 1}" for i in range(th.size))
        if len(names) != th.size:
            raise InputError(f"{len(names)} names for {th.size} thresholds")
        if bad:
            raise InputError("tau_h must exceed tau_l for every channel; not so for "
                             + ", ".join(names[i] for i in bad))
        object.__setattr__(self, "tau_h", th)
        object.__setattr__(self, "tau_l", tl)
        object.__setattr__(self, "names", names)

    @classmethod
    def given(cls, tau_h: Sequence[float], tau_l: Sequence[float],
              names: Optional[Sequence[str]] = None) -> "ResidualThresholds":
        """Thresholds typed in (e.g. the source's)."""
        return cls(np.asarray(tau_h, float), np.asarray(tau_l, float), tuple(names or ()))

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame({"residual": self.names, "tau_h": self.tau_h, "tau_l": self.tau_l})


def thresholds_from_fault_free(fault_free: np.ndarray, *, margin: float = 0.1,
                               names: Optional[Sequence[str]] = None) -> ResidualThresholds:
    """Thresholds just outside the band of fault-free residuals.

    ``tau_h = max + margin (max - min)``, ``tau_l = min - margin (max - min)``, the
    maximum and minimum taken over all runs and samples, per channel.

    Parameters
    ----------
    fault_free : array ``(n_steps, p)`` or ``(n_runs, n_steps, p)``
    margin : float
        Fraction of the fault-free range added on each side (>= 0).
    """
    from toolbox.fdi.decision.detection import as_residuals

    r = as_residuals(fault_free, "fault-free residuals")
    if not np.isfinite(margin) or margin < 0:
        raise InputError(f"margin must be >= 0, got {margin}")
    x = r.reshape(-1, r.shape[-1])
    hi, lo = x.max(axis=0), x.min(axis=0)
    span = hi - lo
    p = x.shape[1]
    nm = tuple(names) if names is not None else tuple(f"r{i + 1}" for i in range(p))
    flat = [nm[i] for i in range(p) if span[i] <= 0]
    if flat:
        raise InputError("fault-free residual is constant (no band to set thresholds on) in "
                         + ", ".join(flat))
    return ResidualThresholds(hi + margin * span, lo - margin * span, nm)


def characteristic_names(names: Sequence[str]) -> List[str]:
    """Names of ``R_all``: ``[n1_H, ..., np_H, n1_L, ..., np_L]``."""
    return [f"{n}_H" for n in names] + [f"{n}_L" for n in names]


def characteristics(residuals: np.ndarray, thresholds: ResidualThresholds, *,
                    dt_s: Optional[float] = None, from_s: Optional[float] = None,
                    to_s: Optional[float] = None, t0_s: float = 0.0) -> np.ndarray:
    """Residual characteristic vector ``R_all`` (0/1 ints) of each run.

    Parameters
    ----------
    residuals : array ``(n_steps, p)`` or ``(n_runs, n_steps, p)``
    thresholds : ResidualThresholds
    dt_s, from_s, to_s, t0_s : float, optional
        Restrict to samples with ``from_s <= t <= to_s`` (needs ``dt_s``); default the
        whole run, as in the source.

    Returns
    -------
    ndarray ``(2p,)`` or ``(n_runs, 2p)``
    """
    from toolbox.fdi.decision.detection import as_residuals

    r = as_residuals(residuals, missing=True)   # a NaN sample crosses no threshold
    p = r.shape[-1]
    if p != thresholds.tau_h.size:
        raise InputError(f"residuals have {p} channels, thresholds {thresholds.tau_h.size}")
    if from_s is not None or to_s is not None:
        if dt_s is None or dt_s <= 0:
            raise InputError("a time span needs a positive dt_s")
        t = t0_s + dt_s * np.arange(r.shape[-2])
        sel = np.ones(t.size, bool)
        if from_s is not None:
            sel &= t >= from_s - 1e-9 * dt_s
        if to_s is not None:
            sel &= t <= to_s + 1e-9 * dt_s
        if not sel.any():
            raise InputError(f"no samples between {from_s} s and {to_s} s")
        r = r[..., sel, :]
    hi = (r > thresholds.tau_h).any(axis=-2)
    lo = (r < thresholds.tau_l).any(axis=-2)
    return np.concatenate([hi, lo], axis=-1).astype(int)


def signatures_from_runs(r_all: Mapping[str, np.ndarray], rule: str = "majority") -> Dict[str, np.ndarray]:
    """One signature per fault code from training runs' ``R_all``.

    Parameters
    ----------
    r_all : mapping code -> array ``(n_runs, n_char)`` (or ``(n_char,)``)
    rule : {"majority", "any"}
        A characteristic is 1 in the signature if it is 1 in more than half of the runs
        (``"majority"``; ties give 1) or in at least one run (``"any"``).
    """
    out = {}
    for code, x in r_all.items():
        x = np.atleast_2d(np.asarray(x))
        if x.size == 0:
            raise InputError(f"no training runs for fault code {code}")
        if not np.isin(x, (0, 1)).all():
            raise InputError(f"characteristics of {code} must be 0/1")
        if rule == "majority":
            out[code] = (x.mean(axis=0) >= 0.5).astype(int)
        elif rule == "any":
            out[code] = x.any(axis=0).astype(int)
        else:
            raise InputError(f"rule must be 'majority' or 'any', got {rule!r}")
    return out


def select_characteristics(signature_matrix: np.ndarray, rule: str = "distinct") -> np.ndarray:
    """Indices of the characteristics to keep (rows of ``Rmat``, n_char x n_codes).

    ``"distinct"``: drop rows zero for all codes, keep the first of identical rows.
    ``"varying"``: also drop rows constant across codes. ``"all"``: keep everything.
    """
    M = np.asarray(signature_matrix)
    if M.ndim != 2:
        raise InputError(f"signature matrix must be 2-D (characteristics x codes), got {M.shape}")
    if rule == "all":
        return np.arange(M.shape[0])
    if rule not in ("distinct", "varying"):
        raise InputError(f"rule must be 'distinct', 'varying' or 'all', got {rule!r}")
    keep, seen = [], set()
    for i, row in enumerate(M):
        if not row.any():
            continue
        if rule == "varying" and np.all(row == row[0]):
            continue
        key = tuple(row.tolist())
        if key in seen:
            continue
        seen.add(key)
        keep.append(i)
    if not keep:
        raise InputError("no characteristic is left: every one is zero (or constant) for all codes")
    return np.asarray(keep, dtype=int)


# --------------------------------------------------------------------------- isolator
@dataclass(frozen=True, eq=False)
class IsolationResult:
    """Isolation of one or several runs.

    Attributes
    ----------
    f_hat : ndarray ``(m,)`` or ``(n_runs, m)``
        ``A+ R``.
    code : str or ndarray of str
        Isolated code (a fault code, ``"none"`` or ``"ambiguous"``).
    nearest : str or ndarray of str
        The nearest candidate, whatever the margin.
    margin : float or ndarray
        Distance to the second-nearest candidate minus distance to the nearest.
    distance : float or ndarray
        Distance to the nearest candidate.
    """

    f_hat: np.ndarray
    code: Union[str, np.ndarray]
    nearest: Union[str, np.ndarray]
    margin: Union[float, np.ndarray]
    distance: Union[float, np.ndarray]

    def to_pandas(self):
        import pandas as pd

        f = np.atleast_2d(self.f_hat)
        df = pd.DataFrame(f, columns=[f"f{i + 1}_hat" for i in range(f.shape[1])])
        df["isolated_as"] = np.atleast_1d(self.code)
        df["nearest"] = np.atleast_1d(self.nearest)
        df["margin"] = np.atleast_1d(self.margin)
        df["distance"] = np.atleast_1d(self.distance)
        return df


@dataclass(frozen=True, eq=False)
class SignatureIsolator:
    """``A+`` built from fault signatures, with its diagnostics.

    Attributes
    ----------
    codes : tuple of str
        Fault codes (columns of ``Rmat`` and ``Fmat``).
    Fmat : ndarray ``(m, c)``
    Rmat : ndarray ``(n, c)``
        Signatures restricted to the kept characteristics.
    kept : ndarray of int
        Indices of the kept characteristics in ``R_all``.
    kept_names : tuple of str
    A_plus : ndarray ``(m, n)``
    rank : int
        Rank of ``Rmat``.
    cond : float
        Ratio of the largest to the smallest singular value of ``Rmat`` (inf when
        ``rank < min(n, c)``).
    collisions : tuple of tuple of str
        Groups of codes with identical signatures.
    self_isolation : dict
        Code each signature is isolated as (all equal to their own code when the
        signatures separate the codes).
    include_none : bool
        Whether ``"none"`` is a candidate of the decision.
    min_margin : float
    """

    codes: Tuple[str, ...]
    Fmat: np.ndarray
    Rmat: np.ndarray
    kept: np.ndarray
    kept_names: Tuple[str, ...]
    A_plus: np.ndarray
    rank: int
    cond: float
    collisions: Tuple[Tuple[str, ...], ...]
    self_isolation: Dict[str, str]
    include_none: bool
    min_margin: float

    @property
    def separates_all(self) -> bool:
        """True when every code's own signature is isolated as that code."""
        return all(self.self_isolation[c] == c for c in self.codes)

    @property
    def unresolved(self) -> Tuple[str, ...]:
        """Codes whose own signature is not isolated as themselves."""
        return tuple(c for c in self.codes if self.self_isolation[c] != c)

    def check(self) -> "SignatureIsolator":
        """Raise :class:`InputError` if the signatures do not separate the codes."""
        if self.collisions:
            groups = "; ".join(" = ".join(g) for g in self.collisions)
            raise InputError(f"fault signatures collide (identical): {groups}")
        if not self.separates_all:
            bad = ", ".join(f"{c} -> {self.self_isolation[c]}" for c in self.unresolved)
            raise InputError(f"signature matrix has rank {self.rank} < {len(self.codes)} codes; "
                             f"misisolated signatures: {bad}")
        return self

    def _candidates(self):
        names = list(self.codes)
        vecs = [self.Fmat[:, j] for j in range(len(names))]
        if self.include_none:
            names.append(NO_FAULT)
            vecs.append(np.zeros(self.Fmat.shape[0]))
        return names, np.array(vecs, dtype=float)

    def f_hat(self, r: np.ndarray, full: bool = True) -> np.ndarray:
        """``A+ R`` for ``R_all`` vectors (``full=True``) or already reduced ones."""
        r = np.asarray(r, dtype=float)
        n_all = int(self.kept.max()) + 1 if full else self.Rmat.shape[0]
        if full:
            if r.shape[-1] < n_all:
                raise InputError(f"R_all needs at least {n_all} characteristics, got {r.shape[-1]}")
            r = r[..., self.kept]
        elif r.shape[-1] != self.Rmat.shape[0]:
            raise InputError(f"reduced R must have {self.Rmat.shape[0]} entries, got {r.shape[-1]}")
        return r @ self.A_plus.T

    def isolate(self, r: np.ndarray, full: bool = True, min_margin: Optional[float] = None) -> IsolationResult:
        """Isolate runs from their characteristic vectors (``(n_char,)`` or ``(n_runs, n_char)``)."""
        fh = self.f_hat(r, full)
        mm = self.min_margin if min_margin is None else float(min_margin)
        names, vecs = self._candidates()
        F = np.atleast_2d(fh)
        d = np.linalg.norm(F[:, None, :] - vecs[None, :, :], axis=-1)
        order = np.argsort(d, axis=1, kind="stable")
        d1 = d[np.arange(len(F)), order[:, 0]]
        d2 = d[np.arange(len(F)), order[:, 1]] if vecs.shape[0] > 1 else np.full(len(F), np.inf)
        nearest = np.array(names, dtype=object)[order[:, 0]]
        margin = d2 - d1
        code = np.where(margin < mm, "ambiguous", nearest).astype(object)
        if fh.ndim == 1:
            return IsolationResult(fh, str(code[0]), str(nearest[0]), float(margin[0]), float(d1[0]))
        return IsolationResult(fh, code, nearest, margin, d1)

    def to_pandas(self):
        """``A+`` as a table: rows f1..fm, columns the kept characteristics."""
        import pandas as pd

        return pd.DataFrame(self.A_plus, index=[f"f{i + 1}" for i in range(self.A_plus.shape[0])],
                            columns=list(self.kept_names))

    def signature_table(self):
        """The signature matrix: one row per code, one column per kept characteristic."""
        import pandas as pd

        return pd.DataFrame(self.Rmat.T.astype(int), index=list(self.codes), columns=list(self.kept_names))

    def plot(self, ax=None):
        """Heat map of ``A+``; returns the axes."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(1 + 0.6 * self.A_plus.shape[1], 2.5))
        im = ax.imshow(self.A_plus, cmap="coolwarm", vmin=-np.abs(self.A_plus).max(),
                       vmax=np.abs(self.A_plus).max(), aspect="auto")
        ax.set_xticks(range(len(self.kept_names)), self.kept_names, rotation=60, ha="right")
        ax.set_yticks(range(self.A_plus.shape[0]), [f"f{i + 1}" for i in range(self.A_plus.shape[0])])
        ax.set_title(f"A+ (rank {self.rank}, cond {self.cond:.3g})")
        ax.figure.colorbar(im, ax=ax)
        return ax


def build_isolator(signatures: Mapping[str, Sequence[int]], *,
                   fault_codes: Mapping[str, Sequence[int]] = FAULT_CODES,
                   keep: Union[str, Sequence[int]] = "distinct",
                   names: Optional[Sequence[str]] = None, include_none: bool = True,
                   min_margin: float = 0.0, rtol: float = 1e-10) -> SignatureIsolator:
    """Build ``A+ = Fmat Rmat^+`` from one signature per fault code.

    Parameters
    ----------
    signatures : mapping code -> 0/1 vector
        Full characteristic vectors (all the same length), e.g. ``R_all`` signatures
        from :func:`signatures_from_runs`, or the source's reduced 9-vectors.
    fault_codes : mapping code -> fault vector
        Fault vector of each code (default Table 3).
    keep : {"distinct", "varying", "all"} or sequence of int
        Characteristics kept (see the module docstring).
    names : sequence of str, optional
        Names of the characteristics (default c1, c2, ...).
    include_none : bool
        Whether "none" (the zero fault vector) is a decision candidate.
    min_margin : float
        Default decision margin under which a run is "ambiguous".
    rtol : float
        Singular values below ``rtol * s_max`` count as zero (rank, pseudo-inverse).
    """
    if not signatures:
        raise InputError("no signatures given")
    codes = tuple(signatures)
    for c in codes:
        if c not in fault_codes:
            raise InputError(f"unknown fault code {c!r}; known: {', '.join(fault_codes)}")
    lens = {len(np.ravel(signatures[c])) for c in codes}
    if len(lens) != 1:
        raise InputError(f"signatures have different lengths: {sorted(lens)}")
    M = np.array([np.ravel(signatures[c]) for c in codes], dtype=float).T   # n_char x c
    if not np.isin(M, (0, 1)).all():
        raise InputError("signatures must be 0/1 vectors")
    n_char = M.shape[0]
    cnames = tuple(names) if names is not None else tuple(f"c{i + 1}" for i in range(n_char))
    if len(cnames) != n_char:
        raise InputError(f"{len(cnames)} names for {n_char} characteristics")
    if isinstance(keep, str):
        kept = select_characteristics(M, keep)
    else:
        kept = np.asarray(list(keep), dtype=int)
        if kept.size == 0 or kept.min() < 0 or kept.max() >= n_char or len(set(kept.tolist())) != kept.size:
            raise InputError(f"keep must be distinct indices in 0..{n_char - 1}, got {list(keep)}")
    Rmat = M[kept]
    Fmat = np.array([np.ravel(fault_codes[c]) for c in codes], dtype=float).T
    s = np.linalg.svd(Rmat, compute_uv=False)
    if s.size == 0 or s[0] == 0:
        raise InputError("the signature matrix is zero: no kept characteristic fires for any code")
    tol = rtol * s[0]
    rank = int((s > tol).sum())
    cond = float(s[0] / s[-1]) if rank == min(Rmat.shape) else float("inf")
    A_plus = Fmat @ np.linalg.pinv(Rmat, rcond=rtol)
    groups: Dict[Tuple[int, ...], List[str]] = {}
    for j, c in enumerate(codes):
        groups.setdefault(tuple(Rmat[:, j].astype(int)), []).append(c)
    collisions = tuple(tuple(g) for g in groups.values() if len(g) > 1)
    iso = SignatureIsolator(codes, Fmat, Rmat, kept, tuple(cnames[i] for i in kept), A_plus,
                            rank, cond, collisions, {}, bool(include_none), float(min_margin))
    res = iso.isolate(Rmat.T, full=False, min_margin=0.0)
    return replace(iso, self_isolation={c: str(res.nearest[j]) for j, c in enumerate(codes)})
