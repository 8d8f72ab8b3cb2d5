"""The command line starts light: the top level lists every command without importing
the command modules, a command imports only its own module, and the log commands' start
does not import SciPy's statistics or pandas (structural checks, not timings)."""
import argparse
import importlib
import json
import subprocess
import sys
from pathlib import Path

import toolbox.cli as cli

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("pandas", "scipy.stats", "scipy.signal", "scipy.optimize", "control")


def _in_child(code: str):
    """Run ``code`` in a new interpreter (this checkout first on the path); its last
    stdout line is JSON."""
    r = subprocess.run([sys.executable, "-c", f"import sys; sys.path.insert(0, {str(ROOT)!r})\n"
                        + code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    return r, json.loads(r.stdout.strip().splitlines()[-1])


def test_the_command_table_is_what_the_modules_register():
    for name in cli.COMMAND_MODULES:
        p = cli.Parser(prog="faultcast")
        sub = p.add_subparsers(dest="command", parser_class=cli.Parser, metavar="COMMAND")
        importlib.import_module(name).register(sub)
        registered = [(a.dest, a.help) for a in sub._choices_actions]
        assert registered == list(cli.COMMANDS[name]), name


def test_top_level_help_lists_every_command_and_imports_none_of_them():
    r, js = _in_child(
        "import contextlib, io, json\n"
        "from toolbox.cli import main\n"
        "buf = io.StringIO()\n"
        "with contextlib.redirect_stdout(buf):\n"
        "    rc = main(['--help'])\n"
        "print(json.dumps({'rc': rc, 'help': buf.getvalue(), 'mods': sorted(sys.modules)}))\n")
    assert js["rc"] == 0, r.stderr
    for commands in cli.COMMANDS.values():
        for command, help_text in commands:
            assert command in js["help"]
            assert help_text.split()[0] in js["help"]
    loaded = set(js["mods"])
    assert not loaded & set(cli.COMMAND_MODULES)
    assert not loaded & set(HEAVY + ("numpy", "casadi"))


def test_a_command_builds_only_its_own_parsers():
    p = cli.build_parser(["fly", "--help"])
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == [c for cs in cli.COMMANDS.values() for c, _ in cs]
    # fly's own parser has its flags; another command is listed by name only
    assert any("--truth" in a.option_strings for a in sub.choices["fly"]._actions)
    assert not any(a.option_strings for a in sub.choices["trim"]._actions)
    full = cli.build_parser()
    fsub = next(a for a in full._actions if isinstance(a, argparse._SubParsersAction))
    assert any("--vt" in a.option_strings or "--vt-fps" in a.option_strings
               for a in fsub.choices["trim"]._actions)


def test_a_log_command_starts_without_scipy_statistics_or_pandas(tmp_path):
    missing = tmp_path / "none.csv"
    r, js = _in_child(
        "import json\n"
        "from toolbox.cli import main\n"
        f"rc = main(['fdi', 'detect', '--log', {str(missing)!r}, '--calibration', "
        f"{str(tmp_path / 'cal')!r}, '--json'])\n"
        "print(json.dumps({'rc': rc, 'mods': sorted(sys.modules)}))\n")
    assert js["rc"] == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "does not exist" in r.stderr
    loaded = set(js["mods"])
    assert "toolbox.cli.fdi" in loaded
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))
    assert not {"toolbox.cli.markets", "toolbox.cli.report", "toolbox.cli.range"} & loaded
