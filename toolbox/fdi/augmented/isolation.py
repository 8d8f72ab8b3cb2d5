"""Isolation and identification on the augmented filter's innovations.

Signatures come from the designer's model only (:meth:`AugmentedFilter.impulse_responses`):
the whitened innovations' response to a unit impulse on each fault input - a surface's
position (elevator, aileron, rudder) and each measured signal - so a fault of any shape
``u_j`` starting at step ``tau`` leaves ``r(k) = sum_{tau <= j <= k} h(k - j) u_j`` in the
innovations. Nothing is trained on faults.

After an alarm, in a window from ``before_s`` before it to ``after_s`` after it:

1. *Directions* (the source's signature pseudo-inverse, on innovation directions): for
   each of the twelve fault inputs the signature of a step from each candidate onset is
   one column ``s``; its pseudo-inverse ``s+ = s' / (s' s)`` gives the step's size and
   ``(s' z)^2 / (s' s)`` the part of the innovations it explains. The inputs are ranked by
   that part and the best ``directions`` are kept.
2. *Hypothesis fits* on the kept inputs (one bounded least-squares fit each, over the
   candidate onsets): a surface jammed at an unknown position ``p`` (``u_j = p - a_j``,
   ``a`` the nominal actuator's position the commands give), a runaway to either limit
   and a float to 0 deg (the surface moving there at a rate taken from a grid about the
   nominal rate limit: the unit's tolerance, not a parameter of the fault; a jam
   fitted at 0 deg within the model's tolerance of its movement is a float, its
   position known), a loss of effectiveness ``e`` (``u_j = (e - 1) a_j``), an oscillation (sine and cosine
   over a grid of frequencies); a sensor bias ``b`` (a step), a drift (a ramp), a stuck
   sensor (its fresh samples exactly constant from the onset: the specification's noise
   makes that impossible for a live sensor) and a noise increase (the variance of its
   whitened innovations, by its own likelihood ratio).
   Hypotheses are compared by the log-likelihood gain over no fault less half the number
   of their parameters times ``log`` of the number of samples (BIC).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

from toolbox.fdi.augmented.model import SIGNALS

__all__ = ["IsolationOptions", "Hypothesis", "isolate_alarm", "signature_operator",
           "rank_directions",
           "window_bounds", "SURFACES", "INPUTS"]

SURFACES = ("elevator", "aileron", "rudder")
#: the fault inputs: three surfaces, then the measured signals
INPUTS = SURFACES + SIGNALS
_OSC_HZ = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0)
#: a runaway's or float's speed, as factors of the nominal rate limit and bandwidth
RATE_FACTORS = (0.6, 0.8, 1.0)
#: an oscillation's penalty, in parameters (amplitude, phase, frequency searched)
OSC_PARAMETERS = 8
#: the range of a runaway's or float's fitted movement factor
MOVE_GAIN = (0.5, 1.5)


@dataclass(frozen=True)
class IsolationOptions:
    """The isolation window and search."""

    before_s: float = 1.0
    after_s: float = 0.4
    onset_step_s: float = 0.05
    directions: int = 3
    #: how hypotheses are compared: ``"estimated"`` - the Gaussian likelihood with the
    #: residual variance estimated (``n/2 log(RSS_0 / RSS_h)``: the designer's model is
    #: linear and a large fault's response is only approximately its signature, so the
    #: fit's residual is larger than unit and the unit-variance gain would take every
    #: small improvement of a richer hypothesis for evidence); ``"unit"`` - the
    #: innovations' unit variance (``(RSS_0 - RSS_h) / 2``)
    scoring: str = "estimated"
    #: a runaway's and float's movement scaled by a fitted factor within
    #: :data:`MOVE_GAIN` (the linear signature's error at a large deflection, the
    #: load's loss of authority), one parameter
    move_gain: bool = True
    #: a jam fitted within this fraction of its movement of 0 deg is a float (the float
    #: is the jam at 0 deg, its position known: no parameter): the stated bounds of the
    #: moment effectiveness (10 %) and of the actuator's load position loss (10 %) put
    #: a fitted movement within 20 % of the true one. 0: no such rule
    float_tolerance: float = 0.2


@dataclass(frozen=True)
class Hypothesis:
    """A fitted hypothesis: its label, parameter estimate, score (log-likelihood gain
    less the BIC penalty) and onset (s)."""

    label: str
    estimate: float
    score: float
    onset_s: float


def signature_operator(h: np.ndarray, k0: int, L: int) -> np.ndarray:
    """``T[inp, k, j, c]``: the whitened response at window step ``k`` to a unit input at
    window step ``j`` (``k >= j``), the window starting at run step ``k0``."""
    n_in, M, ns = h.shape[1], h.shape[2], h.shape[3]
    T = np.zeros((n_in, L, L, ns))
    for j in range(L):
        par = (k0 + j) % 2
        m = min(M, L - j)
        T[:, j:j + m, j, :] = h[par, :, :m, :]
    return T


def _ramp_to(start, target: float, rate, bw, dt: float, n: int) -> np.ndarray:
    """The nominal actuator (lag at ``bw``, rate limit ``rate``) driven from ``start``
    to ``target``: ``n`` positions per start (``start``, ``rate`` and ``bw`` broadcast
    together: one trajectory per element), shape ``broadcast.shape + (n,)``."""
    a, rate, bw = np.broadcast_arrays(np.asarray(start, float), np.asarray(rate, float),
                                      np.asarray(bw, float))
    a = a.astype(float).copy()
    x = np.empty(a.shape + (max(int(n), 0),))
    for k in range(int(n)):
        a += np.clip(bw * (target - a), -rate, rate) * dt
        x[..., k] = a
    return x


def isolate_alarm(T: np.ndarray, z: np.ndarray, fresh: np.ndarray, raw: np.ndarray,
                  pos: np.ndarray, k0: int, ka: int, dt_s: float, actuators,
                  to_model: np.ndarray, opts: IsolationOptions = IsolationOptions(),
                  pred: np.ndarray = None, inputs=None) -> List[Hypothesis]:
    """The hypotheses ranked best first (each label once, at its best onset) for one
    alarm.

    ``T`` from :func:`signature_operator` for the window starting at run step ``k0``;
    ``z`` the window's whitened innovations (L, 9) (0 where not fresh); ``fresh``
    (L, 9); ``raw`` the window's measurements (L, 9), model units; ``pos`` the nominal
    actuators' positions (L, 4); ``ka`` the alarm's run step; ``pred`` (L, 9) the
    filter's predicted measurements, model units (default ``raw``). ``inputs``: the
    indices (into :data:`INPUTS`) of ``T``'s operators, already ranked by the
    directions' step (:func:`rank_directions`), best first; default ``T`` holds every
    input and the directions are ranked here.
    """
    pred = raw if pred is None else pred
    L = z.shape[0]
    n_obs = max(int(fresh.sum()), 1)
    pen1 = 0.5 * np.log(n_obs)
    zf = z.reshape(-1)
    zz = float(zf @ zf)
    step = max(1, int(round(opts.onset_step_s / dt_s)))
    taus = np.arange(0, max(ka - k0, 0) + 1, step)
    on = np.arange(L)[None, :] >= taus[:, None]                   # (ntau, L)
    t_on = (k0 + taus) * dt_s
    out: List[Hypothesis] = []

    # each input's operator as one contiguous (j, k*c) matrix: a response is one product
    Tm = {}

    def resp(i, u):
        """Responses (ntau, L*9) of input i to ``u`` (L,) or (ntau, L), from each onset."""
        if i not in Tm:
            Tm[i] = np.ascontiguousarray(T[row[i]].transpose(1, 0, 2)).reshape(L, -1)
        U = np.where(on, u, 0.0)
        return U @ Tm[i]

    def one(R, base=None):
        """Best single coefficient per onset: gains (ntau,), coefficients (ntau,)."""
        y = zf[None, :] if base is None else zf[None, :] - base
        rr = np.einsum("tk,tk->t", R, R)
        ry = np.einsum("tk,tk->t", R, y)
        c = np.where(rr > 0, ry / np.where(rr > 0, rr, 1.0), 0.0)
        yy = np.einsum("tk,tk->t", y, y)
        return 0.5 * (zz - (yy - c * ry)), c

    def fixed(base):
        y = zf[None, :] - base
        return 0.5 * (zz - np.einsum("tk,tk->t", y, y))

    #: (label, estimate, gain, penalty, onset): scored at the end
    found = []

    def add(label, gains, est, pen):
        b = int(np.argmax(gains))
        found.append((label, float(np.asarray(est)[b] if np.ndim(est) else est),
                      float(gains[b]), float(pen), float(t_on[b])))

    # 1. directions: step signatures and their single-column pseudo-inverses
    ones = np.ones(L)
    if inputs is None:
        row = {i: i for i in range(len(INPUTS))}
        explained = np.array([one(resp(i, ones))[0].max() for i in range(len(INPUTS))])
        keep = [int(i) for i in np.argsort(explained)[::-1][:max(1, opts.directions)]]
    else:
        keep = [int(i) for i in inputs]
        row = {i: r for r, i in enumerate(keep)}

    # 2. hypothesis fits on the kept directions
    tt = np.arange(L) * dt_s
    for i in keep:
        name = INPUTS[i]
        if i < 3:
            a = pos[:, 1 + i]
            lo, hi, rate, bw = actuators[1 + i][1]
            # the surface moves from where it was at the onset to p through the
            # actuator's lag: position p (1 - E) + a(onset) E, E = exp(-bandwidth t)
            a0 = a[np.minimum(taus, L - 1)]
            E = np.exp(-bw * np.clip(tt[None, :] - tt[taus][:, None], 0.0, None))
            R1, R0 = resp(i, 1.0 - E), resp(i, a0[:, None] * E - a[None, :])
            g, c = one(R1, R0)
            p_hat = np.clip(c, lo, hi)
            add(f"{name}:jam", g, p_hat, pen1)
            b = int(np.argmax(g))
            if abs(p_hat[b]) <= opts.float_tolerance * abs(p_hat[b] - a0[b]):
                # the surface stopped at 0 deg within the model's tolerance: a float,
                # the same fit with its position known
                found.append((f"{name}:float", 0.0, float(g[b]), 0.0, float(t_on[b])))
            for kind, target in (("runaway", hi), ("runaway", lo), ("float", 0.0)):
                # a unit's rate limit and bandwidth within tolerance, the load's loss of
                # rate: the movement's speed is fitted on a grid (one parameter)
                fr = np.asarray(RATE_FACTORS)[:, None]
                moved = _ramp_to(a0[None, :], target, fr * rate, fr * bw, dt_s, L)
                best = None
                for f_i in range(len(RATE_FACTORS)):
                    # from each onset tau the ramp's first L - tau positions
                    traj = np.zeros((len(taus), L))
                    for t_i, tau in enumerate(taus):
                        traj[t_i, tau:] = moved[f_i, t_i, :L - tau]
                    Rm = resp(i, traj - a[None, :])
                    if opts.move_gain:
                        _, c = one(Rm)
                        g = fixed(np.clip(c, *MOVE_GAIN)[:, None] * Rm)
                    else:
                        g = fixed(Rm)
                    best = g if best is None else np.maximum(best, g)
                est = (1.0 if target == hi else -1.0) if kind == "runaway" else 0.0
                # the speed is the unit's (within its stated tolerance), not the fault's:
                # no parameter of the hypothesis; the movement's factor is one
                add(f"{name}:{kind}", best, est, pen1 if opts.move_gain else 0.0)
            Rl = resp(i, a)
            _, c = one(Rl)
            e = np.clip(1.0 + c, 0.0, 1.0)
            g = fixed((e - 1.0)[:, None] * Rl)
            add(f"{name}:loe", g, e, pen1)
            best = None
            for f in _OSC_HZ:
                Rs = resp(i, np.sin(2 * np.pi * f * tt))
                Rc = resp(i, np.cos(2 * np.pi * f * tt))
                A = np.stack([Rs, Rc], axis=2)                      # (ntau, K, 2)
                G = np.einsum("tki,tkj->tij", A, A) + 1e-12 * np.eye(2)
                r = np.einsum("tki,k->ti", A, zf)
                c = np.linalg.solve(G, r[..., None])[..., 0]
                amp = np.hypot(c[:, 0], c[:, 1])
                # no surface oscillates beyond its travel: the amplitude is bounded by
                # half of it (the likelihood then at the bounded coefficients)
                amax = 0.5 * (hi - lo)
                c = c * np.minimum(1.0, amax / np.maximum(amp, 1e-12))[:, None]
                amp = np.minimum(amp, amax)
                gain = (np.einsum("ti,ti->t", c, r)
                        - 0.5 * np.einsum("ti,tij,tj->t", c, G, c))
                b = int(np.argmax(gain))
                if best is None or gain[b] > best[0]:
                    best = (gain[b], amp[b], t_on[b])
            found.append((f"{name}:oscillatory", float(best[1]), float(best[0]),
                          OSC_PARAMETERS * pen1, float(best[2])))
        else:
            j = i - 3
            g, c = one(resp(i, ones))
            add(f"sensor:{name}:bias", g, c / to_model[j], pen1)
            ramp = tt[None, :] - tt[taus][:, None]
            g, c = one(resp(i, ramp))
            add(f"sensor:{name}:drift", g, c / to_model[j], pen1)
            if name in ("p", "q", "r"):       # a gyro's gain: (1 + k) times the rate
                # the true rate as the filter predicts it (the measurement less its
                # innovation), so a bias's own step is not taken for a rate
                g, c = one(resp(i, pred[:, j]))
                add(f"sensor:{name}:scale", g, c, pen1)
            for t_i, tau in enumerate(taus):
                f_on = fresh[tau:, j]
                if f_on.sum() < 5:
                    continue
                v = raw[tau:, j][f_on]
                zc = z[tau:, j][f_on]
                if np.all(v == v[0]):
                    found.append((f"sensor:{name}:stuck", float(v[0] / to_model[j]), np.inf,
                                  -float(zc.size), float(t_on[t_i])))
                    break
                rho = float(np.mean(zc ** 2))
                g = 0.5 * zc.size * (rho - 1.0 - np.log(max(rho, 1e-12)))
                found.append((f"sensor:{name}:noise", float(np.sqrt(rho)), float(g), pen1,
                              float(t_on[t_i])))
    for label, est, gain, pen, onset in found:
        if not np.isfinite(gain):          # exactly constant samples: nothing else fits
            score = 1e9 - pen
        elif opts.scoring == "estimated":
            rss = max(zz - 2.0 * gain, 1e-12 * max(zz, 1.0))
            score = 0.5 * n_obs * np.log(max(zz, 1e-300) / rss) - pen
        else:
            score = gain - pen
        out.append(Hypothesis(label, est, float(score), onset))
    out.sort(key=lambda h: -h.score)
    seen, ranked = set(), []
    for h in out:
        if h.label not in seen:
            seen.add(h.label)
            ranked.append(h)
    return ranked


def rank_directions(steps: np.ndarray, z: np.ndarray, w: np.ndarray, k0: int, ka: int,
                    dt_s: float, opts: IsolationOptions = IsolationOptions()) -> List[int]:
    """The fault inputs ranked by the part of the window's innovations a step from the
    best onset explains, ``max_tau (s' z)^2 / (s' s)`` (step 1 of
    :func:`isolate_alarm`), best ``opts.directions`` first: from the step signatures
    ``steps`` (2, 12, M, 9) (:func:`toolbox.fdi.augmented.glr.step_templates` of every
    input), the window's whitened innovations ``z`` (L, 9) and its weights ``w`` (L, 9),
    without building the window's operators."""
    L = z.shape[0]
    step = max(1, int(round(opts.onset_step_s / dt_s)))
    best = np.zeros(steps.shape[1])
    for tau in range(0, max(ka - k0, 0) + 1, step):
        m = min(L - tau, steps.shape[2])
        R = steps[(k0 + tau) % 2, :, :m, :] * w[None, tau:tau + m]
        num = np.einsum("ilc,lc->i", R, z[tau:tau + m])
        den = np.einsum("ilc,ilc->i", R, R)
        best = np.maximum(best, np.where(den > 0, num ** 2 / np.where(den > 0, den, 1.0), 0.0))
    return [int(i) for i in np.argsort(best, kind="stable")[::-1][:max(1, opts.directions)]]


def window_bounds(ka: int, n_valid: int, dt_s: float, opts: IsolationOptions
                  ) -> Tuple[int, int]:
    """The isolation window ``[k0, k1)`` around an alarm at step ``ka``."""
    k0 = max(0, ka - int(round(opts.before_s / dt_s)))
    k1 = min(int(n_valid), ka + int(round(opts.after_s / dt_s)) + 1)
    return k0, max(k1, min(ka + 1, int(n_valid)))
