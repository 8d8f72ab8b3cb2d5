"""``faultcast trim``, ``faultcast linearize`` and ``faultcast simulate``."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from toolbox import interrupt
from toolbox.cli import add_renamed, emit_json, one_line
from toolbox.errors import DataError, InputError
from toolbox.flight.validity import ENVELOPE_POLICIES
from toolbox.output import check_table_path, is_stdout, write_table

INPUT_COLUMNS = ("thrust_lbf", "elevator_deg", "aileron_deg", "rudder_deg")


def input_columns(engine: str):
    """The command-offset columns of an inputs file for an engine choice."""
    return (("throttle",) if engine == "stevens-lewis" else ("thrust_lbf",)) + INPUT_COLUMNS[1:]


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return v


def add_flight_condition(p: argparse.ArgumentParser) -> None:
    """The flags every flight-condition command shares (angles in deg, rates in deg/s)."""
    g = p.add_argument_group("flight condition")
    g.add_argument("--vt", type=_finite, default=500.0, help="true airspeed, ft/s")
    g.add_argument("--alt", type=_finite, default=15000.0, help="altitude, ft")
    g.add_argument("--gamma", type=_finite, default=0.0, help="flight-path angle, deg")
    g.add_argument("--turn-rate", type=_finite, default=0.0, help="coordinated turn rate, deg/s")
    g.add_argument("--pull-up", type=_finite, default=0.0, help="pull-up pitch rate, deg/s")
    m = p.add_argument_group("model")
    m.add_argument("--xcg", type=_finite, default=0.30,
                   help="centre of gravity, fraction of the mean chord (nlplant's)")
    m.add_argument("--heng", type=_finite, default=160.0,
                   help="engine angular momentum, slug-ft^2/s")
    m.add_argument("--engine", choices=("thrust", "stevens-lewis"), default="thrust",
                   help="thrust (lbf) as the control, or throttle with the Stevens & Lewis engine")
    m.add_argument("--aero", choices=("lofi", "hifi"), default="lofi",
                   help="aerodynamic data: the textbook's lo-fi tables, or the NASA TP-1538 "
                        "hi-fi tables with the leading-edge flap")
    m.add_argument("--lef", choices=("dynamic", "hold"), default="dynamic",
                   help="hi-fi only: the leading-edge flap follows its dynamic law in "
                        "simulation, or holds its trim value")


def model_from_args(args, actuators: bool = True):
    from models.f16 import F16Parameters, get_model

    prm = F16Parameters(xcg=args.xcg, heng_slugft2_s=args.heng)
    aero = getattr(args, "aero", "lofi")
    lef = getattr(args, "lef", "dynamic")
    if aero == "lofi" and lef != "dynamic":
        raise InputError("--lef applies to the hi-fi model; add --aero hifi")
    return get_model(prm, args.engine, actuators, aero, lef)


def trim_from_args(args, actuators: bool = True):
    from toolbox.flight.trim import trim

    check_condition_flags(args)
    return trim(args.vt, args.alt, gamma_deg=args.gamma, turn_rate_dps=args.turn_rate,
                pull_up_dps=args.pull_up, model=model_from_args(args, actuators))


TRIM_KEYS = ("vt_fps", "alt_ft", "alpha_deg", "beta_deg", "theta_deg", "phi_deg", "thrust_lbf",
             "throttle", "elevator_deg", "aileron_deg", "rudder_deg", "xdot_norm")


def cmd_trim(args) -> int:
    op = trim_from_args(args)
    s = op.summary()
    if args.json:
        extra = {k: s.get(k) for k in ("mach", "qbar_psf", "ps_psf", "nx_g", "ny_g", "nz_g",
                                        "p_dps", "q_dps", "r_dps", "power_percent",
                                        "lef_deg")
                 if s.get(k) is not None}
        emit_json({k: s.get(k) for k in TRIM_KEYS} | extra
                  | {"aero": op.model.aero, "condition": op.condition.kind,
                     "solver_status": op.solver_stats.get("return_status")})
        return 0
    print(f"trim: {op.condition.kind} ({op.solver_stats.get('return_status')}, "
          f"{op.solve_time_s * 1e3:.1f} ms)")
    for k in TRIM_KEYS + ("lef_deg", "mach", "qbar_psf", "ps_psf", "nx_g", "nz_g"):
        if s.get(k) is not None:
            print(f"  {k:14s} {s[k]: .8g}")
    return 0


def cmd_linearize(args) -> int:
    from toolbox.flight.linearize import linearize, modes

    op = trim_from_args(args)
    sys = linearize(op, with_actuators=args.with_actuators)
    eig = np.linalg.eigvals(sys.A)
    eig = eig[np.lexsort((eig.imag, eig.real))]
    if args.json:
        lay = op.model.layout
        s_units = list(op.model.plant_state_units if args.with_actuators
                       else lay.state_units)
        emit_json({"states": list(sys.state_labels), "inputs": list(sys.input_labels),
                   "outputs": list(sys.output_labels), "state_units": s_units,
                   "input_units": list(lay.input_units), "output_units": list(lay.output_units),
                   "A": sys.A, "B": sys.B, "C": sys.C,
                   "D": sys.D, "eigenvalues": [[float(e.real), float(e.imag)] for e in eig]})
        return 0
    import pandas as pd

    with pd.option_context("display.width", 120, "display.max_columns", 12):
        print(f"linearised at {op.condition.kind}, vt {args.vt:g} ft/s, alt {args.alt:g} ft: "
              f"{sys.nstates} states, {sys.ninputs} inputs, {sys.noutputs} outputs")
        print(modes(sys).round(5).to_string())
    return 0


#: rows read from an inputs file at a time (the file is streamed, never held whole)
INPUT_CHUNK_ROWS = 200_000


def _fields_error(path: str, exc: Exception):
    import re

    m = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", str(exc))
    if m:
        return DataError(f"inputs file {path}, line {m.group(2)}: {m.group(3)} fields, the "
                         f"header has {m.group(1)}")
    return DataError(f"inputs file {path} is not a readable CSV: {one_line(str(exc))}")


def read_inputs_csv(path: str, engine: str = "thrust", duration_s: float = None,
                    dt_s: float = None):
    """A command-offset schedule from a CSV with ``time_s`` and any of the engine's input
    columns (``thrust_lbf`` with the thrust control, ``throttle`` with the Stevens & Lewis
    engine; then elevator_deg, aileron_deg, rudder_deg).

    The file is read in chunks of :data:`INPUT_CHUNK_ROWS` rows. With ``duration_s`` and
    ``dt_s`` only the rows that set a sample's command are kept (the row in force at each
    of the run's sample times) and reading stops after the end of the run, so a file of
    millions of rows costs seconds and little memory. Messages name the file's line
    (the header is line 1).
    """
    import csv

    import pandas as pd

    from toolbox.flight.simulate import Schedule

    columns = input_columns(engine)
    p = Path(path)
    if p.is_dir():
        raise DataError(f"inputs file {path} is a folder, not a CSV file")
    if not p.is_file():
        raise DataError(f"inputs file {path} does not exist")
    try:
        with open(p, newline="") as fh:
            header = next(csv.reader(fh), None)
    except UnicodeDecodeError as exc:
        raise DataError(f"inputs file {path} is not a text CSV: {exc}") from None
    if not header:
        raise DataError(f"inputs file {path} is empty (no header line)")
    header = [h.strip() for h in header]
    from toolbox.flightlog.format import check_unique_columns

    check_unique_columns(header, f"inputs file {path}")
    if "time_s" not in header:
        raise DataError(f"inputs file {path} has no time_s column")
    unknown = [c for c in header if c != "time_s" and c not in columns]
    if unknown:
        raise DataError(f"inputs file {path}: unknown column(s) {', '.join(unknown)}; "
                        f"allowed with the {engine} engine: time_s, {', '.join(columns)}")
    grid = None
    if duration_s is not None and dt_s is not None:
        from toolbox.flight.simulate import time_grid

        grid = time_grid(duration_s, dt_s)[:-1]   # the sample times whose command counts
    keep_t, keep_off = [], []
    carry = None          # the last row of the previous chunk (time, offsets)
    line0 = 2             # file line of the chunk's first data row
    try:
        reader = pd.read_csv(p, index_col=False, names=header, header=0,
                             chunksize=INPUT_CHUNK_ROWS, skipinitialspace=True,
                             low_memory=False)
        for chunk in reader:
            interrupt.check()
            # numeric columns arrive as floats (fast); a column with text is converted
            # here so the bad cell can be named
            num = chunk.apply(lambda col: col if col.dtype.kind in "fiu"
                              else pd.to_numeric(col, errors="coerce"))
            vals = num.to_numpy(float)
            bad = ~np.isfinite(vals)
            if bad.any():
                r, c = map(int, np.argwhere(bad)[0])
                raw = chunk.iat[r, c]
                raise DataError(f"inputs file {path}, line {line0 + r}: {header[c]} is not a "
                                f"finite number ({'empty' if pd.isna(raw) else raw})")
            t = num["time_s"].to_numpy()
            prev = carry[0] if carry is not None else -np.inf
            d = np.diff(np.r_[prev, t])
            if (d <= 0).any():
                r = int(np.argmax(d <= 0))
                raise DataError(f"inputs file {path}, line {line0 + r}: time_s must increase "
                                f"strictly")
            off = np.zeros((len(t), 4))
            for j, c in enumerate(columns):
                if c in num:
                    off[:, j] = num[c].to_numpy()
            if carry is not None:
                t = np.r_[carry[0], t]
                off = np.vstack([carry[1], off])
            if grid is None:
                keep_t.append(t[:-1])
                keep_off.append(off[:-1])
            else:
                # row i sets the samples in [t_i, t_{i+1}) (Schedule.sample's rule)
                lo = np.searchsorted(grid, t[:-1] - 1e-12, side="left")
                hi = np.searchsorted(grid, t[1:] - 1e-12, side="left")
                need = lo < hi
                keep_t.append(t[:-1][need])
                keep_off.append(off[:-1][need])
            carry = (t[-1], off[-1])
            line0 += len(chunk)
            if grid is not None and t[-1] - 1e-12 > grid[-1]:
                break   # rows after the end of the run cannot matter
    except pd.errors.ParserError as exc:
        raise _fields_error(path, exc) from None
    except (pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataError(f"inputs file {path} is not a readable CSV: {one_line(str(exc))}") from None
    if carry is None:
        raise DataError(f"inputs file {path} has no rows")
    keep_t.append(np.array([carry[0]]))
    keep_off.append(carry[1][None, :])
    t = np.concatenate(keep_t)
    off = np.vstack(keep_off)
    return Schedule(tuple(t), tuple(map(tuple, off)))


def check_condition_flags(args) -> None:
    """The flight-condition flags checked with their own names (before the library
    would name its internals)."""
    if not args.vt > 0:
        raise InputError(f"--vt must be positive, got {args.vt:g} ft/s")
    if not 0 <= args.alt <= 50000:
        raise InputError(f"--alt must be within 0..50,000 ft (the model's atmosphere and "
                         f"engine tables), got {args.alt:g}")
    if not abs(args.gamma) < 90:
        raise InputError(f"--gamma must be within (-90, 90) deg, got {args.gamma:g}")
    if args.turn_rate and args.pull_up:
        raise InputError("give --turn-rate or --pull-up, not both (a trim is a coordinated "
                         "turn or a pull-up)")
    if not -1.0 < args.xcg < 2.0:
        raise InputError(f"--xcg is the centre of gravity as a fraction of the mean chord "
                         f"(0.30 nominal; within -1..2), got {args.xcg:g}")


def cmd_simulate(args) -> int:
    from toolbox.flight.simulate import simulate, time_grid

    time_grid(args.duration, args.dt)  # validate before any work
    if args.save is None:
        raise InputError("simulate: --save FILE is required (the run's table, .csv or .parquet)")
    check_table_path(args.save)
    check_condition_flags(args)
    schedule = (read_inputs_csv(args.inputs, args.engine, args.duration, args.dt)
                if args.inputs else None)
    op = trim_from_args(args, actuators=not args.no_actuators)
    res = simulate(op, args.duration, args.dt, inputs=schedule, method=args.method,
                   envelope=args.envelope)
    df = res.to_pandas()
    write_table(df, args.save)
    import sys

    if res.extrapolated:
        print(f"faultcast: warning: the run left the aerodynamic data: {res.envelope_note}; "
              f"completed as the model computes it there (--envelope strict refuses such a "
              f"run)", file=sys.stderr)
    if args.json:
        last = df.iloc[-1]
        emit_json({"save": str(args.save), "rows": len(df), "duration_s": args.duration,
                   "dt_s": args.dt, "method": args.method, "aero": op.model.aero,
                   "envelope": args.envelope, "extrapolated": bool(res.extrapolated),
                   "envelope_note": res.envelope_note,
                   "final": {k: float(v) for k, v in last.items()}})
    else:
        print(f"simulated {args.duration:g} s at dt {args.dt:g} s ({args.method}); "
              f"wrote {len(df)} rows to {args.save}",
              file=sys.stderr if is_stdout(args.save) else sys.stdout)
    return 0


def register(sub) -> None:
    p = sub.add_parser("trim", help="trim the F-16 at a flight condition")
    add_flight_condition(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_trim)

    p = sub.add_parser("linearize", help="linearise the F-16 at a trimmed flight condition")
    add_flight_condition(p)
    p.add_argument("--with-actuators", action="store_true",
                   help="include the actuator states (inputs become actuator commands)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_linearize)

    p = sub.add_parser("simulate", help="simulate the F-16 from trim and write a CSV")
    add_flight_condition(p)
    p.add_argument("--duration", type=_finite, default=30.0, help="run length, s")
    p.add_argument("--dt", type=_finite, default=0.01, help="sample and RK4 step, s")
    p.add_argument("--inputs", help="CSV of command offsets: time_s and any of "
                                    + ", ".join(INPUT_COLUMNS) + " (throttle instead of "
                                    "thrust_lbf with --engine stevens-lewis), each row held "
                                    "until the next")
    p.add_argument("--method", choices=("rk4", "cvodes"), default="rk4",
                   help="fixed-step RK4 (compiled) or adaptive CVODES")
    p.add_argument("--no-actuators", action="store_true", help="feed commands straight through")
    p.add_argument("--envelope", choices=ENVELOPE_POLICIES, default="auto",
                   help="a run that leaves the aerodynamic data: auto completes it with a "
                        "warning on the lo-fi model (its textbook extrapolates the tables "
                        "linearly) and refuses it on the hi-fi model (which holds the table "
                        "edges); strict refuses, warn completes either with a warning; a "
                        "diverged run is always refused")
    add_renamed(p, "--save", "--out", metavar="FILE", default=None,
                help="the run's table, one row per sample (.csv or .parquet; required)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_simulate)
