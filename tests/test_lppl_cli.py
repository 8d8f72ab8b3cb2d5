"""``faultcast lppl fit`` and ``faultcast lppl indicator``: JSON keys, one-line errors."""
import json

import pytest

from toolbox.cli import main

FIT_KEYS = {"method", "tc", "tc_date", "m", "omega", "A", "B", "C1", "C2", "sse", "rmse", "n_obs",
            "active_bounds", "qualified", "seconds"}


def _run(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_fit_json_lppls(capsys):
    rc, out, err = _run(capsys, ["lppl", "fit", "--index", "sp500", "--start", "1985-01-02",
                                 "--end", "1987-10-02", "--json"])
    assert rc == 0
    d = json.loads(out)
    assert set(d) == FIT_KEYS
    assert d["method"] == "lppls" and d["n_obs"] == 696
    assert d["sse"] == pytest.approx(0.52624, abs=5e-6)
    assert d["tc_date"] in {"1987-12-25", "1987-12-26", "1987-12-27", "1987-12-28"}
    assert d["tc"] == pytest.approx(1987.986, abs=0.005)
    assert d["active_bounds"] == [] and d["qualified"] is True


def test_fit_json_thesis(capsys):
    rc, out, _ = _run(capsys, ["lppl", "fit", "--index", "sp500", "--start", "1985-01-02",
                               "--end", "1987-10-16", "--method", "thesis", "--json"])
    assert rc == 0
    d = json.loads(out)
    assert FIT_KEYS <= set(d)
    assert set(d) - FIT_KEYS == {"power_law", "omega_fft", "C", "phi"}
    assert {"A", "B", "tc", "tc_date", "z"} <= set(d["power_law"])
    # the command reports the library's three-step fit of the same window
    from toolbox.markets.data import load_index
    from toolbox.markets.lppl import fit_thesis

    f = fit_thesis(load_index("sp500"), "1985-01-02", "1987-10-16")
    assert d["sse"] == pytest.approx(f.sse, rel=1e-9) and d["tc"] == pytest.approx(f.tc, rel=1e-9)
    assert d["n_obs"] == f.n_obs and d["method"] == "thesis"


def test_fit_from_csv_and_text_output(tmp_path, capsys):
    from toolbox.markets.data import load_index

    s = load_index("djia").loc["2004-01-02":"2008-09-12"]
    p = tmp_path / "dj.csv"
    s.rename("Adj Close").to_frame().rename_axis("Day").to_csv(p)
    rc, out, _ = _run(capsys, ["lppl", "fit", "--input", str(p), "--date-column", "Day", "--value-column",
                               "Adj Close", "--start", "2004-01-02", "--end", "2007-10-09"])
    assert rc == 0
    assert "lppls fit of" in out and "tc =" in out
    # the CSV path fits the same closes as the shipped index: the same optimum
    rc, out, _ = _run(capsys, ["lppl", "fit", "--csv", str(p), "--date-column", "Day", "--value-column",
                               "Adj Close", "--start", "2004-01-02", "--end", "2007-10-09", "--json"])
    from toolbox.markets.lppl import fit_lppls

    ref = fit_lppls(s, "2004-01-02", "2007-10-09")
    d = json.loads(out)
    assert rc == 0 and d["n_obs"] == ref.n_obs
    assert d["sse"] == pytest.approx(ref.sse, rel=1e-9) and d["tc"] == pytest.approx(ref.tc, rel=1e-9)


def test_indicator_json(capsys):
    rc, out, _ = _run(capsys, ["lppl", "indicator", "--index", "sp500", "--start", "1987-01-02",
                               "--end", "1987-10-16", "--window-max", "120", "--window-min", "81",
                               "--day-step", "40", "--window-step", "20", "--workers", "1", "--json"])
    assert rc == 0
    d = json.loads(out)
    assert d["n_fits"] == 2 * len(d["end_dates"])
    assert len(d["pos_conf"]) == len(d["end_dates"]) == len(d["neg_conf"])


@pytest.mark.parametrize("argv, message", [
    (["--start", "1987-10-02", "--end", "1985-01-02"], "must be before end"),
    (["--start", "1987-01-02", "--end", "1987-01-10"], "at least 20 are needed"),
    (["--start", "2030-01-02", "--end", "2031-01-02"], "outside the data"),
    (["--start", "1987-13-02", "--end", "1988-01-02"], "invalid date"),
    (["--start", "1985-01-02", "--end", "1987-10-02", "--method", "simplex"], "invalid choice"),
])
def test_fit_bad_arguments_exit_2_one_line(capsys, argv, message):
    rc, out, err = _run(capsys, ["lppl", "fit", "--index", "sp500", *argv])
    assert rc == 2
    assert out == ""
    assert message in err and len(err.strip().splitlines()) == 1


def test_csv_errors(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("Date,Close\n2020-01-02,10\n2020-01-03,-5\n")
    rc, _, err = _run(capsys, ["lppl", "fit", "--input", str(p), "--date-column", "Date", "--value-column",
                               "Close", "--start", "2020-01-01", "--end", "2020-02-01"])
    assert rc == 2 and "row 2" in err and len(err.strip().splitlines()) == 1
    rc, _, err = _run(capsys, ["lppl", "fit", "--input", str(p), "--start", "2020-01-01", "--end", "2020-02-01"])
    assert rc == 2 and "--date-column" in err
    rc, _, err = _run(capsys, ["lppl", "fit", "--input", str(p), "--date-column", "D", "--value-column", "Close",
                               "--start", "2020-01-01", "--end", "2020-02-01"])
    assert rc == 2 and "date column 'D' not found" in err
    rc, _, err = _run(capsys, ["lppl", "indicator", "--index", "sp500", "--start", "1987-01-02",
                               "--end", "1987-10-16", "--window-max", "0"])
    assert rc == 2 and "must be >= 1" in err
