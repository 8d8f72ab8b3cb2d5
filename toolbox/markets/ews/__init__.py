"""Early warning system (history step: the module moves here before it is split by stage)."""
from toolbox.markets.ews.evaluation import *  # noqa: F401,F403
