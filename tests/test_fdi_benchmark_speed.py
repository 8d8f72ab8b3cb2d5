"""The scoreboard's faster paths give the numbers of the code they replace, to the last bit:
the nominal actuators of the augmented filter in one compiled loop, the filter's step
loop, the monitor's window sums from slices and its block covariances taken once."""
from __future__ import annotations

import numpy as np
import pytest

ACTS = (("thrust", (1000.0, 19000.0, 10000.0, 1.0)), ("elevator", (-25.0, 25.0, 60.0, 20.2)),
        ("aileron", (-21.5, 21.5, 80.0, 20.2)), ("rudder", (-30.0, 30.0, 120.0, 20.2)))


def _commands(runs, n, rng):
    """Steps past the rate limits and the travel, small noise, a NaN tail (a cut run)."""
    c = np.empty((runs, n, 4))
    c[..., 0] = 2000.0 + 500.0 * rng.standard_normal((runs, 1))
    for j, amp in ((1, 30.0), (2, 25.0), (3, 40.0)):
        steps = rng.uniform(-amp, amp, (runs, n // 50 + 1)).repeat(50, axis=1)[:, :n]
        c[..., j] = steps + 0.1 * rng.standard_normal((runs, n))
    c[0, n // 2:] = np.nan
    return c


def _positions_reference(cmd, u0, acts, h):
    """The numpy loop the compiled actuators replace (kept as the path without a
    compiler), on the commands saturated as it expects."""
    from toolbox.fdi.augmented.actuators import _actuator_positions_numpy

    lo, hi, rate, gain = (np.array([a[1][i] for a in acts]) for i in range(4))
    a0 = np.broadcast_to(np.asarray(u0, float), (cmd.shape[0], 4)).copy()
    tgt_all = np.clip(np.nan_to_num(cmd, nan=0.0), lo, hi)
    return _actuator_positions_numpy(tgt_all, a0, rate, gain, h)


def test_compiled_nominal_actuators_equal_the_numpy_loop_bit_for_bit():
    from toolbox.fdi.augmented.actuators import _actuator_loop, actuator_positions

    rng = np.random.default_rng(11)
    cmd = _commands(5, 700, rng)
    u0 = np.array([2000.0, -2.0, 0.5, 0.0])
    ref = _positions_reference(cmd, u0, ACTS, 0.01)
    got = actuator_positions(cmd, u0, ACTS, 0.01)
    if _actuator_loop() is None:
        pytest.skip("no C compiler: the numpy loop runs")
    assert got.shape == (5, 701, 4)
    np.testing.assert_array_equal(got, ref)
    # the rate limit and the travel bind somewhere, so both branches were exercised
    d = np.abs(np.diff(got[..., 1], axis=1)) / 0.01
    assert d.max() == pytest.approx(60.0) and got[..., 3].max() == pytest.approx(30.0, abs=1e-3)
    # per-run trims (a flight log's) as well
    u0s = u0 + rng.standard_normal((5, 4))
    np.testing.assert_array_equal(actuator_positions(cmd, u0s, ACTS, 0.01),
                                  _positions_reference(cmd, u0s, ACTS, 0.01))


def test_filter_loop_gives_the_innovations_of_the_loop_it_replaces():
    from toolbox.fdi.augmented.model import SIGNALS
    from toolbox.fdi.designs.augmented_kf import AugmentedKFDesign
    from toolbox.fdi.benchmark.knowledge import DesignerKnowledge
    from toolbox.flight.range import RangeConfig

    kn = DesignerKnowledge.from_range(RangeConfig(duration_s=4.0))
    d = AugmentedKFDesign(0.01)
    d.prepare(kn)
    f, m = d.filter, d.model
    assert m.extended
    n = f.n_steps
    rng = np.random.default_rng(5)
    Y = m.y_trim + rng.standard_normal((4, n, len(SIGNALS))) * m.noise_sd * 30
    C = np.broadcast_to(m.u_trim, (4, n, 4)) + rng.standard_normal((4, n, 4)) * [10, 3, 3, 3]
    out = f.run(Y, C)
    # the loop as written before: a fresh array per operation, the kinematics stacked
    pos = _positions_reference(C, m.u_trim, tuple(("", a[1] if isinstance(a[0], str) else a)
                                                  for a in m.actuators), m.dt_s)
    np.testing.assert_array_equal(out.positions, pos)
    du = pos - m.u_trim
    um, un = 0.5 * (du[:, :-1] + du[:, 1:]), du[:, :-1]
    dY = (Y - m.y_trim) - un @ m.Dn.T
    dY[:, ~f.fresh[:n]] = 0.0
    Ub = um @ m.Bm.T + un @ m.Bn.T
    HTm = m.H.T[None] * f.fresh[:n, None, :]
    x = np.zeros((4, m.nx))
    nu = np.empty((4, n, len(SIGNALS)))
    for k in range(n):
        e = dY[:, k] - x @ HTm[k]
        nu[:, k] = e
        x = x + e @ f.K[k].T
        xa = x[:, :8] + m.x_trim
        phi, th, p, q, r = xa[:, 0], xa[:, 1], xa[:, 5], xa[:, 6], xa[:, 7]
        sp, cp = np.sin(phi), np.cos(phi)
        nl = np.stack([p + np.tan(th) * (q * sp + r * cp), q * cp - r * sp], axis=1)
        corr = m.dt_s * (nl - x[:, :8] @ m.A_kin.T)
        x = x @ m.F.T + Ub[:, k]
        x[:, :2] += corr
    np.testing.assert_array_equal(out.innovations, nu)


@pytest.mark.parametrize("w", [1, 2, 7, 64, 299, 300, 305])
def test_window_sums_from_slices_equal_the_gathered_indices(w):
    from toolbox.fdi.monitor.nuisance import _window_sums

    rng = np.random.default_rng(w)
    m = 300
    for shape in ((3, m + 1), (3, m + 1, 4)):
        c = np.concatenate([np.zeros((3, 1) + shape[2:]),
                            np.cumsum(rng.standard_normal((3, m) + shape[2:]), axis=1)], axis=1)
        k = np.arange(m)
        a = np.clip(k - w + 1, 0, None)
        np.testing.assert_array_equal(_window_sums(c, w), c[:, k + 1] - c[:, a])


def test_block_covariances_taken_once_give_each_window_its_quadratic_form():
    from toolbox.fdi.monitor.nuisance import _quad, _quad_blocks

    rng = np.random.default_rng(2)
    R, m, p, guard, every = 3, 437, 5, 100, 10
    nb = -(-m // every)
    A = rng.standard_normal((R, nb + 1, p, p))
    Cb = A @ np.swapaxes(A, -1, -2)
    blocks = _quad_blocks(Cb, m, guard, every)
    for _ in range(3):
        sp = rng.standard_normal((R, m, p))
        np.testing.assert_array_equal(_quad(sp, Cb, guard, every, blocks),
                                      _quad(sp, Cb, guard, every))
        # the quadratic form itself, sample by sample
        b = np.clip((np.arange(m) - guard + 1) // every, 0, nb)
        want = np.einsum("rki,rkij,rkj->rk", sp, Cb[:, b], sp)
        np.testing.assert_allclose(_quad(sp, Cb, guard, every, blocks), want, rtol=1e-12)


def _small_design():
    from toolbox.fdi.benchmark.knowledge import DesignerKnowledge
    from toolbox.fdi.designs.augmented_kf import AugmentedKFDesign
    from toolbox.flight.manoeuvres import Manoeuvre
    from toolbox.flight.range import RangeConfig

    kn = DesignerKnowledge.from_range(RangeConfig(
        duration_s=4.0, manoeuvres=(Manoeuvre("doublet", 1.0, "nz_g", 1.0, width_s=1.0),)))
    d = AugmentedKFDesign(0.01)
    d.prepare(kn)
    return d


def test_gains_and_signatures_are_those_of_the_per_step_and_per_input_loops():
    from toolbox.fdi.augmented.filter import AugmentedFilter
    from toolbox.fdi.augmented.model import SIGNALS, expected_rates, manoeuvre_activity

    d = _small_design()
    m, f = d.model, d.filter
    n, nx, ns = f.n_steps, m.nx, len(SIGNALS)
    assert len({f.fresh[i].tobytes() for i in range(n)}) > 1     # several fresh patterns
    # the Riccati recursion as written step by step (indices taken at every step)
    act = manoeuvre_activity(d.view, n)
    R_extra = m.delay_var * expected_rates(d.view, n) ** 2
    K, W, S_ = np.zeros((n, nx, ns)), np.zeros((n, ns, ns)), np.zeros((n, ns, ns))
    P = m.P0.copy()
    for i in range(n):
        fr = np.flatnonzero(f.fresh[i])
        Hf = m.H[fr]
        Rf = m.R[np.ix_(fr, fr)] + np.diag(R_extra[i, fr])
        S = Hf @ P @ Hf.T + Rf
        S = 0.5 * (S + S.T)
        L = np.linalg.cholesky(S)
        Kf = np.linalg.solve(S, Hf @ P).T
        K[i][:, fr] = Kf
        W[i][np.ix_(fr, fr)] = np.linalg.inv(L)
        S_[i][np.ix_(fr, fr)] = S
        IKH = np.eye(nx) - Kf @ Hf
        P = IKH @ P @ IKH.T + Kf @ Rf @ Kf.T
        w = 1.0 + m.manoeuvre_scale * act[i, np.asarray(m.dist_groups, int)] ** 2
        P = m.F @ P @ m.F.T + (m.Q + np.tensordot(w, m.Q_dist, axes=1))
        P = 0.5 * (P + P.T)
    g = AugmentedFilter(m, n, act, expected_rates(d.view, n))
    for a, b in ((g.K, K), (g.W, W), (g.S, S_), (g.P_end, P)):
        np.testing.assert_array_equal(a, b)
    # the impulse responses input by input, as written before
    M, at = 60, 101
    ref = np.zeros((2, 3 + ns, M, ns))
    base = min(max(at, 0), n - M - 2)
    base -= base % 2
    for par in (0, 1):
        for inp in range(3 + ns):
            e = np.zeros(nx)
            for lag in range(M):
                k = base + par + lag
                nu = m.H @ e
                if lag == 0:
                    if inp < 3:
                        nu = nu + m.Dn[:, 1 + inp]
                    else:
                        nu = nu.copy()
                        nu[inp - 3] += 1.0
                nu = np.where(g.fresh[k], nu, 0.0)
                ref[par, inp, lag] = g.W[k] @ nu
                e = m.F @ (e - g.K[k] @ nu)
                if lag == 0 and inp < 3:
                    e = e + m.Bm[:, 1 + inp] + m.Bn[:, 1 + inp]
    got = g.impulse_responses(M, at)
    np.testing.assert_array_equal(got, ref)
    assert np.abs(got[:, :3]).max() > 0 and np.abs(got[:, 3:]).max() > 0
