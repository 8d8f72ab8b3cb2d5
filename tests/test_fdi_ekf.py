"""The EKF on the nonlinear model against the steady-state Kalman filter: the same near
trim, white where the linear filter is not during a large manoeuvre."""
import numpy as np
import pytest

from models.f16.parameters import RAD2DEG
from toolbox.errors import InputError
from toolbox.fdi.residuals.ekf import ExtendedKalman, simulate_measurements
from toolbox.fdi.residuals.plant import FDIPlant, NoiseModel

SIX = [3, 4, 5, 9, 10, 11]


@pytest.fixture(scope="module")
def op():
    from toolbox.flight.trim import trim

    return trim(500.0, 15000.0)


def test_ekf_matches_steady_state_filter_near_trim(op):
    # small excursions (phi band 0.2 deg): the model is linear to well within the noise
    plant = FDIPlant(op, duration_s=20.0, noise=NoiseModel(band_deg=0.2))
    Y = plant.measurements([np.random.default_rng(11)], [()])[0]
    ekf = ExtendedKalman(op, noise=NoiseModel(surface_std_deg=plant.surface_std_deg))
    r = ekf.run(Y)
    kf = plant.innovations(Y)
    sd = np.sqrt(np.diag(kf.S))
    # tolerance: 1 % of the innovation standard deviation on every channel and sample
    # (measured: about 0.2 %; it shrinks with the square of the excursions)
    assert np.all(np.abs(r.innovations - kf.innovations).max(axis=0) < 0.01 * sd)
    assert np.abs(r.S - kf.S).max() < 1e-3 * np.abs(kf.S).max()
    # at the source's 2 deg band the two still agree closely (nonlinear terms ~ phi^2)
    plant2 = FDIPlant(op, duration_s=20.0)
    Y2 = plant2.measurements([np.random.default_rng(12)], [()])[0]
    r2 = ExtendedKalman(op, noise=NoiseModel(surface_std_deg=plant2.surface_std_deg)).run(Y2)
    k2 = plant2.innovations(Y2)
    sd2 = np.sqrt(np.diag(k2.S))
    assert np.all(np.abs(r2.innovations - k2.innovations).max(axis=0) < 0.5 * sd2)
    for j in range(6):
        assert np.corrcoef(r2.innovations[:, j], k2.innovations[:, j])[0, 1] > 0.99


def _lag1(z):
    z = z - z.mean(axis=0)
    return np.abs((z[1:] * z[:-1]).sum(axis=0) / (z * z).sum(axis=0))


def test_ekf_white_through_a_large_doublet_where_the_linear_filter_is_not(op):
    n = 150
    off = np.zeros((n, 4))
    off[20:30, 1], off[30:40, 1] = 5.0, -5.0         # elevator doublet, +-5 deg for 1 s each
    Y, U = simulate_measurements(op, off, np.random.default_rng(2))
    ekf = ExtendedKalman(op)
    r = ekf.run(Y, U)
    # the steady-state filter, with the same commands as known inputs (deviations); its
    # sample k is the measurement at t_(k+1), its input k acts over the next sample
    du = np.vstack([U[1:] - op.u, np.zeros((1, 4))])
    kr = ekf.steady.run(Y - op.x[SIX] * RAD2DEG, u=du)
    nis_kf = (kr.normalized ** 2).sum(axis=1)
    assert 4.5 < r.nis.mean() < 7.5                  # chi-square(6): mean 6
    assert np.all(_lag1(r.normalized) < 0.25)
    assert nis_kf[20:60].mean() > 50.0               # the linear filter sees a "fault"
    assert np.max(_lag1(kr.normalized)) > 0.5


def test_ekf_bad_input(op):
    ekf = ExtendedKalman(op)
    with pytest.raises(InputError):
        ekf.run(np.zeros((10, 5)))
    with pytest.raises(InputError):
        ExtendedKalman(op, sensors=("phi", "warp"))


def test_ekf_on_the_decision_layer_manoeuvre_is_not_a_fault_but_a_jam_is(op):
    from toolbox.fdi.decision.rules import Decision
    from toolbox.fdi.thesis.faults import ActuatorFault

    ekf = ExtendedKalman(op)
    n = 150
    off = np.zeros((n, 4))
    off[20:30, 1], off[30:40, 1] = 5.0, -5.0
    dec = Decision("chi2", false_alarms_per_hour=0.1, dt_s=0.1, window=5)
    Y, U = simulate_measurements(op, off, np.random.default_rng(3))
    r = ekf.run(Y, U)
    kr = ekf.steady.run(Y - op.x[SIX] * RAD2DEG, u=np.vstack([U[1:] - op.u, np.zeros((1, 4))]))
    # sample k is measured at (k + 1) * 0.1 s
    assert dec.detect(r.normalized, t0_s=0.1).n_alarms == 0
    assert 2.0 <= dec.detect(kr.normalized, t0_s=0.1).first_alarm_s <= 4.0
    # the elevator jammed 2 deg off trim at 10 s, in the same manoeuvre: found at once
    jam = ActuatorFault("elevator", "lock", onset_s=10.0, value=float(op.u[1]) + 2.0)
    Y, U = simulate_measurements(op, off, np.random.default_rng(3), faults=(jam,))
    t = dec.detect(ekf.run(Y, U).normalized, t0_s=0.1).first_alarm_s
    assert 10.0 <= t <= 10.5


def test_chained_substep_jacobians_equal_the_whole_sample_derivative(op):
    """The prediction chains each RK4 substep's Jacobians; differentiating the whole
    sample at once (CasADi, uninterpreted) must give the same Phi and Gamma, and the
    predicted measurement must be the measurement function at the predicted state."""
    import casadi as ca

    from models.f16 import NO_FAULT
    from toolbox.fdi.residuals.ekf import get_ekf_functions

    model, sensors, dt, n_sub = op.model, ("phi", "theta", "psi", "p", "q", "r"), 0.1, 10
    pred, meas = get_ekf_functions(model, sensors, dt, n_sub)
    z = ca.MX.sym("z", model.nz)
    u = ca.MX.sym("u", 4)
    h, zk, flt = dt / n_sub, z, ca.DM(NO_FAULT)
    for _ in range(n_sub):
        k1 = model.plant(zk, u, flt)[0]
        k2 = model.plant(zk + h / 2 * k1, u, flt)[0]
        k3 = model.plant(zk + h / 2 * k2, u, flt)[0]
        k4 = model.plant(zk + h * k3, u, flt)[0]
        zk = zk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    whole = ca.Function("whole", [z, u], [zk, ca.jacobian(zk, z), ca.jacobian(zk, u)])
    rng = np.random.default_rng(11)
    z0 = np.asarray(op.z, float) * (1 + 0.02 * rng.standard_normal(model.nz))
    u0 = np.asarray(op.u, float) + np.array([50.0, 1.0, -0.5, 0.8])
    zc, Phic, Gamc, yc, Hc = (np.asarray(a) for a in pred(z0, u0))
    zw, Phiw, Gamw = (np.asarray(a) for a in whole(z0, u0))
    np.testing.assert_allclose(zc, zw, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Phic, Phiw, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(Gamc, Gamw, rtol=1e-9, atol=1e-11)
    assert np.abs(Phiw - np.eye(model.nz)).max() > 1e-3          # the state really moves
    ym, Hm = (np.asarray(a) for a in meas(zc.ravel(), u0))
    np.testing.assert_allclose(yc, ym, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Hc, Hm, rtol=1e-12, atol=1e-12)


def test_compiled_filter_equals_the_interpreted_one(op):
    off = np.zeros((60, 4))
    off[10:20, 1] = 4.0
    Y, U = simulate_measurements(op, off, np.random.default_rng(4))
    from toolbox.codegen import builds, compiler

    a = ExtendedKalman(op, compiled=False).run(Y, U)
    b = ExtendedKalman(op, compiled=True).run(Y, U)  # the prediction compiled at -O3 (no fast-math)
    if compiler() is not None:                       # the compiled path really ran
        assert builds().get("f16_ekf_predict") == "compiled"
    np.testing.assert_allclose(b.normalized, a.normalized, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.S, a.S, rtol=1e-12, atol=0)


def test_tables_once_plant_jacobian_equals_casadi_differentiation(op):
    """The plant's Jacobians with each table's gradient taken once equal CasADi's own
    differentiation of the model's plant, off trim and off the table breakpoints."""
    import casadi as ca

    from models.f16 import NO_FAULT
    from toolbox.fdi.residuals.ekf import _plant_jacobian_tables_once

    m = op.model
    zs, cs, flt = ca.SX.sym("z", m.nz), ca.SX.sym("c", 4), ca.DM(NO_FAULT)
    fast = ca.Function("fast", [zs, cs], list(_plant_jacobian_tables_once(m, zs, cs, flt)))
    f = m.plant(zs, cs, flt)[0]
    ref = ca.Function("ref", [zs, cs], [f, ca.jacobian(f, zs), ca.jacobian(f, cs)])
    rng = np.random.default_rng(3)
    for _ in range(5):
        z = np.asarray(op.z, float) * (1 + 0.05 * rng.standard_normal(m.nz))
        u = np.asarray(op.u, float) + rng.normal(0, [300.0, 3.0, 3.0, 3.0])
        for a, b in zip(fast(z, u), ref(z, u)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-14)
    assert np.abs(np.asarray(fast(z, u)[1])).max() > 0.1


@pytest.mark.slow
def test_batched_compiled_filter_equals_the_per_run_filter(op):
    """All runs in one compiled call: the innovations of the interpreted per-run filter
    with CasADi's whole-substep differentiation, to rounding; a filter that loses
    itself is flagged."""
    B = 3
    Ys, Us = [], []
    for s in range(B):
        off = np.zeros((80, 4))
        off[10:20, 1] = 2.0 + s
        off[40:50, 2] = -3.0
        Y, U = simulate_measurements(op, off, np.random.default_rng(20 + s))
        Ys.append(Y)
        Us.append(U)
    Y, U = np.stack(Ys), np.stack(Us)
    ref = ExtendedKalman(op, compiled=False, tables_once=False)
    ekf = ExtendedKalman(op, compiled=True)
    w, lost = ekf.run_batch(Y, U)
    assert w.shape == Y.shape and not lost.any()
    for i in range(B):
        r = ref.run(Y[i], U[i])
        np.testing.assert_allclose(w[i], r.normalized, rtol=0, atol=1e-9)
    assert np.abs(w).max() > 0.5                  # real innovations, not zeros
    # without a compiled loop: the step's mapaccum, the same numbers
    w1, lost1 = ref.run_batch(Y[:1, :30], U[:1, :30])
    np.testing.assert_allclose(w1[0], ref.run(Y[0, :30], U[0, :30]).normalized, rtol=0,
                               atol=1e-9)
    assert not lost1.any()
    # an indefinite initial covariance: S is not positive definite at once
    w2, lost2 = ekf.run_batch(Y[:1], U[:1], P0=-1e3 * np.eye(ekf.keep.size))
    assert lost2.all() and not np.all(np.isfinite(w2))
    with pytest.raises(InputError):
        ekf.run_batch(Y[0], U[0])
