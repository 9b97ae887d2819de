"""Any CasADi ODE to FMI 2.0 / 3.0 units with Model Exchange and Co-Simulation (embedded solvers).

Public API: OdeModel (describe states, parameters, inputs, outputs, events, charts, options and
computed start values with CasADi symbols), build_fmus / build_fmu (generate C, compile, pack),
load_model ('path/file.py:function' or 'package.module:function'). This package knows no model:
the disk models of beermat_fmi.model are OdeModel descriptions like any user's.
"""

from .fmu import BuildError, build_fmu, build_fmus, load_interface
from .interface import FmuInterface, Variable
from .ode import OdeModel, load_model

__all__ = ["OdeModel", "build_fmus", "build_fmu", "load_model", "load_interface", "FmuInterface", "Variable",
           "BuildError"]
