"""Flight logs: the recorded-flight format (:mod:`toolbox.flightlog.format`), its
conversion to what a design sees (:mod:`toolbox.flightlog.convert`), and calibration,
detection and scoring on logs (:mod:`toolbox.flightlog.fdi`)."""
from toolbox.flightlog.format import (FlightLog, LogLabel, read_log, read_logs,  # noqa: F401
                                      write_log)
