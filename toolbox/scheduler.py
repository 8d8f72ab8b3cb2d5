"""Connecting to a dask scheduler without hanging: :func:`connect_scheduler`.

A ``distributed.Client`` pointed at something that is not a dask scheduler can wait for
ever (a web server that waits for a request) or read a garbage length and try to
allocate it (a service that greets with text); SIGINT and SIGTERM are not seen while the
main thread waits in its connect loop. :func:`connect_scheduler` first probes a
``tcp://`` address with plain sockets in short slices: a dask server greets every new
connection with its handshake, one length-prefixed frame, so anything else is refused
with one line within the timeout, and a signal ends the wait at once.
"""
from __future__ import annotations

import errno
import os
from typing import Callable, Optional

from toolbox import interrupt
from toolbox.errors import InputError

__all__ = ["connect_scheduler", "SCHEDULER_TIMEOUT_S"]

#: seconds a command waits for a dask scheduler to answer before giving up
SCHEDULER_TIMEOUT_S = 10.0
#: the largest greeting a dask scheduler sends (its handshake is a few hundred bytes)
_MAX_GREETING = 1 << 16


def _parse_address(address: str, flag: str):
    import re

    text = str(address or "").strip()
    m = re.fullmatch(r"(?:tcp://)?(\[[0-9a-fA-F:.]+\]|[^:/\s\[\]]+):(\d{1,5})/?", text)
    if not m:
        raise InputError(f"{flag} {address!r} is not a scheduler address (tcp://HOST:PORT)")
    host, port = m.group(1).strip("[]"), int(m.group(2))
    if not 0 < port < 65536:
        raise InputError(f"{flag} {address}: port {port} is not a TCP port (1..65535)")
    return host, port


def _probe_scheduler(address: str, deadline: float, flag: str, poll,
                     timeout_s: float = SCHEDULER_TIMEOUT_S) -> None:
    """Check that a dask scheduler answers at ``address`` before a Client is made.

    A dask server greets every new connection with its handshake (one length-prefixed
    frame); anything else (a web server waiting for a request, a service that sends
    text, a closed port) is refused here with one line, within the deadline. The waits
    are short slices, so SIGINT/SIGTERM end them at once.
    """
    import socket
    import struct
    import time

    host, port = _parse_address(address, flag)

    def left() -> float:
        interrupt.check()
        if poll is not None:
            poll()
        return deadline - time.monotonic()

    def fail(why: str):
        raise InputError(f"{flag} {address}: {why}; start a dask scheduler there "
                         f"(dask scheduler --port {port}) or give its address")

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        fail(f"unknown host {host!r} ({exc.strerror or exc})")
    sock = None
    last = None
    for family, kind, proto, _, addr in infos:
        sock = socket.socket(family, kind, proto)
        sock.setblocking(False)
        try:
            err = sock.connect_ex(addr)
            while err in (errno.EINPROGRESS, errno.EALREADY, errno.EWOULDBLOCK, errno.EINTR):
                t = left()
                if t <= 0:
                    sock.close()
                    fail(f"no answer within {timeout_s:g} s")
                import select

                _, w, _ = select.select([], [sock], [], min(0.2, t))
                if w:
                    err = sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
                    break
            if err == 0:
                break
            last = os.strerror(err)
        except BaseException:
            sock.close()
            raise
        sock.close()
        sock = None
    if sock is None:
        fail(f"cannot connect ({last or 'refused'})")
    try:
        buf = b""
        need = 8
        import select

        while len(buf) < need:
            t = left()
            if t <= 0:
                fail(f"something answers but sends no dask handshake within "
                     f"{SCHEDULER_TIMEOUT_S:g} s (not a dask scheduler)")
            r, _, _ = select.select([sock], [], [], min(0.2, t))
            if not r:
                continue
            try:
                got = sock.recv(need - len(buf))
            except (BlockingIOError, InterruptedError):
                continue
            except OSError as exc:
                fail(f"the connection failed ({exc.strerror or exc})")
            if not got:
                fail("the other end closed the connection without a dask handshake "
                     "(not a dask scheduler)")
            buf += got
            if need == 8 and len(buf) == 8:
                (n,) = struct.unpack("<Q", buf)
                if not 0 < n <= _MAX_GREETING:
                    fail("what answers is not a dask scheduler (its first bytes are not a "
                         "dask message)")
                need = 8 + n
        if b"compression" not in buf[8:]:
            fail("what answers is not a dask scheduler (no dask handshake)")
    finally:
        sock.close()


def connect_scheduler(address: str, flag: str = "--scheduler",
                      timeout_s: float = None, poll: Optional[Callable[[], None]] = None):
    """A ``distributed.Client`` on the dask scheduler at ``address`` (``tcp://HOST:PORT``).

    The address is probed first (:func:`_probe_scheduler`): a closed port, a host that
    does not answer, or a server that is not a dask scheduler is an
    :class:`~toolbox.errors.InputError` (one line, exit status 2 on the command line)
    within ``timeout_s`` (default :data:`SCHEDULER_TIMEOUT_S`), never a hang; SIGINT and
    SIGTERM end the wait at once. ``poll`` (optional) is called while waiting, for
    callers whose signal handlers only set a flag (it raises to stop).
    """
    import time

    try:
        import distributed
    except ImportError:
        raise InputError(f"{flag} needs dask.distributed (pip install distributed)") from None
    timeout_s = SCHEDULER_TIMEOUT_S if timeout_s is None else float(timeout_s)
    deadline = time.monotonic() + timeout_s
    text = str(address or "").strip()
    if "://" in text and not text.startswith("tcp://"):
        full = text    # inproc://, tls://, ws://: the Client's own timeout applies
    else:
        _probe_scheduler(text, deadline, flag, poll, timeout_s)
        host, port = _parse_address(text, flag)
        full = f"tcp://{'[' + host + ']' if ':' in host else host}:{port}"
    try:
        return distributed.Client(full, timeout=max(1.0, deadline - time.monotonic()))
    except (OSError, TimeoutError, ValueError) as exc:
        why = " ".join(str(exc).split())
        raise InputError(f"{flag} {address}: cannot reach a dask scheduler there "
                         f"({why})") from None


