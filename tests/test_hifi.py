"""The hi-fi F-16 (NASA TP-1538 tables): data, totals, flap, data limits, trim.

Expected values are formed here from the raw files with the REFERENCE's index rule
(value(i_alpha, i_beta, i_dh) at i_alpha + n_alpha (i_beta + n_beta i_dh)) and its
formulas, independently of models.f16.hifi.
"""
from pathlib import Path

import numpy as np
import pytest

from models.f16 import F16Model, LEF_STATE_NAMES, NO_FAULT, get_model
from models.f16 import hifi
from models.f16.atmosphere import AIR_DATA
from toolbox.errors import InputError

DATA = Path(__file__).resolve().parents[1] / "models" / "f16" / "hifi_data"
D2R = np.pi / 180.0


def raw(stem):
    return np.array((DATA / f"{stem}.dat").read_text().split(), float)


A1, A2, B1, DH1, DH2 = (raw(g) for g in ("ALPHA1", "ALPHA2", "BETA1", "DH1", "DH2"))


def at(stem, alpha, beta=None, el=None):
    """A raw table value at grid nodes (values, not indices), by the file's index rule."""
    grids = [g for g in stem.split("_") if g in ("ALPHA1", "ALPHA2", "BETA1", "DH1", "DH2")]
    gv = {"ALPHA1": A1, "ALPHA2": A2, "BETA1": B1, "DH1": DH1, "DH2": DH2}
    idx, stride = 0, 1
    for g, v in zip(grids, (alpha, beta, el)):
        hits = np.flatnonzero(gv[g] == v)
        assert hits.size == 1, (stem, g, v)
        idx += stride * int(hits[0])
        stride *= gv[g].size
    return raw(stem)[idx]


# ------------------------------------------------------------------ data
def test_tables_ship_with_their_grid_sizes():
    files = sorted(DATA.glob("*.dat"))
    assert len(files) == 49
    assert (DATA / "README.md").is_file()
    assert [A1.size, A2.size, B1.size, DH1.size, DH2.size] == [20, 14, 19, 5, 3]
    assert A1[[0, -1]].tolist() == [-20, 90] and A2[[0, -1]].tolist() == [-20, 45]
    assert B1[[0, -1]].tolist() == [-30, 30]
    assert DH1.tolist() == [-25, -10, 0, 10, 25] and DH2.tolist() == [-25, 0, 25]
    assert set(hifi.TABLE_FILES.values()) | set(hifi.GRID_SIZES) == {f.stem for f in files}
    t = hifi.tables()
    sizes = {"ALPHA1": 20, "ALPHA2": 14, "BETA1": 19, "DH1": 5, "DH2": 3}
    for name, stem in hifi.TABLE_FILES.items():
        shape = tuple(sizes[g] for g in stem.split("_") if g in sizes)
        assert t.raw[name].shape == shape, name
        assert raw(stem).size == np.prod(shape), name
    # the loader's [i_alpha, i_beta, i_dh] equals the file's index rule
    assert t.raw["CX"][3, 7, 1] == raw("CX0120_ALPHA1_BETA1_DH1_201")[3 + 20 * (7 + 19 * 1)]
    assert t.raw["CL"][15, 2, 2] == raw("CL0120_ALPHA1_BETA1_DH2_601")[15 + 20 * (2 + 19 * 2)]
    assert t.raw["CY_a20_lef"][9, 11] == raw("CY0920_ALPHA2_BETA1_404")[9 + 14 * 11]
    assert t.raw["eta_el"][4] == 0.95


# ------------------------------------------------------------------ totals
def expected_totals(a, b, el, ail, rud, lef, p, q, r, vt, xcg, a_lef=None, b_tab=None):
    """The REFERENCE formulas on raw file values at grid nodes (el in DH1 and DH2)."""
    a_lef = a if a_lef is None else a_lef       # the flap tables' alpha (held at 45)
    bt = b if b_tab is None else b_tab          # the tables' beta (held at +-30)
    cbar, span, xcgr = 11.32, 30.0, 0.35
    dlef, dail, drud = 1 - lef / 25, ail / 21.5, rud / 30
    c2v, b2v = cbar / (2 * vt), span / (2 * vt)
    T = lambda stem, *args: at(stem, *args)  # noqa: E731
    cx, cz, cm = (T(f"{c}0120_ALPHA1_BETA1_DH1_{n}", a, bt, el) for c, n in
                  (("CX", 201), ("CZ", 301), ("CM", 101)))
    cx0, cz0, cm0 = (T(f"{c}0120_ALPHA1_BETA1_DH1_{n}", a, bt, 0.0) for c, n in
                     (("CX", 201), ("CZ", 301), ("CM", 101)))
    cn, cl = (T(f"{c}0120_ALPHA1_BETA1_DH2_{n}", a, bt, el) for c, n in (("CN", 501), ("CL", 601)))
    cn0, cl0 = (T(f"{c}0120_ALPHA1_BETA1_DH2_{n}", a, bt, 0.0) for c, n in
                (("CN", 501), ("CL", 601)))
    cy = T("CY0320_ALPHA1_BETA1_401", a, bt)
    lef2 = {c: T(f"{c}0820_ALPHA2_BETA1_{n}", a_lef, bt) for c, n in
            (("CX", 202), ("CZ", 302), ("CM", 102), ("CY", 402), ("CN", 502), ("CL", 602))}
    d1 = lambda stem: T(stem, a)  # noqa: E731
    d2 = lambda stem: T(stem, a_lef)  # noqa: E731
    dcx_lef, dcz_lef, dcm_lef = lef2["CX"] - cx0, lef2["CZ"] - cz0, lef2["CM"] - cm0
    dcy_lef, dcn_lef, dcl_lef = lef2["CY"] - cy, lef2["CN"] - cn0, lef2["CL"] - cl0
    dcy_r30 = T("CY0720_ALPHA1_BETA1_405", a, bt) - cy
    dcn_r30 = T("CN0720_ALPHA1_BETA1_503", a, bt) - cn0
    dcl_r30 = T("CL0720_ALPHA1_BETA1_603", a, bt) - cl0
    dcy_a20 = T("CY0620_ALPHA1_BETA1_403", a, bt) - cy
    dcn_a20 = T("CN0620_ALPHA1_BETA1_504", a, bt) - cn0
    dcl_a20 = T("CL0620_ALPHA1_BETA1_604", a, bt) - cl0
    dcy_a20_lef = T("CY0920_ALPHA2_BETA1_404", a_lef, bt) - lef2["CY"] - dcy_a20
    dcn_a20_lef = T("CN0920_ALPHA2_BETA1_505", a_lef, bt) - lef2["CN"] - dcn_a20
    dcl_a20_lef = T("CL0920_ALPHA2_BETA1_605", a_lef, bt) - lef2["CL"] - dcl_a20
    eta = T("ETA_DH1_brett", el)
    cxt = cx + dcx_lef * dlef + c2v * (d1("CX1120_ALPHA1_204") + d2("CX1420_ALPHA2_205") * dlef) * q
    czt = cz + dcz_lef * dlef + c2v * (d1("CZ1120_ALPHA1_304") + d2("CZ1420_ALPHA2_305") * dlef) * q
    cmt = (cm * eta + czt * (xcgr - xcg) + dcm_lef * dlef
           + c2v * (d1("CM1120_ALPHA1_104") + d2("CM1420_ALPHA2_105") * dlef) * q
           + d1("CM9999_ALPHA1_brett"))
    cyt = (cy + dcy_lef * dlef + (dcy_a20 + dcy_a20_lef * dlef) * dail + dcy_r30 * drud
           + b2v * ((d1("CY1320_ALPHA1_406") + d2("CY1620_ALPHA2_407") * dlef) * r
                    + (d1("CY1220_ALPHA1_408") + d2("CY1520_ALPHA2_409") * dlef) * p))
    cnt = (cn + dcn_lef * dlef - cyt * (xcgr - xcg) * cbar / span
           + (dcn_a20 + dcn_a20_lef * dlef) * dail + dcn_r30 * drud
           + b2v * ((d1("CN1320_ALPHA1_506") + d2("CN1620_ALPHA2_507") * dlef) * r
                    + (d1("CN1220_ALPHA1_508") + d2("CN1520_ALPHA2_509") * dlef) * p)
           + d1("CN9999_ALPHA1_brett") * bt)
    clt = (cl + dcl_lef * dlef + (dcl_a20 + dcl_a20_lef * dlef) * dail + dcl_r30 * drud
           + b2v * ((d1("CL1320_ALPHA1_606") + d2("CL1620_ALPHA2_607") * dlef) * r
                    + (d1("CL1220_ALPHA1_608") + d2("CL1520_ALPHA2_609") * dlef) * p)
           + d1("CL9999_ALPHA1_brett") * bt)
    return np.array([cxt, cyt, czt, clt, cmt, cnt])


POINTS = [  # alpha, beta, el, ail, rud, lef, p, q, r, vt, xcg
    (10.0, -4.0, 25.0, 7.0, -12.0, 10.0, 0.3, -0.2, 0.1, 400.0, 0.30),
    (-5.0, 20.0, 0.0, -21.5, 30.0, 0.0, -0.5, 0.4, -0.3, 650.0, 0.25),
    (35.0, 0.0, -25.0, 3.0, 5.0, 25.0, 0.05, 0.1, 0.2, 250.0, 0.35),
    (45.0, 30.0, 0.0, 10.0, -30.0, 17.5, 1.0, -1.0, 0.5, 300.0, 0.40),
]


@pytest.mark.parametrize("point", POINTS)
def test_totals_equal_the_reference_sums_of_the_raw_tables(point):
    got = np.asarray(hifi.coefficient_function()(*point)).ravel()
    np.testing.assert_allclose(got, expected_totals(*point), rtol=1e-12, atol=1e-14)


def test_totals_are_held_at_the_table_edges():
    f = hifi.coefficient_function()
    a, b, el, ail, rud, lef, p, q, r, vt, xcg = 60.0, 15.0, 25.0, 4.0, 6.0, 5.0, 0.1, 0.2, 0.3, 400.0, 0.3
    # beyond 45 deg the flap tables hold their 45 deg values; the ALPHA1 tables interpolate
    np.testing.assert_allclose(np.asarray(f(a, b, el, ail, rud, lef, p, q, r, vt, xcg)).ravel(),
                               expected_totals(a, b, el, ail, rud, lef, p, q, r, vt, xcg,
                                               a_lef=45.0), rtol=1e-12, atol=1e-14)
    # alpha above 90, beta beyond 30, elevator beyond 25: the edge values (no extrapolation)
    edge = np.asarray(f(90.0, 30.0, 25.0, ail, rud, lef, p, q, r, vt, xcg)).ravel()
    beyond = np.asarray(f(97.0, 41.0, 28.0, ail, rud, lef, p, q, r, vt, xcg)).ravel()
    np.testing.assert_array_equal(beyond, edge)
    low = np.asarray(f(-20.0, -30.0, -25.0, ail, rud, lef, p, q, r, vt, xcg)).ravel()
    np.testing.assert_array_equal(np.asarray(f(-26.0, -33.0, -30.0, ail, rud, lef, p, q, r,
                                               vt, xcg)).ravel(), low)


def test_elevator_between_dh2_nodes_is_linear():
    # el = -10 deg is a DH1 node but lies between the DH2 nodes -25 and 0 (weights 0.4, 0.6)
    f = hifi.coefficient_function()
    a, b = 20.0, -10.0
    cl = np.asarray(f(a, b, -10.0, 0, 0, 25.0, 0, 0, 0, 500.0, 0.35)).ravel()[3]
    stem = "CL0120_ALPHA1_BETA1_DH2_601"
    want = 0.4 * at(stem, a, b, -25.0) + 0.6 * at(stem, a, b, 0.0) + at("CL9999_ALPHA1_brett", a) * b
    assert cl == pytest.approx(want, abs=1e-14)


# ------------------------------------------------------------------ the model
@pytest.fixture(scope="module")
def hifi_model():
    return get_model(aero="hifi")


def _level_state(alpha_deg=4.0, vt=500.0, alt=15000.0):
    x = np.zeros(12)
    x[2], x[6] = alt, vt
    x[4] = x[7] = alpha_deg * D2R
    return x


def test_model_layout_and_steady_flap_law(hifi_model):
    m = hifi_model
    assert m.nx == 12 and m.nz == 12 + 4 + 2
    assert m.plant_state_names[-2:] == LEF_STATE_NAMES == ("lef_lag", "lef")
    assert m.plant_state_names[m.lef_index] == "lef"
    assert m.plant.name_in() == ["z", "cmd", "fault"]
    assert m.plant.name_out() == ["zdot", "y", "surfaces"]
    assert m.dynamics.name_in() == ["x", "u"] and m.dynamics.size_out(1) == (18, 1)
    assert m.alpha_range_deg == (-20.0, 45.0) and m.beta_range_deg == (-30.0, 30.0)
    assert F16Model().alpha_range_deg == (-10.0, 45.0)
    x = _level_state(6.0)
    _, qbar, ps, _ = (float(v) for v in AIR_DATA(500.0, 15000.0))
    assert m.lef_deg(x) == pytest.approx(1.38 * 6.0 - 9.05 * qbar / ps + 1.45, abs=1e-12)
    assert m.lef_deg(_level_state(30.0)) == 25.0           # clipped to the travel
    assert m.lef_deg(_level_state(-5.0)) == 0.0
    # the bare dynamics use the steady law
    u = np.array([2000.0, -2.0, 1.0, -1.0])
    np.testing.assert_array_equal(m.xdot(x, u),
                                  np.asarray(m.dynamics_lef(x, u, m.lef_deg(x))[0]).ravel())
    with pytest.raises(InputError, match="lo-fi"):
        F16Model().lef_deg(x)
    with pytest.raises(InputError, match="hi-fi"):
        F16Model(lef="hold")
    with pytest.raises(InputError, match="aerodynamic model"):
        F16Model(aero="mid")


def test_flap_states_dynamic_and_hold(hifi_model):
    m = hifi_model
    hold = get_model(aero="hifi", lef="hold")
    x = _level_state(8.0)
    u = np.array([3000.0, -3.0, 0.0, 0.0])
    z = m.plant_state(x, u)
    assert z[m.lef_index - 1] == pytest.approx(8.0) and z[m.lef_index] == m.lef_deg(x)
    zdot = np.asarray(m.plant(z, u, NO_FAULT)[0]).ravel()
    assert np.all(zdot[-2:] == 0.0)  # the flap law is in equilibrium at plant_state
    np.testing.assert_allclose(zdot[:12], m.xdot(x, u), rtol=1e-14, atol=1e-14)
    # an alpha step: the lag state follows at 7.25/s, the flap is rate limited at 25 deg/s
    z2 = z.copy()
    z2[7] += 4.0 * D2R
    zdot2 = np.asarray(m.plant(z2, u, NO_FAULT)[0]).ravel()
    assert zdot2[m.lef_index - 1] == pytest.approx(7.25 * 4.0)
    assert zdot2[m.lef_index] == pytest.approx(25.0)  # 1.38*2*4 / 0.136 > 25 deg/s
    zh = np.asarray(hold.plant(z2, u, NO_FAULT)[0]).ravel()
    assert np.all(zh[-2:] == 0.0)
    np.testing.assert_allclose(zh[:16], zdot2[:16], rtol=1e-14, atol=1e-14)


def test_data_limits_name_the_variable_and_limit(hifi_model):
    m = hifi_model
    x = _level_state(4.0)
    u = np.array([2000.0, -2.0, 0.0, 0.0])
    assert m.envelope_violation(x, u) is None
    assert np.all(np.asarray(m.data_limits(x, u)) < 0)
    traj = np.vstack([x, _level_state(47.0), _level_state(95.0)])
    msg = m.envelope_violation(traj)
    assert "alpha" in msg and "45 deg" in msg and "sample 1" in msg and "flap" in msg
    xb = x.copy()
    xb[8] = -31.0 * D2R
    with pytest.raises(InputError, match="beta = -31 deg is below -30 deg"):
        m.check_envelope(xb)
    assert "elevator" in m.envelope_violation(x, [2000.0, 26.0, 0.0, 0.0])
    # a plant state z is accepted (its first nx entries)
    assert m.envelope_violation(np.r_[x, np.zeros(6)]) is None
    assert dict(zip(m.data_limit_names, np.asarray(m.data_limits(x, u)).ravel()))[
        "alpha above 45 deg"] == pytest.approx(-41.0)


# ------------------------------------------------------------------ trim, simulate, CLI
@pytest.fixture(scope="module")
def hifi_trim(hifi_model):
    from toolbox.flight.trim import trim

    return trim(500.0, 15000.0, model=hifi_model)  # xcg 0.30 (the default parameters)


def test_hifi_wings_level_trim_balances_the_data(hifi_model, hifi_trim):
    m, op = hifi_model, hifi_trim
    assert m.params.xcg == 0.30
    x, u = op
    xdot = m.xdot(x, u)
    assert op.xdot_norm < 1e-8
    assert np.max(np.abs(xdot[3:12])) < 1e-8 and abs(xdot[2]) < 1e-8
    s = op.summary()
    # the flap at its steady law
    _, qbar, ps, _ = (float(v) for v in AIR_DATA(500.0, 15000.0))
    alpha_deg, beta_deg = x[7] / D2R, x[8] / D2R
    assert s["lef_deg"] == pytest.approx(1.38 * alpha_deg - 9.05 * qbar / ps + 1.45, abs=1e-12)
    # no rates, wings level; the data's asymmetry at beta = 0 needs a small sideslip
    assert np.all(x[9:12] == pytest.approx(0.0, abs=1e-12)) and abs(x[3]) < 1e-9
    assert 1e-4 < abs(beta_deg) < 2.0 and abs(s["aileron_deg"]) < 5 and abs(s["rudder_deg"]) < 5
    assert 0.0 < alpha_deg < 10.0 and 1000.0 < s["thrust_lbf"] < 5000.0
    assert -10.0 < s["elevator_deg"] < 5.0
    # weight carried: body-axis Z aerodynamic force balances the weight's component,
    # recomputed from the tables with the trimmed angles, surfaces and flap
    f = hifi.coefficient_function()
    cx, cy, cz, cl, cm, cn = (float(v) for v in f(alpha_deg, beta_deg, u[1], u[2], u[3],
                                                   s["lef_deg"], 0, 0, 0, 500.0, 0.30))
    weight = m.params.mass_slug * m.params.g_fps2
    theta = x[4]
    assert qbar * 300.0 * cz == pytest.approx(-weight * np.cos(theta), rel=1e-9)
    assert qbar * 300.0 * cx + u[0] == pytest.approx(weight * np.sin(theta), rel=1e-7)
    assert cy == pytest.approx(0.0, abs=1e-12)
    assert cl == pytest.approx(0.0, abs=1e-12) and cm == pytest.approx(0.0, abs=1e-12)
    assert cn == pytest.approx(0.0, abs=1e-12)
    assert s["nz_g"] == pytest.approx(np.cos(theta), abs=1e-9)
    # the plant (dynamic flap) is in equilibrium at the trim's plant state
    zdot = np.asarray(m.plant(op.z, u, NO_FAULT)[0]).ravel()
    assert np.max(np.abs(zdot[3:])) < 1e-8


def test_lofi_trim_reports_no_flap():
    from toolbox.flight.trim import trim

    s = trim(500.0, 15000.0).summary()
    assert s["lef_deg"] is None
    assert s["thrust_lbf"] == pytest.approx(2120.6214, abs=5e-4)


def test_hifi_simulation_holds_trim_and_stops_outside_the_data(hifi_model, hifi_trim):
    import dataclasses

    from toolbox.flight.simulate import Simulator, simulate

    sim = Simulator(hifi_model, compiled=False)
    res = simulate(hifi_trim, 2.0, 0.01, simulator=sim)
    np.testing.assert_allclose(res.z[-1, 2:], res.z[0, 2:], atol=1e-7)  # all but npos, epos
    df = res.to_pandas()
    assert df["lef_deg"].iloc[-1] == pytest.approx(hifi_trim.lef_deg, abs=1e-9)
    x = hifi_trim.x.copy()
    x[7] = x[4] = 50.0 * D2R
    with pytest.raises(InputError, match=r"alpha = 50 deg at t = 0 s is above 45 deg"):
        simulate(dataclasses.replace(hifi_trim, x=x), 0.1, 0.01, simulator=sim)


def test_cli_aero_hifi(capsys):
    import json

    from toolbox.cli import main

    assert main(["trim", "--aero", "hifi", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["aero"] == "hifi" and d["xdot_norm"] < 1e-8
    assert d["beta_deg"] != 0.0 and d["lef_deg"] > 0.0
    assert main(["linearize", "--aero", "hifi", "--with-actuators", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["states"][-2:] == ["lef_lag", "lef"] and len(d["state_units"]) == 18
    assert main(["trim", "--lef", "hold"]) == 2
    assert "--aero hifi" in capsys.readouterr().err


def test_combined_lookup_equals_the_tables_on_their_own_grids():
    """All tables resampled onto one (ALPHA1, BETA1, DH1) grid interpolate exactly as the
    seven look-ups on their own grids, inside the data and where the edges are held."""
    import numpy as np

    from models.f16.hifi import tables

    T = tables()
    rng = np.random.default_rng(7)
    pts = np.c_[rng.uniform(-25, 95, 60), rng.uniform(-35, 35, 60), rng.uniform(-30, 30, 60)]
    pts = np.vstack([pts, [[45.0, 0.0, 0.0], [47.5, 2.0, -10.0], [90.0, 30.0, 25.0]]])
    for a, b, e in pts:
        one, seven = T.lookup(a, b, e), T.lookup_separately(a, b, e)
        for name in T.combined_names:
            assert abs(float(one[name]) - float(seven[name])) < 1e-12, (name, a, b, e)
