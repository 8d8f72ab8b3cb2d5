"""Every sensor failure kind of the benchmark's campaign does what it says in a flight:
flown, plotted beside the truth, and checked on the traces."""
import numpy as np
import pytest

from toolbox.fdi.benchmark.campaign import SENSOR_FAULTS, FaultDraw
from toolbox.flight.failures import SensorFailure
from toolbox.flight.manoeuvres import Manoeuvre
from toolbox.flight.range import RangeConfig, fly
from toolbox.flight.range_plot import plot_sensor_traces, sensor_traces
from toolbox.flight.turbulence import Turbulence

ONSET = 6.0
CFG = RangeConfig(duration_s=12.0, turbulence=Turbulence("light"),
                  manoeuvres=(Manoeuvre("doublet", 2.0, "nz_g", 1.0, width_s=1.0),
                              Manoeuvre("doublet", 7.0, "nz_g", 0.4, width_s=1.0),
                              Manoeuvre("doublet", 9.0, "p_dps", 30.0, width_s=1.0)))
#: one failure per (signal, kind) of the campaign's families, sizes inside its ranges
CASES = [("q", "bias", 1.0), ("r", "drift", 0.3), ("q", "stuck", 0.0), ("p", "noise", 10.0),
         ("q", "scale", 1.4), ("alpha", "stuck", 0.0), ("beta", "bias", 2.0),
         ("alpha", "drift", 0.2), ("vt", "drift", 2.0), ("alt", "stuck", 0.0),
         ("nz", "bias", 0.1), ("ny", "drift", 0.03), ("nz", "stuck", 0.0), ("elevator", "stuck", 0.0),
         ("aileron", "bias", 1.0), ("rudder", "drift", 0.3)]


def _traces(signal, kind, size):
    cfg = CFG.__class__(**{**CFG.__dict__, "sensor_failures": (
        SensorFailure(kind, signal, onset_s=ONSET, size=size),)})
    return sensor_traces(fly(cfg, 4), signal)


@pytest.fixture(scope="module")
def flown():
    return {(s, k): _traces(s, k, v) for s, k, v in CASES}


def test_the_cases_cover_every_family_and_kind_of_the_campaign():
    kinds = {k for _, k in SENSOR_FAULTS}
    assert kinds == {k for _, k, _ in CASES} == {"bias", "drift", "stuck", "noise", "scale"}
    fam = {"p": "gyro", "q": "gyro", "r": "gyro", "alpha": "vane", "beta": "vane", "vt": "air",
           "alt": "air", "nx": "acc", "ny": "acc", "nz": "acc", "elevator": "pos",
           "aileron": "pos", "rudder": "pos"}
    assert {(fam[s], k) for s, k in SENSOR_FAULTS} == {(fam[s], k) for s, k, _ in CASES}
    # the campaign's draws build the same failures
    d = FaultDraw(1, "scale", "q", ONSET, -1.0, 0.3, sensor=True)
    assert d.failures()[1][0] == SensorFailure("scale", "q", onset_s=ONSET, size=0.7)
    assert d.label == "sensor:q:scale"


@pytest.mark.slow
def test_every_sensor_failure_kind_does_what_it_says(flown, tmp_path):
    path = tmp_path / "sensor_failures.png"
    plot_sensor_traces([(f"{s} {k} {v:g}" if k != "stuck" else f"{s} stuck", flown[(s, k)])
                        for s, k, v in CASES], path, ncols=5)
    assert path.read_bytes()[:4] == b"\x89PNG" and path.stat().st_size > 50_000
    for s, k, v in CASES:
        tr = flown[(s, k)]
        t = tr.index.to_numpy()
        before, after = (t > 1.0) & (t < ONSET - 0.1), t >= ONSET + 0.1
        assert (tr["fault"][after] > 0).all() and (tr["fault"][before] == 0).all()
        err = (tr["measured"] - tr["true"]).to_numpy()
        if k == "bias":
            shift = np.median(err[after]) - np.median(err[before])
            assert shift == pytest.approx(v, rel=0.15), (s, k)
        elif k == "drift":
            slope = np.polyfit(t[after], err[after], 1)[0]
            assert slope == pytest.approx(v, rel=0.1), (s, k)
        elif k == "stuck":
            assert np.ptp(tr["measured"][after]) == 0.0, s
            moved = {"alt": 5.0, "nz": 0.1}.get(s, 0.3)
            assert np.ptp(tr["true"][after]) > moved, s
        elif k == "noise":
            ratio = np.std(np.diff(err[after])) / np.std(np.diff(err[before]))
            assert ratio == pytest.approx(v, rel=0.3), (s, k)
        elif k == "scale":
            x, y = tr["true"].to_numpy(), tr["measured"].to_numpy()
            g_after = np.polyfit(x[after], y[after], 1)[0]
            g_before = np.polyfit(x[before], y[before], 1)[0]
            assert g_after / g_before == pytest.approx(v, rel=0.05), (s, k)
