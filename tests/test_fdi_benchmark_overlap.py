"""The calibration beside the scored runs: on a local pool the designs that calibrate are
calibrated in a worker while the others fly and score blocks; a block that finds no
calibrated design yet is finished later from its record (never flown twice), with the
same rows as one task gives."""
import pickle
import time

import pandas as pd
import pytest

from toolbox.fdi.benchmark.costs import projected_wall_s
from toolbox.fdi.benchmark.design import DESIGNS

from test_fdi_benchmark_costs import CalibratedStub, _campaign


class SlowCalibratedStub(CalibratedStub):
    """Calibrates slowly, so that the blocks run before its calibration is done."""

    name = "slowstub"

    def calibrate(self, flights):
        time.sleep(3.0)
        super().calibrate(flights)


class PlainStub(CalibratedStub):
    """The same test without calibration (a fixed threshold)."""

    name = "plain"
    needs_calibration = False

    def prepare(self, knowledge):
        super().prepare(knowledge)
        self.threshold = 5.0


@pytest.fixture
def stubs(monkeypatch):
    monkeypatch.setitem(DESIGNS, "slowstub", f"{__name__}:SlowCalibratedStub")
    monkeypatch.setitem(DESIGNS, "plain", f"{__name__}:PlainStub")
    return ["plain", "slowstub"]


def test_projection_runs_the_calibration_beside_the_blocks():
    secs = {"setup:prepare:x": 4.0, "setup:calibration_flights": 2.0, "setup:calibrate:x": 8.0,
            "fly:simulate": 2.0, "diagnose:x": 6.0}
    serial = projected_wall_s(secs, 16, 4450, 2)
    side = projected_wall_s(secs, 16, 4450, 2, overlapped=True)
    assert serial == pytest.approx(14.0 + 0.5 * 4450 / 2)
    # the calibration's 10 s join the pool's work, spread over the two workers
    assert side == pytest.approx(4.0 + (0.5 * 4450 + 10.0) / 2)
    # never sooner than the calibration task itself; one worker: nothing beside
    assert projected_wall_s(secs, 16, 2, 2, overlapped=True) == pytest.approx(4.0 + 10.0)
    assert projected_wall_s(secs, 16, 4450, 1, overlapped=True) == pytest.approx(
        projected_wall_s(secs, 16, 4450, 1))


def test_a_block_without_its_calibrated_design_is_deferred_then_finished(stubs, tmp_path):
    from toolbox.fdi.benchmark import runner as R
    from toolbox.fdi.benchmark.overlap import LATE, Deferred, _merge, finish_job

    c = _campaign(4)
    kn = R._knowledge(c.rcfg)
    d = SlowCalibratedStub()
    d.prepare(kn)
    d.threshold = 2.5
    blob = pickle.dumps(d)
    names = ("slowstub", "plain")
    full = R._block_job((c, names, 0.01, [0, 1], {"slowstub": (R._ship(blob), blob)}))
    late = {"slowstub": (LATE, str(tmp_path), "slowstub")}
    part = R._block_job((c, names, 0.01, [0, 1], late))
    assert isinstance(part, Deferred) and part.late == ("slowstub",)
    assert {r["design"] for r in part.rows} == {"plain"}
    assert part.batch.runs == 2
    (tmp_path / "slowstub.pkl").write_bytes(blob)
    rest = finish_job((c, part.late, 0.01, part.batch, part.base, late))
    rows, secs = _merge(names, (part.rows, part.secs), rest)
    assert pd.DataFrame(rows).equals(pd.DataFrame(full[0]))
    assert set(secs) >= {"_fly", "plain", "slowstub", "_stages"}
    assert "diagnose:slowstub" in secs["_stages"][1] and "fly:simulate" in secs["_stages"][1]


def test_calibration_in_the_pool_gives_the_serial_numbers(stubs, tmp_path):
    from toolbox.fdi.benchmark.runner import benchmark_fingerprint, n_blocks, run_benchmark
    from toolbox.parallel import ChunkStore

    c = _campaign(6)
    one = run_benchmark(c, stubs, workers=1, block=1, progress=False)
    two = run_benchmark(c, stubs, workers=2, block=1, progress=False)
    assert not one.calibration_overlapped and two.calibration_overlapped
    pd.testing.assert_frame_equal(one.scores, two.scores)
    # the calibration's stages are measured where it ran (in a worker), and it did wait
    assert two.stage_seconds["setup:calibrate:slowstub"] >= 3.0
    assert "setup:calibration_flights" in two.stage_cpu_s
    assert two.shipped_bytes["slowstub"] > 2_000_000
    # kept on disk block by block, the same again
    store = ChunkStore.create(tmp_path / "bm", {"test": 1},
                              benchmark_fingerprint(c, tuple(stubs), 0.01, 1), n_blocks(c, 1))
    stored = run_benchmark(c, stubs, workers=2, block=1, progress=False, store=store)
    store.close()
    cols = ["run", "design", "false_alarms", "detected", "delay_s", "isolation_correct"]
    pd.testing.assert_frame_equal(stored.scores[cols], one.scores[cols], check_dtype=False)
