"""Model-based isolation by one bounded fit per hypothesis (toolbox.fdi.isolation.hypotheses).

Fault sizes, signs and onsets are drawn here from a seed at test time: they appear
nowhere in the code, and nothing in the method is trained or tuned on faults.
"""
import numpy as np
import pytest

from toolbox.errors import InputError
from toolbox.fdi.decision.detection import chi2_detect
from toolbox.fdi.thesis.faults import ActuatorFault
from toolbox.fdi.isolation.hypotheses import Hypothesis, default_hypotheses
from toolbox.fdi.isolation.hypothesis_fit import HypothesisBank
from toolbox.fdi.residuals.plant import FDIPlant
from toolbox.flight.trim import trim


@pytest.fixture(scope="module")
def plant():
    return FDIPlant(trim(500.0, 15000.0), duration_s=10.0)


@pytest.fixture(scope="module")
def bank(plant):
    """A few rival hypotheses (fast); the slow test below uses the whole default set."""
    hyps = (Hypothesis("none"), Hypothesis("lock", ("elevator",)), Hypothesis("loe", ("elevator",)),
            Hypothesis("lock", ("elevator", "rudder")), Hypothesis("bias", ("q",)))
    return HypothesisBank(plant, hyps, onset_starts=1)


def _alarm(bank, Y):
    """The first alarm of the chi-square test on the Kalman innovations."""
    plant = bank.plant
    innov = plant.innovations(Y).innovations
    det = chi2_detect(innov, np.asarray(plant.kalman.S), dt_s=plant.sample_s, window=5,
                      pf=1e-3, t0_s=plant.sample_s)
    assert np.isfinite(det.detection_time_s)
    return float(det.detection_time_s)


def test_hypotheses_are_checked():
    with pytest.raises(InputError, match="unknown hypothesis kind"):
        Hypothesis("jammed", ("elevator",))
    with pytest.raises(InputError, match="one target"):
        Hypothesis("loe", ("elevator", "rudder"))
    names = [h.name for h in default_hypotheses()]
    assert names[0] == "none" and "lock elevator+aileron+rudder" in names and "bias q" in names
    assert len(names) == len(set(names))


def test_window_outside_the_run_is_refused(bank):
    Y = np.zeros((bank.plant.n_samples, 6))
    with pytest.raises(InputError, match="does not fit in the run"):
        bank.fit(Y, 0.3)
    with pytest.raises(InputError, match="measurements must be"):
        bank.fit(np.zeros((10, 5)), 5.0)


def test_elevator_lock_at_an_unseen_position_is_isolated_and_sized(bank):
    rng = np.random.default_rng(20261216)
    stuck = float(rng.uniform(-12.0, 4.0))           # any position, either side of trim
    onset = float(np.round(rng.uniform(4.0, 6.0), 2))
    Y = bank.plant.measurements([rng], [[ActuatorFault("elevator", "lock", onset, stuck)]])[0]
    res = bank.fit(Y, _alarm(bank, Y))
    assert res.best.hypothesis == Hypothesis("lock", ("elevator",))
    assert abs(res.best.params[0] - stuck) < 0.5
    lo, hi = res.interval(0)
    assert lo < hi
    assert abs(res.best.onset_s - onset) < 0.1
    assert res.glr_vs_none > 100.0
    df = res.to_pandas()
    assert df.index[0] == "lock elevator" and len(df) == len(bank.hypotheses)


def _draw_case(plant, case, seed=20261216, commands=None):
    """One run of a drawn fault: its measurements, the true hypothesis' name and its
    parameters (sizes, signs and onsets drawn from the seed); ``commands`` are known
    command deviations flown on the same draws."""
    rng = np.random.default_rng([seed, case])
    onset = float(np.round(rng.uniform(4.0, 6.0), 2))
    if case == 0:
        pos = float(rng.uniform(-15.0, 10.0))
        faults, truth, values = [ActuatorFault("elevator", "lock", onset, pos)], "lock elevator", [pos]
    elif case == 1:
        a, r = float(rng.uniform(-15.0, 15.0)), float(rng.uniform(-20.0, 20.0))
        faults = [ActuatorFault("aileron", "lock", onset, a), ActuatorFault("rudder", "lock", onset, r)]
        truth, values = "lock aileron+rudder", [a, r]
    elif case == 2:
        gain = float(rng.uniform(0.1, 0.7))
        faults, truth, values = [ActuatorFault("elevator", "loe", onset, gain)], "loe elevator", [gain]
    else:
        faults, truth, values = [], "bias q", [float(rng.choice([-1, 1]) * rng.uniform(0.3, 1.0))]
    Y = plant.measurements([rng], [faults], commands=commands)[0]
    if case == 3:
        Y = Y.copy()
        Y[plant.time_s >= onset - 1e-9, 4] += values[0]
    return Y, truth, values


def _fit_named(res, name):
    return next(f for f in res.fits if f.hypothesis.name == name)


@pytest.mark.slow
@pytest.mark.parametrize("case", range(4))
def test_every_default_hypothesis_ranked_on_unseen_faults(plant, case):
    """The whole default set: locks of one and two surfaces, a loss of elevator
    effectiveness and a pitch-rate sensor bias, sizes and signs drawn at test time.

    The locks and the bias must be named outright. The loss of effectiveness is flown
    with the input noise as the only excitation: an elevator locked at the reduced trim
    deflection predicts the same flight to within the noise, so the truth must be among
    the plausible hypotheses and, unless it is named outright, the result must say it is
    ambiguous."""
    Y, truth, values = _draw_case(plant, case)
    bank = HypothesisBank(plant)
    res = bank.fit(Y, _alarm(bank, Y))
    table = res.to_pandas().head(4)
    names = [f.hypothesis.name for f in res.plausible]
    tol = 0.05 if truth.startswith("loe") else 0.5
    if case == 2:
        assert truth in names, table
        assert res.best.hypothesis.name == truth or res.ambiguous, table
        assert res.ambiguous == (len(names) > 1)
    else:
        assert res.best.hypothesis.name == truth, table
        assert not res.ambiguous, table
    assert np.all(np.abs(np.array(_fit_named(res, truth).params) - values) < tol), table


def _doublet(plant, start_s, amplitude_deg, width_s=0.1):
    """Elevator command: +amplitude over ``width_s`` from ``start_s``, then -amplitude."""
    U = np.zeros((plant.n_samples, 4))
    k = int(round(start_s / plant.sample_s))
    n = int(round(width_s / plant.sample_s))
    U[k:k + n, 1] = amplitude_deg
    U[k + n:k + 2 * n, 1] = -amplitude_deg
    return U


@pytest.mark.slow
def test_loss_of_effectiveness_named_after_a_doublet(plant):
    """The same drawn loss of elevator effectiveness, with a 1-deg elevator doublet
    commanded at the alarm (a test input, known to the fit): the surface's response to a
    command tells a reduced effectiveness from a lock, and the loss is named outright
    and sized."""
    Y0, truth, values = _draw_case(plant, 2)
    bank = HypothesisBank(plant)
    alarm = _alarm(bank, Y0)
    U = _doublet(plant, alarm, 1.0)
    Y, _, _ = _draw_case(plant, 2, commands=U)
    k_alarm = int(round(alarm / plant.sample_s))
    assert np.array_equal(Y[:k_alarm], Y0[:k_alarm])       # the same flight up to the alarm
    assert _alarm(bank, Y) == alarm
    res = bank.fit(Y, alarm, commands=U)
    table = res.to_pandas().head(4)
    assert res.best.hypothesis.name == truth and not res.ambiguous, table
    assert abs(res.best.params[0] - values[0]) < 0.05, table
    assert res.log_likelihood_ratio > 3.0


def test_ambiguity_is_the_set_within_the_margin():
    from toolbox.fdi.isolation.hypotheses import HypothesisFit, IsolationByFit

    def fit(name, score):
        kind, _, t = name.partition(" ")
        return HypothesisFit(Hypothesis(kind, tuple(t.split("+")) if t else ()), score, score,
                             5.0, (), (), True)

    fits = (fit("loe elevator", 10.0), fit("lock elevator", 11.5), fit("none", 40.0))
    res = IsolationByFit(fits, (4.0, 5.3))
    assert res.ambiguous and [f.hypothesis.name for f in res.plausible] == ["loe elevator", "lock elevator"]
    assert res.log_likelihood_ratio == pytest.approx(1.5)
    df = res.to_pandas()
    assert list(df["plausible"]) == [True, True, False]
    assert df.loc["none", "log_bayes_factor"] == pytest.approx(30.0)
    strict = IsolationByFit(fits, (4.0, 5.3), ambiguity_margin=1.0)
    assert not strict.ambiguous and len(strict.plausible) == 1
    with pytest.raises(InputError, match="ambiguity_margin"):
        IsolationByFit(fits, (4.0, 5.3), ambiguity_margin=-1.0)


def test_commands_are_checked(bank):
    plant = bank.plant
    with pytest.raises(InputError, match="commands must be"):
        plant.measurements([np.random.default_rng(0)], [()], commands=np.zeros((3, 4)))
    Y = np.zeros((plant.n_samples, 6))
    with pytest.raises(InputError, match="commands must be"):
        bank.fit(Y, 5.0, commands=np.zeros((plant.n_samples, 3)))


def test_input_response_is_the_sum_of_held_steps(plant):
    from toolbox.fdi.isolation.identification import input_response, step_response_matrix

    sys = plant.residual_output_system()
    U = np.zeros((20, 4))
    U[3:, 1] = 0.5
    U[8:, 1] -= 0.5                                        # a pulse, as two steps
    y = input_response(sys, U, plant.sample_s)
    S = step_response_matrix(sys, plant.sample_s, 21, [1])[:, :, 0]
    # the output at the end of interval k sees the step from interval 3 for k - 2 intervals
    expect = np.zeros((20, 6))
    expect[3:] += 0.5 * S[1:18]
    expect[8:] -= 0.5 * S[1:13]
    np.testing.assert_allclose(y, expect, atol=1e-9)


def test_fdi_detect_isolation_fit_json(monkeypatch, capsys, plant):
    """`fdi detect --isolation fit` reports the hypothesis of the run it simulated (the
    bank reduced to a few hypotheses to keep the test fast)."""
    import json

    from toolbox.cli import main
    from toolbox.fdi.thesis import pipeline

    hyps = (Hypothesis("none"), Hypothesis("lock", ("elevator",)), Hypothesis("bias", ("q",)))
    monkeypatch.setattr(pipeline, "hypothesis_bank_for",
                        lambda cfg: HypothesisBank(pipeline.plant_for(cfg), hyps, onset_starts=1))
    rc = main(["fdi", "detect", "--fault", "F1", "--magnitude", "-0.31", "--onset", "5.37",
               "--isolation", "fit", "--duration", "10", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and d["isolation"] == "fit" and d["isolated_as"] == "F1"
    assert d["hypothesis"]["hypothesis"] == "lock elevator"
    assert abs(d["hypothesis"]["params"][0] - (-0.31 * 25.0)) < 0.5
    assert d["hypothesis"]["runner_up"] in ("none", "bias q")
    assert d["hypothesis"]["ambiguous"] is False and d["hypothesis"]["plausible"] == ["lock elevator"]
    assert d["hypothesis"]["log_likelihood_ratio"] > d["hypothesis"]["ambiguity_margin"]
