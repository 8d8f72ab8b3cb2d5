"""Loaders of daily index closes: shipped data and user CSVs with row-naming errors."""
import numpy as np
import pandas as pd
import pytest

from toolbox.markets.data import DATA_DIR, load_csv, load_index, window
from toolbox.errors import DataError, InputError


def test_shipped_indices_are_daily_closes_with_known_spans():
    sp = load_index("sp500")
    dj = load_index("djia")
    for s in (sp, dj):
        assert isinstance(s.index, pd.DatetimeIndex)
        assert s.index.is_monotonic_increasing and not s.index.has_duplicates
        assert np.all(np.isfinite(s.to_numpy())) and (s > 0).all()
    assert sp.index[0] == pd.Timestamp("1950-01-03") and sp.index[-1] == pd.Timestamp("2018-12-07")
    assert dj.index[0] == pd.Timestamp("1885-02-16") and dj.index[-1] == pd.Timestamp("2023-11-21")
    # figures quoted by the source (ch. 5): 165.37 on 2 Jan 1985, 336.77 on 25 Aug 1987
    assert sp["1985-01-02"] == pytest.approx(165.37, abs=0.01)
    assert sp["1987-08-25"] == pytest.approx(336.77, abs=0.01)
    assert sp["1987-10-19"] == pytest.approx(224.84, abs=0.01)
    assert dj["2007-10-12"] == pytest.approx(14093.08, abs=0.01)


def test_data_dir_is_relative_to_the_package():
    assert (DATA_DIR / "sp500_daily.csv").is_file()
    assert DATA_DIR.name == "data"


def test_unknown_index_is_an_input_error():
    with pytest.raises(InputError, match="unknown index"):
        load_index("sti")


def _write(tmp_path, text, name="x.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_load_csv_roundtrip(tmp_path):
    p = _write(tmp_path, "Day,Px\n2020-01-02,10\n2020-01-03,11.5\n2020-01-06,12\n")
    s = load_csv(p, "Day", "Px")
    assert list(s.to_numpy()) == [10.0, 11.5, 12.0]
    assert s.index[2] == pd.Timestamp("2020-01-06")
    assert s.name == "Px"


@pytest.mark.parametrize("text, pattern", [
    ("Day,Px\n2020-01-02,10\n", "value column 'Close' not found"),
    ("Date,Close\n2020-01-02,10\nnot-a-date,11\n", r"row 2: date 'not-a-date'"),
    ("Date,Close\n2020-01-02,10\n2020-01-03,-1\n", r"row 2: value '-1'.*positive finite"),
    ("Date,Close\n2020-01-02,10\n2020-01-03,0\n", r"row 2: value '0'"),
    ("Date,Close\n2020-01-02,10\n2020-01-03,\n", r"row 2: value ''"),
    ("Date,Close\n2020-01-02,10\n2020-01-03,nan\n", r"row 2: value 'nan'"),
    ("Date,Close\n2020-01-02,10\n2020-01-03,inf\n", r"row 2: value 'inf'"),
    ("Date,Close\n2020-01-02,10\n2020-01-03,abc\n", r"row 2: value 'abc'"),
    ("Date,Close\n2020-01-02,10\n2020-01-03,11\n2020-01-03,12\n", r"row 3: duplicate date 2020-01-03"),
    ("Date,Close\n2020-01-02,10\n2020-01-06,11\n2020-01-03,12\n", r"row 3: date 2020-01-03 is before"),
    ("Date,Close\n", "no data rows"),
])
def test_load_csv_errors_name_the_row_or_column(tmp_path, text, pattern):
    p = _write(tmp_path, text)
    col_d = "Date" if "Date" in text else "Day"
    with pytest.raises(DataError, match=pattern):
        load_csv(p, col_d, "Close")


def test_missing_date_column_and_file(tmp_path):
    p = _write(tmp_path, "Day,Close\n2020-01-02,10\n")
    with pytest.raises(DataError, match="date column 'Date' not found"):
        load_csv(p, "Date", "Close")
    with pytest.raises(DataError, match="no such file"):
        load_csv(tmp_path / "missing.csv", "Date", "Close")


def test_window_errors():
    s = load_index("sp500")
    assert len(window(s, "1985-01-02", "1987-10-02")) == 696
    with pytest.raises(InputError, match="must be before"):
        window(s, "1987-01-02", "1986-01-02")
    with pytest.raises(InputError, match="outside the data"):
        window(s, "2030-01-01", "2031-01-01")
    with pytest.raises(InputError, match="before the first date"):
        window(s, "1940-01-01", "1951-01-01")
