import numpy as np

from toolbox.flight.envelope import trim_envelope


def test_envelope_sweep_marks_untrimmable_points():
    df = trim_envelope([150.0, 500.0], [0.0, 30000.0], progress=False)
    assert len(df) == 4
    bad = df[~df["trimmed"]]
    assert set(zip(bad["vt_fps"], bad["alt_ft"])) == {(150.0, 30000.0)}
    assert "alpha" in bad["reason"].iloc[0]
    good = df[df["trimmed"]]
    assert (good["xdot_norm"] < 1e-8).all()
    assert np.isfinite(good["dr_wn_rad_s"]).all() and np.isfinite(good["ph_zeta"]).all()
    # faster flight trims at smaller angle of attack
    sl = good[good["alt_ft"] == 0.0].set_index("vt_fps")
    assert sl.loc[500.0, "alpha_deg"] < sl.loc[150.0, "alpha_deg"]
