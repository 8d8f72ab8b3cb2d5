"""Model-based isolation and identification: one bounded NLP per fault hypothesis.

After an alarm, every hypothesis (no fault; a surface locked at an unknown position;
loss of effectiveness; a floating surface; a sensor bias; several surfaces locked at
once) is fitted to the measurements of a window around the alarm through the nonlinear
CasADi model, and the hypotheses are ranked by likelihood (a generalised likelihood
ratio across hypotheses). Nothing is trained on faults: the only inputs are the model,
the noise levels and the data.

The fit of one hypothesis is a small moving-horizon estimation problem, solved by IPOPT
with multiple shooting at the measurement samples:

* decision variables: the plant state at the window's start ``z0`` (aircraft and
  actuators), the input noise ``w_j`` on the three surface commands over each sample
  interval (held, as the plant draws it), the fault onset ``t_f`` (between the window's
  start and the alarm) and the hypothesis' parameters ``theta`` (stuck positions, an
  effectiveness, a bias), each within its physical bounds;
* cost (the negative log-likelihood up to a constant)::

      J = 1/2 sum_k |(y_k - h(z_k; theta, t_f)) / sigma_v|^2
        + 1/2 sum_j |w_j / sigma_w|^2 + 1/2 (z0 - z_nom)' P0^-1 (z0 - z_nom)

  with ``P0`` the covariance the input noise builds up on the linearisation until the
  window's start;
* the fault acts from ``t_f`` through an activation that is 1 on RK4 steps starting at or
  after ``t_f``, 0 on steps ending before it and linear in between, so the fit is
  continuous in ``t_f``.

Hypotheses are compared by ``J + 1/2 n_theta log(n_y)`` (the Bayesian information
criterion: a hypothesis with more parameters must earn them). The chosen hypothesis is
reported with its parameters, a 95 % interval for each (from the reduced Hessian of
``J`` at the optimum, Laplace approximation), the runner-up and the log-likelihood ratio
between the two. A hard-over is a lock whose stuck position lies at a limit.

The fits themselves are :class:`toolbox.fdi.isolation.hypothesis_fit.HypothesisBank`; this module
holds the hypotheses and the results.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Tuple

import pandas as pd

from toolbox.errors import InputError

__all__ = ["Hypothesis", "default_hypotheses", "HypothesisFit", "IsolationByFit"]

KINDS = ("none", "lock", "loe", "float", "bias")
SURFACES = ("elevator", "aileron", "rudder")


@dataclass(frozen=True)
class Hypothesis:
    """One fault hypothesis.

    Parameters
    ----------
    kind : {"none", "lock", "loe", "float", "bias"}
    targets : tuple of str
        Surfaces (elevator, aileron, rudder) for actuator kinds; measured outputs
        (phi, theta, psi, p, q, r) for ``bias``.
    """

    kind: str
    targets: Tuple[str, ...] = ()

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InputError(f"unknown hypothesis kind {self.kind!r}; choose one of {', '.join(KINDS)}")
        if self.kind == "none" and self.targets:
            raise InputError("the no-fault hypothesis has no targets")
        if self.kind != "none" and not self.targets:
            raise InputError(f"a {self.kind} hypothesis needs at least one target")
        if self.kind in ("loe", "float", "bias") and len(self.targets) != 1:
            raise InputError(f"a {self.kind} hypothesis takes one target, got {self.targets}")

    @property
    def name(self) -> str:
        return "none" if self.kind == "none" else f"{self.kind} {'+'.join(self.targets)}"

    @property
    def n_params(self) -> int:
        """Fitted parameters, not counting the onset."""
        return {"none": 0, "float": 0}.get(self.kind, len(self.targets))


def default_hypotheses(outputs: Sequence[str] = ("phi", "theta", "psi", "p", "q", "r"),
                       surfaces: Sequence[str] = SURFACES, *, with_bias: bool = True,
                       max_locked: int = 3) -> Tuple[Hypothesis, ...]:
    """No fault; locks of every subset of up to ``max_locked`` surfaces; loss of
    effectiveness and float of each surface; a bias on each measured output."""
    hyps = [Hypothesis("none")]
    for n in range(1, max_locked + 1):
        hyps += [Hypothesis("lock", c) for c in itertools.combinations(surfaces, n)]
    hyps += [Hypothesis("loe", (s,)) for s in surfaces]
    hyps += [Hypothesis("float", (s,)) for s in surfaces]
    if with_bias:
        hyps += [Hypothesis("bias", (o,)) for o in outputs]
    return tuple(hyps)


@dataclass(frozen=True)
class HypothesisFit:
    """The fit of one hypothesis to one window."""

    hypothesis: Hypothesis
    cost: float
    score: float
    onset_s: float
    params: Tuple[float, ...]
    params_std: Tuple[float, ...]
    success: bool


@dataclass(frozen=True)
class IsolationByFit:
    """Hypotheses ranked on one window, best first.

    Attributes
    ----------
    fits : tuple of HypothesisFit
        Every hypothesis, by score (best first).
    window_s : (float, float)
        The window's first and last measurement time, s.
    """

    fits: Tuple[HypothesisFit, ...]
    window_s: Tuple[float, float]
    close_log_lr: float = 3.0

    @property
    def best(self) -> HypothesisFit:
        return self.fits[0]

    @property
    def runner_up(self) -> HypothesisFit:
        return self.fits[1]

    @property
    def log_likelihood_ratio(self) -> float:
        """Score of the runner-up minus the best's (>= 0; small means close)."""
        return float(self.fits[1].score - self.fits[0].score)

    @property
    def close(self) -> bool:
        """The runner-up is within ``close_log_lr`` of the best."""
        return self.log_likelihood_ratio < self.close_log_lr

    @property
    def glr_vs_none(self) -> float:
        """2 (J_none - J_best): the generalised likelihood ratio against no fault."""
        none = [f for f in self.fits if f.hypothesis.kind == "none"]
        return float(2.0 * (none[0].cost - self.best.cost)) if none else float("nan")

    def label(self, limits: Optional[Dict[str, Tuple[float, float]]] = None,
              tol_deg: float = 0.5) -> str:
        """The best hypothesis's name; a lock at a limit (within ``tol_deg``) is named
        ``hardover``."""
        h = self.best.hypothesis
        if h.kind == "lock" and limits:
            at_limit = [min(abs(v - limits[s][0]), abs(v - limits[s][1])) <= tol_deg
                        for s, v in zip(h.targets, self.best.params)]
            if all(at_limit):
                return f"hardover {'+'.join(h.targets)}"
        return h.name

    def interval(self, k: int = 0, level: float = 0.95) -> Tuple[float, float]:
        """Interval for the best fit's parameter ``k`` (normal approximation)."""
        from scipy.stats import norm

        z = norm.isf((1 - level) / 2)
        v, s = self.best.params[k], self.best.params_std[k]
        return (v - z * s, v + z * s)

    def to_pandas(self) -> pd.DataFrame:
        rows = []
        for f in self.fits:
            rows.append({"hypothesis": f.hypothesis.name, "kind": f.hypothesis.kind,
                         "score": f.score, "cost": f.cost, "onset_s": f.onset_s,
                         "params": f.params, "params_std": f.params_std, "converged": f.success})
        return pd.DataFrame(rows).set_index("hypothesis")
