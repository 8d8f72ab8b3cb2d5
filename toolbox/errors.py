"""Named exceptions. Every error the library raises on bad input derives from
:class:`FaultcastError`; the command line turns them into a one-line message and exit 2."""


class FaultcastError(Exception):
    """Base class of all faultcast errors."""


class InputError(FaultcastError, ValueError):
    """An argument is out of range, of the wrong shape or inconsistent."""


class TrimError(FaultcastError):
    """A flight condition cannot be trimmed; the message names the binding limit."""


class DataError(FaultcastError, ValueError):
    """A data file or series is malformed (the message names the row or column)."""


class FitError(FaultcastError):
    """An estimation problem cannot be posed or solved (window too short, ...)."""


class OutputError(FaultcastError, OSError):
    """An output file cannot be written (no space left, not writable...)."""


class SimulationError(InputError):
    """A simulation left the model's valid range or diverged; the message names the
    time, the variable and the limit."""


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived (see :mod:`toolbox.interrupt`); ``signum`` says which.
    A ``KeyboardInterrupt`` (not a :class:`FaultcastError`), so no handler of bad input
    swallows it."""

    def __init__(self, signum: int = 2):
        super().__init__(f"interrupted by signal {signum}")
        self.signum = int(signum)

    @property
    def exit_status(self) -> int:
        return 128 + self.signum
