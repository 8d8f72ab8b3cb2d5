"""The studies' conclusions follow their numbers: each sentence is generated from the
figures it states, so numbers that make a sentence false change it."""
import numpy as np
import pandas as pd

from studies.fdi_benchmark import budget_text
from studies.fdi_detection import first_sample_text, rate_relation


def _sb(rows):
    return pd.DataFrame(rows, columns=["design", "false_alarms_per_hour", "false_alarms",
                                       "detection_rate"]).set_index("design")


def test_budget_text_names_who_exceeds_the_budget_from_the_scores():
    bad = _sb([("thesis", 131.2, 4451, 0.0), ("monitor", 0.0, 0, 0.98)])
    t = budget_text(bad, 4450, 0.01)
    assert "monitor keeps to the budget" in t and "thesis exceeds it (thesis 131 per hour" in t
    assert "thesis alarms about once a run and detects under 5%" in t
    # baselines that keep to the budget: no design is said to alarm from the start
    good = _sb([("thesis", 0.005, 1, 0.9), ("monitor", 0.0, 0, 0.98)])
    t = budget_text(good, 4450, 0.01)
    assert "thesis, monitor keep to the budget" in t
    assert "exceed" not in t and "once a run" not in t
    # over budget but detecting: over budget, not "stuck in alarm"
    t = budget_text(_sb([("kalman", 5.0, 200, 0.8)]), 4450, 0.01)
    assert "kalman exceeds it" in t and "once a run" not in t


def test_rate_relation_follows_the_ratio():
    assert rate_relation(500.0, 10.0) == "far above"
    assert rate_relation(30.0, 10.0) == "above"
    assert rate_relation(12.0, 10.0) == "near"
    assert rate_relation(3.0, 10.0) == "below"
    assert rate_relation(0.5, 10.0) == "far below"
    assert rate_relation(np.nan, 10.0) == "beside"


def test_first_sample_text_names_the_codes_that_took_longer():
    df = pd.DataFrame({"fault_code": ["F1", "F1", "F2", "F3"], "detected": [True, True, True, True],
                       "delay_s": [0.1, 0.0, 0.1, 0.1]})
    assert first_sample_text(df, 0.1).startswith("Every code was detected at the first sample")
    late = df.assign(delay_s=[0.1, 0.3, 0.1, 0.1], detected=[True, True, True, False])
    t = first_sample_text(late, 0.1)
    assert "Every code" not in t and "F1 (up to 0.3 s)" in t and "Never detected: F3" in t
