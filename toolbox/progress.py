"""Progress bars for long runs, drawn by tqdm on stderr.

A bar is drawn only when stderr is a terminal (or when forced with ``enabled=True``), so
``--json`` output on stdout and captured logs stay clean. :class:`Progress` is the one
interface the toolbox uses (a context manager counting finished units), so every bar
looks the same.
"""
from __future__ import annotations

import sys
from typing import Iterable, Iterator, Optional, TypeVar

T = TypeVar("T")

__all__ = ["Progress", "track", "suppress"]

#: set in worker processes: only the parent draws (a bar per worker would be drawn twice)
_SUPPRESSED = {"on": False}


def suppress(on: bool = True) -> None:
    """Never draw in this process (worker processes, ``--json`` and ``--no-progress``
    runs call it); ``suppress(False)`` allows bars again."""
    _SUPPRESSED["on"] = bool(on)


class Progress:
    """Context manager counting finished work units.

    Parameters
    ----------
    total : int
        Number of units expected (runs, fits, grid points...).
    desc : str
        Label printed before the bar.
    enabled : bool or None
        ``None`` draws only if the stream (stderr) is a terminal.
    stream : file, optional
        Where to draw (default: stderr).
    unit : str
        Name of a unit in the rate display.
    """

    def __init__(self, total: int, desc: str = "", enabled: Optional[bool] = None,
                 stream=None, unit: str = "it"):
        self.total = max(int(total), 0)
        self.desc = desc
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.enabled = bool(enabled) and not _SUPPRESSED["on"]
        self.unit = unit
        self.done = 0
        self._bar = None

    def __enter__(self) -> "Progress":
        if self.enabled:
            import os

            from tqdm import tqdm

            try:
                cols, rows = os.get_terminal_size(self.stream.fileno())
            except (AttributeError, OSError, ValueError):
                cols, rows = 0, 0
            # a terminal that reports no size (0 x 0) would hide tqdm's bar entirely
            size = {"dynamic_ncols": True} if cols > 0 else {"ncols": 100}
            if rows <= 0:
                size["nrows"] = 24
            self._bar = tqdm(total=self.total, desc=self.desc or None, file=self.stream,
                             unit=self.unit, leave=True, mininterval=0.2, smoothing=0.1,
                             **size)
        return self

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def update(self, n: int = 1) -> None:
        self.done += int(n)
        if self._bar is not None and n:
            self._bar.update(int(n))


def track(items: Iterable[T], total: Optional[int] = None, desc: str = "",
          enabled: Optional[bool] = None) -> Iterator[T]:
    """Iterate over ``items`` while drawing a progress bar."""
    if total is None:
        try:
            total = len(items)  # type: ignore[arg-type]
        except TypeError:
            total = 0
    with Progress(total, desc, enabled) as bar:
        for item in items:
            yield item
            bar.update()
