"""The F-16 fault-detection pipeline end to end (small calibrations to stay fast)."""
import numpy as np
import pytest

from toolbox.fdi.thesis.campaign import RunSpec, fault_free_specs, make_specs
from toolbox.errors import InputError
from toolbox.fdi.thesis.pipeline import FDIConfig, calibrate, plant_for, run_fdi_campaign, simulate_runs
from toolbox.fdi.residuals.plant import NoiseModel

CODES = ["F1", "F2", "F3", "F4", "F5", "F6", "F7"]


@pytest.fixture(scope="module")
def cfg():
    return FDIConfig(calibration_runs=60, training_runs=4)


@pytest.fixture(scope="module")
def cal(cfg):
    return calibrate(cfg)


def test_noise_gives_the_source_band(cfg, cal):
    # fault-free phi residual: 3 sigma at 30 s = 2 deg by construction; check by simulation
    _, R, _ = simulate_runs(cfg, fault_free_specs(3, 200))
    end_std = R[:, -1, 0].std()
    # 200 runs estimate a standard deviation to 1/sqrt(2 * 200) = 5 % (one sigma): three
    # sigmas about the 2 deg the calibration builds on the linearisation
    assert 3 * end_std == pytest.approx(2.0, rel=0.15)
    assert cal.surface_std_deg == pytest.approx(2.0 / (3 * plant_for(cfg)._output_std_per_unit()[0]))


@pytest.mark.parametrize("residual", ["open-loop", "kalman"])
def test_lock_faults_detected_and_isolated(cfg, cal, residual):
    specs = [RunSpec(i, 7, c, "lock", 5.0 + 0.37 * i, 0.8, 30.0, residual)
             for i, c in enumerate(CODES * 2)]
    df = run_fdi_campaign(cfg, cal, specs, workers=1, progress=False)
    assert df["detected"].all()
    assert (df["delay_s"] <= 0.3).all() and (df["delay_s"] >= 0).all()
    assert (df["isolated_as"] == df["fault_code"]).mean() >= 0.9


def test_kalman_innovations_are_white_and_open_loop_residual_is_not(cfg):
    plant = plant_for(cfg)
    Y, R, _ = simulate_runs(cfg, fault_free_specs(5, 40))
    z = plant.innovations(Y).normalized
    assert np.allclose(z.reshape(-1, 6).std(axis=0), 1.0, atol=0.05)
    lag1 = [np.mean(z[:, 1:, j] * z[:, :-1, j]) / np.mean(z[:, :, j] ** 2) for j in range(6)]
    assert np.max(np.abs(lag1)) < 0.06
    Rc = R - R.mean(axis=1, keepdims=True)
    lag1_open = np.mean(Rc[:, 1:, 0] * Rc[:, :-1, 0]) / np.mean(Rc[:, :, 0] ** 2)
    assert lag1_open > 0.9  # the open-loop phi residual is a slow random walk


def test_same_numbers_whatever_the_workers(cfg, cal):
    specs = make_specs(3, 3, ["F1", "F6"], ("lock", "hardover"), (6.0,), residual="kalman")
    a = run_fdi_campaign(cfg, cal, specs, workers=1, batch_size=2, progress=False)
    b = run_fdi_campaign(cfg, cal, specs, workers=2, batch_size=5, progress=False)
    cols = ["detected", "detection_time_s", "isolated_as", "r_all"]
    assert a[cols].equals(b[cols])


def test_departure_is_recorded_and_measurements_stay_finite(cfg):
    specs = [RunSpec(0, 1, "F1", "hardover", 5.0, 1.0, 30.0, "open-loop")]
    Y, R, dep = simulate_runs(cfg, specs)
    assert np.isfinite(Y).all() and 5.0 < dep[0] < 30.0


def test_second_flight_condition():
    cfg2 = FDIConfig(vt_fps=700.0, alt_ft=5000.0, calibration_runs=40, training_runs=3)
    cal2 = calibrate(cfg2)
    assert cal2.trim["vt_fps"] == 700.0 and cal2.trim["alt_ft"] == 5000.0
    specs = [RunSpec(i, 2, c, "lock", 5.0, 0.8, 30.0, "kalman") for i, c in enumerate(CODES)]
    df = run_fdi_campaign(cfg2, cal2, specs, workers=1, progress=False)
    assert df["detected"].all() and (df["delay_s"] <= 0.3).all()


def test_errors(cfg, cal):
    with pytest.raises(InputError, match="code"):
        run_fdi_campaign(cfg, cal, [RunSpec(0, 1, "F9", "lock", 5.0)], workers=1)
    with pytest.raises(InputError, match="fault type"):
        run_fdi_campaign(cfg, cal, [RunSpec(0, 1, "F1", "jam", 5.0)], workers=1)
    with pytest.raises(InputError, match="not before the end"):
        RunSpec(0, 1, "F1", "lock", 31.0)
    with pytest.raises(InputError, match="longer than"):
        FDIConfig(window=400)
    with pytest.raises(InputError, match="residual generator"):
        run_fdi_campaign(cfg, cal, [RunSpec(0, 1, "F1", "lock", 5.0, residual="magic")],
                         workers=1)
    with pytest.raises(InputError, match="pf"):
        FDIConfig(pf=1.5)
    with pytest.raises(InputError, match="sample_s"):
        NoiseModel(sample_s=0.0)


def test_sensor_faults_are_detected(cfg, cal):
    specs = [RunSpec(0, 4, "q", "bias", 8.0, 0.5, 30.0, "kalman"),
             RunSpec(1, 4, "phi", "drift", 8.0, 0.5, 30.0, "kalman"),
             RunSpec(2, 4, "theta", "stuck", 8.0, float("nan"), 30.0, "kalman")]
    df = run_fdi_campaign(cfg, cal, specs, workers=1, progress=False)
    assert df["detected"].iloc[:2].all()
    assert (df["delay_s"].iloc[:2] < 2.0).all()
    with pytest.raises(InputError, match="names one of the outputs"):
        run_fdi_campaign(cfg, cal, [RunSpec(0, 1, "F1", "bias", 5.0)], workers=1)


def test_negative_signature_bank_isolates_negative_locks():
    cfg = FDIConfig(calibration_runs=60, training_runs=4, negative_bank=True)
    cal = calibrate(cfg)
    assert len(cal.isolators) == 2
    specs = [RunSpec(i, 8, c, "lock", 6.0 + 0.41 * i, -0.8, 30.0, "kalman")
             for i, c in enumerate(["F1", "F2", "F3", "F5", "F6", "F7"])]
    df = run_fdi_campaign(cfg, cal, specs, workers=1, progress=False)
    assert (df["isolated_as"] == df["fault_code"]).mean() >= 0.8
    # the positive bank alone cannot isolate them
    cfg1 = FDIConfig(calibration_runs=60, training_runs=4)
    df1 = run_fdi_campaign(cfg1, calibrate(cfg1), specs, workers=1, progress=False)
    assert (df1["isolated_as"] == df1["fault_code"]).mean() <= 0.2
