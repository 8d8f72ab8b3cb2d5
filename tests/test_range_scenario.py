"""Range: scenarios (TOML, strict validation), the fly CLI, turbulence, batches."""
import json

import numpy as np
import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.errors import InputError
from toolbox.flight.range import RangeConfig, fly, simulate_scenario_batch
from toolbox.flight.scenario import load_scenario, parse_scenario, shipped_scenarios
from toolbox.flight.turbulence import Turbulence, dryden_parameters

GOOD = """
name = "test"
duration_s = 3
[flight]
vt_fps = 500
alt_ft = 15000
[turbulence]
severity = "light"
[[manoeuvre]]
kind = "doublet"
command = "nz_g"
amplitude = 0.5
start_s = 0.5
width_s = 0.5
[[fault.actuator]]
kind = "jam"
surfaces = ["elevator"]
onset_s = 1.0
[[fault.sensor]]
kind = "bias"
signal = "alpha"
size = 1.0
onset_s = 1.0
"""


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_shipped_scenarios_parse():
    files = shipped_scenarios()
    assert len(files) >= 5
    for f in files:
        cfg, seed = load_scenario(str(f))
        assert cfg.duration_s > 0 and seed >= 0


@pytest.mark.parametrize("bad, key", [
    ("[flight]\nvt_fps = 500\nspeed = 3\n", "flight.speed"),
    ("bogus = 1\n", "bogus"),
    ("[flight]\nvt_fps = 'fast'\n", "flight.vt_fps"),
    ("duration_s = -5\n", "duration_s"),
    ("[turbulence]\nseverity = 'extreme'\n", "turbulence"),
    ("[[fault.actuator]]\nkind = 'jam'\nsurfaces = ['canard']\n", "fault.actuator[0]"),
    ("[[fault.actuator]]\nkind = 'melt'\nsurfaces = ['rudder']\n", "fault.actuator[0]"),
    ("[[fault.sensor]]\nkind = 'bias'\nsignal = 'gps'\n", "fault.sensor[0]"),
    ("[[manoeuvre]]\nkind = 'doublet'\ncommand = 'nz_g'\namplitude = 40\n", "manoeuvre[0]"),
    ("[sensors.alpha]\ndelay_s = 0.5\n", "sensors.alpha"),
    ("[sensors.alpha]\nrate_hz = 30\n", "sensors"),
    ("[aircraft]\naero = 'midfi'\n", "(top level)"),
    ("[aircraft.uncertainty]\nmass_scale = 2.0\n", "aircraft.uncertainty.mass_scale"),
    ("[fcs]\nalt_hold = 1\n", "fcs.alt_hold"),
    ("[wind]\nspeed_kt = 500\n", "wind"),
])
def test_bad_scenarios_name_the_key_one_line_exit_2(tmp_path, capsys, bad, key):
    path = _write(tmp_path, bad)
    with pytest.raises(InputError, match=key.replace("[", r"\[").replace("]", r"\]")
                       .replace("(", r"\(").replace(")", r"\)")):
        load_scenario(path)
    rc = main(["fly", path, "--save", str(tmp_path / "o.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and key in err


def test_not_toml_and_missing_file(tmp_path, capsys):
    assert main(["fly", _write(tmp_path, "[[[ nope"), "--save", str(tmp_path / "o.csv")]) == 2
    assert main(["fly", str(tmp_path / "none.toml"), "--save", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "TOML" in err[0] and "no such file" in err[1]


def test_fly_writes_every_signal_and_a_plot(tmp_path, capsys):
    path = _write(tmp_path, GOOD)
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    assert main(["fly", path, "--save", str(out), "--plot", str(png), "--seed", "4",
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["seed"] == 4 and summary["steps"] == 300
    df = pd.read_csv(out, index_col=0)
    # the flight log's columns first, then every other signal prefixed range_
    for col in ("alt_ft", "alpha_deg", "elevator_cmd_deg", "elevator_deg", "throttle"):
        assert col in df.columns
    for col in ("alt_ft", "alpha_deg", "elevator_pos_deg", "cmd_elevator_deg",
                "meas_alpha_deg", "pilot_nz_g", "mode_alt_hold", "fault_elevator",
                "fault_meas_alpha", "air_w_fps", "thrust_lbf"):
        assert "range_" + col in df.columns
    assert (df.range_fault_elevator.loc[1.0:].eq(1).all()
            and df.range_fault_meas_alpha.loc[1.0:].eq(1).all())
    assert png.stat().st_size > 10000


def test_a_run_leaving_the_data_is_one_line_exit_2(tmp_path, capsys):
    text = ("duration_s = 30\n[[fault.actuator]]\nkind = 'float'\nsurfaces = ['elevator']\n"
            "onset_s = 1\n")
    rc = main(["fly", _write(tmp_path, text), "--save", str(tmp_path / "o.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "alpha" in err and "t = " in err


def test_same_seed_same_run_and_the_batch_matches_single_runs():
    cfg, _ = parse_scenario(__import__("tomllib").loads(GOOD))
    a, b = fly(cfg, 9).to_pandas(), fly(cfg, 9).to_pandas()
    pd.testing.assert_frame_equal(a, b)
    assert not np.allclose(fly(cfg, 10).to_pandas().meas_q_dps, a.meas_q_dps)
    meas, truth = simulate_scenario_batch(cfg, seed=9, runs=3, block=2)
    meas1, _ = simulate_scenario_batch(cfg, seed=9, runs=3, block=1)
    assert np.array_equal(meas, meas1)          # the blocking does not matter
    single = fly(cfg, 9, index=2).record[:, 22:38]
    assert np.allclose(meas[2], single, atol=1e-9)
    assert meas.shape == (3, 300, 16) and truth["commands"].shape == (3, 300, 4)
    assert truth["actuator_flags"][150:, 0].min() == 1


@pytest.mark.slow
def test_batch_independent_of_workers():
    cfg, _ = parse_scenario(__import__("tomllib").loads(GOOD))
    m1, _ = simulate_scenario_batch(cfg, seed=2, runs=4, block=2, workers=1)
    m2, _ = simulate_scenario_batch(cfg, seed=2, runs=4, block=2, workers=2)
    assert np.array_equal(m1, m2)


def test_dryden_intensity_scale_and_statistics():
    sig, L = dryden_parameters(15000.0, "moderate")
    assert np.allclose(L, 1750.0) and np.allclose(sig, 8.0)
    sig, L = dryden_parameters(500.0, "moderate")
    f = 0.177 + 0.000823 * 500
    assert L[2] == 500.0 and L[0] == pytest.approx(500 / f ** 1.2)
    assert sig[2] == pytest.approx(0.1 * 30 * 1.6878, rel=1e-3)
    assert sig[0] == pytest.approx(sig[2] / f ** 0.4)
    g = Turbulence("severe").sequence(200000, 0.01, 500.0, 15000.0, np.random.default_rng(1))
    assert np.allclose(g.std(axis=0), 22.1, rtol=0.1)
    g2 = Turbulence("severe").sequence(200, 0.01, 500.0, 15000.0, np.random.default_rng(1))
    g3 = Turbulence("severe").sequence(200, 0.01, 500.0, 15000.0, np.random.default_rng(1))
    assert np.array_equal(g2, g3)
    assert not Turbulence("none").sequence(50, 0.01, 500.0, 15000.0,
                                          np.random.default_rng(1)).any()
    # the u-gust correlation time is L/V
    u = g[:, 0] - g[:, 0].mean()
    lag = int(round(1750.0 / 500.0 / 0.01))
    rho = np.dot(u[:-lag], u[lag:]) / np.dot(u, u)
    assert rho == pytest.approx(np.exp(-1), abs=0.08)


def test_config_validation():
    with pytest.raises(InputError, match="dt_s"):
        RangeConfig(dt_s=0.5)
    with pytest.raises(InputError, match="modes"):
        RangeConfig(modes=(1, 1, 1))


def test_the_documented_format_parses():
    from pathlib import Path
    import tomllib

    text = (Path(__file__).resolve().parents[1] / "scenarios" / "README.md").read_text()
    block = text.split("```toml", 1)[1].split("```", 1)[0]
    cfg, seed = parse_scenario(tomllib.loads(block))
    assert seed == 3 and cfg.actuator_failures[0].surfaces == ("elevator",)
    assert cfg.sensors.spec("alpha").noise_sd == 0.2 and cfg.turbulence.severity == "moderate"


def test_delay_beyond_the_delay_line_names_sensors(tmp_path):
    text = "dt_s = 0.005\n[sensors.alt]\ndelay_s = 0.05\nrate_hz = 20\n"
    with pytest.raises(InputError, match="scenario key sensors"):
        load_scenario(_write(tmp_path, text))


from hypothesis import given, settings, strategies as st  # noqa: E402

_KEYS = ["name", "duration_s", "dt_s", "seed", "aircraft", "flight", "fcs", "manoeuvre",
         "turbulence", "wind", "sensors", "fault", "kind", "surfaces", "signal", "vt_fps",
         "alt_ft", "severity", "amplitude", "onset_s", "alpha", "actuator", "sensor", "x"]
_VALUES = st.recursive(
    st.one_of(st.integers(-10 ** 6, 10 ** 6), st.floats(allow_nan=True), st.booleans(),
              st.sampled_from(["jam", "elevator", "moderate", "alpha", "hifi", "", "nz_g"])),
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.sampled_from(_KEYS), inner, max_size=4)),
    max_leaves=12)


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(st.sampled_from(_KEYS), _VALUES, max_size=5))
def test_any_malformed_scenario_is_an_input_error(data):
    try:
        parse_scenario(data)
    except InputError as exc:      # never another exception, always naming the key
        assert str(exc).startswith("scenario key ")


def test_fly_many_runs_writes_one_row_per_run(tmp_path, capsys):
    out = tmp_path / "batch.csv"
    assert main(["fly", _write(tmp_path, GOOD), "--save", str(out), "--runs", "3",
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    df = pd.read_csv(out, index_col=0)
    assert len(df) == 3 and summary["runs"] == 3
    assert df.mass_scale.nunique() == 3                  # each run its own aircraft
    assert summary["worst_alt_error_ft"] == pytest.approx(df.max_alt_error_ft.max())
    assert main(["fly", _write(tmp_path, GOOD), "--save", str(out), "--runs", "0"]) == 2


def test_select_measurements_for_fdi():
    from toolbox.flight.range import select_measurements

    cfg, _ = parse_scenario(__import__("tomllib").loads(GOOD))
    meas, truth = simulate_scenario_batch(cfg, seed=1, runs=1)
    y = select_measurements(meas, ("theta", "q"), every=10)
    assert y.shape == (1, 30, 2)
    assert y[0, 0, 0] == pytest.approx(np.degrees(meas[0, 9, 4]))
    with pytest.raises(InputError, match="gps"):
        select_measurements(meas, ("gps",))
