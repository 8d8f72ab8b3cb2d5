"""`faultcast reproduce` never damages a complete report: a run works in a fresh folder and
swaps in at the end; an interrupted or failed run goes beside a complete report; study
folders never mix two runs' files; SIGINT/SIGTERM stop a run (CasADi solves included)
at once with exit 130/143. Stand-in studies keep these fast."""
from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from toolbox.report import reproduce as rp

ROOT = Path(__file__).resolve().parents[1]

VERSIONED = '''
"""Writes one file every run and one named after the run (counted in RUN_FILE)."""
import os
from pathlib import Path
import pandas as pd
from toolbox.report.document import StudyReport

TITLE = "Stand-in versioned study"

def run(out_dir, quick=False, progress=None):
    counter = Path(os.environ["FC_RUN_FILE"])
    n = int(counter.read_text()) + 1 if counter.exists() else 1
    counter.write_text(str(n))
    (out_dir / "always.csv").write_text(f"run\\n{n}\\n")
    (out_dir / f"only_run{n}.csv").write_text("x\\n1\\n")
    return StudyReport("versioned", TITLE).table("Run", pd.DataFrame({"run": [n]}))
'''

BROKEN = '''
TITLE = "Stand-in broken study"

def run(out_dir, quick=False, progress=None):
    (out_dir / "partial.csv").write_text("a\\n1\\n")
    raise RuntimeError("deliberate failure")
'''

INTERRUPTED = '''
TITLE = "Stand-in interrupted study"

def run(out_dir, quick=False, progress=None):
    (out_dir / "half.csv").write_text("a\\n")
    raise KeyboardInterrupt
'''

# Like the LPPL fits: many IPOPT solves, a failed solve (which is what CasADi makes of a
# KeyboardInterrupt) is skipped and the loop goes on.
SOLVER_LOOP = '''
import time
import casadi as ca
from toolbox.report.document import StudyReport

TITLE = "Stand-in solver loop"

def run(out_dir, quick=False, progress=None):
    n = 200
    x = ca.MX.sym("x", n)
    f = ca.sum1(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2)
    solver = ca.nlpsol("S", "ipopt", {"x": x, "f": f},
                       {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
                        "ipopt.tol": 1e-14, "ipopt.max_iter": 5000})
    solver(x0=[-1.2] * n)
    (out_dir / "started").write_text("1")
    t0 = time.monotonic()
    failed = 0
    while time.monotonic() - t0 < 60.0:
        try:
            solver(x0=[-1.2] * n)
        except Exception:
            pass
        if not solver.stats()["success"]:
            failed += 1
    return StudyReport("loop", TITLE).text(f"{failed} failed solves")
'''

GOOD = '''
import pandas as pd
from toolbox.report.document import StudyReport

TITLE = "Stand-in good study"

def run(out_dir, quick=False, progress=None):
    (out_dir / "good.csv").write_text("a\\n1\\n")
    return StudyReport("good", TITLE).table("Good", pd.DataFrame({"a": [1]}))
'''


@pytest.fixture
def mods(tmp_path, monkeypatch):
    root = tmp_path / "mods"
    pkg = root / "fcout"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    for name, src in dict(versioned=VERSIONED, broken=BROKEN, interrupted=INTERRUPTED,
                          loop=SOLVER_LOOP, good=GOOD).items():
        (pkg / f"{name}.py").write_text(textwrap.dedent(src))
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.setenv("FC_RUN_FILE", str(tmp_path / "runs.txt"))
    yield root
    for mod in [m for m in sys.modules if m == "fcout" or m.startswith("fcout.")]:
        del sys.modules[mod]


def _run(out, *names):
    return rp.reproduce(out, studies=[f"fcout.{n}" for n in names], benches=[], log=io.StringIO())


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def _no_leftovers(out: Path) -> None:
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")], list(out.iterdir())


def test_study_folders_never_mix_files_of_two_runs(mods, tmp_path):
    out = tmp_path / "out"
    _run(out, "versioned")
    assert sorted(p.name for p in (out / "versioned").iterdir()) == ["always.csv", "only_run1.csv"]
    res = _run(out, "versioned")
    assert res.ok and res.out_dir == out and res.kept_previous is None
    # the second run replaced the folder as a whole: nothing of run 1 is left in it
    assert sorted(p.name for p in (out / "versioned").iterdir()) == ["always.csv", "only_run2.csv"]
    assert (out / "versioned" / "always.csv").read_text() == "run\n2\n"
    assert re.search(r"\|\s+2 \|", (out / "report.md").read_text())
    _no_leftovers(out)


def test_interrupted_second_run_keeps_the_complete_report(mods, tmp_path):
    out = tmp_path / "out"
    first = _run(out, "versioned", "good")
    assert first.ok
    before = _snapshot(out)
    with pytest.raises(KeyboardInterrupt) as info:
        _run(out, "versioned", "interrupted", "good")
    # report.md, report.html and every study folder are still the first run's
    assert {k: v for k, v in _snapshot(out).items() if not k.startswith("interrupted-")} == before
    res = info.value.result
    assert res.interrupted and res.kept_previous == out / "report.html"
    assert res.out_dir.parent == out and res.out_dir.name.startswith("interrupted-")
    md = res.report_md.read_text()
    assert "interrupted" in md and "- result: FAILED" in md
    # what the interrupted run wrote is kept beside, folder by folder
    assert (res.out_dir / "versioned" / "only_run2.csv").is_file()
    assert (res.out_dir / "interrupted" / "half.csv").is_file()
    assert not (res.out_dir / "good").exists()  # the study after the interrupt did not run
    _no_leftovers(out)


def test_failed_run_goes_beside_a_complete_report_and_a_complete_run_replaces_it(mods, tmp_path):
    out = tmp_path / "out"
    assert _run(out, "good").ok
    before = _snapshot(out)
    res = _run(out, "good", "broken")
    assert not res.ok and res.out_dir.name.startswith("failed-")
    assert {k: v for k, v in _snapshot(out).items() if not k.startswith("failed-")} == before
    assert (res.out_dir / "broken" / "partial.csv").is_file()
    msg = res.failure_message()
    assert str(res.report_html) in msg and f"previous complete report is kept as {out / 'report.html'}" in msg
    # with no complete report in place, a failed run's report goes in place (nothing to keep)
    other = tmp_path / "other"
    res = _run(other, "broken")
    assert res.out_dir == other and "- result: FAILED" in (other / "report.md").read_text()
    # and a complete run then replaces it, study folders included
    res = _run(other, "good")
    assert res.ok and res.out_dir == other and rp.report_is_complete(other / "report.md")
    _no_leftovers(other)


DRIVER = '''
import sys
sys.path.insert(0, {mods!r})
import toolbox.cli as cli
import toolbox.report.reproduce as rp
rp.STUDY_MODULES = ("fcout.good", "fcout.loop")
rp.BENCH_MODULES = ()
cli.COMMAND_MODULES = ["toolbox.cli.report"]
sys.exit(cli.main(["reproduce", "--out", {out!r}]))
'''


@pytest.mark.parametrize("signum, code, word", [(signal.SIGINT, 130, "SIGINT"),
                                                (signal.SIGTERM, 143, "SIGTERM")])
def test_signal_stops_a_run_inside_casadi_solves_at_once(mods, tmp_path, signum, code, word):
    out = tmp_path / "out"
    complete = _run(out, "good")  # a complete report the interrupted run must not replace
    assert complete.ok
    before = _snapshot(out)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", DRIVER.format(mods=str(mods), out=str(out))],
                            cwd=str(ROOT), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob(".reproduce-*/loop/started")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the solver loop never started"
            time.sleep(0.05)
        time.sleep(0.5)  # well inside the loop of solves
        t_sig = time.monotonic()
        proc.send_signal(signum)
        so, se = proc.communicate(timeout=30)
        stop_s = time.monotonic() - t_sig
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == code, se
    # the loop would go on for 60 s; it stops within a few seconds even on a busy machine
    # (the 2-second figure is measured on an idle one, see the report)
    assert stop_s < 8.0, stop_s
    last = se.strip().splitlines()[-1]
    assert last.startswith(f"faultcast: interrupted ({word}); the report of what ran is {out}/interrupted-")
    assert f"(the complete report {out / 'report.html'} is kept)" in last
    assert {k: v for k, v in _snapshot(out).items() if not k.startswith("interrupted-")} == before
    beside = [p for p in out.iterdir() if p.name.startswith("interrupted-")]
    assert len(beside) == 1 and "interrupted" in (beside[0] / "report.md").read_text()
    _no_leftovers(out)
