"""Fault-decoupling parity residuals, checked by construction on the linear model."""
import numpy as np
import pytest

from toolbox.errors import InputError
from toolbox.fdi.residuals.decoupling import design_bank

SEVEN = ("phi", "theta", "psi", "p", "q", "r", "alpha")


@pytest.fixture(scope="module")
def sys():
    from toolbox.flight.linearize import linearize
    from toolbox.flight.trim import trim

    return linearize(trim(500.0, 15000.0), with_actuators=True)


def simulate(bank, F, U, x0):
    """The bank's own discrete linear model, no noise."""
    x, Y = x0.copy(), []
    for k in range(F.shape[0]):
        Y.append(bank.C @ x + bank.Du @ U[k] + bank.Df @ F[k])
        x = bank.Ad @ x + bank.Bd @ U[k] + bank.Bfd @ F[k]
    return np.array(Y)


def test_blind_residual_does_not_move_under_its_fault_and_moves_under_the_others(sys):
    bank = design_bank(sys, SEVEN)
    st = bank.structure()
    assert (np.diag(st.values) == 0).all() and (st.values.sum() == 12)   # one blind per row
    rng = np.random.default_rng(4)
    n = 120
    U = rng.standard_normal((n, 4)) * np.array([50.0, 1.0, 1.0, 1.0])   # known manoeuvre
    x0 = rng.standard_normal(bank.Ad.shape[0]) * 0.01                   # off trim
    scale = np.array([200.0, 1.0, 1.0, 1.0])                            # lbf, deg
    peak = {}
    for j, f in enumerate(bank.faults):
        F = np.zeros((n, 4))
        F[40:, j] = scale[j] * (1.0 + np.sin(0.3 * np.arange(n - 40)))   # any shape
        R = bank.residuals(simulate(bank, F, U, x0), U)
        peak[f] = {name: float(np.nanmax(np.abs(v))) for name, v in R.items()}
    ref = max(max(d.values()) for d in peak.values())
    for f in bank.faults:
        assert peak[f][f"blind_{f}"] < 1e-9 * ref, f
        for g in bank.faults:
            if g != f:
                assert peak[f][f"blind_{g}"] > 1e4 * peak[f][f"blind_{f}"], (f, g)
    # the alarm pattern isolates by design
    for f in bank.faults:
        assert bank.isolate({r.name: r.name != f"blind_{f}" for r in bank.bank}) == [f]


def test_six_outputs_thrust_and_elevator_separate_only_weakly(sys):
    bank = design_bank(sys)
    g = bank.relative_gain()
    # what the rank analysis says: each keeps a sliver of the other at best
    assert g.loc["blind_thrust", "elevator"] < 1e-2 and g.loc["blind_elevator", "thrust"] < 1e-2
    assert g.loc["blind_thrust", "aileron"] > 1e-1
    assert g.loc["blind_aileron", "aileron"] < 1e-12


def test_whitened_residuals_have_unit_covariance_under_noise(sys):
    from toolbox.fdi.residuals.plant import FDIPlant, NoiseModel
    from toolbox.flight.trim import trim

    op = trim(500.0, 15000.0)
    plant = FDIPlant(op, duration_s=60.0)
    # the plant calibrates its noise over its own 60 s run: hand the bank the same std
    bank = design_bank(sys, window=3, noise=NoiseModel(surface_std_deg=plant.surface_std_deg))
    Ys = plant.measurements([np.random.default_rng(s) for s in range(4)], [()] * 4) - plant.nominal
    for name in [r.name for r in bank.bank]:
        v = np.vstack([bank.residuals(Y)[name][bank.s:] for Y in Ys])
        c = np.cov(v.T)
        assert np.abs(np.diag(c) - 1).max() < 0.2, name      # 4 x 597 correlated samples
        assert np.abs(c - np.diag(np.diag(c))).max() < 0.2, name
        # the windowed statistic with the overlap of the parity windows is chi-square(dof)
        r = next(b for b in bank.bank if b.name == name)
        dof = bank.window_dof(r, 5)
        I = np.concatenate([bank.window_statistics(Y, window=5)[name] for Y in Ys])
        I = I[np.isfinite(I)]
        assert dof < 5 * r.dim                                  # windows share samples
        assert abs(I.mean() / dof - 1) < 0.05 and abs(I.var() / (2 * dof) - 1) < 0.3, name


def test_bad_input(sys):
    with pytest.raises(InputError, match="unknown fault"):
        design_bank(sys, blind_sets=[("flap",)])
    with pytest.raises(InputError, match="lengthen"):
        design_bank(sys, window=0)
    bank = design_bank(sys, window=2)
    with pytest.raises(InputError):
        bank.residuals(np.zeros((10, 5)))


def test_bank_isolates_jams_on_the_nonlinear_plant(sys):
    """With alpha measured the bank names each surface jammed 2 deg off trim from the
    pattern right after the first alarm, and stays quiet without a fault."""
    from models.f16.parameters import RAD2DEG
    from toolbox.fdi.residuals.ekf import simulate_measurements
    from toolbox.fdi.thesis.faults import ActuatorFault
    from toolbox.flight.trim import trim

    op = trim(500.0, 15000.0)
    bank = design_bank(sys, SEVEN)
    yref = op.x[[3, 4, 5, 9, 10, 11, 7]] * RAD2DEG
    n = 100
    for f in (None, "elevator", "aileron", "rudder"):
        faults = () if f is None else (ActuatorFault(f, "lock", 5.0, float(op.u[["thrust", "elevator", "aileron", "rudder"].index(f)]) + 2.0),)
        Y, U = simulate_measurements(op, np.zeros((n, 4)), np.random.default_rng(1), sensors=SEVEN,
                                     faults=faults)
        d = bank.diagnose(Y - yref, U - op.u)
        if f is None:
            assert not np.isfinite(d["first_alarm_s"])
        else:
            assert 5.0 <= d["first_alarm_s"] <= 5.5 and d["candidates"] == [f], (f, d)


def test_bank_schedule_over_the_envelope():
    from toolbox.fdi.residuals.decoupling import BankSchedule

    sched = BankSchedule([400.0, 700.0], [5000.0, 25000.0], SEVEN)
    pts = sched.points
    assert pts["trimmed"].all() and pts["isolating"].all()
    assert (pts["min_relative_gain"] > 1e-2).all()
    bank, op = sched.bank_at(450.0, 9000.0)
    assert (op.condition.vt_fps, op.condition.alt_ft) == (400.0, 5000.0)
    assert bank.structure().values.trace() == 0
    # six outputs: thrust and elevator keep well under 1 % of each other's effect anywhere
    six = BankSchedule([400.0, 700.0], [15000.0])
    assert (six.points["min_relative_gain"] < 1e-3).all()
