"""The F-16 model against the reference figures of Stevens & Lewis, "Aircraft Control and
Simulation" (tests/data/f16_reference.md)."""
import numpy as np
import pytest

from models.f16 import F16Model, F16Parameters, aero, tables
from models.f16.atmosphere import AIR_DATA
from toolbox.errors import InputError

# Stevens & Lewis Table 3.5-2: their state order [vt, alpha, beta, phi, theta, psi, p, q, r,
# pn, pe, h, pow]; ours is nlplant's [pn, pe, h, phi, theta, psi, vt, alpha, beta, p, q, r, pow]
SL_TO_OURS = [9, 10, 11, 3, 4, 5, 0, 1, 2, 6, 7, 8, 12]
X_352 = np.array([500, 0.5, -0.2, -1, 1, -1, 0.7, -0.8, 0.9, 1000, 900, 10000, 90.0])[SL_TO_OURS]
U_352 = [0.9, 20.0, -15.0, -20.0]
XDOT_352 = np.array([-75.23724, -0.8813491, -0.4759990, 2.505734, 0.3250820, 2.145926,
                     12.62679, 0.9649671, 0.5809759, 342.4439, -266.7707, 248.1241,
                     -58.68999])[SL_TO_OURS]


def _book_model(**kw):
    prm = F16Parameters(mass_slug=1 / 1.57e-3, xcg=0.4, heng_slugft2_s=160.0, **kw)
    return F16Model(prm, engine="stevens-lewis")


def test_table_3_5_2_derivatives_with_book_constants():
    xd = _book_model(rounded_inertia_constants=True).xdot(X_352, U_352)
    rel = np.abs(xd - XDOT_352) / np.abs(XDOT_352)
    assert rel.max() < 1e-5, rel


def test_table_3_5_2_exact_inertias_differ_only_in_the_moment_equations():
    # the book computed with its rounded c1..c9; exact constants move p, q, r dot only
    xd = _book_model().xdot(X_352, U_352)
    rel = np.abs(xd - XDOT_352) / np.abs(XDOT_352)
    moments = [9, 10, 11]
    others = [i for i in range(13) if i not in moments]
    assert rel[others].max() < 1e-5
    assert 1e-5 < rel[moments].max() < 5e-4


def test_textbook_entries_that_public_copies_get_wrong():
    cz = np.asarray(aero.CZ_TABLE(np.array([[5.0, 20.0]]))).ravel()
    assert cz == pytest.approx([-0.416, -1.366])
    assert float(aero.DAMP_TABLE(-5.0)[0]) == pytest.approx(0.110)
    # Cl at alpha 20, beta 5..30: the book's (unmodified) column
    assert tables.CL[1:, 6] == pytest.approx([-.020, -.040, -.050, -.059, -.068, -.074])


def test_cl_cn_are_odd_in_beta_and_linear_through_zero():
    for tab in (aero.CL_TABLE, aero.CN_TABLE):
        for a in (-7.0, 4.4, 33.0):
            for b in (2.5, 11.0, 27.0):
                assert float(tab([a, -b])) == pytest.approx(-float(tab([a, b])), abs=1e-15)
        assert float(tab([10.0, 0.0])) == 0.0


def test_tables_extrapolate_linearly_beyond_the_breakpoints():
    # CZ below alpha -10: continue the first segment (textbook look-up)
    slope = (tables.CZ[1] - tables.CZ[0]) / 5.0
    assert float(aero.CZ_TABLE(-12.0)) == pytest.approx(tables.CZ[0] - 2 * slope)


def test_atmosphere_at_the_source_operating_point():
    mach, qbar, ps, rho = (float(v) for v in AIR_DATA(500.0, 15000.0))
    assert mach == pytest.approx(0.47339, abs=1e-5)
    assert qbar == pytest.approx(187.319, abs=1e-3)
    assert ps == pytest.approx(1193.19, abs=1e-2)
    # above 35,000 ft the temperature is held at 390 R
    m1 = float(AIR_DATA(500.0, 40000.0)[0])
    assert m1 == pytest.approx(500.0 / np.sqrt(1.4 * 1716.3 * 390.0))


def test_model_ports_are_named_and_sized():
    m = F16Model()
    assert m.dynamics.name_in() == ["x", "u"] and m.dynamics.name_out() == ["xdot", "y"]
    assert m.plant.name_in() == ["z", "cmd", "fault"]
    assert (m.nx, m.nz, m.ny) == (12, 16, 18)
    sl = F16Model(engine="stevens-lewis")
    assert (sl.nx, sl.nz) == (13, 16)  # power state; throttle is a direct channel
    assert F16Model(actuators=False).nz == 12


def test_bad_parameters_raise_named_errors():
    with pytest.raises(InputError, match="mass_slug"):
        F16Parameters(mass_slug=-1)
    with pytest.raises(InputError, match="engine"):
        F16Model(engine="jet")
    with pytest.raises(InputError, match="rounded_inertia_constants"):
        F16Parameters(jx_slugft2=9000.0, rounded_inertia_constants=True)
