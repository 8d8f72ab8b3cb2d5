"""Write the crash lists of the shipped daily histories (``data/crashes_<index>.csv``).

Usage::

    python data/make_crash_lists.py [--out DIR]

Each list is found by :func:`toolbox.markets.crashes.find_daily_crashes` from the shipped
closes (``data/sp500_daily.csv``, ``data/djia_daily.csv``) under two stated definitions
(column ``definition``): ``peak`` (a fall of at least 15% from a peak to the lowest close
within 60 trading days, dated at the peak) and ``epsilon`` (Johansen-Sornette
epsilon-drawdowns with epsilon = 3 standard deviations of daily log returns, deeper than
15%). Rerun it after changing either the data or the definitions; the lists are
generated, never edited by hand.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from toolbox.markets.crashes import CrashRule, find_daily_crashes  # noqa: E402
from toolbox.markets.data import load_index  # noqa: E402

RULES = {"peak": CrashRule(kind="peak", drop=0.15, max_days=60),
         "epsilon": CrashRule(kind="epsilon", drop=0.15, epsilon_sigma=3.0)}


def crash_table(index: str) -> pd.DataFrame:
    s = load_index(index)
    parts = []
    for name, rule in RULES.items():
        c = find_daily_crashes(s, rule)
        c.insert(0, "definition", name)
        parts.append(c)
    df = pd.concat(parts, ignore_index=True)
    for col in ("peak_date", "trough_date"):
        df[col] = pd.to_datetime(df[col]).dt.strftime("%Y-%m-%d")
    return df


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args(argv)
    for index in ("djia", "sp500"):
        df = crash_table(index)
        path = args.out / f"crashes_{index}.csv"
        df.to_csv(path, index=False, float_format="%.6f")
        print(f"{path}: {len(df)} rows ({', '.join(f'{k} {v}' for k, v in df['definition'].value_counts().items())})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
