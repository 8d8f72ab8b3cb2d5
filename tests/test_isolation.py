import matplotlib

matplotlib.use("Agg")

import control
import numpy as np
import pytest

from toolbox.fdi.thesis import campaign as c
from toolbox.fdi.thesis import synthetic as syn
from toolbox.fdi.thesis import summaries as summ
from toolbox.fdi.isolation import identification as ident
from toolbox.fdi.isolation import signatures as iso
from toolbox.errors import InputError

# Table 5 of the thesis (inputs, typed from it): reduced 9-vector signatures
TABLE5 = {
    "F1": (1, 1, 0, 1, 1, 1, 1, 1, 1), "F2": (0, 0, 1, 0, 1, 0, 1, 0, 1),
    "F3": (1, 1, 1, 1, 1, 1, 1, 1, 1), "F4": (1, 1, 1, 1, 0, 1, 1, 1, 1),
    "F5": (0, 0, 1, 0, 1, 0, 1, 1, 1), "F6": (0, 1, 1, 1, 1, 0, 1, 1, 1),
    "F7": (0, 1, 1, 1, 1, 1, 1, 1, 1),
}
# the thesis's thresholds (phi, theta, psi, P, Q, R), inputs from it
SOURCE_TAU_H = (2, 0.4, 1.7, 1.1, 0.4, 0.25)
SOURCE_TAU_L = (-0.2, -0.3, -0.1, -1.3, -0.45, -0.1)


def test_table5_signatures_map_back_to_their_codes():
    I = iso.build_isolator(TABLE5, keep="all")
    assert I.rank == 7 and np.isfinite(I.cond)
    assert I.collisions == ()
    assert I.separates_all, I.self_isolation
    Fmat = np.array([iso.FAULT_CODES[k] for k in TABLE5]).T
    np.testing.assert_allclose(I.A_plus @ I.Rmat, Fmat, atol=1e-10)
    res = I.isolate(np.array(list(TABLE5.values())), full=True)
    assert list(res.code) == list(TABLE5)
    assert np.all(res.margin > 0.5)
    assert I.to_pandas().shape == (3, 9)
    assert I.signature_table().loc["F2"].tolist() == list(TABLE5["F2"])
    I.check()                                  # no error: the codes are separated
    assert "rank 7" in I.plot().get_title()


def test_table5_distinct_rule_keeps_rank_and_varying_rule_loses_F3():
    I = iso.build_isolator(TABLE5, keep="distinct")
    # characteristic 4 duplicates 2, characteristic 9 duplicates 7 (all ones)
    assert I.kept.tolist() == [0, 1, 2, 4, 5, 6, 7]
    assert I.rank == 7 and I.separates_all
    J = iso.build_isolator(TABLE5, keep="varying")
    assert J.rank == 6
    assert J.unresolved == ("F3",)             # all ones: indistinguishable without the bias row
    with pytest.raises(InputError, match="F3 -> F4"):
        J.check()


def test_collisions_are_reported():
    sig = {"F1": (1, 0, 1, 0), "F2": (0, 1, 0, 0), "F3": (1, 0, 1, 0), "F4": (1, 1, 1, 0)}
    I = iso.build_isolator(sig)
    assert I.collisions == (("F1", "F3"),)
    assert not I.separates_all
    with pytest.raises(InputError, match="F1 = F3"):
        I.check()


def test_build_errors():
    with pytest.raises(InputError, match="unknown fault code"):
        iso.build_isolator({"F9": (1, 0)})
    with pytest.raises(InputError, match="different lengths"):
        iso.build_isolator({"F1": (1, 0), "F2": (1, 0, 1)})
    with pytest.raises(InputError, match="0/1"):
        iso.build_isolator({"F1": (1, 2), "F2": (0, 1)})
    with pytest.raises(InputError, match="zero"):
        iso.build_isolator({"F1": (0, 0), "F2": (0, 0)}, keep="all")
    with pytest.raises(InputError, match="keep"):
        iso.build_isolator({"F1": (1, 0), "F2": (0, 1)}, keep=[0, 7])


def test_decision_margin_and_none():
    I = iso.build_isolator(TABLE5, keep="all")
    r = I.isolate(np.zeros(9))
    assert r.code == "none"
    # halfway between two codes -> small margin -> ambiguous when a margin is required
    half = 0.5 * (np.array(TABLE5["F1"]) + np.array(TABLE5["F4"]))
    amb = I.isolate(half, min_margin=0.2)
    assert amb.margin < 0.2 and amb.code == "ambiguous"
    assert amb.nearest in ("F1", "F4")
    table = I.isolate(np.array([TABLE5["F5"], TABLE5["F6"]])).to_pandas()
    assert table["isolated_as"].tolist() == ["F5", "F6"]


def test_characteristics_and_thresholds():
    thr = iso.ResidualThresholds.given(SOURCE_TAU_H, SOURCE_TAU_L,
                                       ["phi", "theta", "psi", "P", "Q", "R"])
    r = np.zeros((100, 6))
    r[50, 0] = 2.5           # phi above 2
    r[60, 0] = -0.3          # phi below -0.2
    r[70, 3] = -1.4          # P below -1.3
    r[5, 5] = 0.3            # R above 0.25, but at t = 0.5 s, before 1 s
    ra = iso.characteristics(r, thr)
    assert ra.tolist() == [1, 0, 0, 0, 0, 1, 1, 0, 0, 1, 0, 0]
    late = iso.characteristics(r, thr, dt_s=0.1, from_s=1.0)
    assert late.tolist() == [1, 0, 0, 0, 0, 0, 1, 0, 0, 1, 0, 0]
    assert iso.characteristics(np.stack([r, 0 * r]), thr).shape == (2, 12)
    assert iso.characteristic_names(["a", "b"]) == ["a_H", "b_H", "a_L", "b_L"]
    with pytest.raises(InputError, match="theta"):
        iso.ResidualThresholds.given([1, -1], [0, 0], ["phi", "theta"])
    with pytest.raises(InputError, match="channels"):
        iso.characteristics(np.zeros((10, 3)), thr)


def test_thresholds_from_fault_free():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((5, 200, 2)) * [1.0, 0.1]
    thr = iso.thresholds_from_fault_free(x, margin=0.1, names=["a", "b"])
    hi, lo = x.reshape(-1, 2).max(0), x.reshape(-1, 2).min(0)
    np.testing.assert_allclose(thr.tau_h, hi + 0.1 * (hi - lo))
    np.testing.assert_allclose(thr.tau_l, lo - 0.1 * (hi - lo))
    assert iso.characteristics(x, thr).sum() == 0
    x[:, :, 1] = 0.0
    with pytest.raises(InputError, match="constant .* b"):
        iso.thresholds_from_fault_free(x, names=["a", "b"])


def test_signatures_from_runs_majority():
    runs = {"F1": np.array([[1, 0, 1], [1, 1, 0], [1, 0, 1]]), "F2": np.array([[0, 1, 1]])}
    sig = iso.signatures_from_runs(runs)
    assert sig["F1"].tolist() == [1, 0, 1] and sig["F2"].tolist() == [0, 1, 1]
    assert iso.signatures_from_runs(runs, "any")["F1"].tolist() == [1, 1, 1]


def test_select_characteristics_rule():
    M = np.array([[0, 0, 0], [1, 0, 1], [1, 1, 1], [1, 0, 1], [0, 1, 1]])
    assert iso.select_characteristics(M, "distinct").tolist() == [1, 2, 4]
    assert iso.select_characteristics(M, "varying").tolist() == [1, 4]
    assert iso.select_characteristics(M, "all").tolist() == [0, 1, 2, 3, 4]


def test_isolation_on_held_out_runs_of_the_synthetic_system():
    """A+ built from one set of runs isolates runs with other seeds, onsets and stuck positions."""
    codes = list(iso.FAULT_CODES)
    train = c.make_specs(1, 6, codes, ["lock"], onsets_s=[5.0], magnitudes=[0.9],
                         residual="open-loop")
    test = c.make_specs(2, 4, codes, ["lock"], onsets_s=[3.0, 11.0], magnitudes=[0.6, 0.75],
                        residual="open-loop", start_index=10_000)
    df_tr = c.run_campaign(syn.synthetic_run, train, workers=1)
    df_te = c.run_campaign(syn.synthetic_run, test, workers=1)
    I = iso.build_isolator(summ.signatures_from_campaign(df_tr)).check()
    out = summ.isolate_campaign(df_te, I)
    acc = summ.isolation_summary(out).set_index("fault_code")["isolation_accuracy"]
    assert (acc >= 0.95).all(), acc
    cm = summ.confusion_matrix(out)
    assert int(np.trace(cm.loc[codes, codes].to_numpy())) >= 0.95 * len(out)


def test_identify_stuck_positions_from_step_responses():
    # an unstable, coupled model: identification over a short horizon still works
    A = np.array([[0.3, 1.0, 0.0], [-1.0, -0.4, 0.5], [0.0, 0.2, -1.0]])
    B = np.array([[0.0, 0.5], [1.0, 0.0], [0.3, 1.0]])
    sys = control.ss(A, B, np.eye(3), np.zeros((3, 2)))
    dt, onset, n = 0.02, 1.0, 300
    delta = np.array([3.0, -1.5])
    resp = ident.step_response_matrix(sys, dt, n - 50, [0, 1])
    rng = np.random.default_rng(3)
    r = 0.01 * rng.standard_normal((n, 3))
    r[50:] += resp @ delta
    est = ident.identify_input_offsets(sys, r, dt_s=dt, onset_s=onset, inputs=[0, 1],
                                     V=1e-4 * np.eye(3))
    assert np.all(np.abs(est.offset - delta) < 4 * est.std_error)
    assert est.rms_fit == pytest.approx(1.0, abs=0.1)
    u0 = np.array([2.0, 0.5])
    np.testing.assert_allclose(est.stuck_position(u0), u0 + est.offset)
    np.testing.assert_allclose(est.effectiveness(u0), 1 + est.offset / u0)
    assert est.to_pandas().shape == (2, 3)
    with pytest.raises(InputError, match="onset"):
        ident.identify_input_offsets(sys, r, dt_s=dt, onset_s=10.0, inputs=[0])
