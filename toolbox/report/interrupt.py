"""Stopping a reproduce run at once on SIGINT (Ctrl-C) or SIGTERM.

The studies run in this process, and much of their time is spent inside CasADi calls
(IPOPT solves, integrators). CasADi checks for Python signals during a solve, but it
turns the ``KeyboardInterrupt`` into a warning and a failed solve, which the study's
code may treat like any other failed fit and carry on. The command line's handler
(:mod:`toolbox.interrupt`) sets a flag that library loops check between solves; a
study's own loops need not. :class:`InterruptGuard` makes the interrupt stick wherever
it lands:

- its handler first calls the handler it replaced (so :mod:`toolbox.interrupt`'s flag
  and its rules for repeated signals hold), then raises
  :class:`toolbox.errors.Interrupted` (exit status 130 for SIGINT, 143 for SIGTERM);
- it also arms a trace function on the running frames (the way a debugger's
  ``set_trace`` does), which raises again at the first Python line after the
  swallowing C call returns, and then disarms itself;
- until the run acknowledges the interrupt (:meth:`InterruptGuard.acknowledge`), a
  watchdog thread re-sends the signal every :attr:`InterruptGuard.repeat_s` seconds,
  in case a raise was swallowed again.

Inside :meth:`InterruptGuard.hold` (writing and swapping in the report) signals are
only recorded, so the files in place are never left half-replaced.
"""
from __future__ import annotations

import _thread
import contextlib
import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Iterator, Optional

from toolbox.errors import Interrupted


class InterruptGuard:
    """Context manager installing the SIGINT/SIGTERM handling described above.

    Outside the main thread (where Python cannot install signal handlers) it does
    nothing. The previous handlers and trace function are restored on exit.

    Parameters
    ----------
    repeat_s : float
        Seconds between re-sent signals while an interrupt is not yet acknowledged.
    """

    def __init__(self, repeat_s: float = 0.5) -> None:
        self.repeat_s = float(repeat_s)
        self.signum: Optional[int] = None
        self._acked = False
        self._holding = False
        self._armed = False
        self._last_raise = 0.0
        self._resend = False
        self._prev_trace: Optional[Callable[..., Any]] = None
        self._old: dict = {}
        self._stop = threading.Event()
        self._dog: Optional[threading.Thread] = None
        self._pid = os.getpid()

    # -- state -----------------------------------------------------------------
    @property
    def signalled(self) -> bool:
        """Whether SIGINT or SIGTERM arrived."""
        return self.signum is not None

    def exception(self) -> Interrupted:
        """The exception that ends the run (its ``exit_status`` is 130 or 143)."""
        return Interrupted(self.signum if self.signum is not None else signal.SIGINT)

    def acknowledge(self) -> None:
        """The run has seen the interrupt: stop raising and re-sending."""
        self._acked = True
        self._disarm()

    @contextlib.contextmanager
    def hold(self) -> Iterator[None]:
        """Record signals without raising while the block runs (for the report's swap)."""
        self._holding = True
        self._disarm()
        try:
            yield
        finally:
            self._holding = False

    # -- machinery -------------------------------------------------------------
    def _handler(self, signum: int, frame: Any) -> None:
        if os.getpid() != self._pid:
            # a child forked during the run (a library's multiprocessing pool) that kept
            # this handler: it ends the way it would without the guard, quietly
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        if self.signum is None or signum == signal.SIGTERM:
            self.signum = signum
        resend, self._resend = self._resend, False
        if self._holding:
            return
        raised: Optional[BaseException] = None
        prev = self._old.get(signum)
        if not resend and callable(prev):
            try:
                prev(signum, frame)  # the command line's handler: its flag, its rules
            except KeyboardInterrupt as exc:
                raised = exc
        if self._acked:
            return
        self._last_raise = time.monotonic()
        exc = raised if isinstance(raised, Interrupted) else self.exception()
        self._arm(frame)  # after making the exception: the tracer must not fire in here
        raise exc

    def _trace(self, frame: Any, event: str, arg: Any) -> Optional[Callable[..., Any]]:
        if self._armed and not self._acked and not self._holding:
            self._disarm()
            raise self.exception()
        return None

    def _arm(self, frame: Any) -> None:
        if self._armed:
            return
        self._armed = True
        self._prev_trace = sys.gettrace()
        fr = frame
        while fr is not None:
            fr.f_trace = self._trace
            fr = fr.f_back
        sys.settrace(self._trace)

    def _disarm(self) -> None:
        if self._armed:
            self._armed = False
            if threading.current_thread() is threading.main_thread():
                sys.settrace(self._prev_trace)

    def _watch(self) -> None:
        while not self._stop.wait(0.05):
            if (self.signum is not None and not self._acked and not self._holding
                    and time.monotonic() - self._last_raise >= self.repeat_s):
                self._last_raise = time.monotonic()
                self._resend = True
                try:
                    _thread.interrupt_main(self.signum)
                except (TypeError, ValueError):  # pragma: no cover - very old Pythons
                    _thread.interrupt_main()

    def __enter__(self) -> "InterruptGuard":
        if threading.current_thread() is not threading.main_thread():
            return self
        self._pid = os.getpid()
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)
        self._dog = threading.Thread(target=self._watch, name="faultcast-interrupt", daemon=True)
        self._dog.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        if self._dog is not None:
            self._dog.join(timeout=1.0)
        self._acked = True
        self._disarm()
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()


__all__ = ["InterruptGuard"]
