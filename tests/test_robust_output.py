"""Output files: one safe writer (toolbox.output) behind every --out / --csv."""
import os
import signal
import socket
import stat
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from toolbox.cli import main
from toolbox.errors import InputError, OutputError
from toolbox.output import check_output_path, write_csv, write_file

ROOT = Path(__file__).resolve().parents[1]
FRAME = pd.DataFrame({"a": [1.5, 2.25], "b": [3.5, -4.125]})


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def tmp_leftovers(folder: Path):
    return [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_symlink_is_written_through(tmp_path):
    target = tmp_path / "target.csv"
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    write_csv(FRAME, str(link))
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert pd.read_csv(target, index_col=0).equals(FRAME)


def test_existing_mode_kept_and_new_files_follow_the_umask(tmp_path):
    f = tmp_path / "perm.csv"
    f.write_text("x\n")
    os.chmod(f, 0o664)
    write_csv(FRAME, str(f))
    assert stat.S_IMODE(f.stat().st_mode) == 0o664
    old = os.umask(0o002)
    try:
        write_csv(FRAME, str(tmp_path / "new.csv"))
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "new.csv").stat().st_mode) == 0o664


def test_failed_write_keeps_the_good_file_and_leaves_no_temporary(tmp_path):
    f = tmp_path / "keep.csv"
    f.write_text("good\n")

    def broken(fh):
        fh.write("half")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        write_file(str(f), broken)
    assert f.read_text() == "good\n" and tmp_leftovers(tmp_path) == []


def test_fifo_is_written_directly_and_sockets_refused(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(open(fifo).read()))
    reader.start()
    write_csv(FRAME, str(fifo))
    reader.join(5)
    assert stat.S_ISFIFO(fifo.stat().st_mode) and got and got[0].startswith(",a,b")
    sock_path = tmp_path / "s.sock"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(sock_path))
    try:
        with pytest.raises(InputError, match="not a regular file"):
            check_output_path(str(sock_path))
    finally:
        s.close()
    with pytest.raises(InputError, match="folder"):
        check_output_path(str(tmp_path))


def test_dev_full_is_a_one_line_no_space_error(capsys):
    with pytest.raises(OutputError, match="no space"):
        write_csv(FRAME, "/dev/full")
    rc, out, err = run(capsys, "simulate", "--duration", "0.5", "--save", "/dev/full")
    assert rc == 2 and "no space" in err and err.count("\n") == 1
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)   # the device is still a device


def test_empty_csv_name_is_refused_like_empty_out(capsys):
    rc, _, err = run(capsys, "fdi", "study", "--runs", "1", "--save", "")
    assert rc == 2 and "--save needs a file name" in err
    rc, _, err = run(capsys, "simulate", "--save", "")
    assert rc == 2 and "--save needs a file name" in err


def test_sigterm_during_a_write_leaves_no_temporary_and_the_old_file(tmp_path):
    keep = tmp_path / "keep.csv"
    keep.write_text("good\n")
    script = textwrap.dedent(f"""
        import sys, time
        from toolbox import interrupt
        from toolbox.output import write_file
        interrupt.install()
        def slow(fh):
            fh.write("x" * 1000000)
            print("writing", flush=True)
            time.sleep(30)
        try:
            write_file({str(keep)!r}, slow)
        except KeyboardInterrupt as exc:
            sys.exit(exc.exit_status)
    """)
    p = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, stdout=subprocess.PIPE,
                         text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert p.stdout.readline().strip() == "writing"
    p.send_signal(signal.SIGTERM)
    assert p.wait(10) == 143
    assert keep.read_text() == "good\n" and tmp_leftovers(tmp_path) == []


def test_dev_stdout_is_written_in_place(tmp_path):
    cmd = [sys.executable, "-m", "toolbox", "simulate", "--duration", "0.05", "--save",
           "/dev/stdout"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    piped = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    assert piped.returncode == 0 and piped.stdout.startswith("time_s,")
    assert len(piped.stdout.splitlines()) == 7 and "wrote 6 rows" in piped.stderr
    f = tmp_path / "redirected.csv"
    with open(f, "w") as fh:                     # the shell's `> redirected.csv`
        rc = subprocess.run(cmd, cwd=ROOT, env=env, stdout=fh, stderr=subprocess.PIPE).returncode
    assert rc == 0 and f.read_text().startswith("time_s,") and tmp_leftovers(tmp_path) == []
