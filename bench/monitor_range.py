"""The actuator monitor on a range whose actuators and sensors are not the nominal ones.

Each run of the benchmark's campaign is flown by the range (closed loop, nominal
actuators), then its surface positions and motion sensors are re-made as a range with
per-run actuator and sensor draws would give them (:func:`perturb_runs`):

* the true actuator of each surface re-simulated from the FCS's recorded commands, with
  its own failure (the same closed-loop failure inputs: jams latched at the emulated
  position, offset ramps, runaways, floats), a bandwidth drawn within +-``bandwidth``
  (fraction of nominal), a rate limit within +-``rate``, and a load effect: rate and
  deflection authority both falling by ``load`` times ``qbar / QBAR_REF`` times
  ``|deflection| / travel`` (hinge moment ~ dynamic pressure x deflection);
* the surface-position sensors with a scale factor within +-``pos_scale``, the nominal
  bias and noise, and a delay drawn in ``pos_delay_s``;
* the motion sensors (rates, attitudes, air data, accelerations) with a scale factor
  within +-``motion_scale`` about the trim value and ``motion_extra_delay_steps`` of
  extra delay (uniform 0..n steps).

The emulation is open loop: the FCS's commands are those it gave with the nominal
actuator (the monitor reads commands and positions, and those are consistent here), the
aircraft's motion is the nominal actuator's. Draws come from ``run_rng(seed + STREAM,
index)``: independent of the range's own.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: added to the campaign seed for the emulated draws
STREAM = 7_000_003
#: dynamic pressure at which the load effect is ``load`` at full travel, psf
QBAR_REF = 400.0


@dataclass(frozen=True)
class RangeDraws:
    """Half-widths of the emulated per-run draws (fractions unless named)."""

    bandwidth: float = 0.15
    rate: float = 0.10
    load: float = 0.10
    pos_scale: float = 0.02
    pos_delay_s: tuple = (0.0, 0.02)
    motion_scale: float = 0.02
    motion_extra_delay_steps: int = 1


def _qbar(vt_fps, alt_ft):
    from models.f16.atmosphere import air_data

    return float(air_data(vt_fps, alt_ft)[1])


def perturb_runs(campaign, indices, batch, draws_cfg: RangeDraws = RangeDraws(), truth=None):
    """A copy of ``batch`` (:class:`~toolbox.fdi.benchmark.design.RunBatch`) whose runs
    ``indices`` of ``campaign`` have the emulated actuators and sensors (see the module
    docstring). Returns ``(batch, params)``: ``params`` per run (bandwidth, rate, load,
    position scale and delay)."""
    from dataclasses import replace as dc_replace

    from models.f16.parameters import NLPLANT_ACTUATORS
    from toolbox.fdi.benchmark.campaign import draw_fault
    from toolbox.flight.control import MEAS_NAMES
    from toolbox.flight.failures import ACT_FIELDS, actuator_inputs
    from toolbox.parallel import run_rng

    rcfg = campaign.rcfg
    dt = float(rcfg.dt_s)
    M = np.array(batch.measurements, float)
    C = np.asarray(batch.commands, float)
    R, n = C.shape[:2]
    t = np.arange(n) * dt
    chans = NLPLANT_ACTUATORS[1:4]
    lo = np.array([c.min_pos for c in chans])
    hi = np.array([c.max_pos for c in chans])
    g0 = np.array([c.gain_per_s for c in chans])
    r0 = np.array([c.rate_limit for c in chans])
    travel = np.maximum(np.abs(lo), np.abs(hi))
    qb = _qbar(rcfg.vt_fps, rcfg.alt_ft) / QBAR_REF
    d = draws_cfg
    params = []
    act = np.empty((R, n, 3, len(ACT_FIELDS)))
    G, RL, LD, SC, DL = (np.empty((R, 3)) for _ in range(5))
    for b, i in enumerate(indices):
        rng = run_rng(campaign.seed + STREAM, int(i))
        G[b] = g0 * (1 + d.bandwidth * rng.uniform(-1, 1, 3))
        RL[b] = r0 * (1 + d.rate * rng.uniform(-1, 1, 3))
        LD[b] = d.load * rng.uniform(0, 1, 3)
        SC[b] = 1 + d.pos_scale * rng.uniform(-1, 1, 3)
        DL[b] = np.round(rng.uniform(*d.pos_delay_s, 3) / dt)
        ms = 1 + d.motion_scale * rng.uniform(-1, 1, len(MEAS_NAMES))
        md = rng.integers(0, d.motion_extra_delay_steps + 1, len(MEAS_NAMES))
        fd = draw_fault(campaign, int(i))
        a, _ = actuator_inputs(fd.failures()[0], t, _channels())
        act[b] = a.reshape(n, 3, len(ACT_FIELDS))
        params.append(dict(run=int(i), bandwidth=G[b] / g0, rate=RL[b] / r0, load=LD[b],
                           pos_scale=SC[b], pos_delay_steps=DL[b], motion_scale=ms,
                           motion_delay=md))
    # the true actuators, RK4 on the step with the command held (as the range)
    fj = {k: ACT_FIELDS.index(k) for k in ACT_FIELDS}
    x = np.empty((R, n + 1, 3))
    idx = [MEAS_NAMES.index(s) for s in ("elevator", "aileron", "rudder")]
    from toolbox.flight.range import aircraft_model
    from toolbox.flight.trim import trim

    x0 = np.asarray(trim(rcfg.vt_fps, rcfg.alt_ft, model=aircraft_model(rcfg.design_aero)).u,
                    float)[1:4]
    x[:, 0] = x0
    latch = np.array(x0)
    prev_override = np.zeros((R, 3), bool)
    for k in range(n):
        a = act[:, k]
        jam = a[:, :, fj["jam"]] > 0.5
        run_ = a[:, :, fj["runaway"]] > 0.5
        flo = a[:, :, fj["float"]] > 0.5
        osr = a[:, :, fj["osc_replace"]] > 0.5
        ova = a[:, :, fj["osc_add"]] > 0.5
        over = jam | run_ | flo | osr
        start = over & ~prev_override
        latch = np.where(start, x[:, k], latch)
        prev_override = over
        cmd = np.clip(C[:, k, 1:4] + np.where(ova, a[:, :, fj["osc_value"]], 0.0), lo, hi)
        tg = np.where(jam, latch, cmd)
        tg = np.where(run_, latch + a[:, :, fj["runaway_offset"]], tg)
        tg = np.where(flo, 0.0, tg)
        tg = np.where(osr, latch + a[:, :, fj["osc_value"]], tg)
        xk = x[:, k]

        def f(xx):
            h = qb * np.abs(xx) / travel * LD                  # relative hinge moment
            rate = RL * (1 - h)
            return np.clip(G * (tg * (1 - h) - xx), -rate, rate)

        k1 = f(xk)
        k2 = f(xk + dt / 2 * k1)
        k3 = f(xk + dt / 2 * k2)
        k4 = f(xk + dt * k3)
        x[:, k + 1] = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    # the position sensors: scale factor, delay, the nominal bias and noise, held at
    # their rate
    per = rcfg.sensors.period_steps(dt)
    for j, col in enumerate(idx):
        spec = rcfg.sensors.spec(("elevator", "aileron", "rudder")[j])
        p = int(per[col])
        samp = (np.arange(n) // p) * p
        for b, i in enumerate(indices):
            rng = run_rng(campaign.seed + STREAM + 1 + j, int(i))
            dd = int(DL[b, j])
            noise = spec.noise_sd * rng.standard_normal(n)[samp]
            bias = spec.bias_sd * rng.standard_normal()
            M[b, :, col] = SC[b, j] * x[b, np.clip(samp - dd, 0, n), j] + bias + noise
    # motion sensors: scale factor about the first sample, extra delay
    for b, prm in enumerate(params):
        for c in range(M.shape[2]):
            if c in idx:
                continue
            y = M[b, :, c]
            y = y[0] + prm["motion_scale"][c] * (y - y[0])
            dd = int(prm["motion_delay"][c])
            if dd:
                y = np.r_[np.repeat(y[:1], dd), y[:-dd]]
            M[b, :, c] = y
    return dc_replace(batch, measurements=M), params


def _channels():
    from toolbox.flight.range import aircraft_model

    return aircraft_model("lofi").channels


def score_block(campaign, indices, design, draws_cfg: RangeDraws = RangeDraws()):
    """Fly runs ``indices`` of ``campaign``, emulate the drawn actuators and sensors, let
    ``design`` (prepared) diagnose them; the scored rows (as the benchmark scores)."""
    from toolbox.fdi.benchmark.runner import _truth_rows, fly_block
    from toolbox.fdi.benchmark.scoring import score_verdict

    batch, draws, truth = fly_block(campaign, indices)
    pb, params = perturb_runs(campaign, indices, batch, draws_cfg)
    base = _truth_rows(campaign, draws, truth)
    rows = []
    for r, v, p in zip(base, design.diagnose(pb), params):
        s = score_verdict(r["onset_s"], r["label"], v, r["true_value"], r["kind"])
        rows.append(dict(r, **s, bandwidth_min=float(p["bandwidth"].min()),
                         alarm_starts=v.alarm_starts_s))
    return rows


def measure(quick: bool = False, runs_ff: int = None, runs_faulted: int = None,
            draws_cfg: RangeDraws = RangeDraws(), workers: int = 2) -> dict:
    """The monitor on the emulated range: fault-free hours, faulted runs of the default
    campaign's draws; its summary (as the scoreboard's row)."""
    import pandas as pd

    from toolbox.fdi.benchmark.campaign import default_campaign
    from toolbox.fdi.benchmark.scoring import summarise
    from toolbox.parallel import parallel_map

    c = default_campaign()
    nff = runs_ff if runs_ff is not None else (240 if quick else c.fault_free_runs)
    nfl = runs_faulted if runs_faulted is not None else (100 if quick else c.faulted_runs)
    idx = list(range(nff)) + list(range(c.fault_free_runs, c.fault_free_runs + nfl))
    blocks = [idx[i:i + 32] for i in range(0, len(idx), 32)]
    parts = parallel_map(_job, [(c, b, draws_cfg) for b in blocks], workers=workers,
                         progress=False, chunksize=1)
    df = pd.DataFrame([r for p in parts for r in p])
    return {"summary": summarise(df), "scores": df}


_DESIGN = {}


def _job(job):
    from toolbox.fdi.monitor import MonitorDesign

    c, b, dc = job
    d = _DESIGN.get("m")
    if d is None:
        d = _DESIGN["m"] = MonitorDesign(0.01)
        d.prepare(c.rcfg)
    return score_block(c, b, d, dc)


if __name__ == "__main__":
    import sys

    out = measure(quick="--quick" in sys.argv)
    s = out["summary"]
    df = out["scores"]
    print({k: s[k] for k in ("false_alarms_per_hour", "false_alarms_per_hour_upper95",
                             "detection_rate", "median_delay_s", "p95_delay_s",
                             "isolation_accuracy") if k in s})
    tk = df[df.faulty & df.kind.isin(["jam", "runaway", "float"]) & (df["size"] >= 2)]
    print("jam/runaway/float >= 2 deg:", len(tk), "detected", tk.detected.mean(),
          "median delay", tk.delay_s.median())
    print(df[df.faulty].groupby("kind")[["detected", "isolation_correct"]].mean())
