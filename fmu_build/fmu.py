"""Building FMUs: generated C + the shared FMI layer, compiled and packed with modelDescription.xml.

``build_fmu(model, fmi_version, out_dir)`` writes ``<Id>-fmi<v>.fmu`` holding
Model Exchange and Co-Simulation, ``binaries/`` for each platform built
(fmu_build.platforms), ``sources/`` (everything needed to rebuild, plus
``buildDescription.xml`` for FMI 3), ``documentation/index.html`` and the
model's icon if it has one; the archive is reproducible (fmu_build.archive).
"""

from __future__ import annotations

import hashlib
import html
import re
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from xml.sax.saxutils import quoteattr

import casadi as ca
import fmpy

from . import archive, codegen, compiler, icons
from .platforms import native as native_platform, resolve as resolve_platforms
from .interface import DEFAULT_RTOL, FmuInterface, Variable
from .shared_lists import CAUSALITIES, SETTINGS, SOLVER_MAX_STATES, VARIABLE_KINDS, VARIABLE_TYPES


def _tool() -> str:
    try:
        from importlib.metadata import version
        return f"beermat-fmi {version('beermat-fmi')}"
    except Exception:          # not installed (run from a source tree): the name alone
        return "beermat-fmi"


GENERATION_TOOL = _tool()       # modelDescription's generationTool: the builder and its version
FMI_HEADERS = {2: ["fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"],
               3: ["fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"]}
SHARED_C = ["solver.c", "solver.h", "model.h", "model_problem.c", "model_problem.h", "fmu_common.c",
            "fmu_common.h", "fmu_types.h", "state_io.h"]
#: the SI base units FMI knows (BaseUnit attributes) and derived units in them
_SI_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_SI_DERIVED = {"N": {"kg": 1, "m": 1, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2}, "W": {"kg": 1, "m": 2, "s": -3},
               "Pa": {"kg": 1, "m": -1, "s": -2}, "Hz": {"s": -1}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
               "C": {"s": 1, "A": 1}, "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2}}
_UNIT_FACTOR = re.compile(r"^([A-Za-z]+?)(-?\d+)?$")


def base_units(unit: str) -> dict:
    """SI exponents of a unit written as factors joined by '.' (times) and '/' (divided by), each with an
    optional integer power: 'm/s2', 'kg.m2', 'N.m', 'Pa.s', '1/s'. Unknown symbols are an error."""
    exponents: dict = {}
    for i, part in enumerate(unit.split("/")):
        if i > 1:
            raise BuildError(f"unit {unit!r}: at most one '/'")
        for factor in part.split("."):
            if factor == "1":                 # '1/s': a dimensionless numerator
                continue
            m = _UNIT_FACTOR.match(factor)
            if not m or (m.group(1) not in _SI_BASE and m.group(1) not in _SI_DERIVED):
                raise BuildError(f"unit {unit!r}: unknown factor {factor!r} (SI symbols: "
                                 f"{', '.join((*_SI_BASE, *_SI_DERIVED))}, joined by '.' and '/', powers as 'm2')")
            power = int(m.group(2) or 1) * (-1 if i else 1)
            for base, e in ({m.group(1): 1} if m.group(1) in _SI_BASE else _SI_DERIVED[m.group(1)]).items():
                exponents[base] = exponents.get(base, 0) + e * power
    return {b: exponents[b] for b in _SI_BASE if exponents.get(b)}


class BuildError(RuntimeError):
    """Building an FMU failed."""


def fmu_filename(interface: FmuInterface, fmi_version: int) -> str:
    return f"{interface.identifier}-fmi{fmi_version}.fmu"


def load_interface(model) -> FmuInterface:
    """The FmuInterface of a model: an OdeModel, an FmuInterface, or 'path/file.py:function' /
    'package.module:function' naming a function that returns one."""
    from .ode import OdeModel, load_model
    if isinstance(model, str):
        model = load_model(model)
    itf = model.interface() if isinstance(model, OdeModel) else model
    if not isinstance(itf, FmuInterface):
        raise ValueError(f"cannot build an FMU from {type(model).__name__}; give an OdeModel or an FmuInterface")
    if itf.spec.n_x > SOLVER_MAX_STATES:
        raise BuildError(f"{itf.identifier}: {itf.spec.n_x} states; the embedded solvers take at most "
                         f"{SOLVER_MAX_STATES}")
    if itf.spec.n_y < 1:
        raise BuildError(f"{itf.identifier}: no outputs (give a state output=True or an output)")
    events = sorted(v.index for v in itf.by_kind("event"))
    if events != list(range(itf.spec.n_event)):
        raise BuildError(f"{itf.identifier}: event indicator variables {events} for {itf.spec.n_event} indicators")
    for v in itf.variables:
        if v.unit:
            base_units(v.unit)
    return itf


def token(itf: FmuInterface) -> str:
    h = hashlib.sha256(repr([(v.name, v.type, v.causality, v.kind, v.index, v.start) for v in itf.variables]).encode()
                       + itf.identifier.encode()).hexdigest()
    return "{" + f"{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}" + "}"


# ---- derivative and initialisation Functions -------------------------------

def _fmu_functions(itf: FmuInterface) -> tuple[list, list, list]:
    spec = itf.spec
    dd, ad = [], []
    for k, f in enumerate(spec.rhs):                  # per mode: chart * n_variant + variant
        y = spec.outputs[k // spec.n_variant]
        t, x, u, p = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate("txup"))
        F = ca.vertcat(f(t, x, u, p), y(t, x, u, p))
        xu = ca.vertcat(x, u)
        sx, su = ca.SX.sym("sx", spec.n_x), ca.SX.sym("su", spec.n_u)
        d = ca.jtimes(F, xu, ca.vertcat(sx, su))
        dd.append(ca.Function(f"{spec.identifier}_dd{k}", [t, x, u, p, sx, su],
                              [d[:spec.n_x], d[spec.n_x:]]))
        bf, by = ca.SX.sym("bf", spec.n_x), ca.SX.sym("by", spec.n_y)
        b = ca.jtimes(F, xu, ca.vertcat(bf, by), True)
        ad.append(ca.Function(f"{spec.identifier}_ad{k}", [t, x, u, p, bf, by],
                              [b[:spec.n_x], b[spec.n_x:]]))
    init = []
    ic, p = ca.SX.sym("ic", len(itf.ic_names)), ca.SX.sym("p", spec.n_p)
    for k, fn in enumerate(itf.init):
        init.append(ca.Function(f"{spec.identifier}_init{k}", [ic, p], [fn(ic, p)]))
    init.append(ca.Function(f"{spec.identifier}_init_chart", [ic, p], [itf.initial_chart(ic, p)]))
    return dd, ad, init


def _c_number(x: float) -> str:
    return repr(float(x)) if x == x and abs(x) != float("inf") else "0.0"


def _fmu_c(itf: FmuInterface, dd, ad, init) -> tuple[str, str]:
    """fmu_model.h and <Id>_fmu.c: the variable table and the generated FMU functions."""
    spec = itf.spec
    rows, option_arrays = [], []
    for v in itf.variables:
        options, n_options = "0", 0
        if v.type == "String":
            start = v.options.index(v.start)
            options, n_options = f"options_{v.vr}", len(v.options)
            option_arrays.append(f"static const char *const {options}[{n_options}] = "
                                 f"{{{', '.join(chr(34) + o + chr(34) for o in v.options)}}};\n")
        elif v.type == "Boolean":
            start = int(bool(v.start))
        else:
            start = 0.0 if v.start is None else v.start
        rows.append(f'    {{"{v.name}", T_{v.type.upper()}, K_{v.kind.upper()}, {v.index}, '
                    f'C_{v.causality.upper()}, {_c_number(start)}, {_c_number(v.low or 0.0)}, '
                    f'{_c_number(v.high or 0.0)}, {int(v.low is not None)}, {int(v.low_open)}, '
                    f'{int(v.high is not None)}, {options}, {n_options}, '
                    f'{-1 if v.start_ic is None else v.start_ic}}},')
    assert all(v.type in VARIABLE_TYPES and v.kind in VARIABLE_KINDS and v.causality in CAUSALITIES
               for v in itf.variables)
    state_out = [spec.output_names.index(n) if n in spec.output_names else -1 for n in spec.state_names]
    nominals = [v.nominal or 1.0 for v in itf.by_kind("state")]
    codes = {v.index: vr for vr, v in enumerate(itf.variables) if v.kind == "setting"}
    setting_vr = [codes.get(code, -1) for code in range(len(SETTINGS))]
    header = f"""/* generated by beermat_fmi.fmu_build.fmu for {itf.identifier} */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H
#include "fmu_types.h"
#include "model_config.h"
#define FMU_NVARS {len(itf.variables)}
#define FMU_NIC {len(itf.ic_names)}
#define FMU_TOKEN "{token(itf)}"
extern const FmuVar fmu_vars[FMU_NVARS];
extern const double fmu_nominals[MODEL_NX];
extern const int fmu_state_output_index[MODEL_NX];
extern const int fmu_setting_vr[FMU_N_SETTINGS];
int fmu_model_initial_state(const double *ic, const double *p, int *chart, double *x);
int fmu_model_directional(int chart, double t, const double *x, const double *u, const double *p,
                          const double *sx, const double *su, double *dxdot, double *dy);
int fmu_model_adjoint(int chart, double t, const double *x, const double *u, const double *p,
                      const double *bxdot, const double *by, double *bx, double *bu);
#endif
"""
    init_code = f"""
int fmu_model_initial_state(const double *ic, const double *p, int *chart, double *x) {{
    double code;
    const double *arg[2] = {{ic, p}};
    double *res[1] = {{&code}};
    if (call_{init[-1].name()}(arg, res)) return -1;
    res[0] = x;
    switch ((int)code) {{
{"".join(f"    case {k}: if (call_{f.name()}(arg, res)) return -1; break;{chr(10)}" for k, f in enumerate(init[:-1]))}    default: return -1;
    }}
    *chart = (int)code;
    return 0;
}}
"""
    cases_dd = "".join(f"    case {k}: return call_{f.name()}(arg, res);\n" for k, f in enumerate(dd))
    cases_ad = "".join(f"    case {k}: return call_{f.name()}(arg, res);\n" for k, f in enumerate(ad))
    body = f"""/* generated by beermat_fmi.fmu_build.fmu: variables and FMU functions of {itf.identifier} */
#include <math.h>
#include <string.h>
#include "fmu_model.h"
#include "model.h"
#include "{spec.identifier}_casadi.h"
{"".join(codegen._caller(f) for f in [*dd, *ad, *init])}
{"".join(option_arrays)}
const FmuVar fmu_vars[FMU_NVARS] = {{
{chr(10).join(rows)}
}};
const double fmu_nominals[MODEL_NX] = {{{", ".join(_c_number(n) for n in nominals)}}};
const int fmu_state_output_index[MODEL_NX] = {{{", ".join(map(str, state_out))}}};
const int fmu_setting_vr[FMU_N_SETTINGS] = {{{", ".join(map(str, setting_vr))}}};   /* by setting code */
{init_code}
int fmu_model_directional(int chart, double t, const double *x, const double *u, const double *p,
                          const double *sx, const double *su, double *dxdot, double *dy) {{
    const double *arg[6] = {{&t, x, u, p, sx, su}};
    double *res[2] = {{dxdot, dy}};
    switch (model_mode(chart, p)) {{
{cases_dd}    default: return -1;
    }}
}}

int fmu_model_adjoint(int chart, double t, const double *x, const double *u, const double *p,
                      const double *bxdot, const double *by, double *bx, double *bu) {{
    const double *arg[6] = {{&t, x, u, p, bxdot, by}};
    double *res[2] = {{bx, bu}};
    switch (model_mode(chart, p)) {{
{cases_ad}    default: return -1;
    }}
}}
"""
    return header, body


# ---- model structure ------------------------------------------------------------

def _dependencies(itf: FmuInterface) -> dict:
    """Structural dependencies: outputs/derivatives on (x, u); initial unknowns on (ic, p, u)."""
    spec = itf.spec
    t = ca.SX.sym("t")
    x, u, p = ca.SX.sym("x", spec.n_x), ca.SX.sym("u", spec.n_u), ca.SX.sym("p", spec.n_p)
    ic = ca.SX.sym("ic", len(itf.ic_names))
    dx_xu, dy_xu, dx0, dy0, x0d = set(), set(), set(), set(), set()
    known_init = ca.vertcat(ic, p, u)
    stop0, chart0 = set(), set()       # discrete initial unknowns: which knowns they depend on at all
    events = spec.event_rates()
    for m in range(spec.n_mode):                      # every chart and variant
        k = m // spec.n_variant
        f, y = spec.rhs[m](t, x, u, p), spec.outputs[k](t, x, u, p)
        xu = ca.vertcat(x, u)
        for S, target in ((ca.jacobian(f, xu).sparsity(), dx_xu), (ca.jacobian(y, xu).sparsity(), dy_xu)):
            target.update(zip(S.get_triplet()[0], S.get_triplet()[1]))
        xk = itf.init[k](ic, p)
        f0, y0 = spec.rhs[m](t, xk, u, p), spec.outputs[k](t, xk, u, p)
        for expr, target in ((f0, dx0), (y0, dy0), (xk, x0d)):
            S = ca.jacobian(expr, known_init).sparsity()
            target.update(zip(S.get_triplet()[0], S.get_triplet()[1]))
        if spec.stop_event is not None:
            g, gdot = events[m](t, xk, u, p)
            stop = ca.vertcat(g[spec.stop_event], gdot[spec.stop_event])
            stop0.update(j for j in range(known_init.numel()) if ca.depends_on(stop, known_init[j]))
    if spec.n_chart > 1:
        c0 = itf.initial_chart(ic, p)
        chart0.update(j for j in range(known_init.numel()) if ca.depends_on(c0, known_init[j]))
    return dict(dx_xu=dx_xu, dy_xu=dy_xu, dx0=dx0, dy0=dy0, x0=x0d, stop0=stop0, chart0=chart0,
                n_ic=len(itf.ic_names), n_p=spec.n_p, n_x=spec.n_x)


def _structure(itf: FmuInterface):
    """(outputs, derivatives, initial unknowns): lists of (variable, [known variables])."""
    dep = _dependencies(itf)
    n_x, n_ic, n_p = dep["n_x"], dep["n_ic"], dep["n_p"]
    state = {v.index: v for v in itf.by_kind("state")}
    inp = {v.index: v for v in itf.by_kind("input")}
    icv = {v.index: v for v in itf.by_kind("ic")}
    icv.update({v.start_ic: v for v in itf.variables if v.start_ic is not None})
    par = {v.index: v for v in itf.by_kind("param")}

    def xu_var(j):
        return state[j] if j < n_x else inp[j - n_x]

    def init_var(j):
        if j < n_ic:
            return icv[j]
        if j < n_ic + n_p:
            return par.get(j - n_ic)      # None: the hidden laminar flag (a String setting)
        return inp[j - n_ic - n_p]

    def deps(pairs, row, conv):
        return sorted({conv(j).vr: conv(j) for i, j in pairs if i == row and conv(j) is not None}.values(),
                      key=lambda v: v.vr)

    outputs = []
    for v in itf.variables:
        if v.causality != "output":
            continue
        if v.kind == "output":
            outputs.append((v, deps(dep["dy_xu"], v.index, xu_var)))
        elif v.kind == "state":
            outputs.append((v, [v]))
        else:       # discrete outputs (chart, landing, statistics): no direct dependence on current knowns
            outputs.append((v, []))
    derivatives = [(v, deps(dep["dx_xu"], v.index, xu_var)) for v in itf.by_kind("der")]
    initial = []
    for v in itf.variables:
        if v.kind == "state":
            if v.initial != "exact":
                initial.append((v, deps(dep["x0"], v.index, init_var)))
        elif v.kind == "der":
            initial.append((v, deps(dep["dx0"], v.index, init_var)))
        elif v.kind == "output":
            initial.append((v, deps(dep["dy0"], v.index, init_var)))
        elif v.kind in ("stopped", "stop_time"):
            initial.append((v, deps(((0, j) for j in dep["stop0"]), 0, init_var)))
        elif v.kind == "chart":
            initial.append((v, deps(((0, j) for j in dep["chart0"]), 0, init_var)))
        elif v.kind == "statistic":
            initial.append((v, []))
    return outputs, derivatives, sorted(initial, key=lambda e: e[0].vr)


# ---- modelDescription.xml -----------------------------------------------------------

def _attrs(**kw) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


def _fmt(x) -> str:
    return "true" if x is True else "false" if x is False else repr(float(x)) if isinstance(x, (int, float)) else str(x)


def _units_xml(itf: FmuInterface) -> str:
    used = sorted({v.unit for v in itf.variables if v.unit})
    items = "".join(f'    <Unit name="{u}"><BaseUnit{_attrs(**base_units(u))}/></Unit>\n' for u in used)
    return f"  <UnitDefinitions>\n{items}  </UnitDefinitions>\n"


def _bounds(v: Variable) -> dict:
    out = {}
    if v.low is not None and not v.low_open:
        out["min"] = _fmt(v.low)
    if v.high is not None:
        out["max"] = _fmt(v.high)
    return out


def _start_allowed(v: Variable) -> bool:
    return v.start is not None and v.initial != "calculated" and v.causality != "independent"


def _scalar_attrs(v: Variable) -> dict:
    a = dict(name=v.name, valueReference=v.vr, description=v.description or None,
             causality=v.causality, variability=v.variability)
    if v.initial and v.causality not in ("input", "independent"):
        a["initial"] = v.initial
    return a


def _float_attrs(itf: FmuInterface, v: Variable, reference_offset: int) -> dict:
    """unit, bounds, nominal and derivative (by index + 1 in FMI 2, by value reference in FMI 3)."""
    a = dict(unit=v.unit or None, **_bounds(v))
    if v.derivative_of is not None:
        a["derivative"] = itf.by_kind("state")[v.derivative_of].vr + reference_offset
    if v.nominal:
        a["nominal"] = _fmt(v.nominal)
    return a


def model_description(itf: FmuInterface, fmi_version: int, sources: list[str], generated: int = 0) -> str:
    """modelDescription.xml; ``generated``: generationDateAndTime (s since 1970, UTC)."""
    ident = itf.identifier
    outputs, derivatives, initial = _structure(itf)
    common = dict(canGetAndSetFMUstate="true", canSerializeFMUstate="true")
    src = "".join(f'      <File name="{s}"/>\n' for s in sources if s.endswith(".c"))
    cats = ('  <LogCategories>\n    <Category name="logEvents" description="events: initialization, chart changes, stop events"/>\n'
            '    <Category name="logStatusError" description="errors"/>\n  </LogCategories>\n')
    exp = itf.experiment
    default = (f'  <DefaultExperiment startTime="0" stopTime="{_fmt(exp["stopTime"])}" tolerance="{DEFAULT_RTOL!r}" '
               f'stepSize="{_fmt(exp["stepSize"])}"/>\n')
    n_event = itf.spec.n_event
    if fmi_version == 2:
        head = (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0"'
                f'{_attrs(modelName=ident, guid=token(itf), description=itf.description, generationTool=GENERATION_TOOL, generationDateAndTime=archive.iso_time(generated), variableNamingConvention="flat", numberOfEventIndicators=n_event)}>\n'
                f'  <ModelExchange{_attrs(modelIdentifier=ident, completedIntegratorStepNotNeeded="false", canNotUseMemoryManagementFunctions="true", providesDirectionalDerivative="true", **common)}>\n'
                f'    <SourceFiles>\n{src}    </SourceFiles>\n  </ModelExchange>\n'
                f'  <CoSimulation{_attrs(modelIdentifier=ident, canHandleVariableCommunicationStepSize="true", canInterpolateInputs="false", maxOutputDerivativeOrder="0", canNotUseMemoryManagementFunctions="true", providesDirectionalDerivative="true", **common)}>\n'
                f'    <SourceFiles>\n{src}    </SourceFiles>\n  </CoSimulation>\n')
        body = [head, _units_xml(itf), cats, default, "  <ModelVariables>\n"]
        for v in itf.variables:
            a = _scalar_attrs(v)
            t = {"Float64": "Real", "Int32": "Integer"}.get(v.type, v.type)
            inner = _float_attrs(itf, v, 1) if v.type == "Float64" else {}
            if _start_allowed(v):
                inner["start"] = _fmt(v.start)
            body.append(f"    <ScalarVariable{_attrs(**a)}>\n      <{t}{_attrs(**inner)}/>\n    </ScalarVariable>\n")
        body.append("  </ModelVariables>\n  <ModelStructure>\n")

        def unknowns(tag, entries):
            if not entries:
                return ""
            rows = "".join(f'      <Unknown index="{v.vr + 1}" dependencies="{" ".join(str(d.vr + 1) for d in deps)}"/>\n'
                           for v, deps in entries)
            return f"    <{tag}>\n{rows}    </{tag}>\n"
        body += [unknowns("Outputs", outputs), unknowns("Derivatives", derivatives),
                 unknowns("InitialUnknowns", initial), "  </ModelStructure>\n</fmiModelDescription>\n"]
        return "".join(body)
    # FMI 3.0
    common3 = dict(canGetAndSetFMUState="true", canSerializeFMUState="true", providesDirectionalDerivatives="true",
                   providesAdjointDerivatives="true")
    head = (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="3.0"'
            f'{_attrs(modelName=ident, instantiationToken=token(itf), description=itf.description, generationTool=GENERATION_TOOL, generationDateAndTime=archive.iso_time(generated), variableNamingConvention="flat")}>\n'
            f'  <ModelExchange{_attrs(modelIdentifier=ident, needsCompletedIntegratorStep="true", **common3)}/>\n'
            f'  <CoSimulation{_attrs(modelIdentifier=ident, canHandleVariableCommunicationStepSize="true", mightReturnEarlyFromDoStep="true", canReturnEarlyAfterIntermediateUpdate="false", hasEventMode="false", **common3)}/>\n')
    body = [head, _units_xml(itf), cats, default, "  <ModelVariables>\n"]
    for v in itf.variables:
        a = _scalar_attrs(v)
        if v.type == "Float64":
            a.update(_float_attrs(itf, v, 0))
        if v.type == "String":
            inner = f'<Start value={quoteattr(v.start)}/>' if _start_allowed(v) else ""
            body.append(f"    <String{_attrs(**a)}>{inner}</String>\n")
            continue
        if _start_allowed(v):
            a["start"] = _fmt(v.start)
        body.append(f"    <{v.type}{_attrs(**a)}/>\n")
    body.append("  </ModelVariables>\n  <ModelStructure>\n")
    for tag, entries in (("Output", outputs), ("ContinuousStateDerivative", derivatives)):
        for v, deps in entries:
            body.append(f'    <{tag} valueReference="{v.vr}" dependencies="{" ".join(str(d.vr) for d in deps)}"/>\n')
    for v, deps in initial:
        if v.causality == "output" or v.kind in ("state", "der"):
            body.append(f'    <InitialUnknown valueReference="{v.vr}" dependencies="{" ".join(str(d.vr) for d in deps)}"/>\n')
    for v in itf.by_kind("event"):
        body.append(f'    <EventIndicator valueReference="{v.vr}"/>\n')
    body.append("  </ModelStructure>\n</fmiModelDescription>\n")
    return "".join(body)


def build_description(itf: FmuInterface, sources: list[str]) -> str:
    files = "".join(f'      <SourceFile name="{s}"/>\n' for s in sources if s.endswith(".c"))
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{itf.identifier}">\n    <SourceFileSet language="C99">\n'
            f'{files}    </SourceFileSet>\n  </BuildConfiguration>\n</fmiBuildDescription>\n')


def documentation(itf: FmuInterface, fmi_version: int) -> str:
    rows = "".join(f"<tr><td>{html.escape(v.name)}</td><td>{v.vr}</td><td>{v.causality}</td><td>{v.type}</td>"
                   f"<td>{'' if v.start is None else html.escape(_fmt(v.start))}</td><td>{html.escape(v.unit)}</td>"
                   f"<td>{html.escape(v.description)}</td></tr>\n" for v in itf.variables)
    return (f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{itf.identifier}</title></head><body>\n"
            f"<h1>{itf.identifier} (FMI {fmi_version}.0, Model Exchange and Co-Simulation)</h1>\n"
            f"<p>{html.escape(itf.description)}. Built by beermat-fmi. SI units. The Co-Simulation interface "
            "integrates with embedded solvers: <code>solver</code> = auto (DOPRI54 switching to ROW23, or RODAS4 "
            "at tight tolerance, when the problem turns stiff), ROW23 or RODAS4 (Rosenbrock, analytic Jacobian) or "
            "DOPRI54, tolerances <code>rtol</code>, "
            f"<code>atol</code>. {html.escape(itf.notes)}</p>\n"
            "<p>FMU state: plain numbers (little-endian 8-byte words, checksummed, versioned) that restore in "
            "another process; a state restores only into an instance of the same FMU, FMI version and "
            "interface. Compiling <code>sources/</code> together with other FMUs: define "
            f"<code>FMI{fmi_version}_FUNCTION_PREFIX={itf.identifier}_</code>; internal symbols carry the model "
            "identifier always.</p>\n"
            "<table border='1'><tr><th>name</th><th>value reference</th><th>causality</th><th>type</th>"
            f"<th>start</th><th>unit</th><th>description</th></tr>\n{rows}</table>\n</body></html>\n")


# ---- build ----------------------------------------------------------------

def write_sources(itf: FmuInterface, fmi_version: int, dest: Path) -> list[str]:
    """All C sources of the FMU into dest; returns their names."""
    dd, ad, init = _fmu_functions(itf)
    spec = itf.spec
    spec.extra = [*dd, *ad, *init]
    codegen.generate(spec, dest)
    header, body = _fmu_c(itf, dd, ad, init)
    (dest / "fmu_model.h").write_text(header)
    (dest / f"{itf.identifier}_fmu.c").write_text(body)
    codegen.write_namespace(dest, itf.identifier, [dest / f"{itf.identifier}_model.c", dest / f"{itf.identifier}_fmu.c",
                                                   *(codegen.C_DIR / n for n in codegen.INTERNAL_C)])
    for name in SHARED_C + [f"fmi{fmi_version}Functions.c"]:
        shutil.copy(codegen.C_DIR / name, dest / name)
    headers = Path(fmpy.__file__).parent / "c-code"
    for name in FMI_HEADERS[fmi_version]:
        shutil.copy(headers / name, dest / name)
    c_files = [f"{itf.identifier}_casadi.c", f"{itf.identifier}_model.c", f"{itf.identifier}_fmu.c",
               "solver.c", "model_problem.c", "fmu_common.c", f"fmi{fmi_version}Functions.c"]
    others = sorted(p.name for p in dest.iterdir() if p.name not in c_files)
    return c_files + others


def platform_dir(fmi_version: int) -> str:
    """binaries/<folder> of this machine's binary in an FMI 2 or 3 FMU."""
    return native_platform().folder(fmi_version)


def build_fmu(model, fmi_version: int, out_dir: Path | str = "build", extra_cflags=None, platforms=None) -> Path:
    """Build one FMU of `model` (see load_interface) into out_dir; returns its path.

    ``platforms``: names of the platforms to carry binaries for (see fmu_build.platforms; default:
    every platform whose compiler is on this machine, the native one always). Compiler warnings fail
    the build, on every platform."""
    if fmi_version not in (2, 3):
        raise ValueError(f"unknown FMI version {fmi_version!r}; valid: 2, 3")
    targets, _ = resolve_platforms(platforms)
    itf = load_interface(model)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    epoch = archive.generation_time()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "fmu"
        src = root / "sources"
        src.mkdir(parents=True)
        names = write_sources(itf, fmi_version, src)
        c_files = [src / n for n in names if n.endswith(".c")]

        def compile_for(target):
            bindir = root / "binaries" / target.folder(fmi_version)
            bindir.mkdir(parents=True)
            warnings = compiler.compile_shared(c_files, bindir / f"{itf.identifier}{target.suffix}", [src],
                                               extra_cflags, platform=target)
            if warnings.strip():
                raise BuildError(f"compiler warnings building {itf.identifier} (FMI {fmi_version}) for "
                                 f"{target.name}:\n{warnings}")
        with ThreadPoolExecutor(max_workers=len(targets)) as pool:     # the compilers run in parallel
            list(pool.map(compile_for, targets))
        (root / "modelDescription.xml").write_text(model_description(itf, fmi_version, names, epoch))
        if fmi_version == 3:
            (src / "buildDescription.xml").write_text(build_description(itf, names))
        (root / "documentation").mkdir()
        (root / "documentation" / "index.html").write_text(documentation(itf, fmi_version))
        if itf.icon and fmi_version == 2:
            (root / "model.png").write_bytes(itf.icon)
        elif itf.icon:
            (root / "terminalsAndIcons").mkdir()
            (root / "terminalsAndIcons" / "icon.png").write_bytes(itf.icon)
            (root / "terminalsAndIcons" / "terminalsAndIcons.xml").write_text(icons.terminals_and_icons_xml())
        target = out_dir / fmu_filename(itf, fmi_version)
        tmp_zip = Path(tmp) / target.name
        archive.write_archive(root, tmp_zip, epoch)
        shutil.move(str(tmp_zip), target)
    return target


def build_fmus(model, out_dir: Path | str = "build", versions=(2, 3), platforms=None) -> list[Path]:
    """The FMI 2.0 and 3.0 FMUs (each with Model Exchange and Co-Simulation) of one model: an OdeModel,
    an FmuInterface, 'path/to/file.py:function' or 'package.module:function'. Returns their paths.
    ``platforms`` as in build_fmu."""
    itf = load_interface(model)
    return [build_fmu(itf, v, out_dir, platforms=platforms) for v in versions]
