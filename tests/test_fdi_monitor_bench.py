"""bench.fdi_monitor: the figures it reports, on a tiny campaign (speed is judged in the
bench itself, never here)."""
import json

import bench.fdi_monitor as bm

_DEFAULT_FLIGHT = bm.flight_config


def _exact_units_flight():
    """The default flight with actuator and sensor units exactly their specification's
    (the figures' bookkeeping is tested here; the monitor on drawn units is scored by the
    bench itself and the benchmark)."""
    from dataclasses import replace

    from toolbox.flight.actuators import ActuatorRange

    cfg = _DEFAULT_FLIGHT()
    return replace(cfg, actuators=ActuatorRange(enabled=False), sensors=cfg.sensors.without_draws())


def test_measure_reports_the_design_figures(monkeypatch):
    monkeypatch.setattr(bm, "SIZES", {True: (0.1, 5), False: (0.1, 5)})
    monkeypatch.setattr(bm, "flight_config", _exact_units_flight)
    r = bm.measure(quick=True)
    json.dumps(r)
    assert r["faulted_runs"] == 5 and r["flight_hours"] > 0.1
    assert r["false_alarms"] == 0 and r["false_alarms_per_hour_upper95"] > 0
    kinds = r["per_kind"]
    assert set(kinds) == set(bm.KINDS) and all(kinds[k]["runs"] == 1 for k in bm.KINDS)
    # one of each failure: the actuator ones are caught and named within a second
    for k in ("jam", "runaway", "float", "oscillatory"):
        assert kinds[k]["detection_rate"] == 1.0 and kinds[k]["isolation_accuracy"] == 1.0
        assert kinds[k]["median_delay_s"] < 1.0
    assert r["diagnose_s_per_flight_hour"] > 0 and r["diagnose_s_per_faulted_run"] > 0
