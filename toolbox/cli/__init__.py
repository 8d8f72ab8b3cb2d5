"""The ``faultcast`` command line.

Each command group lives in its own module of this package and exposes
``register(subparsers)``; handlers return an exit status. Bad arguments and library
errors (:class:`toolbox.errors.FaultcastError`) end with a one-line message on stderr
and exit status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import re
import sys
from typing import Any, List, Optional

from toolbox.errors import FaultcastError

#: command modules, in the order their commands appear in ``--help``
COMMAND_MODULES = [
    "toolbox.cli.flight",
    "toolbox.cli.fdi",
    "toolbox.cli.markets",
    "toolbox.cli.report",
    "toolbox.cli.range",
]

#: the commands each command module registers, with their one-line help: the top-level
#: parser lists them without importing the modules, and only the module of the command
#: asked for is imported and builds its parsers (a test checks this table against them)
COMMANDS = {
    "toolbox.cli.flight": (
        ("trim", "trim the F-16 at a flight condition"),
        ("linearize", "linearise the F-16 at a trimmed flight condition"),
        ("simulate", "simulate the F-16 from trim and write a CSV")),
    "toolbox.cli.fdi": (
        ("fdi", "F-16 actuator fault detection and isolation"),),
    "toolbox.cli.markets": (
        ("lppl", "LPPL crash-time fits, the confidence indicator and its backtest"),
        ("ews", "early warning system for stock-market crashes (signals approach, source ch. 6)")),
    "toolbox.cli.report": (
        ("reproduce", "run every study of the source and write DIR/report.html and "
                      "DIR/report.md"),
        ("demo", "the quick reproduction of the source (same as 'reproduce --quick')")),
    "toolbox.cli.range": (
        ("fly", "fly a range scenario (closed loop, turbulence, failures)"),),
}


class UsageError(Exception):
    """Raised by the parser instead of printing usage and exiting."""


def _default_text(value) -> str:
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    if isinstance(value, (list, tuple)):
        return " ".join(_default_text(v) for v in value)
    return str(value)


class HelpFormatter(argparse.HelpFormatter):
    """Shows a flag's default once: not for required flags, switches or flags without
    one (None), and not when the help text already states it."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if (d is None or d is False or d is argparse.SUPPRESS or d == [] or action.required
                or not action.option_strings or "default" in text.lower()):
            return text
        shown = _default_text(d)
        if f"({shown})" in text or f"({d})" in text:
            return text
        return f"{text} (default: {shown})".replace("%", "%%") if "%" not in text else text


class Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        # negative numbers in e-notation (-1e3) are values, not options
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message: str) -> None:  # one line, no usage dump
        raise UsageError(f"{self.prog}: {message}")


def _jsonable(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def whole_number(lo: int, hi: int = None, what: str = ""):
    """An argparse type for counts, seeds and sizes: a whole number >= ``lo`` (and <=
    ``hi``, "too many ``what``" beyond); ``1e3`` counts as 1000. Every command uses it."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            try:
                f = float(text)
            except ValueError:
                raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
            if not (f == f and abs(f) != float("inf") and f.is_integer()):
                raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
            v = int(f)
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {v}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"{v:,} is too many{what}: at most {hi:,}")
        return v
    return parse


def note(text: str) -> None:
    """A one-line note on stderr (``faultcast: note: ...``)."""
    print(f"faultcast: note: {one_line(text)}", file=sys.stderr)


class _Given(argparse.Action):
    """Store a value, remembering which flag set it (so a flag and its old name given
    together are refused instead of the later one silently winning)."""

    def __init__(self, option_strings, dest, convert=None, new_name=None, **kwargs):
        self.convert = convert
        self.new_name = new_name
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        given = getattr(namespace, "_flags_given", None)
        if given is None:
            given = {}
            setattr(namespace, "_flags_given", given)
        first = given.get(self.dest)
        if first is not None and first != option_string:
            parser.error(f"{first} and {option_string} are the same setting; give one of them")
        given[self.dest] = option_string
        if self.new_name is not None and not getattr(namespace, "_reparse", False):
            if self.convert is None:
                note(f"{option_string} is the old name of {self.new_name} (it still works)")
            else:
                note(f"{option_string} {values} is the old form of {self.new_name} "
                     f"{self.convert(values)} (it still works)")
        setattr(namespace, self.dest, values if self.convert is None else self.convert(values))


def add_renamed(p, new: str, old, *, old_convert=None, was: str = None, **kwargs):
    """Add flag ``new`` and keep each name in ``old`` as an alias of it.

    An old name stores into the same destination (through ``old_convert`` when its unit
    differs, e.g. an excluded bound) and prints a one-line note on stderr naming the new
    flag; the two given together are refused. The aliases are left out of ``--help``
    (the new flag's help says which names it replaces, or ``was``)."""
    old = [old] if isinstance(old, str) else list(old)
    dest = kwargs.pop("dest", new.lstrip("-").replace("-", "_"))
    help_text = kwargs.pop("help", "")
    was = was or ", ".join(old)
    action = p.add_argument(new, dest=dest, action=_Given,
                            help=f"{help_text} (old name: {was})" if help_text else None,
                            **kwargs)
    alias_kw = {k: v for k, v in kwargs.items() if k in ("type", "metavar", "nargs", "choices")}
    for name in old:
        p.add_argument(name, dest=dest, action=_Given, new_name=new, convert=old_convert,
                       default=argparse.SUPPRESS, help=argparse.SUPPRESS, **alias_kw)
    return action


class _Unset:
    def __repr__(self):
        return "<unset>"


_UNSET = _Unset()


def explicit_dests(args) -> set:
    """The settings (argparse destinations) the command line gave explicitly, as opposed
    to defaults: a flag given with its default value counts as given.

    Used where a stored run's settings meet the command line (``--resume``): a flag the
    user typed that differs from the stored run is refused instead of silently ignored.
    Needs the ``_argv`` and ``_parser`` that :func:`main` records on ``args``.
    """
    argv, parser = getattr(args, "_argv", None), getattr(args, "_parser", None)
    if argv is None or parser is None:
        return set()
    argv = list(argv)
    while True:   # down the subcommands to the leaf parser
        sub = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not sub:
            break
        idx = next((i for i, tok in enumerate(argv) if tok in sub[0].choices), None)
        if idx is None:
            return set()
        parser, argv = sub[0].choices[argv[idx]], argv[idx + 1:]
    ns = argparse.Namespace(_reparse=True)
    dests = {a.dest for a in parser._actions if a.dest is not argparse.SUPPRESS}
    for d in dests:
        setattr(ns, d, _UNSET)
    ns, _ = parser.parse_known_args(argv, ns)
    return {d for d in dests if getattr(ns, d, _UNSET) is not _UNSET}


def one_line(message: str) -> str:
    """A message folded onto one line (library messages may carry newlines)."""
    return " ".join(str(message).split())


def require_subcommand(parser: argparse.ArgumentParser):
    """A handler for a command group called without its subcommand: one line, exit 2."""
    def handler(args) -> int:
        sub = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        names = ", ".join(sorted(sub[0].choices)) if sub else ""
        print(f"{parser.prog}: choose a subcommand ({names}); {parser.prog} --help for more",
              file=sys.stderr)
        return 2
    return handler


def guarded(fn, *args) -> int:
    """Run a script's ``main`` with the command line's error contract (study scripts)."""
    try:
        return int(fn(*args) or 0)
    except FaultcastError as exc:
        print(f"error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"error: cannot read or write{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2


def emit_json(obj: Any) -> None:
    """Print one JSON object on stdout (non-finite floats become null). When a compiled
    part fell back to another build in this process (no compiler, a failed compile), a
    dict gets a ``"build"`` entry naming which build of each part ran
    (:func:`toolbox.codegen.builds`); with every part compiled the output is unchanged."""
    if isinstance(obj, dict) and "build" not in obj:
        from toolbox.codegen import builds

        b = builds()
        if any(v not in ("compiled", "simd", "scalar") for v in b.values()):
            obj = {**obj, "build": b}
    sys.stdout.write(json.dumps(_jsonable(obj), allow_nan=False) + "\n")


def _version() -> str:
    import toolbox

    return toolbox.__version__


def _command_of(argv) -> Optional[str]:
    """The command ``argv`` asks for (its first word), or None (no command, ``--help``)."""
    for tok in argv:
        if tok == "--":
            continue
        return None if tok.startswith("-") else tok
    return None


def build_parser(argv: Optional[List[str]] = None) -> Parser:
    """The command line's parser.

    Without ``argv``, every command's parsers are built (every command module imported).
    With ``argv``, only the module of the command it asks for is imported and builds its
    parsers; the other commands are listed by name and help (``COMMANDS``), so that
    ``--help`` shows them all and a light command does not pay for the others' imports.
    """
    parser = Parser(prog="faultcast", description="Fault detection and forecast in dynamical systems.")
    parser.add_argument("--version", action="version", version=f"faultcast {_version()}")
    sub = parser.add_subparsers(dest="command", parser_class=Parser, metavar="COMMAND")
    wanted = None if argv is None else _command_of(argv)
    for name in COMMAND_MODULES:
        listed = COMMANDS.get(name)
        if argv is not None and listed is not None and wanted not in {c for c, _ in listed}:
            for command, help_text in listed:   # named only: its module is not imported
                sub.add_parser(command, help=help_text, add_help=False)
            continue
        try:
            mod = importlib.import_module(name)
        except ImportError as exc:     # say which commands are missing, and why
            if name not in _SAID_MISSING:
                _SAID_MISSING.add(name)
                print(f"faultcast: note: the commands of {name} are not available: "
                      f"{type(exc).__name__}: {exc}", file=sys.stderr)
            continue
        mod.register(sub)
    return parser


_SAID_MISSING: set = set()


def main(argv: Optional[List[str]] = None) -> int:
    """Run the command line; returns the exit status.

    SIGINT and SIGTERM stop any command at once (exit 130 / 143; see
    :mod:`toolbox.interrupt`); the previous signal handlers are restored afterwards.
    """
    import signal

    from toolbox import interrupt

    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    interrupt.reset()
    interrupt.install()
    try:
        return _main(argv)
    finally:
        interrupt.reset()
        for sig, h in saved.items():
            try:
                signal.signal(sig, h)
            except (ValueError, TypeError):  # not the main thread / not settable
                pass


def _main(argv: Optional[List[str]] = None) -> int:
    from toolbox import interrupt

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    try:
        args = parser.parse_args(argv)
        args._argv = argv
        args._parser = parser
        if not getattr(args, "func", None):
            names = ", ".join(sorted(parser._subparsers._group_actions[0].choices))
            print(f"faultcast: choose a command ({names}); faultcast --help for more",
                  file=sys.stderr)
            return 2
        from toolbox import progress

        quiet = bool(getattr(args, "json", False) or getattr(args, "no_progress", False))
        progress.suppress(quiet)        # --json: stdout and stderr stay clean
        try:
            status = int(args.func(args) or 0)
        finally:
            progress.suppress(False)
        interrupt.check()   # a signal a solver swallowed still ends the run as interrupted
        return status
    except UsageError as exc:
        print(one_line(str(exc)), file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    except FaultcastError as exc:
        print(f"faultcast: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file that cannot be read or written
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"faultcast: cannot read or write{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # SIGINT (130) or SIGTERM (143): finished work is kept
        status = getattr(exc, "exit_status", 130)
        name = {130: "SIGINT", 143: "SIGTERM"}.get(status, "a signal")
        hint = getattr(exc, "hint", None) or "stopped"
        print(f"faultcast: interrupted ({name}); {hint}", file=sys.stderr)
        return status
    except Exception as exc:  # a defect, not bad input: one line, or the traceback on request
        if os.environ.get("FAULTCAST_DEBUG"):
            raise
        msg = one_line(str(exc))
        print(f"faultcast: internal error ({type(exc).__name__}: {msg}); "
              f"set FAULTCAST_DEBUG=1 for the traceback", file=sys.stderr)
        return 1


def entry() -> None:
    """The ``faultcast`` program: :func:`main`, then exit with its status.

    After an interrupt (130 / 143) every ``finally`` has run (files closed, temporary
    files removed, workers terminated); the process then ends at once instead of
    spending a second tearing down CasADi's objects, so a Ctrl-C feels immediate.
    """
    status = main()
    if status in (130, 143):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(status)
    sys.exit(status)


if __name__ == "__main__":  # pragma: no cover
    entry()
