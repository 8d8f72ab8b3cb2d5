"""Prompt, clean stops on SIGINT and SIGTERM.

:func:`install` (the command line calls it) makes both signals set a flag and raise
:class:`toolbox.errors.Interrupted` (a ``KeyboardInterrupt`` carrying the signal
number, so the command exits 130 or 143 and every ``finally`` runs: temporary files are
removed, worker pools terminated).

CasADi catches a ``KeyboardInterrupt`` raised while one of its solvers (IPOPT, CVODES)
runs, prints a warning and returns normally. The flag survives that: long loops over
solves call :func:`check` between solves (or chunks of work) and stop there. Library
code can call :func:`check` freely; without :func:`install` it never raises.

A second signal during that cleanup is ignored (so the cleanup completes); a third ends
the process at once.

Worker processes call :func:`worker_init` so that a terminal's Ctrl-C (sent to the
whole process group) does not print a traceback in every worker; the parent stops them.
"""
from __future__ import annotations

import os
import signal
import threading
from typing import Optional

from toolbox.errors import Interrupted

__all__ = ["install", "check", "requested", "reset", "worker_init", "Interrupted"]

_state = {"signum": None, "installed": False, "count": 0}


def _handler(signum, frame):
    # the first signal raises; a second one is ignored so that the cleanup it started
    # (temporary files, worker pools) is not itself interrupted; a third ends the
    # process at once
    _state["signum"] = signum
    _state["count"] += 1
    if _state["count"] == 1:
        raise Interrupted(signum)
    if _state["count"] >= 3:
        os._exit(128 + signum)


def install() -> None:
    """Route SIGINT and SIGTERM to :class:`Interrupted` (main thread only; idempotent)."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    _state["installed"] = True


def requested() -> Optional[int]:
    """The signal number of a pending interrupt, or None."""
    return _state["signum"]


def check() -> None:
    """Raise :class:`Interrupted` if a signal arrived (e.g. during a CasADi solve that
    swallowed the ``KeyboardInterrupt``)."""
    if _state["signum"] is not None:
        raise Interrupted(_state["signum"])


def reset() -> None:
    """Forget a pending interrupt (tests, or a caller that handled it)."""
    _state["signum"] = None
    _state["count"] = 0


def worker_init() -> None:
    """Initializer of worker processes: ignore SIGINT (the parent handles it and
    terminates the workers), default SIGTERM, no inherited pending interrupt."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _state["signum"] = None
    _state["count"] = 0
    _state["installed"] = False
