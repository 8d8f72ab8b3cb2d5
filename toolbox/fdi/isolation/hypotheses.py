"""Model-based isolation and identification: one bounded NLP per fault hypothesis.

After an alarm, every hypothesis (no fault; a surface locked at an unknown position;
loss of effectiveness; a floating surface; a sensor bias; several surfaces locked at
once) is fitted to the measurements of a window around the alarm through the nonlinear
CasADi model, and the hypotheses are ranked by likelihood (a generalised likelihood
ratio across hypotheses). Nothing is trained on faults: the only inputs are the model,
the noise levels, the known commands and the data.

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

Hypotheses are compared by their evidence (marginal likelihood) ``p(y | H)``, in the
Laplace approximation about each fit's optimum::

    -log p(y | H) ~ J* + 1/2 log det(H_post) - 1/2 log det(H_prior)      (+ const)

``H_post`` is the Gauss-Newton information ``J' J`` at the optimum over every free
variable (initial state, input noise, onset, parameters) and ``H_prior`` the information
of the priors alone: the initial state's and the input noise's Gaussians, and for the
onset and each parameter the uniform prior over its bounds (a stuck position anywhere
within the surface's travel, an effectiveness in [0, 1], a bias within
``bias_max``), represented for the volume by the Gaussian of the same variance
(``(hi - lo)^2 / 12``). The second and third terms are the Occam factor: a hypothesis
pays, for every direction the data pin down, the log of how much the prior volume
shrank. A spare parameter that the data fix tightly (a third surface "locked" where it
already was, to within hundredths of a degree out of its fifty degrees of travel) costs
several nats and wins only when it lowers ``J*`` by more; unlike the Bayesian
information criterion's fixed ``1/2 log n`` per parameter, the penalty follows how well
each parameter is determined, and input noise a hypothesis does not need to explain
(the noise of a locked surface) is not charged. The constant (the measurement noise's
normalisation) is the same for every hypothesis of a window.

A window does not always separate the hypotheses: with the input noise as its only
excitation, a loss of elevator effectiveness and an elevator locked at the reduced trim
deflection predict nearly the same flight. Every hypothesis whose evidence lies within
``ambiguity_margin`` nats of the best (a Bayes factor below ``exp(3) ~ 20`` by default,
under "strong" on Kass and Raftery's scale) is kept in :attr:`IsolationByFit.plausible`,
and the result is flagged :attr:`IsolationByFit.ambiguous` when that set holds more than
the best: the data then do not name the fault, and an excitation (a doublet on the
suspect surface) is what separates them.

The chosen hypothesis is reported with its parameters, a 95 % interval for each (from
the reduced Hessian of ``J`` at the optimum, Laplace approximation), the runner-up and
the log Bayes factor between the two. A hard-over is a lock whose stuck position lies
at a limit.

The fits themselves are :class:`toolbox.fdi.isolation.hypothesis_fit.HypothesisBank`; this module
holds the hypotheses and the results.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Tuple


from toolbox.errors import InputError
from toolbox.lazy import lazy_module

pd = lazy_module("pandas")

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
    #: ``J*``, the negative log-likelihood at the optimum (with the priors' terms)
    cost: float
    #: ``-log p(y | H)`` up to a constant: ``cost`` plus minus the log Occam factor
    score: float
    onset_s: float
    params: Tuple[float, ...]
    params_std: Tuple[float, ...]
    success: bool


@dataclass(frozen=True)
class IsolationByFit:
    """Hypotheses ranked on one window by their evidence, best first.

    Attributes
    ----------
    fits : tuple of HypothesisFit
        Every hypothesis, by score (``-log`` evidence, best first).
    window_s : (float, float)
        The window's first and last measurement time, s.
    ambiguity_margin : float
        Hypotheses whose score is within this many nats of the best's (log Bayes factor)
        are :attr:`plausible`; default 3 (a Bayes factor of about 20).
    """

    fits: Tuple[HypothesisFit, ...]
    window_s: Tuple[float, float]
    ambiguity_margin: float = 3.0

    def __post_init__(self):
        if not self.fits:
            raise InputError("an isolation result needs at least one fit")
        if not self.ambiguity_margin >= 0:
            raise InputError(f"ambiguity_margin must be non-negative, got {self.ambiguity_margin}")

    @property
    def best(self) -> HypothesisFit:
        return self.fits[0]

    @property
    def runner_up(self) -> Optional[HypothesisFit]:
        return self.fits[1] if len(self.fits) > 1 else None

    @property
    def log_likelihood_ratio(self) -> float:
        """Score of the runner-up minus the best's: the log Bayes factor of the best
        against the runner-up (>= 0; small means close; inf with one hypothesis)."""
        return float(self.fits[1].score - self.fits[0].score) if len(self.fits) > 1 else float("inf")

    @property
    def plausible(self) -> Tuple[HypothesisFit, ...]:
        """The hypotheses whose evidence is within ``ambiguity_margin`` nats of the best's
        (the best first)."""
        return tuple(f for f in self.fits if f.score - self.best.score < self.ambiguity_margin)

    @property
    def ambiguous(self) -> bool:
        """More than one hypothesis is :attr:`plausible`: the window does not name the
        fault."""
        return len(self.plausible) > 1

    @property
    def close(self) -> bool:
        """The runner-up is within ``ambiguity_margin`` of the best (same as
        :attr:`ambiguous`)."""
        return self.ambiguous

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
                         "score": f.score, "cost": f.cost,
                         "log_bayes_factor": f.score - self.best.score,
                         "plausible": f.score - self.best.score < self.ambiguity_margin,
                         "onset_s": f.onset_s,
                         "params": f.params, "params_std": f.params_std, "converged": f.success})
        return pd.DataFrame(rows).set_index("hypothesis")
