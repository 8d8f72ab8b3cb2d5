"""studies.ews in quick mode: tables beside the source's numbers, figures written."""
import pandas as pd

from studies import ews as study
from toolbox.report.document import Figure, Table


def test_study_quick(tmp_path):
    rep = study.run(tmp_path, quick=True)
    assert rep.title == study.TITLE
    tables = {b.caption: b.frame for b in rep.blocks if isinstance(b, Table)}
    t8 = next(f for c, f in tables.items() if c.startswith("Table 8"))
    assert {"A src", "A", "B src", "B", "C src", "C", "D src", "D"} <= set(t8.columns)
    row = t8.set_index("our series").loc["gdp (gdp_qoq_pct)"]
    assert row["A src"] == 13 and row["A"] + row["B"] + row["C"] + row["D"] == row["months"]
    t10 = next(f for c, f in tables.items() if c.startswith("Table 10"))
    assert set(t10["evaluation"]) == {"in-sample", "walk-forward"}
    assert t10.iloc[0]["right signals (A)"] == 44  # the source's row, for comparison
    figs = [b for b in rep.blocks if isinstance(b, Figure)]
    assert figs and all((tmp_path / f.path).stat().st_size > 1000 for f in figs)
    t9 = pd.read_csv(tmp_path / "ews_table9.csv")
    assert "NSR src" in t9.columns and len(t9) == 9
