"""The disk dynamics in CasADi: the full model, the effective theory, parameters and checks."""

from .parameters import (Aerodynamics, Disk, EffectiveConstants, EffectiveInitialConditions,
                         EffectiveParameters, Environment, FullParameters, InitialConditions,
                         ParameterError, Torque)
from .presets import PRESETS, disk, preset
#: the disk models by name: the reference load_model takes ('package.module:function')
MODELS = {"full": "beermat_fmi.model.full:model", "effective": "beermat_fmi.model.effective:model"}

from .full import (INPUT_NAMES, OUTPUT_NAMES, PARAMETER_NAMES, STATE_NAMES, FullModel,
                   full_model)
from .charts import (SWITCH_THRESHOLD, best_chart, change_chart, chart_change, initial_state,
                     select_chart)

__all__ = [
    "Aerodynamics", "Disk", "EffectiveConstants", "EffectiveInitialConditions",
    "EffectiveParameters", "Environment", "FullParameters", "InitialConditions",
    "ParameterError", "Torque", "MODELS", "PRESETS", "disk", "preset", "INPUT_NAMES", "OUTPUT_NAMES",
    "PARAMETER_NAMES", "STATE_NAMES", "FullModel", "full_model", "SWITCH_THRESHOLD",
    "best_chart", "change_chart", "chart_change", "initial_state", "select_chart",
]
