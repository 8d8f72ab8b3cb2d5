"""``faultcast fdi analyse``, ``fdi thresholds``, ``fdi bank``: FDI design before simulating.

``register_design_commands(fdi_subparsers)`` adds the commands to the ``fdi`` group
(:func:`toolbox.cli.fdi.register` calls it). ``analyse`` trims the flight condition,
linearises with actuators and reports which faults the sensor set detects and isolates,
analytically (normal rank of the fault transfer matrices) and structurally
(faultdiagnosistoolbox), the minimum detectable step fault per channel at a stated
false-alarm budget, and the cheapest sensor additions that isolate the actuator faults.
``thresholds`` sets the chi2 / CUSUM / GLR thresholds from false alarms per hour (and
says what a per-test Pf costs per hour); ``bank`` designs the fault-decoupling parity
residuals and prints their structure.
"""
from __future__ import annotations

import argparse
import math
import sys

from toolbox.cli import emit_json, note, whole_number
from toolbox.cli.flight import _finite, add_flight_condition, trim_from_args
from toolbox.errors import InputError


def _names(values, flag: str = None):
    """Comma or space separated names; a flag given with no name at all is refused
    (``--sensors ''`` would otherwise mean the defaults)."""
    out = []
    for v in values or []:
        out += [s.strip() for s in v.split(",") if s.strip()]
    if flag is not None and values is not None and not out:
        raise InputError(f"{flag} was given no names; leave it out for the default")
    return out


def _positive(text: str) -> float:
    v = _finite(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return v


def _costs(values):
    out = {}
    for item in _names(values):
        name, sep, val = item.partition("=")
        if not sep:
            raise InputError(f"--costs takes NAME=COST items, got {item!r}")
        try:
            c = float(val)
        except ValueError:
            raise InputError(f"cost of {name} is not a number: {val!r}") from None
        if not (math.isfinite(c) and c >= 0):
            raise InputError(f"cost of {name} must be a non-negative number, got {val}")
        out[name.strip()] = c
    return out


def _fmt(v) -> str:
    if isinstance(v, (bool,)) or v is None:
        return str(v)
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(f):
        return "inf"
    if f != 0 and (abs(f) >= 1e5 or abs(f) < 1e-3):
        return f"{f:.3g}"
    return f"{f:.4g}"


def cmd_analyse(args) -> int:
    from toolbox.fdi.analysis.diagnosability import DEFAULT_SENSORS, analyse

    if args.false_alarms_per_hour <= 0:
        raise InputError("--false-alarms-per-hour must be positive")
    sensors = _names(args.sensors, "--sensors") or list(DEFAULT_SENSORS)
    faults = _names(args.faults, "--faults") or None
    _names(args.candidates, "--candidates")
    if args.no_placement and (args.candidates is not None or args.costs is not None):
        raise InputError("--candidates and --costs set the sensor placement; leave out --no-placement")
    op = trim_from_args(args)
    std = None
    if getattr(args, "range_sensors", False):
        from toolbox.fdi.analysis.diagnosability import range_sensor_std

        std = range_sensor_std(None, sensors)
    res = analyse(op, sensors, faults, sensor_std=std,
                  false_alarms_per_hour=args.false_alarms_per_hour,
                  window=args.window, tests_per_s=args.tests_per_s,
                  detection_probability=args.detection_probability,
                  placement=not args.no_placement, candidates=_names(args.candidates) or None,
                  costs=_costs(args.costs), max_added=args.max_added, mso=not args.no_mso)
    if args.json:
        emit_json(res.to_dict())
        return 0
    out = sys.stdout
    out.write(f"sensors: {', '.join(res.sensors)}\n")
    cols = [c for c in ("unit", "detectable", "structurally_detectable", "mdf_steady",
                        "mdf_best_window") if c in res.detectability.columns]
    out.write("\ndetectability (minimum detectable step fault at "
              f"{args.false_alarms_per_hour:g} false alarms/h, pd {args.detection_probability:g})\n")
    w = max(len(f) for f in res.faults) + 2
    out.write("fault".ljust(w) + "".join(c.rjust(24) for c in cols) + "\n")
    for f, row in res.detectability[cols].iterrows():
        out.write(f.ljust(w) + "".join(_fmt(row[c]).rjust(24) for c in cols) + "\n")
    pairs = res.not_isolable_pairs
    spairs = res.structurally_not_isolable_pairs
    out.write("\nnot isolable (analytic): " + (", ".join(f"{a}/{b}" for a, b in pairs) or "none") + "\n")
    out.write("not isolable (structural): " + (", ".join(f"{a}/{b}" for a, b in spairs) or "none")
              + f"; structural redundancy {res.structural_redundancy}"
              + (f", {res.n_mso} MSO sets" if res.n_mso is not None else "") + "\n")
    if res.placement is not None:
        if res.placement.attrs.get("already"):
            out.write("sensor placement: the actuator faults are already isolable\n")
        elif len(res.placement) == 0:
            out.write(f"sensor placement: no addition of up to {args.max_added} sensors isolates "
                      f"the actuator faults\n")
        else:
            sol = "; ".join(f"{'+'.join(r.added)} (cost {r.cost:g})" for r in res.placement.itertuples())
            out.write(f"cheapest additions isolating the actuator faults: {sol}\n")
    return 0


def cmd_thresholds(args) -> int:
    from scipy import stats

    from toolbox.fdi.decision.rules import RULES, Decision, chi2_false_alarms_per_hour

    given = _names(args.rule, "--rule")
    rules = list(dict.fromkeys(given)) or list(RULES)
    bad = [r for r in rules if r not in RULES]
    if bad:
        raise InputError(f"unknown decision rule(s) {', '.join(bad)}; choose from {', '.join(RULES)}")
    if len(rules) < len(given):
        note(f"--rule: each rule is given once ({' '.join(rules)})")
    rows = []
    for r in rules:
        d = Decision(r, args.false_alarms_per_hour, args.dt, args.window, args.tests_per_s,
                     args.variance_ratio)
        row = {"rule": r, "threshold": d.threshold(args.channels),
               "tests_per_s": d.test_rate_per_s,
               "law": {"chi2": "exact upcrossing rate (white Gaussian)",
                       "cusum": "ARL0 by Brook-Evans chain, restart after alarm",
                       "glr": "Bonferroni upper bound"}[r]}
        rows.append(row)
    out = {"false_alarms_per_hour": args.false_alarms_per_hour, "channels": args.channels,
           "dt_s": args.dt, "window": args.window, "rules": rows}
    if args.pf is not None:
        if not (0 < args.pf < 1):
            raise InputError(f"--pf must be in (0, 1), got {args.pf}")
        stride = Decision("chi2", 1.0, args.dt, args.window, args.tests_per_s).stride
        eta = float(stats.chi2.isf(args.pf, args.window * args.channels))
        out["per_test_pf"] = {"pf": args.pf, "threshold": eta,
                              "false_alarms_per_hour": chi2_false_alarms_per_hour(
                                  eta, args.dt, args.window, stride, args.channels)}
    if args.json:
        emit_json(out)
        return 0
    for row in rows:
        sys.stdout.write(f"{row['rule']:>6}  threshold {row['threshold']:.6g}  at "
                         f"{row['tests_per_s']:g} tests/s  ({row['law']})\n")
    if "per_test_pf" in out:
        q = out["per_test_pf"]
        sys.stdout.write(f"chi2 at Pf {q['pf']:g} per test: threshold {q['threshold']:.6g} gives "
                         f"{q['false_alarms_per_hour']:.4g} false alarms per hour\n")
    return 0


def cmd_bank(args) -> int:
    from toolbox.fdi.analysis.diagnosability import DEFAULT_SENSORS
    from toolbox.fdi.residuals.decoupling import design_bank
    from toolbox.flight.linearize import linearize

    sensors = _names(args.sensors, "--sensors") or list(DEFAULT_SENSORS)
    faults = _names(args.faults, "--faults") or None
    op = trim_from_args(args)
    bank = design_bank(linearize(op, with_actuators=True), sensors, faults, window=args.window)
    st, g = bank.structure(), bank.relative_gain()
    if args.json:
        emit_json({"sensors": sensors, "faults": list(bank.faults), "window_samples": bank.s + 1,
                   "residuals": {r.name: {"blind": list(r.blind), "dim": r.dim,
                                          "structure": {f: int(st.loc[r.name, f]) for f in bank.faults},
                                          "relative_gain": {f: float(g.loc[r.name, f])
                                                            for f in bank.faults}}
                                 for r in bank.bank}})
        return 0
    w = max(len(r.name) for r in bank.bank) + 2
    sys.stdout.write(f"parity residuals over {bank.s + 1} samples; relative gain of each fault "
                     f"(structure 1 above 1e-3)\n")
    sys.stdout.write("residual".ljust(w) + "".join(f.rjust(12) for f in bank.faults) + "\n")
    for r in bank.bank:
        sys.stdout.write(r.name.ljust(w) + "".join(f"{g.loc[r.name, f]:12.3g}" for f in bank.faults)
                         + "\n")
    return 0


def register_design_commands(fsub) -> None:
    """Add ``analyse``, ``thresholds`` and ``bank`` to the ``fdi`` subcommand group ``fsub``."""
    p = fsub.add_parser("analyse", help="detectability, isolability, minimum detectable faults "
                                        "and sensor placement, before simulating")
    add_flight_condition(p)
    p.add_argument("--sensors", nargs="+", default=None, metavar="LIST",
                   help="measured signals, comma separated (default phi,theta,psi,p,q,r); any of "
                        "phi theta psi p q r alpha beta vt alt nx ny nz and <channel>_pos")
    p.add_argument("--faults", nargs="+", default=None, metavar="LIST",
                   help="faults (default: thrust, elevator, aileron, rudder and <sensor>_sensor "
                        "for every sensor)")
    p.add_argument("--range-sensors", action="store_true",
                   help="the sensors' noise of the flight test range's specification "
                        "(toolbox.flight.sensors) instead of the analysis' default")
    p.add_argument("--false-alarms-per-hour", type=_finite, default=0.1,
                   help="false-alarm budget of the chi-square test on the Kalman innovations")
    p.add_argument("--window", type=whole_number(1), default=5, help="chi-square window, samples of 0.1 s")
    p.add_argument("--tests-per-s", type=_positive, default=None,
                   help="tests per second (default: every sample, 10/s)")
    p.add_argument("--detection-probability", type=_finite, default=0.99,
                   help="detection probability defining the minimum detectable fault")
    p.add_argument("--candidates", nargs="+", default=None, metavar="LIST",
                   help="candidate sensors for placement (default: all not yet measured)")
    p.add_argument("--costs", nargs="+", default=None, metavar="NAME=COST",
                   help="sensor costs for placement (default 1 each)")
    p.add_argument("--max-added", type=whole_number(1), default=2, help="most sensors added in placement")
    p.add_argument("--no-placement", action="store_true", help="skip the sensor placement search")
    p.add_argument("--no-mso", action="store_true", help="do not count MSO sets")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_analyse)

    p = fsub.add_parser("thresholds", help="decision thresholds from a false-alarm budget per hour")
    p.add_argument("--false-alarms-per-hour", type=_finite, required=True,
                   help="budget of false alarms per flight hour (> 0)")
    p.add_argument("--rule", nargs="+", default=None, metavar="chi2|cusum|glr",
                   help="decision rules (default all)")
    p.add_argument("--channels", type=whole_number(1), default=6, help="whitened residual channels")
    p.add_argument("--dt", type=_positive, default=0.1, help="residual sample time, s")
    p.add_argument("--window", type=whole_number(1), default=5,
                   help="chi2 window / GLR longest window, samples")
    p.add_argument("--tests-per-s", type=_positive, default=None,
                   help="chi2 tests per second (default every sample)")
    p.add_argument("--variance-ratio", type=_finite, default=4.0, help="CUSUM covariance inflation")
    p.add_argument("--pf", type=_finite, default=None,
                   help="also: false alarms per hour of a chi2 threshold set from this per-test Pf")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_thresholds)

    p = fsub.add_parser("bank", help="fault-decoupling parity residual bank and its structure")
    add_flight_condition(p)
    p.add_argument("--sensors", nargs="+", default=None, metavar="LIST",
                   help="measured signals, comma separated (default phi,theta,psi,p,q,r)")
    p.add_argument("--faults", nargs="+", default=None, metavar="LIST",
                   help="faults, one residual blind to each (default the four actuators)")
    p.add_argument("--window", type=int, default=None,
                   help="parity window s (s + 1 samples; default chosen by the design)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_bank)
