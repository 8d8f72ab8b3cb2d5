"""The augmented Kalman filter design: built from the designer's knowledge only, batched,
white on fault-free flights, isolating by the model's signatures whatever the size."""
from __future__ import annotations

import numpy as np
import pytest

from toolbox.errors import InputError


def _knowledge(duration_s=8.0, manoeuvres=(), severity="moderate"):
    from toolbox.fdi.benchmark.knowledge import DesignerKnowledge
    from toolbox.flight.range import RangeConfig
    from toolbox.flight.turbulence import Turbulence, Wind

    rc = RangeConfig(duration_s=duration_s, manoeuvres=manoeuvres,
                     turbulence=Turbulence(severity=severity),
                     wind=Wind(speed_kt=25.0, from_deg=270.0))
    return rc, DesignerKnowledge.from_range(rc)


@pytest.fixture(scope="module")
def prepared():
    from toolbox.fdi.designs.augmented_kf import AugmentedKFDesign

    rc, kn = _knowledge()
    d = AugmentedKFDesign(0.01)
    d.prepare(kn)
    return rc, kn, d


def test_registered_and_reads_no_surface_position():
    from toolbox.fdi.benchmark.design import DESIGNS, make_design

    assert "augmented_kf" in DESIGNS
    d = make_design("augmented_kf", 0.01)
    assert d.needs_calibration
    assert not d.uses_surface_positions
    # the filter's signals, and for the sensor tests the heading, air data and nx
    assert set(d.sensors) == {"p", "q", "r", "phi", "theta", "alpha", "beta", "ny", "nz",
                              "psi", "vt", "alt", "nx"}


def test_refuses_the_range_configuration():
    from toolbox.fdi.designs.augmented_kf import AugmentedKFDesign
    from toolbox.fdi.augmented.model import designer_view
    from toolbox.fdi.benchmark.knowledge import TruthLeakError

    rc, _ = _knowledge()
    with pytest.raises(TruthLeakError):
        AugmentedKFDesign(0.01).prepare(rc)
    with pytest.raises(TruthLeakError):
        designer_view({"uncertainty": [1.0] * 12})


def test_calibration_takes_only_fault_free_flights(prepared):
    from toolbox.fdi.augmented.calibrate import flight_batches
    from toolbox.fdi.benchmark.design import RunBatch
    from toolbox.fdi.benchmark.knowledge import CalibrationError, FaultFreeFlights

    _, kn, d = prepared
    n = int(round(kn.duration_s / kn.dt_s))
    b = RunBatch(kn, np.zeros((2, n, 16)), np.zeros((2, n, 4)), np.arange(n) * kn.dt_s)
    with pytest.raises(CalibrationError):
        d.calibrate([b])                       # a bare list is no calibration set
    with pytest.raises(CalibrationError):
        FaultFreeFlights.from_labelled([b], [None, "elevator:jam"])
    assert len(flight_batches(FaultFreeFlights.from_labelled([b], [None, None]))) == 1


def test_nominal_actuator_lag_and_rate_limit():
    from toolbox.fdi.augmented.actuators import actuator_positions

    acts = (("thrust", (1000.0, 19000.0, 10000.0, 1.0)), ("elevator", (-25.0, 25.0, 60.0, 20.2)),
            ("aileron", (-21.5, 21.5, 80.0, 20.2)), ("rudder", (-30.0, 30.0, 120.0, 20.2)))
    cmd = np.zeros((1, 100, 4))
    cmd[..., 0] = 2000.0
    cmd[0, :, 1] = 10.0             # a 10 deg step: rate limited at 60 deg/s first
    cmd[0, :, 2] = 0.5              # a small step: the 20.2 rad/s lag alone
    cmd[0, :, 3] = 99.0             # beyond the travel: saturated at 30 deg
    pos = actuator_positions(cmd, np.array([2000.0, 0, 0, 0]), acts, 0.01)
    assert pos[0, 1, 1] == pytest.approx(0.6, rel=1e-9)
    assert pos[0, 5, 1] == pytest.approx(3.0, rel=1e-9)
    assert pos[0, 10, 2] == pytest.approx(0.5 * (1 - np.exp(-20.2 * 0.1)), rel=2e-3)
    assert pos[0, -1, 3] <= 30.0 + 1e-9 and pos[0, -1, 3] > 29.0


def test_batched_filter_equals_one_run_at_a_time(prepared):
    from toolbox.fdi.augmented.model import SIGNALS

    _, kn, d = prepared
    f, m = d.filter, d.model
    n = f.n_steps
    rng = np.random.default_rng(3)
    Y = m.y_trim + rng.standard_normal((3, n, len(SIGNALS))) * m.noise_sd
    C = np.broadcast_to(m.u_trim, (3, n, 4)) + rng.standard_normal((3, n, 4)) * [10, .3, .3, .3]
    both = f.run(Y, C)
    for i in range(3):
        one = f.run(Y[i:i + 1], C[i:i + 1])
        np.testing.assert_allclose(one.whitened, both.whitened[i:i + 1], rtol=1e-9, atol=1e-12)
    # a run cut at valid_steps has no innovation after the cut
    cut = f.run(Y, C, valid_steps=[n, n // 2, n])
    assert np.isnan(cut.whitened[1, n // 2:]).all() and np.isfinite(cut.whitened[0]).all()


def test_whitened_innovations_of_the_model_itself_are_white(prepared):
    """Measurements simulated by the filter's own linear model (process and measurement
    noise at the model's covariances, signals held between their sensors' updates) give
    unit whitened innovations: the gains, the delays and the sample-and-hold bookkeeping
    agree (the linear filter: its kinematics are the simulated model's)."""
    from toolbox.fdi.designs.augmented_kf import AugmentedKFDesign
    from toolbox.fdi.augmented.model import FilterOptions

    _, kn, _ = prepared
    d = AugmentedKFDesign(0.01, options=FilterOptions(extended=False))
    d.prepare(kn)
    f, m = d.filter, d.model
    n = f.n_steps
    rng = np.random.default_rng(7)
    runs = 24
    x = rng.multivariate_normal(np.zeros(m.nx), m.P0 + 1e-18 * np.eye(m.nx), runs)
    Lq = np.linalg.cholesky(m.Q + m.Q_dist.sum(axis=0) + 1e-18 * np.eye(m.nx))
    Y = np.empty((runs, n, m.H.shape[0]))
    Rsd = np.sqrt(np.diag(m.R))
    hold = None
    for k in range(n):
        y = x @ m.H.T + rng.standard_normal((runs, len(Rsd))) * Rsd
        fresh = f.fresh[k]
        hold = y if hold is None else np.where(fresh, y, hold)
        Y[:, k] = hold + m.y_trim
        x = x @ m.F.T + rng.standard_normal((runs, m.nx)) @ Lq.T
    out = f.run(Y, np.broadcast_to(m.u_trim, (runs, n, 4)).copy())
    z = out.whitened_nominal[:, 50:][:, f.fresh[50:]]
    assert abs(float(np.mean(z ** 2)) - 1.0) < 0.03


def test_a_design_handed_a_batch_of_other_knowledge_is_refused(prepared):
    from toolbox.fdi.benchmark.design import RunBatch

    _, kn, d = prepared
    _, other = _knowledge(duration_s=4.0)
    n = int(round(other.duration_s / other.dt_s))
    b = RunBatch(other, np.zeros((1, n, 16)), np.zeros((1, n, 4)), np.arange(n) * other.dt_s)
    with pytest.raises(InputError):
        d.diagnose(b)


@pytest.mark.slow
def test_fault_free_flights_white_and_sensor_bias_isolated_at_any_size(prepared):
    """On flown fault-free runs (turbulence, mismatch, unit draws) the whitened
    innovations are near unit; q-gyro biases of two sizes added to the same flights are
    detected, isolated as a q-gyro bias by the model's signatures (nothing trained) and
    sized."""
    from toolbox.fdi.benchmark.design import RunBatch
    from toolbox.flight.control import MEAS_NAMES
    from toolbox.flight.range import simulate_scenario_batch

    rc, kn, d = prepared
    meas, truth = simulate_scenario_batch(rc, 515, 6, block=6, progress=False,
                                          on_departure="hold")
    b = RunBatch.from_simulation(kn, meas, truth)
    stat, out = d.statistic(b)
    z = out.whitened_nominal[:, 100:][:, d.filter.fresh[100:]]
    assert 0.6 < float(np.sqrt(np.nanmean(z ** 2))) < 1.3
    assert not any(v.alarm_starts_s for v in d.diagnose(b))
    j = MEAS_NAMES.index("q")
    k0 = int(5.0 / kn.dt_s)
    for size in (0.7, 2.0):
        m = np.array(meas)
        m[:, k0:, j] += np.radians(size)
        verdicts = d.diagnose(RunBatch.from_simulation(kn, m, truth))
        assert all(v.alarm_starts_s and v.alarm_starts_s[0] >= 5.0 for v in verdicts)
        assert [v.isolated for v in verdicts] == ["sensor:q:bias"] * 6
        assert np.median([v.estimate for v in verdicts]) == pytest.approx(size, rel=0.15)


@pytest.mark.slow
def test_jams_of_two_sizes_isolated_by_model_signatures(prepared):
    """Elevator and rudder jams 3 and 8 deg from where the FCS had the surface: the same
    design (no retraining) names the surface and the kind for both sizes. A jam that
    lands within a fraction of a degree of 0 deg is a float's look-alike for a design
    that reads no surface position: it is named a jam or a float of that surface, at the
    position the surface stopped at."""
    from toolbox.fdi.benchmark.design import RunBatch
    from toolbox.flight.failures import ActuatorFailure
    from toolbox.flight.range import simulate_scenario_batch

    rc, kn, d = prepared
    cases = (("elevator", 3.0), ("elevator", -8.0), ("rudder", 3.0), ("rudder", -8.0),
             ("elevator", -3.0))
    fails = [((ActuatorFailure("jam", (s,), onset_s=5.0, offset_deg=off),), ())
             for s, off in cases]
    meas, truth = simulate_scenario_batch(rc, 616, len(fails), block=len(fails),
                                          progress=False, failures=fails, on_departure="hold")
    verdicts = d.diagnose(RunBatch.from_simulation(kn, meas, truth))
    for v in verdicts:
        assert 5.0 <= v.alarm_starts_s[0] < 6.0
    # run 0: the elevator was at -3.25 deg, jammed 3 deg up it stopped at -0.26 deg
    final = float(np.asarray(truth["surfaces"])[0, -1, 1])
    assert abs(final) < 0.5
    assert verdicts[0].isolated in ("elevator:jam", "elevator:float")
    assert abs(verdicts[0].estimate - final) < 0.5
    assert [v.isolated for v in verdicts[1:]] == [f"{s}:jam" for s, _ in cases[1:]]


def test_isolation_oscillation_bounded_by_travel_and_runaway_named(prepared):
    """Innovations made by the model's own signatures of a rudder runaway to its upper
    limit (plus unit noise): the runaway is named, and no hypothesis of an oscillation
    larger than half the surface's travel is fitted to it."""
    from toolbox.fdi.augmented.isolation import (IsolationOptions, _ramp_to, isolate_alarm,
                                                 signature_operator)

    _, kn, d = prepared
    dt = d.view.dt_s
    k0, L = 400, 91
    T = signature_operator(d.signature_bank[0], k0, L)
    lo, hi, rate, bw = d.model.actuators[3][1]
    tau = 40
    u = np.zeros(L)
    u[tau:] = _ramp_to(0.0, hi, rate, bw, dt, L - tau)
    rng = np.random.default_rng(11)
    fresh = d.filter.fresh[k0:k0 + L]
    z = np.einsum("j,kjc->kc", u, T[2]) + rng.standard_normal((L, T.shape[3])) * fresh
    z = z * fresh
    pos = np.broadcast_to(d.model.u_trim, (L, 4)).copy()
    raw = np.tile(d.model.y_trim, (L, 1)) + rng.standard_normal((L, T.shape[3])) * 1e-3
    hyps = isolate_alarm(T, z, fresh, raw, pos, k0, k0 + tau + 10, dt, d.model.actuators,
                         d.model.to_model, IsolationOptions())
    assert hyps[0].label == "rudder:runaway"
    osc = [h for h in hyps if h.label.endswith(":oscillatory")]
    assert osc and all(h.estimate <= 0.5 * (hi - lo) + 1e-9 for h in osc)


def test_windows_and_matched_tests_share_the_budget_thresholds_from_the_tails(prepared):
    """The 0.2 s and 1 s windows' statistics are the sums of the whitened innovations'
    squares over their windows; they and the matched tests share the budget, each
    threshold its calibrated tail's level at its share (never below the calibration's
    largest statistic)."""
    from toolbox.fdi.augmented.tail import TailModel

    from toolbox.fdi.designs.augmented_kf import AugmentedKFDesign

    _, kn, d0 = prepared
    d = AugmentedKFDesign(0.01)
    d.glr_windows_s = AugmentedKFDesign.GLR_MEASURED_S
    d.prepare(kn)
    assert len(d.windows) == 2 and d.windows[1] == int(round(1.0 / kn.dt_s))
    assert d0.gaps == d0.windows + d0.glr_lengths and len(d.gaps) == 4
    f, m = d.filter, d.model
    n = f.n_steps
    rng = np.random.default_rng(5)
    Y = m.y_trim + rng.standard_normal((2, n, len(m.noise_sd))) * m.noise_sd
    C = np.broadcast_to(m.u_trim, (2, n, 4)).copy()
    from toolbox.fdi.benchmark.design import RunBatch
    from toolbox.flight.control import MEAS_NAMES
    from toolbox.fdi.augmented.model import SIGNALS

    M = np.zeros((2, n, len(MEAS_NAMES)))
    M[:, :, [MEAS_NAMES.index(s) for s in SIGNALS]] = Y
    sts, out = d.statistics(RunBatch(kn, M, C, np.arange(n) * kn.dt_s))
    q = np.sum(out.whitened ** 2, axis=2)
    for N, st in zip(d.windows, sts):
        k = n - 1
        assert st[0, k] == pytest.approx(q[0, k - N + 1:k + 1].sum(), rel=1e-9)
        assert np.isnan(st[:, :N - 1]).all()
    ns = len(d.gaps)
    assert ns == 2 + len(d.glr_windows_s) and len(sts) == ns
    tails = tuple(TailModel(100.0 * (w + 1), 50.0, 10.0, 0.0, 200, 3.0) for w in range(ns))
    saved = (d.tails, d.floors)
    try:
        d.tails, d.floors = tails, (0.0, 1e6) + (0.0,) * (ns - 2)
        share = d.false_alarms_per_hour * (1.0 - d.sensor_options.share
                                           - d.innovation_options.share) / ns
        assert d.window_budget == pytest.approx(share)
        assert d.thresholds[0] == pytest.approx(tails[0].level_at(share))
        assert d.thresholds[1] == 1e6
        assert d.thresholds[-1] == pytest.approx(tails[-1].level_at(share))
    finally:
        d.tails, d.floors = saved


def test_step_templates_are_the_impulse_responses_summed():
    """A step signature is the sum of the impulse responses from its onset on, each
    impulse's at its own step's parity."""
    from toolbox.fdi.augmented.glr import step_templates

    rng = np.random.default_rng(3)
    bank = rng.standard_normal((2, 2, 12, 7, 9))
    st = step_templates(bank, 5)
    assert st.shape == (2, 2, 3, 5, 9)
    for p in (0, 1):
        want = sum(np.pad(bank[1, (p + m) % 2, 1, :5 - m], ((m, 0), (0, 0))) for m in range(5))
        assert np.allclose(st[1, p, 1], want)


def test_matched_statistic_is_the_signature_projection():
    """The matched statistic at step k is the largest over the surfaces of
    (s'z)^2/(s's) for the step beginning at k - M + 1, and finds a step buried in
    noise at the onset it was put at."""
    from toolbox.fdi.augmented.glr import glr_statistic

    rng = np.random.default_rng(4)
    M, n = 6, 60
    T = rng.standard_normal((2, 2, 3, M, 9))
    z = rng.standard_normal((1, n, 9)) * 0.1
    j = 33                                     # in the second bank point's span (>= 30)
    z[0, j:j + M] += 4.0 * T[1, j % 2, 2]
    g = glr_statistic(z, T, np.array([0, 30]))
    k = j + M - 1
    s = T[1, j % 2]
    want = max(float((s[i] * z[0, j:j + M]).sum()) ** 2 / float((s[i] ** 2).sum())
               for i in range(3))
    assert g[0, k] == pytest.approx(want)
    assert int(np.nanargmax(g[0])) == k
    assert np.isnan(g[0, :M - 1]).all()


def test_fault_free_profile_evens_a_manoeuvre_out():
    """Fault-free statistics twice as large in a stretch of the run (a manoeuvre) get a
    profile of about two there and one elsewhere."""
    from toolbox.fdi.augmented.glr import fault_free_profile

    rng = np.random.default_rng(5)
    X = rng.chisquare(1, (400, 300))
    X[:, 100:150] *= 2.0
    prof = fault_free_profile(list(X), 5)
    assert prof.min() >= 1.0
    assert np.median(prof[:80]) < 1.15 and np.median(prof[200:]) < 1.15
    assert 1.6 < np.median(prof[110:140]) < 2.5


def test_stuck_sensor_found_by_its_samples():
    """A signal whose fresh samples stop changing is found at the step of the
    ``repeats``-th equal sample, and only there; noise never repeats."""
    from toolbox.fdi.augmented.glr import stuck_onsets

    rng = np.random.default_rng(6)
    runs, n = 3, 200
    raw = rng.standard_normal((runs, n, 9))
    fresh = np.ones((n, 9), bool)
    fresh[:, 4] = np.arange(n) % 2 == 0
    raw[1, 120:, 4] = raw[1, 120, 4]            # stuck from 120 (fresh every 2 steps)
    first, which = stuck_onsets(raw, fresh, np.full(runs, n), 4)
    assert list(which) == [-1, 4, -1]
    assert first[1] == 120 + 2 * 4
    first, _ = stuck_onsets(raw, fresh, np.array([n, 125, n]), 4)
    assert first[1] == -1                        # after the run was cut: not flown


@pytest.mark.slow
def test_jams_during_the_roll_doublet_detected_within_a_second():
    """Rudder and aileron jams beginning in the roll doublet (where the filter's
    disturbance states move fast and take most of a fault into themselves): with the
    matched tests on the surfaces' signatures each is detected within 1 s; the
    chi-square windows alone (the same calibration, each window at half the budget)
    take longer for every one of them."""
    from toolbox.fdi.augmented.calibrate import calibrate
    from toolbox.fdi.benchmark.campaign import BenchmarkCampaign
    from toolbox.fdi.benchmark.design import RunBatch
    from toolbox.fdi.benchmark.knowledge import DesignerKnowledge
    from toolbox.fdi.benchmark.runner import calibration_flights
    from toolbox.fdi.designs.augmented_kf import AugmentedKFDesign
    from toolbox.flight.failures import ActuatorFailure
    from toolbox.flight.range import simulate_scenario_batch

    camp = BenchmarkCampaign(calibration_runs=64, seed=77)
    kn = DesignerKnowledge.from_range(camp.rcfg)
    flights = calibration_flights(camp, progress=False)
    cases = (("rudder", 15.3, 4.0), ("aileron", 14.6, -4.0), ("rudder", 14.7, -3.0))
    fails = [((ActuatorFailure("jam", (s,), onset_s=on, offset_deg=off),), ())
             for s, on, off in cases]
    meas, truth = simulate_scenario_batch(camp.rcfg, 909, len(fails), block=len(fails),
                                          progress=False, failures=fails, on_departure="hold")
    batch = RunBatch.from_simulation(kn, meas, truth)
    d = AugmentedKFDesign(0.01)
    d.glr_windows_s = AugmentedKFDesign.GLR_MEASURED_S
    d.prepare(kn)
    calibrate(d, flights, grid=((1.0, 30.0),))
    assert len(d.gaps) == 4
    onsets = np.array([on for _, on, _ in cases])
    got = np.array([v.alarm_starts_s[0] if v.alarm_starts_s else np.inf
                    for v in d.diagnose(batch)])
    assert np.all((got >= onsets) & (got < onsets + 1.0))
    # the chi-square windows alone: the same calibrated tails, each at half the budget
    sts, _ = d.statistics(batch)
    above = np.zeros(sts[0].shape, bool)
    for w in range(2):
        thr = max(d.tails[w].level_at(d.false_alarms_per_hour / 2), d.floors[w])
        above |= np.nan_to_num(sts[w], nan=-np.inf) > thr
    first = np.array([np.argmax(a) * kn.dt_s if a.any() else np.inf for a in above])
    assert np.all(first > onsets + 1.0)


def test_a_gyro_stuck_at_its_value_is_detected_and_named(prepared):
    """A q gyro that freezes at the value it read (in level flight its innovations stay
    small: the window chi-square has nothing to see) is alarmed at its fourth repeated
    sample and named a stuck q gyro; without the stuck test it is missed."""
    from toolbox.fdi.benchmark.design import RunBatch
    from toolbox.flight.control import MEAS_NAMES
    from toolbox.flight.range import simulate_scenario_batch

    rc, kn, d = prepared
    meas, truth = simulate_scenario_batch(rc, 515, 3, block=3, progress=False,
                                          on_departure="hold")
    j = MEAS_NAMES.index("q")
    k0 = int(4.0 / kn.dt_s)
    m = np.array(meas)
    m[:, k0:, j] = m[:, k0:k0 + 1, j]
    b = RunBatch.from_simulation(kn, m, truth)
    verdicts = d.diagnose(b)
    period = int(d.model.period[list(d.sensors).index("q")])
    for v in verdicts:
        assert v.isolated == "sensor:q:stuck"
        assert v.alarm_starts_s[0] == pytest.approx(4.0 + 4 * period * kn.dt_s, abs=1e-9)
    saved = d.stuck_repeats
    try:
        d.stuck_repeats = 0
        assert not any(v.isolated == "sensor:q:stuck" and v.alarm_starts_s
                       and v.alarm_starts_s[0] < 4.5 for v in d.diagnose(b))
    finally:
        d.stuck_repeats = saved


def test_matched_tests_on_and_their_tails_fitted_to_the_runs_maxima(prepared, monkeypatch):
    """The shipped design runs the matched tests beside the chi-square windows; its
    calibration fits the chi-square windows' tails to the pooled excursions and the
    matched tests' to the calibration runs' maxima."""
    import toolbox.fdi.augmented.tail as tail
    from toolbox.fdi.augmented.calibrate import calibrate
    from toolbox.fdi.benchmark.design import RunBatch
    from toolbox.fdi.benchmark.knowledge import FaultFreeFlights
    from toolbox.fdi.designs.augmented_kf import AugmentedKFDesign
    from toolbox.flight.range import simulate_scenario_batch

    rc, kn, _ = prepared
    d = AugmentedKFDesign(0.01)
    assert d.glr_windows_s == AugmentedKFDesign.GLR_MEASURED_S
    d.prepare(kn)
    assert len(d.gaps) == 4 and d.gaps[2:] == d.glr_lengths
    meas, truth = simulate_scenario_batch(rc, 31, 40, block=40, progress=False,
                                          on_departure="hold")
    flights = FaultFreeFlights.from_labelled([RunBatch.from_simulation(kn, meas, truth)],
                                             [None] * 40)
    seen = []
    real = tail.fit_run_tail
    monkeypatch.setattr(tail, "fit_run_tail",
                        lambda *a, **k: seen.append(a[2]) or real(*a, **k))
    calibrate(d, flights, grid=((1.0, 10.0),))
    assert seen == list(d.glr_lengths)
    assert all(np.isfinite(t) and t > 0 for t in d.thresholds)
    # too few flights to fit the matched tests' tails (a few flight logs): calibrated
    # with the chi-square windows alone, each at half the budget
    import toolbox.fdi.augmented.calibrate as cal

    monkeypatch.setattr(cal, "RUN_TAIL_MIN_FLIGHTS", 41)
    seen.clear()
    calibrate(d, flights, grid=((1.0, 10.0),))
    assert seen == [] and d.glr_lengths == () and len(d.thresholds) == 2
    alone = d.window_budget
    d.glr_windows_s = AugmentedKFDesign.GLR_MEASURED_S
    d.build(d.options)
    assert alone == pytest.approx(2.0 * d.window_budget)


def test_a_jam_fitted_at_zero_within_the_model_tolerance_is_a_float(prepared):
    """Innovations of the model's signatures of a rudder at 3 deg driven to 0 deg
    through the actuator's lag, 10 % larger than the model says (within the stated
    effectiveness bounds): named a float at 0 deg; a jam 6 deg from 3 deg (at -3
    deg) stays a jam."""
    from dataclasses import replace

    from toolbox.fdi.augmented.isolation import (IsolationOptions, isolate_alarm,
                                                 signature_operator)

    _, kn, d = prepared
    dt = d.view.dt_s
    k0, L, tau = 400, 91, 40
    T = signature_operator(d.signature_bank[0], k0, L)
    lo, hi, rate, bw = d.model.actuators[3][1]
    a0 = 3.0
    pos = np.broadcast_to(d.model.u_trim, (L, 4)).copy()
    pos[:, 3] = a0
    fresh = d.filter.fresh[k0:k0 + L]
    rng = np.random.default_rng(12)
    raw = np.tile(d.model.y_trim, (L, 1)) + rng.standard_normal((L, T.shape[3])) * 1e-3
    noise = rng.standard_normal((L, T.shape[3]))
    t = np.arange(L - tau) * dt
    labels = {}
    for p, scale in ((0.0, 1.1), (-3.0, 1.0)):
        u = np.zeros(L)
        u[tau:] = scale * (p - a0) * (1.0 - np.exp(-bw * (t + dt)))
        z = (np.einsum("j,kjc->kc", u, T[2]) + noise) * fresh
        for tol in (0.2, 0.0):
            hyps = isolate_alarm(T, z, fresh, raw, pos, k0, k0 + tau + 10, dt,
                                 d.model.actuators, d.model.to_model,
                                 replace(IsolationOptions(), float_tolerance=tol))
            labels[p, tol] = hyps[0]
    assert labels[0.0, 0.2].label == "rudder:float" and labels[0.0, 0.2].estimate == 0.0
    assert labels[-3.0, 0.2].label == labels[-3.0, 0.0].label == "rudder:jam"
    assert abs(labels[-3.0, 0.2].estimate + 3.0) < 0.3


def test_isolation_signatures_from_the_window_start(prepared, monkeypatch):
    """The hypothesis fits use the filter's responses from the isolation window's own
    start, not the signature bank's point before it."""
    from toolbox.fdi.benchmark.design import RunBatch
    from toolbox.flight.failures import ActuatorFailure
    from toolbox.flight.range import simulate_scenario_batch

    rc, kn, d = prepared
    fails = [((ActuatorFailure("jam", ("rudder",), onset_s=5.0, offset_deg=4.0),), ())]
    meas, truth = simulate_scenario_batch(rc, 616, 1, block=1, progress=False,
                                          failures=fails, on_departure="hold")
    b = RunBatch.from_simulation(kn, meas, truth)
    from toolbox.fdi.designs.augmented_kf import _select

    _, out = d.statistics(b)
    raw = _select(b.measurements)
    asked = []
    real = d.filter.impulse_responses
    monkeypatch.setattr(d.filter, "impulse_responses",
                        lambda M, at=None: asked.append(at) or real(M, at))
    ka = int(round(5.2 / kn.dt_s))
    hyps = d.isolate(out, raw, 0, ka)
    k0 = ka - int(round(d.isolation.before_s / kn.dt_s))
    assert asked == [k0] and k0 not in set(d.signature_steps)
    assert hyps[0].label == "rudder:jam"


def test_air_data_stuck_named_and_gyro_bias_named_by_the_kinematic_test(prepared):
    """The stuck test watches the air data too (an airspeed frozen at its value is named
    a stuck vt); the gyros' kinematic test, calibrated on fault-free flights, names a
    q-gyro bias that the filter's bias state would take up, and its kind."""
    from toolbox.fdi.benchmark.design import RunBatch
    from toolbox.flight.control import MEAS_NAMES
    from toolbox.flight.range import simulate_scenario_batch

    rc, kn, d = prepared
    meas, truth = simulate_scenario_batch(rc, 616, 3, block=3, progress=False,
                                          on_departure="hold")
    k0 = int(4.5 / kn.dt_s)
    m = np.array(meas)
    j = MEAS_NAMES.index("vt")
    m[:, k0:, j] = m[:, k0:k0 + 1, j]
    for v in d.diagnose(RunBatch.from_simulation(kn, m, truth)):
        assert v.isolated == "sensor:vt:stuck" and v.alarm_starts_s[0] > 4.5
    cal, ctruth = simulate_scenario_batch(rc, 717, 40, block=40, progress=False,
                                          on_departure="hold")
    saved = d.sensor_tests.tail
    try:
        d.sensor_tests.calibrate([RunBatch.from_simulation(kn, cal, ctruth)])
        m = np.array(meas)
        m[:, k0:, MEAS_NAMES.index("q")] += 1.5 * np.pi / 180.0
        for v in d.diagnose(RunBatch.from_simulation(kn, m, truth)):
            assert v.isolated == "sensor:q:bias"
            assert 4.5 <= v.alarm_starts_s[0] < 6.0
            assert v.estimate == pytest.approx(1.5, rel=0.3)
    finally:
        d.sensor_tests.tail = saved
