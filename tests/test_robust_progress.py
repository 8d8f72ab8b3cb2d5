"""Progress: tqdm bars, silent off a terminal and with --json, counting runs."""
import io

import toolbox.fdi.thesis.campaign as c
from toolbox.fdi.thesis import synthetic as syn
from toolbox import progress
from toolbox.progress import Progress


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_silent_off_a_terminal_and_drawn_by_tqdm_on_one():
    quiet = io.StringIO()
    with Progress(5, "runs", stream=quiet) as bar:
        bar.update(5)
    assert quiet.getvalue() == "" and not bar.enabled
    tty = FakeTTY()
    with Progress(4, "runs", stream=tty) as bar:
        bar.update(0)          # nothing done yet: no "eta nan"
        bar.update(4)
    text = tty.getvalue()
    assert "4/4" in text and "nan" not in text.lower()
    assert text.rstrip().count("\n") == 0      # one bar line, redrawn in place (\r)


def test_suppressed_bars_never_draw():
    progress.suppress(True)
    try:
        tty = FakeTTY()
        with Progress(3, stream=tty, enabled=True) as bar:
            bar.update(3)
        assert tty.getvalue() == ""
    finally:
        progress.suppress(False)


def test_campaign_bar_counts_runs_not_tasks(capsys):
    specs = c.fault_free_specs(3, 7, duration_s=12.0)
    c.run_campaign(syn.synthetic_run_batch, specs, batch_size=3, workers=1, progress=True,
                   desc="fault runs")
    err = capsys.readouterr().err
    assert "7/7" in err and "3/3" not in err
