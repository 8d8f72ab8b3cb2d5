"""The monitor design (toolbox.fdi.designs.monitor*): residual law, detection, isolation, estimates.

Fault sizes, signs, onsets and frequencies are drawn here from a seeded generator over
wide ranges: none of them appears in the design's code or settings.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest
from scipy import stats

from toolbox.errors import InputError
from toolbox.fdi.benchmark.design import RunBatch, Verdict, make_design
from toolbox.fdi.benchmark.knowledge import DesignerKnowledge, TruthLeakError
from toolbox.fdi.designs.monitor import MonitorDesign
from toolbox.fdi.monitor.residual import (actuator_laws, actuator_replica,
                                          glr_windows_statistic, glr_windows_threshold,
                                          position_residuals)
from toolbox.flight.actuators import ActuatorRange
from toolbox.flight.failures import ActuatorFailure, SensorFailure
from toolbox.flight.manoeuvres import Manoeuvre
from toolbox.flight.range import RangeConfig, aircraft_model, simulate_scenario_batch
from toolbox.flight.sensors import SensorSuite
from toolbox.flight.turbulence import Turbulence

SURF = ("elevator", "aileron", "rudder")
#: these tests check the monitor's laws on actuators and position sensors that are their
#: specification's exactly (the range's drawn units are scored by the benchmark)
EXACT_UNITS = dict(actuators=ActuatorRange(enabled=False), sensors=SensorSuite().without_draws())
KINDS = ("jam", "runaway", "float", "oscillatory")


def _cfg(duration_s=20.0, failures=(), manoeuvres=None):
    if manoeuvres is None:
        manoeuvres = (Manoeuvre("doublet", 3.0, "nz_g", 0.8, width_s=1.0),
                      Manoeuvre("doublet", 9.0, "p_dps", 25.0, width_s=1.0))
    return RangeConfig(duration_s=duration_s, turbulence=Turbulence(severity="moderate"),
                       manoeuvres=manoeuvres, actuator_failures=tuple(failures), **EXACT_UNITS)


@lru_cache(maxsize=4)
def _design(loe: bool = False, duration_s: float = 20.0):
    d = MonitorDesign(0.01, loe=loe)
    d.prepare(DesignerKnowledge.from_range(_cfg(duration_s)))
    return d


def _batch(cfg, M, tr):
    return RunBatch(DesignerKnowledge.from_range(cfg), M, tr["commands"], tr["time_s"])


def _diagnose(design, cfg, runs=2, seed=0, on_departure="raise"):
    M, tr = simulate_scenario_batch(cfg, seed=seed, runs=runs, on_departure=on_departure)
    if on_departure == "hold":      # a run that left the data is cut there (the contract)
        batch = RunBatch.from_simulation(DesignerKnowledge.from_range(cfg), M, tr)
    else:
        batch = _batch(cfg, M, tr)
    return design.diagnose(batch), tr


def _around(onset_s: float):
    """Pitch and roll doublets from half a second before ``onset_s``: at the onset every
    surface is away from its trim (a jam is not at the float position), and after it the
    commands move on while a failed surface does not - the failure shows by construction,
    whatever the draws."""
    t0 = round(onset_s - 0.5, 2)
    return (Manoeuvre("doublet", t0, "nz_g", 0.8, width_s=1.0),
            Manoeuvre("doublet", t0, "p_dps", 25.0, width_s=1.0))


# ---------------------------------------------------------------------- the residual
def test_replica_follows_the_healthy_surface_to_the_sensor_noise():
    cfg = _cfg()
    M, tr = simulate_scenario_batch(cfg, seed=3, runs=3)
    d = _design()
    pr = position_residuals(M, tr["commands"], DesignerKnowledge.from_range(cfg), d.x0, d.laws,
                            d.threshold)
    r = (pr.y - pr.nominal)[:, 200:]                  # after the first 2 s
    # what remains is the LVDT: its bias (constant per run) and white noise of sd 0.05 deg
    e = r - r.mean(axis=1, keepdims=True)
    sd = e.std(axis=1)
    assert np.all(np.abs(sd - 0.05) < 0.004)
    lag1 = np.array([[np.corrcoef(e[i, :-1, j], e[i, 1:, j])[0, 1] for j in range(3)]
                     for i in range(3)])
    assert np.all(np.abs(lag1) < 0.06)
    # the whitened residual is N(0, 1) and no monitor alarms on a fault-free run
    z = pr.z[:, 200:].ravel()
    assert abs(z.mean()) < 0.05 and abs(z.std() - 1) < 0.03
    assert (pr.first_alarm < 0).all()


def test_fast_replica_equals_the_exact_loop():
    laws = actuator_laws(aircraft_model("lofi"))
    rng = np.random.default_rng(7)
    T = np.cumsum(rng.normal(0, 0.2, (6, 800, 3)), axis=1)
    T[:3, 300:310] += rng.uniform(15, 40)             # rate-limited stretches
    x0 = rng.normal(0, 1, 3)
    a = actuator_replica(T, x0, laws, 0.01)
    b = actuator_replica(T, x0, laws, 0.01, fast=True)
    assert np.abs(a - b).max() < 1e-9
    # the rate limit binds in the stretches
    assert np.abs(np.diff(a[:3, 300:320, 0], axis=1)).max() == pytest.approx(0.6, rel=1e-6)


def test_glr_threshold_holds_the_budget_on_white_noise():
    dt, windows = 0.01, (1, 2, 4, 8, 16, 32, 64)
    budget = 2000.0                                    # per hour: enough episodes to count
    h = glr_windows_threshold(budget, dt, len(windows))
    assert len(windows) * stats.chi2.sf(2 * h, 1) * 3600 / dt == pytest.approx(budget, rel=1e-9)
    z = np.random.default_rng(11).standard_normal((20, 36000))   # 2 hours
    g = glr_windows_statistic(z, windows)
    above = g > h
    starts = (above[:, 1:] & ~above[:, :-1]).sum() + above[:, 0].sum()
    rate = starts / 2.0
    # the Bonferroni bound is an upper bound, and not a loose one
    assert 0.3 * budget < rate < budget


def test_budget_errors():
    with pytest.raises(InputError):
        glr_windows_threshold(0.0, 0.01, 7)
    with pytest.raises(InputError):
        MonitorDesign(-1.0)


# ---------------------------------------------------------------------- detection, isolation
def _draw(kind, surface, rng):
    onset = float(rng.uniform(6.0, 14.0))
    if kind == "jam":
        return ActuatorFailure("jam", (surface,), onset_s=onset), None
    if kind == "runaway":
        d = float(rng.choice([-1.0, 1.0]))
        return ActuatorFailure("runaway", (surface,), onset_s=onset, direction=d), d
    if kind == "float":
        return ActuatorFailure("float", (surface,), onset_s=onset), 0.0
    a = float(rng.uniform(1.0, 4.5))
    f = float(rng.uniform(0.6, 3.8))
    return (ActuatorFailure("oscillatory", (surface,), onset_s=onset, amplitude_deg=a,
                            frequency_hz=f), a)


@pytest.mark.parametrize("kind", ["jam", "runaway", "float", "oscillatory"])
@pytest.mark.parametrize("surface", SURF)
def test_failures_are_detected_and_isolated_with_their_estimate(kind, surface):
    rng = np.random.default_rng(10 * KINDS.index(kind) + SURF.index(surface))
    fail, value = _draw(kind, surface, rng)
    # a few seconds after the onset; a hard-over may leave the aerodynamic data soon after
    # it: the record is held from there and the alarm must come before
    cfg = _cfg(round(fail.onset_s + (1.1 if kind == "runaway" else 4.0), 2), failures=(fail,),
               manoeuvres=_around(fail.onset_s))
    v, tr = _diagnose(_design(), cfg, runs=2, seed=int(rng.integers(1000)), on_departure="hold")
    j = SURF.index(surface)
    k_on = int(round(fail.onset_s / cfg.dt_s))
    for i, vi in enumerate(v):
        assert vi.alarm_starts_s, f"{kind} on {surface} not detected"
        first = min(vi.alarm_starts_s)
        assert fail.onset_s <= first
        dep = tr["departure_s"][i]
        assert not np.isfinite(dep) or first < dep, "alarmed only after the run left the data"
        if kind != "runaway":
            assert not np.isfinite(dep)            # only hard-overs may leave the data
        moved = np.abs(tr["surfaces"][i, k_on:, 1 + j] - tr["commands"][i, k_on:, 1 + j]) > 0.5
        # detected within a second of the surface leaving its command by half a degree
        assert first <= tr["time_s"][k_on + int(np.argmax(moved))] + 1.0
        if kind == "jam" and abs(tr["surfaces"][i, -1, 1 + j]) < 0.1:
            # jammed within noise of 0 deg: a float looks the same; the other is named
            assert {vi.isolated, vi.runner_up} == {f"{surface}:jam", f"{surface}:float"}
            continue
        assert vi.isolated == f"{surface}:{kind}"
        if kind == "jam":
            true_pos = tr["surfaces"][i, -1, 1 + j]
            assert abs(vi.estimate - true_pos) < 0.1
            assert vi.interval[0] <= vi.estimate <= vi.interval[1]
        elif kind == "runaway":
            assert vi.estimate == value
        elif kind == "float":
            assert abs(vi.estimate) < 0.1
        else:
            assert abs(vi.estimate - value) < 0.15 * value


def test_jam_with_an_offset_is_isolated_with_its_position():
    rng = np.random.default_rng(2024)
    for surface in SURF:
        off = float(rng.choice([-1, 1]) * rng.uniform(2.0, 9.0))
        fail = ActuatorFailure("jam", (surface,), onset_s=float(rng.uniform(6, 14)),
                               offset_deg=off)
        v, tr = _diagnose(_design(), _cfg(round(fail.onset_s + 4.0, 2), (fail,)), runs=2,
                          seed=5)
        j = SURF.index(surface)
        for i, vi in enumerate(v):
            assert vi.isolated == f"{surface}:jam"
            assert abs(vi.estimate - tr["surfaces"][i, -1, 1 + j]) < 0.1


@pytest.mark.parametrize("surface", SURF)
def test_loss_of_effectiveness_is_estimated_from_the_response(surface):
    rng = np.random.default_rng(SURF.index(surface) + 40)
    # losses the design is meant to flag: beyond its 25 % margin and its confidence bound
    # (milder ones, effectiveness above about 0.6, are found only now and then)
    e = float(rng.uniform(0.15, 0.55))
    onset = float(rng.uniform(12.0, 18.0))
    man = (Manoeuvre("doublet", 4.0, "nz_g", 1.0, width_s=1.0),
           Manoeuvre("doublet", 14.0, "p_dps", 30.0, width_s=1.0),
           Manoeuvre("doublet", 24.0, "nz_g", 1.0, width_s=1.0))
    cfg = _cfg(45.0, (ActuatorFailure("loe", (surface,), onset_s=onset, effectiveness=e),),
               man)
    d = _design(True, 45.0)
    v, _ = _diagnose(d, cfg, runs=2, seed=9)
    for vi in v:
        assert vi.alarm_starts_s and min(vi.alarm_starts_s) >= onset
        assert vi.isolated == f"{surface}:loe"
        assert abs(vi.estimate - e) < 0.08
    # the same flight without the failure: no alarm
    v0, _ = _diagnose(d, _cfg(45.0, (), man), runs=2, seed=9)
    assert all(not x.alarm_starts_s for x in v0)


@pytest.mark.parametrize("kind", ["bias", "drift", "stuck"])
def test_position_sensor_failures_are_told_from_actuator_failures(kind):
    rng = np.random.default_rng(70 + ["bias", "drift", "stuck"].index(kind))
    surface = SURF[int(rng.integers(3))]
    size = float(rng.choice([-1, 1]) * (rng.uniform(0.5, 2.0) if kind == "bias"
                                        else rng.uniform(0.2, 0.8)))
    fail = SensorFailure(kind, surface, onset_s=float(rng.uniform(6, 14)), size=size)
    cfg = RangeConfig(duration_s=round(fail.onset_s + 4.0, 2),
                      turbulence=Turbulence(severity="moderate"),
                      manoeuvres=(Manoeuvre("doublet", 3.0, "nz_g", 0.8, width_s=1.0),),
                      sensor_failures=(fail,), **EXACT_UNITS)
    v, _ = _diagnose(_design(), cfg, runs=2, seed=3)
    for vi in v:
        assert vi.alarm_starts_s and min(vi.alarm_starts_s) >= fail.onset_s
        assert vi.isolated == f"sensor:{surface}:{kind}"
        if kind in ("bias", "drift"):
            assert abs(vi.estimate - size) < 0.1 * abs(size) + 0.02


# ---------------------------------------------------------------------- the contract
def test_verdict_contract_and_errors():
    d = make_design("monitor", 0.01)
    assert isinstance(d, MonitorDesign) and d.name == "monitor"
    cfg = _cfg()
    M, tr = simulate_scenario_batch(cfg, seed=1, runs=2)
    batch = _batch(cfg, M, tr)
    with pytest.raises(InputError):
        d.diagnose(batch)                               # not prepared
    with pytest.raises(TruthLeakError):
        d.prepare(cfg)                                  # the range's configuration: refused
    d.prepare(DesignerKnowledge.from_range(cfg))
    v = d.diagnose(batch)
    assert len(v) == 2 and all(isinstance(x, Verdict) for x in v)
    assert all(x == Verdict() for x in v)               # fault free: nothing to report
    with pytest.raises(InputError):
        d.diagnose(_batch(cfg, M[:, :, :5], tr))
    fail = ActuatorFailure("runaway", ("aileron",), onset_s=7.3, direction=-1.0)
    cf = _cfg(failures=(fail,))
    M, tr = simulate_scenario_batch(cf, seed=1, runs=1)
    (x,) = d.diagnose(_batch(cf, M, tr))
    assert isinstance(x.alarm_starts_s, tuple) and all(isinstance(t, float) for t in x.alarm_starts_s)
    assert x.isolated == "aileron:runaway" and x.estimate == -1.0
    assert type(x.estimate) is float
    fail = ActuatorFailure("jam", ("rudder",), onset_s=7.7)
    cf = _cfg(12.0, failures=(fail,))
    M, tr = simulate_scenario_batch(cf, seed=4, runs=1)
    (x,) = d.diagnose(_batch(cf, M, tr))
    assert x.isolated in ("rudder:jam", "rudder:float")
    assert type(x.estimate) is float and all(type(b) is float for b in x.interval)
    assert x.runner_up is None or x.runner_up.startswith("aileron:")


@pytest.mark.slow
def test_fault_free_rate_over_many_flight_hours():
    """About 3 flight hours with the whole design: no alarm at its budget, and at a high
    budget the position monitors' rate within the Bonferroni bound."""
    cfg = _cfg(60.0)
    d = MonitorDesign(0.01)
    d.prepare(DesignerKnowledge.from_range(cfg))
    hi = MonitorDesign(300.0, loe=False)
    hi.prepare(DesignerKnowledge.from_range(cfg))
    n_alarm = n_hi = 0
    hours = 0.0
    for s in range(3):
        M, tr = simulate_scenario_batch(cfg, seed=100 + s, runs=60, workers=2)
        b = _batch(cfg, M, tr)
        n_alarm += sum(len(v.alarm_starts_s) for v in d.diagnose(b))
        n_hi += sum(len(v.alarm_starts_s) for v in hi.diagnose(b))
        hours += 60 * 60.0 / 3600
    assert n_alarm == 0
    assert 60.0 < n_hi / hours < 300.0


def test_first_order_filter_is_lfilter_to_the_bit(monkeypatch):
    """The monitor's filters without scipy.signal: the same numbers as
    ``scipy.signal.lfilter`` (missing samples included), 1-D and batched, with and
    without an initial state; the jam's likelihood-ratio constant is SciPy's."""
    from scipy import signal

    import toolbox.fdi.monitor.residual as residual
    from toolbox.fdi.monitor.isolation import CHI2_1DOF_AT_1E3
    from toolbox.fdi.monitor.residual import first_order_filter

    monkeypatch.setattr(residual, "_compiled_filter", lambda size: False)   # Python's loops

    rng = np.random.default_rng(4)
    a, b = 0.83, 0.17
    for shape in ((9,), (3, 400), (2, 3, 50), (12, 40)):   # few rows, and a batch
        x = rng.normal(size=shape)
        x.flat[4] = np.nan
        z0 = rng.normal(size=shape[:-1] or (1,))
        zi = (a * z0).reshape(shape[:-1] + (1,))
        ref = signal.lfilter([1 - a], [1, -a], x, axis=-1, zi=zi)[0]
        assert np.array_equal(first_order_filter(1 - a, 0.0, a, x, a * z0), ref,
                              equal_nan=True)
        assert np.array_equal(first_order_filter(0.0, b, a, x),
                              signal.lfilter([0.0, b], [1, -a], x, axis=-1), equal_nan=True)
    assert CHI2_1DOF_AT_1E3 == float(stats.chi2.isf(1e-3, 1))
    # the replica through the Python loops is the replica through SciPy's
    laws = (residual.ActuatorLaw(-25.0, 25.0, 60.0, 20.2),
            residual.ActuatorLaw(-21.5, 21.5, 80.0, 20.2))
    T = np.cumsum(rng.normal(scale=1.5, size=(2, 800, 2)), axis=1)
    T[:, 300:305] += 20.0                      # the rate limit binds
    mine = actuator_replica(T, np.zeros((2, 2)), laws, 0.01, fast=True)
    monkeypatch.setattr(residual, "_compiled_filter", lambda size: True)
    assert np.array_equal(mine, actuator_replica(T, np.zeros((2, 2)), laws, 0.01, fast=True))
