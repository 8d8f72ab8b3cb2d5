"""Is a simulated run still meaningful? Checks shared by the integrators of
:mod:`toolbox.flight.simulate`.

:func:`run_violation` names where a run leaves the aerodynamic data or diverges (time,
variable, limit; :func:`run_departure` tells the two apart and :func:`extrapolation_allowed`
says which models may run on outside the data); :func:`cvodes_message` turns a CVODES failure into one line;
:class:`quiet_native_output` keeps what CasADi and SUNDIALS print on failure off the
terminal.
"""
from __future__ import annotations

import os
from typing import Optional, Tuple

import numpy as np

__all__ = ["run_violation", "run_departure", "ENVELOPE_POLICIES", "extrapolation_allowed",
           "cvodes_message", "quiet_native_output"]

#: what a run outside the aerodynamic data does (``simulate --envelope``):
#: ``"strict"`` refuses it; ``"warn"`` completes it and flags it (``extrapolated``);
#: ``"auto"`` warns for the lo-fi model, whose textbook definition extrapolates its tables
#: linearly (the run is the book's model), and refuses for the hi-fi model, which holds
#: the coefficients at the tables' edges (no model defines that). A diverged run
#: (a state not finite) is refused whatever the policy.
ENVELOPE_POLICIES = ("auto", "strict", "warn")


def extrapolation_allowed(model, policy: str) -> bool:
    """Whether a run of ``model`` may continue outside the aerodynamic data under
    ``policy`` (:data:`ENVELOPE_POLICIES`)."""
    from toolbox.errors import InputError

    if policy not in ENVELOPE_POLICIES:
        raise InputError(f"envelope policy must be one of {', '.join(ENVELOPE_POLICIES)}, "
                         f"got {policy!r}")
    if policy == "auto":
        return getattr(model, "aero", "lofi") == "lofi"
    return policy == "warn"


class quiet_native_output:
    """Send what native code prints (SUNDIALS to fds 1 and 2, CasADi through Python's
    sys.stdout / sys.stderr) to a buffer instead of the terminal; calling the context
    value returns the text."""

    def __enter__(self):
        import io
        import sys
        import tempfile

        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (AttributeError, ValueError, OSError):
                pass
        self._py = io.StringIO()
        self._py_saved = (sys.stdout, sys.stderr)
        sys.stdout = sys.stderr = self._py
        self._tmp = tempfile.TemporaryFile()
        self._saved = []
        try:
            for fd in (1, 2):
                self._saved.append((fd, os.dup(fd)))
                os.dup2(self._tmp.fileno(), fd)
        except OSError:  # no such fds (embedded): only Python's streams are hidden
            self._restore_fds()
        return self.text

    def _restore(self):
        import sys

        if getattr(self, "_py_saved", None):
            sys.stdout, sys.stderr = self._py_saved
            self._py_saved = None
        self._restore_fds()

    def _restore_fds(self):
        for fd, saved in self._saved:
            os.dup2(saved, fd)
            os.close(saved)
        self._saved = []

    def text(self) -> str:
        self._tmp.seek(0)
        return self._py.getvalue() + self._tmp.read().decode(errors="replace")

    def __exit__(self, *exc):
        self._restore()
        return False


def cvodes_message(printed: str, error: str, t0: float, t1: float) -> str:
    why = next((ln.strip() for ln in (printed + "\n" + error).splitlines()
                if ln.strip().startswith("At t")), "")
    code = next((w.strip(".,:'\"()") for w in (printed + " " + error).split()
                 if w.strip(".,:'\"()").startswith("CV_")), "")
    detail = "; ".join(x for x in (code, why) if x) or " ".join(error.split())[:200]
    return (f"CVODES failed between t = {t0:g} and {t1:g} s ({detail}); the aircraft has "
            f"probably left the model's range: shorten --duration, reduce the inputs or "
            f"use --method rk4")


def run_departure(model, time_s: np.ndarray, z: np.ndarray,
                  surfaces: Optional[np.ndarray] = None) -> Tuple[Optional[str], Optional[str]]:
    """``(outside, diverged)``: where a run first leaves the aerodynamic data (the
    model's message naming time, variable, value and limit) and where a state first
    becomes non-finite (a message); each None when it does not happen."""
    z = np.asarray(z, float)
    finite = np.isfinite(z).all(axis=1)
    k_bad = int(np.argmin(finite)) if not finite.all() else z.shape[0]
    outside = diverged = None
    if k_bad > 0:
        outside = model.envelope_violation(z[:k_bad], None if surfaces is None else
                                           surfaces[:k_bad], time_s=time_s[:k_bad])
    if k_bad < z.shape[0]:
        names = list(getattr(model, "plant_state_names", ()) or ())
        j = int(np.argmin(np.isfinite(z[k_bad])))
        var = names[j] if j < len(names) else f"state {j}"
        diverged = (f"the simulation diverged: {var} is not finite at t = {time_s[k_bad]:.6g} s "
                    f"(limit: finite values); shorten --duration or reduce the inputs")
    return outside, diverged


def run_violation(model, time_s: np.ndarray, z: np.ndarray,
                  surfaces: Optional[np.ndarray] = None) -> Optional[str]:
    """Where a run leaves the aerodynamic data or diverges (non-finite state), as a
    message naming the time, the variable and the limit; None when it stays inside."""
    outside, diverged = run_departure(model, time_s, z, surfaces)
    if outside is not None:
        return (f"the simulation left the aerodynamic data: {outside}; the model is not valid "
                f"beyond (shorten --duration or reduce the inputs)")
    return diverged
