"""Any CasADi ODE to FMI 2.0 / 3.0 units with Model Exchange and Co-Simulation (embedded solvers).

Public API: OdeModel (describe states, parameters, inputs, outputs, events, charts, options and
computed start values with CasADi symbols), build_fmus / build_fmu (generate C, compile, pack),
load_model ('path/file.py:function' or 'package.module:function'). This package knows no model:
the disk models of beermat_fmi.model are OdeModel descriptions like any user's.
"""

import importlib

#: the public API, each name imported from its module on first use (PEP 562): a command that only finds
#: or compiles FMUs (the compiler, the platforms) does not import CasADi
_LAZY = {"OdeModel": "ode", "load_model": "ode", "build_fmus": "fmu", "build_fmu": "fmu", "load_interface": "fmu",
         "BuildError": "fmu", "FmuInterface": "interface", "Variable": "interface"}

__all__ = ["OdeModel", "build_fmus", "build_fmu", "load_model", "load_interface", "FmuInterface", "Variable",
           "BuildError"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_LAZY))
