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

On top: :func:`write_parquet` (with a run stamp in the file's metadata),
:func:`check_figure_path` / :func:`write_figure` (the format from the name, checked
before any work), :func:`lock_folder` (one run per results folder at a time),
:func:`check_writable_folder` and :func:`summaries_off_stdout`.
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


def write_parquet(df, path: str, flag: str = "--out", index: bool = False,
                  metadata: Optional[dict] = None) -> Path:
    """Write a DataFrame to Parquet with :func:`write_file`; ``metadata`` (a JSON-able
    dict) is stored in the file's schema under the key ``faultcast`` (read it back with
    ``pyarrow.parquet.read_schema(path).metadata[b"faultcast"]``)."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=bool(index))
    if metadata is not None:
        meta = dict(table.schema.metadata or {})
        meta[b"faultcast"] = json.dumps(metadata, sort_keys=True, default=str).encode()
        table = table.replace_schema_metadata(meta)
    return write_file(path, lambda fh: pq.write_table(table, fh), flag=flag, binary=True)


#: figure formats a command writes (matplotlib's names), by file extension
FIGURE_FORMATS = {"png": "png", "pdf": "pdf", "svg": "svg", "eps": "eps", "ps": "ps",
                  "jpg": "jpeg", "jpeg": "jpeg", "tif": "tiff", "tiff": "tiff", "webp": "webp"}


def check_figure_path(path: str, flag: str = "--plot") -> str:
    """The figure format of ``path`` (from its extension; PNG without one), checked
    before any work along with the path itself (:func:`check_output_path`).

    A name without an extension (or a device such as ``/dev/stdout``) gets a PNG under
    exactly that name; an extension that is not an image format (``b.csv``) is refused.
    """
    check_output_path(path, flag)
    name = Path(str(path)).name
    ext = name.rsplit(".", 1)[1].lower() if "." in name.strip(".") else ""
    if not ext or str(path).startswith(("/dev/", "/proc/")):
        return "png"
    if ext not in FIGURE_FORMATS:
        raise InputError(f"{flag} {path}: .{ext} is not an image format; use one of "
                         f"{', '.join('.' + e for e in FIGURE_FORMATS)} (no extension: PNG)")
    return FIGURE_FORMATS[ext]


def write_figure(fig, path: str, flag: str = "--plot", dpi: int = 110) -> Path:
    """Save a matplotlib figure with :func:`write_file` in the format
    :func:`check_figure_path` gives (the file written is ``path`` itself)."""
    fmt = check_figure_path(path, flag)
    return write_file(path, lambda fh: fig.savefig(fh, format=fmt, dpi=dpi), flag=flag,
                      binary=True)


# --------------------------------------------------------------------------- folder lock
class FolderBusy(InputError):
    """Another running process holds the folder (see :func:`lock_folder`)."""


#: this process's locks: resolved folder -> (open lock file, how many holders)
_LOCKS: dict = {}
LOCK_NAME = ".lock"


def lock_folder(path, flag: str = "--out") -> Path:
    """Hold an exclusive lock on the results folder ``path`` (created if needed) until
    :func:`unlock_folder` or the end of the process, whatever ends it (the kernel drops
    the lock of a killed process: no stale locks).

    A second process asking for the same folder gets :class:`FolderBusy` (an
    :class:`~toolbox.errors.InputError`: one line, exit status 2) naming the holder's
    process id; the same process may ask again (the lock counts its holders). The lock
    is the file ``.lock`` in the folder, which readers of the folder ignore.
    """
    import fcntl

    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{flag} {path}: cannot create the folder: {exc.strerror or exc}") from None
    key = os.path.realpath(p)
    held = _LOCKS.get(key)
    if held is not None:
        _LOCKS[key] = (held[0], held[1] + 1)
        return p
    lock = p / LOCK_NAME
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise InputError(f"{flag} {path}: the folder is not writable ({exc.strerror or exc})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        try:
            pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        except OSError:
            pid = "?"
        os.close(fd)
        raise FolderBusy(f"{flag} {path} is in use by another run (process {pid}); wait for "
                         f"it to end or give another folder") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _LOCKS[key] = (fd, 1)
    return p


def refuse_if_busy(path, flag: str = "--out") -> None:
    """:class:`FolderBusy` when another process holds :func:`lock_folder` on ``path``
    (a check before any work; the lock itself is what guarantees one run a folder)."""
    import fcntl

    lock = Path(path) / LOCK_NAME
    if os.path.realpath(Path(path)) in _LOCKS or not lock.is_file():
        return
    try:
        fd = os.open(lock, os.O_RDONLY)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        raise FolderBusy(f"{flag} {path} is in use by another run (process {pid}); wait for "
                         f"it to end or give another folder") from None
    finally:
        os.close(fd)            # releases the test lock, if taken


def unlock_folder(path) -> None:
    """Release one hold of :func:`lock_folder` on ``path`` (the lock goes with the last)."""
    key = os.path.realpath(Path(path))
    held = _LOCKS.get(key)
    if held is None:
        return
    fd, n = held
    if n > 1:
        _LOCKS[key] = (fd, n - 1)
        return
    del _LOCKS[key]
    try:
        os.close(fd)            # closing the file drops the flock
    except OSError:  # pragma: no cover
        pass


def check_writable_folder(path, flag: str = "--out") -> None:
    """Before any work: a file can really be written in folder ``path`` (created for the
    check and removed again when it did not exist). A read-only or missing place is an
    :class:`~toolbox.errors.InputError` now rather than an error after a long run."""
    import tempfile

    p = Path(path)
    made = []
    try:
        for q in reversed([p, *p.parents]):
            if not q.exists():
                q.mkdir()
                made.append(q)
        fd, probe = tempfile.mkstemp(prefix=".probe-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"{flag} {path}: cannot write there ({exc.strerror or exc})") from None
    finally:
        for q in reversed(made):
            try:
                q.rmdir()
            except OSError:
                pass


def summaries_off_stdout(cmd, dests=("out", "save", "csv")):
    """A command handler whose printed summary goes to stderr when one of its output
    files (the flags ``dests``) is this process's stdout (``--out /dev/stdout``), so the
    file on stdout is not followed by text."""
    import contextlib
    import functools
    import sys

    @functools.wraps(cmd)
    def run(args):
        if any(is_stdout(getattr(args, d, None)) for d in dests):
            with contextlib.redirect_stdout(sys.stderr):
                return cmd(args)
        return cmd(args)

    return run


__all__ += ["write_parquet", "check_figure_path", "write_figure", "lock_folder",
            "unlock_folder", "refuse_if_busy", "FolderBusy", "check_writable_folder",
            "summaries_off_stdout"]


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
