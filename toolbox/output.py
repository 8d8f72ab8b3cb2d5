"""Writing output files safely: one writer for every file a command produces.

:func:`write_file` (and :func:`write_csv` on top of it) guarantees:

* a regular file (or a new one) is written to a temporary file beside it and renamed
  over it only when the whole content is written and flushed, so a failed or
  interrupted run never replaces a good file and never leaves a half-written one;
* the temporary file is removed on every exit path (errors, ``KeyboardInterrupt``,
  SIGTERM turned into an exception by :mod:`toolbox.interrupt`);
* a symlink is written *through*: its target is replaced, the link stays a link;
* an existing file keeps its permission bits; a new file gets ``0666 & ~umask``
  (like any program that creates a file);
* character devices, FIFOs and paths under ``/dev`` (``/dev/stdout``, ``/dev/null``, a
  named pipe) are written directly, since that is what the user asked for (with
  ``/dev/stdout`` the command's summary line goes to stderr); other kinds of target
  (folders, sockets, block devices) are refused;
* a full device (``/dev/full``, a full disk) is an :class:`~toolbox.errors.OutputError`
  with a one-line "no space left" message (exit status 2 on the command line).

:func:`check_output_path` runs the same checks before any work, so a command fails at
once rather than after a long computation.
"""
from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import Callable, IO, Optional

from toolbox.errors import InputError, OutputError

__all__ = ["check_output_path", "check_table_path", "write_file", "write_csv", "write_table",
           "write_text", "is_stdout"]


def is_stdout(path) -> bool:
    """True when ``path`` names this process's standard output."""
    if path is None or str(path) == "":
        return False
    if str(path) in ("/dev/stdout", "/proc/self/fd/1", "/dev/fd/1"):
        return True
    try:
        return os.path.samestat(os.stat(path), os.fstat(1))
    except (OSError, ValueError):
        return False


def _resolve(path: str, flag: str) -> Path:
    if path is None or str(path).strip() == "":
        raise InputError(f"{flag} needs a file name (got an empty one)")
    if str(path).startswith(("/dev/", "/proc/")):
        return Path(path)       # /dev/stdout may resolve to "pipe:[...]": keep it as given
    return Path(os.path.realpath(os.path.expanduser(str(path))))


def _direct(target: Path) -> bool:
    """True for targets written in place (character devices, FIFOs)."""
    try:
        st = os.stat(target)
    except FileNotFoundError:
        return False
    return stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode)


def check_output_path(path: str, flag: str = "--out") -> Path:
    """Fail early (before any work) when ``path`` cannot take an output file.

    Returns the resolved target (symlinks followed).
    """
    target = _resolve(path, flag)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise InputError(f"{flag} {path} is a folder; give a file name")
        if stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode):
            if not os.access(target, os.W_OK):
                raise InputError(f"{flag} {path} is not writable")
            return target
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{flag} {path} is not a regular file (a socket or block "
                             f"device); give a file name")
        if not os.access(target, os.W_OK):
            raise InputError(f"{flag} {path} is not writable")
    parent = target.parent
    if not parent.is_dir():
        raise InputError(f"{flag} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {path}: folder {parent} is not writable")
    return target


def _no_space(path: str, exc: OSError) -> OutputError:
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return OutputError(f"cannot write {path}: no space left on the device")
    return OutputError(f"cannot write {path}: {exc.strerror or exc}")


def write_file(path: str, write: Callable[[IO], None], *, flag: str = "--out",
               binary: bool = False) -> Path:
    """Write a file through ``write(handle)``, safely (see the module docstring).

    Parameters
    ----------
    path : str
        Destination (a file, a symlink to one, a new name, or a device/FIFO).
    write : callable
        Called once with an open handle (text with ``newline=""`` unless ``binary``).
    flag : str
        The command-line flag named in error messages.

    Returns
    -------
    Path
        The file actually written (the symlink's target for a symlink).
    """
    target = check_output_path(path, flag)
    mode = "wb" if binary else "w"
    kw = {} if binary else {"newline": "", "encoding": "utf-8"}
    # /dev/stdout and friends resolve to whatever fd 1 is (a pipe, a terminal, or the
    # file the shell opened): always written in place, never replaced
    if _direct(target) or str(path).startswith(("/dev/", "/proc/")):
        try:
            with open(target, mode, **kw) as fh:
                write(fh)
        except OSError as exc:
            raise _no_space(path, exc) from None
        return target
    try:
        old_mode = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        old_mode = None
    tmp = target.parent / f".{target.name}.{os.getpid()}.tmp"
    fd = None
    try:
        try:
            # 0o666 is filtered by the umask, as for any newly created file
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            os.unlink(tmp)
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except OSError as exc:
            raise _no_space(path, exc) from None
        fh = os.fdopen(fd, mode, **kw)
        fd = None
        try:
            with fh:
                write(fh)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            raise _no_space(path, exc) from None
        if old_mode is not None:
            os.chmod(tmp, old_mode)
        os.replace(tmp, target)
    finally:
        if fd is not None:
            os.close(fd)
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
    return target


def write_csv(df, path: str, flag: str = "--out", float_format: Optional[str] = "%.10g",
              **to_csv) -> Path:
    """Write a DataFrame to CSV with :func:`write_file`."""
    return write_file(path, lambda fh: df.to_csv(fh, float_format=float_format, **to_csv),
                      flag=flag)


def write_text(text: str, path: str, flag: str = "--out") -> Path:
    """Write a string with :func:`write_file`."""
    return write_file(path, lambda fh: fh.write(text), flag=flag)


#: file-name endings of :func:`write_table`'s two formats
TABLE_SUFFIXES = {".csv": "csv", ".parquet": "parquet"}


def table_format(path: str, flag: str = "--save") -> str:
    """``"csv"`` or ``"parquet"`` from a table file's name (``--save FILE``).

    A ``.parquet`` name is Parquet; a ``.csv`` name, a name without an ending and a
    device or pipe (``/dev/stdout``) are CSV; any other ending is refused, naming both.
    """
    if path is None or str(path).strip() == "":
        raise InputError(f"{flag} needs a file name (got an empty one)")
    p = str(path)
    if p.startswith(("/dev/", "/proc/")) or _direct(Path(p)):
        return "csv"
    suffix = Path(p).suffix.lower()
    if suffix == "":
        return "csv"
    if suffix not in TABLE_SUFFIXES:
        raise InputError(f"{flag} {path}: a table is written as .csv or .parquet (by the "
                         f"file's ending), not {suffix}")
    return TABLE_SUFFIXES[suffix]


def check_table_path(path: str, flag: str = "--save") -> Path:
    """:func:`check_output_path` plus the format check of :func:`table_format`."""
    table_format(path, flag)
    return check_output_path(path, flag)


def write_table(df, path: str, flag: str = "--save", float_format: Optional[str] = "%.10g",
                **to_csv) -> Path:
    """Write a DataFrame as CSV or Parquet (by the name's ending, :func:`table_format`)
    with :func:`write_file`; the index is kept in both."""
    if table_format(path, flag) == "parquet":
        return write_file(path, lambda fh: df.to_parquet(fh, index=True), flag=flag,
                          binary=True)
    return write_csv(df, path, flag, float_format=float_format, **to_csv)
