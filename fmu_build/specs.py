"""ModelSpecs of the project's models (and of any CasADi ODE) for code generation."""

from __future__ import annotations

import casadi as ca

from beermat_fmi.model import charts, effective, full
from beermat_fmi.model.geometry import axis_frame

from .codegen import ModelSpec


def _txup(name: str, n_x: int, n_u: int, n_p: int):
    return ca.SX.sym("t"), ca.SX.sym("x", n_x), ca.SX.sym("u", n_u), ca.SX.sym("p", n_p)


def full_spec(laminar: str = "invariant", identifier: str = "BeerMat") -> ModelSpec:
    """The full 12-state model in its three charts, floor z = 0 as the event."""
    n_x, n_u, n_p = len(full.STATE_NAMES), len(full.INPUT_NAMES), len(full.PARAMETER_NAMES)
    rhs, outputs, axis = [], [], []
    for k in range(3):
        m = full.full_model(k, laminar)
        t, x, u, p = _txup("x", n_x, n_u, n_p)
        rhs.append(ca.Function(f"{identifier}_rhs{k}", [t, x, u, p], [m.rhs(x, u, p)]))
        outputs.append(ca.Function(f"{identifier}_out{k}", [t, x, u, p], [m.outputs(x, u, p)]))
        axis.append(ca.Function(f"{identifier}_axis{k}", [x], [axis_frame(x[3], x[4], k)[0]]))
    changes = {}
    for i in range(3):
        for f in range(3):
            if i != f:
                x = ca.SX.sym("x", n_x)
                changes[(i, f)] = ca.Function(f"{identifier}_cc{i}{f}", [x], [charts.chart_change(i, f)(x)])
    return ModelSpec(identifier, n_x, n_u, n_p, len(full.OUTPUT_NAMES), rhs, outputs, axis, changes,
                     switch_threshold=charts.SWITCH_THRESHOLD,
                     theta_index=full.STATE_NAMES.index("theta"),
                     event_index=full.STATE_NAMES.index("z"))


def effective_spec(identifier: str = "BeerMatEffective") -> ModelSpec:
    """The effective theory's 8-state ODE (no input), floor z = 0 as the event."""
    rhs_f, _, out_f = effective.effective_model()
    n_x, n_p = len(effective.STATE_NAMES), len(effective.PARAMETER_NAMES)
    t, x, u, p = _txup("x", n_x, 0, n_p)
    rhs = ca.Function(f"{identifier}_rhs0", [t, x, u, p], [rhs_f(x, p)])
    out = ca.Function(f"{identifier}_out0", [t, x, u, p], [out_f(x, p)])
    return ModelSpec(identifier, n_x, 0, n_p, len(effective.OUTPUT_NAMES), [rhs], [out],
                     event_index=effective.STATE_NAMES.index("z"))


def ode_spec(identifier: str, t: ca.SX, x: ca.SX, p: ca.SX, xdot: ca.SX,
             event_index: int | None = None) -> ModelSpec:
    """Any ODE dx/dt = xdot(t, x, p) (outputs: the states), e.g. a test problem."""
    u = ca.SX.sym("u", 0)
    rhs = ca.Function(f"{identifier}_rhs0", [t, x, u, p], [xdot])
    out = ca.Function(f"{identifier}_out0", [t, x, u, p], [x])
    return ModelSpec(identifier, x.numel(), 0, p.numel(), x.numel(), [rhs], [out],
                     event_index=event_index)
