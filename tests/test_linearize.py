import control as ct
import numpy as np
import pytest

from toolbox.errors import InputError
from toolbox.flight.linearize import lateral, linearize, longitudinal, modes
from toolbox.flight.trim import trim


@pytest.fixture(scope="module")
def op():
    return trim(500.0, 15000.0)


def _central_differences(model, x, u):
    def f(xx, uu):
        xd, y = model.dynamics(xx, uu)
        return np.r_[np.asarray(xd).ravel(), np.asarray(y).ravel()]

    cols_x, cols_u = [], []
    for i in range(x.size):
        h = 1e-6 * max(1.0, abs(x[i]))
        e = np.zeros_like(x)
        e[i] = h
        cols_x.append((f(x + e, u) - f(x - e, u)) / (2 * h))
    for j in range(u.size):
        h = 1e-6 * max(1.0, abs(u[j]))
        e = np.zeros_like(u)
        e[j] = h
        cols_u.append((f(x, u + e) - f(x, u - e)) / (2 * h))
    return np.array(cols_x).T, np.array(cols_u).T


@pytest.mark.parametrize("point", ["trim", "off-trim"])
def test_jacobians_equal_central_differences(op, point):
    x, u = op
    if point == "off-trim":  # away from table breakpoints and from equilibrium
        x = x + np.array([0, 0, 120.0, 0.07, 0.03, 0.2, 13.0, 0.021, 0.013, 0.05, -0.02, 0.03])
        u = u + np.array([300.0, 1.3, 2.1, -1.7])
    sys = linearize(x=x, u=u, model=op.model)
    JX, JU = _central_differences(op.model, np.asarray(x, float), np.asarray(u, float))
    nx = op.model.nx
    for exact, fd in ((sys.A, JX[:nx]), (sys.C, JX[nx:]), (sys.B, JU[:nx]), (sys.D, JU[nx:])):
        scale = np.maximum(np.abs(exact), 1e-3 * np.abs(exact).max())
        assert np.max(np.abs(exact - fd) / scale) < 1e-6


def test_named_statespace_and_subsystems(op):
    sys = linearize(op)
    assert isinstance(sys, ct.StateSpace)
    assert sys.state_labels[:3] == ["npos", "epos", "alt"] and sys.nstates == 12
    assert sys.input_labels == ["thrust", "elevator", "aileron", "rudder"]
    assert sys.noutputs == 18 and "nz" in sys.output_labels
    lon, lat = longitudinal(sys), lateral(sys)
    assert lon.state_labels == ["vt", "alpha", "theta", "q"]
    assert lon.input_labels == ["thrust", "elevator"]
    assert lat.state_labels == ["beta", "phi", "p", "r"]
    assert lat.input_labels == ["aileron", "rudder"]
    # lo-fi model: at wings-level trim the axes couple only through the engine's
    # angular momentum (q_dot = ... - hx r / Jy)
    li = [sys.state_labels.index(s) for s in lat.state_labels]
    lo = [sys.state_labels.index(s) for s in lon.state_labels]
    cross = sys.A[np.ix_(lo, li)].copy()
    assert cross[3, 3] == pytest.approx(-160.0 / 55814.0, rel=1e-12)
    cross[3, 3] = 0.0
    assert np.abs(cross).max() < 1e-12


def test_modes_are_plausible(op):
    m = modes(linearize(op))
    sp, ph = m.loc["short period"], m.loc["phugoid"]
    assert sp["real"] < 0 and 0.2 < sp["zeta"] < 1.0 and sp["wn_rad_s"] > 1.0
    assert 0 < ph["zeta"] < 0.2 and ph["wn_rad_s"] < 0.2  # lightly damped, slow
    assert m.loc["roll", "real"] < -1.0            # fast, stable roll subsidence
    assert abs(m.loc["spiral", "real"]) < 0.1       # slow spiral
    assert m.loc["dutch roll", "wn_rad_s"] > 1.0


def test_actuator_augmented_linearisation(op):
    sa = linearize(op, with_actuators=True)
    assert sa.nstates == 16 and sa.input_labels[1] == "elevator_cmd"
    i = sa.state_labels.index("elevator_pos")
    assert sa.A[i, i] == pytest.approx(-20.2) and sa.B[i, 1] == pytest.approx(20.2)
    # the aircraft sees the actuator position, not the command
    assert np.abs(sa.B[:12]).max() == 0.0


def test_linearize_errors(op):
    with pytest.raises(InputError):
        linearize()
    with pytest.raises(InputError, match="entries"):
        linearize(x=np.zeros(5), u=np.zeros(4), model=op.model)


def test_modes_come_from_the_full_model():
    # in a steep turn the axes couple: the table must hold the full model's eigenvalues
    op = trim(500.0, 15000.0, turn_rate_dps=10.0)
    sys = linearize(op)
    m = modes(sys)
    keep = [i for i, s in enumerate(sys.state_labels) if s not in ("npos", "epos", "psi")]
    eig = np.linalg.eigvals(sys.A[np.ix_(keep, keep)])
    upper = np.sort_complex(eig[eig.imag >= -1e-9])
    table = np.sort_complex(m["real"].to_numpy() + 1j * m["imag"].to_numpy())
    np.testing.assert_allclose(table, upper, atol=1e-9)
    assert m.index.is_unique
