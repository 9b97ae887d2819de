"""The full 12-state model of a flying spinning disk as an OdeModel: the FMU ``BeerMat``.

``model()`` describes it with the public builder (beermat_fmi.fmu_build.OdeModel): the
parameters of FullParameters, the initial conditions of InitialConditions (the axis in the z
chart, as initial parameters), the three coordinate charts with their transition maps and
chart rule (model.charts), the floor z = 0 as a switchable stop event, the wind as inputs and
the laminar damping's two forms as the option ``laminar``. The equations are those of
model.rigid_body, whose names this module re-exports.
"""

from __future__ import annotations

import casadi as ca

from beermat_fmi.fmu_build.ode import OdeModel

from . import charts
from .geometry import axis_frame
from .floor import FLOOR_NOTES, declare_floor
from .icon import icon_png
from .parameters import Aerodynamics, Disk, Environment, InitialConditions, Torque, declare
from .rigid_body import (EXTENSIONS, INPUT_NAMES, LAMINAR_FORMS, OUTPUT_NAMES, PARAMETER_NAMES, STATE_NAMES,
                         FullModel, Symbols, extension_parameters, full_model, laminar_form, outputs_expression,
                         rhs_expression)

__all__ = ["model", "EXTENSIONS", "INPUT_NAMES", "LAMINAR_FORMS", "OUTPUT_NAMES", "PARAMETER_NAMES", "STATE_NAMES",
           "FullModel", "Symbols", "extension_parameters", "full_model", "laminar_form"]

DESCRIPTION = ("Flying spinning thin disk: the full 12-state rigid-body model of Ostmeyer, Schuermann, Urbach, "
               "Eur. Phys. J. Plus 136, 769 (2021)")
#: (unit, description, nominal) of each state
STATES = {"x": ("m", "position x (initial flight direction)", None), "y": ("m", "position y (sideways)", None),
          "z": ("m", "height", None), "theta": ("rad", "polar angle of the axis D in the current chart", None),
          "phi": ("rad", "azimuth of D in the current chart", None), "psi": ("rad", "rotation angle about D", None),
          "vx": ("m/s", "velocity x", 5.0), "vy": ("m/s", "velocity y", 1.0), "vz": ("m/s", "velocity z", 1.0),
          "p_theta": ("rad/s", "rate of theta", 10.0), "p_phi": ("rad/s", "rate of phi", 10.0),
          "p_psi": ("rad/s", "rate of psi", 50.0)}
#: the states that are outputs too
STATE_OUTPUTS = ("x", "y", "z", "vx", "vy", "vz")
OUTPUTS = {"Dx": ("", "symmetry axis D, x"), "Dy": ("", "symmetry axis D, y"), "Dz": ("", "symmetry axis D, z"),
           "spin": ("rad/s", "angular velocity about D"), "alpha": ("rad", "angle of attack (0 .. pi/2)"),
           "backspin_angle": ("rad", "angle between the spin axis and the backspin axis -e_z x v_h")}
LAMINAR_DESCRIPTION = (
    "laminar damping: invariant (torque, chart-free; default) or paper (the appendix literally; not a torque, so "
    "its flight depends on where the charts switch, see 'beermat-fmi check'; Model Exchange changes chart at "
    "chart_indicator's state event, where the importer locates it, or at its steps if it handles none; "
    "Co-Simulation after the embedded solver's step past the boundary, not located)")


def _declare_charts(m: OdeModel, s: Symbols, x) -> None:
    theta, phi = s.state("theta"), s.state("phi")
    boundary = charts.chart_boundary(theta)
    best = {k: charts.chart_rule()(axis_frame(theta, phi, k)[0], 0, -1.0) for k in range(3)}
    m.chart_rule({k: boundary for k in range(3)}, best, "chart_indicator",
                 f"event indicator of the chart boundary: {charts.SWITCH_THRESHOLD} - |cos theta| (the chart changes "
                 "where it falls through 0), 1 once landed")
    for i in range(3):
        for f in range(3):
            if i != f:
                m.chart_change(i, f, dict(zip(ca.vertsplit(x), ca.vertsplit(charts.chart_change(i, f)(x)))))


def model(laminar: str | None = None, extension: str | None = None) -> OdeModel:
    """The full model as an OdeModel (the FMU BeerMat). laminar: None for the option ``laminar`` (both
    forms compiled, chosen in the FMU), or one of LAMINAR_FORMS for that form alone (no option).
    extension: one of rigid_body.EXTENSIONS (its parameters declared last), or None (the shipped model)."""
    forms = LAMINAR_FORMS if laminar is None else (laminar_form(laminar),)
    extra = extension_parameters(extension)
    m = OdeModel("BeerMat" + "".join(w.title() for w in (extension or "").split("_")), DESCRIPTION, stop_time=2.0, step_size=0.002, charts=("x", "y", "z"),
                 chart_description="coordinate chart of the angles: 0 x, 1 y, 2 z", icon=icon_png(),
                 notes=FLOOR_NOTES + " The angles use one of three charts, changed where chart_indicator falls "
                                     "through 0 (a state event) and after integrator steps.")
    p = ca.vertcat(*declare(m, (Disk, Environment, Aerodynamics, Torque), names=PARAMETER_NAMES))
    ic = ca.vertcat(*declare(m, (InitialConditions,), initial=True, names=charts.IC_NAMES))
    x = ca.vertcat(*(m.state(n, 0.0, unit, text, nominal, n in STATE_OUTPUTS)
                     for n, (unit, text, nominal) in ((n, STATES[n]) for n in STATE_NAMES)))
    wind = ca.vertcat(*(m.input(f"wind_{c}", 0.0, "m/s", f"air velocity {c} (wind)") for c in "xyz"))
    for name, default, unit, text in EXTENSIONS.get(extension, ()):
        p = ca.vertcat(p, m.parameter(name, default, "" if unit == "1" else unit, text, low=0.0))
    s = Symbols(x, wind, p, extra)
    m.start(x, {k: charts.initial_state_function(k)(ic)[1] for k in range(3)})
    m.initial_chart(charts.initial_chart_function()(ic))
    for name, (unit, text) in OUTPUTS.items():
        m.output(name, lambda k, i=OUTPUT_NAMES.index(name): outputs_expression(s, k)[i], unit, text)
    if laminar is None:
        m.option("laminar", LAMINAR_FORMS, "invariant", LAMINAR_DESCRIPTION)
    for form in forms:
        m.derivative(x, lambda k, form=form: rhs_expression(s, k, form),
                     variant={"laminar": form} if laminar is None else None)
    declare_floor(m, s.state("z"))
    _declare_charts(m, s, x)
    return m
