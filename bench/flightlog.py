"""Detection on a flight log: how long ``fdi detect --log`` takes on a 30 s log.

``python -m bench.flightlog [--json] [--repeats N] [--designs A,B] [--logs DIR]`` makes a
30 s log of the benchmark's flight with an elevator jam and fault-free logs to calibrate
on (faultcast's range; or, with ``--logs DIR``, the ``jam.csv`` and ``free*.csv`` logs in
DIR, e.g. JSBSim's from ``faultcast fly --truth jsbsim --save``), calibrates each design
(or takes its folder ``cal_NAME`` from ``--calibrations DIR``: a design whose calibration
needs longer logs),
and then times the command a user runs, ``python -m toolbox fdi detect --log LOG
--calibration CAL --json``, as a new process, ``N`` times (default 5): the median wall
time and processor time (user + system, from the child's resource usage). Beside them,
the same for ``python -c pass`` and ``python -c "import casadi"`` on the same load:
the floors no detection can go under (starting the interpreter; the CasADi a calibration
folder's Functions need), and each design's median minus the casadi floor. The work
inside one process (read, load the calibration, detect) is timed too. The machine is
shared: the figures carry the load average.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path


def _timed(cmd, env=None):
    """(wall s, processor s) of one child process running ``cmd`` (its output dropped;
    a failure raises with its last line)."""
    with tempfile.TemporaryFile() as errf:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=errf, env=env)
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = code = os.waitstatus_to_exitcode(status)
        errf.seek(0)
        err = errf.read().decode(errors="replace").strip()
    if code != 0:
        last = err.splitlines()[-1] if err else f"exit {code}"
        raise RuntimeError(f"{' '.join(map(str, cmd))}: {last}")
    return wall, ru.ru_utime + ru.ru_stime


def _medians(cmd, repeats, env=None):
    runs = [_timed(cmd, env) for _ in range(int(repeats))]
    return {"wall_s": statistics.median(r[0] for r in runs),
            "cpu_s": statistics.median(r[1] for r in runs),
            "wall_runs_s": [r[0] for r in runs], "cpu_runs_s": [r[1] for r in runs]}


def _load():
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return None


def _range_logs(tmp: Path):
    """A 30 s jammed log and two fault-free ones of the benchmark's flight (the range)."""
    from toolbox.fdi.benchmark.campaign import default_range_config
    from toolbox.flight.failures import ActuatorFailure
    from toolbox.flight.range import fly
    from toolbox.flightlog.convert import range_log_frame
    from toolbox.flightlog.format import write_log

    cfg = default_range_config()
    free = []
    for s in (1, 2):
        f = tmp / f"free{s}.csv"
        write_log(range_log_frame(fly(cfg, 100 + s)), str(f))
        free.append(f)
    jam = replace(cfg, actuator_failures=(ActuatorFailure("jam", ("elevator",), onset_s=15.0,
                                                          offset_deg=2.0),))
    log = tmp / "jam.csv"
    write_log(range_log_frame(fly(jam, 7)), str(log))
    return log, free


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.flightlog")
    p.add_argument("--designs", default="monitor,augmented_kf,ekf")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--logs", default=None, metavar="DIR",
                   help="jam.csv and free*.csv in DIR instead of range logs")
    p.add_argument("--calibrations", default=None, metavar="DIR",
                   help="use DIR/cal_NAME where it exists (a folder 'fdi calibrate' wrote) "
                        "instead of calibrating NAME on the logs")
    p.add_argument("--json", action="store_true")
    p.add_argument("--time", nargs=2, metavar=("LOG", "CAL"), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.time:
        from toolbox.flightlog.fdi import detect_log, load_calibration
        from toolbox.flightlog.format import read_log

        t0 = time.perf_counter()
        log = read_log(a.time[0])
        t1 = time.perf_counter()
        c = load_calibration(a.time[1], log)      # as fdi detect --log loads it
        t2 = time.perf_counter()
        res, _ = detect_log(log, c, frame=False)   # as fdi detect --json does
        t3 = time.perf_counter()
        print(json.dumps({"read_s": t1 - t0, "load_s": t2 - t1, "detect_s": t3 - t2,
                          "total_s": t3 - t0, "first_alarm_s": res["first_alarm_s"],
                          "isolated": res["isolated"]}))
        return 0
    from toolbox.flightlog.fdi import calibrate_logs, save_calibration
    from toolbox.flightlog.format import read_log

    tmp = Path(tempfile.mkdtemp(prefix="faultcast-bench-"))
    if a.logs:
        d = Path(a.logs)
        log_path, free_paths = d / "jam.csv", sorted(d.glob("free*.csv"))
    else:
        log_path, free_paths = _range_logs(tmp)
    free = [read_log(f) for f in free_paths]
    env = dict(os.environ)
    py = sys.executable
    floors = {"python -c pass": _medians([py, "-c", "pass"], a.repeats, env),
              "python -c 'import casadi'": _medians([py, "-c", "import casadi"], a.repeats, env)}
    floor = floors["python -c 'import casadi'"]
    out = {"log": str(log_path), "calibration_logs": [str(f) for f in free_paths],
           "repeats": int(a.repeats), "load_average_1min_start": _load(), "floors": floors,
           "designs": {}}
    for name in [n.strip() for n in a.designs.split(",") if n.strip()]:
        given = Path(a.calibrations) / f"cal_{name}" if a.calibrations else None
        folder = given if given is not None and given.is_dir() else tmp / f"cal_{name}"
        if folder != given:
            try:
                save_calibration(calibrate_logs(free, name), str(folder))
            except Exception as exc:    # a design that does not calibrate on these logs
                out["designs"][name] = {"error": f"{type(exc).__name__}: {exc}"}
                continue
        cmd = [py, "-m", "toolbox", "fdi", "detect", "--log", str(log_path),
               "--calibration", str(folder), "--json"]
        _timed(cmd, env)          # once first: Python's bytecode caches written
        m = _medians(cmd, a.repeats, env)
        r = subprocess.run([py, "-m", "bench.flightlog", "--time", str(log_path), str(folder)],
                           capture_output=True, text=True, check=True)
        inside = json.loads(r.stdout.strip().splitlines()[-1])
        out["designs"][name] = dict(
            m, wall_minus_casadi_floor_s=m["wall_s"] - floor["wall_s"],
            cpu_minus_casadi_floor_s=m["cpu_s"] - floor["cpu_s"], in_process=inside,
            calibration_mb=sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()) / 1e6,
            calibration=str(folder))
    out["load_average_1min_end"] = _load()
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"fdi detect --log on a 30 s log, median of {a.repeats} new processes "
          f"(load average {out['load_average_1min_start']} .. {out['load_average_1min_end']}):")
    for k, f in floors.items():
        print(f"  {k:34s} wall {f['wall_s']:.3f} s, cpu {f['cpu_s']:.3f} s")
    for n, r in out["designs"].items():
        if "error" in r:
            print(f"  {n:14s} not calibrated on these logs: {r['error']}")
            continue
        i = r["in_process"]
        print(f"  {n:14s} wall {r['wall_s']:.3f} s, cpu {r['cpu_s']:.3f} s; minus the casadi "
              f"floor: wall {r['wall_minus_casadi_floor_s']:.3f} s, cpu "
              f"{r['cpu_minus_casadi_floor_s']:.3f} s (in one process: read {i['read_s']:.3f},"
              f" load {i['load_s']:.3f}, detect {i['detect_s']:.3f} s; calibration "
              f"{r['calibration_mb']:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
