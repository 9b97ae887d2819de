"""The disk models: the full model and the effective theory as OdeModel descriptions (``full.model``,
``effective.model``), their equations in CasADi, parameters, presets, the paper's numbers and the
derivation checks. The CasADi parts load on first use, so the parameters, presets and the paper's
numbers import without CasADi."""

import importlib

from .parameters import (Aerodynamics, Disk, EffectiveConstants, EffectiveInitialConditions,
                         EffectiveParameters, Environment, FullParameters, InitialConditions,
                         ParameterError, Torque)
from .presets import PRESETS, disk, preset

#: the disk models by name: the reference load_model takes ('package.module:function')
MODELS = {"full": "beermat_fmi.model.full:model", "effective": "beermat_fmi.model.effective:model"}

#: names exported from the CasADi modules, loaded on first use
_LAZY = {**{name: "rigid_body" for name in ("INPUT_NAMES", "OUTPUT_NAMES", "PARAMETER_NAMES", "STATE_NAMES",
                                             "FullModel", "full_model")},
         **{name: "charts" for name in ("SWITCH_THRESHOLD", "best_chart", "change_chart", "chart_change",
                                        "initial_state", "select_chart")}}

__all__ = [
    "Aerodynamics", "Disk", "EffectiveConstants", "EffectiveInitialConditions",
    "EffectiveParameters", "Environment", "FullParameters", "InitialConditions",
    "ParameterError", "Torque", "MODELS", "PRESETS", "disk", "preset", *_LAZY,
]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
