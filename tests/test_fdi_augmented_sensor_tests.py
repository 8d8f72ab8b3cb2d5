"""The augmented design's sensor tests: the gyros against the attitudes' rates (exact
Euler kinematics), calibrated on fault-free flights, naming the gyro and the kind."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from toolbox.errors import InputError

DT = 0.01
N = 3000
DEG = np.pi / 180.0


def _knowledge():
    from toolbox.flight.sensors import DEFAULT_SPECS, SensorSuite

    return SimpleNamespace(dt_s=DT, sensors=SensorSuite(tuple(DEFAULT_SPECS.items())))


def _attitude(t, seed):
    """A smooth attitude history (rad) and its body rates (rad/s), exactly."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.2, 0.5, 3)
    w = rng.uniform(0.3, 0.7, 3)
    ph = rng.uniform(0, 2 * np.pi, 3)
    phi = a[0] * np.sin(w[0] * t + ph[0])
    th = 0.05 + 0.2 * a[1] * np.sin(w[1] * t + ph[1])
    psi = a[2] * np.sin(w[2] * t + ph[2])
    dphi = a[0] * w[0] * np.cos(w[0] * t + ph[0])
    dth = 0.2 * a[1] * w[1] * np.cos(w[1] * t + ph[1])
    dpsi = a[2] * w[2] * np.cos(w[2] * t + ph[2])
    from toolbox.fdi.augmented.sensor_tests import body_rates

    pqr = body_rates(np.stack([phi, th, psi], -1), np.stack([dphi, dth, dpsi], -1))
    return np.stack([phi, th, psi], -1), pqr


def _flights(runs, seed, fault=None):
    """``(runs, N, 16)`` measurements: exact kinematics, the stated noise and a bias per
    unit within its spread; ``fault(t, pqr_measured, pqr_true)`` changes the gyros."""
    from toolbox.flight.control import MEAS_NAMES
    from toolbox.flight.sensors import DEFAULT_SPECS, TO_MODEL

    t = np.arange(N) * DT
    rng = np.random.default_rng(seed)
    M = np.zeros((runs, N, len(MEAS_NAMES)))
    for i in range(runs):
        att, pqr = _attitude(t, seed * 1000 + i)
        for c, s in enumerate(MEAS_NAMES):
            spec = DEFAULT_SPECS[s]
            u = TO_MODEL[s]
            sd, b = spec.noise_sd * u, spec.bias_sd * u * rng.standard_normal()
            base = {"p": pqr[:, 0], "q": pqr[:, 1], "r": pqr[:, 2], "phi": att[:, 0],
                    "theta": att[:, 1], "psi": att[:, 2]}.get(s, np.zeros(N))
            d = int(round(spec.delay_s / DT))
            base = np.r_[np.full(d, base[0]), base[:N - d]]
            y = base + b + sd * rng.standard_normal(N)
            per = int(round(1.0 / (spec.rate_hz * DT)))
            y = y[(np.arange(N) // per) * per]                  # sample and hold
            M[i, :, c] = y
        if fault is not None:
            g = M[i, :, :3].copy()
            M[i, :, :3] = fault(t, g, pqr)
    return M


@pytest.fixture(scope="module")
def calibrated():
    from toolbox.fdi.augmented.sensor_tests import SensorTests

    st = SensorTests(_knowledge(), 0.01)
    M = _flights(48, 1)
    st.calibrate([SimpleNamespace(measurements=M)])
    return st


def test_kinematic_residual_of_exact_gyros_is_only_noise():
    """With the gyros exactly the body rates of the attitude's history, every window's
    sum of the residual less the unit's estimate stays at the attitude's noise (a few
    hundredths of a degree, the unit's estimate early in the run a tenth); a 1 deg/s bias on q moves its sums by the window times it."""
    from toolbox.fdi.augmented.sensor_tests import SensorTestOptions, window_residuals
    from toolbox.flight.control import MEAS_NAMES
    from toolbox.flight.sensors import DEFAULT_SPECS

    o = SensorTestOptions()
    delays = np.array([int(round(DEFAULT_SPECS[s].delay_s / DT)) for s in MEAS_NAMES])
    M = _flights(2, 7)
    s, _, _ = window_residuals(M, delays, DT, np.full(3, 0.05 * DEG), o)
    a = np.abs(s[..., 0])
    assert np.nanpercentile(a, 95) < 0.08 * DEG and np.nanmax(a) < 0.2 * DEG
    k0 = 1500
    Mb = M.copy()
    Mb[:, k0:, 1] += 1.0 * DEG
    sb, _, _ = window_residuals(Mb, delays, DT, np.full(3, 0.05 * DEG), o)
    b = k0 // 10 + 6          # the 0.5 s window all fault, the unit's estimate before it
    assert sb[:, b, 1, 0] == pytest.approx(np.full(2, 0.5 * DEG), abs=0.08 * DEG)
    assert np.abs(sb[:, b, 0, 0]).max() < 0.1 * DEG


def test_calibrated_on_fault_free_flights_silent_on_others(calibrated):
    """The threshold from the fault-free calibration flights' tail at the test's share
    of the budget; other fault-free flights give no alarm."""
    st = calibrated
    assert st.budget_per_h == pytest.approx(0.01 * st.options.share)
    assert st.threshold >= st.floor > 0
    first, _ = st.alarms(_flights(16, 2), np.full(16, N))
    assert (first < 0).all()


@pytest.mark.parametrize("kind,gyro,size", [("bias", 0, 1.0), ("drift", 1, 0.3),
                                             ("scale", 2, 0.4), ("bias", 2, 0.6)])
def test_gyro_fault_detected_and_named_with_its_kind(calibrated, kind, gyro, size):
    """A gyro's bias (deg/s), drift (deg/s per s) or scale factor (the gain's error) from
    15 s is alarmed after its onset and named: the gyro and the kind. (Where a gyro's
    rate stays nearly constant over the fit, a scale factor and a bias are the same
    residual: the test's flights keep every rate moving.)"""
    st = calibrated
    k0 = 1500

    def fault(t, g, pqr):
        g = g.copy()
        on = t >= t[k0]
        if kind == "bias":
            g[on, gyro] += size * DEG
        elif kind == "drift":
            g[on, gyro] += size * DEG * (t[on] - t[k0])
        else:
            g[on, gyro] += size * pqr[on, gyro]
        return g

    M = _flights(4, 3, fault)
    first, ev = st.alarms(M, np.full(4, N))
    names = ("p", "q", "r")
    for i in range(4):
        assert first[i] >= k0
        label, est = st.name_fault(M, ev, i, int(first[i]))
        assert label == f"sensor:{names[gyro]}:{kind}"
        assert est == pytest.approx(size, rel=0.5)


def test_noise_increase_named_noise(calibrated):
    """A gyro whose noise is ten times the stated is named a noise increase at any step
    after the onset (its second differences), the factor estimated."""
    st = calibrated
    rng = np.random.default_rng(9)

    def fault(t, g, pqr):
        g = g.copy()
        g[1500:, 0] += 10 * 0.03 * DEG * rng.standard_normal(N - 1500)
        return g

    M = _flights(1, 4, fault)
    _, ev = st.alarms(M, np.full(1, N))
    # make the p gyro's statistic the largest at the asked step
    z = ev[1].copy()
    z[0, :, 0] = 1e3
    label, est = st.name_fault(M, (ev[0], z, ev[2], ev[3]), 0, 2000)
    assert label == "sensor:p:noise" and 5 < est < 20


def test_uncalibrated_refused_and_bad_options():
    from toolbox.fdi.augmented.sensor_tests import SensorTestOptions, SensorTests

    st = SensorTests(_knowledge(), 0.01)
    with pytest.raises(InputError):
        st.threshold
    with pytest.raises(InputError):
        SensorTestOptions(share=0.0)
    with pytest.raises(InputError):
        st.calibrate([SimpleNamespace(measurements=_flights(2, 5))])


def test_innovation_test_names_a_lasting_offset_drift_and_a_brief_one_bias():
    """The per-signal innovation sums, calibrated on white innovations: a lasting offset
    of one watched signal's innovations from 15 s is alarmed after it and named a drift
    of that signal; an offset the filter takes up within a second a bias; white runs stay
    silent."""
    from toolbox.fdi.augmented.model import SIGNALS
    from toolbox.fdi.augmented.sensor_tests import InnovationTests

    fresh = np.ones((N, len(SIGNALS)), bool)
    it = InnovationTests(SIGNALS, fresh, DT, 0.01)
    rng = np.random.default_rng(11)
    it.calibrate(rng.standard_normal((64, N, len(SIGNALS))) for _ in range(1))
    assert it.budget_per_h == pytest.approx(0.01 * it.options.share)
    first, _ = it.alarms(rng.standard_normal((8, N, len(SIGNALS))), np.full(8, N))
    assert (first < 0).all()
    z = rng.standard_normal((2, N, len(SIGNALS)))
    c = SIGNALS.index("beta")
    z[0, 1500:, c] += 0.6                                  # lasting
    z[1, 1500:1600, c] += 3.0                              # taken up within a second
    first, labels = it.alarms(z, np.full(2, N))
    assert (first >= 1500).all()
    assert labels == ["sensor:beta:drift", "sensor:beta:bias"]


def test_flights_without_the_heading_leave_the_kinematic_test_out():
    """A source without a heading (NaN) gives the kinematic test nothing to fit: its
    calibration is refused with a named error (the design's calibration catches it and
    leaves the test out, saying why in ``sensor_tests_off``)."""
    from toolbox.fdi.augmented.sensor_tests import SensorTests
    from toolbox.flight.control import MEAS_NAMES

    M = _flights(6, 8)
    M[:, :, MEAS_NAMES.index("psi")] = np.nan
    st = SensorTests(_knowledge(), 0.01)
    with pytest.raises(InputError):
        st.calibrate([SimpleNamespace(measurements=M)])
