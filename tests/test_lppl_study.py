"""The ch. 5 study runs end to end (quick mode) and tables the source beside us."""
import pandas as pd

from studies import lppl_forecast


def test_study_quick(tmp_path):
    rep = lppl_forecast.run(tmp_path, quick=True)
    assert rep.name == "lppl_forecast" and lppl_forecast.TITLE
    for f in ("thesis_sp500.csv", "thesis_djia.csv", "lppls_fits.csv", "lppls_reference.csv",
              "indicator_sp500.csv", "thesis_sp500.png", "lppls_sp500.png", "indicator_sp500.png"):
        assert (tmp_path / f).is_file(), f
    tab = pd.read_csv(tmp_path / "thesis_sp500.csv", index_col=0)
    assert list(tab.columns) == ["source", "faultcast", "faultcast, z and m in [-2, 2]"]
    assert float(tab.loc["power law z", "source"]) == 0.6764  # the source's figure, for comparison
    ref = pd.read_csv(tmp_path / "lppls_reference.csv", index_col=0)
    assert abs(float(ref.loc["SSE (log-price^2)", "faultcast lppls"]) - 0.52624) < 5e-6
    texts = " ".join(b.markdown for b in rep.blocks if hasattr(b, "markdown"))
    assert "STI closes are not shipped with faultcast" in texts and "--sti-csv FILE" in texts
    for b in rep.blocks:
        if hasattr(b, "path"):
            assert (tmp_path / b.path).is_file()
