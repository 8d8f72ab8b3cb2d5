"""Where a command's runs go: ``--workers N`` local processes or ``--scheduler ADDRESS``, a
dask.distributed cluster (``fdi study``, ``fdi benchmark``); the same numbers either way."""
from __future__ import annotations

import sys

from toolbox.errors import InputError

WORKERS_HELP = "local worker processes (default: all cores); results do not depend on it"
SCHEDULER_HELP = ("run on this dask.distributed scheduler's workers (e.g. tcp://host:8786) "
                  "instead of local processes; the same numbers")


def add_worker_flags(p, *, workers_type, workers_help: str = WORKERS_HELP,
                     scheduler_help: str = SCHEDULER_HELP) -> None:
    """``--workers N`` (default: all cores) and ``--scheduler ADDRESS`` on parser ``p``."""
    p.add_argument("--workers", type=workers_type, default=None, help=workers_help)
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help=scheduler_help)


def note_capped_workers(workers):
    """``--workers`` capped at the cores, said once on stderr; returns the count to use."""
    from toolbox.parallel import cap_workers

    nw, note = cap_workers(workers)
    if note:
        print(f"faultcast: note: --workers {workers}: {note}", file=sys.stderr)
    return nw


def executor_from_flags(args):
    """``(executor, workers, client)`` from ``--scheduler`` / ``--workers``: no executor and
    the capped worker count locally; the cluster's executor and its client (the caller
    closes it) with ``--scheduler``, which ``--workers`` may not accompany."""
    if args.scheduler is None:
        return None, note_capped_workers(args.workers), None
    if args.workers is not None:
        raise InputError("--workers sets local processes; with --scheduler the cluster's "
                         "workers run the study (give one of the two)")
    from toolbox.parallel import connect_scheduler

    client = connect_scheduler(args.scheduler)    # probed: never hangs, one line
    return client.get_executor(), None, client
