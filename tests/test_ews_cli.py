"""``faultcast ews``: flags, JSON keys, exit status 2 on bad arguments."""
import json

import pytest

from toolbox.cli import main


def test_ews_json(capsys):
    assert main(["ews", "--market", "sp500", "--start", "1981-01", "--end", "2005-12", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) == {"crashes", "indicators", "composite"}
    assert len(d["crashes"]) == 25 and d["crashes"][0] == "1981-08"
    gdp = d["indicators"]["gdp"]
    assert set(gdp) == {"A", "B", "C", "D", "crashes_detected", "total_crashes", "a_ac", "b_bd", "nsr",
                        "a_ab", "auroc"}
    assert gdp["A"] + gdp["B"] + gdp["C"] + gdp["D"] == 288
    c = d["composite"]
    assert set(c) == {"weights", "threshold", "crashes_detected", "right_signals", "false_signals", "evaluation"}
    assert c["threshold"] == 0.3 and c["evaluation"] == "in-sample"
    assert sum(c["weights"].values()) == pytest.approx(1.0)


def test_ews_text_walk_forward(capsys):
    argv = ["ews", "--evaluation", "walk-forward", "--weights", "nsr", "--horizon", "24"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "walk-forward" in out and "composite (nsr weights" in out
    # the text states the composite's own counts (the same run as --json)
    assert main(argv + ["--json"]) == 0
    c = json.loads(capsys.readouterr().out)["composite"]
    assert c["evaluation"] == "walk-forward" and sum(c["weights"].values()) == pytest.approx(1.0)
    assert (f"{c['crashes_detected']} of 13 crashes detected, {c['right_signals']} right signals, "
            f"{c['false_signals']} false signals") in out
    assert c["crashes_detected"] <= 13 and c["right_signals"] + c["false_signals"] > 0


@pytest.mark.parametrize("argv, msg", [
    (["--start", "1981-13"], "expected a month"),
    (["--start", "2005-01", "--end", "2004-01"], "must be after"),
    (["--horizon", "0"], "--horizon"),
    (["--weights", "equal"], "invalid choice"),
    (["--evaluation", "oracle"], "invalid choice"),
    (["--market", "sti"], "invalid choice"),
    (["--start", "1940-01", "--end", "1960-01"], "outside the index data"),
])
def test_ews_bad_arguments(argv, msg, capsys):
    assert main(["ews"] + argv) == 2
    err = capsys.readouterr().err
    assert msg in err and len(err.strip().splitlines()) == 1


def test_ews_leaves_out_indicators_without_data(capsys):
    assert main(["ews", "--start", "1998-01", "--end", "2005-12", "--json"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert "yield_curve" not in d["indicators"] and "gdp" in d["indicators"]
    assert "yield_curve" in cap.err and "left out" in cap.err


def test_ews_walk_forward_too_short_exits_2(capsys):
    assert main(["ews", "--start", "2001-01", "--end", "2005-12", "--evaluation", "walk-forward"]) == 2
    assert "walk-forward never had" in capsys.readouterr().err


def test_ews_no_crash_in_period_exits_2(capsys):
    assert main(["ews", "--start", "1991-06", "--end", "1996-12"]) == 2
    assert "no crash (monthly fall of more than 5%) follows any scored month" in capsys.readouterr().err
