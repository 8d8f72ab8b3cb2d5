"""The reproduce run's interrupt guard and processes forked under it."""
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent('''
    import multiprocessing as mp, time
    from toolbox.report.interrupt import InterruptGuard

    def nap(x):
        time.sleep(5)
        return x

    if __name__ == "__main__":
        with InterruptGuard() as guard:
            pool = mp.get_context("fork").Pool(2)
            pool.map_async(nap, range(4))
            time.sleep(0.5)
            pool.terminate()   # SIGTERM to the workers, which inherited the guard's handler
            pool.join()
            print("main carried on", guard.signalled)
''')


def test_children_forked_under_the_guard_end_quietly_on_sigterm():
    r = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True, text=True, timeout=60,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "main carried on False"  # the parent was not interrupted
    assert "Traceback" not in r.stderr and "Interrupted" not in r.stderr, r.stderr
