"""Detection on a flight log: how long ``fdi detect --log`` takes on a 30 s log.

``python -m bench.flightlog [--json]`` flies one 30 s run of the benchmark's flight with
an elevator jam, writes it as a log, calibrates each design on two fault-free logs, and
times reading the log, loading the calibration folder and diagnosing (what ``fdi detect
--log`` does after Python has started). A design that does not pickle is prepared again
when its folder is loaded, which the figures include. The machine is shared: quote
``uptime``.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path


def main(argv=None) -> int:
    from toolbox.fdi.benchmark.campaign import default_range_config
    from toolbox.flight.failures import ActuatorFailure
    from toolbox.flight.range import fly
    from toolbox.flightlog.convert import range_log_frame
    from toolbox.flightlog.fdi import (DEFAULT_LOG_DESIGN, calibrate_logs, detect_log,
                                       load_calibration, save_calibration)
    from toolbox.flightlog.format import read_log, write_log

    p = argparse.ArgumentParser(prog="python -m bench.flightlog")
    p.add_argument("--designs", default=f"monitor,{DEFAULT_LOG_DESIGN}")
    p.add_argument("--json", action="store_true")
    p.add_argument("--time", nargs=2, metavar=("LOG", "CAL"), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.time:
        t0 = time.perf_counter()
        log = read_log(a.time[0])
        t1 = time.perf_counter()
        c = load_calibration(a.time[1])
        t2 = time.perf_counter()
        res, _ = detect_log(log, c)
        t3 = time.perf_counter()
        print(json.dumps({"read_s": t1 - t0, "load_s": t2 - t1, "detect_s": t3 - t2,
                          "total_s": t3 - t0, "first_alarm_s": res["first_alarm_s"],
                          "isolated": res["isolated"]}))
        return 0
    cfg = default_range_config()
    tmp = Path(tempfile.mkdtemp(prefix="faultcast-bench-"))
    free = []
    for s in (1, 2):
        f = tmp / f"free{s}.csv"
        write_log(range_log_frame(fly(cfg, 100 + s)), str(f))
        free.append(read_log(f))
    jam = replace(cfg, actuator_failures=(ActuatorFailure("jam", ("elevator",), onset_s=15.0,
                                                          offset_deg=2.0),))
    log_path = tmp / "jam.csv"
    write_log(range_log_frame(fly(jam, 7)), str(log_path))
    import subprocess

    out = {}
    for name in [n.strip() for n in a.designs.split(",") if n.strip()]:
        cal = calibrate_logs(free, name)
        save_calibration(cal, str(tmp / f"cal_{name}"))
        # timed in a new process, as the command line runs (nothing cached)
        r = subprocess.run([sys.executable, "-m", "bench.flightlog", "--time",
                            str(log_path), str(tmp / f"cal_{name}")],
                           capture_output=True, text=True, check=True)
        out[name] = dict(json.loads(r.stdout.strip().splitlines()[-1]),
                         pickled=(tmp / f"cal_{name}" / "design.pkl").exists())
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    for n, r in out.items():
        print(f"{n:14s} read {r['read_s']:.3f} s, load calibration {r['load_s']:.3f} s"
              f"{'' if r['pickled'] else ' (prepared again: not picklable)'}, detect "
              f"{r['detect_s']:.3f} s: {r['total_s']:.3f} s for a 30 s log")
    return 0


if __name__ == "__main__":
    sys.exit(main())
