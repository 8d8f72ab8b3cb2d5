"""The compiled LPPLS kernels against the numpy path they replace (same sums to rounding)."""
import numpy as np
import pytest

from toolbox.errors import FitError, InputError
from toolbox.markets.data import load_index
from toolbox.markets.lppl import decimal_year, native
from toolbox.markets.lppl.engine import EngineOptions, fit_end_dates, screen_end_date
from toolbox.markets.lppl.newton import _moments, newton_polish, profile_value

LENGTHS = list(range(300, 99, -25))


@pytest.fixture(scope="module")
def djia():
    if not native.use_native("auto"):
        pytest.skip("no working C compiler: the compiled kernels are not built")
    s = load_index("djia")
    return s, decimal_year(s.index), s.to_numpy()


@pytest.mark.parametrize("end", [900, 17_000, 33_000])
def test_screen_equals_the_numpy_screen(djia, end):
    s, t, p = djia
    y = np.log(p)
    a, ax_a = screen_end_date(t[:end + 1], y[:end + 1], LENGTHS, EngineOptions.preset("legacy", kernel="numpy"))
    b, ax_b = screen_end_date(t[:end + 1], y[:end + 1], LENGTHS, EngineOptions.preset("legacy", kernel="c"))
    for u, v in zip(ax_a, ax_b):
        np.testing.assert_array_equal(u, v)
    fin = np.isfinite(a)
    np.testing.assert_array_equal(np.isfinite(b), fin)  # the same cells in each window's box
    assert fin.sum() > 0.5 * fin.size
    np.testing.assert_allclose(b[fin], a[fin], rtol=1e-9, atol=1e-12 * np.abs(a[fin]).max())


def _problems(djia, n=7, seed=5):
    """Padded problems of different lengths (weight 0 on the padding), starts in the box."""
    s, t, p = djia
    rng = np.random.default_rng(seed)
    N = 320
    S, Y, W = np.empty((n, N)), np.zeros((n, N)), np.zeros((n, N))
    for i in range(n):
        L = int(rng.integers(100, N + 1))
        e = int(rng.integers(L, t.size))
        tw, yw = t[e - L:e], np.log(p[e - L:e])
        span = tw[-1] - tw[0]
        S[i, :L] = (tw - tw[-1]) / span
        S[i, L:] = S[i, 0]
        Y[i, :L] = yw - yw.mean()
        W[i, :L] = 1.0
    X = np.column_stack([rng.uniform(0.01, 0.2, n), rng.uniform(0.1, 0.9, n), rng.uniform(6, 13, n)])
    return X, S, Y, W


def test_moments_and_value_equal_numpy(djia):
    X, S, Y, W = _problems(djia)
    np.testing.assert_allclose(_moments(X, S, Y, W, native=True), _moments(X, S, Y, W), rtol=1e-11, atol=1e-11)
    rows = np.array([3, 0, 3, 6])  # problems on chosen data rows (repeats allowed)
    np.testing.assert_allclose(_moments(X[:4], S, Y, W, rows, native=True), _moments(X[:4], S, Y, W, rows),
                               rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(profile_value(X, S, Y, W, native=True), profile_value(X, S, Y, W), rtol=1e-11)


def test_newton_polish_same_optimum(djia):
    X, S, Y, W = _problems(djia, n=10, seed=8)
    lb = np.tile([1e-3, 0.1, 6.0], (10, 1))
    ub = np.tile([0.2, 0.9, 13.0], (10, 1))
    a = newton_polish(X, lb, ub, S, Y, W)
    b = newton_polish(X, lb, ub, S, Y, W, native=True)
    np.testing.assert_array_equal(a.converged, b.converged)
    np.testing.assert_allclose(b.sse, a.sse, rtol=1e-9)
    np.testing.assert_allclose(b.x, a.x, rtol=1e-5, atol=1e-7)


def test_engine_rows_equal_across_kernels(djia):
    s, t, p = djia
    ends = [5_000, 5_001, 25_000]
    lengths = list(range(250, 124, -25))
    a = fit_end_dates(s.index, p, t, ends, lengths, EngineOptions(kernel="numpy"))
    b = fit_end_dates(s.index, p, t, ends, lengths, EngineOptions(kernel="c"))
    assert [(r["end"], r["n_obs"]) for r in a] == [(r["end"], r["n_obs"]) for r in b]
    np.testing.assert_allclose([r["sse"] for r in b], [r["sse"] for r in a], rtol=1e-9)
    assert [r["qualified"] for r in a] == [r["qualified"] for r in b]


def test_kernel_choice_errors(monkeypatch):
    with pytest.raises(InputError, match="kernel must be one of"):
        EngineOptions(kernel="fortran").check()
    monkeypatch.setattr(native, "_tried", True)
    monkeypatch.setattr(native, "_lib", None)
    with pytest.raises(FitError, match="not available"):
        native.use_native("c")
    assert native.use_native("auto") is False  # falls back to numpy
    assert native.use_native("numpy") is False


def test_scalar_and_vector_builds_agree(djia):
    s, t, p = djia
    y = np.log(p)
    X, S, Y, W = _problems(djia, seed=12)
    out = {}
    for which in ("scalar", "simd"):
        try:
            with native.forced_build(which):
                assert native.build() == which
                sse, _ = screen_end_date(t[:20_001], y[:20_001], LENGTHS, EngineOptions.preset("legacy", kernel="c"))
                out[which] = (sse, _moments(X, S, Y, W, native=True))
        except FitError:
            assert which == "simd"  # a processor without AVX2/FMA or no libmvec: only the scalar build
    if len(out) == 2:
        fin = np.isfinite(out["scalar"][0])
        np.testing.assert_array_equal(np.isfinite(out["simd"][0]), fin)
        np.testing.assert_allclose(out["simd"][0][fin], out["scalar"][0][fin], rtol=1e-9,
                                   atol=1e-12 * np.abs(out["scalar"][0][fin]).max())
        np.testing.assert_allclose(out["simd"][1], out["scalar"][1], rtol=1e-11, atol=1e-11)
    with pytest.raises(FitError, match="build must be"):
        with native.forced_build("gpu"):
            pass
