"""
The early warning system
========================

The signals approach of the source's early warning system: each macro or market
indicator issues a signal when it crosses a threshold chosen to minimise its
noise-to-signal ratio; a signal is right when a crash follows within the horizon (12
months); a weighted composite of the signals warns of crashes. The shipped monthly US
panel covers the S&P 500 and the macro indicators with their provenance.
"""
# %%
# The panel and the indicators that have data in the period
# ---------------------------------------------------------
from toolbox.markets.ews import EWSOptions, CompositeOptions, run_ews, specs_with_data, us_indicator_specs
from toolbox.markets.macro import load_us_panel

panel = load_us_panel()
start, end = "1981-01", "2005-12"
specs, dropped = specs_with_data(panel, us_indicator_specs(), start, end)
print(len(specs), "indicators;", "no data for:", ", ".join(dropped) or "none")

# %%
# In-sample, with the weights from the small optimisation
# -------------------------------------------------------
res = run_ews(panel, specs, start, end,
              EWSOptions(horizon_months=12, evaluation="in-sample",
                         composite=CompositeOptions(weights="optimised")), progress=False)
table = res.to_pandas()
print(table[["threshold", "crashes_detected", "total_crashes", "nsr", "weight"]].round(3).to_string())
c = res.composite
print(f"composite: {c.metrics.crashes_detected} of {c.metrics.total_crashes} crashes detected, "
      f"{c.metrics.A} right and {c.metrics.B} false signals")

# %%
# Walk-forward: thresholds and weights from the past only
# -------------------------------------------------------
wf = run_ews(panel, specs, start, end,
             EWSOptions(horizon_months=12, evaluation="walk-forward",
                        composite=CompositeOptions(weights="optimised")), progress=False)
m = wf.composite.metrics
print(f"walk-forward composite: {m.crashes_detected} of {m.total_crashes} crashes detected, "
      f"{m.A} right and {m.B} false signals")

# %%
# The composite index against the crash months
import matplotlib.pyplot as plt

fig, ax = plt.subplots(figsize=(8, 3), layout="constrained")
idx = wf.composite.index
ax.plot(idx.index.to_timestamp(), idx.to_numpy(), label="composite index (walk-forward)")
ax.axhline(wf.composite.threshold, color="k", ls="--", lw=1, label="warning threshold")
for month in res.crashes.months:
    ax.axvline(month.to_timestamp(), color="tab:red", alpha=0.3, lw=2)
ax.set(xlabel="month", ylabel="composite index", title="S&P 500 crash months in red")
ax.legend(loc="upper left")
