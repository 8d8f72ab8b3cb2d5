"""The fdi package by role: every shipped design is one module of ``toolbox.fdi.designs``
registered by name, and a design module written anywhere joins the benchmark through
:func:`~toolbox.fdi.benchmark.design.register_design` and is scored like the shipped ones."""
import importlib
import inspect
import pkgutil
from dataclasses import replace

import pytest

import toolbox.fdi.designs as designs_package
from toolbox.errors import InputError
from toolbox.fdi.benchmark.campaign import default_campaign
from toolbox.fdi.benchmark.design import (DESIGNS, Design, make_design,
                                          register_design, unregister_design)
from toolbox.fdi.benchmark.knowledge import DesignerKnowledge
from toolbox.flight.control import MEAS_NAMES
from fdi_toy_design import position_gap_verdicts

ROLES = ("residuals", "decision", "isolation", "analysis", "monitor", "augmented", "benchmark",
         "designs", "thesis")


class SurfaceGap(Design):
    """A tiny design for the test: an alarm whenever the measured elevator position is more
    than 2 deg from the flight control system's elevator command, isolated as a jam at the
    last measured position."""

    name = "surface_gap"
    description = "measured elevator position against its command, 2 deg"
    sensors = ("elevator_pos",)

    def prepare(self, knowledge):
        assert isinstance(knowledge, DesignerKnowledge)
        self.k = MEAS_NAMES.index("elevator")

    def diagnose(self, batch):
        return position_gap_verdicts(batch, self.k)


class NotADesign:
    pass


@pytest.fixture
def surface_gap():
    target = register_design("surface_gap", SurfaceGap)
    yield target
    unregister_design("surface_gap")
    assert "surface_gap" not in DESIGNS


def test_the_fdi_package_has_one_subpackage_per_role():
    import toolbox.fdi as fdi

    subs = {m.name for m in pkgutil.iter_modules(fdi.__path__) if m.ispkg}
    assert subs == set(ROLES)
    # no module left beside the roles
    assert not [m.name for m in pkgutil.iter_modules(fdi.__path__) if not m.ispkg]


def test_every_shipped_design_is_one_registered_module_of_designs():
    by_module = {}
    for name, target in DESIGNS.items():
        module, cls = target.split(":")
        by_module.setdefault(module, set()).add(cls)
    modules = [m.name for m in pkgutil.iter_modules(designs_package.__path__,
                                                    "toolbox.fdi.designs.")]
    assert set(by_module) == set(modules)
    for m in modules:
        mod = importlib.import_module(m)
        concrete = {n for n, c in vars(mod).items()
                    if inspect.isclass(c) and issubclass(c, Design) and c.__module__ == m
                    and not inspect.isabstract(c) and not n.startswith("_")}
        assert concrete == by_module[m], m
    for name in DESIGNS:
        assert isinstance(make_design(name), Design)


def test_a_registered_design_module_is_scored_by_the_benchmark(surface_gap):
    from toolbox.fdi.benchmark.report import benchmark_json
    from toolbox.fdi.benchmark.runner import available_designs, resolve_designs, run_benchmark

    assert surface_gap == f"{__name__}:SurfaceGap"
    assert "surface_gap" in available_designs()
    assert resolve_designs(["surface_gap"]) == ("surface_gap",)
    assert isinstance(make_design("surface_gap", 0.1), SurfaceGap)
    c = replace(default_campaign().scaled(10), kinds=("jam",), surfaces=("elevator",))
    res = run_benchmark(c, ["surface_gap"], workers=1, block=5, progress=False)
    row = benchmark_json(res)["designs"]["surface_gap"]
    assert row["sensors"] == ["elevator_pos"] and row["uses_surface_positions"] is True
    # the measured elevator position shows every jam >= 2 deg from its command
    assert row["detection_rate"] is not None and row["detection_rate"] > 0


def test_register_design_refuses_what_the_benchmark_could_not_import(surface_gap, monkeypatch):
    assert register_design("surface_gap", SurfaceGap) == surface_gap     # the same again
    assert register_design("surface_gap_2", f"{__name__}:SurfaceGap") == surface_gap
    unregister_design("surface_gap_2")

    class Local(SurfaceGap):
        pass

    for name, design, what in (("bad name", SurfaceGap, "letters"),
                               ("", SurfaceGap, "letters"),
                               ("x", NotADesign, "is not a"),
                               ("x", Local, "module level"),
                               ("x", "no_colon", "module:Class"),
                               ("x", 3, "module:Class"),
                               ("thesis", SurfaceGap, "already registered")):
        with pytest.raises(InputError, match=what):
            register_design(name, design)
    assert "x" not in DESIGNS and DESIGNS["thesis"].endswith(":ThesisDesign")
    monkeypatch.setitem(DESIGNS, "thesis", DESIGNS["thesis"])     # restored after the test
    register_design("thesis", SurfaceGap, replace=True)
    assert isinstance(make_design("thesis"), SurfaceGap)


@pytest.mark.parametrize("which", ["knowledge", "design"])
def test_a_calibration_naming_modules_that_moved_is_one_line(which, tmp_path):
    """A calibration folder pickled by a version whose modules had other paths is refused
    with a DataError (one line on the command line), never a traceback."""
    import hashlib
    import json
    import pickle

    from toolbox.errors import DataError
    from toolbox.flight.range import RangeConfig
    from toolbox.flightlog.fdi import CALIBRATION_FILE, CALIBRATION_FORMAT, load_calibration

    gone = b"ctoolbox.fdi.no_longer_here\nSomething\n)\x81."      # a class by an old path
    blobs = {"knowledge": pickle.dumps(DesignerKnowledge.from_range(RangeConfig())),
             "design": pickle.dumps(None)}
    blobs[which] = gone
    for k, b in blobs.items():
        (tmp_path / f"{k}.pkl").write_bytes(b)
    sha = {k: hashlib.sha256(b).hexdigest() for k, b in blobs.items()}
    (tmp_path / CALIBRATION_FILE).write_text(json.dumps({
        "format": CALIBRATION_FORMAT, "design": "monitor", "false_alarms_per_hour": 0.01,
        "columns": [],
        "knowledge_file": "knowledge.pkl", "knowledge_sha256": sha["knowledge"],
        "design_file": "design.pkl", "design_sha256": sha["design"]}))
    with pytest.raises(DataError, match="no_longer_here") as err:
        load_calibration(str(tmp_path))
    assert "\n" not in str(err.value)
