"""Campaigns: chunks streamed to Parquet, resume after an interrupt gives the
uninterrupted numbers, prompt stops with no workers left, and a dask scheduler."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.errors import InputError
from toolbox.parallel import ChunkStore, chunked, fingerprint, map_chunks

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
STUDY = ["fdi", "study", "--faults", "F1", "F2", "--duration", "8", "--seed", "3"]
CALLS = []


def square_chunk(chunk):
    CALLS.append(list(chunk))
    return pd.DataFrame({"x": chunk, "x2": [float(v) ** 2 for v in chunk]})


def test_chunk_store_streams_and_resumes(tmp_path):
    items = list(range(10))
    chunks = chunked(items, 3)
    fp = fingerprint(items)
    store = ChunkStore.create(tmp_path / "s", {"seed": 1}, fp, len(chunks))
    store.write(0, square_chunk(chunks[0]))        # as if interrupted after chunk 0
    CALLS.clear()
    store = ChunkStore.open(tmp_path / "s", fp, len(chunks))
    frames = map_chunks(square_chunk, chunks, store=store, workers=1, progress=False)
    assert [c[0] for c in CALLS] == [3, 6, 9]       # chunk 0 was not run again
    assert pd.concat(frames)["x2"].tolist() == [float(i * i) for i in items]
    assert store.config == {"seed": 1} and not store.complete
    store.mark_complete()
    assert ChunkStore.read_manifest(tmp_path / "s")["complete"]
    with pytest.raises(InputError, match="different computation"):
        ChunkStore.open(tmp_path / "s", fingerprint(items[:-1]), len(chunks))
    with pytest.raises(InputError, match="--resume"):
        ChunkStore.create(tmp_path / "s", {}, fp, len(chunks))


def _children(pid):
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _start(args, cwd):
    return subprocess.Popen([sys.executable, "-m", "toolbox", *args], cwd=cwd, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(pred, p, timeout=60):
    t0 = time.monotonic()
    while not pred():
        assert p.poll() is None, p.communicate()
        assert time.monotonic() - t0 < timeout
        time.sleep(0.02)


def test_interrupted_study_resumes_to_the_uninterrupted_numbers(tmp_path, capsys):
    args = STUDY + ["--runs", "75", "--free-runs", "100", "--json"]
    out = tmp_path / "run"
    p = _start(args + ["--workers", "2", "--out", str(out), "--save", str(tmp_path / "x.csv")],
               tmp_path)
    _wait_for(lambda: any((out / "chunks").glob("chunk-*.parquet")), p)
    kids = _children(p.pid)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    so, err = p.communicate(timeout=10)
    assert p.returncode == 130 and time.monotonic() - t0 < 2.0, err
    assert so == "" and "interrupted" in err and err.count("\n") == 1
    time.sleep(0.2)
    assert kids and not [k for k in kids if Path(f"/proc/{k}").exists()]
    assert not (tmp_path / "x.csv").exists()          # no CSV of a partial run
    done = list((out / "chunks").glob("chunk-*.parquet"))
    manifest = json.loads((out / "manifest.json").read_text())
    assert 1 <= len(done) < manifest["n_chunks"] and not manifest["complete"]
    assert manifest["config"]["seed"] == 3
    # continue it (one worker this time), then the same study uninterrupted
    rc = main(["fdi", "study", "--resume", str(out), "--json", "--workers", "1",
               "--save", str(tmp_path / "resumed.csv")])
    resumed = capsys.readouterr().out
    assert rc == 0 and json.loads((out / "manifest.json").read_text())["complete"]
    rc = main(args + ["--workers", "1", "--save", str(tmp_path / "fresh.csv")])
    fresh = capsys.readouterr().out
    assert rc == 0 and resumed == fresh
    a = pd.read_csv(tmp_path / "resumed.csv")
    b = pd.read_csv(tmp_path / "fresh.csv")
    pd.testing.assert_frame_equal(a, b)


def test_resume_refuses_other_settings(tmp_path, capsys):
    store = ChunkStore.create(tmp_path / "r", {"settings": {"seed": 3, "runs": 2}, "seed": 3},
                              "x", 1, kind="fdi study")
    rc = main(["fdi", "study", "--resume", str(store.path), "--seed", "4"])
    err = capsys.readouterr().err
    assert rc == 2 and "--seed" in err
    rc = main(["fdi", "study", "--resume", str(tmp_path)])
    assert rc == 2 and "no interrupted run" in capsys.readouterr().err


@pytest.mark.slow
def test_sigterm_stops_a_parallel_study_at_once(tmp_path):
    p = _start(STUDY + ["--runs", "300", "--workers", "2", "--json"], tmp_path)
    _wait_for(lambda: len(_children(p.pid)) >= 2, p)
    kids = _children(p.pid)
    time.sleep(0.5)
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    so, err = p.communicate(timeout=10)
    assert p.returncode == 143 and time.monotonic() - t0 < 2.0, err
    assert so == "" and "SIGTERM" in err
    time.sleep(0.2)
    assert not [k for k in kids if Path(f"/proc/{k}").exists()]


def test_dask_scheduler_gives_the_local_numbers(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    args = STUDY + ["--runs", "3", "--free-runs", "3", "--json"]
    assert main(args + ["--workers", "1", "--save", str(tmp_path / "local.csv")]) == 0
    local = capsys.readouterr().out
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        rc = main(args + ["--scheduler", cluster.scheduler_address,
                          "--save", str(tmp_path / "dask.csv")])
    assert rc == 0 and capsys.readouterr().out == local
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "local.csv"),
                                  pd.read_csv(tmp_path / "dask.csv"))
    rc = main(args + ["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"])
    assert rc == 2 and "--workers" in capsys.readouterr().err
