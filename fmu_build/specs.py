"""ModelSpecs of the project's models (and of any CasADi ODE) for code generation."""

from __future__ import annotations

import casadi as ca

from beermat_fmi.model import charts, effective, full

from .codegen import ModelSpec


def _txup(name: str, n_x: int, n_u: int, n_p: int):
    return ca.SX.sym("t"), ca.SX.sym("x", n_x), ca.SX.sym("u", n_u), ca.SX.sym("p", n_p)


def _floor(identifier: str, k: int, n_x: int, n_u: int, n_p: int, z_index: int, extra=()) -> ca.Function:
    """Event indicators of chart k: the height z (the floor z = 0, terminal), then any extra."""
    t, x, u, p = _txup("x", n_x, n_u, n_p)
    return ca.Function(f"{identifier}_g{k}", [t, x, u, p], [ca.vertcat(x[z_index], *[e(x) for e in extra])])


def full_spec(laminar: str = "invariant", identifier: str = "BeerMat") -> ModelSpec:
    """The full 12-state model in its three charts: the floor z = 0 (event 0, terminal) and the
    chart boundary (event 1, where the chart-selection rule changes chart)."""
    n_x, n_u, n_p = len(full.STATE_NAMES), len(full.INPUT_NAMES), len(full.PARAMETER_NAMES)
    theta = full.STATE_NAMES.index("theta")
    rhs, outputs, events, nexts = [], [], [], []
    for k in range(3):
        m = full.full_model(k, laminar)
        t, x, u, p = _txup("x", n_x, n_u, n_p)
        rhs.append(ca.Function(f"{identifier}_rhs{k}", [t, x, u, p], [m.rhs(x, u, p)]))
        outputs.append(ca.Function(f"{identifier}_out{k}", [t, x, u, p], [m.outputs(x, u, p)]))
        events.append(_floor(identifier, k, n_x, n_u, n_p, full.STATE_NAMES.index("z"),
                             [lambda x: charts.chart_boundary(x[theta])]))
        xs = ca.SX.sym("x", n_x)
        nexts.append(ca.Function(f"{identifier}_next{k}", [xs], [charts.next_chart_function(k)(xs)]))
    changes = {}
    for i in range(3):
        for f in range(3):
            if i != f:
                x = ca.SX.sym("x", n_x)
                changes[(i, f)] = ca.Function(f"{identifier}_cc{i}{f}", [x], [charts.chart_change(i, f)(x)])
    return ModelSpec(identifier, n_x, n_u, n_p, len(full.OUTPUT_NAMES), rhs, outputs, events=events, stop_event=0,
                     chart_next=nexts, chart_change=changes, chart_event=1,
                     state_names=full.STATE_NAMES, output_names=full.OUTPUT_NAMES)


def effective_spec(identifier: str = "BeerMatEffective") -> ModelSpec:
    """The effective theory's 8-state ODE (no input), the floor z = 0 as the terminal event."""
    rhs_f, _, out_f = effective.effective_model()
    n_x, n_p = len(effective.STATE_NAMES), len(effective.PARAMETER_NAMES)
    t, x, u, p = _txup("x", n_x, 0, n_p)
    rhs = ca.Function(f"{identifier}_rhs0", [t, x, u, p], [rhs_f(x, p)])
    out = ca.Function(f"{identifier}_out0", [t, x, u, p], [out_f(x, p)])
    floor = _floor(identifier, 0, n_x, 0, n_p, effective.STATE_NAMES.index("z"))
    return ModelSpec(identifier, n_x, 0, n_p, len(effective.OUTPUT_NAMES), [rhs], [out], events=[floor], stop_event=0,
                     state_names=effective.STATE_NAMES, output_names=effective.OUTPUT_NAMES)


def ode_spec(identifier: str, t: ca.SX, x: ca.SX, p: ca.SX, xdot: ca.SX,
             event_index: int | None = None) -> ModelSpec:
    """Any ODE dx/dt = xdot(t, x, p) (outputs: the states), e.g. a test problem; x[event_index]
    falling through 0 is a terminal event."""
    u = ca.SX.sym("u", 0)
    rhs = ca.Function(f"{identifier}_rhs0", [t, x, u, p], [xdot])
    out = ca.Function(f"{identifier}_out0", [t, x, u, p], [x])
    events = [] if event_index is None else [ca.Function(f"{identifier}_g0", [t, x, u, p], [x[event_index]])]
    return ModelSpec(identifier, x.numel(), 0, p.numel(), x.numel(), [rhs], [out], events=events,
                     stop_event=None if event_index is None else 0)
