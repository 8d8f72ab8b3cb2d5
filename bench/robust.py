"""Robustness benchmark: a huge inputs schedule, and how fast an interrupt stops a study.

``python -m bench.robust [--json] [--quick]``. Prints

* the median time to read an inputs CSV of ``rows`` rows for a 30 s run (the file is
  streamed and thinned to the run's samples) and the peak memory of a child process
  doing it (``simulate --inputs`` end to end);
* the median time from SIGINT to exit of ``fdi study --workers 2`` sent after its
  first batch is stored (target: under 2 s).

The machine is shared, so compare with the targets rather than across runs.
"""
from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _write_schedule(path: Path, rows: int, duration_s: float = 30.0) -> None:
    t = np.arange(rows) * (duration_s / rows)
    e = np.where(t > 1.0, 1.0, 0.0)
    with open(path, "w") as fh:
        fh.write("time_s,elevator_deg\n")
        np.savetxt(fh, np.c_[t, e], fmt="%.9g", delimiter=",")


def _child(args) -> tuple:
    """(seconds, peak RSS MB) of ``python -m toolbox ARGS``."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    subprocess.run([sys.executable, "-m", "toolbox", *args], env=env, check=True,
                   stdout=subprocess.DEVNULL)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return time.perf_counter() - t0, max(peak, before) / 1024.0


def _stop_latency(tmp: Path, k: int) -> float:
    out = tmp / f"study{k}"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "toolbox", "fdi", "study", "--runs", "300",
                          "--duration", "8", "--workers", "2", "--out", str(out), "--json"],
                         env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while not any((out / "chunks").glob("chunk-*.parquet")):
        if p.poll() is not None:
            raise RuntimeError("the study ended before it could be interrupted")
        time.sleep(0.02)
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    p.wait(30)
    return time.perf_counter() - t0


def measure(quick: bool = False) -> dict:
    from toolbox.cli.flight import read_inputs_csv

    rows = 1_000_000 if quick else 10_000_000
    repeats = 3
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        big = tmp / "inputs.csv"
        _write_schedule(big, rows)
        reads = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            sched = read_inputs_csv(str(big), duration_s=30.0, dt_s=0.01)
            reads.append(time.perf_counter() - t0)
        sim = [_child(["simulate", "--duration", "30", "--inputs", str(big), "--out",
                       str(tmp / "out.csv")]) for _ in range(repeats)]
        stops = [_stop_latency(tmp, k) for k in range(1 if quick else 3)]
    return {"input_rows": rows, "schedule_rows_kept": len(sched.time_s),
            "read_inputs_median_s": float(np.median(reads)),
            "simulate_with_inputs_median_s": float(np.median([s for s, _ in sim])),
            "simulate_with_inputs_peak_mb": float(max(m for _, m in sim)),
            "sigint_to_exit_median_s": float(np.median(stops))}


def describe(r: dict) -> None:
    for k, v in r.items():
        print(f"{k:32s} {v:.3g}" if isinstance(v, float) else f"{k:32s} {v}")


def main(argv=None) -> int:
    from bench import bench_main

    return bench_main(measure, describe, "bench.robust", __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    sys.exit(main())
