"""An OdeModel lowered to what the code generator and the FMU writer take: a ModelSpec (CasADi Functions
per chart and variant) and an FmuInterface (the variable list).

The FMU's variables come in one order for every model (value reference = position): time, parameters,
initial parameters, the stop time, rtol, atol, event indicators, inputs, states, their derivatives,
outputs; then the Boolean, Integer and String ones: stopped, the stop event's switch, terminate-on-stop,
solver, the solver statistics, options, chart.
"""

from __future__ import annotations

import itertools

import casadi as ca

from .codegen import ModelSpec
from .interface import (FmuInterface, Variable, derivative_unit, solver_settings, statistic_variables,
                        time_variable)
from .shared_lists import SETTINGS


def _cat(symbols) -> ca.SX:
    return ca.vertcat(*symbols) if symbols else ca.SX(0, 1)


def variants(m) -> list[dict]:
    """Every combination of option values, in the order of the generated variants (the last option varies
    fastest)."""
    return [dict(zip((o.name for o in m.options), values))
            for values in itertools.product(*(o.values for o in m.options))]


def _derivative(m, name: str, chart: int, variant: dict) -> ca.SX:
    found = [exprs[chart] for v, exprs in m.derivatives.get(name, []) if all(variant[k] == x for k, x in v.items())]
    if not found:
        where = f" for {variant}" if variant else ""
        raise ValueError(f"{m.identifier}: no derivative for the state {name}{where}")
    return found[0]


def _symbols(m):
    """t, x, u, p (p: the parameters, then one slot per option holding its value's code)."""
    option_slots = [ca.SX.sym(f"option_{o.name}") for o in m.options]
    return (m.time, _cat([e.symbol for e in m.states]), _cat([e.symbol for e in m.inputs]),
            _cat([e.symbol for e in m.parameters] + option_slots))


def _check_symbols(m, exprs, allowed, what: str, may_use: str) -> None:
    known = {s.name() for s in ca.symvar(_cat(list(allowed)))} if allowed else set()
    free = {s.name() for x in exprs for s in ca.symvar(x)} - known
    if free:
        raise ValueError(f"{m.identifier}: {what} use symbols that are no {may_use} of this model: "
                         f"{', '.join(sorted(free))}")


def _check(m) -> None:
    if not m.states:
        raise ValueError(f"{m.identifier}: a model needs at least one state")
    missing = [e.name for e in m.states if e.name not in m.derivatives]
    if missing:
        raise ValueError(f"{m.identifier}: no derivative for the state(s) {', '.join(missing)}")
    t, x, u, p = _symbols(m)
    eqs = [x for name in m.derivatives for _, per_chart in m.derivatives[name] for x in per_chart]
    eqs += [x for e in m.outputs for x in e.start] + [x for ev in m.events for x in ev.indicator]
    eqs += [x for ev in m.events for x in ev.reset.values()] + [ev.stop_when for ev in m.events if ev.stop_when is not None]
    _check_symbols(m, eqs, [t, x, u, p], "the expressions", "state, input, parameter or time")
    chart_exprs = [x for new in m.chart_changes.values() for x in new.values()]
    if m.rule:
        chart_exprs += m.rule.indicator + m.rule.target
    _check_symbols(m, chart_exprs, [x], "the chart rule and the chart changes", "state (they may use the states only)")
    starts = [x for e in m.states if e.start is not None for x in e.start]
    starts += [m.start_chart] if m.start_chart is not None else []
    _check_symbols(m, starts, [e.symbol for e in m.parameters + m.initial_parameters], "the start values",
                   "parameter or initial parameter")
    if m.n_chart > 1 and m.rule is None:
        raise ValueError(f"{m.identifier}: {m.n_chart} charts but no chart_rule (when to change chart)")
    for k in range(m.n_chart if m.rule else 0):
        target = m.rule.target[k]
        needed = [int(float(target))] if target.is_constant() else [f for f in range(m.n_chart) if f != k]
        absent = [f for f in needed if f != k and (k, f) not in m.chart_changes]
        if absent:
            names = m.charts
            raise ValueError(f"{m.identifier}: the chart rule may change from chart {names[k]} to "
                             f"{', '.join(names[f] for f in absent)}, but no chart_change is given for that")
    if any(ev.reset for ev in m.events) and m.n_chart > 1:
        raise ValueError(f"{m.identifier}: state resets and several charts together are not supported")


def model_spec(m) -> ModelSpec:
    """The model as CasADi Functions of (t, x, u, p) for code generation."""
    _check(m)
    t, x, u, p = _symbols(m)
    args, ident, n_chart = [t, x, u, p], m.identifier, m.n_chart
    combos = variants(m)
    rhs = [ca.Function(f"{ident}_rhs{k * len(combos) + v}", args,
                       [ca.vertcat(*(_derivative(m, e.name, k, combo) for e in m.states))])
           for k in range(n_chart) for v, combo in enumerate(combos)]
    y = [ca.vertcat(*(e.symbol for e in m.states if e.output), *(e.start[k] for e in m.outputs)) for k in range(n_chart)]
    out = [ca.Function(f"{ident}_out{k}", args, [y[k] if y[k].numel() else ca.SX(0, 1)]) for k in range(n_chart)]
    indicators = [[ev.indicator[k] for ev in m.events] + ([m.rule.indicator[k]] if m.rule else [])
                  for k in range(n_chart)]
    events = [ca.Function(f"{ident}_g{k}", args, [ca.vertcat(*indicators[k])]) for k in range(n_chart)] \
        if indicators[0] else []
    resets = {}
    for i, ev in enumerate(m.events):
        if ev.reset:
            new = ca.vertcat(*(ev.reset.get(e.name, e.symbol) for e in m.states))
            resets[i] = ca.Function(f"{ident}_reset{i}", args, [new, ev.stop_when if ev.stop_when is not None
                                                                 else ca.SX(0)])
    chart_next, chart_change = [], {}
    if m.rule:
        for k in range(n_chart):
            keep = ca.if_else(m.rule.indicator[k] > 0, k, m.rule.target[k])
            chart_next.append(ca.Function(f"{ident}_next{k}", [x], [keep]))
        for (i, f), new in sorted(m.chart_changes.items()):
            chart_change[(i, f)] = ca.Function(f"{ident}_cc{i}{f}", [x],
                                               [ca.vertcat(*(new.get(e.name, e.symbol) for e in m.states))])
    stop_event = next((i for i, ev in enumerate(m.events) if ev.stop), None)
    n_param = len(m.parameters)
    output_names = tuple(e.name for e in m.states if e.output) + tuple(e.name for e in m.outputs)
    return ModelSpec(ident, x.numel(), u.numel(), p.numel(), len(output_names), rhs, out, events=events,
                     stop_event=stop_event, chart_next=chart_next, chart_change=chart_change,
                     chart_event=len(m.events) if m.rule else None, resets=resets,
                     variant_params=tuple((n_param + j, len(o.values)) for j, o in enumerate(m.options)),
                     state_names=tuple(e.name for e in m.states), output_names=output_names,
                     nominals=tuple(e.nominal or 1.0 for e in m.states))


def _initial_functions(m):
    """(ic names, per chart (ic, p) -> x, (ic, p) -> chart). ic: the initial parameters, then the start
    values of the states the importer sets."""
    settable = [e for e in m.states if e.start is None]
    start_syms = [ca.SX.sym(f"{e.name}_start") for e in settable]
    ic = _cat([e.symbol for e in m.initial_parameters] + start_syms)
    _, _, _, p = _symbols(m)
    by_name = dict(zip((e.name for e in settable), start_syms))
    init = [ca.Function(f"{m.identifier}_initial_state{k}", [ic, p],
                        [_cat([by_name[e.name] if e.start is None else e.start[k] for e in m.states])], ["ic", "p"], ["x"])
            for k in range(m.n_chart)]
    chart = ca.SX(0) if m.start_chart is None else m.start_chart
    initial_chart = ca.Function(f"{m.identifier}_initial_chart", [ic, p], [chart], ["ic", "p"], ["chart"])
    return tuple(e.name for e in m.initial_parameters) + tuple(e.name for e in settable), init, initial_chart


def _parameter_variables(m) -> list[Variable]:
    fixed = dict(causality="parameter", variability="fixed", initial="exact")
    out = [Variable(e.name, "Float64", kind="param", index=i, start=e.value, unit=e.unit, description=e.description,
                    low=e.low, low_open=e.low_open, high=e.high, **fixed) for i, e in enumerate(m.parameters)]
    out += [Variable(e.name, "Float64", kind="ic", index=i, start=e.value, unit=e.unit, description=e.description,
                     low=e.low, low_open=e.low_open, high=e.high, **fixed) for i, e in enumerate(m.initial_parameters)]
    return out


def _stop_variables(m) -> tuple[list, list]:
    """(Float64, other) variables of stopping: the stop time; stopped, the switch, terminate-on-stop."""
    if not m.events:
        return [], []
    names, text = m.stop.names, m.stop.descriptions
    stop_time = Variable(names["stop_time"], "Float64", "output", "discrete", "stop_time", 0, None, "s",
                         text.get("stop_time", "time the motion stopped (0 while moving)"), initial="calculated")
    stopped = Variable(names["stopped"], "Boolean", "output", "discrete", "stopped", 0, None, "",
                       text.get("stopped", "the motion has stopped (a stop event, a reset's stop_when, or "
                                           "accumulating resets)"), initial="calculated")
    switch = [Variable(ev.switch, "Boolean", "parameter", "fixed", "setting", SETTINGS.index("stop_event"), True,
                       description=ev.switch_description or f"the stop event {ev.name} is on (false: no stop there)",
                       initial="exact") for ev in m.events if ev.switch]
    terminate = Variable(names["terminate"], "Boolean", "parameter", "fixed", "setting",
                         SETTINGS.index("terminate_on_stop"), False,
                         description=text.get("terminate", "when the motion stops, terminate the simulation "
                                                           "(false: states frozen)"), initial="exact")
    return [stop_time], [stopped, *switch, terminate]


def _state_variables(m) -> list[Variable]:
    states = []
    for i, e in enumerate(m.states):
        settable = e.start is None
        states.append(Variable(e.name, "Float64", "output" if e.output else "local", "continuous", "state", i,
                               e.value if settable else None, e.unit, e.description or f"state {e.name}",
                               initial="exact" if settable else "calculated", nominal=e.nominal,
                               start_ic=len(m.initial_parameters) + sum(s.start is None for s in m.states[:i])
                               if settable else None))
    ders = [Variable(f"der({e.name})", "Float64", "local", "continuous", "der", i, None, derivative_unit(e.unit),
                     f"time derivative of {e.name}", initial="calculated", derivative_of=i)
            for i, e in enumerate(m.states)]
    return states + ders


def _event_variables(m) -> list[Variable]:
    out = [Variable(ev.name, "Float64", "local", "continuous", "event", i, None, ev.unit,
                    ev.description or f"event indicator of {ev.name}: the event where it falls through 0",
                    initial="calculated") for i, ev in enumerate(m.events)]
    if m.rule:
        out.append(Variable(m.rule.name, "Float64", "local", "continuous", "event", len(m.events), None, "",
                            m.rule.description or "event indicator of the chart rule: the chart changes where it "
                                                  "falls through 0", initial="calculated"))
    return out


def _chart_variables(m) -> list[Variable]:
    if m.n_chart < 2:
        return []
    names = ", ".join(f"{k} {c}" for k, c in enumerate(m.charts))
    return [Variable("chart", "Int32", "output", "discrete", "chart", 0, None, "",
                     m.chart_description or f"coordinate chart of the states: {names}", initial="calculated")]


def _option_variables(m) -> list[Variable]:
    return [Variable(o.name, "String", "parameter", "fixed", "option", len(m.parameters) + j, o.default, "",
                     o.description or f"variant of the equations: {', '.join(o.values)}", initial="exact",
                     options=o.values) for j, o in enumerate(m.options)]


def _notes(m) -> str:
    if m.notes:
        return m.notes
    parts = []
    for ev in m.events:
        if ev.stop:
            parts.append(f"Where {ev.name} falls through 0 the motion stops (states frozen; with "
                         f"{m.stop.names['terminate']} the simulation ends).")
        else:
            parts.append(f"Where {ev.name} falls through 0 the states {', '.join(ev.reset)} are reset"
                         + (" (and the motion stops where stop_when > 0)." if ev.stop_when is not None else "."))
    if m.rule:
        parts.append(f"The states use one of {m.n_chart} charts ({', '.join(m.charts)}), changed where "
                     f"{m.rule.name} falls through 0 (a state event) and after integrator steps.")
    if any(ev.reset for ev in m.events):
        parts.append("Resets less than 1e-9 s apart three times in a row, or one that does not turn the indicator "
                     "back, stop the motion (Zeno).")
    return " ".join(parts)


def fmu_interface(m) -> FmuInterface:
    """The FMU's variables and equations (what build_fmu builds)."""
    spec = model_spec(m)
    stop_floats, stop_others = _stop_variables(m)
    rtol, atol, solver = solver_settings()
    inputs = [Variable(e.name, "Float64", "input", "continuous", "input", i, e.value, e.unit, e.description)
              for i, e in enumerate(m.inputs)]
    n_state_out = sum(e.output for e in m.states)
    outputs = [Variable(e.name, "Float64", "output", "continuous", "output", n_state_out + i, None, e.unit,
                        e.description, initial="calculated") for i, e in enumerate(m.outputs)]
    variables = ([time_variable(), *_parameter_variables(m), *stop_floats, rtol, atol, *_event_variables(m), *inputs,
                  *_state_variables(m), *outputs]
                 + [*stop_others, solver, *statistic_variables(), *_option_variables(m), *_chart_variables(m)])
    ic_names, init, initial_chart = _initial_functions(m)
    step = m.step_size if m.step_size is not None else m.stop_time / 500
    return FmuInterface(m.identifier, m.description or m.identifier, spec, variables, ic_names, init, initial_chart,
                        notes=_notes(m), experiment=dict(stopTime=m.stop_time, stepSize=step), icon=m.icon)
