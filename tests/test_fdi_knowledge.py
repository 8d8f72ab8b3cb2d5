"""The contract between the range and the designs: a design knows the designer's
specification only, sees runs cut where they left the data, and calibrates on fault-free
flights only."""
from dataclasses import replace

import numpy as np
import pytest

from toolbox.errors import InputError
from toolbox.fdi.benchmark.design import DESIGNS, Design, RunBatch, Verdict, make_design
from toolbox.fdi.benchmark.knowledge import (ActuatorSpec, CalibrationError, DesignerKnowledge,
                                   FaultFreeFlights, TruthLeakError)
from toolbox.flight.failures import ActuatorFailure, SensorFailure
from toolbox.flight.range import RangeConfig, simulate_scenario_batch
from toolbox.flight.sensors import SensorSuite
from toolbox.flight.turbulence import Turbulence, Wind

SHORT = RangeConfig(duration_s=6.0, turbulence=Turbulence(severity="light"),
                    wind=Wind(speed_kt=10.0, from_deg=90.0))


class Recorder(Design):
    """A test design that keeps what it is handed and alarms never."""

    name = "recorder"
    sensors = ("q", "elevator_pos")
    needs_calibration = True

    def prepare(self, knowledge):
        self.knowledge = knowledge

    def calibrate(self, flights):
        self.flights = flights

    def diagnose(self, batch):
        return [Verdict() for _ in range(batch.runs)]


@pytest.fixture(scope="module")
def flown():
    m, tr = simulate_scenario_batch(SHORT, 3, 2, on_departure="hold")
    return m, tr


def test_knowledge_copies_the_specification_only():
    cfg = replace(SHORT, actuator_failures=(ActuatorFailure("jam", ("rudder",), onset_s=1.0),),
                  sensor_failures=(SensorFailure("bias", "q", size=2.0),), aero="hifi")
    k = DesignerKnowledge.from_range(cfg)
    assert (k.vt_fps, k.alt_ft, k.dt_s, k.duration_s, k.design_aero) == (500.0, 15000.0, 0.01,
                                                                         6.0, "lofi")
    assert k.turbulence_severity == "light" and k.wind_kt == 10.0 and k.wind_from_deg == 90.0
    assert isinstance(k.sensors, SensorSuite) and k.sensors == SHORT.sensors
    assert dict(k.uncertainty_half_widths)["cm_scale"] == 0.10
    e = k.actuator("elevator")
    assert isinstance(e, ActuatorSpec)
    assert (e.bandwidth_rad_s, e.rate_limit_dps, e.min_deg, e.max_deg) == (20.2, 60.0, -25.0, 25.0)
    assert (e.bandwidth_tolerance, e.rate_limit_tolerance) == (0.15, 0.10)
    # a faulted / hi-fi-truth configuration gives the same knowledge as its fault-free flight
    assert k == DesignerKnowledge.from_range(SHORT)
    names = set(DesignerKnowledge.__dataclass_fields__)
    assert not names & {"aero", "actuator_failures", "sensor_failures", "uncertainty", "lef"}
    with pytest.raises(InputError):
        DesignerKnowledge.from_range({"vt_fps": 500.0})


@pytest.mark.parametrize("name", ["thesis", "kalman", "ekf", "monitor", "recorder"])
def test_a_design_handed_the_truth_is_refused(name, flown, monkeypatch):
    monkeypatch.setitem(DESIGNS, "recorder", f"{__name__}:Recorder")
    m, tr = flown
    d = make_design(name, 0.01)
    for leak in (SHORT, tr, {"rcfg": SHORT}, None):
        with pytest.raises(TruthLeakError, match="designer's knowledge"):
            d.prepare(leak)
    with pytest.raises(TruthLeakError):
        RunBatch(SHORT, m, tr["commands"], tr["time_s"])
    with pytest.raises(TruthLeakError):
        d.diagnose((SHORT, m, tr))
    with pytest.raises(CalibrationError):
        d.calibrate([RunBatch.from_simulation(DesignerKnowledge.from_range(SHORT), m, tr)])
    assert issubclass(TruthLeakError, InputError) and issubclass(CalibrationError, InputError)


def test_surface_positions_follow_the_sensors():
    assert Recorder().uses_surface_positions
    assert not make_design("thesis").uses_surface_positions
    assert make_design("monitor").uses_surface_positions


def test_fault_free_flights_refuse_a_faulted_run(flown):
    m, tr = flown
    k = DesignerKnowledge.from_range(SHORT)
    b = RunBatch.from_simulation(k, m, tr)
    f = FaultFreeFlights.from_labelled([b, b], [None, None, "", None])
    assert f.runs == 4 and f.knowledge == k and len(f) == 2
    assert f.flight_hours == pytest.approx(4 * 6.0 / 3600)
    with pytest.raises(CalibrationError, match=r"run 3 \(batch 1, run 1\).*'elevator:jam'"):
        FaultFreeFlights.from_labelled([b, b], [None, None, None, "elevator:jam"])
    with pytest.raises(CalibrationError, match="run 0 .*'sensor:q:bias'"):
        FaultFreeFlights.from_labelled([b], [["sensor:q:bias", None]])
    with pytest.raises(CalibrationError, match="3 labels for 2"):
        FaultFreeFlights.from_labelled([b], [None] * 3)
    with pytest.raises(CalibrationError, match="from_labelled"):
        FaultFreeFlights([b])
    other = RunBatch.from_simulation(DesignerKnowledge.from_range(replace(SHORT, vt_fps=600.0)),
                                     m, tr)
    with pytest.raises(CalibrationError, match="different"):
        FaultFreeFlights.from_labelled([b, other], [None] * 4)
    d = Recorder()
    d.prepare(k)
    d.calibrate(f)
    assert d.flights is f


def test_a_run_is_cut_where_it_left_the_data(flown):
    m, tr = flown
    tr = dict(tr, departure_s=np.array([np.nan, 1.5]))
    b = RunBatch.from_simulation(DesignerKnowledge.from_range(SHORT), m, tr)
    assert b.valid_steps.tolist() == [600, 150]
    assert np.isfinite(b.measurements[0]).all() and np.isfinite(b.measurements[1, :150]).all()
    assert np.isnan(b.measurements[1, 150:]).all() and np.isnan(b.commands[1, 150:]).all()
    np.testing.assert_array_equal(b.measurements[1, :150], m[1, :150])
    assert b.valid_samples(10).tolist() == [60, 15]
    with pytest.raises(InputError, match="valid_steps"):
        RunBatch(b.knowledge, m, tr["commands"], tr["time_s"], np.array([601, 0]))


@pytest.mark.parametrize("name", ["thesis", "monitor"])
def test_designs_see_nothing_after_a_cut(name, flown):
    """A run cut at 1 s: the designs diagnose the recorded second and alarm nowhere after."""
    m, tr = flown
    d = make_design(name, 0.01)
    k = DesignerKnowledge.from_range(SHORT)
    d.prepare(k)
    tr = dict(tr, departure_s=np.array([1.0, np.nan]))
    v = d.diagnose(RunBatch.from_simulation(k, m, tr))
    assert len(v) == 2
    assert all(t <= 1.0 + 1e-9 for t in v[0].alarm_starts_s)


def test_benchmark_calibrates_on_its_own_fault_free_flights(monkeypatch):
    from toolbox.fdi.benchmark.campaign import default_campaign
    from toolbox.fdi.benchmark.runner import _DESIGN_CACHE, calibration_flights, run_benchmark

    monkeypatch.setitem(DESIGNS, "recorder", f"{__name__}:Recorder")
    c = replace(default_campaign().scaled(2), rcfg=SHORT, onset_s=(1.0, 2.0), calibration_runs=2)
    f = calibration_flights(c)
    assert isinstance(f, FaultFreeFlights) and f.runs == 2
    scored, _ = simulate_scenario_batch(SHORT, c.seed, 2)
    assert not np.allclose(f.batches[0].measurements[0, 50:], scored[0, 50:])
    res = run_benchmark(c, ["recorder"], workers=1, progress=False)
    assert len(res.scores) == 2
    cal = [d for d in _DESIGN_CACHE.values() if isinstance(d, Recorder) and hasattr(d, "flights")]
    assert cal and cal[-1].flights.runs == 2


def test_variants_fly_their_truth_and_turbulence_and_calibrate_on_it():
    from toolbox.fdi.benchmark.campaign import campaign_variant, default_campaign
    from toolbox.fdi.benchmark.runner import CALIBRATION_STREAM, calibration_flights

    c = replace(default_campaign(seed=2).scaled(3), rcfg=SHORT, onset_s=(1.0, 2.0),
                calibration_runs=2)
    v = campaign_variant(c, turbulence="severe", truth="hifi")
    assert v.rcfg.aero == "hifi" and v.rcfg.turbulence.severity == "severe"
    assert v.rcfg.design_aero == "lofi" and "hifi truth" in v.name
    assert (v.fault_free_runs, v.faulted_runs, v.seed) == (c.fault_free_runs, c.faulted_runs, 2)
    assert campaign_variant(c) is c
    # the designer is told the level, not the truth
    k = DesignerKnowledge.from_range(v.rcfg)
    assert k.turbulence_severity == "severe" and k.design_aero == "lofi"
    f = calibration_flights(v)
    hifi, _ = simulate_scenario_batch(v.rcfg, 2 + CALIBRATION_STREAM, 2)
    np.testing.assert_array_equal(np.nan_to_num(f.batches[0].measurements), hifi)
    lofi = calibration_flights(campaign_variant(c, turbulence="severe"))
    assert not np.allclose(lofi.batches[0].measurements[:, 100:], hifi[:, 100:])
    for bad in (dict(turbulence="heavy"), dict(truth="jsbsim")):
        with pytest.raises(InputError):
            campaign_variant(c, **bad)
