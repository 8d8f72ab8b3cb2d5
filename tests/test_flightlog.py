"""Flight logs: the format's checks (one line naming the column or row), resampling,
units, and the round trip through ``faultcast fly``."""
import numpy as np
import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.errors import DataError
from toolbox.flightlog.convert import (log_commands, log_measurements, throttle_to_thrust,
                                       thrust_to_throttle)
from toolbox.flightlog.format import read_log, read_logs, write_log


def _frame(n=200, dt=0.01, **extra):
    t = np.arange(n) * dt
    d = {"time_s": t, "p_dps": 0.1 * np.sin(t), "q_dps": 0.0 * t, "r_dps": 0.0 * t,
         "phi_deg": 0 * t, "theta_deg": 4.0 + 0 * t, "psi_deg": 0 * t, "alpha_deg": 4.0 + 0 * t,
         "beta_deg": 0 * t, "vt_fps": 500 + 0 * t, "alt_ft": 15000 + 0 * t,
         "nx_g": 0 * t, "ny_g": 0 * t, "nz_g": 1 + 0 * t, "throttle": 0.3 + 0 * t,
         "elevator_cmd_deg": -2 + 0 * t, "aileron_cmd_deg": 0 * t, "rudder_cmd_deg": 0 * t}
    d.update(extra)
    return pd.DataFrame(d)


def _csv(tmp_path, frame, name="log.csv"):
    p = tmp_path / name
    frame.to_csv(p, index=False)
    return p


def test_a_good_log_reads_in_model_units(tmp_path):
    log = read_log(_csv(tmp_path, _frame()))
    assert log.steps == 200 and log.dt_s == 0.01 and log.label is None and not log.notes
    m = log_measurements(log)
    assert m.shape == (200, 16)
    assert np.allclose(m[:, 6], np.radians(4.0))          # alpha in rad
    assert np.allclose(m[:, 8], 500.0) and np.allclose(m[:, 12], 1.0)
    assert np.isnan(m[:, 13:]).all()                       # no positions logged: NaN
    c = log_commands(log, 500.0, 15000.0)
    assert np.allclose(c[:, 1], -2.0)
    assert np.allclose(c[:, 0], throttle_to_thrust(0.3, 500.0, 15000.0))


def test_parquet_and_dataframe_read_the_same(tmp_path):
    f = _frame()
    write_log(f, str(tmp_path / "a.parquet"))
    a = read_log(tmp_path / "a.parquet")
    b = read_log(f)
    assert np.array_equal(log_measurements(a), log_measurements(b), equal_nan=True)


@pytest.mark.parametrize("extra", [
    {},
    {"fault_onset_s": 1.0, "fault_kind": "jam", "fault_target": "elevator",
     "fault_size": 2.0, "fault_value": -0.5, "range_mode": "hold"},
    {"fault_onset_s": np.nan, "fault_kind": np.nan, "fault_target": np.nan},
    {"elevator_deg": 0.1, "note": "x y"},
])
def test_a_plain_csv_reads_as_pandas_reads_it(tmp_path, extra):
    """A plain CSV is read without pandas (the command line's start-up): the same log,
    to the bit, as pandas' reading of the same file, labels included; a file that is not
    plain (here a blank cell) is read, and refused, the pandas way."""
    import hashlib
    import io

    import toolbox.flightlog.format as fmt

    rng = np.random.default_rng(2)
    f = _frame(p_dps=rng.normal(size=200) * 1e-7, q_dps=rng.normal(size=200) * 3.3, **extra)
    p = _csv(tmp_path, f)
    data = p.read_bytes()
    fp = hashlib.sha256(data).hexdigest()
    plain = fmt._plain_csv(data, str(p), fp)
    ref = fmt._from_frame(pd.read_csv(io.BytesIO(data), skipinitialspace=True,
                                      low_memory=False, index_col=False), str(p), True, fp)
    assert plain is not None
    assert plain.signals.keys() == ref.signals.keys()
    assert all(np.array_equal(plain.signals[k], ref.signals[k]) for k in ref.signals)
    assert np.array_equal(plain.time_s, ref.time_s) and plain.dt_s == ref.dt_s
    assert (plain.label, plain.extras, plain.notes, plain.fingerprint) == (
        ref.label, ref.extras, ref.notes, ref.fingerprint)
    text = data.decode().splitlines()
    cells = text[5].split(",")
    cells[1] = ""
    text[5] = ",".join(cells)
    (tmp_path / "blank.csv").write_text("\n".join(text) + "\n")
    assert fmt._plain_csv((tmp_path / "blank.csv").read_bytes(), "b", "") is None
    with pytest.raises(DataError, match="line 6: p_dps is not a finite number"):
        read_log(tmp_path / "blank.csv")


def test_throttle_and_thrust_are_inverse():
    th = np.linspace(0.0, 1.0, 41)
    T = throttle_to_thrust(th, 500.0, 15000.0)
    assert np.all(np.diff(T) > 0)
    back, clipped = thrust_to_throttle(T, 500.0, 15000.0)
    assert clipped == 0 and np.allclose(back, th, atol=1e-9)


@pytest.mark.parametrize("rename,needle", [
    ({"alpha_deg": "alpha"}, "alpha is logged as alpha_deg"),          # unit not in the name
    ({"alpha_deg": "alpha_rad"}, "'alpha_rad'"),                     # a unit the format lacks
    ({"vt_fps": "vt_kt"}, "vt is logged as vt_fps"),
    ({"p_dps": "P_DPS"}, "misnamed; the format's name is p_dps"),
    ({"elevator_cmd_deg": "elevator_command"}, "'elevator_command'"),
    ({"time_s": "time_ms"}, "time is logged as time_s"),
])
def test_misnamed_columns_are_refused(tmp_path, rename, needle):
    with pytest.raises(DataError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        read_log(_csv(tmp_path, _frame().rename(columns=rename)))


def test_extra_columns_are_kept_aside(tmp_path):
    log = read_log(_csv(tmp_path, _frame(range_alpha_deg=1.0, pilot="x")))
    assert log.extras == ("range_alpha_deg", "pilot")


def test_time_not_increasing_names_the_line(tmp_path):
    f = _frame()
    f.loc[50, "time_s"] = f.loc[49, "time_s"]
    with pytest.raises(DataError, match=r"line 52: time_s does not increase"):
        read_log(_csv(tmp_path, f))


def test_a_gap_over_a_tenth_of_a_second_is_refused(tmp_path):
    f = _frame()
    f.loc[100:, "time_s"] += 0.2
    with pytest.raises(DataError, match=r"line 102: a gap of 0.21 s"):
        read_log(_csv(tmp_path, f))


def test_non_uniform_sampling_is_resampled_with_a_note(tmp_path):
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.008, 0.012, 300))
    f = _frame(300)
    f["time_s"] = t
    f["p_dps"] = 2.0 * t
    log = read_log(_csv(tmp_path, f))
    assert log.notes and "resampled to 0.01 s" in log.notes[0]
    assert np.allclose(np.diff(log.time_s), log.dt_s)
    assert np.allclose(log.signals["p_dps"], 2.0 * (log.time_s + t[0]))   # linear: exact


@pytest.mark.parametrize("value,needle", [(np.nan, "empty"), (np.inf, "inf"),
                                          ("fast", "'fast'")])
def test_nan_inf_and_text_are_refused_naming_row_and_column(tmp_path, value, needle):
    f = _frame().astype({"q_dps": object})
    f.loc[7, "q_dps"] = value
    with pytest.raises(DataError, match=rf"line 9: q_dps is not a finite number \({needle}"):
        read_log(_csv(tmp_path, f))


def test_empty_file_and_header_only(tmp_path):
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(DataError, match="is empty"):
        read_log(tmp_path / "e.csv")
    (tmp_path / "h.csv").write_text(",".join(_frame().columns) + "\n")
    with pytest.raises(DataError, match="has no rows"):
        read_log(tmp_path / "h.csv")


def test_a_folder_without_logs_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(DataError, match="has no logs"):
        read_logs([tmp_path])
    _csv(tmp_path, _frame(), "b.csv")
    _csv(tmp_path, _frame(), "a.csv")
    assert [l.source.split("/")[-1] for l in read_logs([tmp_path])] == ["a.csv", "b.csv"]


def test_a_missing_column_is_named_first_in_format_order(tmp_path):
    log = read_log(_csv(tmp_path, _frame().drop(columns=["beta_deg", "q_dps"])))
    assert log.missing(("p_dps", "q_dps", "beta_deg")) == "q_dps"
    with pytest.raises(DataError, match="has no q_dps column"):
        log.require(("p_dps", "q_dps", "beta_deg"))


def test_labels_are_checked_and_constant(tmp_path):
    lab = dict(fault_onset_s=1.0, fault_kind="jam", fault_target="rudder")
    log = read_log(_csv(tmp_path, _frame(**lab)))
    assert log.label.label == "rudder:jam" and log.label.onset_s == 1.0
    free = read_log(_csv(tmp_path, _frame(fault_onset_s=np.nan, fault_kind="",
                                          fault_target="")))
    assert free.label is not None and not free.label.faulty
    f = _frame(**lab)
    f.loc[20, "fault_kind"] = "float"
    with pytest.raises(DataError, match="line 22: fault_kind changes"):
        read_log(_csv(tmp_path, f))
    with pytest.raises(DataError, match="not an actuator failure"):
        read_log(_csv(tmp_path, _frame(**dict(lab, fault_kind="bias"))))
    with pytest.raises(DataError, match="fault_target 'canard'"):
        read_log(_csv(tmp_path, _frame(**dict(lab, fault_target="canard"))))


def test_throttle_outside_zero_one_is_refused(tmp_path):
    f = _frame()
    f.loc[3, "throttle"] = 1.5
    with pytest.raises(DataError, match="line 5: throttle 1.5 is outside 0..1"):
        read_log(_csv(tmp_path, f))


def test_round_trip_through_fly(tmp_path):
    """``fly --out`` writes the log format; reading it gives the range's measurements
    and commands in model units."""
    from toolbox.flight.range import fly
    from toolbox.flight.scenario import load_scenario

    scen = tmp_path / "s.toml"
    scen.write_text('name = "t"\nduration_s = 3\nseed = 2\n[turbulence]\nseverity = "light"\n'
                    '[[fault.actuator]]\nkind = "jam"\nsurfaces = ["aileron"]\nonset_s = 1.5\n'
                    'offset_deg = 2.0\n')
    out = tmp_path / "run.csv"
    assert main(["fly", str(scen), "--save", str(out)]) == 0
    log = read_log(out)
    assert log.label.label == "aileron:jam" and log.label.onset_s == 1.5
    assert log.label.size == 2.0 and log.label.value is not None
    cfg, seed = load_scenario(str(scen))
    res = fly(cfg, seed)
    full = res.to_pandas()
    from toolbox.flight.control import MEAS_NAMES
    from toolbox.flight.sensors import TO_MODEL

    want = np.column_stack([full[c].to_numpy() for c in full.columns
                            if c.startswith("meas_")]) * np.array([TO_MODEL[n] for n in MEAS_NAMES])
    got = log_measurements(log)
    assert np.allclose(got, want, rtol=1e-8, atol=1e-9)
    cmd = log_commands(log, cfg.vt_fps, cfg.alt_ft)
    assert np.allclose(cmd, full[["cmd_thrust_lbf", "cmd_elevator_deg", "cmd_aileron_deg",
                                  "cmd_rudder_deg"]].to_numpy(), rtol=1e-8, atol=1e-6)
    # the throttle alone (no thrust_cmd_lbf) gives the thrust back where it is in range
    f = pd.read_csv(out)
    th_only = read_log(f.drop(columns=["thrust_cmd_lbf"]))
    c2 = log_commands(th_only, cfg.vt_fps, cfg.alt_ft)[:, 0]
    inside = (f["throttle"] > 0) & (f["throttle"] < 1)
    assert inside.any() and np.allclose(c2[inside], cmd[inside, 0], rtol=1e-6)
def test_bad_logs_end_with_exit_2_and_one_line(tmp_path, capsys):
    """Through the command line: the message is one line, nothing is written."""
    bad = _csv(tmp_path, _frame().rename(columns={"alpha_deg": "alpha_rad"}))
    out = tmp_path / "cal"
    assert main(["fdi", "calibrate", "--logs", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "alpha_rad" in err[0]
    assert not out.exists()


