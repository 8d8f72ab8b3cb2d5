"""``faultcast fdi benchmark``: the FDI scoreboard on the flight test range
(:mod:`toolbox.fdi.benchmark`).

Flies the standard randomised campaign (the shipped default, or ``--scenario FILE``'s
flight with the drawn faults), lets every design diagnose every run and prints the
scoreboard (``--json``: one object; ``--out DIR``: CSV tables, the JSON and the
detection-against-size plot).
"""
from __future__ import annotations

import argparse

from toolbox.cli import emit_json, whole_number
from toolbox.cli.flight import _finite
from toolbox.cli.workers import add_worker_flags
from toolbox.errors import InputError


def _names(text: str):
    return [s.strip() for s in text.split(",") if s.strip()]


def register_bench_command(fsub) -> None:
    """Add ``benchmark`` to the ``fdi`` subcommand group ``fsub``."""
    p = fsub.add_parser("benchmark", help="the FDI scoreboard: every design on a randomised "
                                          "campaign of range runs")
    p.add_argument("--scenario", default=None, metavar="FILE",
                   help="fly this scenario's flight (its failures dropped; the benchmark draws "
                        "its own) instead of the default campaign")
    p.add_argument("--runs", type=whole_number(1, 10 ** 6, " runs"), default=None,
                   help="runs in all, fault-free, actuator-faulted and sensor-faulted in the "
                        "campaign's proportions (default 4880: 3700, 750 and 430)")
    p.add_argument("--turbulence", choices=("light", "moderate", "severe"), default=None,
                   help="fly the campaign in this turbulence (default: the campaign's, moderate); "
                        "the designs are told the level")
    p.add_argument("--truth", choices=("lofi", "hifi", "jsbsim"), default=None,
                   help="the true aircraft flown (default lofi; hifi: the hi-fi F-16 under the "
                        "lo-fi designer's FCS, calibrating designs calibrated on hi-fi flights; "
                        "jsbsim: JSBSim's F-16 with its own FCS, every design calibrated on "
                        "fault-free JSBSim flights, the jsbsim extra)")
    add_worker_flags(p, workers_type=whole_number(1),
                     scheduler_help="run the blocks on this dask scheduler's workers "
                                    "(dask.distributed) instead of local processes; the same "
                                    "numbers")
    p.add_argument("--seed", type=whole_number(0), default=None,
                   help="campaign seed (default 0, or the scenario's)")
    p.add_argument("--designs", default=None, metavar="A,B",
                   help="designs to score, comma separated (default: every registered design "
                        "that imports)")
    p.add_argument("--false-alarms-per-hour", type=_finite, default=0.01,
                   help="the budget every design sets its thresholds for (> 0)")
    p.add_argument("--block", type=whole_number(1, 1024), default=32,
                   help="runs flown side by side per task (memory: about 5 MB per 30 s run)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="a new (or empty) folder: every finished block of runs is kept there "
                        "as it completes (an interrupted run continues with --resume DIR), "
                        "then scoreboard.csv, per_kind.csv, detection_by_size.csv/.png, "
                        "runs.csv and benchmark.json")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the interrupted run in DIR with its settings (the blocks "
                        "already there are not flown again; the same numbers as one "
                        "uninterrupted run)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--logs", nargs="+", default=None, metavar="PATH",
                   help="score these labelled flight logs (files or folders) with --calibration "
                        "instead of flying the campaign")
    p.add_argument("--calibration", default=None, metavar="CAL",
                   help="the folder 'fdi calibrate' wrote (with --logs)")
    p.add_argument("--calibration-runs", type=whole_number(1, 10 ** 5, " runs"), default=None,
                   help="with --truth jsbsim: fault-free JSBSim flights the designs calibrate "
                        "on (default 240: 2 flight hours of 30 s runs)")
    p.set_defaults(func=cmd_benchmark)


def campaign_from_args(args):
    from toolbox.fdi.benchmark.campaign import (campaign_from_scenario, campaign_variant,
                                                default_campaign)

    if args.scenario is not None:
        c = campaign_from_scenario(args.scenario, args.seed)
    else:
        c = default_campaign(0 if args.seed is None else args.seed)
    c = campaign_variant(c, getattr(args, "turbulence", None), getattr(args, "truth", None))
    return c.scaled(args.runs) if args.runs is not None else c


#: the flags that say what a benchmark run computes (kept in its folder; taken on resume)
SETTINGS = {"scenario": None, "runs": None, "seed": None, "designs": None,
            "false_alarms_per_hour": 0.01, "block": 32, "turbulence": None, "truth": None}
KIND = "fdi benchmark"


def _apply_resume(args) -> None:
    """Take the settings of the run in ``--resume DIR`` (refusing different ones)."""
    from toolbox.parallel import ChunkStore

    manifest = ChunkStore.read_manifest(args.resume)
    if manifest.get("kind") != KIND:
        raise InputError(f"--resume {args.resume} holds no fdi benchmark run")
    stored = manifest.get("config", {}).get("settings", {})
    for k, default in SETTINGS.items():
        v = getattr(args, k)
        if v != default and k in stored and v != stored[k]:
            raise InputError(f"--resume takes the settings of {args.resume}; "
                             f"--{k.replace('_', '-')} differs from that run's "
                             f"({stored[k]!r}); leave it out or start a new --out folder")
    for k, v in stored.items():
        if k in SETTINGS:
            setattr(args, k, v)


def cmd_benchmark(args) -> int:
    import math

    from toolbox.cli.workers import executor_from_flags
    from toolbox.fdi.benchmark.report import benchmark_json, format_table, write_outputs
    from toolbox.fdi.benchmark.runner import (benchmark_fingerprint, n_blocks, resolve_designs,
                                              run_benchmark)
    from toolbox.parallel import ChunkStore

    if args.resume is not None and args.out is not None:
        raise InputError("give --out DIR for a new run or --resume DIR to continue one, not both")
    if args.resume is not None:
        _apply_resume(args)
    budget = args.false_alarms_per_hour
    if not (math.isfinite(budget) and budget > 0):
        raise InputError(f"--false-alarms-per-hour must be positive, got {budget:g}")
    # the designs' chi-square and GLR thresholds on the designer's residual samples:
    # a budget they cannot meet is refused now, not after the designs are prepared
    from toolbox.fdi.decision.rules import Decision
    from toolbox.fdi.thesis.pipeline import FDIConfig

    for rule in ("chi2", "glr"):
        Decision(rule, budget, FDIConfig().sample_s, 5)
    if getattr(args, "logs", None) is not None:
        from toolbox.cli.fdi_logs import cmd_benchmark_logs

        return cmd_benchmark_logs(args)
    if getattr(args, "calibration", None) is not None:
        raise InputError("--calibration goes with --logs PATH...")
    if getattr(args, "truth", None) == "jsbsim":
        from toolbox.cli.fdi_jsbsim import cmd_benchmark_jsbsim

        return cmd_benchmark_jsbsim(args)
    names = resolve_designs(None if args.designs is None else _names(args.designs))
    _check_before_running(args)
    if args.out is not None:
        from pathlib import Path

        if Path(args.out).exists() and not Path(args.out).is_dir():
            raise InputError(f"--out {args.out} is a file; give a folder")
        ChunkStore.check_new(args.out)
    campaign = campaign_from_args(args)
    fp = benchmark_fingerprint(campaign, names, budget, args.block)
    nb = n_blocks(campaign, args.block)
    folder = args.resume if args.resume is not None else args.out
    store = None
    if args.resume is not None:
        store = ChunkStore.open(args.resume, fp, nb)
    progress = False if (args.json or args.no_progress) else None
    executor, workers, client = executor_from_flags(args)
    if args.out is not None:
        store = ChunkStore.create(args.out, {"settings": {k: getattr(args, k) for k in SETTINGS}},
                                  fp, nb, kind=KIND)
    try:
        run = run_benchmark(campaign, names, false_alarms_per_hour=budget, workers=workers,
                            block=args.block, progress=progress, executor=executor,
                            store=store)
    finally:
        if client is not None:
            client.close()
    if store is not None:
        store.mark_complete()
    files = write_outputs(run, folder) if folder is not None else {}
    js = benchmark_json(run)
    if args.designs is None:
        from toolbox.fdi.benchmark.runner import left_out_designs

        js["designs_left_out"] = left_out_designs()      # said on stderr too
    if args.json:
        if files:
            js["files"] = files
        emit_json(js)
        return 0
    print(f"fdi benchmark: {campaign.name!r}, {campaign.runs} runs ({campaign.fault_free_runs} "
          f"fault-free, {campaign.faulted_runs} actuator-faulted, "
          f"{campaign.sensor_faulted_runs} sensor-faulted), seed {campaign.seed}, budget "
          f"{budget:g} false alarms per hour; {js['flight_hours']:.2f} fault-free flight hours; "
          f"{run.elapsed_s:.0f} s")
    print(format_table(run))
    for n, t in js["targets"].items():
        missed = [k for k, v in t.items() if isinstance(v, dict) and v.get("met") is False]
        print(f"  {n}: targets {'all met' if t['all_met'] else 'missed: ' + ', '.join(missed)}")
    for k, v in files.items():
        print(f"  wrote {v}")
    return 0


def _check_before_running(args) -> None:
    """What can be known before the campaign: ``--out`` is a new or empty folder (the
    refusals of ``fdi study --out``) in which a file can really be written (a read-only
    place fails now, not after the campaign), and a ``--workers`` above the cores is
    capped with a note."""
    from toolbox.cli.workers import note_capped_workers
    from toolbox.output import check_writable_folder
    from toolbox.parallel import check_new_folder

    if getattr(args, "out", None) is not None:
        check_new_folder(args.out, "--out")
        check_writable_folder(args.out, "--out")
    note_capped_workers(args.workers)
