"""
Fit LPPLS and read the confidence indicator
===========================================

The log-periodic power law singularity model (LPPLS) describes a bubble's faster than
exponential rise with log-periodic oscillations that converge on a critical time ``tc``.
faultcast fits it as a bounded CasADi/IPOPT problem in ``(tc, m, omega)`` with the linear
parameters solved exactly inside the graph, from a deterministic set of starts.
"""
# %%
# One window: the S&P 500 before October 1987
# --------------------------------------------
from toolbox.markets.data import load_index
from toolbox.markets.lppl import fit_lppls

sp = load_index("sp500")
fit = fit_lppls(sp["1985-01-02":"1987-10-02"])
print(f"tc {fit.tc_date:%Y-%m-%d}, m {fit.m:.3f}, omega {fit.omega:.2f}, SSE {fit.sse:.5f}")

# %%
# The confidence indicator
# ------------------------
# At each end date, the share of nested windows whose fit passes the qualification
# filter. The documentation build uses a coarse grid (every 20th trading day, windows
# of 250 down to 125 days in steps of 25); ``faultcast lppl indicator`` takes the same
# settings.
import os
from toolbox.markets.lppl import IndicatorOptions, confidence_indicator

quick = os.environ.get("DOCS_QUICK") == "1"
opts = IndicatorOptions(window=250, smallest=125, outer_step=40 if quick else 20, inner_step=25)
ind = confidence_indicator(sp, start="1986-01-02", end="1987-10-16", options=opts, workers=1,
                           progress=False)
print(ind.to_pandas().tail(6).round(3).to_string())
ax = ind.plot(sp["1986-01-02":"1987-10-16"])
