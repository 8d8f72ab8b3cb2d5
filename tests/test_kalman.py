import matplotlib

matplotlib.use("Agg")

import control
import numpy as np
import pytest
from scipy import integrate, linalg, signal, stats

from toolbox.fdi.decision import detection as d
from toolbox.errors import InputError
from toolbox.fdi.residuals.kalman import design_kalman, discretize_zoh, observable_subsystem

A = np.array([[-0.5, 1.0, 0.0], [-1.0, -0.5, 0.0], [0.2, 0.0, -2.0]])
B = np.array([[0.0, 1.0], [1.0, 0.0], [0.5, 1.0]])
C = np.eye(3)
D = np.zeros((3, 2))
SYS = control.ss(A, B, C, D)
DT = 0.05
QW = np.array([0.5, 0.2])          # per-sample input-noise variances (held over a sample)
RV = 0.01                          # measurement-noise variance


def simulate(kf, n_runs, n_steps, rng, u_const=None):
    """Plant with input noise held over each sample and measurement noise (numpy, batched)."""
    x = np.zeros((n_runs, 3))
    Y = np.empty((n_runs, n_steps, 3))
    w = rng.standard_normal((n_runs, n_steps, 2)) * np.sqrt(QW)
    v = rng.standard_normal((n_runs, n_steps, 3)) * np.sqrt(RV)
    for k in range(n_steps):
        Y[:, k] = x @ C.T + v[:, k]
        x = x @ kf.Ad.T + w[:, k] @ kf.Bd.T
    return Y


@pytest.fixture(scope="module")
def kf():
    return design_kalman(SYS, DT, input_noise_cov=QW, meas_noise_cov=RV)


def test_zoh_matches_scipy():
    Ad, Bd = discretize_zoh(A, B, DT)
    ref = signal.cont2discrete((A, B, C, D), DT, method="zoh")
    np.testing.assert_allclose(Ad, ref[0], atol=1e-12)
    np.testing.assert_allclose(Bd, ref[1], atol=1e-12)


def test_riccati_solution(kf):
    P, Ad, Q, R = kf.P, kf.Ad, kf.Qd, kf.Rd
    rhs = Ad @ P @ Ad.T + Q - (Ad @ P @ C.T) @ np.linalg.solve(C @ P @ C.T + R, C @ P @ Ad.T)
    np.testing.assert_allclose(P, rhs, atol=1e-12)
    np.testing.assert_allclose(kf.S, C @ P @ C.T + R)
    assert kf.spectral_radius() < 1.0
    np.testing.assert_allclose(kf.Qd, kf.Bd @ np.diag(QW) @ kf.Bd.T)


def test_innovations_white_with_covariance_S(kf):
    rng = np.random.default_rng(10)
    Y = simulate(kf, 200, 800, rng)
    res = kf.run(Y)
    e = res.innovations[:, 100:]                       # past the start-up transient
    Se = np.cov(e.reshape(-1, 3), rowvar=False)
    np.testing.assert_allclose(Se, kf.S, rtol=0.03, atol=0.03 * np.abs(kf.S).max())
    z = res.normalized[:, 100:]
    n = z.shape[0] * (z.shape[1] - 1)
    for lag in (1, 2, 5):
        ac = np.mean(z[:, lag:] * z[:, :-lag], axis=(0, 1))
        assert np.all(np.abs(ac) < 4.0 / np.sqrt(n))
    df = res.to_pandas(["a", "b", "c"])
    assert list(df.columns) == ["run", "time_s", "a", "b", "c"] and len(df) == 200 * 800
    fig = res.plot(["a", "b", "c"])
    assert fig.axes[-1].get_xlabel() == "time (s)"


@pytest.mark.parametrize("pf", [0.01, 0.001])
def test_windowed_test_on_innovations_holds_pf(kf, pf):
    rng = np.random.default_rng(11)
    Y = simulate(kf, 150, 1100, rng)
    e = kf.run(Y).innovations[:, 100:]
    N = 5
    s = d.disjoint_window_statistic(e, kf.S, N)           # 150 x 200 independent windows
    n = s.size
    k = int((s > d.chi2_threshold(pf, N * 3)).sum())
    lo, hi = stats.binom.ppf([0.0005, 0.9995], n, pf)
    assert lo <= k <= hi, (k, n * pf, lo, hi)


def test_open_loop_residual_is_not_white_and_breaks_pf(kf):
    # the source's scheme: plant minus noise-free model at trim = the output deviation itself;
    # with V its (exact) marginal covariance the test still over-alarms, because it is coloured
    rng = np.random.default_rng(12)
    Y = simulate(kf, 150, 1100, rng)[:, 100:]
    V = d.estimate_covariance(Y)
    N, pf = 5, 0.01
    s = d.disjoint_window_statistic(Y, V, N)
    k = int((s > d.chi2_threshold(pf, N * 3)).sum())
    hi = stats.binom.ppf(0.9995, s.size, pf)
    assert k > 2 * hi


def test_known_input_gives_zero_innovation_without_noise(kf):
    n_steps = 50
    u = np.zeros((n_steps, 2))
    u[10:, 0] = 1.0
    u[20:, 1] = -0.5
    x = np.zeros(3)
    y = np.empty((n_steps, 3))
    for k in range(n_steps):
        y[k] = C @ x
        x = kf.Ad @ x + kf.Bd @ u[k]
    res = kf.run(y, u=u)
    np.testing.assert_allclose(res.innovations, 0.0, atol=1e-12)
    # the prediction of the last state equals the true state before the last step
    x_true = np.zeros(3)
    for k in range(n_steps - 1):
        x_true = kf.Ad @ x_true + kf.Bd @ u[k]
    np.testing.assert_allclose(res.state_estimates[-1], x_true, atol=1e-12)


def test_continuous_noise_van_loan():
    Qc = np.diag([0.3, 0.1])
    kf = design_kalman(SYS, DT, input_noise_cov=Qc, meas_noise_cov=RV, noise_model="continuous")
    f = lambda s: linalg.expm(A * s) @ B @ Qc @ B.T @ linalg.expm(A.T * s)
    ref, _ = integrate.quad_vec(f, 0.0, DT)
    np.testing.assert_allclose(kf.Qd, ref, rtol=1e-8, atol=1e-14)


def test_discrete_model_and_subset_of_noise_inputs():
    dsys = control.c2d(SYS, DT, "zoh")
    kf = design_kalman(dsys, input_noise_cov=0.4, noise_inputs=[1], meas_noise_cov=[0.01, 0.02, 0.03])
    assert kf.dt_s == pytest.approx(DT)
    np.testing.assert_allclose(kf.Qd, 0.4 * np.outer(kf.Bd[:, 1], kf.Bd[:, 1]))
    np.testing.assert_allclose(kf.Rd, np.diag([0.01, 0.02, 0.03]))
    with pytest.raises(InputError, match="does not match"):
        design_kalman(dsys, 0.1, input_noise_cov=0.4, meas_noise_cov=0.01)


def test_errors():
    with pytest.raises(InputError, match="dt_s"):
        design_kalman(SYS, None, input_noise_cov=QW, meas_noise_cov=RV)
    with pytest.raises(InputError, match="no noise"):
        design_kalman(SYS, DT)
    with pytest.raises(InputError, match="innovation covariance"):
        # one noisy input, no measurement noise: S has rank 1 < 3 outputs
        design_kalman(SYS, DT, input_noise_cov=0.5, noise_inputs=[0])
    with pytest.raises(InputError, match="2 entries"):
        design_kalman(SYS, DT, input_noise_cov=[1.0, 2.0, 3.0], meas_noise_cov=RV)
    with pytest.raises(InputError, match="noise_inputs"):
        design_kalman(SYS, DT, input_noise_cov=1.0, noise_inputs=[5], meas_noise_cov=RV)
    kf = design_kalman(SYS, DT, input_noise_cov=QW, meas_noise_cov=RV)
    with pytest.raises(InputError, match="shape"):
        kf.run(np.zeros((10, 2)))
    with pytest.raises(InputError, match="non-finite"):
        kf.run(np.full((10, 3), np.inf))
    with pytest.raises(InputError, match="u must"):
        kf.run(np.zeros((10, 3)), u=np.zeros((9, 2)))


def test_modal_and_loop_runs_agree(kf):
    rng = np.random.default_rng(13)
    Y = rng.standard_normal((4, 300, 3))
    U = rng.standard_normal((4, 300, 2))
    a = kf.run(Y, U, x0=[0.1, -0.2, 0.3], method="loop")
    b = kf.run(Y, U, x0=[0.1, -0.2, 0.3], method="modal")
    np.testing.assert_allclose(b.innovations, a.innovations, atol=1e-10)
    np.testing.assert_allclose(b.state_estimates, a.state_estimates, atol=1e-10)
    np.testing.assert_allclose(kf.run(Y[1], U[1], x0=[0.1, -0.2, 0.3]).innovations, a.innovations[1], atol=1e-10)
    with pytest.raises(InputError, match="method"):
        kf.run(Y, method="fast")


def test_undetectable_state_is_named_and_observable_subsystem_fixes_it():
    # a position-like integrator that no output sees (like the F-16's north position)
    A3 = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.3, -2.0]])
    A3[2, 1] = 0.0
    B3 = np.array([[1.0], [0.0], [1.0]])
    C3 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    sys3 = control.ss(A3, B3, C3, np.zeros((2, 1)), states=["vt", "npos", "q"])
    with pytest.raises(InputError, match="not detectable.*npos"):
        design_kalman(sys3, 0.1, input_noise_cov=1.0, meas_noise_cov=0.1)
    red, To = observable_subsystem(sys3)
    assert red.nstates == 2 and To.shape == (3, 2)
    # same input-output behaviour: equal Markov parameters C A^k B
    for k in range(5):
        np.testing.assert_allclose(red.C @ np.linalg.matrix_power(red.A, k) @ red.B,
                                   C3 @ np.linalg.matrix_power(A3, k) @ B3, atol=1e-12)
    kf3 = design_kalman(red, 0.1, input_noise_cov=1.0, meas_noise_cov=0.1)
    assert kf3.spectral_radius() < 1
