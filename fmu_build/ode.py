"""Describe any ODE with CasADi symbols and build it into FMI 2.0 / 3.0 units (ME + CS).

    m = OdeModel("VanDerPol", "Van der Pol oscillator")
    mu = m.parameter("mu", 1000.0, low=0.0)
    x, v = m.state("x", start=2.0), m.state("v", start=0.0)
    m.derivative(x, v)
    m.derivative(v, mu * (1 - x**2) * v - x)
    build_fmus(m, "build")          # VanDerPol-fmi2.fmu, VanDerPol-fmi3.fmu

Every FMU feature comes with a description: the embedded solvers (DOPRI54,
ROW23, RODAS4, ``auto`` switching by stiffness) with ``rtol``, ``atol`` and
``solver`` settings, analytic Jacobians, directional and adjoint derivatives,
ModelStructure from the sparsity, FMU state (serialisable), parameter ranges
checked, logging. Beyond a plain ODE a description may have:

- **events**: an indicator g; where g falls through 0 the motion stops
  (``stop=True``, optionally switchable by a Boolean setting and with named
  stop outputs, :meth:`OdeModel.stop_variables`) or the states are reset
  (``reset={state: expression}``), located to 1e-10 s in Co-Simulation;
- **charts**: the same states in N coordinate charts (``charts=(names)``),
  equations given per chart, a transition map between charts
  (:meth:`OdeModel.chart_change`), a chart rule (:meth:`OdeModel.chart_rule`:
  an indicator per chart, > 0 while the chart is kept, a state event where it
  falls through 0, and the chart to change to) and an initial chart computed
  from the parameters (:meth:`OdeModel.initial_chart`);
- **options**: String parameters choosing between variants of the equations
  (:meth:`OdeModel.option`; one generated right-hand side per variant);
- **start values computed from parameters**: ``state(start=expression)`` or
  :meth:`OdeModel.start` per chart, of parameters and of initial-condition
  parameters (:meth:`OdeModel.initial_parameter`), which only start values use.

An expression may be given once for every chart, or per chart as a dict
``{chart: expression}`` (chart by name or index) or a function
``chart index -> expression``. SI units throughout.
"""

from __future__ import annotations

import importlib
import importlib.util
import keyword
import re
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .shared_lists import FMU_STATISTICS

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: names the builder gives its own variables
RESERVED = ("time", "rtol", "atol", "solver", "chart", *(name for name, _, _ in FMU_STATISTICS))
#: the default names of the stop variables (OdeModel.stop_variables renames them)
STOP_NAMES = dict(stopped="stopped", stop_time="t_stop", terminate="terminate_on_stop")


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
    start: object = None          # states: None (the settable number `value`) or an expression per chart


@dataclass
class _Option:
    name: str
    values: tuple
    default: str
    description: str


@dataclass
class _Event:
    name: str
    indicator: list               # per chart
    stop: bool
    reset: dict
    stop_when: ca.SX | None
    unit: str
    description: str
    switch: str | None = None     # stop events: the Boolean setting that turns them on and off
    switch_description: str = ""


@dataclass
class _ChartRule:
    name: str
    indicator: list               # per chart: > 0 while the chart is kept
    target: list                  # per chart: the chart to change to where the indicator is <= 0
    description: str


@dataclass
class _Stop:
    names: dict = field(default_factory=lambda: dict(STOP_NAMES))
    descriptions: dict = field(default_factory=dict)


@dataclass
class OdeModel:
    """An ODE dx/dt = f(t, x, u, p) with outputs y(t, x, u, p), events, charts and options, in CasADi
    SX symbols. SI units. ``charts``: the names of the coordinate charts (none: one chart)."""
    identifier: str
    description: str = ""
    stop_time: float = 1.0          # DefaultExperiment (s)
    step_size: float | None = None  # DefaultExperiment communication step (s); default stop_time / 500
    charts: tuple = ()
    chart_description: str = ""     # what the chart output says beyond the chart names
    notes: str = ""                 # the FMU's documentation: what the events do (default: said from them)
    icon: bytes | None = None       # PNG shown by FMI tools (FMI 2 model.png, FMI 3 terminalsAndIcons)
    states: list = field(default_factory=list)
    parameters: list = field(default_factory=list)
    initial_parameters: list = field(default_factory=list)
    options: list = field(default_factory=list)
    inputs: list = field(default_factory=list)
    outputs: list = field(default_factory=list)
    events: list = field(default_factory=list)
    derivatives: dict = field(default_factory=dict)       # state name -> [(charts, variant, expression)]
    chart_changes: dict = field(default_factory=dict)     # (from, to) -> {state name: expression}
    rule: _ChartRule | None = None
    start_chart: ca.SX | None = None
    stop: _Stop = field(default_factory=_Stop)
    time: ca.SX = field(default_factory=lambda: ca.SX.sym("time"))

    def __post_init__(self):
        if not _NAME.match(self.identifier) or keyword.iskeyword(self.identifier):
            raise ValueError(f"model identifier {self.identifier!r} must be a C identifier (letters, digits, _)")
        if not (self.stop_time > 0):
            raise ValueError(f"stop_time must be > 0 s, got {self.stop_time!r}")
        self.charts = tuple(str(c) for c in self.charts)
        if len(self.charts) == 1 or len(set(self.charts)) != len(self.charts):
            raise ValueError(f"charts must name two or more distinct charts (none: one chart), got {self.charts!r}")

    @property
    def n_chart(self) -> int:
        return max(1, len(self.charts))

    # ---- names and numbers ----
    def _taken(self) -> set:
        groups = (self.states, self.parameters, self.initial_parameters, self.options, self.inputs, self.outputs,
                  self.events)
        names = {e.name for group in groups for e in group}
        names |= {ev.switch for ev in self.events if ev.switch} | set(self.stop.names.values())
        return names | ({self.rule.name} if self.rule else set())

    def _check_name(self, name: str, what: str) -> None:
        if not isinstance(name, str) or not _NAME.match(name):
            raise ValueError(f"{what} name {name!r} must be an identifier (letters, digits, _)")
        if name in self._taken() or name in RESERVED:
            raise ValueError(f"{what} name {name!r} is already used" + (" by the builder" if name in RESERVED else ""))

    def _new(self, name: str, what: str) -> ca.SX:
        self._check_name(name, what)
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

    def _range(self, name, value, low, high, low_open):
        value = self._number(value, f"value of {name}")
        low = None if low is None else self._number(low, f"low of {name}")
        high = None if high is None else self._number(high, f"high of {name}")
        if (low is not None and (value < low or (low_open and value == low))) or (high is not None and value > high):
            raise ValueError(f"default {value} of {name} lies outside its range [{low}, {high}]")
        return value, low, high

    # ---- describing: variables ----
    def state(self, name: str, start=0.0, unit: str = "", description: str = "",
              nominal: float | None = None, output: bool = True) -> ca.SX:
        """A continuous state. start: a number (the importer may set it before initialisation), or an
        expression of parameters and initial parameters (per chart allowed: computed at initialisation);
        nominal: its typical size (> 0); output: exposed as an output."""
        sym = self._new(name, "state")
        if nominal is not None and not (self._number(nominal, f"nominal of {name}") > 0):
            raise ValueError(f"nominal of {name} must be > 0, got {nominal!r}")
        entry = _Entry(name, sym, 0.0, unit, description, nominal=nominal, output=output)
        if isinstance(start, (int, float, np.floating, np.integer)) and not isinstance(start, bool):
            entry.value = self._number(start, f"start of {name}")
        else:
            entry.start = self._per_chart(start, f"start of {name}")
        self.states.append(entry)
        return sym

    def parameter(self, name: str, value: float, unit: str = "", description: str = "",
                  low: float | None = None, high: float | None = None, low_open: bool = False) -> ca.SX:
        """A fixed parameter; an FMU refuses a value outside [low, high] (low excluded if low_open)."""
        sym = self._new(name, "parameter")
        value, low, high = self._range(name, value, low, high, low_open)
        self.parameters.append(_Entry(name, sym, value, unit, description, low, high, low_open))
        return sym

    def initial_parameter(self, name: str, value: float, unit: str = "", description: str = "",
                          low: float | None = None, high: float | None = None, low_open: bool = False) -> ca.SX:
        """A parameter of the initial state only (e.g. a launch angle): start values and the initial
        chart may use it, the equations may not."""
        sym = self._new(name, "initial parameter")
        value, low, high = self._range(name, value, low, high, low_open)
        self.initial_parameters.append(_Entry(name, sym, value, unit, description, low, high, low_open))
        return sym

    def option(self, name: str, values, default: str | None = None, description: str = "") -> str:
        """A String parameter choosing a variant of the equations (``derivative(..., variant={name: value})``);
        each variant is compiled as a right-hand side of its own. Returns the name."""
        self._check_name(name, "option")
        values = tuple(values)
        if len(values) < 2 or len(set(values)) != len(values) or not all(isinstance(v, str) and v for v in values):
            raise ValueError(f"option {name}: give two or more distinct non-empty strings, got {values!r}")
        default = values[0] if default is None else default
        if default not in values:
            raise ValueError(f"option {name}: default {default!r} is not one of {', '.join(values)}")
        self.options.append(_Option(name, values, default, description))
        return name

    def input(self, name: str, start: float = 0.0, unit: str = "", description: str = "") -> ca.SX:
        """A continuous input (held constant over a communication step in Co-Simulation)."""
        sym = self._new(name, "input")
        self.inputs.append(_Entry(name, sym, self._number(start, f"start of {name}"), unit, description))
        return sym

    def output(self, name: str, expression, unit: str = "", description: str = "") -> None:
        """An output y = expression(t, x, u, p), per chart allowed."""
        self._check_name(name, "output")
        self.outputs.append(_Entry(name, None, 0.0, unit, description,
                                   start=self._per_chart(expression, f"output {name}")))

    # ---- describing: equations ----
    def derivative(self, state, expression, variant: dict | None = None) -> None:
        """dx/dt = expression(t, x, u, p) for the state symbol `state` (or a list of them with a vector
        expression), per chart allowed; `variant` ({option: value, ...}) limits it to those options' values."""
        names = self._state_names(state)
        variant = self._variant(variant or {})
        per_chart = self._per_chart(expression, f"der({', '.join(names)})", size=len(names))
        for i, name in enumerate(names):
            mine = self.derivatives.setdefault(name, [])
            new = [e[i] for e in per_chart]
            for old_variant, _ in mine:
                if all(old_variant.get(k, v) == v for k, v in variant.items()) and \
                        all(variant.get(k, v) == v for k, v in old_variant.items()):
                    raise ValueError(f"the derivative of {name} is given twice"
                                     + (f" for {variant}" if variant or old_variant else ""))
            mine.append((variant, new))

    def start(self, states, expression) -> None:
        """Start values of the states (a list of symbols) computed from parameters and initial parameters:
        a vector expression, per chart allowed."""
        names = self._state_names(states)
        per_chart = self._per_chart(expression, "the start values", size=len(names))
        for i, name in enumerate(names):
            self.states[[e.name for e in self.states].index(name)].start = [e[i] for e in per_chart]

    def event(self, name: str, indicator, *, stop: bool = False, reset: dict | None = None, stop_when=None,
              unit: str = "", description: str = "", switch: str | None = None, switch_description: str = "") -> None:
        """A state event where `indicator` (per chart allowed) falls through 0: the motion stops (stop=True),
        or the states in `reset` ({state symbol: new value}, expressions of the values just before) are
        reset; after a reset, stop_when > 0 stops the motion (e.g. a bounce too small to matter). A stop
        event may have a Boolean setting `switch` (default true) that turns it off."""
        self._check_name(name, "event")
        if stop == bool(reset):
            raise ValueError(f"event {name}: give either stop=True or a reset, not {'both' if stop else 'neither'}")
        if stop and any(e.stop for e in self.events):
            raise ValueError(f"event {name}: a model has at most one stop event")
        if stop_when is not None and not reset:
            raise ValueError(f"event {name}: stop_when belongs to a reset event")
        if switch is not None:
            if not stop:
                raise ValueError(f"event {name}: a switch belongs to a stop event")
            self._check_name(switch, "switch")
        new = {}
        for sym, expr in (reset or {}).items():
            new[self._state_names(sym)[0]] = self._scalar(expr, f"the reset of {name}")
        self.events.append(_Event(name, self._per_chart(indicator, f"indicator of {name}"), bool(stop), new,
                                  None if stop_when is None else self._scalar(stop_when, f"stop_when of {name}"),
                                  unit, description, switch, switch_description))

    def stop_variables(self, stopped: str = "stopped", stop_time: str = "t_stop", terminate: str = "terminate_on_stop",
                       descriptions: dict | None = None) -> None:
        """Names (and descriptions, keyed by these arguments' names) of the outputs saying that and when
        the motion stopped, and of the setting that terminates the simulation then."""
        names = dict(stopped=stopped, stop_time=stop_time, terminate=terminate)
        self.stop = _Stop({}, {})
        for name in names.values():
            self._check_name(name, "stop variable")
        unknown = set(descriptions or {}) - set(names)
        if unknown:
            raise ValueError(f"stop_variables: descriptions of unknown variables {sorted(unknown)}; valid: "
                             f"{', '.join(names)}")
        self.stop = _Stop(names, dict(descriptions or {}))

    # ---- describing: charts ----
    def chart_change(self, initial, final, new_values) -> None:
        """The transition map from chart `initial` to chart `final`: {state symbol: its value in `final`},
        expressions of the states in `initial` (states not named keep their values)."""
        i, f = self._chart(initial), self._chart(final)
        if i == f:
            raise ValueError(f"chart_change from {initial!r} to itself")
        new = {self._state_names(s)[0]: self._scalar(e, f"the change of {s} from chart {initial} to {final}")
               for s, e in new_values.items()}
        self.chart_changes[(i, f)] = new

    def chart_rule(self, indicator, target, name: str = "chart_indicator", description: str = "") -> None:
        """When to leave each chart and for which: indicator (per chart, of the states) > 0 while the chart
        is kept -- a state event where it falls through 0 and checked after every integrator step --,
        target (per chart, of the states) the chart index to change to. The chart changed to should have
        its indicator well above 0 there (hysteresis), so that charts do not chatter."""
        if self.n_chart < 2:
            raise ValueError("chart_rule: the model has one chart (give OdeModel(charts=(...)))")
        self._check_name(name, "chart indicator")
        self.rule = _ChartRule(name, self._per_chart(indicator, "the chart indicator"),
                               self._per_chart(target, "the chart rule's target"), description)

    def initial_chart(self, expression) -> None:
        """The chart to start in: an expression (an index) of parameters and initial parameters."""
        if self.n_chart < 2:
            raise ValueError("initial_chart: the model has one chart")
        self.start_chart = self._scalar(expression, "the initial chart")

    # ---- helpers ----
    def _chart(self, chart) -> int:
        if isinstance(chart, str) and chart in self.charts:
            return self.charts.index(chart)
        if isinstance(chart, (int, np.integer)) and not isinstance(chart, bool) and 0 <= chart < self.n_chart:
            return int(chart)
        raise ValueError(f"unknown chart {chart!r}; valid: {', '.join(self.charts) or '0'} "
                         f"(or an index 0 .. {self.n_chart - 1})")

    def _per_chart(self, value, what: str, size: int = 1) -> list:
        """One expression per chart from an expression, a dict {chart: expression} or a function of the chart."""
        if isinstance(value, dict):
            by_index = {self._chart(k): v for k, v in value.items()}
            missing = [self.charts[k] if self.charts else str(k) for k in range(self.n_chart) if k not in by_index]
            if missing:
                raise ValueError(f"{what}: no expression for chart(s) {', '.join(missing)}")
            items = [by_index[k] for k in range(self.n_chart)]
        elif callable(value) and not isinstance(value, (ca.SX, ca.MX, ca.DM)):
            items = [value(k) for k in range(self.n_chart)]
        else:
            items = [value] * self.n_chart
        return [self._scalar(v, what, size) for v in items]

    def _variant(self, variant: dict) -> dict:
        options = {o.name: o for o in self.options}
        for name, value in variant.items():
            if name not in options:
                raise ValueError(f"variant: {name!r} is no option of {self.identifier}; options: "
                                 f"{', '.join(options) or 'none'}")
            if value not in options[name].values:
                raise ValueError(f"variant: {value!r} is no value of option {name} ({', '.join(options[name].values)})")
        return dict(variant)

    def _state_names(self, states) -> list[str]:
        if isinstance(states, (list, tuple)):
            items = list(states)
        elif isinstance(states, ca.SX) and states.numel() > 1:
            items = ca.vertsplit(states)
        else:
            items = [states]
        names = []
        for sym in items:
            for e in self.states:
                if isinstance(sym, ca.SX) and sym.is_symbolic() and sym.numel() == 1 and ca.is_equal(sym, e.symbol):
                    names.append(e.name)
                    break
            else:
                raise ValueError(f"{sym!r} is not a state of {self.identifier} (use the symbol state() returned)")
        return names

    @staticmethod
    def _scalar(expression, what: str, size: int = 1) -> ca.SX:
        try:
            expr = ca.SX(expression)
        except NotImplementedError:            # CasADi's answer to any other type (a string, an MX, None)
            raise ValueError(f"{what} must be a CasADi SX expression or a number, got {type(expression).__name__}") from None
        if expr.numel() != size or (size > 1 and expr.size2() != 1):
            raise ValueError(f"{what} must be {'a scalar' if size == 1 else f'a column of {size}'}, got shape {expr.shape}")
        if expr.is_constant() and not np.all(np.isfinite(np.array(ca.DM(expr)))):
            raise ValueError(f"{what} must be finite, got {float(expr) if size == 1 else np.array(ca.DM(expr)).ravel()}")
        return expr

    # ---- to the FMU ----
    def spec(self):
        """The model as CasADi Functions of (t, x, u, p) for code generation (fmu_build.codegen.ModelSpec)."""
        from .ode_lowering import model_spec
        return model_spec(self)

    def interface(self):
        """The FMU's variables and equations (fmu_build.interface.FmuInterface: what build_fmu builds)."""
        from .ode_lowering import fmu_interface
        return fmu_interface(self)


def load_model(reference):
    """The model of 'path/to/file.py:function' or 'package.module:function' (the function returns an
    OdeModel or an FmuInterface)."""
    from .interface import FmuInterface
    where, sep, function = str(reference).rpartition(":")
    if not sep or not where or not function:
        raise ValueError(f"a model is given as path/to/file.py:function or package.module:function, got {reference!r}")
    if where.endswith(".py") or "/" in where or "\\" in where:
        file = Path(where)
        if not file.is_file():
            raise FileNotFoundError(f"no model file {where!r}")
        spec = importlib.util.spec_from_file_location(f"beermat_user_model_{abs(hash(file.resolve()))}", file)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    else:
        try:
            module = importlib.import_module(where)
        except ModuleNotFoundError as exc:
            raise ValueError(f"no module {where!r} ({exc})") from None
    make = getattr(module, function, None)
    if not callable(make):
        raise ValueError(f"{where} has no function {function!r}")
    model = make()
    if not isinstance(model, (OdeModel, FmuInterface)):
        raise ValueError(f"{reference} returned {type(model).__name__}; it must return an OdeModel")
    return model
