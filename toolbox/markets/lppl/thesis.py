"""The source's three-step LPPL method (ch. 5): power law, FFT of its residual for
omega-hat, oscillation fit; and :func:`fit`, the dispatcher between the two methods."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Dict, Optional, Tuple

import casadi as ca
import numpy as np
import pandas as pd

from models import lppl as model
from toolbox.errors import FitError, InputError
from toolbox.markets.lppl.common import (DAYS_PER_YEAR, _IPOPT, Filters, _active, _fit_summary, _over_times,
                                        decimal_year, from_decimal_year, prepare_window)
from toolbox.markets.lppl.lppls import fit_lppls


# --------------------------------------------------------------------------- thesis method
@dataclass(frozen=True)
class ThesisOptions:
    """Options of the source's three-step method.

    Bounds: z and m in [0.1, 0.9] (the usual LPPL range; the source's STI fit sits on
    0.9 and 0.1, which suggests the same box, while its DJIA fit has z, m < 0), tc and
    tc' in ``(t2, t2 + tc_frac_max (t2 - t1)]``, omega in ``omega``, phi in
    [-2 pi, 2 pi]. The FFT rule is that of :func:`fft_omega` with ``fft_fs`` and
    ``fft_band``. Step 3 runs ``n_random`` starts with C and phi drawn from
    ``numpy.random.default_rng(seed)``; the best is kept.
    """
    z: Tuple[float, float] = (0.1, 0.9)
    m: Tuple[float, float] = (0.1, 0.9)
    omega: Tuple[float, float] = (1.0, 20.0)
    tc_frac_max: float = 1.0
    tc_gap_days: float = 1.0
    fft_fs: Optional[float] = 1000.0
    fft_band: float = 0.25
    n_random: int = 10
    seed: int = 0
    tol: float = 1e-10
    min_obs: int = 20

    def check(self) -> None:
        for name in ("z", "m", "omega"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise InputError(f"bounds for {name} must be finite with lower < upper, got {(lo, hi)}")
        if not self.tc_frac_max > 0 or not self.tc_gap_days > 0:
            raise InputError("tc_frac_max and tc_gap_days must be positive")
        if self.fft_fs is not None and not self.fft_fs > 0:
            raise InputError(f"fft_fs must be positive or None, got {self.fft_fs}")
        if not 0 < self.fft_band <= 0.5:
            raise InputError(f"fft_band must be in (0, 0.5], got {self.fft_band}")
        if int(self.n_random) < 1:
            raise InputError(f"n_random must be positive, got {self.n_random}")
        if int(self.seed) < 0:
            raise InputError(f"seed must be non-negative, got {self.seed}")


@dataclass(frozen=True)
class FftPeak:
    """The FFT step: amplitude spectrum of the residual and the chosen peak."""
    freq: np.ndarray
    amplitude: np.ndarray
    f_hat: float
    omega_hat: float
    nfft: int
    fs: float
    unit: str


def fft_omega(residual: np.ndarray, dt_years: float, fs: Optional[float] = 1000.0, band: float = 0.25) -> FftPeak:
    """omega-hat from the FFT of a residual (step 2 of the source's method).

    The rule: the residual (mean removed) is zero-padded to ``nfft``, the next power of
    two at or above its length, and its single-sided amplitude spectrum
    ``2 |FFT| / n`` is taken at ``f_k = k fs / nfft``, k = 0..nfft/2. The DC bin is
    skipped, and so is the high-frequency part: only bins with ``f <= band * fs``
    (a quarter of the sampling rate by default, i.e. half the band up to Nyquist) are
    searched, which drops the peak of day-to-day noise the source ignores. The
    low-frequency peak is the largest amplitude there; ``omega_hat = 2 pi f_hat``.

    ``fs`` is the sampling rate given to the FFT. The source's spectra (titled "Single-
    Sided Amplitude Spectrum of y(t)", axes in "Hz" up to ~400) follow the MATLAB
    example with ``Fs = 1000``: with n = 696 S&P closes, nfft = 1024 and the peak at
    bin 2 that gives f = 1.953 and omega = 12.27, the source's f-hat = 1.95,
    omega-hat = 12.246. That is our default; ``fs=None`` uses the physical rate,
    samples per year (``1 / dt_years``), so that f is in cycles per year.
    """
    r = np.asarray(residual, float)
    n = r.size
    if n < 8:
        raise FitError(f"the FFT step needs at least 8 residuals, got {n}")
    nfft = 1 << int(math.ceil(math.log2(n)))
    rate = float(fs) if fs is not None else 1.0 / dt_years
    Y = np.fft.rfft(r - r.mean(), nfft)
    amp = 2.0 * np.abs(Y) / n
    freq = np.arange(amp.size) * rate / nfft
    kmax = max(1, int(math.floor(band * nfft)))
    kmax = min(kmax, amp.size - 1)
    k = 1 + int(np.argmax(amp[1:kmax + 1]))
    f_hat = float(freq[k])
    return FftPeak(freq=freq, amplitude=amp, f_hat=f_hat, omega_hat=2 * math.pi * f_hat, nfft=nfft, fs=rate,
                   unit="Hz, source convention" if fs is not None else "cycles per year")


@lru_cache(maxsize=None)
def _power_solver(n: int) -> ca.Function:
    F = model.power_law_sse(n)
    x = ca.SX.sym("x", 4)  # A, B (price / scale), s_c, z
    p = ca.SX.sym("p", 3 * n)
    f = F(x[0], x[1], x[2], x[3], p[:n], p[n:2 * n], p[2 * n:])
    opts = dict(_IPOPT)
    opts.update({"ipopt.tol": 1e-10, "ipopt.max_iter": 500})
    return ca.nlpsol(f"power_law_nlp_{n}", "ipopt", {"x": x, "p": p, "f": f}, opts)


@lru_cache(maxsize=None)
def _osc_solver(n: int) -> ca.Function:
    F = model.oscillation_sse(n)
    x = ca.SX.sym("x", 5)  # C (scaled), s_c', m, omega, phi
    p = ca.SX.sym("p", 3 * n)
    f = F(x[0], x[1], x[2], x[3], x[4], p[:n], p[n:2 * n], p[2 * n:])
    opts = dict(_IPOPT)
    opts.update({"ipopt.tol": 1e-10, "ipopt.max_iter": 500})
    return ca.nlpsol(f"oscillation_nlp_{n}", "ipopt", {"x": x, "p": p, "f": f}, opts)


@dataclass(frozen=True)
class ThesisFit:
    """Result of the source's three-step method (prices; times in decimal years).

    Power law (5.2): ``A, B, tc_power, z``; FFT: ``f_hat, omega_fft``; oscillation
    (5.3): ``C, tc, m, omega, phi`` where ``tc`` is the forecast tc'. ``C1 = C cos phi``
    and ``C2 = -C sin phi`` restate the oscillation in the lppls form. ``sse`` and
    ``rmse`` are of the combined fit p1 + p2 against prices.
    """
    method: str
    start: pd.Timestamp
    end: pd.Timestamp
    A: float
    B: float
    tc_power: float
    z: float
    sse_power: float
    f_hat: float
    omega_fft: float
    C: float
    tc: float
    m: float
    omega: float
    phi: float
    sse_oscillation: float
    sse: float
    rmse: float
    n_obs: int
    active_bounds: Tuple[str, ...]
    qualified: bool
    filters: Dict[str, float]
    seconds: float
    dates: pd.DatetimeIndex = field(repr=False)
    price: np.ndarray = field(repr=False)
    spectrum: FftPeak = field(repr=False)

    @property
    def tc_date(self) -> pd.Timestamp:
        return from_decimal_year(self.tc)

    @property
    def tc_power_date(self) -> pd.Timestamp:
        return from_decimal_year(self.tc_power)

    @property
    def C1(self) -> float:
        return self.C * math.cos(self.phi)

    @property
    def C2(self) -> float:
        return -self.C * math.sin(self.phi)

    def power_law_fit(self) -> np.ndarray:
        t = decimal_year(self.dates)
        return np.array(_over_times("power_law", t.size)(t[None, :], self.A, self.B, self.tc_power,
                                                         self.z)).ravel()

    def oscillation_fit(self) -> np.ndarray:
        t = decimal_year(self.dates)
        return np.array(_over_times("oscillation", t.size)(t[None, :], self.C, self.tc, self.m,
                                                           self.omega, self.phi)).ravel()

    def summary(self) -> Dict[str, object]:
        return {
            **_fit_summary(self),
            "C": self.C, "phi": self.phi,
            "power_law": {"A": self.A, "B": self.B, "tc": self.tc_power,
                          "tc_date": str(self.tc_power_date.date()), "z": self.z, "sse": self.sse_power},
            "omega_fft": self.omega_fft,
        }

    def to_pandas(self) -> pd.Series:
        d = {k: v for k, v in self.summary().items() if k != "power_law"}
        d.update({"tc_power": self.tc_power, "tc_power_date": str(self.tc_power_date.date()), "z": self.z,
                  "sse_power": self.sse_power, "f_hat": self.f_hat, "sse_oscillation": self.sse_oscillation,
                  "start": str(self.start.date()), "end": str(self.end.date())})
        d["active_bounds"] = ",".join(self.active_bounds)
        return pd.Series(d, name="thesis")

    def plot(self, axes=None):
        """Four panels: price with the fits, power-law residual, its spectrum, the
        oscillation fit to the residual."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if axes is None:
            _, axes = plt.subplots(2, 2, figsize=(11, 7))
        a = np.asarray(axes).ravel()
        t = decimal_year(self.dates)
        p1 = self.power_law_fit()
        p2 = self.oscillation_fit()
        a[0].plot(t, self.price, lw=0.8, label="close")
        a[0].plot(t, p1, label="power law (5.2)")
        a[0].plot(t, p1 + p2, label="power law + oscillation")
        a[0].set_xlabel("time (decimal year)")
        a[0].set_ylabel("index level (points)")
        a[0].legend(fontsize=8)
        a[1].plot(t, self.price - p1, lw=0.8)
        a[1].set_xlabel("time (decimal year)")
        a[1].set_ylabel("residual (points)")
        a[1].set_title("power-law residual (5.4)")
        sp = self.spectrum
        kmax = min(sp.freq.size, 64)
        a[2].plot(sp.freq[:kmax], sp.amplitude[:kmax], ".-")
        a[2].axvline(self.f_hat, color="r", ls="--", lw=1, label=f"f-hat = {self.f_hat:.3g}")
        a[2].set_xlabel(f"frequency ({sp.unit})")
        a[2].set_ylabel("amplitude (points)")
        a[2].set_title("residual spectrum (low-frequency end)")
        a[2].legend(fontsize=8)
        a[3].plot(t, self.price - p1, lw=0.6, label="residual")
        a[3].plot(t, p2, label="oscillation (5.3)")
        a[3].axvline(self.tc, color="r", ls="--", lw=1, label=f"tc' = {self.tc_date.date()}")
        a[3].set_xlabel("time (decimal year)")
        a[3].set_ylabel("points")
        a[3].legend(fontsize=8)
        return axes


def fit_thesis(series: pd.Series, start=None, end=None, options: Optional[ThesisOptions] = None) -> ThesisFit:
    """The source's three-step LPPL fit (power law, FFT, oscillation) on prices.

    Raises
    ------
    InputError, DataError, FitError
        See :func:`prepare_window`.
    """
    opts = options or ThesisOptions()
    opts.check()
    win = prepare_window(series, start, end, opts.min_obs)
    n = win.n
    S1, S3 = _power_solver(n), _osc_solver(n)
    t0 = time.perf_counter()
    scale = float(np.mean(win.price))
    P = win.price / scale
    s = (win.t - win.t2) / win.span
    w = np.ones(n)
    sc_lo = opts.tc_gap_days / DAYS_PER_YEAR / win.span
    sc_hi = opts.tc_frac_max
    if not sc_lo < sc_hi:
        raise FitError("the tc box is empty")
    big = 1e4
    # step 1: power law, starts on a (tc, z) grid with A, B from linear least squares
    lb1 = np.array([-big, -big, sc_lo, opts.z[0]])
    ub1 = np.array([big, big, sc_hi, opts.z[1]])
    p1 = ca.DM(np.concatenate([s, P, w]))
    cands = []
    for sc in sc_lo + (np.arange(4) + 0.5) / 4 * (sc_hi - sc_lo):
        for z in opts.z[0] + (np.arange(4) + 0.5) / 4 * (opts.z[1] - opts.z[0]):
            f = (sc - s) ** z
            X = np.column_stack([np.ones(n), f])
            beta, *_ = np.linalg.lstsq(X, P, rcond=None)
            cands.append((float(np.sum((P - X @ beta) ** 2)), [beta[0], beta[1], sc, z]))
    cands.sort(key=lambda c: c[0])
    best1 = None
    for _, x0 in cands[:4]:
        r = S1(x0=np.clip(x0, lb1, ub1), lbx=lb1, ubx=ub1, p=p1)
        f = float(r["f"])
        if best1 is None or f < best1[1]:
            best1 = (np.clip(np.array(r["x"]).ravel(), lb1, ub1), f)
    x1, f1 = best1
    A, B, sc, z = x1[0] * scale, x1[1] * scale, x1[2], x1[3]
    tc_power = win.t2 + sc * win.span
    resid = win.price - (A + B * (sc - s) ** z)
    # step 2: FFT
    peak = fft_omega(resid, win.span / max(n - 1, 1), opts.fft_fs, opts.fft_band)
    # step 3: oscillation on the residual
    rs = resid / scale
    p3 = ca.DM(np.concatenate([s, rs, w]))
    lb3 = np.array([-big, sc_lo, opts.m[0], opts.omega[0], -2 * math.pi])
    ub3 = np.array([big, sc_hi, opts.m[1], opts.omega[1], 2 * math.pi])
    rng = np.random.default_rng(int(opts.seed))
    amp = float(np.std(rs)) * 2
    best3 = None
    for _ in range(int(opts.n_random)):
        C0 = rng.uniform(-amp, amp)
        phi0 = rng.uniform(0, 2 * math.pi)
        x0 = np.clip([C0, sc, z, peak.omega_hat, phi0], lb3, ub3)
        r = S3(x0=x0, lbx=lb3, ubx=ub3, p=p3)
        f = float(r["f"])
        if best3 is None or f < best3[1]:
            best3 = (np.clip(np.array(r["x"]).ravel(), lb3, ub3), f)
    x3, f3 = best3
    seconds = time.perf_counter() - t0
    C = x3[0] * scale
    tc_osc = win.t2 + x3[1] * win.span
    # C (tc' - t)^m in years: scaled time s_c' - s = (tc' - t)/span -> C_years = C_s / span^m
    C_years = C * win.span ** (-x3[2])
    phi = x3[4] - x3[3] * math.log(win.span)  # ln(dt_s) = ln(dt_years) - ln(span)
    phi = (phi + math.pi) % (2 * math.pi) - math.pi
    B_years = B * win.span ** (-z)
    osc = C_years * (tc_osc - win.t) ** x3[2] * np.cos(x3[3] * np.log(tc_osc - win.t) + phi)
    sse = float(np.sum((resid - osc) ** 2))
    rmse = math.sqrt(sse / n)
    active = tuple("power_" + a for a in _active(x1[2:], lb1[2:], ub1[2:], ("tc", "z"))) + \
        _active(x3[1:4], lb3[1:4], ub3[1:4], ("tc", "m", "omega"))
    fitted = win.price - resid + osc
    rel = float(np.sqrt(np.mean((np.log(win.price) - np.log(np.maximum(fitted, 1e-300))) ** 2)))
    flt = Filters(m=opts.m, omega=opts.omega, tc_frac=(0.0, opts.tc_frac_max)).evaluate(
        tc_osc, x3[2], x3[3], B_years, C_years, 0.0, rel, win.t1, win.t2)
    return ThesisFit(
        method="thesis", start=win.dates[0], end=win.dates[-1], A=A, B=B_years, tc_power=float(tc_power),
        z=float(z), sse_power=float(f1 * scale ** 2), f_hat=peak.f_hat, omega_fft=peak.omega_hat, C=float(C_years),
        tc=float(tc_osc), m=float(x3[2]), omega=float(x3[3]), phi=float(phi), sse_oscillation=float(f3 * scale ** 2),
        sse=sse, rmse=rmse, n_obs=n, active_bounds=active, qualified=bool(flt["qualified"]), filters=flt,
        seconds=float(seconds), dates=win.dates, price=win.price, spectrum=peak)


def fit(series: pd.Series, start=None, end=None, method: str = "lppls", options=None):
    """Dispatch to :func:`fit_lppls` (``method="lppls"``) or :func:`fit_thesis`."""
    if method == "lppls":
        return fit_lppls(series, start, end, options)
    if method == "thesis":
        return fit_thesis(series, start, end, options)
    raise InputError(f"unknown method {method!r}; choose 'lppls' or 'thesis'")


