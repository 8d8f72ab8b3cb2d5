"""``faultcast reproduce`` and ``faultcast demo``: run every study and benchmark, write one report."""
from __future__ import annotations

import argparse
import sys
from typing import Any

from toolbox.errors import InputError

HELP_REPRODUCE = "run every study of the source and write DIR/report.html and DIR/report.md"


def add_arguments(p: argparse.ArgumentParser, *, with_quick: bool = True, with_only: bool = True) -> None:
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (created if needed; only files inside it are written)")
    if with_quick:
        p.add_argument("--quick", action="store_true",
                       help="fewer Monte Carlo runs and coarser grids (a few minutes)")
    if with_only:
        p.add_argument("--only", nargs="+", metavar="NAME", default=None,
                       help="run only these studies (e.g. fdi_detection) or benchmarks "
                            "(bench.fdi, or 'bench' for all); the others are marked 'not run'")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object with the outcome on stdout (nothing else)")
    p.add_argument("--cache", metavar="DIR", default=None,
                   help="keep the long, resumable runs (the LPPLS indicator histories) in DIR between "
                        "runs: a rerun or a run after an interrupt continues them")


def _register_reproduce(subparsers: Any) -> None:
    p = subparsers.add_parser("reproduce", help=HELP_REPRODUCE, description=HELP_REPRODUCE + ".")
    add_arguments(p)
    p.set_defaults(func=handle)


def run(out: str, quick: bool, only: Any, as_json: bool, cache: Any = None) -> int:
    """Run :func:`toolbox.report.reproduce.reproduce` and report like the CLI does."""
    if out is None or not str(out).strip():
        raise InputError("--out must name a folder")
    import matplotlib

    matplotlib.use("Agg")
    from toolbox.report.reproduce import reproduce

    # SIGINT/SIGTERM: reproduce writes the report of what ran, then raises
    # toolbox.errors.Interrupted whose hint (where the report is) the command line prints
    result = reproduce(out, quick=quick, only=only, quiet_stdout=as_json, cache=cache)
    if as_json:
        from toolbox.cli import emit_json

        emit_json(result.to_dict())
    else:
        print(f"report: {result.report_html} (and {result.report_md.name} beside it); "
              f"{'quick' if quick else 'full'} run in {result.elapsed_s:.1f} s")
    if not result.ok:
        print(f"faultcast: reproduce: {result.failure_message()}", file=sys.stderr)
        return 1
    return 0


def handle(args: argparse.Namespace) -> int:
    return run(args.out, bool(args.quick), args.only, bool(args.json), getattr(args, "cache", None))


HELP_DEMO = "the quick reproduction of the source (same as 'reproduce --quick')"


def _register_demo(subparsers: Any) -> None:
    p = subparsers.add_parser("demo", help=HELP_DEMO, description=HELP_DEMO + ".")
    add_arguments(p, with_quick=False, with_only=False)
    p.set_defaults(func=handle_demo)


def handle_demo(args: argparse.Namespace) -> int:
    return run(args.out, True, None, bool(args.json), getattr(args, "cache", None))


def register(subparsers: Any) -> None:
    _register_reproduce(subparsers)
    _register_demo(subparsers)
