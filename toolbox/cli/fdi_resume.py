"""``fdi study --resume DIR``: the settings an interrupted study stored with its runs,
checked flag by flag as the parser would (a damaged or edited manifest is refused with the
file and the setting named), and taken over by the resumed run."""
from __future__ import annotations

import argparse

from toolbox.cli import explicit_dests
from toolbox.errors import InputError

__all__ = ["RUNTIME_FLAGS", "study_settings", "apply_study_resume"]


#: study flags that say how to run, not what: never stored with a run, free on resume
RUNTIME_FLAGS = ("workers", "scheduler", "json", "no_progress", "save", "out", "resume")


def study_settings(args) -> dict:
    """What an ``fdi study`` run computes, from its parsed flags (stored with the run)."""
    skip = set(RUNTIME_FLAGS) | {"func", "command", "fdi_command"}
    return {k: v for k, v in sorted(vars(args).items()) if k not in skip and not k.startswith("_")}


def _shown(v) -> str:
    return " ".join(map(str, v)) if isinstance(v, (list, tuple)) else str(v)


def _study_actions() -> dict:
    """The ``fdi study`` parser's actions by destination (to check stored settings)."""
    from toolbox.cli import build_parser

    def sub(p, name):
        acts = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        return acts[0].choices[name]

    return {a.dest: a for a in sub(sub(build_parser(["fdi"]), "fdi"), "study")._actions}


def _stored_value_ok(action, value) -> bool:
    """Whether ``value`` (read from a manifest) is what parsing ``action``'s flag gives."""
    if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
        return isinstance(value, bool)
    if value is None:
        return not action.required
    many = action.nargs in ("+", "*")
    if many != isinstance(value, list) or (many and not value):
        return False
    for x in (value if many else [value]):
        if isinstance(x, (bool, dict, list)) or x is None:
            return False
        if action.type is not None:
            try:
                parsed = action.type(str(x))
            except (argparse.ArgumentTypeError, ValueError, TypeError):
                return False
            if parsed != x:
                return False
        elif not isinstance(x, str):
            return False
        if action.choices is not None and x not in action.choices:
            return False
    return True


def _check_stored_settings(stored, where: str) -> None:
    """The settings of a stored study, each checked as its flag would be (a damaged or
    edited manifest is a :class:`DataError` naming the file and the setting)."""
    from toolbox.errors import DataError

    if not isinstance(stored, dict):
        raise DataError(f"{where}: its settings are not a JSON object; the manifest is damaged")
    actions = _study_actions()
    for k, v in stored.items():
        a = actions.get(k)
        if a is None:
            raise DataError(f"{where}: unknown setting {k!r}; the manifest is damaged or from "
                            f"another version (start a new --out folder)")
        if not _stored_value_ok(a, v):
            raise DataError(f"{where}: setting {k!r} is {v!r}, not a valid "
                            f"{'/'.join(a.option_strings) or k} value; the manifest is damaged")


def apply_study_resume(args) -> None:
    """Take the settings of the interrupted run in ``--resume DIR`` (refusing others)."""
    from toolbox.parallel import ChunkStore

    manifest = ChunkStore.read_manifest(args.resume)
    if manifest.get("kind") != "fdi study":
        raise InputError(f"--resume {args.resume} holds no fdi study run")
    _check_stored_settings(manifest.get("config", {}).get("settings", {}),
                           f"{args.resume}/{ChunkStore.MANIFEST}")
    stored = manifest.get("config", {}).get("settings", {})
    given = explicit_dests(args)
    for k, v in study_settings(args).items():
        # a flag given on the command line (even with its default value) must agree
        if k in stored and k in given and v != stored[k]:
            raise InputError(f"--resume takes the settings of {args.resume}; "
                             f"--{k.replace('_', '-')} {_shown(v)} differs from that run's "
                             f"({_shown(stored[k])}); leave it out or start a new --out folder")
    for k, v in stored.items():
        setattr(args, k, v)
