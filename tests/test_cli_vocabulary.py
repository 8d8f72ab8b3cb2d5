"""One flag vocabulary across commands: ``--out DIR`` is a folder, ``--save FILE`` a single
table (.csv or .parquet), ``--plot FILE`` a figure, ``--input FILE`` an input data file,
``--window-min/--window-max/--window-step`` the LPPLS window grid. Old names still work,
each with a one-line note on stderr."""
import json

import pandas as pd
import pytest

from toolbox.cli import build_parser, main


def parse(capsys, *argv):
    ns = build_parser().parse_args(list(argv))
    return ns, capsys.readouterr().err


@pytest.mark.parametrize("argv, dest, value, old", [
    (["simulate", "--out", "r.csv"], "save", "r.csv", "--out"),
    (["fly", "elevator_jam", "--out", "r.csv"], "save", "r.csv", "--out"),
    (["fdi", "detect", "--fault", "F1", "--out", "r.csv"], "save", "r.csv", "--out"),
    (["fdi", "study", "--runs", "1", "--csv", "r.csv"], "save", "r.csv", "--csv"),
    (["lppl", "fit", "--csv", "a.csv", "--start", "2000-01-03", "--end", "2001-01-03"],
     "input", "a.csv", "--csv"),
    (["lppl", "backtest", "--csv", "a.csv"], "input", "a.csv", "--csv"),
    (["lppl", "indicator", "--index", "sp500", "--start", "2000-01-03", "--end", "2001-01-03",
      "--window", "300"], "window_max", 300, "--window"),
    (["lppl", "indicator", "--index", "sp500", "--start", "2000-01-03", "--end", "2001-01-03",
      "--inner-step", "7"], "window_step", 7, "--inner-step"),
    (["lppl", "indicator", "--index", "sp500", "--start", "2000-01-03", "--end", "2001-01-03",
      "--outer-step", "3"], "day_step", 3, "--outer-step"),
])
def test_old_names_are_aliases_with_a_one_line_note(capsys, argv, dest, value, old):
    ns, err = parse(capsys, *argv)
    assert getattr(ns, dest) == value
    assert err.count("\n") == 1 and err.startswith("faultcast: note: ")
    assert old in err and "--" + dest.replace("_", "-") in err


def test_new_names_print_no_note(capsys):
    ns, err = parse(capsys, "simulate", "--save", "r.parquet")
    assert ns.save == "r.parquet" and err == ""
    ns, err = parse(capsys, "lppl", "indicator", "--input", "a.csv", "--start", "2000-01-03",
                    "--end", "2001-01-03", "--window-min", "51", "--window-max", "250",
                    "--window-step", "10", "--day-step", "10")
    assert (ns.input, ns.window_min, ns.window_max, ns.window_step, ns.day_step) == \
        ("a.csv", 51, 250, 10, 10) and err == ""


def test_smallest_is_the_excluded_bound_of_window_min(capsys):
    ns, err = parse(capsys, "lppl", "indicator", "--index", "sp500", "--start", "2000-01-03",
                    "--end", "2001-01-03", "--smallest", "50")
    assert ns.window_min == 51
    assert "--smallest 50" in err and "--window-min 51" in err


def test_indicator_defaults_keep_the_window_lengths():
    from toolbox.markets.lppl.scale import MultiScaleOptions

    ns = build_parser().parse_args(["lppl", "indicator", "--index", "sp500", "--start",
                                    "2000-01-03", "--end", "2001-01-03"])
    opts = MultiScaleOptions(window_min=ns.window_min, window_max=ns.window_max,
                             window_step=ns.window_step, day_step=ns.day_step)
    # the lppls package's convention: 250 down to 50 excluded in steps of 10
    assert opts.lengths() == list(range(250, 50, -10)) and ns.day_step == 10


@pytest.mark.parametrize("argv", [
    ["simulate", "--save", "a.csv", "--out", "b.csv"],
    ["fdi", "study", "--runs", "1", "--csv", "a.csv", "--save", "b.csv"],
    ["lppl", "indicator", "--index", "sp500", "--start", "2000-01-03", "--end", "2001-01-03",
     "--window-max", "300", "--window", "200"],
])
def test_a_flag_and_its_old_name_together_are_refused(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "same setting" in err and err.count("\n") <= 2


def test_help_shows_only_the_new_names(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["lppl", "indicator", "--help"])
    text = capsys.readouterr().out
    assert "--window-min" in text and "--input" in text
    assert "--smallest N" not in text.split("options:")[0]   # not in the usage line


def test_save_writes_csv_or_parquet_by_the_ending(tmp_path, capsys):
    csv, pq = tmp_path / "r.csv", tmp_path / "r.parquet"
    assert main(["simulate", "--duration", "0.05", "--save", str(csv), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["save"] == str(csv)
    assert main(["simulate", "--duration", "0.05", "--save", str(pq)]) == 0
    a = pd.read_csv(csv, index_col=0)
    b = pd.read_parquet(pq)
    assert list(a.columns) == list(b.columns) and len(a) == len(b) == 6
    pd.testing.assert_frame_equal(a.astype(float), b, check_exact=False, rtol=1e-9,
                                  check_names=False)
    assert main(["simulate", "--duration", "0.05", "--save", str(tmp_path / "r.xlsx")]) == 2
    err = capsys.readouterr().err
    assert ".csv or .parquet" in err and not (tmp_path / "r.xlsx").exists()


def test_old_out_still_writes_the_table(tmp_path, capsys):
    f = tmp_path / "r.csv"
    assert main(["simulate", "--duration", "0.05", "--out", str(f)]) == 0
    err = capsys.readouterr().err
    assert f.exists() and "--out is the old name of --save" in err


def test_save_is_required_for_simulate_and_fly(capsys):
    assert main(["simulate", "--duration", "0.05"]) == 2
    assert "--save FILE" in capsys.readouterr().err
    assert main(["fly", "elevator_jam"]) == 2
    assert "--save FILE" in capsys.readouterr().err
