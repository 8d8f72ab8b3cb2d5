"""Quick runs of studies.fdi_detection and studies.fdi_isolation: the tables and figures
they name exist, with the source's figures beside ours."""
import pandas as pd
import pytest

from toolbox.report.document import StudyReport


def _captions(rep):
    return [t.caption for t in rep.tables], [f.caption for f in rep.figures]


def test_detection_quick(tmp_path):
    from studies import fdi_detection as m

    rep = m.run(tmp_path, quick=True)
    assert isinstance(rep, StudyReport) and m.TITLE
    tables, figs = _captions(rep)
    assert any(c.startswith("Table 4") for c in tables)
    for name in ("residuals_none.png", "residuals_F1.png", "ik.png", "whiteness.png",
                 "residuals_F1_second_condition.png"):
        assert (tmp_path / name).is_file()
    t4 = pd.read_csv(tmp_path / "table4.csv", index_col=0)
    assert list(t4.index) == ["F1", "F2", "F3", "F4", "F5", "F6", "F7"]
    assert t4["source (s)"].tolist() == [5.2, 5.1, 5.2, 5.1, 5.2, 5.1, 5.1]
    assert (t4["Kalman: median delay (s)"] <= 0.2).all()
    fa = pd.read_csv(tmp_path / "false_alarms.csv", index_col=0)
    # the open-loop residual is not white: far above Pf; the innovations are near it
    assert fa.loc["open-loop", "disjoint windows > eps"] > 0.01
    assert fa.loc["kalman", "disjoint windows > eps"] < 0.005
    assert (tmp_path / "table4_second_condition.csv").is_file()
    assert (tmp_path / "cusum.csv").is_file()
    assert len(rep.differences) >= 3


def test_isolation_quick(tmp_path):
    from studies import fdi_isolation as m

    rep = m.run(tmp_path, quick=True)
    tables, figs = _captions(rep)
    assert any(c.startswith("Table 5") for c in tables)
    assert any("Confusion matrix" in c for c in tables)
    for name in ("thresholds.png", "A_plus.png", "confusion.png"):
        assert (tmp_path / name).is_file()
    thr = pd.read_csv(tmp_path / "thresholds.csv", index_col=0)
    assert thr["source tau_h"].tolist() == [2.0, 0.4, 1.7, 1.1, 0.4, 0.25]
    assert (thr["tau_h"] > thr["tau_l"]).all()
    acc = pd.read_csv(tmp_path / "isolation_accuracy.csv", index_col=0)
    assert acc.loc["all", "0.5 s, open-loop alarm: accuracy"] >= 0.8
    diag = pd.read_csv(tmp_path / "signature_diagnostics.csv", index_col=0)
    assert diag.loc["source Table 5", "rank"] == 7
    for name in ("table5.csv", "A_plus.csv", "fault_types.csv", "identification.csv",
                 "second_condition.csv", "confusion_0p5s.csv", "signature_banks.csv"):
        assert (tmp_path / name).is_file()
    banks = pd.read_csv(tmp_path / "signature_banks.csv", index_col=0)
    # a bank trained on negative positions isolates negative locks the positive bank cannot
    assert banks.loc["lock at -0.95", "positive bank only"] < 0.5
    assert banks.loc["lock at -0.95", "positive and negative banks"] >= 0.7
    ident = pd.read_csv(tmp_path / "identification.csv")
    ail = ident[(ident["surface"] == "aileron") & (ident["onset used"] == "true onset")]
    assert (ail["median_abs_error_deg"] < 3.0).all()

