"""bench.lppl on the documented install: without the optional lppls package it reports
its own figures and says the comparison was skipped (the heavy parts replaced by stand-ins
so the test is quick)."""
import json
import sys
import types

import pytest

import bench.lppl as bl


@pytest.fixture
def quick_parts(monkeypatch):
    fit = types.SimpleNamespace(sse=0.5, tc=1987.8, tc_date=__import__("pandas").Timestamp("1987-10-20"),
                                m=0.4, omega=8.0, n_starts=60, n_polished=5)
    ind = types.SimpleNamespace(seconds=1.0, fits=list(range(920)))
    monkeypatch.setattr(bl, "_our_fit", lambda s, repeats: (fit, 0.02, 0.3, 40, 60))
    monkeypatch.setattr(bl, "_our_fit_with_build", lambda s, repeats: 0.4)
    monkeypatch.setattr(bl, "confidence_indicator", lambda *a, **k: ind)
    monkeypatch.setattr(bl, "_engine", lambda quick, preset="sornette2015", reference_cache=None:
                        {"engine_fits_per_s_per_core": 2000.0})
    monkeypatch.setitem(sys.modules, "lppls", None)      # `import lppls` raises ImportError


def test_without_lppls_the_figures_are_reported_and_the_comparison_skipped(quick_parts, capsys):
    rc = bl.main(["--json"])
    out, err = capsys.readouterr()
    assert rc == 0
    d = json.loads(out)
    assert d["fit_s"] == 0.02 and d["fit_with_build_s"] == 0.4 and d["indicator_fits"] == 920
    assert d["engine_fits_per_s_per_core"] == 2000.0
    assert d["lppls_comparison"].startswith("comparison with the lppls package skipped")
    assert "lppls_fit_s" not in d and "fit_speedup_vs_lppls_best_of_25" not in d
    assert "skipped" in err and "pip install -e '.[bench]'" in err


def test_make_bench_installs_the_bench_extra(tmp_path):
    """`make bench` on a fresh machine installs the bench extra before the benchmarks."""
    import shutil
    import subprocess
    from pathlib import Path

    if shutil.which("make") is None:
        pytest.skip("no make on this machine")
    root = Path(__file__).resolve().parents[1]
    cmds = subprocess.run(["make", "-n", "-B", "-C", str(root), "bench", f"VENV={tmp_path / 'v'}"],
                          capture_output=True, text=True, check=True).stdout.splitlines()
    install = [i for i, c in enumerate(cmds) if "pip install" in c and ("[bench]" in c or ",bench]" in c)]
    first_bench = next(i for i, c in enumerate(cmds) if "-m bench." in c)
    assert install and install[0] < first_bench


def test_unknown_filter_preset_one_line_exit_2(capsys):
    rc = bl.main(["--engine-only", "--quick", "--filter", "nope"])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "unknown filter preset 'nope'" in err


def test_filter_preset_reaches_the_engine_figures(monkeypatch, capsys):
    seen = []

    def engine(quick, preset="sornette2015", reference_cache=None):
        seen.append(preset)
        return {"filter": preset, "engine_fits_per_s_per_core": 1.0}

    monkeypatch.setattr(bl, "_engine", engine)
    for name in ("legacy", "lppls", "sornette2015"):
        assert bl.main(["--engine-only", "--json", "--filter", name]) == 0
        assert json.loads(capsys.readouterr().out)["filter"] == name
    assert seen == ["legacy", "lppls", "sornette2015"]
