"""The benchmark's set-up analysis: which faults the designer's linearisation calls
isolable with a design's sensors, and the minimum detectable faults at the budget
(:mod:`toolbox.fdi.analysis.diagnosability`, :mod:`toolbox.fdi.analysis.mdf`), run once
per benchmark by :func:`toolbox.fdi.benchmark.runner.run_benchmark`."""
from __future__ import annotations

from typing import Dict, Sequence, Tuple

from toolbox.flight.failures import SURFACES

__all__ = ["DEFAULT_SENSORS", "MDF_SENSORS", "isolable_surfaces", "isolable_sensor_faults",
           "minimum_detectable_sensor_faults", "minimum_detectable"]

DEFAULT_SENSORS = ("phi", "theta", "psi", "p", "q", "r")
#: every sensor of the range, in the analysis' names
MDF_SENSORS = ("p", "q", "r", "phi", "theta", "psi", "alpha", "beta", "vt", "alt", "nx", "ny",
               "nz", "elevator_pos", "aileron_pos", "rudder_pos")


def isolable_surfaces(rcfg, sensors: Sequence[str] = DEFAULT_SENSORS) -> Tuple[str, ...]:
    """Surfaces whose faults the analysis (:mod:`toolbox.fdi.analysis.diagnosability`, rank of the fault
    transfer matrices of the designer's linearisation at the campaign's trim) calls
    detectable and isolable from each other surface's with ``sensors`` (``rcfg`` a range
    configuration or the designer's knowledge: only its flight condition is used)."""
    from toolbox.fdi.analysis.diagnosability import detectability_table, fault_model, isolability_matrix

    sys = _designer_linear(float(rcfg.vt_fps), float(rcfg.alt_ft))
    fm = fault_model(sys, tuple(sensors), faults=SURFACES)
    det = detectability_table(fm)
    iso, _ = isolability_matrix(fm)
    return tuple(s for s in SURFACES if bool(det.loc[s, "detectable"])
                 and all(bool(iso.loc[s, o]) and bool(iso.loc[o, s]) for o in SURFACES if o != s))


def isolable_sensor_faults(rcfg, sensors: Sequence[str] = DEFAULT_SENSORS) -> Tuple[str, ...]:
    """Measured signals whose sensor faults the analysis calls detectable and isolable
    from every other fault (the other sensors' and the three surfaces') with ``sensors``
    (analysis names; the signals a design does not read are not isolable by it)."""
    from toolbox.fdi.analysis.diagnosability import (SENSOR_FAULT_SUFFIX, detectability_table, fault_model,
                                      isolability_matrix)

    sys = _designer_linear(float(rcfg.vt_fps), float(rcfg.alt_ft))
    sf = tuple(s + SENSOR_FAULT_SUFFIX for s in sensors)
    fm = fault_model(sys, tuple(sensors), faults=SURFACES + sf)
    det = detectability_table(fm)
    iso, _ = isolability_matrix(fm)
    out = []
    for s, f in zip(sensors, sf):
        if bool(det.loc[f, "detectable"]) and all(bool(iso.loc[f, o]) and bool(iso.loc[o, f])
                                                  for o in fm.faults if o != f):
            out.append(s[:-len("_pos")] if s.endswith("_pos") else s)
    return tuple(out)


def minimum_detectable_sensor_faults(rcfg, budget: float,
                                     sensors: Sequence[str] = MDF_SENSORS) -> Dict[str, float]:
    """The designer's minimum detectable sensor bias per measured signal (display units)
    at the budget, with the sensors' stated noise (``fdi analyse --range-sensors``)."""
    from toolbox.fdi.analysis.diagnosability import SENSOR_FAULT_SUFFIX, fault_model, range_sensor_std
    from toolbox.fdi.analysis.mdf import minimum_detectable_faults

    sys = _designer_linear(float(rcfg.vt_fps), float(rcfg.alt_ft))
    fm = fault_model(sys, tuple(sensors), None, range_sensor_std(rcfg.sensors, sensors))
    m = minimum_detectable_faults(sys, fm, false_alarms_per_hour=budget)
    out = {}
    for s in sensors:
        name = s[:-len("_pos")] if s.endswith("_pos") else s
        out[name] = float(m.loc[s + SENSOR_FAULT_SUFFIX, "mdf_best_window"])
    return out


def _designer_linear(vt_fps: float, alt_ft: float):
    from toolbox.fdi.thesis.pipeline import FDIConfig, plant_for

    return plant_for(FDIConfig(vt_fps=vt_fps, alt_ft=alt_ft)).linear


def minimum_detectable(rcfg, budget: float, sensors: Sequence[str] = DEFAULT_SENSORS) -> Dict[str, float]:
    """The designer's minimum detectable step fault per surface (deg) at the budget."""
    from toolbox.fdi.analysis.diagnosability import fault_model
    from toolbox.fdi.analysis.mdf import minimum_detectable_faults

    sys = _designer_linear(float(rcfg.vt_fps), float(rcfg.alt_ft))
    m = minimum_detectable_faults(sys, fault_model(sys, tuple(sensors), faults=SURFACES),
                                  false_alarms_per_hour=budget)
    return {s: float(m.loc[s, "mdf_best_window"]) for s in SURFACES}
