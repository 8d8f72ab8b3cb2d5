"""Seeds and flags a command would silently ignore: ``--seed 0`` is a seed like any other,
and a flag given against a stored run's settings or a scenario's is refused."""
import json

import pytest

from toolbox.cli import build_parser, explicit_dests, main
from toolbox.parallel import ChunkStore


def _args(argv):
    args = build_parser().parse_args(argv)
    args._argv, args._parser = argv, build_parser()
    return args


def test_explicit_dests_tells_given_flags_from_defaults():
    a = _args(["fdi", "study", "--seed", "0", "--runs=3", "--dur", "30"])
    assert explicit_dests(a) >= {"seed", "runs", "duration"}
    assert "pf" not in explicit_dests(a) and "window" not in explicit_dests(a)
    assert explicit_dests(_args(["fdi", "study"])) == set()


@pytest.mark.parametrize("given, seed", [([], 3), (["--seed", "0"], 0), (["--seed", "7"], 7)])
def test_detect_on_a_scenario_uses_the_given_seed(capsys, given, seed):
    rc = main(["fdi", "detect", "--scenario", "elevator_jam", *given, "--json"])
    out = capsys.readouterr().out
    assert rc == 0 and json.loads(out)["seed"] == seed      # the shipped scenario's seed is 3


def test_a_scenario_refuses_the_flags_it_sets(capsys):
    rc = main(["fdi", "detect", "--scenario", "elevator_jam", "--vt", "500", "--duration", "30"])
    err = capsys.readouterr().err
    assert rc == 2 and "leave out --vt, --duration" in err


@pytest.mark.parametrize("flag, value, shown", [
    ("--seed", "0", "--seed 0 differs from that run's (3)"),
    ("--duration", "30", "--duration 30.0 differs from that run's (20.0)"),
])
def test_resume_refuses_a_given_flag_even_at_its_default(tmp_path, capsys, flag, value, shown):
    store = ChunkStore.create(tmp_path / "r", {"settings": {"seed": 3, "runs": 2, "duration": 20.0},
                                               "seed": 3}, "x", 1, kind="fdi study")
    rc = main(["fdi", "study", "--resume", str(store.path), flag, value])
    err = capsys.readouterr().err
    assert rc == 2 and shown in err and err.count("\n") == 1


def test_fly_and_benchmark_take_seed_0_as_given():
    a = build_parser().parse_args(["fly", "elevator_jam", "--save", "x.csv", "--seed", "0"])
    assert a.seed == 0
    from toolbox.cli.fdi_bench import campaign_from_args

    b = build_parser().parse_args(["fdi", "benchmark", "--scenario", "elevator_jam", "--seed", "0",
                                   "--runs", "2"])
    assert campaign_from_args(b).seed == 0
    b = build_parser().parse_args(["fdi", "benchmark", "--scenario", "elevator_jam", "--runs", "2"])
    assert campaign_from_args(b).seed == 3
