"""Property tests: parameters recovered from synthetic LPPL series with noise, over seeds."""
import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from toolbox.markets.lppl import LpplsOptions, decimal_year, fit_lppls, fit_thesis, ThesisOptions
from toolbox.parallel import run_rng

DATES = pd.bdate_range("2001-01-02", periods=500)
T = decimal_year(DATES)
T1, T2 = T[0], T[-1]
SPAN = T2 - T1


def _lppls_series(rng):
    tc = T2 + rng.uniform(0.03, 0.15) * SPAN
    m = rng.uniform(0.3, 0.8)
    om = rng.uniform(7.0, 12.0)
    phi = rng.uniform(0, 2 * math.pi)
    A, B, C = 5.0, -0.6, 0.06
    dt = tc - T
    y = A + B * dt ** m + C * dt ** m * np.cos(om * np.log(dt) + phi)
    yn = y + rng.normal(0.0, 0.004, T.size)
    return pd.Series(np.exp(yn), index=DATES), dict(tc=tc, m=m, omega=om, B=B, C=C, y=y,
                                                    sse=float(np.sum((yn - y) ** 2)))


@pytest.mark.parametrize("seed", range(12))
def test_lppls_recovers_parameters(seed):
    s, true = _lppls_series(run_rng(2024, seed))
    f = fit_lppls(s)
    # the fit is at least as good as the truth (it minimises the same cost) ...
    assert f.sse <= true["sse"] * (1 + 1e-9)
    assert np.max(np.abs(f.log_price_fit() - true["y"])) < 0.01
    # ... and lands on the true parameters within the noise
    assert abs(f.tc - true["tc"]) < 0.03 * SPAN, (f.tc, true["tc"])
    assert f.m == pytest.approx(true["m"], abs=0.08)
    assert f.omega == pytest.approx(true["omega"], abs=0.3)
    assert f.B < 0 and f.C == pytest.approx(true["C"], rel=0.5)
    assert f.rmse == pytest.approx(0.004, rel=0.15)


def test_noise_free_series_is_fitted_exactly():
    rng = run_rng(7, 0)
    tc = T2 + rng.uniform(0.03, 0.15) * SPAN
    m, om, phi = rng.uniform(0.3, 0.8), rng.uniform(7.0, 12.0), rng.uniform(0, 2 * math.pi)
    dt = tc - T
    y = 5.0 - 0.6 * dt ** m + 0.06 * dt ** m * np.cos(om * np.log(dt) + phi)
    f = fit_lppls(pd.Series(np.exp(y), index=DATES), options=LpplsOptions(tol=1e-10))
    assert f.sse < 1e-12
    assert f.tc == pytest.approx(tc, abs=1e-5)
    assert f.m == pytest.approx(m, abs=1e-5)
    assert f.omega == pytest.approx(om, abs=1e-4)
    assert f.A == pytest.approx(5.0, abs=1e-5) and f.B == pytest.approx(-0.6, abs=1e-5)
    assert math.hypot(f.C1, f.C2) == pytest.approx(0.06, abs=1e-5)


@pytest.mark.parametrize("seed", range(6))
def test_thesis_power_law_step_recovers_parameters(seed):
    rng = run_rng(99, seed)
    tc = T2 + rng.uniform(0.1, 0.6) * SPAN
    z = rng.uniform(0.3, 0.8)
    A, B = 400.0, -120.0
    p = A + B * (tc - T) ** z + rng.normal(0, 0.05, T.size)
    g = fit_thesis(pd.Series(p, index=DATES), options=ThesisOptions(n_random=2))
    assert g.tc_power == pytest.approx(tc, abs=0.05 * SPAN)
    assert g.z == pytest.approx(z, abs=0.03)
    assert g.A == pytest.approx(A, rel=0.05) and g.B == pytest.approx(B, rel=0.1)
    assert g.sse_power <= np.sum((p - (A + B * (tc - T) ** z)) ** 2) * (1 + 1e-9)


def test_thesis_oscillation_step_recovers_parameters():
    rng = run_rng(5, 0)
    tc, z, m, om, phi = T2 + 0.2 * SPAN, 0.5, 0.5, 9.0, 1.0
    trend = 400.0 - 120.0 * (tc - T) ** z
    osc = 8.0 * (tc - T) ** m * np.cos(om * np.log(tc - T) + phi)
    p = trend + osc + rng.normal(0, 0.2, T.size)
    g = fit_thesis(pd.Series(p, index=DATES), options=ThesisOptions(n_random=20, omega=(6.0, 13.0)))
    # step 1 fits the power law alone, so it absorbs part of the oscillation and the
    # three-step estimates are biased: recovery is approximate by construction
    assert g.sse < 0.1 * g.sse_power
    assert g.omega == pytest.approx(om, abs=1.5)
    assert g.tc == pytest.approx(tc, abs=0.1 * SPAN)
    assert g.m == pytest.approx(m, abs=0.15)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tc_frac=st.floats(0.03, 0.17), m=st.floats(0.25, 0.85), om=st.floats(6.5, 12.5),
       seed=st.integers(0, 2 ** 31 - 1))
def test_lppls_recovery_property(tc_frac, m, om, seed):
    rng = np.random.default_rng(seed)
    tc = T2 + tc_frac * SPAN
    dt = tc - T
    y = 5.0 - 0.6 * dt ** m + 0.06 * dt ** m * np.cos(om * np.log(dt) + 0.7)
    yn = y + rng.normal(0.0, 0.002, T.size)
    f = fit_lppls(pd.Series(np.exp(yn), index=DATES))
    assert f.sse <= float(np.sum((yn - y) ** 2)) * (1 + 1e-9)
    assert abs(f.tc - tc) < 0.03 * SPAN
    assert abs(f.omega - om) < 0.3
    assert abs(f.m - m) < 0.08
