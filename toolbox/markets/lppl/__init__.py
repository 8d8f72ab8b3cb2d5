"""LPPL fits (history step: the module moves here before it is split by stage)."""
from toolbox.markets.lppl.lppls import *  # noqa: F401,F403
