"""Trim-and-linearise sweeps over a flight envelope."""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
import pandas as pd

from models.f16 import F16Model, get_model
from toolbox.errors import InputError, TrimError
from toolbox.flight.linearize import linearize, modes
from toolbox.progress import Progress
from toolbox.flight.trim import trim

MODE_COLUMNS = {"short period": "sp", "phugoid": "ph", "dutch roll": "dr", "roll": "roll",
                "spiral": "spiral"}


def trim_envelope(vt_fps: Sequence[float], alt_ft: Sequence[float], *,
                  model: Optional[F16Model] = None, gamma_deg: float = 0.0,
                  progress: Optional[bool] = None) -> pd.DataFrame:
    """Trim and linearise at every (vt, alt) of a grid.

    Returns a DataFrame with one row per grid point: ``trimmed`` (bool), ``reason`` (the
    TrimError message where untrimmable), the trim controls and alpha, and for each mode
    (sp, ph, dr: short period, phugoid, Dutch roll) ``*_wn_rad_s`` and ``*_zeta``, plus
    the roll and spiral time constants (s).
    """
    vts = np.asarray(vt_fps, float)
    alts = np.asarray(alt_ft, float)
    if vts.ndim != 1 or alts.ndim != 1 or not vts.size or not alts.size:
        raise InputError("give one-dimensional, non-empty speed and altitude grids")
    model = model if model is not None else get_model()
    rows = []
    with Progress(vts.size * alts.size, "envelope", progress) as bar:
        for h in alts:
            for v in vts:
                row = {"vt_fps": v, "alt_ft": h}
                try:
                    op = trim(v, h, gamma_deg=gamma_deg, model=model)
                except TrimError as exc:
                    row.update(trimmed=False, reason=str(exc).split(": ", 1)[-1])
                    rows.append(row)
                    bar.update()
                    continue
                s = op.summary()
                row.update(trimmed=True, reason="", alpha_deg=s["alpha_deg"],
                           elevator_deg=s["elevator_deg"], thrust_lbf=s["thrust_lbf"],
                           throttle=s["throttle"], mach=s["mach"], xdot_norm=op.xdot_norm)
                m = modes(linearize(op))
                for mode, key in MODE_COLUMNS.items():
                    if mode in m.index:
                        r = m.loc[mode]
                        if key in ("roll", "spiral"):
                            row[f"{key}_time_constant_s"] = float(r["time_constant_s"])
                        else:
                            row[f"{key}_wn_rad_s"] = float(r["wn_rad_s"])
                            row[f"{key}_zeta"] = float(r["zeta"])
                rows.append(row)
                bar.update()
    return pd.DataFrame(rows)
