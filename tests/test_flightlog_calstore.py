"""A calibration's per-step arrays in chunks beside the pickle: loaded whole or for one
log's steps, the same verdicts and statistics; a damaged chunk refused."""
import numpy as np
import pytest

from toolbox.cli import main
from toolbox.errors import DataError, InputError
from toolbox.fdi.benchmark.design import make_design
from toolbox.flightlog import calstore
from toolbox.flightlog.fdi import (LogCalibration, design_columns, detect_log,
                                   load_calibration, logs_knowledge, save_calibration)
from toolbox.flightlog.format import read_log

SCEN = """name = "t"
duration_s = 6
seed = 3
[turbulence]
severity = "light"
[[fault.actuator]]
kind = "jam"
surfaces = ["rudder"]
onset_s = 2.0
offset_deg = 6.0
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("calstore")
    (d / "jam.toml").write_text(SCEN)
    assert main(["fly", str(d / "jam.toml"), "--seed", "7", "--save", str(d / "jam.csv")]) == 0
    log = read_log(d / "jam.csv")
    kn = logs_knowledge([log], "light")
    design = make_design("augmented_kf", 0.01)
    design.prepare(kn)                  # uncalibrated: the chi-square thresholds
    cal = LogCalibration("augmented_kf", 0.01, kn, design, design_columns(design))
    mp = pytest.MonkeyPatch()
    mp.setattr(calstore, "CHUNK_STEPS", 200)
    mp.setattr(calstore, "MIN_BYTES", 1 << 16)
    try:
        save_calibration(cal, str(d / "cal"))
    finally:
        mp.undo()
    return d, log, cal


def test_the_filter_arrays_are_stored_in_chunks_beside_the_pickle(folder):
    d, log, cal = folder
    files = sorted(p.name for p in (d / "cal" / "arrays").iterdir())
    assert "filter.K.0000.npy" in files and "filter.K.0002.npy" in files
    assert (d / "cal" / "design.pkl").stat().st_size < cal.design.filter.K.nbytes / 2


def test_loaded_for_a_short_log_the_same_verdict_and_statistics(folder):
    d, log, cal = folder
    whole = load_calibration(str(d / "cal"))
    assert whole.steps_loaded is None
    np.testing.assert_array_equal(whole.design.filter.K, cal.design.filter.K)
    import pandas as pd

    frame = pd.read_csv(d / "jam.csv").iloc[:350]
    part = read_log(frame, "first 3.5 s")
    one = load_calibration(str(d / "cal"), part)
    assert one.steps_loaded == 350 and one.design.filter.K.shape[0] == 350
    ref, fr = detect_log(part, cal)
    got, fg = detect_log(part, one)
    assert ref["alarms"] >= 1                     # the jam is found: isolation runs too
    for k in ("alarm_starts_s", "isolated", "estimate", "interval", "runner_up"):
        assert got[k] == ref[k]
    assert fg.equals(fr)
    # a longer log than it was loaded for is refused, in one line
    with pytest.raises(InputError, match="loaded for 350 steps"):
        detect_log(log, one)
    with pytest.raises(InputError, match="load it whole"):
        save_calibration(one, str(d / "again"))


def test_a_damaged_chunk_is_refused(folder, tmp_path):
    import shutil

    d, log, cal = folder
    shutil.copytree(d / "cal", tmp_path / "cal")
    (tmp_path / "cal" / "arrays" / "filter.K.0001.npy").write_bytes(b"x")
    with pytest.raises(DataError, match="filter.K.0001.npy is missing or does not match"):
        load_calibration(str(tmp_path / "cal"))
    frame = __import__("pandas").read_csv(d / "jam.csv").iloc[:150]
    part = read_log(frame.drop(columns=[c for c in frame if c.startswith("fault_")]), "1.5 s")
    # a log that needs only the chunks before the damaged one still loads
    assert load_calibration(str(tmp_path / "cal"), part).steps_loaded == 150
