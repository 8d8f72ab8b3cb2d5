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


#: cases the ranking still gets wrong, kept visible: a spare lock of a third surface near
#: trim costs about what it saves against the true aileron+rudder pair (the ranking has no
#: marginal-likelihood penalty yet), and with noise alone as input a 37 % loss of elevator
#: effectiveness and a lock at 0.37 x trim fit equally well (costs 47.57 and 47.73)
_KNOWN_WRONG = {1: "a spare third lock is not penalised against the aileron+rudder pair",
                2: "loss of effectiveness and a lock near trim are not told apart without excitation"}


@pytest.mark.slow
@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.xfail(reason=_KNOWN_WRONG[c], strict=True))
                                  if c in _KNOWN_WRONG else c for c in range(4)])
def test_every_default_hypothesis_ranked_on_unseen_faults(plant, case):
    """The whole default set: locks of one and two surfaces, a loss of elevator
    effectiveness and a pitch-rate sensor bias, sizes and signs drawn at test time."""
    rng = np.random.default_rng([20261216, case])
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
    Y = plant.measurements([rng], [faults])[0]
    if case == 3:
        Y = Y.copy()
        Y[plant.time_s >= onset - 1e-9, 4] += values[0]
    bank = HypothesisBank(plant)
    res = bank.fit(Y, _alarm(bank, Y))
    assert res.best.hypothesis.name == truth, res.to_pandas().head(3)
    tol = 0.05 if truth.startswith("loe") else 0.5
    assert np.all(np.abs(np.array(res.best.params) - values) < tol)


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
