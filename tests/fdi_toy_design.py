"""The verdicts of the toy designs the benchmark tests register: an alarm whenever a
measured surface position departs from its command by more than a limit, called a jam at
the last measured position."""
import numpy as np

from toolbox.fdi.benchmark.design import Verdict


def position_gap_verdicts(batch, position_column: int, command_column: int = 1,
                          limit_deg: float = 2.0, fault: str = "elevator:jam"):
    """One :class:`Verdict` per run of ``batch``: the up-crossings of
    ``|command - measured position| > limit_deg`` are the alarms."""
    out = []
    for i in range(batch.runs):
        n = batch.valid_steps[i]
        pos = batch.measurements[i, :n, position_column]
        above = np.abs(batch.commands[i, :n, command_column] - pos) > limit_deg
        up = np.flatnonzero(above & ~np.r_[False, above[:-1]])
        starts = tuple(float(t) for t in batch.time_s[up])
        out.append(Verdict(starts, fault if starts else None,
                           float(pos[-1]) if starts else None))
    return out
