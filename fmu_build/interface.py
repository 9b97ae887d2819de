"""The FMU interface of each model: its variables, from the models' own metadata.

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

from beermat_fmi.model import charts, effective, full
from beermat_fmi.model.parameters import (Aerodynamics, Disk, EffectiveConstants,
                                          EffectiveInitialConditions, EffectiveParameters, Environment,
                                          InitialConditions, Torque)

from .codegen import ModelSpec
from .shared_lists import FMU_STATISTICS, SETTINGS, SOLVER_METHODS, SOLVER_STATS
from .specs import effective_spec, full_spec

SOLVERS = SOLVER_METHODS
LAMINAR = full.LAMINAR_FORMS
#: the tolerances' declared ranges: where the embedded solvers mean something
RTOL_RANGE = (1e-12, 0.1)
ATOL_RANGE = (1e-15, 0.1)
#: defaults from the work-precision curve of the paper's throw (benchmarks/bench_cosim.py prints it)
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
    ic_names: tuple
    init: list                  # per chart: ic -> x (the initial state in that chart)
    initial_chart: ca.Function | None = None    # ic -> the chart to start in (charted models)
    notes: str = ""             # for the FMU's documentation: what the events do
    experiment: dict = field(default_factory=lambda: dict(stopTime=2.0, stepSize=0.002))   # DefaultExperiment (s)
    disk_icon: bool = False     # the FMU carries the disk icon (fmu_build.icon)

    def __post_init__(self):
        for vr, v in enumerate(self.variables):
            v.vr = vr

    def by_kind(self, kind: str) -> list[Variable]:
        return [v for v in self.variables if v.kind == kind]

    def variable(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)


def _meta_vars(groups, kind: str, names=None) -> list[Variable]:
    out = []
    for cls in groups:
        for name in cls.field_names():
            m = cls.field_info(name)
            default = getattr(cls(), name)
            out.append(Variable(name, "Float64", "parameter", "fixed", kind, 0, default,
                                "" if m["unit"] == "1" else m["unit"], m["description"],
                                m.get("low"), bool(m.get("low_open")), m.get("high"), "exact"))
    for i, v in enumerate(out):
        v.index = i if names is None else names.index(v.name)
    return out


def _setting(name, type_, start, description, **kw) -> Variable:
    return Variable(name, type_, "parameter", "fixed", "setting", SETTINGS.index(kw.pop("code", name)), start,
                    description=description, initial="exact", **kw)


def time_variable() -> Variable:
    return Variable("time", "Float64", "independent", "continuous", "time", 0, None, "s", "simulation time")


def solver_settings(rtol_note: str = "") -> list[Variable]:
    """rtol, atol and solver: the settings of the embedded Co-Simulation solvers (rtol_note ends
    rtol's description)."""
    (r_lo, r_hi), (a_lo, a_hi) = RTOL_RANGE, ATOL_RANGE
    return [
        _setting("rtol", "Float64", DEFAULT_RTOL, f"relative tolerance of the Co-Simulation solver ({r_lo:g} .. "
                 f"{r_hi:g}; an importer's tolerance sets it unless it is set explicitly){rtol_note}",
                 low=r_lo, high=r_hi),
        _setting("atol", "Float64", DEFAULT_ATOL, f"absolute tolerance of the Co-Simulation solver ({a_lo:g} .. "
                 f"{a_hi:g}, in the units of each state)", low=a_lo, high=a_hi),
        _setting("solver", "String", "auto", "Co-Simulation solver: auto (DOPRI54, switching to ROW23 when stiff, "
                 "to RODAS4 when stiff and rtol < 1e-5), ROW23, DOPRI54 or RODAS4", options=SOLVER_METHODS)]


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


def _common_settings(event_names: dict) -> list[Variable]:
    """Solver settings, the floor as the terminal event, statistics and event indicators."""
    rtol, atol, solver = solver_settings(
        f"; the default {DEFAULT_RTOL:g} (atol {DEFAULT_ATOL:g}) lands the paper's throw within 1e-6 m of the "
        "exact flight (measured: 3e-7 m)")
    settings = [
        Variable("t_landing", "Float64", "output", "discrete", "stop_time", 0, None, "s",
                 "time of the landing on the floor (0 while flying)", initial="calculated"),
        Variable("landed", "Boolean", "output", "discrete", "stopped", 0, None, "",
                 "the disk has landed on the floor", initial="calculated"),
        rtol, atol,
        _setting("floor", "Boolean", True, "the floor z = 0 ends the flight (false: fly through it); "
                 "a start below it is an error, one on it moving down lands at the start", code="stop_event"),
        _setting("terminate_on_landing", "Boolean", False, "on landing terminate the simulation (false: the disk "
                 "rests on the floor, outputs frozen)", code="terminate_on_stop"),
        solver,
    ]
    events = [Variable(name, "Float64", "local", "continuous", "event", i, None, unit, text, initial="calculated")
              for i, (name, unit, text) in event_names.items()]
    return settings + statistic_variables() + events


_FLOOR_NOTES = ("The floor z = 0 is a state event: afterwards the disk rests (outputs frozen) or, with "
                "terminate_on_landing, the simulation ends. A start below the floor is an error; a start on it "
                "moving down lands at the start time.")
_FLOOR_EVENT = (0, ("floor_indicator", "m", "event indicator of the floor: the height z while flying, "
                    "1 once landed or without floor"))


_UNITS = {"x": "m", "y": "m", "z": "m", "theta": "rad", "phi": "rad", "psi": "rad",
          "vx": "m/s", "vy": "m/s", "vz": "m/s", "p_theta": "rad/s", "p_phi": "rad/s", "p_psi": "rad/s",
          "vartheta": "rad", "dvartheta": "rad/s"}
_STATE_TEXT = {"x": "position x (initial flight direction)", "y": "position y (sideways)",
               "z": "height", "theta": "polar angle of the axis D in the current chart",
               "phi": "azimuth of D in the current chart", "psi": "rotation angle about D",
               "vx": "velocity x", "vy": "velocity y", "vz": "velocity z",
               "p_theta": "rate of theta", "p_phi": "rate of phi", "p_psi": "rate of psi",
               "vartheta": "tilt: 0 sidespin, -pi/2 backspin, +pi/2 topspin", "dvartheta": "tilt rate"}
_NOMINAL = {"p_psi": 50.0, "p_theta": 10.0, "p_phi": 10.0, "vx": 5.0, "vy": 1.0, "vz": 1.0}


def _states_and_derivatives(names, outputs_also) -> list[Variable]:
    states = [Variable(n, "Float64", "output" if n in outputs_also else "local", "continuous", "state", i,
                       None, _UNITS[n], _STATE_TEXT[n], initial="calculated", nominal=_NOMINAL.get(n))
              for i, n in enumerate(names)]
    ders = []
    for i, n in enumerate(names):
        ders.append(Variable(f"der({n})", "Float64", "local", "continuous", "der", i, None, derivative_unit(_UNITS[n]),
                             f"time derivative of {n}", initial="calculated", derivative_of=i))
    return states + ders


def full_interface() -> FmuInterface:
    """BeerMat: the full model (DESIGN.md's interface contract)."""
    spec = full_spec_with_laminar_option()
    params = _meta_vars((Disk, Environment, Aerodynamics, Torque), "param", list(full.PARAMETER_NAMES))
    ics = _meta_vars((InitialConditions,), "ic", list(charts.IC_NAMES))
    inputs = [Variable(f"wind_{c}", "Float64", "input", "continuous", "input", i, 0.0, "m/s",
                       f"air velocity {c} (wind)") for i, c in enumerate("xyz")]
    outputs_also = ("x", "y", "z", "vx", "vy", "vz")
    states = _states_and_derivatives(full.STATE_NAMES, outputs_also)
    out_text = {"Dx": ("1", "symmetry axis D, x"), "Dy": ("1", "symmetry axis D, y"),
                "Dz": ("1", "symmetry axis D, z"), "spin": ("rad/s", "angular velocity about D"),
                "alpha": ("rad", "angle of attack (0 .. pi/2)"),
                "backspin_angle": ("rad", "angle between the spin axis and the backspin axis -e_z x v_h")}
    outputs = [Variable(n, "Float64", "output", "continuous", "output", full.OUTPUT_NAMES.index(n), None,
                        "" if out_text[n][0] == "1" else out_text[n][0], out_text[n][1], initial="calculated")
               for n in out_text]
    chart_event = (1, ("chart_indicator", "", "event indicator of the chart boundary: 0.8 - |cos theta| "
                       "(the chart changes where it falls through 0), 1 once landed"))
    settings = _common_settings(dict([_FLOOR_EVENT, chart_event])) + [
        Variable("laminar", "String", "parameter", "fixed", "option", spec.n_p - 1, "invariant", "",
                 "laminar damping: invariant (torque, chart-free; default) or paper (the appendix literally; not a "
                 "torque, so its flight depends on where the charts switch: 0.6 deg in the axis and 5 cm "
                 "over 6 s between two valid switching thresholds, see 'beermat-fmi check'; it also depends on "
                 "where the importer changes chart: Model Exchange changes it at chart_indicator's state event "
                 "(where the importer locates it; at its steps if it handles none), Co-Simulation after the "
                 "embedded solver's step past the boundary, not located: 1.4 mm from the located flight "
                 "within 1 s of a tumbling throw at rtol 1e-10)",
                 initial="exact", options=LAMINAR),
        Variable("chart", "Int32", "output", "discrete", "chart", 0, None, "",
                 "coordinate chart of the angles: 0 x, 1 y, 2 z", initial="calculated")]
    time = [time_variable()]
    init = [_second_output(charts.initial_state_function(k)) for k in range(3)]
    return FmuInterface("BeerMat", "Flying spinning thin disk: the full 12-state rigid-body model of "
                        "Ostmeyer, Schuermann, Urbach, Eur. Phys. J. Plus 136, 769 (2021)",
                        spec, time + params + ics + [v for v in settings if v.type == "Float64"] + inputs
                        + states + outputs + [v for v in settings if v.type != "Float64"],
                        charts.IC_NAMES, init, charts.initial_chart_function(),
                        _FLOOR_NOTES + " The angles use one of three charts, changed where chart_indicator falls "
                        "through 0 (a state event) and after integrator steps (a step event).", disk_icon=True)


def effective_interface() -> FmuInterface:
    """BeerMatEffective: the effective theory (8 states)."""
    spec = effective_spec()
    phys = [Variable(n, "Float64", "parameter", "fixed", "param", i, None) for i, n in
            enumerate(("m", "r", "rho", "g", "omega0"))]
    src = {"m": Disk, "r": Disk, "rho": Environment, "g": Environment}
    for v in phys:
        if v.name == "omega0":
            m = EffectiveParameters.OMEGA0
            v.start, v.unit, v.description = EffectiveParameters().omega0, m["unit"], m["description"]
            v.low, v.low_open = m["low"], m["low_open"]
        else:
            m = src[v.name].field_info(v.name)
            v.start, v.unit, v.description = getattr(src[v.name](), v.name), m["unit"], m["description"]
            v.low, v.low_open, v.high = m.get("low"), bool(m.get("low_open")), m.get("high")
        v.initial = "exact"
    consts = _meta_vars((EffectiveConstants,), "param", list(effective.PARAMETER_NAMES))
    ic_names = effective.STATE_NAMES
    ics = _meta_vars((EffectiveInitialConditions,), "ic", [f"{n}0" for n in ic_names])
    states = _states_and_derivatives(effective.STATE_NAMES, ("x", "y", "z", "vx", "vy", "vz", "vartheta"))
    outputs = [Variable("lambda", "Float64", "output", "continuous", "output", 7, None, "1/s",
                        "slow decay rate of the tilt linearised about backspin at the current speed (minus the largest real part of its eigenvalues; defined in every regime)",
                        initial="calculated")]
    time = [time_variable()]
    settings = _common_settings(dict([_FLOOR_EVENT]))
    ic = ca.SX.sym("ic", len(ic_names))
    init = [ca.Function("initial_state_effective", [ic], [ic], ["ic"], ["x"])]
    return FmuInterface("BeerMatEffective", "Effective theory of a flying spinning thin disk "
                        "(Ostmeyer, Schuermann, Urbach, Eur. Phys. J. Plus 136, 769 (2021))",
                        spec, time + phys + consts + ics + [v for v in settings if v.type == "Float64"]
                        + states + outputs + [v for v in settings if v.type != "Float64"],
                        tuple(f"{n}0" for n in ic_names), init, notes=_FLOOR_NOTES, disk_icon=True)


def _second_output(fn: ca.Function) -> ca.Function:
    """ic -> x of an initial-state Function ic -> (D, x)."""
    ic = ca.SX.sym("ic", fn.size1_in(0))
    return ca.Function(fn.name(), [ic], [fn(ic)[1]], ["ic"], ["x"])


def full_spec_with_laminar_option() -> ModelSpec:
    """The full model with the laminar form chosen at run time by a last parameter (0 invariant, 1 paper):
    one generated right-hand side per chart and form, dispatched in C (no if_else evaluating both)."""
    forms = [full_spec(form) for form in LAMINAR]
    inv = forms[0]
    n_p = inv.n_p + 1

    def widened(f: ca.Function, name: str) -> ca.Function:
        t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", inv.n_x), ca.SX.sym("u", inv.n_u), ca.SX.sym("p", n_p)
        return ca.Function(name, [t, x, u, p], [f(t, x, u, p[:inv.n_p])])
    rhs = [widened(forms[v].rhs[k], f"BeerMat_rhs{k * len(LAMINAR) + v}")
           for k in range(3) for v in range(len(LAMINAR))]
    inv.outputs = [widened(f, f"BeerMat_out{k}") for k, f in enumerate(inv.outputs)]
    inv.events = [widened(f, f"BeerMat_g{k}") for k, f in enumerate(inv.events)]
    inv.rhs, inv.n_p, inv.n_variant, inv.variant_param = rhs, n_p, len(LAMINAR), n_p - 1
    return inv
