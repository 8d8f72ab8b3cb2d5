"""
Reproduce the thesis
====================

``faultcast reproduce --out DIR`` runs every study (the thesis's chapters and what goes
beyond them) and the benchmarks, and writes ``DIR/report.html`` and ``DIR/report.md``:
each of the thesis's tables beside ours, the figures, where we differ and why.
``--quick`` runs them with small settings; ``--only`` picks studies. From Python the same
is :func:`toolbox.report.reproduce.reproduce`. Here one study, quick:
"""
# %%
import tempfile
from pathlib import Path

from toolbox.report.reproduce import reproduce

out = Path(tempfile.mkdtemp(prefix="faultcast-reproduce-"))
result = reproduce(out, quick=True, only=["f16_envelope"], progress=False)
print(sorted(p.name for p in out.iterdir()))

# %%
# The report's first lines, and one of the study's tables as the CSV it wrote
print("\n".join((out / "report.md").read_text().splitlines()[:12]))
import pandas as pd

print(sorted(p.name for p in (out / "f16_envelope").glob("*.csv")))
envelope = pd.read_csv(out / "f16_envelope" / "envelope.csv")
print(envelope.head(8).to_string(float_format=lambda v: f"{v:.4g}"))

# %%
# And one of its figures
import matplotlib.image as mpimg
import matplotlib.pyplot as plt

pngs = sorted((out / "f16_envelope").glob("*.png"))
fig, ax = plt.subplots(figsize=(8, 5), layout="constrained")
ax.imshow(mpimg.imread(pngs[0]))
ax.set_axis_off()
ax.set_title(pngs[0].name)
