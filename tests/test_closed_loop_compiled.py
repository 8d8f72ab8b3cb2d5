"""The compiled closed loop (C step + C loop over steps and runs) against CasADi's own
evaluation of the same step, and the compiled step loop's contract."""
import casadi as ca
import numpy as np
import pytest

from toolbox.codegen import compile_step_loop, compiler
from toolbox.flight.closed_loop import ClosedLoopSimulator, N_REC
from toolbox.flight.failures import ActuatorFailure
from toolbox.flight.manoeuvres import Manoeuvre
from toolbox.flight.range import RangeConfig, prepare
from toolbox.flight.turbulence import Turbulence

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")


def _inputs(aero, runs=3, duration_s=1.5):
    """Runs of a short, busy scenario: a pitch doublet, a runaway that ends, moderate
    turbulence, the default uncertainty (so every branch of the step is exercised)."""
    cfg = RangeConfig(duration_s=duration_s, aero=aero, design_aero="lofi",
                      turbulence=Turbulence("moderate"),
                      manoeuvres=(Manoeuvre("doublet", start_s=0.2, command="nz_g",
                                            amplitude=1.0, width_s=0.4),),
                      actuator_failures=(ActuatorFailure("runaway", ("aileron",), onset_s=0.5,
                                                         duration_s=0.4),))
    prep = prepare(cfg)
    parts = [prep.run_inputs(0, i) for i in range(runs)]
    return prep, [np.stack([p[k] for p in parts]) for k in range(3)]


def _close(a, b, rtol=1e-10):
    scale = np.maximum(np.abs(b), 1.0)
    return float(np.max(np.abs(a - b) / scale)) <= rtol


@needs_cc
@pytest.mark.parametrize("aero", ["hifi", "lofi"])
def test_compiled_loop_flies_the_same_trajectory_as_casadi(aero):
    prep, (X0, U, P) = _inputs(aero)
    sim = prep.sim
    assert sim.compiled
    ref = ClosedLoopSimulator(sim.model, sim.dt_s, compiled=False)   # CasADi's VM
    assert not ref.compiled
    X, R = sim.run_batch(X0, U, P, full=True)
    Xr, Rr = ref.run_batch(X0, U, P, full=True)
    assert X.shape == Xr.shape == (3, U.shape[1] + 1, sim.nx_total)
    assert R.shape == Rr.shape == (3, U.shape[1], N_REC)
    assert _close(X, Xr) and _close(R, Rr)
    # the runs really differ (turbulence, uncertainty) and really move (the doublet)
    assert np.ptp(R[:, -1, 2]) > 1e-3 and np.ptp(R[0, :, 14]) > 0.3
    # light records are the full record's alpha, beta, vt, alt
    XL, RL = sim.run_batch(X0, U, P)
    np.testing.assert_array_equal(XL, X)
    np.testing.assert_array_equal(RL, R[:, :, [7, 8, 6, 2]])


@needs_cc
def test_single_runs_chunks_and_last_states_agree_with_the_batch():
    prep, (X0, U, P) = _inputs("hifi", runs=2)
    sim = prep.sim
    assert sim.compiled                      # a compiler exists: the C loop, not the fallback
    X, R = sim.run_batch(X0, U, P, full=True)
    seen = []
    Xs, Rs = sim.run(X0[1], U[1], P[1], full=True, check=lambda k, rows: seen.append((k, len(rows))))
    np.testing.assert_array_equal(Xs, X[1])
    np.testing.assert_array_equal(Rs, R[1])
    n = U.shape[1]
    assert [k for k, _ in seen] == list(range(0, n, 50)) and sum(m for _, m in seen) == n
    Xl, Rl = sim.run_batch(X0, U, P, full=True, keep_states=False)
    np.testing.assert_array_equal(Xl, X[:, -1])
    np.testing.assert_array_equal(Rl, R)
    # the interpreted path keeps the same contract
    ref = ClosedLoopSimulator(sim.model, sim.dt_s, compiled=False)
    Xi, _ = ref.run_batch(X0[:1], U[:1, :60], P[:1], keep_states=False)
    assert Xi.shape == (1, sim.nx_total) and _close(Xi, X[:1, 60])


@needs_cc
def test_step_loop_min_max_match_c99_including_nan_and_checks_shapes():
    X, U, P = ca.SX.sym("X", 2), ca.SX.sym("U", 2), ca.SX.sym("P", 1)
    step = ca.Function("fc_test_minmax", [X, U, P],
                       [ca.fmax(X, U), ca.vertcat(ca.fmin(X, U), X[0] * P)])
    loop = compile_step_loop([step], "fc_test_minmax")["fc_test_minmax"]
    nan = np.nan
    pairs = np.array([[1.0, 2.0], [2.0, 1.0], [nan, 1.0], [1.0, nan], [nan, nan],
                      [-3.0, -3.0], [-np.inf, 4.0]])
    for x, u in pairs:
        Xo, Ro = loop(np.array([[x, u]]), np.array([[[u, x]]]), np.array([[2.0]]))
        np.testing.assert_array_equal(Xo[0, 1], np.fmax([x, u], [u, x]))
        np.testing.assert_array_equal(Ro[0, 0, :2], np.fmin([x, u], [u, x]))
    # two steps feed the state forward; several runs keep their own parameters
    Xo, Ro = loop(np.array([[1.0, 5.0], [7.0, 0.0]]), np.zeros((2, 2, 2)),
                  np.array([[2.0], [3.0]]))
    np.testing.assert_array_equal(Xo[:, -1], [[1.0, 5.0], [7.0, 0.0]])
    np.testing.assert_array_equal(Ro[:, :, 2], [[2.0, 2.0], [21.0, 21.0]])
    # only some record entries, in the order asked
    Xs, Rs = loop(np.array([[1.0, 5.0], [7.0, 0.0]]), np.zeros((2, 2, 2)),
                  np.array([[2.0], [3.0]]), records=[2, 0])
    np.testing.assert_array_equal(Rs, Ro[:, :, [2, 0]])
    with pytest.raises(ValueError, match="records"):
        loop(np.zeros((1, 2)), np.zeros((1, 2, 2)), np.zeros((1, 1)), records=[3])
    with pytest.raises(ValueError, match="do not match"):
        loop(np.zeros((1, 3)), np.zeros((1, 2, 2)), np.zeros((1, 1)))
    with pytest.raises(ValueError, match="output array"):
        loop(np.zeros((1, 2)), np.zeros((1, 2, 2)), np.zeros((1, 1)),
             out=(np.zeros((1, 2, 2)), np.zeros((1, 2, 3))))
    bad = ca.Function("fc_bad", [X, U], [X, U])
    with pytest.raises(ValueError, match="step loop"):
        compile_step_loop([bad], "fc_bad")


@needs_cc
def test_step_loop_table_lookups_equal_casadis_to_the_bit():
    """The loop's own look-up (fc_interpn) against CasADi's own interpolants:
    1-3 dimensions, several outputs, every lookup mode, points on nodes, between them
    and beyond the grids (CasADi extrapolates linearly from the end cells)."""
    rng = np.random.default_rng(3)
    g1 = np.array([-20.0, -5.0, 0.0, 10.0, 45.0])
    g2 = np.array([-30.0, -10.0, -2.0, 0.0, 2.0, 10.0, 30.0])
    g3 = np.array([-25.0, 0.0, 25.0])
    eq = np.linspace(-10.0, 30.0, 9)                      # equidistant, for "exact"
    X, U, P = ca.SX.sym("X", 3), ca.SX.sym("U", 1), ca.SX.sym("P", 1)
    outs = []
    for mode in ("linear", "binary"):
        t3 = ca.interpolant(f"t3_{mode}", "linear", [g1, g2, g3],
                            rng.normal(size=4 * g1.size * g2.size * g3.size),
                            {"lookup_mode": [mode] * 3})
        t2 = ca.interpolant(f"t2_{mode}", "linear", [g1, g2],
                            rng.normal(size=3 * g1.size * g2.size), {"lookup_mode": [mode] * 2})
        outs += [t3(X), t2(X[:2])]
    t1 = ca.interpolant("t1_exact", "linear", [eq], rng.normal(size=2 * eq.size),
                        {"lookup_mode": ["exact"]})
    outs.append(t1(X[0]))
    rec = ca.vertcat(*outs)
    step = ca.Function("fc_test_tables", [X, U, P], [X, rec])
    loop = compile_step_loop([step], "fc_test_tables")["fc_test_tables"]
    pts = np.column_stack([rng.uniform(-40, 60, 200), rng.uniform(-40, 40, 200),
                           rng.uniform(-35, 35, 200)])
    pts[:20] = np.column_stack([rng.choice(g1, 20), rng.choice(g2, 20), rng.choice(g3, 20)])
    pts[20:25, 0] = eq[:5]
    _, R = loop(pts, np.zeros((len(pts), 1, 1)), np.zeros((len(pts), 1)), False)
    expected = np.array([np.asarray(step(p, 0, 0)[1]).ravel() for p in pts])
    np.testing.assert_array_equal(R[:, 0], expected)
    # and the look-ups did go through the written-out version
    from toolbox.codegen import _generate, _route_lookups

    src = _route_lookups(_generate("fc_test_tables", [step]).decode())
    assert src.count("fc_interpn(res[") == 5 and "casadi_interpn(res[" not in src


@needs_cc
def test_a_compiler_refusing_the_tuning_flags_gets_plain_O2(monkeypatch, tmp_path):
    import toolbox.codegen as cg

    monkeypatch.setenv("FAULTCAST_CACHE", str(tmp_path))
    monkeypatch.setattr(cg, "LOOP_FLAGS", ("-fno-such-flag-at-all", "-fPIC", "-shared"))
    X, U, P = ca.SX.sym("X", 1), ca.SX.sym("U", 1), ca.SX.sym("P", 1)
    step = ca.Function("fc_test_plain", [X, U, P], [X + U * P, 2 * X])
    loop = cg.compile_step_loop([step], "fc_test_plain")["fc_test_plain"]
    Xo, Ro = loop(np.array([[1.0]]), np.array([[[1.0], [2.0]]]), np.array([[3.0]]))
    np.testing.assert_array_equal(Xo[0, :, 0], [1.0, 4.0, 10.0])
    np.testing.assert_array_equal(Ro[0, :, 0], [2.0, 8.0])
