"""Describe any ODE with CasADi symbols and build it into FMI 2.0 / 3.0 units (ME + CS).

    m = OdeModel("VanDerPol", "Van der Pol oscillator")
    mu = m.parameter("mu", 1000.0, low=0.0)
    x, v = m.state("x", start=2.0), m.state("v", start=0.0)
    m.derivative(x, v)
    m.derivative(v, mu * (1 - x**2) * v - x)
    build_fmus(m, "build")          # VanDerPol-fmi2.fmu, VanDerPol-fmi3.fmu

The description becomes an FmuInterface (interface.py) — the same form the
disk models use — so every FMU feature comes with it: the embedded solvers
(DOPRI54, ROW23, RODAS4, ``auto`` switching by stiffness) with ``rtol``,
``atol`` and ``solver`` settings, analytic Jacobians, directional and adjoint
derivatives, ModelStructure from the sparsity, FMU state (serialisable),
parameter ranges checked, logging. Events: an indicator expression g; where g
falls through 0 the motion stops (``stop=True``) or the states are reset
(``reset={state: expression}``, evaluated just before the event), located to
1e-10 s in Co-Simulation. Resets that accumulate (Zeno) stop the motion.
States' start values are numbers the importer may set before initialisation.
"""

from __future__ import annotations

import keyword
import re
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .codegen import ModelSpec
from .interface import (FmuInterface, Variable, derivative_unit, solver_settings, statistic_variables,
                        time_variable)
from .shared_lists import FMU_STATISTICS, SETTINGS

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: names the builder gives its own variables
RESERVED = ("time", "rtol", "atol", "solver", "terminate_on_stop", "stopped", "t_stop",
            *(name for name, _, _ in FMU_STATISTICS))


@dataclass
class _Entry:
    name: str
    symbol: ca.SX
    value: float
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    nominal: float | None = None
    output: bool = True


@dataclass
class _Event:
    name: str
    indicator: ca.SX
    stop: bool
    reset: dict
    stop_when: ca.SX | None
    unit: str
    description: str


@dataclass
class OdeModel:
    """An ODE dx/dt = f(t, x, u, p) with outputs y(t, x, u, p) and events, in CasADi SX symbols. SI units."""
    identifier: str
    description: str = ""
    stop_time: float = 1.0          # DefaultExperiment (s)
    step_size: float | None = None  # DefaultExperiment communication step (s); default stop_time / 500
    states: list = field(default_factory=list)
    parameters: list = field(default_factory=list)
    inputs: list = field(default_factory=list)
    outputs: list = field(default_factory=list)
    events: list = field(default_factory=list)
    step_events: list = field(default_factory=list)
    derivatives: dict = field(default_factory=dict)
    time: ca.SX = field(default_factory=lambda: ca.SX.sym("time"))

    def __post_init__(self):
        if not _NAME.match(self.identifier) or keyword.iskeyword(self.identifier):
            raise ValueError(f"model identifier {self.identifier!r} must be a C identifier (letters, digits, _)")
        if not (self.stop_time > 0):
            raise ValueError(f"stop_time must be > 0 s, got {self.stop_time!r}")

    # ---- describing ----
    def _new(self, name: str, what: str) -> ca.SX:
        if not isinstance(name, str) or not _NAME.match(name):
            raise ValueError(f"{what} name {name!r} must be an identifier (letters, digits, _)")
        taken = {e.name for group in (self.states, self.parameters, self.inputs, self.outputs, self.events,
                                      self.step_events) for e in group}
        if name in taken or name in RESERVED:
            raise ValueError(f"{what} name {name!r} is already used" + (" by the builder" if name in RESERVED else ""))
        return ca.SX.sym(name)

    @staticmethod
    def _number(value, what: str) -> float:
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be a number, got {value!r}") from None
        if value != value or abs(value) == float("inf"):
            raise ValueError(f"{what} must be finite, got {value!r}")
        return value

    def state(self, name: str, start: float = 0.0, unit: str = "", description: str = "",
              nominal: float | None = None, output: bool = True) -> ca.SX:
        """A continuous state (its start value settable before initialisation); output: exposed as an output."""
        sym = self._new(name, "state")
        if nominal is not None and not (self._number(nominal, f"nominal of {name}") > 0):
            raise ValueError(f"nominal of {name} must be > 0, got {nominal!r}")
        self.states.append(_Entry(name, sym, self._number(start, f"start of {name}"), unit, description,
                                  nominal=nominal, output=output))
        return sym

    def parameter(self, name: str, value: float, unit: str = "", description: str = "",
                  low: float | None = None, high: float | None = None, low_open: bool = False) -> ca.SX:
        """A fixed parameter; an FMU refuses a value outside [low, high] (low excluded if low_open)."""
        sym = self._new(name, "parameter")
        value = self._number(value, f"value of {name}")
        low = None if low is None else self._number(low, f"low of {name}")
        high = None if high is None else self._number(high, f"high of {name}")
        if (low is not None and (value < low or (low_open and value == low))) or (high is not None and value > high):
            raise ValueError(f"default {value} of {name} lies outside its range [{low}, {high}]")
        self.parameters.append(_Entry(name, sym, value, unit, description, low, high, low_open))
        return sym

    def input(self, name: str, start: float = 0.0, unit: str = "", description: str = "") -> ca.SX:
        """A continuous input (held constant over a communication step in Co-Simulation)."""
        sym = self._new(name, "input")
        self.inputs.append(_Entry(name, sym, self._number(start, f"start of {name}"), unit, description))
        return sym

    def output(self, name: str, expression, unit: str = "", description: str = "") -> None:
        """An output y = expression(t, x, u, p)."""
        self._new(name, "output")
        self.outputs.append(_Entry(name, self._scalar(expression, f"output {name}"), 0.0, unit, description))

    def derivative(self, state: ca.SX, expression) -> None:
        """dx/dt = expression(t, x, u, p) for the state symbol `state`."""
        name = self._state_name(state)
        if name in self.derivatives:
            raise ValueError(f"the derivative of {name} is given twice")
        self.derivatives[name] = self._scalar(expression, f"der({name})")

    def event(self, name: str, indicator, *, stop: bool = False, reset: dict | None = None, stop_when=None,
              unit: str = "", description: str = "") -> None:
        """A state event where `indicator` falls through 0: the motion stops (stop=True), or the states in
        `reset` ({state symbol: new value}, expressions of the values just before) are reset; after a
        reset, stop_when > 0 stops the motion (e.g. a bounce too small to matter)."""
        self._new(name, "event")
        if stop == bool(reset):
            raise ValueError(f"event {name}: give either stop=True or a reset, not {'both' if stop else 'neither'}")
        if stop and any(e.stop for e in self.events):
            raise ValueError(f"event {name}: a model has at most one stop event")
        if stop_when is not None and not reset:
            raise ValueError(f"event {name}: stop_when belongs to a reset event")
        new = {}
        for sym, expr in (reset or {}).items():
            new[self._state_name(sym)] = self._scalar(expr, f"the reset of {name}")
        self.events.append(_Event(name, self._scalar(indicator, f"indicator of {name}"), bool(stop), new,
                                  None if stop_when is None else self._scalar(stop_when, f"stop_when of {name}"),
                                  unit, description))

    def step_event(self, name: str, indicator, reset: dict, unit: str = "", description: str = "") -> None:
        """After an integrator step (Co-Simulation: every step of the embedded solver; Model Exchange:
        completedIntegratorStep, or where `indicator` falls through 0) with indicator <= 0, the states in
        `reset` are re-expressed -- a change of coordinates that leaves the motion alone, e.g. an angle
        wrapped into (-pi, pi]. Indicator and reset may depend on the states only; at most one."""
        self._new(name, "step event")
        if self.step_events:
            raise ValueError(f"step event {name}: a model has at most one step event")
        if not reset:
            raise ValueError(f"step event {name}: give the states it re-expresses (reset={{state: expression}})")
        new = {self._state_name(sym): self._scalar(expr, f"the reset of {name}") for sym, expr in reset.items()}
        ind = self._scalar(indicator, f"indicator of {name}")
        states = {e.name for e in self.states}
        uses = {v.name() for x in (ind, *new.values()) for v in ca.symvar(x)}
        if uses - states:
            raise ValueError(f"step event {name}: indicator and reset may use the states only, not "
                             f"{', '.join(sorted(uses - states))}")
        self.step_events.append(_Event(name, ind, False, new, None, unit, description))

    def _state_name(self, sym) -> str:
        for e in self.states:
            if isinstance(sym, ca.SX) and sym.is_symbolic() and sym.numel() == 1 and ca.is_equal(sym, e.symbol):
                return e.name
        raise ValueError(f"{sym!r} is not a state of {self.identifier} (use the symbol state() returned)")

    @staticmethod
    def _scalar(expression, what: str) -> ca.SX:
        try:
            expr = ca.SX(expression)
        except NotImplementedError:            # CasADi's answer to any other type (a string, an MX, None)
            raise ValueError(f"{what} must be a CasADi SX expression or a number, got {type(expression).__name__}") from None
        if expr.numel() != 1:
            raise ValueError(f"{what} must be a scalar, got shape {expr.shape}")
        if expr.is_constant() and not np.isfinite(float(expr)):
            raise ValueError(f"{what} must be finite, got {float(expr)}")
        return expr

    # ---- to the FMU interface ----
    def _check(self) -> None:
        if not self.states:
            raise ValueError(f"{self.identifier}: a model needs at least one state")
        missing = [e.name for e in self.states if e.name not in self.derivatives]
        if missing:
            raise ValueError(f"{self.identifier}: no derivative for the state(s) {', '.join(missing)}")
        known = ca.vertcat(self.time, *(e.symbol for g in (self.states, self.inputs, self.parameters) for e in g))
        exprs = [*self.derivatives.values(), *(e.symbol for e in self.outputs),
                 *(ev.indicator for ev in self.step_events),
                 *(ev.indicator for ev in self.events), *(x for ev in self.events for x in ev.reset.values()),
                 *(ev.stop_when for ev in self.events if ev.stop_when is not None)]
        free = {s.name() for x in exprs for s in ca.symvar(x)} - {s.name() for s in ca.symvar(known)}
        if free:
            raise ValueError(f"{self.identifier}: the expressions use symbols that are no state, input, parameter "
                             f"or time of this model: {', '.join(sorted(free))}")

    def spec(self) -> ModelSpec:
        """The model as CasADi Functions of (t, x, u, p) for code generation. A step event becomes two
        coordinate charts with the same equations, the step event's reset the change between them."""
        self._check()
        t, x, u, p = self.time, _cat(self.states), _cat(self.inputs), _cat(self.parameters)
        args = [t, x, u, p]
        ident = self.identifier
        xdot = ca.vertcat(*(self.derivatives[e.name] for e in self.states))
        y = ca.vertcat(*(e.symbol for e in self.states if e.output), *(e.symbol for e in self.outputs))
        y = y if y.numel() else ca.SX(0, 1)
        indicators = [ev.indicator for ev in self.events + self.step_events]
        n_chart = 2 if self.step_events else 1
        rhs = [ca.Function(f"{ident}_rhs{k}", args, [xdot]) for k in range(n_chart)]
        out = [ca.Function(f"{ident}_out{k}", args, [y]) for k in range(n_chart)]
        events = [ca.Function(f"{ident}_g{k}", args, [ca.vertcat(*indicators)]) for k in range(n_chart)] \
            if indicators else []
        resets = {}
        for i, ev in enumerate(self.events):
            if ev.reset:
                new = ca.vertcat(*(ev.reset.get(e.name, e.symbol) for e in self.states))
                stop = ev.stop_when if ev.stop_when is not None else ca.SX(0)
                resets[i] = ca.Function(f"{ident}_reset{i}", args, [new, stop])
        chart_next, chart_change, chart_event = [], {}, None
        if self.step_events:
            ev = self.step_events[0]
            chart_event = len(self.events)
            new = ca.vertcat(*(ev.reset.get(e.name, e.symbol) for e in self.states))
            for k in range(2):
                chart_next.append(ca.Function(f"{ident}_next{k}", [x], [ca.if_else(ev.indicator <= 0, 1 - k, k)]))
                chart_change[(k, 1 - k)] = ca.Function(f"{ident}_cc{k}{1 - k}", [x], [new])
        stop_event = next((i for i, ev in enumerate(self.events) if ev.stop), None)
        output_names = tuple(e.name for e in self.states if e.output) + tuple(e.name for e in self.outputs)
        return ModelSpec(ident, x.numel(), u.numel(), p.numel(), y.numel(), rhs, out, events=events,
                         stop_event=stop_event, chart_next=chart_next, chart_change=chart_change,
                         chart_event=chart_event, resets=resets, state_names=tuple(e.name for e in self.states),
                         output_names=output_names)

    def interface(self) -> FmuInterface:
        """The FMU's variables and equations (what build_fmu builds)."""
        spec = self.spec()
        fixed = dict(causality="parameter", variability="fixed", initial="exact")
        variables = [time_variable()]
        variables += [Variable(e.name, "Float64", kind="param", index=i, start=e.value, unit=e.unit,
                               description=e.description, low=e.low, low_open=e.low_open, high=e.high, **fixed)
                      for i, e in enumerate(self.parameters)]
        variables += solver_settings()
        variables += [Variable(e.name, "Float64", "input", "continuous", "input", i, e.value, e.unit, e.description)
                      for i, e in enumerate(self.inputs)]
        variables += [Variable(e.name, "Float64", "output" if e.output else "local", "continuous", "state", i, e.value,
                               e.unit, e.description or f"state {e.name}", initial="exact", nominal=e.nominal,
                               start_ic=i)
                      for i, e in enumerate(self.states)]
        variables += [Variable(f"der({e.name})", "Float64", "local", "continuous", "der", i, None, derivative_unit(e.unit),
                               f"time derivative of {e.name}", initial="calculated", derivative_of=i)
                      for i, e in enumerate(self.states)]
        n_state_out = sum(e.output for e in self.states)
        variables += [Variable(e.name, "Float64", "output", "continuous", "output", n_state_out + i, None, e.unit,
                               e.description, initial="calculated") for i, e in enumerate(self.outputs)]
        variables += [Variable(ev.name, "Float64", "local", "continuous", "event", i, None, ev.unit,
                               ev.description or f"event indicator of {ev.name}: the event where it falls through 0",
                               initial="calculated") for i, ev in enumerate(self.events + self.step_events)]
        if self.events:
            variables += [
                Variable("stopped", "Boolean", "output", "discrete", "stopped", 0, None, "",
                         "the motion has stopped (a stop event, a reset's stop_when, or accumulating resets)",
                         initial="calculated"),
                Variable("t_stop", "Float64", "output", "discrete", "stop_time", 0, None, "s",
                         "time the motion stopped (0 while moving)", initial="calculated"),
                Variable("terminate_on_stop", "Boolean", "parameter", "fixed", "setting",
                         SETTINGS.index("terminate_on_stop"), False,
                         description="when the motion stops, terminate the simulation (false: states frozen)",
                         initial="exact")]
        variables += statistic_variables()
        variables = [v for v in variables if v.type == "Float64"] + [v for v in variables if v.type != "Float64"]
        ic = ca.SX.sym("ic", len(self.states))
        init = [ca.Function(f"{self.identifier}_initial_state", [ic], [ic], ["ic"], ["x"])]
        step = self.step_size if self.step_size is not None else self.stop_time / 500
        return FmuInterface(self.identifier, self.description or self.identifier, spec, variables,
                            tuple(e.name for e in self.states), init, notes=_notes(self.events, self.step_events),
                            experiment=dict(stopTime=self.stop_time, stepSize=step))


def _cat(entries) -> ca.SX:
    return ca.vertcat(*(e.symbol for e in entries)) if entries else ca.SX(0, 1)


def _notes(events, step_events) -> str:
    parts = []
    for ev in events:
        if ev.stop:
            parts.append(f"Where {ev.name} falls through 0 the motion stops (states frozen; with terminate_on_stop "
                         "the simulation ends).")
        else:
            parts.append(f"Where {ev.name} falls through 0 the states {', '.join(ev.reset)} are reset"
                         + (" (and the motion stops where stop_when > 0)." if ev.stop_when is not None else "."))
    for ev in step_events:
        parts.append(f"After an integrator step with {ev.name} <= 0 the states {', '.join(ev.reset)} are "
                     "re-expressed (a step event; the motion is unchanged).")
    if any(ev.reset for ev in events):
        parts.append("Resets less than 1e-9 s apart three times in a row, or one that does not turn the indicator "
                     "back, stop the motion (Zeno).")
    return " ".join(parts)


def load_model(reference: str):
    """The model of 'path/to/file.py:function' (the function returns an OdeModel or an FmuInterface)."""
    import importlib.util
    path, sep, function = str(reference).rpartition(":")
    if not sep or not path or not function:
        raise ValueError(f"a model is given as path/to/file.py:function, got {reference!r}")
    file = Path(path)
    if not file.is_file():
        raise FileNotFoundError(f"no model file {path!r}")
    spec = importlib.util.spec_from_file_location(f"beermat_user_model_{abs(hash(file.resolve()))}", file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    make = getattr(module, function, None)
    if not callable(make):
        raise ValueError(f"{path} has no function {function!r}")
    model = make()
    if not isinstance(model, (OdeModel, FmuInterface)):
        raise ValueError(f"{reference} returned {type(model).__name__}; it must return an OdeModel")
    return model
