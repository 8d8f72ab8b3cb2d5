"""The jam diagnosis on JSBSim: how far a held surface sits from JSBSim's FCS, and the
step loop's record (the same numbers however it is accumulated)."""
import numpy as np
import pytest

from toolbox.flight.jsbsim_truth import jsbsim_available

pytestmark = pytest.mark.skipif(jsbsim_available() is not None,
                                reason=str(jsbsim_available()))

from toolbox.flight.failures import ActuatorFailure  # noqa: E402
from toolbox.flight.range import RangeConfig  # noqa: E402
from toolbox.flight.turbulence import Turbulence  # noqa: E402


def _cfg():
    return RangeConfig(duration_s=6.0, turbulence=Turbulence(severity="light"))


def test_a_jam_holds_its_offset_from_the_position_at_onset_and_is_measured_against_the_fcs():
    from toolbox.flight.jsbsim_truth import fly_jsbsim
    from toolbox.flightlog.jam_diagnosis import jam_offsets

    onset = 3.0
    f = ActuatorFailure("jam", ("elevator",), onset_s=onset, offset_deg=2.0)
    run = fly_jsbsim(_cfg(), 4, 1, failures=(f,))
    k0 = int(round(onset / 0.01))
    held = run.positions[k0 + 20:, 0]
    # 2 deg from the position at onset, reached at the 60 deg/s rate limit, then held
    np.testing.assert_allclose(held, run.positions[k0, 0] + 2.0, atol=1e-9)
    got = jam_offsets(run, 0, onset)
    d = run.positions[k0:k0 + 100, 0] - run.intended[k0:k0 + 100, 0]
    assert got["mean_abs_deg"] == pytest.approx(np.abs(d).mean())
    assert got["at_end_deg"] == pytest.approx(d[-1])
    # JSBSim's FCS keeps moving its own position: the distance is not the offset
    assert np.ptp(d) > 0.1
    # a fault-free run: the aerodynamics reads the FCS's position, the distance is nil
    free = fly_jsbsim(_cfg(), 4, 1)
    assert jam_offsets(free, 0, onset)["mean_abs_deg"] == 0.0


def test_the_record_is_the_reads_of_every_step():
    from toolbox.flight.jsbsim_truth import _record

    rows = [tuple(float(10 * k + j) for j in range(3)) for k in range(4)]
    np.testing.assert_array_equal(_record(rows, 3), np.arange(40, dtype=float).reshape(
        4, 10)[:, :3])


def test_the_diagnosis_refuses_a_calibration_of_another_design(tmp_path, capsys):
    from toolbox.cli import main as cli
    from toolbox.flightlog.fdi import calibrate_logs, save_calibration
    from toolbox.flightlog.format import read_log
    from toolbox.flightlog.jam_diagnosis import main

    (tmp_path / "s.toml").write_text('name = "t"\nduration_s = 3\nseed = 1\n')
    assert cli(["fly", str(tmp_path / "s.toml"), "--save", str(tmp_path / "f.csv")]) == 0
    save_calibration(calibrate_logs([read_log(tmp_path / "f.csv")], "monitor"),
                     str(tmp_path / "cal"))
    capsys.readouterr()
    assert main(["--calibration", str(tmp_path / "cal"), "--runs", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a calibrated augmented_kf, not" in err[0] and "monitor" in err[0]
