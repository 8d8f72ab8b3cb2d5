"""``faultcast lppl``: a backtest with no crash in its period, files that are not text or
not comma separated."""
import json

import numpy as np
import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.markets.crashes import CrashRule, find_daily_crashes
from toolbox.markets.data import load_csv

GRID = ["--window-min", "60", "--window-max", "120", "--window-step", "30", "--day-step", "20",
        "--workers", "1"]


def _run(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_no_crash_gives_an_empty_date_table():
    idx = pd.bdate_range("2000-01-03", periods=50)
    c = find_daily_crashes(pd.Series(np.linspace(100, 110, 50), index=idx), CrashRule(drop=0.5))
    assert len(c) == 0 and c["peak_date"].dtype.kind == "M" and c["trough_date"].dtype.kind == "M"
    assert len(c[c["peak_date"] > idx[0]]) == 0      # comparable with dates


def test_backtest_with_no_crash_in_range_scores_zero_crashes(capsys):
    rc, out, err = _run(capsys, ["lppl", "backtest", "--index", "sp500", "--start", "1990-01-02",
                                 "--end", "1994-12-30", "--crash-drop", "0.5", *GRID, "--json"])
    assert rc == 0, err
    d = json.loads(out)
    assert d["n_crashes"] == 0 and d["crashes"] == []
    assert d["fits"] == 192
    for h, v in d["by_horizon"].items():
        assert v["crashes_scored"] == 0 and v["crashes_detected"] == 0
        assert v["alarms"] == []           # no crash to set a threshold from: no alarm
        assert v["hit_rate"] is None       # no crash: no hit rate (null, not a number)


def test_backtest_on_constant_prices(tmp_path, capsys):
    p = tmp_path / "flat.csv"
    d = pd.bdate_range("2000-01-03", periods=300)
    pd.DataFrame({"date": d.strftime("%Y-%m-%d"), "close": 100.0}).to_csv(p, index=False)
    rc, out, err = _run(capsys, ["lppl", "backtest", "--input", str(p), "--date-column", "date",
                                 "--value-column", "close", "--evaluation", "in-sample", *GRID,
                                 "--json"])
    assert rc == 0, err
    d = json.loads(out)
    assert d["n_crashes"] == 0
    h60 = d["by_horizon"]["60"]
    # every alarm would be false and there are none: 0 a year over the scored days
    assert h60["alarms"] == [] and h60["false_alarms_per_year"] == 0.0


def test_scan_of_a_binary_file_is_one_line_exit_2(tmp_path, capsys):
    p = tmp_path / "binary.csv"
    p.write_bytes(bytes(range(256)) * 8)
    rc, out, err = _run(capsys, ["lppl", "scan", str(p)])
    assert rc == 2 and out == ""
    assert "not a text CSV" in err and "internal error" not in err and err.count("\n") == 1
    rc, _, err2 = _run(capsys, ["lppl", "fit", "--input", str(p), "--date-column", "d",
                                "--value-column", "v", "--start", "2000-01-03", "--end", "2000-02-03"])
    assert rc == 2 and "internal error" not in err2


@pytest.mark.parametrize("sep, name", [(";", "semicolons"), ("\t", "tabs")])
def test_a_file_not_comma_separated_says_so(tmp_path, capsys, sep, name):
    p = tmp_path / "semi.csv"
    p.write_text(f"date{sep}close\n2000-01-03{sep}10\n2000-01-04{sep}11\n")
    rc, _, err = _run(capsys, ["lppl", "scan", str(p)])
    assert rc == 2 and f"separated by {name}" in err and "'date" in err
    assert "column ''" not in err
    rc, _, err = _run(capsys, ["lppl", "fit", "--input", str(p), "--date-column", "date",
                               "--value-column", "close", "--start", "2000-01-03", "--end", "2000-01-04"])
    assert rc == 2 and f"separated by {name}" in err and err.count("\n") == 1
    with pytest.raises(Exception, match="comma separated"):
        load_csv(p, "date", "close")
