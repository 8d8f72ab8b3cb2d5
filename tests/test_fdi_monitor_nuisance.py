"""The monitor on nominal specifications only: per-run estimates of what the stated
tolerances leave unknown (toolbox.fdi.monitor.nuisance)."""
from dataclasses import replace

import numpy as np
import pytest

from toolbox.fdi.benchmark.knowledge import DesignerKnowledge
from toolbox.fdi.monitor.nuisance import (N_NUISANCE, Tolerances, nuisance_glr,
                                          nuisance_regressors, prior_sd, replica_bank)
from toolbox.fdi.monitor.residual import (ActuatorLaw, actuator_replica, glr_windows_statistic,
                                          glr_windows_threshold)

LAW = ActuatorLaw(-21.5, 21.5, 80.0, 20.2)
DT = 0.01
WINDOWS = (1, 2, 4, 8, 16, 32, 64)


def _commands(runs, n, rng):
    """Doublets and steps large enough to reach the rate limit, plus small noise."""
    c = np.zeros((runs, n))
    for i in range(runs):
        for t0 in rng.uniform(2.0, n * DT - 2.0, 4):
            k = int(t0 / DT)
            c[i, k:k + 60] += rng.uniform(-15, 15)
        c[i] += 0.05 * np.cumsum(rng.standard_normal(n)) * 0.1
    return c


def test_tolerances_come_from_the_designer_knowledge():
    from models.f16.atmosphere import air_data
    from toolbox.flight.range import RangeConfig

    kn = DesignerKnowledge.from_range(RangeConfig())
    t = Tolerances.from_knowledge(kn, "aileron")
    a, s = kn.actuator("aileron"), kn.sensors.spec("aileron")
    q = float(air_data(kn.vt_fps, kn.alt_ft)[1]) / a.qbar_ref_psf
    assert t.bandwidth == a.bandwidth_tolerance and t.rate == a.rate_limit_tolerance
    assert t.position_loss == pytest.approx(a.load_position_loss * q)
    assert t.rate_loss == pytest.approx(a.load_rate_loss * q)
    assert t.scale == s.scale_tolerance and t.noise == s.noise_tolerance
    assert t.delay_steps == pytest.approx(s.delay_tolerance_s / kn.dt_s)
    assert prior_sd(t, 0.05).shape == (N_NUISANCE,)


def test_the_compiled_bank_is_the_replica():
    rng = np.random.default_rng(0)
    T = _commands(3, 800, rng)
    bank = replica_bank(T, 1.0, LAW, [(1.0, 1.0), (0.85, 1.1), (1.15, 0.9)], DT)
    for b, (a, r) in zip(bank, [(1.0, 1.0), (0.85, 1.1), (1.15, 0.9)]):
        ref = actuator_replica(T[:, :, None], 1.0, (replace(LAW, gain_per_s=20.2 * a,
                                                            rate_limit=80.0 * r),), DT)[:, :, 0]
        np.testing.assert_allclose(b, ref, rtol=0, atol=1e-9)


@pytest.mark.parametrize("gain, rate, delay", [(0.86, 1.0, 0), (1.0, 0.91, 0),
                                               (1.14, 1.09, 0), (0.9, 0.92, 1), (1.1, 1.0, -1)])
def test_a_unit_within_the_tolerances_is_absorbed_and_a_jam_is_not(gain, rate, delay):
    """Measurements from a unit off nominal (bandwidth, rate limit, one step of delay) and
    a scaled, biased sensor: the nominal-only monitor's GLR crosses its threshold, the
    nuisance monitor's does not; a 2 deg jam still crosses it within 0.3 s."""
    rng = np.random.default_rng(int(100 * gain + 10 * rate) + delay)
    runs, n = 6, 2500
    T = _commands(runs, n, rng)
    true = actuator_replica(T[:, :, None], 0.0, (replace(LAW, gain_per_s=20.2 * gain,
                                                         rate_limit=80.0 * rate),), DT)[:, :, 0]
    ks = np.arange(n)
    sigma = 0.05
    tol = Tolerances(0.15, 0.10, 0.0, 0.0, 0.01, 1.0, 0.0)
    y = 1.008 * true[:, np.clip(ks - 1 - delay, 0, n)] + 0.04 + sigma * rng.standard_normal((runs, n))
    thr = glr_windows_threshold(0.0025, DT, len(WINDOWS))
    xs, phi = nuisance_regressors(T, 0.0, LAW, DT, ks, 1, tol)
    g, th, _, _ = nuisance_glr(y - xs, phi, sigma, prior_sd(tol, 0.05), 100, WINDOWS)
    assert g[:, 200:].max() < thr
    # the nominal monitor: the bias alone
    r = y - xs
    z = (r - r[:, :200].mean(axis=1, keepdims=True)) / sigma
    assert glr_windows_statistic(z, WINDOWS)[:, 200:].max() > thr
    # a jam 2 deg from where the surface stood, from 15 s
    k0 = 1500
    yj = y.copy()
    yj[:, k0:] = (1.008 * true[:, k0 - 1 - delay] + 2.0 * np.sign(rng.standard_normal(runs)))[:, None] \
        + 0.04 + sigma * rng.standard_normal((runs, n - k0))
    gj, _, _, _ = nuisance_glr(yj - xs, phi, sigma, prior_sd(tol, 0.05), 100, WINDOWS)
    first = np.argmax(gj[:, k0:] > thr, axis=1)
    assert np.all(gj[:, k0:].max(axis=1) > thr) and np.all(first < 30)


def test_a_cut_run_carries_no_statistic_after_its_cut():
    rng = np.random.default_rng(5)
    T = _commands(2, 1200, rng)
    tol = Tolerances(0.15, 0.10, 0.0, 0.0, 0.01, 1.0, 0.0)
    ks = np.arange(1200)
    xs, phi = nuisance_regressors(T, 0.0, LAW, DT, ks, 1, tol)
    y = xs + 0.05 * rng.standard_normal(xs.shape)
    y[0, 700:] = np.nan
    g, th, _, _ = nuisance_glr(y - xs, phi, 0.05, prior_sd(tol, 0.05), 100, WINDOWS)
    assert np.all(g[0, 700:] == 0) and np.all(np.isfinite(g)) and np.all(np.isfinite(th))


@pytest.mark.slow
def test_drawn_units_on_the_range_no_alarm_where_the_nominal_monitor_alarms():
    """Fault-free runs of the benchmark's flight with every run's actuators and sensors
    drawn within their stated tolerances: the monitor on nominal specifications with its
    per-run estimates raises no alarm; with the bias alone it alarms in most runs."""
    from toolbox.fdi.benchmark.campaign import default_campaign
    from toolbox.fdi.benchmark.runner import fly_block
    from toolbox.fdi.designs.monitor import MonitorDesign
    from toolbox.fdi.monitor.residual import MonitorOptions

    c = default_campaign()
    batch, _, _ = fly_block(c, list(range(12)))
    kn = DesignerKnowledge.from_range(c.rcfg)
    robust = MonitorDesign(0.01, loe=False)
    robust.prepare(kn)
    naive = MonitorDesign(0.01, options=MonitorOptions(nuisance=False), loe=False)
    naive.prepare(kn)
    assert sum(len(v.alarm_starts_s) for v in robust.diagnose(batch)) == 0
    assert sum(bool(v.alarm_starts_s) for v in naive.diagnose(batch)) >= 6


def test_noise_that_telescopes_over_a_window_has_its_own_variance():
    """A residual made of a signal's differences (the attitude's noise in the gyros'
    kinematic test) enters a window's sum only at its two ends: with ``sigma_ends`` the
    long window's statistic is standard (mean 1/2), without it far below."""
    from toolbox.fdi.monitor.nuisance import nuisance_glr

    rng = np.random.default_rng(3)
    R, m, sw, s = 200, 400, 0.1, 1.0
    a = rng.normal(0.0, s, (R, m + 1))
    r = rng.normal(0.0, sw, (R, m)) + np.diff(a, axis=1)
    phi = np.ones((R, m, 1))
    prior = np.array([1e-9])                              # no nuisance to estimate
    g, _, _, _ = nuisance_glr(r, phi, sw, prior, 40, (16,), sigma_ends=np.sqrt(2.0) * s)
    assert 0.4 < g[:, 50:].mean() < 0.6
    g0, _, _, _ = nuisance_glr(r, phi, np.sqrt(sw ** 2 + 2 * s ** 2), prior, 40, (16,))
    assert g0[:, 50:].mean() < 0.1
