"""The Stevens & Lewis nonlinear F-16 (University of Minnesota nlplant, lo-fi and hi-fi).

>>> from models.f16 import F16Model
>>> model = F16Model()                   # thrust in lbf, xcg 0.30, actuators on, lo-fi
>>> true_aircraft = F16Model(aero="hifi")   # NASA TP-1538 tables, dynamic flap
"""
from models.f16.model import (AERO_MODELS, ENGINES, LEF_MODES, LEF_STATE_NAMES, N_CHANNELS,
                              N_FAULT, NO_FAULT, OUTPUT_NAMES, OUTPUT_UNITS, STATE_NAMES,
                              STATE_UNITS, F16Model, get_model)
from models.f16.parameters import NLPLANT_ACTUATORS, ActuatorChannel, F16Parameters

__all__ = ["F16Model", "F16Parameters", "ActuatorChannel", "get_model", "ENGINES",
           "AERO_MODELS", "LEF_MODES", "LEF_STATE_NAMES", "STATE_NAMES", "STATE_UNITS", "OUTPUT_NAMES", "OUTPUT_UNITS", "N_CHANNELS",
           "N_FAULT", "NO_FAULT", "NLPLANT_ACTUATORS"]
