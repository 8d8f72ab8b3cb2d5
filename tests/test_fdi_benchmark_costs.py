"""The scoreboard's costs: where the time goes (per-stage wall and CPU seconds, the
projection from them), what travels to the workers (a calibrated design once per
worker, not with every block), the baselines' shared residual, and the same numbers
whatever the workers and blocks."""
import pickle
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from toolbox.errors import InputError
from toolbox.fdi.benchmark.campaign import default_campaign
from toolbox.fdi.benchmark.costs import StageClock, per_run_ms, projected_wall_s
from toolbox.fdi.benchmark.design import DESIGNS, Design, Verdict


class CalibratedStub(Design):
    """A calibrating design: its threshold is the largest command-to-position gap of the
    elevator over the fault-free flights, plus 1 deg; it carries a large table so that
    its pickle is heavy."""

    name = "cstub"
    description = "elevator position threshold set on fault-free flights (test)"
    sensors = ("phi", "theta", "psi", "p", "q", "r", "elevator_pos")
    needs_calibration = True

    def prepare(self, knowledge):
        from toolbox.flight.control import MEAS_NAMES

        self.k = MEAS_NAMES.index("elevator")
        self.threshold = None
        self.table = np.arange(300_000, dtype=float)        # 2.4 MB pickled

    def calibrate(self, flights):
        gaps = []
        for b in flights.batches:
            for i in range(b.runs):
                n = b.valid_steps[i]
                gaps.append(np.max(np.abs(b.commands[i, :n, 1] - b.measurements[i, :n, self.k])))
        self.threshold = float(max(gaps)) + 1.0

    def diagnose(self, batch):
        out = []
        for i in range(batch.runs):
            n = batch.valid_steps[i]
            above = np.abs(batch.commands[i, :n, 1] - batch.measurements[i, :n, self.k]) \
                > self.threshold
            up = np.flatnonzero(above & ~np.r_[False, above[:-1]])
            out.append(Verdict(tuple(float(t) for t in batch.time_s[up]),
                               "elevator:jam" if up.size else None))
        return out


@pytest.fixture
def cstub(monkeypatch):
    monkeypatch.setitem(DESIGNS, "cstub", f"{__name__}:CalibratedStub")
    return "cstub"


def _campaign(runs=6, seed=2):
    return replace(default_campaign(seed=seed).scaled(runs), calibration_runs=3)


# ------------------------------------------------------------------ the clock and projection
def test_stage_clock_adds_wall_and_cpu_per_stage():
    clock = StageClock()
    for _ in range(2):
        with clock("fly:simulate"):
            sum(i * i for i in range(20_000))
    clock.add("setup:analysis", 1.5, 1.0)
    wall, cpu = clock.as_dicts()
    assert set(wall) == set(cpu) == {"fly:simulate", "setup:analysis"}
    assert wall["fly:simulate"] > 0 and cpu["fly:simulate"] > 0
    assert (wall["setup:analysis"], cpu["setup:analysis"]) == (1.5, 1.0)
    other = StageClock()
    other.merge(wall, cpu)
    other.merge(wall, cpu)
    assert other.cpu["setup:analysis"] == 2.0


def test_projection_counts_the_set_up_once_and_spreads_the_runs():
    secs = {"setup:prepare:ekf": 4.0, "setup:calibrate:x": 6.0, "fly:simulate": 2.0,
            "diagnose:ekf": 6.0, "score": 0.0}
    # 10 s of set-up; 8 s over 16 runs = 0.5 s a run; 4450 runs on 2 cores
    assert projected_wall_s(secs, 16, 4450, 2) == pytest.approx(10.0 + 0.5 * 4450 / 2)
    assert per_run_ms(secs, 16) == {"fly:simulate": 125.0, "diagnose:ekf": 375.0, "score": 0.0}


# ------------------------------------------------------------------ the runner's stages
def test_run_reports_its_stages_and_json_costs(cstub, tmp_path):
    from toolbox.fdi.benchmark.report import benchmark_json
    from toolbox.fdi.benchmark.runner import run_benchmark
    from toolbox.parallel import ChunkStore

    c = _campaign(4)
    res = run_benchmark(c, ["cstub"], workers=1, block=2, progress=False)
    want = {"setup:knowledge", "setup:range", "setup:prepare:cstub",
            "setup:calibration_flights", "setup:calibrate:cstub", "setup:analysis",
            "fly:inputs", "fly:simulate", "fly:checks", "fly:record", "diagnose:cstub", "score"}
    assert set(res.stage_cpu_s) == set(res.stage_seconds) == want
    assert all(v >= 0 for v in res.stage_cpu_s.values())
    assert res.stage_seconds["fly:simulate"] > 0
    assert res.projected_cpu_wall_s(4450, 2) == pytest.approx(
        projected_wall_s(res.stage_cpu_s, 4, 4450, 2, overlapped=True))
    costs = benchmark_json(res)["costs"]
    assert set(costs["cpu_ms_per_run"]) == {"fly:inputs", "fly:simulate", "fly:checks",
                                            "fly:record", "diagnose:cstub", "score"}
    # kept on disk, the blocks' stages come back from the chunks (and leave the scores)
    from toolbox.fdi.benchmark.runner import benchmark_fingerprint, n_blocks

    store = ChunkStore.create(tmp_path / "bm", {"test": 1},
                              benchmark_fingerprint(c, ("cstub",), 0.01, 2), n_blocks(c, 2))
    stored = run_benchmark(c, ["cstub"], workers=1, block=2, progress=False, store=store)
    store.close()
    assert set(stored.stage_cpu_s) == want
    assert not [k for k in stored.scores.columns if k.startswith("stage_s:")]
    cols = ["run", "design", "false_alarms", "detected", "delay_s", "isolation_correct"]
    pd.testing.assert_frame_equal(stored.scores[cols], res.scores[cols], check_dtype=False)


def test_a_calibrated_design_travels_once_per_worker_not_with_every_block(cstub):
    from toolbox.fdi.benchmark.runner import run_benchmark

    c = _campaign(6)
    one = run_benchmark(c, ["cstub"], workers=1, block=6, progress=False)
    two = run_benchmark(c, ["cstub"], workers=2, block=2, progress=False)
    pd.testing.assert_frame_equal(one.scores, two.scores)
    assert two.shipped_bytes["cstub"] > 2_000_000
    assert two.block_job_bytes < 20_000          # a tag, not the pickle


def test_a_shipped_design_is_found_by_tag_or_carried(cstub):
    from toolbox.fdi.benchmark import runner as R
    from toolbox.fdi.benchmark.design import DesignerKnowledge

    kn = DesignerKnowledge.from_range(_campaign().rcfg)
    d = CalibratedStub()
    d.prepare(kn)
    d.threshold = 3.25
    blob = pickle.dumps(d)
    tag = R._ship(blob)
    assert R._prepared_design("cstub", 0.01, kn, tag).threshold == 3.25
    R._SHIPPED.clear()
    R._DESIGN_CACHE.clear()
    assert R._prepared_design("cstub", 0.01, kn, (tag, blob)).threshold == 3.25
    R._DESIGN_CACHE.clear()
    with pytest.raises(InputError, match="did not reach this worker"):
        R._prepared_design("cstub", 0.01, kn, tag)


def _initialised():
    from toolbox.fdi.benchmark import runner as R

    return sorted(R._SHIPPED)


def _probe(chunk):
    return _initialised()


def test_map_chunks_runs_the_initializer_in_each_worker():
    import functools

    from toolbox.fdi.benchmark import runner as R
    from toolbox.parallel import map_chunks

    R._SHIPPED.clear()
    init = functools.partial(R._install_shipped, {"abc": b"x"})
    out = map_chunks(_probe, [[1], [2], [3]], workers=2, initializer=init, progress=False)
    assert out == [["abc"]] * 3
    assert R._SHIPPED == {}                      # the parent's is untouched


# ------------------------------------------------------------------ the baselines
@pytest.mark.slow
def test_baselines_share_the_thesis_residual_and_keep_their_numbers(monkeypatch, cstub):
    import importlib

    from toolbox.fdi.benchmark.runner import run_benchmark

    baselines = importlib.import_module(DESIGNS["ekf"].split(":")[0])

    calls = []
    real = baselines._DesignerBaseline._thesis_residuals

    def counted(self, batch):
        calls.append(batch.runs)
        return real(self, batch)

    c = _campaign(4, seed=5)
    alone = run_benchmark(c, ["ekf"], workers=1, block=2, progress=False).scores
    monkeypatch.setattr(baselines._DesignerBaseline, "_thesis_residuals", counted)
    trio = run_benchmark(c, ["thesis", "kalman", "ekf", "cstub"], workers=1, block=2,
                         progress=False)
    assert calls == [2, 2]                       # once per block, for the three baselines
    pd.testing.assert_frame_equal(trio.scores[trio.scores["design"] == "ekf"]
                                  .reset_index(drop=True), alone)
    # the same numbers whatever the workers and the blocks (rows in design, run order)
    other = run_benchmark(c, ["thesis", "kalman", "ekf", "cstub"], workers=2, block=1,
                          progress=False)

    def ordered(df):
        return df.sort_values(["design", "run"], kind="stable").reset_index(drop=True)

    pd.testing.assert_frame_equal(ordered(other.scores), ordered(trio.scores))
