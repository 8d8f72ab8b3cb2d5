"""``faultcast trim``, ``faultcast linearize`` and ``faultcast simulate``."""
from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from toolbox.cli import emit_json
from toolbox.errors import DataError, InputError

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


def read_inputs_csv(path: str, engine: str = "thrust"):
    """A command-offset schedule from a CSV with ``time_s`` and any of the engine's input
    columns (``thrust_lbf`` with the thrust control, ``throttle`` with the Stevens & Lewis
    engine; then elevator_deg, aileron_deg, rudder_deg)."""
    columns = input_columns(engine)
    import pandas as pd

    from toolbox.flight.simulate import Schedule

    import csv

    p = Path(path)
    if p.is_dir():
        raise DataError(f"inputs file {path} is a folder, not a CSV file")
    if not p.is_file():
        raise DataError(f"inputs file {path} does not exist")
    try:
        with open(p, newline="") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError as exc:
        raise DataError(f"inputs file {path} is not a text CSV: {exc}") from None
    if rows:
        width = len(rows[0])
        for i, row in enumerate(rows[1:], start=2):
            if row and len(row) != width:
                raise DataError(f"inputs file {path}, row {i}: {len(row)} fields, the header "
                                f"has {width}")
    try:
        df = pd.read_csv(p, index_col=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataError(f"inputs file {path} is not a readable CSV: {exc}") from None
    if "time_s" not in df.columns:
        raise DataError(f"inputs file {path} has no time_s column")
    unknown = [c for c in df.columns if c != "time_s" and c not in columns]
    if unknown:
        raise DataError(f"inputs file {path}: unknown column(s) {', '.join(map(str, unknown))}; "
                        f"allowed with the {engine} engine: time_s, {', '.join(columns)}")
    if df.empty:
        raise DataError(f"inputs file {path} has no rows")
    num = df.apply(pd.to_numeric, errors="coerce")
    bad = ~np.isfinite(num.to_numpy(float))
    if bad.any():
        r, c = map(int, np.argwhere(bad)[0])
        raise DataError(f"inputs file {path}, row {r + 2}: {df.columns[c]} is not a finite "
                        f"number ({df.iat[r, c]})")
    t = num["time_s"].to_numpy()
    d = np.diff(t)
    if (d <= 0).any():
        r = int(np.argmax(d <= 0)) + 1
        raise DataError(f"inputs file {path}, row {r + 2}: time_s must increase strictly")
    off = np.zeros((len(t), 4))
    for j, c in enumerate(columns):
        if c in num:
            off[:, j] = num[c].to_numpy()
    return Schedule(tuple(t), tuple(map(tuple, off)))


def check_output_path(path: str, flag: str = "--out") -> None:
    """Fail early (before any work) when ``path`` cannot take an output file."""
    out = Path(path)
    if out.is_dir():
        raise InputError(f"{flag} {path} is a folder; give a file name")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{flag} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError(f"{flag} {path}: folder {parent} is not writable")


def write_csv_atomic(df, path: str, flag: str = "--out") -> None:
    """Write a DataFrame to CSV through a temporary file (never a half-written file)."""
    check_output_path(path, flag)
    out = Path(path)
    parent = out.parent if str(out.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=out.name, suffix=".tmp", dir=parent)
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        df.to_csv(tmp, float_format="%.10g")
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def cmd_simulate(args) -> int:
    from toolbox.flight.simulate import simulate, time_grid

    time_grid(args.duration, args.dt)  # validate before any work
    check_output_path(args.out)
    schedule = read_inputs_csv(args.inputs, args.engine) if args.inputs else None
    op = trim_from_args(args, actuators=not args.no_actuators)
    res = simulate(op, args.duration, args.dt, inputs=schedule, method=args.method)
    df = res.to_pandas()
    write_csv_atomic(df, args.out)
    if args.json:
        last = df.iloc[-1]
        emit_json({"out": str(args.out), "rows": len(df), "duration_s": args.duration,
                   "dt_s": args.dt, "method": args.method,
                   "final": {k: float(v) for k, v in last.items()}})
    else:
        print(f"simulated {args.duration:g} s at dt {args.dt:g} s ({args.method}); "
              f"wrote {len(df)} rows to {args.out}")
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
    p.add_argument("--out", required=True, help="output CSV file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_simulate)
