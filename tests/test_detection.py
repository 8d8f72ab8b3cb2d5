import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from scipy import stats

from toolbox.fdi.decision import cusum as cu
from toolbox.fdi.decision import detection as d
from toolbox.errors import InputError


def brute_statistic(r, Vinv, N):
    out = np.full(r.shape[0], np.nan)
    for k in range(N - 1, r.shape[0]):
        out[k] = sum(r[j] @ Vinv @ r[j] for j in range(k - N + 1, k + 1))
    return out


def test_source_threshold_is_computed():
    # the source: N p = 30 degrees of freedom, Pf = 0.001 -> 59.7 from a chi-square table
    assert d.chi2_threshold(0.001, 30) == pytest.approx(59.7, abs=0.01)
    r = np.zeros((30, 6))
    res = d.chi2_detect(r, np.eye(6), dt_s=1.0, window_s=5.0, pf=0.001)
    assert res.dof == 30 and res.window == 5
    assert res.threshold == pytest.approx(59.7, abs=0.01)
    assert not res.detected and np.isnan(res.detection_time_s)


def test_windowed_statistic_matches_direct_sum():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((3, 3))
    V = A @ A.T + 3 * np.eye(3)
    r = rng.standard_normal((2, 40, 3))
    s = d.windowed_statistic(r, V, 7)
    assert s.shape == (2, 40)
    for i in range(2):
        np.testing.assert_allclose(s[i], brute_statistic(r[i], np.linalg.inv(V), 7), rtol=1e-10)
    assert np.isnan(s[:, :6]).all()


def test_window_in_seconds_and_samples():
    assert d.window_samples(window_s=0.25, dt_s=0.05) == 5
    assert d.window_samples(window=8) == 8
    with pytest.raises(InputError):
        d.window_samples(window=3, window_s=1.0, dt_s=0.1)
    with pytest.raises(InputError):
        d.window_samples(window_s=1.0)


def test_detection_time_and_arming():
    rng = np.random.default_rng(1)
    dt = 0.1
    r = 0.5 * rng.standard_normal((200, 2))
    r[100:] += 5.0                        # a bias from sample 100 (t = 10 s)
    r[20] = [30.0, 0.0]                   # a spike at t = 2 s
    res = d.chi2_detect(r, 0.25 * np.eye(2), dt_s=dt, window=4, pf=1e-6)
    assert res.detected and res.detection_time_s == pytest.approx(2.0)
    armed = d.chi2_detect(r, 0.25 * np.eye(2), dt_s=dt, window=4, pf=1e-6, arm_time_s=5.0)
    assert armed.detected
    assert 10.0 <= armed.detection_time_s <= 10.3
    assert armed.alarm_episodes(0.0) == 2
    df = armed.to_pandas()
    assert list(df.columns) == ["run", "time_s", "statistic", "threshold", "alarm"]
    assert len(df) == 200 and df["alarm"].sum() > 90
    ax = armed.plot()
    assert ax.get_xlabel() == "time (s)"


def test_batched_detection():
    r = np.zeros((3, 50, 2))
    r[1, 30:] = 10.0
    res = d.chi2_detect(r, np.eye(2), dt_s=0.5, window=5, pf=0.001, t0_s=1.0)
    assert res.batched
    np.testing.assert_array_equal(res.detected, [False, True, False])
    assert res.detection_index[1] == 30
    assert res.detection_time_s[1] == pytest.approx(1.0 + 0.5 * 30)
    assert np.isnan(res.detection_time_s[0])
    assert len(res.summary()) == 3


def test_estimate_covariance_recovers_known():
    rng = np.random.default_rng(2)
    V = np.array([[2.0, 0.6, 0.0], [0.6, 1.0, -0.3], [0.0, -0.3, 0.5]])
    x = rng.multivariate_normal(np.zeros(3), V, size=(40, 500))
    Vh = d.estimate_covariance(x)
    np.testing.assert_allclose(Vh, V, atol=0.05)


def test_singular_covariance_is_named():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((500, 3))
    x[:, 2] = 0.0
    with pytest.raises(InputError, match="zero variance in psi"):
        d.estimate_covariance(x, names=["theta", "phi", "psi"])
    x[:, 2] = 2.0 * x[:, 0]
    with pytest.raises(InputError, match="theta and psi"):
        d.estimate_covariance(x, names=["theta", "phi", "psi"])
    with pytest.raises(InputError, match="singular"):
        d.chi2_detect(x, np.diag([1.0, 1.0, 0.0]), dt_s=0.1, window=5)
    with pytest.raises(InputError, match="too few"):
        d.estimate_covariance(x[:3])


@pytest.mark.parametrize("pf", [0.0, 1.0, -0.1, 1.5, float("nan")])
def test_bad_pf(pf):
    with pytest.raises(InputError, match="Pf"):
        d.chi2_detect(np.zeros((20, 2)), np.eye(2), dt_s=0.1, window=5, pf=pf)


def test_bad_inputs():
    with pytest.raises(InputError, match="longer than the run"):
        d.chi2_detect(np.zeros((20, 2)), np.eye(2), dt_s=0.1, window_s=5.0)
    r = np.zeros((20, 2))
    r[3, 1] = np.inf
    with pytest.raises(InputError, match="infinite"):
        d.chi2_detect(r, np.eye(2), dt_s=0.1, window=5)
    r[3, 1] = np.nan          # a missing sample: its windows are not tested
    res = d.chi2_detect(r, np.eye(2), dt_s=0.1, window=5)
    assert np.isnan(res.statistic[3:8]).all() and (res.statistic[8:] == 0).all()
    with pytest.raises(InputError, match="shape"):
        d.chi2_detect(np.zeros(20), np.eye(2), dt_s=0.1, window=5)
    with pytest.raises(InputError, match="2x2"):
        d.chi2_detect(np.zeros((20, 2)), np.eye(3), dt_s=0.1, window=5)
    with pytest.raises(InputError, match="dt_s"):
        d.chi2_detect(np.zeros((20, 2)), np.eye(2), dt_s=0.0, window=5)
    with pytest.raises(InputError, match="after the end"):
        d.chi2_detect(np.zeros((20, 2)), np.eye(2), dt_s=0.1, window=5, arm_time_s=3.0)


def test_white_noise_false_alarms_within_binomial_bounds():
    rng = np.random.default_rng(4)
    pf, N, p = 0.01, 5, 6
    r = rng.standard_normal((100, 1000, p))
    s = d.disjoint_window_statistic(r, np.eye(p), N)
    n = s.size
    k = int((s > d.chi2_threshold(pf, N * p)).sum())
    lo, hi = stats.binom.ppf([0.0005, 0.9995], n, pf)
    assert lo <= k <= hi


def test_alarm_episodes():
    s = np.array([np.nan, 0, 2, 2, 0, 3, 0, 0, 5])
    assert d.count_alarm_episodes(s, 1.0) == 3
    assert d.count_alarm_episodes(s, 1.0, start=3) == 3
    assert d.count_alarm_episodes(s, 1.0, start=4) == 2
    assert d.first_crossing(s, 2.5) == 5


def test_cusum_recursion():
    rng = np.random.default_rng(5)
    r = rng.standard_normal((60, 2))
    rho = 3.0
    s = cu.cusum_statistic(r, np.eye(2), rho)
    a, b = 0.5 * (1 - 1 / rho), np.log(rho)
    acc, ref = 0.0, []
    for k in range(60):
        acc = max(0.0, acc + a * (r[k] @ r[k]) - b)
        ref.append(acc)
    np.testing.assert_allclose(s, ref)


def test_cusum_arl_matches_monte_carlo():
    h, p, rho = 3.0, 6, 4.0
    arl = cu.cusum_arl(h, p, rho)
    rng = np.random.default_rng(6)
    z = rng.standard_normal((2000, 2000, p))
    idx = d.first_crossing(cu.cusum_statistic(z, np.eye(p), rho), h)
    assert (idx >= 0).all()                      # all chains alarmed: no censoring
    rl = idx + 1
    se = rl.std() / np.sqrt(rl.size)
    assert abs(rl.mean() - arl) < 4 * se


def test_cusum_threshold_from_mtbfa():
    h, lorden = cu.cusum_threshold(3600.0, 0.02, 6, 4.0)
    assert cu.cusum_arl(h, 6, 4.0) == pytest.approx(3600.0 / 0.02, rel=1e-6)
    assert lorden == pytest.approx(np.log(3600.0 / 0.02))
    assert h <= lorden                           # Lorden: ARL0 >= exp(h) is conservative
    with pytest.raises(InputError):
        cu.cusum_threshold(0.01, 0.02, 6)
    with pytest.raises(InputError, match="variance_ratio"):
        cu.cusum_threshold(100.0, 0.02, 6, 1.0)


def test_cusum_detects_bias():
    rng = np.random.default_rng(7)
    r = rng.standard_normal((4, 3000, 6))
    r[:, 2000:] += 1.5
    res = cu.cusum_detect(r, np.eye(6), dt_s=0.02, mtbfa_s=3600.0, arm_time_s=1.0)
    assert res.detected.all()
    assert (res.detection_time_s >= 40.0).all() and (res.detection_time_s < 41.0).all()
    assert res.plot().get_ylabel() == "S(k) (-)"
    assert len(res.to_pandas()) == 4 * 3000
