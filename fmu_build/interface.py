"""The FMU interface of a model: its variables and the CasADi Functions of its initial state.

Every variable carries its value reference (globally unique, = its index),
type, causality, variability, start, unit, description and bounds, and its
*kind* — what it is inside the generated C (a parameter p[i], an initial
condition ic[i], an input u[i], a state x[i], a derivative, an output y[i],
or a solver setting). The modelDescription.xml of both FMI versions and the
C variable table are written from this one list.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import casadi as ca

from .codegen import ModelSpec
from .shared_lists import FMU_STATISTICS, SETTINGS, SOLVER_METHODS, SOLVER_STATS

SOLVERS = SOLVER_METHODS
#: the tolerances' declared ranges: where the embedded solvers mean something
RTOL_RANGE = (1e-12, 0.1)
ATOL_RANGE = (1e-15, 0.1)
#: the embedded solvers' default tolerances
DEFAULT_RTOL, DEFAULT_ATOL = 1e-4, 1e-7


@dataclass
class Variable:
    name: str
    type: str                   # Float64, Boolean, String, Int32
    causality: str              # independent, parameter, input, output, local
    variability: str            # fixed, continuous, discrete
    kind: str                   # one of shared_lists.VARIABLE_KINDS
    index: int = 0              # into p, ic, u, x, y or g (or the setting's or statistic's code)
    start: object = None
    unit: str = ""
    description: str = ""
    low: float | None = None
    low_open: bool = False
    high: float | None = None
    initial: str | None = None  # exact, calculated
    derivative_of: int | None = None   # vr of the state (derivatives)
    nominal: float | None = None
    options: tuple = ()         # String variables: the allowed values
    start_ic: int | None = None # a state whose start value is settable: its index in the initial conditions
    vr: int = -1


@dataclass
class FmuInterface:
    identifier: str
    description: str
    spec: ModelSpec
    variables: list[Variable]
    ic_names: tuple             # the initial-condition vector ic: initial parameters, settable start values
    init: list                  # per chart: (ic, p) -> x (the initial state in that chart)
    initial_chart: ca.Function  # (ic, p) -> the chart to start in
    notes: str = ""             # for the FMU's documentation: what the events do
    experiment: dict = field(default_factory=lambda: dict(stopTime=2.0, stepSize=0.002))   # DefaultExperiment (s)
    icon: bytes | None = None   # PNG shown by FMI tools

    def __post_init__(self):
        for vr, v in enumerate(self.variables):
            v.vr = vr

    def by_kind(self, kind: str) -> list[Variable]:
        return [v for v in self.variables if v.kind == kind]

    def default_vectors(self) -> tuple[list, list]:
        """(ic, p) at the variables' start values: the initial-condition vector and the parameters, options as
        the codes of their defaults."""
        ic, p = [0.0] * len(self.ic_names), [0.0] * self.spec.n_p
        for v in self.variables:
            if v.kind == "ic":
                ic[v.index] = float(v.start)
            elif v.start_ic is not None:
                ic[v.start_ic] = float(v.start)
            elif v.kind == "param":
                p[v.index] = float(v.start)
            elif v.kind == "option":
                p[v.index] = float(v.options.index(v.start))
        return ic, p

    def variable(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)


def _setting(name, type_, start, description, **kw) -> Variable:
    return Variable(name, type_, "parameter", "fixed", "setting", SETTINGS.index(kw.pop("code", name)), start,
                    description=description, initial="exact", **kw)


def time_variable() -> Variable:
    return Variable("time", "Float64", "independent", "continuous", "time", 0, None, "s", "simulation time")


def solver_settings() -> list[Variable]:
    """rtol, atol and solver: the settings of the embedded Co-Simulation solvers."""
    (r_lo, r_hi), (a_lo, a_hi) = RTOL_RANGE, ATOL_RANGE
    return [
        _setting("rtol", "Float64", DEFAULT_RTOL, f"relative tolerance of the Co-Simulation solver ({r_lo:g} .. "
                 f"{r_hi:g}; an importer's tolerance sets it unless it is set explicitly)",
                 low=r_lo, high=r_hi),
        _setting("atol", "Float64", DEFAULT_ATOL, f"absolute tolerance of the Co-Simulation solver ({a_lo:g} .. "
                 f"{a_hi:g}; state i's absolute tolerance is atol times its nominal)", low=a_lo, high=a_hi),
        _setting("solver", "String", "auto", "Co-Simulation solver: auto (DOPRI54, switching to RODAS4 when stiff, to ROW23 "
                 "when stiff and rtol >= 1e-2), ROW23, DOPRI54 or RODAS4", options=SOLVER_METHODS)]


def statistic_variables() -> list[Variable]:
    """The solver statistics as Int32 outputs."""
    return [Variable(name, "Int32", "output", "discrete", "statistic", SOLVER_STATS.index(stat), None, "",
                     f"{text} (Co-Simulation; 0 in Model Exchange)", initial="calculated")
            for name, stat, text in FMU_STATISTICS]


def derivative_unit(unit: str) -> str:
    """The unit of a time derivative: 'm' -> 'm/s', 'm/s' -> 'm/s2', 'm/s2' -> 'm/s3', '' -> '1/s'."""
    if not unit or unit == "1":
        return "1/s"
    m = re.search(r"/s(\d*)$", unit)
    if m:
        return f"{unit[:m.start()]}/s{int(m.group(1) or 1) + 1}"
    return f"{unit}/s"
