"""Which build ran is never silent: the interpreted fallback without a compiler or after a
failed compile, the LPPLS kernels' build, designs and command groups that do not import."""
import json

import casadi as ca
import pytest

from toolbox import codegen


@pytest.fixture
def fresh_builds(monkeypatch):
    monkeypatch.setattr(codegen, "_BUILDS", {})
    monkeypatch.setattr(codegen, "_SAID", set())
    monkeypatch.setattr(codegen, "LAST_ERROR", {})


def _fun(name):
    x = ca.SX.sym("x")
    return ca.Function(name, [x], [2 * x])


def test_no_compiler_is_said_once_and_recorded(fresh_builds, monkeypatch, capsys):
    from toolbox.cli import emit_json

    monkeypatch.setattr(codegen, "compiler", lambda: None)
    f = codegen.compile_function(_fun("fc_test_a"))
    g = codegen.compile_function(_fun("fc_test_b"))
    assert float(f(3.0)) == 6.0 and float(g(1.0)) == 2.0
    assert codegen.compile_step_loop([], "fc_test_loop") is None
    err = capsys.readouterr().err
    assert err.count("no C compiler found") == 1            # once, not per function
    b = codegen.builds()
    assert b["fc_test_a"].startswith("interpreted: no C compiler") and "fc_test_loop" in b
    emit_json({"x": 1})                                      # the JSON says it too
    d = json.loads(capsys.readouterr().out)
    assert d["x"] == 1 and d["build"]["fc_test_b"].startswith("interpreted: no C compiler")


def test_a_failed_compile_is_recorded_with_its_reason(fresh_builds, monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("FAULTCAST_CACHE", str(tmp_path))
    monkeypatch.setattr(codegen, "compiler", lambda: "/bin/false")
    with pytest.warns(UserWarning, match="compiling fc_test_c failed"):
        f = codegen.compile_function(_fun("fc_test_c"))
    assert float(f(2.0)) == 4.0
    assert codegen.builds()["fc_test_c"].startswith("interpreted: compiling it failed")
    assert "fc_test_c runs interpreted" in capsys.readouterr().err


@pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler")
def test_compiled_build_is_recorded_and_reaches_the_json(fresh_builds, capsys):
    from toolbox.cli import emit_json

    f = codegen.compile_function(_fun("fc_test_d"))
    assert isinstance(f, ca.Function) and float(f(2.0)) == 4.0
    assert codegen.builds() == {"fc_test_d": "compiled"}
    emit_json({"x": 1})
    out, err = capsys.readouterr()
    assert json.loads(out) == {"x": 1}               # every part compiled: output unchanged
    assert err == ""                                 # only a fallback is said


def test_a_failed_vector_build_of_the_lppls_kernels_is_said(fresh_builds, monkeypatch, capsys):
    from toolbox.markets.lppl import native

    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    scalar = native._compiled("scalar")
    assert scalar is not None                        # a compiler exists: the kernels build
    if not scalar.fc_lppl_cpu_avx2():
        pytest.skip("no AVX2/FMA: the scalar build is the right one here")
    monkeypatch.setattr(native, "_builds", {"scalar": scalar, "simd": None})
    monkeypatch.setattr(native, "_tried", False)
    monkeypatch.setattr(native, "_lib", None)
    codegen.LAST_ERROR["fc_lppl_simd"] = "cannot find -lmvec"
    monkeypatch.delenv("FAULTCAST_LPPL_SIMD", raising=False)
    assert native.build() == "scalar"
    err = capsys.readouterr().err
    assert "LPPLS kernels runs scalar" in err and "vector build" in err and "-lmvec" in err
    assert codegen.builds()["LPPLS kernels"].startswith("scalar: the vector build")


def test_a_design_that_does_not_import_is_said_not_dropped(monkeypatch, capsys):
    from toolbox.fdi.benchmark import runner

    monkeypatch.setitem(runner.DESIGNS, "ghost", "toolbox.fdi.no_such_module:Ghost")
    monkeypatch.setattr(runner, "_SAID_LEFT_OUT", set())
    names = runner.available_designs()
    assert "ghost" not in names and "thesis" in names
    err = capsys.readouterr().err
    assert "design 'ghost' is left out of the scoreboard" in err and "no_such_module" in err
    assert "ghost" in runner.left_out_designs()


def test_a_command_group_that_does_not_import_is_said(monkeypatch, capsys):
    from toolbox import cli

    monkeypatch.setattr(cli, "COMMAND_MODULES", cli.COMMAND_MODULES + ["toolbox.cli.no_such_group"])
    monkeypatch.setattr(cli, "_SAID_MISSING", set(), raising=False)
    cli.build_parser()
    err = capsys.readouterr().err
    assert "the commands of toolbox.cli.no_such_group are not available" in err
