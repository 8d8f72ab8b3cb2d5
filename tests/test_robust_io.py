"""Output files, results folders and workers under failure: interrupted writes keep the
old file, a foreign or damaged chunk is refused naming the file, two runs never share a
folder, a scheduler address that is not a dask scheduler fails fast, workers end with
their parent."""
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from toolbox.cli import main

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))

FLY = """
name = "test"
duration_s = 3
[flight]
vt_fps = 500
alt_ft = 15000
[turbulence]
severity = "light"
"""
LONG_FLY = FLY.replace("duration_s = 3", "duration_s = 120")
LPPL = ["lppl", "indicator", "--index", "sp500", "--start", "1987-01-02", "--end", "1987-10-16",
        "--window-max", "120", "--window-min", "81", "--day-step", "10", "--workers", "1",
        "--chunk-days", "5"]
STUDY = ["fdi", "study", "--faults", "F1", "--duration", "8", "--runs", "2", "--free-runs", "2",
         "--workers", "1", "--no-progress"]


def _scenario(tmp_path, text=FLY, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _cli(*argv, timeout=300, **kw):
    return subprocess.run([sys.executable, "-m", "toolbox", *argv], capture_output=True,
                          text=True, env=ENV, timeout=timeout, **kw)


def _said(err):
    """The message lines of stderr (notes such as a renamed flag's left out)."""
    return [ln for ln in err.splitlines() if "note:" not in ln]


def _children(pid):
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                st = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(st[1]) == pid:
                out.append(int(d))
    return out


def _alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class _Server:
    """A loopback TCP server that is not a dask scheduler: it greets with ``greeting``
    (bytes) or says nothing."""

    def __init__(self, greeting=None):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.greeting = greeting
        self.conns = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(c)
            if self.greeting:
                c.sendall(self.greeting)

    def close(self):
        for c in self.conns:
            c.close()
        self.sock.close()


# ------------------------------------------------------------------ safe writes
def test_fly_interrupted_while_writing_keeps_the_old_file(tmp_path, capsys, monkeypatch):
    out = tmp_path / "big.csv"
    good = "a good file from an earlier run\n" * 1000
    out.write_text(good)
    orig = pd.DataFrame.to_csv

    def cut(self, path_or_buf=None, *a, **k):
        text = orig(self, None, *a, **k)
        fh = path_or_buf if hasattr(path_or_buf, "write") else open(path_or_buf, "w")
        fh.write(text[:len(text) // 2])
        fh.flush()
        os.kill(os.getpid(), signal.SIGTERM)     # the signal arrives mid-write
        fh.write(text[len(text) // 2:])

    monkeypatch.setattr(pd.DataFrame, "to_csv", cut)
    rc = main(["fly", _scenario(tmp_path), "--save", str(out)])
    assert rc == 143
    assert out.read_text() == good
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_fly_plot_format_checked_before_flying_and_written_where_reported(tmp_path, capsys):
    path = _scenario(tmp_path)
    out = tmp_path / "o.csv"
    t0 = time.perf_counter()
    rc = main(["fly", path, "--save", str(out), "--plot", str(tmp_path / "b.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and ".csv is not an image format" in err and len(_said(err)) == 1
    assert not out.exists() and time.perf_counter() - t0 < 5      # nothing flown
    rc = main(["fly", path, "--save", str(out), "--plot", "/dev/full"])
    err = capsys.readouterr().err
    assert rc == 2 and "no space left" in err and len(_said(err)) == 1
    rc = main(["fly", path, "--save", str(out), "--plot", str(tmp_path / "noext"), "--json"])
    js = json.loads(capsys.readouterr().out)
    assert rc == 0 and js["plot"] == str(tmp_path / "noext")
    assert (tmp_path / "noext").read_bytes()[:4] == b"\x89PNG"
    assert not (tmp_path / "noext.png").exists()


def test_summaries_go_to_stderr_when_the_csv_is_stdout(tmp_path):
    r = _cli("fly", _scenario(tmp_path), "--save", "/dev/stdout")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("time_s,") and len(lines) == 301
    assert all(ln.count(",") == lines[0].count(",") for ln in lines)
    assert "flew 'test'" in r.stderr and "wrote /dev/stdout" in r.stderr
    r = _cli("fdi", "detect", "--fault", "F1", "--duration", "8", "--save", "/dev/stdout")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("time_s,") and len(lines) == 81
    assert "fdi detect: F1" in r.stderr and "chi-square test" in r.stderr


# ------------------------------------------------------------------ dask scheduler
def test_a_scheduler_address_that_is_no_dask_scheduler_fails_fast():
    pytest.importorskip("distributed")
    from toolbox.errors import InputError
    from toolbox.parallel import connect_scheduler

    silent = _Server()                                  # answers, says nothing
    text = _Server(b"SSH-2.0-OpenSSH_9.2\r\n")          # greets with text
    try:
        t0 = time.perf_counter()
        with pytest.raises(InputError, match="not a dask scheduler"):
            connect_scheduler(f"tcp://127.0.0.1:{silent.port}", timeout_s=1.0)
        assert time.perf_counter() - t0 < 3
        with pytest.raises(InputError, match="not a dask scheduler"):
            connect_scheduler(f"tcp://127.0.0.1:{text.port}", timeout_s=5.0)
        with pytest.raises(InputError, match="cannot connect"):
            connect_scheduler(f"tcp://127.0.0.1:{_free_port()}", timeout_s=5.0)
        with pytest.raises(InputError, match="not a scheduler address"):
            connect_scheduler("tcp://127.0.0.1", timeout_s=1.0)
    finally:
        silent.close()
        text.close()


@pytest.mark.slow
def test_lppl_scheduler_on_a_web_server_times_out_with_one_line(tmp_path):
    pytest.importorskip("distributed")
    port = _free_port()
    web = subprocess.Popen([sys.executable, "-m", "http.server", str(port), "--bind",
                            "127.0.0.1"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        t0 = time.perf_counter()
        r = _cli(*LPPL[:-4], "--chunk-days", "5", "--scheduler", f"tcp://127.0.0.1:{port}",
                 timeout=60)
        took = time.perf_counter() - t0
    finally:
        web.kill()
        web.wait()
    assert r.returncode == 2 and "not a dask scheduler" in r.stderr
    assert len(_said(r.stderr)) == 1 and 9 < took < 25
    assert "10 s" in r.stderr


@pytest.mark.parametrize("argv", [
    LPPL[:-4] + ["--chunk-days", "5"],
    ["lppl", "backtest", "--index", "sp500", "--quick", "--window-min", "125",
     "--window-max", "250"],
    STUDY[:-3],
])
def test_interrupts_work_while_connecting_and_garbage_is_one_line(tmp_path, argv):
    pytest.importorskip("distributed")
    silent = _Server()
    text = _Server(b"\xff" * 64)
    try:
        r = _cli(*argv, "--scheduler", f"tcp://127.0.0.1:{text.port}", timeout=60)
        assert r.returncode == 2 and "not a dask scheduler" in r.stderr, r.stderr
        assert len(_said(r.stderr)) == 1 and "MemoryError" not in r.stderr
        p = subprocess.Popen([sys.executable, "-m", "toolbox", *argv, "--scheduler",
                              f"tcp://127.0.0.1:{silent.port}"], env=ENV,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(1200):                      # until it is connected and waiting
            if silent.conns:
                break
            time.sleep(0.05)
        assert silent.conns, "never connected"
        t0 = time.perf_counter()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
        assert p.returncode == 130 and time.perf_counter() - t0 < 8, err
        assert "interrupted (SIGINT)" in err
    finally:
        silent.close()
        text.close()


def test_fly_runs_and_scan_take_resume_and_scheduler(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    path = _scenario(tmp_path)
    scan = ["lppl", "scan", "sp500", "djia", "--window-min", "125", "--window-max", "250",
            "--window-step", "25", "--json"]
    assert main(["fly", path, "--runs", "10", "--save", str(tmp_path / "local.csv")]) == 0
    capsys.readouterr()
    assert main(scan + ["--out", str(tmp_path / "scan")]) == 0
    local_scan = json.loads(capsys.readouterr().out)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert main(["fly", path, "--runs", "10", "--save", str(tmp_path / "dask.csv"),
                     "--scheduler", cluster.scheduler_address]) == 0
        assert main(scan + ["--scheduler", cluster.scheduler_address]) == 0
        dask_scan = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert (tmp_path / "local.csv").read_text() == (tmp_path / "dask.csv").read_text()
    assert dask_scan["ranking"] == local_scan["ranking"]
    # a scan continued from its folder fits nothing again and ranks the same
    assert main(scan + ["--resume", str(tmp_path / "scan")]) == 0
    assert json.loads(capsys.readouterr().out)["ranking"] == local_scan["ranking"]
    runs = json.loads((tmp_path / "scan" / "000_sp500" / "runs.json").read_text())
    assert len(runs) == 1                     # the resume computed nothing: no new run
    assert main(scan + ["--out", str(tmp_path / "scan")]) == 2
    assert "--resume" in capsys.readouterr().err


def test_fly_runs_interrupted_then_resumed_gives_the_same_csv(tmp_path):
    path = _scenario(tmp_path, FLY.replace("duration_s = 3", "duration_s = 10"))
    whole = _cli("fly", path, "--runs", "24", "--save", str(tmp_path / "whole.csv"))
    assert whole.returncode == 0, whole.stderr
    out = tmp_path / "cut.csv"
    parts = tmp_path / "cut.csv.parts"
    p = subprocess.Popen([sys.executable, "-m", "toolbox", "fly", path, "--runs", "24", "--save",
                          str(out)], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    for _ in range(1200):
        if len(list((parts / "chunks").glob("chunk-*.parquet"))) >= 1:
            break
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143 and f"--resume {parts}" in err, err
    assert not out.exists()
    again = _cli("fly", path, "--runs", "24", "--save", str(out))
    assert again.returncode == 2 and "--resume" in again.stderr
    r = _cli("fly", path, "--runs", "24", "--save", str(out), "--resume", str(parts))
    assert r.returncode == 0, r.stderr
    assert out.read_text() == (tmp_path / "whole.csv").read_text()
    assert not parts.exists()
    r = _cli("fly", path, "--runs", "25", "--save", str(out), "--resume",
             str(tmp_path / "whole.csv.parts"))
    assert r.returncode == 2


# ------------------------------------------------------------------ results folders
def test_two_lppl_runs_on_one_folder_the_second_is_refused(tmp_path):
    d = tmp_path / "res"
    steps = {"a": "10", "b": "20"}
    procs = {}
    for k, step in steps.items():
        procs[k] = subprocess.Popen([sys.executable, "-m", "toolbox", *LPPL, "--window-step", step,
                                     "--out", str(d), "--json"], env=ENV, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
        time.sleep(0.2)
    res = {k: (p.communicate(timeout=300), p.returncode) for k, p in procs.items()}
    ok = [k for k, (_, rc) in res.items() if rc == 0]
    assert len(ok) == 1, res                       # one run wins the folder
    (_, err), rc = res["b" if ok == ["a"] else "a"]
    assert rc == 2 and len(_said(err)) == 1
    assert "in use by another run" in err or "already holds results" in err
    # the folder holds the winner's run only: resuming it gives the winner's numbers
    r = _cli(*LPPL, "--window-step", steps[ok[0]], "--resume", str(d), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["pos_conf"] == json.loads(res[ok[0]][0][0])["pos_conf"]
    assert json.loads(r.stdout)["fits_computed"] == 0


def test_lppl_out_refuses_a_non_empty_folder(tmp_path, capsys):
    d = tmp_path / "res"
    d.mkdir()
    (d / "notes.txt").write_text("mine")
    assert main(LPPL + ["--window-step", "20", "--out", str(d)]) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and len(_said(err)) == 1
    assert sorted(p.name for p in d.iterdir()) == ["notes.txt"]


def test_a_foreign_lppl_chunk_or_damaged_file_is_refused_naming_it(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(LPPL + ["--window-step", "20", "--out", str(a)]) == 0
    assert main(LPPL + ["--window-step", "10", "--out", str(b)]) == 0
    capsys.readouterr()
    good = (a / "fits_00001.parquet").read_bytes()
    (a / "fits_00001.parquet").write_bytes((b / "fits_00001.parquet").read_bytes())
    assert main(LPPL + ["--window-step", "20", "--resume", str(a)]) == 2
    err = capsys.readouterr().err
    assert "fits_00001.parquet belongs to another run" in err and len(_said(err)) == 1
    (a / "fits_00001.parquet").write_bytes(good[:len(good) // 2])          # truncated
    assert main(LPPL + ["--window-step", "20", "--resume", str(a)]) == 2
    err = capsys.readouterr().err
    assert "fits_00001.parquet is unreadable" in err and len(_said(err)) == 1
    (a / "fits_00001.parquet").write_bytes(good)
    cfg = (a / "config.json").read_text()
    (a / "config.json").write_text(cfg[:len(cfg) // 2])
    assert main(LPPL + ["--window-step", "20", "--resume", str(a)]) == 2
    err = capsys.readouterr().err
    assert "config.json is unreadable" in err and len(_said(err)) == 1
    (a / "config.json").write_text(cfg)
    (a / "runs.json").write_text('"abc"')
    assert main(LPPL + ["--window-step", "20", "--resume", str(a)]) == 2
    err = capsys.readouterr().err
    assert "runs.json is not a run record" in err and len(_said(err)) == 1


def test_a_foreign_study_chunk_or_damaged_manifest_is_refused_naming_it(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(STUDY + ["--seed", "3", "--out", str(a)]) == 0
    assert main(STUDY + ["--seed", "4", "--out", str(b)]) == 0
    capsys.readouterr()
    chunk = a / "chunks" / "chunk-000000.parquet"
    good = chunk.read_bytes()
    chunk.write_bytes((b / "chunks" / "chunk-000000.parquet").read_bytes())
    assert main(["fdi", "study", "--resume", str(a)]) == 2
    err = capsys.readouterr().err
    assert "chunk-000000.parquet belongs to another run" in err and len(_said(err)) == 1
    chunk.write_bytes(good[:100])
    assert main(["fdi", "study", "--resume", str(a)]) == 2
    err = capsys.readouterr().err
    assert "chunk-000000.parquet is unreadable" in err and len(_said(err)) == 1
    chunk.write_bytes(good)
    m = json.loads((a / "manifest.json").read_text())
    m["config"]["settings"]["runs"] = "abc"
    (a / "manifest.json").write_text(json.dumps(m))
    assert main(["fdi", "study", "--resume", str(a)]) == 2
    err = capsys.readouterr().err
    assert "manifest.json: setting 'runs' is 'abc'" in err and len(_said(err)) == 1
    (a / "manifest.json").write_text(json.dumps(m)[:50])
    assert main(["fdi", "study", "--resume", str(a)]) == 2
    err = capsys.readouterr().err
    assert "manifest.json is unreadable" in err and len(_said(err)) == 1


def test_a_chunk_with_a_forged_stamp_is_still_checked_against_its_runs(tmp_path):
    from toolbox.errors import DataError
    from toolbox.fdi.thesis.campaign import make_specs, run_campaign
    from toolbox.fdi.thesis.synthetic import synthetic_run
    from toolbox.parallel import ChunkStore, fingerprint

    specs = make_specs(0, 4, ["F1"])
    store = ChunkStore.create(tmp_path / "s", {}, fingerprint(specs), 2)
    run_campaign(synthetic_run, specs, store=store, chunksize=2, workers=1, progress=False)
    other = make_specs(1, 4, ["F1"])                      # another seed, same layout
    df = run_campaign(synthetic_run, other, chunksize=2, workers=1, progress=False)
    store.write(1, df.iloc[2:4].drop(columns="delay_s").reset_index(drop=True))
    with pytest.raises(DataError, match="chunk-000001.parquet holds other runs"):
        run_campaign(synthetic_run, specs, store=store, chunksize=2, workers=1, progress=False)


def test_reproduce_cache_with_a_damaged_file_is_one_line_exit_2(tmp_path, capsys):
    cache = tmp_path / "cache"
    d = cache / "lppl_backtest" / "indicator_djia_w125_d250"
    d.mkdir(parents=True)
    (d / "config.json").write_text('{"options": {"window_min": 1')
    t0 = time.perf_counter()
    rc = main(["reproduce", "--quick", "--only", "lppl_backtest", "--out", str(tmp_path / "o"),
               "--cache", str(cache)])
    err = capsys.readouterr().err
    assert rc == 2 and "config.json is unreadable" in err and len(_said(err)) == 1
    assert time.perf_counter() - t0 < 10 and not (tmp_path / "o").exists()


def test_reproduce_cache_must_name_a_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc = main(["reproduce", "--quick", "--only", "f16_envelope", "--out", "o", "--cache", ""])
    err = capsys.readouterr().err
    assert rc == 2 and "--cache needs a folder name" in err
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ LPPL interrupt hint
def test_lppl_interrupt_says_how_to_resume(tmp_path, capsys, monkeypatch):
    import toolbox.markets.lppl.scale as scale

    calls = []
    orig = scale.fit_chunk

    def fit_then_stop(task):
        calls.append(task.index)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGINT)
        return orig(task)

    monkeypatch.setattr(scale, "fit_chunk", fit_then_stop)
    d = tmp_path / "res"
    rc = main(LPPL + ["--window-step", "20", "--out", str(d)])
    err = capsys.readouterr().err
    assert rc == 130 and f"--resume {d}" in err and "chunks are stored" in err
    monkeypatch.setattr(scale, "fit_chunk", orig)
    assert main(LPPL + ["--window-step", "20", "--resume", str(d)]) == 0


# ------------------------------------------------------------------ fdi benchmark --out
def _no_run(*a, **k):
    raise AssertionError("the campaign ran")


def test_benchmark_out_checked_before_running(tmp_path, capsys, monkeypatch):
    import toolbox.fdi.benchmark.runner as runner

    monkeypatch.setattr(runner, "run_benchmark", _no_run)
    rc = main(["fdi", "benchmark", "--runs", "2", "--out", "/proc/faultcast-bench"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot write there" in err and len(_said(err)) == 1
    full = tmp_path / "full"
    full.mkdir()
    (full / "scoreboard.csv").write_text("an earlier run\n")
    rc = main(["fdi", "benchmark", "--runs", "2", "--out", str(full)])
    err = capsys.readouterr().err
    assert rc == 2 and "not empty" in err and len(_said(err)) == 1
    assert (full / "scoreboard.csv").read_text() == "an earlier run\n"


def test_benchmark_caps_workers_with_a_note(capsys, monkeypatch):
    import toolbox.fdi.benchmark.runner as runner
    from toolbox.errors import InputError

    def stop(*a, **k):
        raise InputError("stopped here")

    monkeypatch.setattr(runner, "run_benchmark", stop)
    rc = main(["fdi", "benchmark", "--runs", "2", "--workers", "64"])
    err = capsys.readouterr().err
    assert rc == 2 and "note: --workers 64" in err and "cores" in err


def test_benchmark_out_on_a_full_disk_leaves_no_partial_files(tmp_path, capsys, monkeypatch):
    import errno

    from toolbox.fdi.benchmark.design import DESIGNS

    monkeypatch.setitem(DESIGNS, "stub", "test_fdi_benchmark:OracleFreeDesign")
    calls = []
    orig = pd.DataFrame.to_csv

    def full_disk(self, *a, **k):           # the third table no longer fits on the disk
        calls.append(1)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return orig(self, *a, **k)

    monkeypatch.setattr(pd.DataFrame, "to_csv", full_disk)
    out = tmp_path / "bench"
    rc = main(["fdi", "benchmark", "--runs", "4", "--designs", "stub", "--workers", "1",
               "--no-progress", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "no space left" in err.lower() and len(_said(err)) == 1
    # no output file of the failed write is left (the streamed runs, if any, stay for
    # --resume)
    left = [p.name for p in out.rglob("*")] if out.exists() else []
    assert not [n for n in left if n.endswith((".csv", ".json", ".png", ".partial"))
                and n != "manifest.json"], left
    assert [p.name for p in tmp_path.iterdir()] in ([], ["bench"])


# ------------------------------------------------------------------ orphaned workers
_ORPHAN = """
import sys, time
from toolbox.parallel import map_chunks, make_executor
print("ready", flush=True)
if sys.argv[1] == "map":
    map_chunks(time.sleep, [120, 120, 120, 120], workers=2)
else:
    ex = make_executor(2)
    futs = [ex.submit(time.sleep, 120) for _ in range(2)]
    time.sleep(120)
"""


@pytest.mark.parametrize("how", ["map", "pool"])
def test_workers_end_when_their_parent_is_killed(tmp_path, how):
    script = tmp_path / "orphan.py"
    script.write_text(_ORPHAN)
    p = subprocess.Popen([sys.executable, str(script), how], env=ENV, stdout=subprocess.PIPE)
    p.stdout.readline()
    kids = []
    for _ in range(100):
        kids = [k for k in _children(p.pid) if _alive(k)]
        if len(kids) >= 2:
            break
        time.sleep(0.1)
    assert len(kids) >= 2
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    for _ in range(50):
        if not any(_alive(k) for k in kids):
            break
        time.sleep(0.1)
    left = [k for k in kids if _alive(k)]
    for k in left:
        os.kill(k, signal.SIGKILL)
    assert left == []


@pytest.mark.slow
def test_fly_runs_workers_end_when_the_command_is_killed(tmp_path):
    path = _scenario(tmp_path, LONG_FLY)
    p = subprocess.Popen([sys.executable, "-m", "toolbox", "fly", path, "--runs", "32",
                          "--workers", "2", "--save", str(tmp_path / "o.csv")], env=ENV,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids = []
    for _ in range(600):
        kids = [k for k in _children(p.pid) if _alive(k)]
        if len(kids) >= 2:
            break
        time.sleep(0.1)
    assert len(kids) >= 2
    time.sleep(1.0)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    for _ in range(50):
        if not any(_alive(k) for k in kids):
            break
        time.sleep(0.1)
    left = [k for k in kids if _alive(k)]
    for k in left:
        os.kill(k, signal.SIGKILL)
    assert left == []
