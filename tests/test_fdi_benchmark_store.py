"""`fdi benchmark --out/--resume` (every finished block kept on disk, an interrupted run
continued) and `--scheduler` (the blocks on a dask cluster): the same scores as one
uninterrupted local run."""
import json

import numpy as np
import pytest

from toolbox.cli import main
from toolbox.fdi.benchmark.design import DESIGNS, Design, Verdict


class PositionStub(Design):
    """A cheap design: the elevator's measured position 2 deg off its command."""

    name = "pstub"
    description = "elevator position threshold (test)"
    sensors = ("phi", "theta", "psi", "p", "q", "r", "elevator_pos")

    def prepare(self, knowledge):
        from toolbox.flight.control import MEAS_NAMES

        self.k = MEAS_NAMES.index("elevator")

    def diagnose(self, batch):
        out = []
        for i in range(batch.runs):
            n = batch.valid_steps[i]
            above = np.abs(batch.commands[i, :n, 1] - batch.measurements[i, :n, self.k]) > 2.0
            up = np.flatnonzero(above & ~np.r_[False, above[:-1]])
            starts = tuple(float(t) for t in batch.time_s[up])
            out.append(Verdict(starts, "elevator:jam" if starts else None))
        return out


@pytest.fixture
def pstub(monkeypatch):
    monkeypatch.setitem(DESIGNS, "pstub", f"{__name__}:PositionStub")
    return "pstub"


ARGS = ["fdi", "benchmark", "--designs", "pstub", "--runs", "6", "--block", "2", "--seed", "3",
        "--json", "--no-progress"]


def _scores(js):
    """The scoreboard's numbers without the timings."""
    d = dict(js["designs"]["pstub"])
    out = {k: v for k, v in d.items() if not k.startswith("diagnose")}
    assert "median_delay_s" in out and "false_alarms_per_hour" in out
    return out


def _run(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.slow
def test_resume_and_dask_give_the_uninterrupted_scores(pstub, tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    rc, out, _ = _run(capsys, ARGS + ["--workers", "1"])
    assert rc == 0
    ref = _scores(json.loads(out))
    # a new run kept on disk, block by block
    folder = tmp_path / "bm"
    rc, out, _ = _run(capsys, ARGS + ["--workers", "1", "--out", str(folder)])
    assert rc == 0 and _scores(json.loads(out)) == ref
    chunks = sorted((folder / "chunks").glob("chunk-*.parquet"))
    assert len(chunks) == 3
    assert json.loads((folder / "manifest.json").read_text())["complete"] is True
    # interrupted: one block lost; the resume flies only it, with the stored settings
    chunks[1].unlink()
    keep = chunks[0].stat().st_mtime_ns
    rc, out, _ = _run(capsys, ["fdi", "benchmark", "--resume", str(folder), "--json",
                               "--no-progress", "--workers", "2"])
    assert rc == 0 and _scores(json.loads(out)) == ref
    assert chunks[1].exists() and chunks[0].stat().st_mtime_ns == keep
    assert (folder / "benchmark.json").exists()
    # the blocks on a dask cluster
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        rc, out, _ = _run(capsys, ARGS + ["--scheduler", cluster.scheduler_address])
    assert rc == 0 and _scores(json.loads(out)) == ref


@pytest.mark.parametrize("extra, message", [
    (["--seed", "4"], "--seed differs from that run's"),
    (["--out", "x"], "not both"),
])
def test_resume_refuses_other_settings(pstub, tmp_path, capsys, extra, message):
    from toolbox.parallel import ChunkStore

    folder = tmp_path / "bm"
    ChunkStore.create(folder, {"settings": {"seed": 3, "runs": 6, "designs": "pstub",
                                            "block": 2, "scenario": None,
                                            "false_alarms_per_hour": 0.01}},
                      "fp", 3, kind="fdi benchmark")
    rc, _, err = _run(capsys, ["fdi", "benchmark", "--resume", str(folder)] + extra)
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1


def test_resume_errors_are_one_line(pstub, tmp_path, capsys):
    from toolbox.parallel import ChunkStore

    rc, _, err = _run(capsys, ["fdi", "benchmark", "--resume", str(tmp_path)])
    assert rc == 2 and "no interrupted run" in err and len(err.strip().splitlines()) == 1
    other = tmp_path / "study"
    ChunkStore.create(other, {}, "fp", 1, kind="fdi study")
    rc, _, err = _run(capsys, ["fdi", "benchmark", "--resume", str(other)])
    assert rc == 2 and "no fdi benchmark run" in err
    # a folder of the same kind whose computation differs (fingerprint)
    same = tmp_path / "bm"
    ChunkStore.create(same, {"settings": {"seed": 3, "runs": 6, "designs": "pstub",
                                          "block": 2, "scenario": None,
                                          "false_alarms_per_hour": 0.01}},
                      "not this one", 3, kind="fdi benchmark")
    rc, _, err = _run(capsys, ["fdi", "benchmark", "--resume", str(same), "--no-progress"])
    assert rc == 2 and "different computation" in err
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("x")
    rc, _, err = _run(capsys, ARGS + ["--out", str(full)])
    assert rc == 2 and "not empty" in err


def test_unreachable_scheduler_is_one_line(pstub, capsys):
    pytest.importorskip("distributed")
    rc, _, err = _run(capsys, ARGS + ["--scheduler", "tcp://127.0.0.1:1"])
    assert rc == 2 and "cannot connect" in err and "--scheduler tcp://127.0.0.1:1" in err and err.count("\n") == 1
    rc, _, err = _run(capsys, ARGS + ["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"])
    assert rc == 2 and "--workers" in err
