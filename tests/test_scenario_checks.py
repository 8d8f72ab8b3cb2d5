"""Scenario files: what would silently never happen or silently override is refused,
naming the key."""
import pytest

from toolbox.cli import main
from toolbox.errors import InputError
from toolbox.flight.scenario import parse_scenario

try:
    import tomllib
except ImportError:  # pragma: no cover
    import tomli as tomllib

HEAD = "duration_s = 10\n[flight]\nvt_fps = 500\nalt_ft = 15000\n"


def _parse(text):
    return parse_scenario(tomllib.loads(HEAD + text), "t")


@pytest.mark.parametrize("text, key, words", [
    ("[[fault.actuator]]\nkind = 'jam'\nsurfaces = ['elevator']\nonset_s = 12\n",
     "fault.actuator[0].onset_s", "12 s is not before the end of the 10 s run"),
    ("[[fault.actuator]]\nkind = 'jam'\nsurfaces = ['elevator']\nonset_s = 10\n",
     "fault.actuator[0].onset_s", "not before the end"),
    ("[[fault.sensor]]\nkind = 'bias'\nsignal = 'alpha'\nonset_s = 30\n",
     "fault.sensor[0].onset_s", "not before the end"),
    ("[[manoeuvre]]\nkind = 'doublet'\ncommand = 'nz_g'\namplitude = 0.5\nstart_s = 11\n",
     "manoeuvre[0].start_s", "not before the end"),
    ("[[fault.actuator]]\nkind = 'jam'\nsurfaces = ['elevator', 'elevator']\n",
     "fault.actuator[0].surfaces", "elevator listed twice"),
    ("[[fault.actuator]]\nkind = 'jam'\nsurfaces = ['elevator']\nonset_s = 2\n"
     "[[fault.actuator]]\nkind = 'loe'\nsurfaces = ['aileron', 'elevator']\nonset_s = 6\n",
     "fault.actuator[1].surfaces", "elevator already fails in fault.actuator[0]"),
])
def test_refused_with_the_key(text, key, words):
    with pytest.raises(InputError) as exc:
        _parse(text)
    msg = str(exc.value)
    assert msg.startswith(f"scenario key {key}:") and words in msg


def test_failures_on_different_surfaces_and_in_time_are_accepted():
    cfg, _ = _parse("[[fault.actuator]]\nkind = 'jam'\nsurfaces = ['elevator']\nonset_s = 2\n"
                    "[[fault.actuator]]\nkind = 'loe'\nsurfaces = ['aileron', 'rudder']\n"
                    "onset_s = 9.5\n")
    assert [f.surfaces for f in cfg.actuator_failures] == [("elevator",), ("aileron", "rudder")]


def test_the_cli_refuses_with_one_line(tmp_path, capsys):
    p = tmp_path / "late.toml"
    p.write_text(HEAD + "[[fault.actuator]]\nkind = 'float'\nsurfaces = ['rudder']\nonset_s = 40\n")
    assert main(["fly", str(p), "--save", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert "fault.actuator[0].onset_s" in err and err.count("\n") == 1
    assert not (tmp_path / "o.csv").exists()
