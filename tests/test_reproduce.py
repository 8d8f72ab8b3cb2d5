"""`faultcast reproduce` with stand-in studies and benchmarks written to a tmp folder."""
from __future__ import annotations

import base64
import io
import json
import sys
import textwrap
from html.parser import HTMLParser
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

import toolbox.cli as cli  # noqa: E402
from toolbox.report import provenance, render, runner  # noqa: E402
from toolbox.report import reproduce as rp  # noqa: E402
from toolbox.errors import InputError  # noqa: E402
from toolbox.report.document import (Difference, StudyReport, Text, check_axis_labels,  # noqa: E402
                                     format_value, frame_to_html, frame_to_markdown, is_difference)
from toolbox.report.markup import markdown_to_html, shift_headings  # noqa: E402

GOOD = '''
"""Stand-in study: one table beside the source, two PNGs with labelled axes."""
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from toolbox.report.document import StudyReport

TITLE = "Stand-in detection study"
CALLS = []

def run(out_dir, quick=False, progress=None):
    CALLS.append({"out_dir": str(out_dir), "quick": quick, "progress": progress})
    rep = StudyReport("standin_good", TITLE)
    rep.text("# Setting\\n\\nWe ran **%d** runs." % (3 if quick else 30))
    frame = pd.DataFrame({"fault": ["F1", "F2", "F3"], "source (s)": [5.2, 5.1, np.nan],
                          "ours (s)": [5.25, 5.1, 5.3]}).set_index("fault")
    frame.to_csv(out_dir / "detection.csv")
    rep.table("Detection times: source beside ours", frame)
    rep.table("Counts", pd.DataFrame({"n": [1, 2]}))
    t = np.linspace(0.0, 30.0, 61)
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.plot(t, np.sin(t))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("residual (deg)")
    rep.savefig("Residual after a fault", fig, out_dir, "residual.png")
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.plot(t, t ** 2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("I(k) (-)")
    (out_dir / "figs").mkdir(exist_ok=True)
    fig.savefig(out_dir / "figs" / "stat.png")
    plt.close(fig)
    rep.figure("Test statistic", "figs/stat.png")
    rep.text("### Where we differ: detection of F3\\n\\nThe source gives no F3 figure; "
             "we detect it at 5.3 s.")
    rep.difference("Our window is 5 samples, the source's *5 seconds*.")
    return rep
'''

BAD = '''
TITLE = "Stand-in broken study"

def run(out_dir, quick=False, progress=None):
    (out_dir / "partial.csv").write_text("a\\n1\\n")
    raise RuntimeError("deliberate failure in the stand-in")
'''

CACHED = '''
"""Stand-in study with a long run kept in its cache folder."""
import pandas as pd
from toolbox.report.document import StudyReport

TITLE = "Stand-in cached study"

def run(out_dir, quick=False, progress=None, cache_dir=None):
    runs = out_dir if cache_dir is None else cache_dir
    runs.mkdir(parents=True, exist_ok=True)
    f = runs / "long_run.txt"
    resumed = f.is_file()
    if not resumed:
        f.write_text("42")
    rep = StudyReport("cached", TITLE)
    rep.table("Long run", pd.DataFrame({"value": [int(f.read_text())], "resumed": [resumed]}))
    return rep
'''

NOFIG = '''
from toolbox.report.document import StudyReport
TITLE = "Stand-in study naming a figure it never wrote"

def run(out_dir, quick=False, progress=None):
    return StudyReport("standin_nofig", TITLE).text("hello").figure("Ghost", "ghost.png")
'''

WRONG = '''
TITLE = "Stand-in study returning a dict"

def run(out_dir, quick=False, progress=None):
    return {"not": "a report"}
'''

BADIMPORT = '''
raise ImportError("needs a package that is not installed")
'''

INTERRUPT = '''
TITLE = "Stand-in interrupted"

def run(out_dir, quick=False, progress=None):
    raise KeyboardInterrupt
'''

BENCH = '''
def measure(quick=False):
    return {"quick": quick, "median_s": 0.0125, "ratio": {"casadi_vs_numpy": 3.5}}
'''

BENCH_BAD = '''
def measure(quick=False):
    raise ValueError("bench exploded")
'''


@pytest.fixture
def standins(tmp_path, monkeypatch):
    """A package of stand-in studies and benchmarks importable as ``fcstandin.*``."""
    root = tmp_path / "mods"
    pkg = root / "fcstandin"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    for name, src in dict(good=GOOD, bad=BAD, nofig=NOFIG, wrong=WRONG, badimport=BADIMPORT,
                          interrupt=INTERRUPT, bench_ok=BENCH, bench_bad=BENCH_BAD, cached=CACHED).items():
        (pkg / f"{name}.py").write_text(textwrap.dedent(src))
    monkeypatch.syspath_prepend(str(root))
    yield "fcstandin"
    for mod in [m for m in sys.modules if m == "fcstandin" or m.startswith("fcstandin.")]:
        del sys.modules[mod]


class _Page(HTMLParser):
    """Collect tables (caption, header, rows), images, figure captions, ids and texts."""

    def __init__(self):
        super().__init__()
        self.tables, self.images, self.figcaptions, self.ids = [], [], [], {}
        self.fails, self._stack, self._cell, self._row = [], [], None, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self._stack.append(tag)
        if "id" in a:
            self.ids[a["id"]] = tag
        if tag == "table":
            self.tables.append({"caption": "", "header": [], "rows": []})
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th", "caption", "figcaption"):
            self._cell = ""
        elif tag == "img":
            self.images.append(a)
        elif tag == "div" and a.get("class") == "fail":
            self.fails.append("")

    def handle_endtag(self, tag):
        if self._stack and self._stack[-1] == tag:
            self._stack.pop()
        if tag in ("td", "th") and self._row is not None:
            self._row.append(self._cell.strip())
            self._cell = None
        elif tag == "caption":
            self.tables[-1]["caption"] = self._cell.strip()
            self._cell = None
        elif tag == "figcaption":
            self.figcaptions.append(self._cell.strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            t = self.tables[-1]
            if "thead" in self._stack:
                t["header"] = self._row
            else:
                t["rows"].append(self._row)
            self._row = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data
        if "div" in self._stack and self.fails:
            self.fails[-1] += data


def _parse(html_text):
    page = _Page()
    page.feed(html_text)
    page.close()
    return page


def _section(html_text, start_id, end_id):
    i = html_text.index(f'id="{start_id}"')
    j = html_text.index(f'id="{end_id}"', i)
    return html_text[i:j]


def test_report_has_every_table_and_image_and_marks_the_failed_study(standins, tmp_path):
    out = tmp_path / "out"
    log = io.StringIO()
    studies = [f"{standins}.good", f"{standins}.bad", f"{standins}.missing"]
    benches = [f"{standins}.bench_ok", f"{standins}.bench_missing"]
    res = rp.reproduce(out, quick=True, studies=studies, benches=benches, log=log)

    assert res.failed == [f"{standins}.bad", f"{standins}.missing"]
    assert not res.ok
    good, bad, missing = res.studies
    assert (good.status, bad.status, missing.status) == ("ok", "failed", "not available")
    assert "RuntimeError: deliberate failure in the stand-in" == bad.reason
    assert "not found" in missing.reason
    assert [b.status for b in res.benchmarks] == ["ok", "not available"]
    msg = res.failure_message()
    assert "\n" not in msg and "2 of 3 studies failed" in msg
    assert f"{standins}.bad (RuntimeError: deliberate failure" in msg and f"{standins}.missing" in msg
    # the study got quick, its own fresh folder (in the run's staging folder inside out,
    # moved to out/good at the end), and the progress flag
    calls = sys.modules[f"{standins}.good"].CALLS
    assert len(calls) == 1 and calls[0]["quick"] is True and calls[0]["progress"] is None
    ran_in = Path(calls[0]["out_dir"])
    assert ran_in.name == "good" and ran_in.parent.parent == out and not ran_in.exists()
    assert (out / "good" / "detection.csv").is_file() and good.out_dir == out / "good"
    # one progress line before and after each study
    lines = log.getvalue().splitlines()
    assert sum(f"{m} (quick) ..." in ln for ln in lines for m in studies) == 3
    assert any(f"{standins}.bad: FAILED" in ln for ln in lines)

    html_text = res.report_html.read_text(encoding="utf-8")
    page = _parse(html_text)
    rep = good.report
    # every table the good study made is in the HTML, with its caption, header and cells
    for tab in rep.tables:
        hits = [t for t in page.tables if t["caption"] == tab.caption]
        assert len(hits) == 1, tab.caption
        assert len(hits[0]["rows"]) == len(tab.frame)
    det = next(t for t in page.tables if t["caption"].startswith("Detection times"))
    assert det["header"] == ["fault", "source (s)", "ours (s)"]
    assert det["rows"][2] == ["F3", "\u2014", "5.3"]
    counts = next(t for t in page.tables if t["caption"] == "Counts")
    assert counts["header"] == ["n"] and counts["rows"] == [["1"], ["2"]]  # no 0..n-1 index
    # every figure it named is embedded, byte for byte, with its caption
    assert len(rep.figures) == 2
    srcs = [im["src"] for im in page.images]
    for fig in rep.figures:
        png = (out / "good" / fig.path).read_bytes()
        uri = "data:image/png;base64," + base64.b64encode(png).decode()
        assert srcs.count(uri) == 1
        assert fig.caption in page.figcaptions
        assert any(im.get("alt") == fig.caption for im in page.images)
    for im in page.images:
        assert base64.b64decode(im["src"].split(",", 1)[1])[:8] == runner.PNG_SIGNATURE
    # the failed and the missing studies are marked, with the reason
    assert any("Study failed" in f and "deliberate failure in the stand-in" in f for f in page.fails)
    assert any("Study not available" in f and "not found" in f for f in page.fails)
    bad_sec = _section(html_text, "study-bad", "study-missing")
    assert "deliberate failure" in bad_sec and "traceback" in bad_sec
    # differences: gathered in their own section, not inline
    diff_sec = _section(html_text, "differences", "benchmarks")
    assert "detection of F3" in diff_sec and "<em>5 seconds</em>" in diff_sec
    good_sec = _section(html_text, "study-good", "study-bad")
    assert "detection of F3" not in good_sec and 'href="#diff-good"' in good_sec
    assert "<h3>Setting</h3>" in good_sec  # headings nest under the study's h2
    # benchmark figures
    bench_sec = _section(html_text, "benchmarks", "provenance")
    bench_tab = next(t for t in page.tables if t["caption"] == f"Figures of {standins}.bench_ok")
    assert ["ratio.casadi_vs_numpy", "3.5"] in bench_tab["rows"] and ["quick", "yes"] in bench_tab["rows"]
    assert "bench_missing" in bench_sec and "not available" in bench_sec
    # header
    assert "mode: quick" in html_text and "total time:" in html_text and "faultcast version:" in html_text

    md = res.report_md.read_text(encoding="utf-8")
    assert "**Detection times: source beside ours**" in md
    assert "| F3      |            \u2014 |        5.3 |" in md
    for fig in rep.figures:
        assert f"![{fig.caption}](good/{fig.path})" in md
    assert "deliberate failure in the stand-in" in md
    assert md.index("detection of F3") > md.index("## Where we differ from the source")
    # the partial output of the failed study is kept
    assert (out / "bad" / "partial.csv").read_text() == "a\n1\n"


def test_bad_reports_are_failures_not_crashes(standins, tmp_path):
    names = [f"{standins}.{n}" for n in ("nofig", "wrong", "badimport", "good")]
    res = rp.reproduce(tmp_path / "o", studies=names, benches=[f"{standins}.bench_bad"], log=io.StringIO())
    st = {s.name: s for s in res.studies}
    assert st["nofig"].status == "failed" and "ghost.png was not written" in st["nofig"].reason
    assert st["wrong"].status == "failed" and "not a StudyReport" in st["wrong"].reason
    assert st["badimport"].status == "failed"
    assert "import failed: ImportError: needs a package" in st["badimport"].reason
    assert st["good"].status == "ok"
    assert res.benchmarks[0].status == "failed" and res.benchmarks[0].reason == "ValueError: bench exploded"
    assert f"{standins}.bench_bad" in res.failed
    html_text = res.report_html.read_text()
    page = _parse(html_text)
    assert "Figure not shown (Ghost)" in html_text  # the text it did give is kept
    assert "hello" in _section(html_text, "study-nofig", "study-wrong")
    assert len(page.images) == 2  # only the good study's figures


def test_interrupt_still_writes_the_report(standins, tmp_path):
    names = [f"{standins}.good", f"{standins}.interrupt", f"{standins}.bad"]
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(tmp_path / "o", studies=names, benches=[], log=io.StringIO())
    md = (tmp_path / "o" / "report.md").read_text()
    assert "interrupted" in md and "Detection times" in md
    assert "deliberate failure" not in md  # the study after the interrupt did not run


def _cli(monkeypatch, capsys, argv):
    monkeypatch.setattr(cli, "COMMAND_MODULES", ["toolbox.cli.report"])
    rc = cli.main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_cli_exit_status_messages_and_json(standins, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(rp, "STUDY_MODULES", (f"{standins}.good", f"{standins}.bad"))
    monkeypatch.setattr(rp, "BENCH_MODULES", (f"{standins}.bench_ok",))
    out = tmp_path / "r"
    rc, so, se = _cli(monkeypatch, capsys, ["reproduce", "--out", str(out), "--quick"])
    assert rc == 1
    assert f"report: {out / 'report.html'}" in so
    last = se.strip().splitlines()[-1]
    assert last.startswith("faultcast: reproduce: 1 of 2 studies failed: fcstandin.bad (RuntimeError")
    assert str(out / "report.html") in last

    rc, so, se = _cli(monkeypatch, capsys, ["reproduce", "--out", str(out), "--only", "good", "bench", "--json"])
    assert rc == 0
    obj = json.loads(so)  # one JSON object, nothing else on stdout
    assert obj["ok"] and obj["failed"] == [] and obj["quick"] is False
    assert [s["status"] for s in obj["studies"]] == ["ok", "not run"]
    assert obj["studies"][0]["tables"] == 2 and obj["studies"][0]["figures"] == 2
    assert obj["benchmarks"][0]["figures"]["ratio"]["casadi_vs_numpy"] == 3.5
    assert sys.modules[f"{standins}.good"].CALLS[-1]["quick"] is False

    rc, so, se = _cli(monkeypatch, capsys, ["demo", "--out", str(tmp_path / "d")])
    assert rc == 1 and "mode: quick" in (tmp_path / "d" / "report.md").read_text()
    assert sys.modules[f"{standins}.good"].CALLS[-1]["quick"] is True


def test_cli_bad_arguments_exit_2_with_one_line(standins, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(rp, "STUDY_MODULES", (f"{standins}.good",))
    monkeypatch.setattr(rp, "BENCH_MODULES", ())
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    cases = [["reproduce"], ["reproduce", "--out"], ["reproduce", "--out", str(afile)],
             ["reproduce", "--out", str(afile / "sub")], ["reproduce", "--out", str(tmp_path / "x"), "--only", "nope"],
             ["reproduce", "--out", ""], ["demo"], ["reproduce", "--out", str(tmp_path / "x"), "--bogus"]]
    for argv in cases:
        rc, so, se = _cli(monkeypatch, capsys, argv)
        assert rc == 2, argv
        assert so == "" and len(se.strip().splitlines()) == 1, (argv, se)
    assert afile.read_text() == "keep me"
    assert not (tmp_path / "x").exists()  # a bad --only is caught before anything is written
    rc, so, se = _cli(monkeypatch, capsys, ["reproduce", "--out", str(afile)])
    assert "exists and is not a folder" in se


def test_nothing_outside_out_is_touched(standins, tmp_path):
    out = tmp_path / "deep" / "out"
    (tmp_path / "sibling.txt").write_text("sibling")
    out.mkdir(parents=True)
    (out / "mine.txt").write_text("user file")
    before = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*") if out not in p.parents and p != out
              and "mods" not in p.parts}
    rp.reproduce(out, studies=[f"{standins}.good"], benches=[], log=io.StringIO())
    after = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*") if out not in p.parents and p != out
             and "mods" not in p.parts and "__pycache__" not in p.parts}
    assert {p: before[p] for p in after} == after and set(after) == {p for p in before if "__pycache__" not in p.parts}
    assert (out / "mine.txt").read_text() == "user file"
    assert sorted(p.name for p in out.iterdir()) == ["good", "mine.txt", "report.html", "report.md"]


def test_cache_keeps_long_runs_between_reproductions(standins, tmp_path, monkeypatch, capsys):
    cache = tmp_path / "cache"
    mods = [f"{standins}.cached", f"{standins}.good"]
    rp.reproduce(tmp_path / "a", studies=mods, benches=[], log=io.StringIO(), cache=cache)
    assert (cache / "cached" / "long_run.txt").read_text() == "42"
    assert not (tmp_path / "a" / "cached" / "long_run.txt").exists()
    assert sorted(p.name for p in cache.iterdir()) == ["cached"]  # only studies that take a cache_dir
    res = rp.reproduce(tmp_path / "b", studies=mods, benches=[], log=io.StringIO(), cache=cache)
    tab = next(b.frame for o in res.studies if o.name == "cached" for b in o.report.blocks if hasattr(b, "frame"))
    assert bool(tab["resumed"].iloc[0]) is True
    # without a cache the run stays inside its own folder
    rp.reproduce(tmp_path / "c", studies=mods, benches=[], log=io.StringIO())
    assert (tmp_path / "c" / "cached" / "long_run.txt").is_file()
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="cannot create the cache folder"):
        rp.reproduce(tmp_path / "d", studies=mods, benches=[], log=io.StringIO(), cache=tmp_path / "file" / "sub")
    assert not (tmp_path / "d").exists()  # refused before anything was written


def test_provenance_reads_data_readmes(tmp_path, monkeypatch):
    root = tmp_path / "proj"
    (root / "data").mkdir(parents=True)
    (root / "data" / "README.md").write_text("# Data\n\nS&P 500 daily closes from FRED.\n")
    (root / "data" / "sp500.csv").write_text("date,close\n1985-01-02,165.37\n")
    text = provenance.provenance_markdown(root)
    assert "S&P 500 daily closes from FRED." in text and "#### Data" in text
    assert "data/sp500.csv" in text and "README_macro" not in text.split("### Data files")[1]
    import hashlib
    assert hashlib.sha256(b"date,close\n1985-01-02,165.37\n").hexdigest()[:16] in text
    empty = provenance.provenance_markdown(tmp_path / "nothing")
    assert "No data description was found" in empty


# ---------------------------------------------------------------- renderers


def test_markdown_table_nan_index_and_alignment():
    df = pd.DataFrame({"name": ["a|b", None], "x": [1.23456, np.nan], "n": [3, 4]})
    md = frame_to_markdown(df)
    assert md.splitlines() == [
        "| name   |      x |   n |",
        "|:-------|-------:|----:|",
        "| a\\|b   | 1.2346 |   3 |",
        "| \u2014      |      \u2014 |   4 |",
    ]
    # a named index is a column; an unnamed non-default index too; the default range is not
    named = frame_to_markdown(df.set_index("n"))
    assert named.splitlines()[0].startswith("|   n | name")
    labels = frame_to_markdown(pd.DataFrame({"v": [1.5, 2.5]}, index=["F1", "F2"]))
    assert labels.splitlines()[0] == "|    |   v |" and "| F1 | 1.5 |" in labels
    shifted = frame_to_markdown(pd.DataFrame({"v": [1, 2]}, index=pd.RangeIndex(1, 3)))
    assert "|  1 |   1 |" in shifted
    mi = pd.DataFrame([[1.0, np.nan]], columns=pd.MultiIndex.from_tuples([("A", "src"), ("A", "ours")]),
                      index=pd.MultiIndex.from_tuples([("S&P", 1987)], names=["index", "year"]))
    lines = frame_to_markdown(mi).splitlines()
    assert [c.strip() for c in lines[0].split("|")[1:-1]] == ["index", "year", "A / src", "A / ours"]
    assert lines[2].split("|")[1:-1] == [" S&P     ", "   1987 ", "         1 ", "          \u2014 "]
    assert frame_to_markdown(pd.Series([1, 2], name="s")).splitlines()[2] == "|   1 |"
    assert "more rows not shown" in frame_to_markdown(pd.DataFrame({"v": range(10)}), max_rows=3)
    with pytest.raises(InputError):
        frame_to_markdown([[1, 2]])


def test_value_formatting():
    assert [format_value(v) for v in (317.8275, 2001.0874, 0.126, 5.0, -0.0, 1e-6, 1.5e10, np.inf)] == \
        ["317.8275", "2001.0874", "0.126", "5", "0", "1e-6", "1.5e10", "inf"]
    assert [format_value(v) for v in (np.nan, None, pd.NA, pd.NaT, np.int64(7), True, np.bool_(False))] == \
        ["\u2014"] * 4 + ["7", "yes", "no"]
    assert format_value(pd.Timestamp("1987-10-19")) == "1987-10-19"


def test_html_table_and_text_escape_markup():
    html_text = frame_to_html(pd.DataFrame({"<b>": ["<script>x</script>"]}), caption="A & *B*")
    assert "<script>" not in html_text and "&lt;script&gt;" in html_text
    assert "<caption>A &amp; <em>B</em></caption>" in html_text
    out = markdown_to_html("## T\n\n<i>raw</i> `a<b` [link](https://x.org) [js](javascript:alert(1))\n\n- one\n- two")
    assert "<h2>T</h2>" in out and "&lt;i&gt;raw&lt;/i&gt;" in out and "<code>a&lt;b</code>" in out
    assert '<a href="https://x.org">link</a>' in out and 'href="javascript' not in out
    assert "<ul>\n<li>one</li>\n<li>two</li>\n</ul>" in out
    assert shift_headings("# A\n```\n# not a heading\n```\n## B", 3) == "### A\n```\n# not a heading\n```\n#### B"


def test_difference_conventions_and_savefig_checks_labels(tmp_path):
    assert is_difference(Text("\n### Where we differ: thresholds\nbecause..."))
    assert is_difference(Difference("anything"))
    assert not is_difference(Text("We do not say where we differ here."))
    assert not is_difference(Text("### Results"))
    rep = StudyReport("s", "S").text("## where we differ from the source\nx").difference("y").text("z")
    assert len(rep.differences) == 2
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("time (s)")
    with pytest.raises(InputError, match="no y axis label"):
        rep.savefig("unlabelled", fig, tmp_path, "f.png")
    ax.set_ylabel("alt (ft)")
    with pytest.raises(InputError):
        rep.savefig("outside", fig, tmp_path, "../f.png")
    rep.savefig("labelled", fig, tmp_path, "sub/f.png")
    plt.close(fig)
    assert (tmp_path / "sub" / "f.png").read_bytes()[:8] == runner.PNG_SIGNATURE
    assert rep.figures[-1].path == "sub/f.png"
    check_axis_labels(plt.figure())  # an empty figure has nothing to label


def test_header_flags_a_run_over_its_time_target(tmp_path):
    def result(quick, elapsed, only=()):
        return runner.ReproduceResult(tmp_path, tmp_path / "r.md", tmp_path / "r.html", quick,
                                  "2026-01-01T00:00:00Z", elapsed, "0", (), (), only)
    assert "over the 3-minute target of a quick run" in render._time_note(result(True, 181.0))
    assert render._time_note(result(True, 179.0)) == ""
    assert "20-minute target of a full run" in render._time_note(result(False, 1300.0))
    assert render._time_note(result(True, 500.0, ("good",))) == ""  # partial runs have no target
    # with studies beyond the source, the target is the source's studies' and the parts are listed
    src = runner.StudyOutcome("studies.ews", "ews", "EWS", runner.OK, 300.0)
    beyond = runner.StudyOutcome("studies.lppl_backtest", "lppl_backtest", "LPPL", runner.OK, 1500.0)
    bench = runner.BenchOutcome("bench.f16", runner.OK, 100.0)
    r = runner.ReproduceResult(tmp_path, tmp_path / "r.md", tmp_path / "r.html", False, "2026-01-01T00:00:00Z",
                               1900.0, "0", (src, beyond), (bench,))
    note = render._time_note(r)
    assert "the source's studies 300 s, within the 20-minute target of a full run" in note
    assert "the studies beyond the source 1500 s; the benchmarks 100 s" in note
    assert "the whole run 1900 s, over that target" in note      # the whole run is checked too
    r3 = runner.ReproduceResult(tmp_path, tmp_path / "r.md", tmp_path / "r.html", False, "2026-01-01T00:00:00Z",
                                1150.0, "0", (src, beyond), ())
    assert "the whole run 1150 s, within that target" in render._time_note(r3)
    slow = runner.StudyOutcome("studies.ews", "ews", "EWS", runner.OK, 1300.0)
    r2 = runner.ReproduceResult(tmp_path, tmp_path / "r.md", tmp_path / "r.html", False, "2026-01-01T00:00:00Z",
                                2800.0, "0", (slow, beyond), ())
    assert "1300 s, over the 20-minute target" in render._time_note(r2)


def _assert_report_complete(res):
    """Every table and figure of every study that ran is in the HTML (figures byte for
    byte) and linked from the Markdown."""
    html_text = res.report_html.read_text(encoding="utf-8")
    md = res.report_md.read_text(encoding="utf-8")
    page = _parse(html_text)
    captions = [t["caption"] for t in page.tables]
    srcs = [im["src"] for im in page.images]
    for s in res.studies:
        if s.report is None:
            continue
        for tab in s.report.tables:
            assert tab.caption in captions, (s.module, tab.caption)
        for fig in s.report.figures:
            png = runner.resolve_figure(fig, s.out_dir).read_bytes()
            assert "data:image/png;base64," + base64.b64encode(png).decode() in srcs, (s.module, fig.caption)
            assert fig.caption in page.figcaptions
            rel = runner.resolve_figure(fig, s.out_dir).resolve().relative_to(res.out_dir.resolve()).as_posix()
            assert f"]({rel})" in md


def test_report_complete_helper_on_standins(standins, tmp_path):
    res = rp.reproduce(tmp_path / "o", studies=[f"{standins}.good"], benches=[], log=io.StringIO())
    _assert_report_complete(res)
    assert len(_parse(res.report_html.read_text()).images) == 2


def test_quick_run_of_the_real_studies(tmp_path):
    """The CI check: `reproduce --quick` on the shipped data, every study ok."""
    res = rp.reproduce(tmp_path / "report", quick=True, log=io.StringIO())
    assert [s.module for s in res.studies] == list(rp.STUDY_MODULES)
    assert res.failed == [], res.failure_message()
    assert all(s.report.tables for s in res.studies), "every study puts a table beside the source"
    _assert_report_complete(res)


def test_pipe_tables_in_text_blocks_become_html_tables():
    md = frame_to_markdown(pd.DataFrame({"a|b": ["x|y", "z"], "v": [1.5, np.nan]}))
    page = _parse(markdown_to_html("intro\n\n" + md + "\n\n[q](http://a.org/?b=1&c=2)"))
    assert page.tables == [{"caption": "", "header": ["a|b", "v"], "rows": [["x|y", "1.5"], ["z", "\u2014"]]}]
    assert 'href="http://a.org/?b=1&amp;c=2"' in markdown_to_html("[q](http://a.org/?b=1&c=2)")
    assert "<table>" not in markdown_to_html("| not | a table\nplain")
