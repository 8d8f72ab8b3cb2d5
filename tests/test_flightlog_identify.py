"""Identification from fault-free logs: a known control-power scaling flown on the range
is recovered, faulted logs are refused, the augmented filter's model takes the
correction, and the calibration folder keeps it."""
import json
from dataclasses import replace

import numpy as np
import pytest

from toolbox.fdi.benchmark.knowledge import CalibrationError, ModelCorrection
from toolbox.flightlog.fdi import (calibrate_logs, load_calibration, logs_knowledge,
                                   save_calibration)
from toolbox.flightlog.format import read_log
from toolbox.flightlog.identify import identify_logs


def _range_logs(failures=(), runs=4, label=False, duration_s=20.0):
    """Range flights of the benchmark's manoeuvres (nominal aircraft, light turbulence)
    as logs; ``failures`` flown from the start (the synthetic truth), the label columns
    dropped unless ``label``."""
    from toolbox.fdi.benchmark.campaign import default_range_config
    from toolbox.flight.range import Uncertainty, _Prepared, fly
    from toolbox.flight.turbulence import Turbulence
    from toolbox.flightlog.convert import range_log_frame

    cfg = replace(default_range_config(), duration_s=duration_s,
                  turbulence=Turbulence(severity="light"),
                  uncertainty=Uncertainty(enabled=False), actuator_failures=tuple(failures))
    prep = _Prepared(cfg)
    out = []
    for i in range(runs):
        f = range_log_frame(fly(cfg, 3, i, prep))
        keep = [c for c in f.columns if not c.startswith("range_")
                and (label or not c.startswith("fault_"))]
        out.append(read_log(f[keep], f"range run {i}"))
    return out


@pytest.fixture(scope="module")
def identified():
    from toolbox.flight.failures import ActuatorFailure

    scaled = (ActuatorFailure("loe", ("aileron",), onset_s=0.0, effectiveness=0.5),
              ActuatorFailure("loe", ("rudder",), onset_s=0.0, effectiveness=0.6))
    out = {}
    for name, f in (("nominal", ()), ("scaled", scaled)):
        logs = _range_logs(f)
        out[name] = identify_logs(logs, logs_knowledge(logs, "light"))
    return out


def _entry(ident, surface, row):
    return ident.control_table().loc[(surface, row)]


@pytest.mark.slow
def test_a_known_control_power_scaling_is_recovered(identified):
    """Flown on the designer's own aircraft, the identified columns are the nominal ones;
    with the aileron at half and the rudder at 0.6 of their power (same flights
    otherwise), they scale by exactly that, and the elevator's does not move."""
    nom, sc = identified["nominal"], identified["scaled"]
    for surface, row in (("elevator", "dq/dt"), ("aileron", "dp/dt"), ("rudder", "dr/dt")):
        assert _entry(nom, surface, row)["ratio"] == pytest.approx(1.0, abs=0.1)
    for surface, row, k in (("elevator", "dq/dt", 1.0), ("aileron", "dp/dt", 0.5),
                            ("aileron", "dr/dt", 0.5), ("rudder", "dr/dt", 0.6),
                            ("rudder", "ny", 0.6)):
        got = _entry(sc, surface, row)["identified"] / _entry(nom, surface, row)["identified"]
        assert got == pytest.approx(k, rel=0.04), (surface, row)
        # the stated uncertainty covers the error
        e = _entry(sc, surface, row)
        assert abs(e["identified"] - k * _entry(nom, surface, row)["nominal"]) < \
            0.1 * abs(e["nominal"]) + 6 * e["sd"]
    # the trim of the designer's own aircraft
    t = nom.trim_table()["identified"]
    assert t["alpha_deg"] == pytest.approx(nom.trim_table()["nominal"]["alpha_deg"], abs=0.1)
    assert t["elevator_deg"] == pytest.approx(-2.46, abs=0.1)


@pytest.mark.slow
def test_held_out_prediction_improves_on_the_scaled_aircraft(identified):
    h = identified["scaled"].holdout
    assert identified["scaled"].held_out_logs == 1
    assert h.loc["p", "one_step_rms_identified"] < 0.8 * h.loc["p", "one_step_rms_nominal"]
    assert h.loc["p", "multi_step_rms_identified"] < h.loc["p", "multi_step_rms_nominal"]
    s = identified["scaled"].summary()
    json.dumps(s)                                  # JSON-ready
    assert {r["row"] for r in s["holdout"]} >= {"p", "q", "r", "nz"}


def test_identification_refuses_a_faulted_log():
    from toolbox.flight.failures import ActuatorFailure

    logs = _range_logs((ActuatorFailure("loe", ("aileron",), onset_s=1.0, effectiveness=0.5),),
                       runs=1, label=True)
    with pytest.raises(CalibrationError, match="labelled 'aileron:loe'"):
        identify_logs(logs, logs_knowledge(logs, "light"))


def test_the_filter_model_takes_the_correction():
    """A correction equal to the designer's linearisation builds the same filter model;
    one with other control power and trim builds the filter on those."""
    from toolbox.fdi.augmented.model import (AIRCRAFT_STATES, SIGNALS, FilterOptions,
                                             build_model, designer_view)
    from toolbox.flight.range import RangeConfig
    from toolbox.fdi.benchmark.knowledge import DesignerKnowledge
    from toolbox.flightlog.identify import INPUTS, nominal_linear

    kn = DesignerKnowledge.from_range(RangeConfig(duration_s=2.0))
    A, B, C, D, x0, u0, y0, outs = nominal_linear(kn)

    def corr(B_, u_):
        t = lambda a: tuple(map(tuple, a)) if np.ndim(a) == 2 else tuple(map(float, a))
        return ModelCorrection(AIRCRAFT_STATES, INPUTS, tuple(SIGNALS), t(x0), t(u_), t(y0),
                               t(A), t(B_), t(C), t(D))

    opts = FilterOptions(gust_states=False, disturbance_states=False)
    m0 = build_model(designer_view(kn), opts)
    m1 = build_model(designer_view(replace(kn, model_correction=corr(B, u0))), opts)
    assert np.allclose(m0.F, m1.F) and np.allclose(m0.Bm, m1.Bm)
    B2 = B.copy()
    B2[:, 2] *= 0.5
    u2 = u0.copy()
    u2[1] = -1.35
    m2 = build_model(designer_view(replace(kn, model_correction=corr(B2, u2))), opts)
    p = AIRCRAFT_STATES.index("p")
    assert m2.Bm[p, 2] == pytest.approx(0.5 * m0.Bm[p, 2], rel=1e-3)
    assert m2.Bm[p, 1] == pytest.approx(m0.Bm[p, 1], rel=1e-9, abs=1e-15)
    assert m2.u_trim[1] == -1.35
    with pytest.raises(Exception, match="ModelCorrection.B"):
        ModelCorrection(AIRCRAFT_STATES, INPUTS, tuple(SIGNALS), x0, u0, y0, A, B[:3], C, D)


@pytest.mark.slow
def test_calibration_on_logs_identifies_and_keeps_the_correction(tmp_path):
    """The augmented filter calibrated on fault-free logs works on the identified model;
    the folder keeps it (in the fingerprinted knowledge, its figures in the JSON) and
    loads it back; a design that uses no model gets none."""
    from toolbox.flight.failures import ActuatorFailure

    logs = _range_logs((ActuatorFailure("loe", ("aileron",), onset_s=0.0,
                                        effectiveness=0.5),), runs=16,
                       duration_s=30.0)
    cal = calibrate_logs(logs, "augmented_kf", 0.1, "light")
    c = cal.knowledge.model_correction
    assert isinstance(c, ModelCorrection)
    assert cal.design.model.u_trim[1] == pytest.approx(c.u_trim[1])
    ratio = {(r["input"], r["row"]): r["ratio"] for r in cal.identification["control"]}
    assert ratio[("aileron", "dp/dt")] == pytest.approx(0.5, abs=0.06)
    save_calibration(cal, str(tmp_path / "cal"))
    s = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    assert s["format"] == 4 and s["identification"]["logs"] == 16
    back = load_calibration(str(tmp_path / "cal"))
    assert back.knowledge.model_correction == c
    assert back.identification["control"] == s["identification"]["control"]
    plain = calibrate_logs(logs[:1], "monitor", 0.1, "light")
    assert plain.knowledge.model_correction is None and plain.identification is None
