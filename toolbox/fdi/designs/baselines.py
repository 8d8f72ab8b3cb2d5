"""The baselines of the scoreboard: the thesis's method and the designer's two filters.

All three are designed in the designer's world - the nominal lo-fi F-16 trimmed at the
campaign's flight condition, with the thesis's input-noise model
(:class:`toolbox.fdi.residuals.plant.NoiseModel`) - and calibrated there once
(:func:`toolbox.fdi.thesis.pipeline.calibrate`: the open-loop residual covariance from
fault-free simulations of that model, the isolation thresholds, the signatures trained
on locks at 0.9 of the limit and their ``A+``). None of them models the range's
turbulence, wind, sensor errors, the FCS or the mismatched true aircraft, so on the range
they false-alarm: the scoreboard reports that as it is; nothing here is tuned to the range.

* :class:`ThesisDesign`: the thesis's residual, measured outputs (phi, theta, psi, p, q,
  r) minus the nominal nonlinear model's, the model fed the FCS's commands (the range's
  aircraft flies closed loop, so the nominal model must see the same surface commands);
  the windowed chi-square (window 5 samples of 0.1 s) with the threshold at the budget;
  isolation by the thesis's residual signatures and ``A+`` (pseudo-inverse), at the
  first alarm whose characteristics name a fault.
* :class:`KalmanDesign`: the innovations of the steady-state Kalman filter on the
  linearisation (:func:`toolbox.fdi.thesis.range_runs.range_residuals`, ``kalman``), the
  chi-square window at the budget, the same signature isolation on the thesis residual
  at its alarms (as :func:`toolbox.fdi.thesis.pipeline.run_batch` does).
* :class:`EKFDesign`: the extended Kalman filter on the nonlinear model (compiled),
  the same decision and signature isolation. The hypothesis fits
  (:mod:`toolbox.fdi.isolation.hypothesis_fit`) are not used: they model the open-loop plant at
  trim inputs, not a closed-loop aircraft driven by the FCS, and cost seconds per alarm.

Each run is diagnosed over its recorded samples only (a run that left the aerodynamic
data ends at ``RunBatch.valid_steps``).

Verdict labels: a signature code naming one surface is ``"<surface>:jam"`` (the
signatures are trained on locks, so the thesis isolates surfaces, not kinds); codes
naming several surfaces are ``"elevator+rudder:jam"``, never right here. No estimate.
"""
from __future__ import annotations

import weakref
from typing import List, Optional

import numpy as np

from toolbox.fdi.benchmark.design import Design, RunBatch, Verdict

__all__ = ["ThesisDesign", "KalmanDesign", "EKFDesign", "code_label"]

_OUTPUTS = ("phi", "theta", "psi", "p", "q", "r")
_SURF = ("elevator", "aileron", "rudder")


def code_label(code: str) -> Optional[str]:
    """The benchmark label of a signature code (None for ``none``/``ambiguous``)."""
    from toolbox.fdi.isolation.signatures import FAULT_CODES

    if code not in FAULT_CODES:
        return None
    return "+".join(s for s, on in zip(_SURF, FAULT_CODES[code]) if on) + ":jam"


#: per batch (while it lives), the thesis residual by nominal model, trim, sample and step
_SHARED_RESIDUALS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


class _DesignerBaseline(Design):
    """Shared pieces: the FDI configuration at the budget, the thesis's calibration and
    its residual on range runs."""

    sensors = _OUTPUTS
    residual = "open-loop"

    def prepare(self, knowledge) -> None:
        from toolbox.fdi.thesis.pipeline import FDIConfig, calibrate, plant_for
        from toolbox.fdi.thesis.range_runs import fdi_config_for
        from toolbox.flight.simulate import get_simulator

        self.knowledge = knowledge
        self.cfg = fdi_config_for(knowledge, FDIConfig(
            decision="chi2", false_alarms_per_hour=self.false_alarms_per_hour))
        self.cal = calibrate(self.cfg, progress=False)
        self.plant = plant_for(self.cfg)
        self._sim = get_simulator(self.plant.model, "rk4")
        self.every = int(round(self.cfg.sample_s / knowledge.dt_s))
        z0 = np.asarray(self.plant.op.z, float).copy()
        z0[5] = np.radians(knowledge.heading_deg)
        self.z0 = z0
        self._decisions = {}
        self._decision(len(_OUTPUTS))     # kept (and pickled): detection needs no SciPy

    def _decision(self, n_channels: int):
        """The chi2 rule's ``(pf, threshold)`` for ``n_channels`` (computed once)."""
        from toolbox.fdi.thesis.pipeline import chi2_decision

        kept = self.__dict__.setdefault("_decisions", {})
        p = int(n_channels)
        if p not in kept:
            kept[p] = chi2_decision(self.cfg, p)
        return kept[p]

    # -------------------------------------------------------------- residuals
    def thesis_residuals(self, batch: RunBatch) -> np.ndarray:
        """Measured minus nominal-model outputs ``(runs, n_samples, 6)`` (deg, deg/s), the
        model fed the FCS's commands step by step.

        The three baselines compute this same residual of a batch (the same nominal
        model, trim and sample): it is computed once per batch and shared (kept with the
        batch while it lives, :data:`_SHARED_RESIDUALS`); a caller gets its own copy."""
        key = (id(self._sim), self.z0.tobytes(), int(self.every), float(self.knowledge.dt_s))
        per_batch = _SHARED_RESIDUALS.setdefault(batch, {})
        R = per_batch.get(key)
        if R is None:
            R = per_batch[key] = self._thesis_residuals(batch)
        return R.copy()

    def _thesis_residuals(self, batch: RunBatch) -> np.ndarray:
        from models.f16.parameters import RAD2DEG
        from toolbox.flight.range import select_measurements

        e = self.every
        Y = select_measurements(batch.measurements, _OUTPUTS, every=e)
        cmd = np.nan_to_num(np.asarray(batch.commands, float))  # after a cut: not used
        with np.errstate(all="ignore"):
            Z = self._sim.states_batch(self.z0, cmd, None, self.knowledge.dt_s)
        n = Y.shape[1]
        idx = [3, 4, 5, 9, 10, 11]
        Ym = Z[:, e::e][:, :n][:, :, idx] * RAD2DEG
        R = Y - Ym
        R[~np.isfinite(R)] = 1e6          # a diverged nominal model is a residual too
        return R

    def detection_residuals(self, batch: RunBatch, R_open: np.ndarray):
        """Residuals the detector tests and their covariance."""
        return R_open, self.cal.V_open_loop

    # -------------------------------------------------------------- verdicts
    def diagnose(self, batch: RunBatch) -> List[Verdict]:
        from toolbox.fdi.thesis.pipeline import _isolate_alarms, alarm_times, detect_residuals

        R_open = self.thesis_residuals(batch)
        Z, V = self.detection_residuals(batch, R_open)
        Z = np.array(Z, float)
        Z[~np.isfinite(Z)] = 1e6          # a filter that diverged is in alarm
        nv = batch.valid_samples(self.every)
        out = []
        for i in range(batch.runs):
            k = int(min(nv[i], Z.shape[1], R_open.shape[1]))
            if k < 1:
                out.append(Verdict())
                continue
            det = detect_residuals(self.cfg, Z[i, :k], V, decision=self._decision(Z.shape[-1]))
            starts = tuple(float(t) for t in alarm_times(det))
            iso = None
            if starts:
                _, res, _ = _isolate_alarms(self.cfg, self.cal, R_open[i, :k], det)
                iso = code_label(str(res.code))
            out.append(Verdict(alarm_starts_s=starts, isolated=iso))
        return out


    def sample_statistics(self, batch: RunBatch):
        """Per run, the decision statistic and its threshold at every residual sample
        (a DataFrame indexed by ``time_s``), as :meth:`diagnose` tests them."""
        import pandas as pd

        from toolbox.fdi.thesis.pipeline import detect_residuals

        R_open = self.thesis_residuals(batch)
        Z, V = self.detection_residuals(batch, R_open)
        Z = np.array(Z, float)
        Z[~np.isfinite(Z)] = 1e6
        nv = batch.valid_samples(self.every)
        out = []
        for i in range(batch.runs):
            k = int(min(nv[i], Z.shape[1]))
            det = (detect_residuals(self.cfg, Z[i, :k], V, decision=self._decision(Z.shape[-1]))
                   if k else None)
            st = np.asarray(det.statistic, float) if det is not None else np.zeros(0)
            t = (det.t0_s + det.dt_s * np.arange(st.size)) if det is not None else st
            out.append(pd.DataFrame({"statistic": st, "threshold": float(det.threshold)
                                     if det is not None else np.nan},
                                    index=pd.Index(t, name="time_s")))
        return out


class ThesisDesign(_DesignerBaseline):
    """The thesis's method: open-loop residual, window chi-square, signatures and A+."""

    name = "thesis"
    description = ("thesis: nominal-model residual (fed the FCS commands), window chi-square "
                   "at the budget, signature/A+ isolation")


class KalmanDesign(_DesignerBaseline):
    """Steady-state Kalman innovations, window chi-square at the budget, signatures."""

    name = "kalman"
    description = ("steady-state Kalman filter on the linearisation, window chi-square at the "
                   "budget, signature isolation")
    residual = "kalman"

    def detection_residuals(self, batch: RunBatch, R_open: np.ndarray):
        from toolbox.fdi.thesis.range_runs import range_residuals

        Z = range_residuals(self.knowledge, self.cfg, np.nan_to_num(batch.measurements),
                            {"commands": np.nan_to_num(batch.commands)}, "kalman")
        return Z, np.eye(Z.shape[-1])


class EKFDesign(_DesignerBaseline):
    """Extended Kalman filter innovations, window chi-square at the budget, signatures."""

    name = "ekf"
    description = ("extended Kalman filter on the nonlinear model, window chi-square at the "
                   "budget, signature isolation")
    residual = "ekf"

    def prepare(self, knowledge) -> None:
        from toolbox.fdi.residuals.ekf import ExtendedKalman

        super().prepare(knowledge)
        self.ekf = ExtendedKalman(self.plant.op, _OUTPUTS, noise=self.cfg.noise, compiled=True)
        self.ekf.batch_step()       # built here: worker processes inherit it

    def detection_residuals(self, batch: RunBatch, R_open: np.ndarray):
        from toolbox.flight.range import select_measurements

        e = self.every
        Y = select_measurements(batch.measurements, _OUTPUTS, every=e)
        cmd = np.asarray(batch.commands, float)
        runs, n_steps = cmd.shape[:2]
        n = min(n_steps // e, Y.shape[1])
        U = cmd[:, :n * e].reshape(runs, n, e, 4).mean(axis=2)
        Z = np.zeros((runs, n, len(_OUTPUTS)))
        z0 = np.asarray(self.plant.op.z, float).copy()
        z0[5] = np.radians(self.knowledge.heading_deg)
        nv = np.minimum(np.asarray(batch.valid_samples(e), int), n)
        # every run of the batch in one compiled call, each up to its last valid sample
        # (the record after it - NaN - is replaced by that sample and its innovations
        # dropped); a run whose filter lost itself (S not positive definite, a state not
        # finite) is in alarm throughout
        Yb, Ub = np.array(Y[:, :n], float), np.array(U, float)
        for i in np.flatnonzero(nv < n):
            k = max(int(nv[i]), 1)
            Yb[i, k:] = Yb[i, k - 1]
            Ub[i, k:] = Ub[i, k - 1]
        ok = np.all(np.isfinite(Yb), axis=(1, 2)) & np.all(np.isfinite(Ub), axis=(1, 2))
        ok &= nv >= 1
        if ok.any():
            with np.errstate(all="ignore"):
                W, _ = self.ekf.run_batch(Yb[ok], Ub[ok], z0=z0)
            for w, i in zip(W, np.flatnonzero(ok)):
                k = int(nv[i])
                Z[i, :k] = w[:k] if np.all(np.isfinite(w[:k])) else 1e3
        return Z, np.eye(len(_OUTPUTS))
