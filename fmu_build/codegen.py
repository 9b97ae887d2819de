"""C code from CasADi Functions: the model part of a native solver library or an FMU.

``generate(spec, out_dir)`` writes three files:

- ``<id>_casadi.c/.h`` — CasADi's generated code of every Function of the
  spec (right-hand sides, Jacobians, outputs, chart changes, derivatives),
  made warning-free under ``-Wall -Wextra`` by marking unused parameters;
- ``model_config.h`` — sizes and constants;
- ``<id>_model.c`` — the glue implementing ``c/model.h`` over them.

Nothing numeric is typed here: every expression comes from the spec's
CasADi Functions.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from . import shared_lists
from .lu_codegen import jacobian_entries, lu_c

C_DIR = Path(__file__).parent / "c"
#: the hand-written C files whose external symbols are internal to an FMU (namespace.h renames them)
#: the FMU core, by concern (fmu_internal.h lists the parts)
CORE_C = ("fmu_instance.c", "fmu_equations.c", "fmu_variables.c", "fmu_me.c", "fmu_cs.c", "fmu_derivatives.c", "fmu_state.c")
#: the embedded solver: its driver and its table of methods
SOLVER_C = ("solver.c", "solver_methods.c", "solver_state.c")
INTERNAL_C = (*SOLVER_C, "model_problem.c", *CORE_C)


@dataclass
class ModelSpec:
    """A model as CasADi Functions, per chart, all with inputs (t, x, u, p).

    rhs[m] -> xdot for mode m = chart * n_variant + variant (variant: the
    mixed-radix number of the option codes in p[i] for (i, n_values) in
    variant_params, the last fastest -- String options choosing a form of
    the equations; one generated function each, dispatched in C),
    outputs[k] -> y, events[k] -> g (the event indicators, a
    state event where one falls through 0; none if empty). stop_event: the
    index in g of the terminal event (the motion stops there), or None. For
    charted models chart_next[k]: x -> the chart to use next (the
    chart-selection rule), chart_change[(i, f)]: x -> x re-expressed in
    chart f, and chart_event: the index in g of the chart boundary (where
    chart_next changes), or None.
    """
    identifier: str
    n_x: int
    n_u: int
    n_p: int
    n_y: int
    rhs: list
    outputs: list
    events: list = field(default_factory=list)
    stop_event: int | None = None
    chart_next: list = field(default_factory=list)
    chart_change: dict = field(default_factory=dict)
    chart_event: int | None = None
    variant_params: tuple = ()                  # ((index in p, number of values), ...) of the options
    state_names: tuple = ()
    output_names: tuple = ()
    resets: dict = field(default_factory=dict)
    extra: list = field(default_factory=list)   # further Functions to generate (FMI derivatives)
    nominals: tuple = ()                        # each state's typical size (> 0; empty: all 1)

    def __post_init__(self):
        bad = [i for i in self.resets if not 0 <= i < self.n_event or i in (self.stop_event, self.chart_event)]
        if bad:
            raise ValueError(f"{self.identifier}: reset events {bad} are not separate event indicators "
                             f"(0 .. {self.n_event - 1}, not the stop or chart event)")

    @property
    def n_chart(self) -> int:
        return len(self.outputs)

    @property
    def n_variant(self) -> int:
        n = 1
        for _, count in self.variant_params:
            n *= count
        return n

    @property
    def n_mode(self) -> int:
        return len(self.rhs)

    @property
    def n_event(self) -> int:
        return self.events[0].size1_out(0) if self.events else 0

    def event_rates(self) -> list[ca.Function]:
        """Per mode (t, x, u, p) -> (g, dg/dt along the motion)."""
        out = []
        for k, f in enumerate(self.rhs if self.events else []):
            g = self.events[k // self.n_variant]
            t, x, u, p = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate("txup"))
            gk = g(t, x, u, p)
            gdot = ca.jtimes(gk, x, f(t, x, u, p)) + ca.jacobian(gk, t)
            out.append(ca.Function(f"{self.identifier}_events{k}", [t, x, u, p], [gk, gdot]))
        return out

    def input_rates(self) -> list[ca.Function]:
        """Per mode (t, x, u, p, du) -> (df/du) du: the rate of xdot from moving inputs (the
        Rosenbrock methods' df/dt under interpolated inputs)."""
        out = []
        for k, f in enumerate(self.rhs):
            t, x, u, p = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate("txup"))
            du = ca.SX.sym("du", self.n_u)
            rate = ca.jtimes(f(t, x, u, p), u, du) if self.n_u else ca.SX.zeros(self.n_x)
            out.append(ca.Function(f"{self.identifier}_du{k}", [t, x, u, p, du], [ca.densify(rate)]))
        return out

    def jacobians(self) -> list[ca.Function]:
        """Per mode (t, x, u, p) -> (J = df/dx sparse, T = df/dt dense), by AD."""
        out = []
        for k, f in enumerate(self.rhs):
            t, x, u, p = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate("txup"))
            xdot = f(t, x, u, p)
            out.append(ca.Function(f"{self.identifier}_jac{k}", [t, x, u, p],
                                   [ca.jacobian(xdot, x), ca.densify(ca.jacobian(xdot, t))]))
        return out


def _silence_unused_parameters(code: str) -> str:
    """Add ``(void)name;`` for every parameter of every function definition."""
    pattern = re.compile(r"^(?P<head>[A-Za-z_][\w \*]*?\b\w+)\((?P<params>[^)]*)\)\s*\{\s*$", re.M)

    def fix(m: re.Match) -> str:
        params = [p.strip() for p in m.group("params").split(",")]
        names = [re.findall(r"\w+", p)[-1] for p in params if p and p != "void"]
        casts = "".join(f" (void){n};" for n in names)
        return m.group(0) + ("\n " + casts if casts else "")
    return pattern.sub(fix, code)


def _caller(f: ca.Function) -> str:
    """A static C wrapper calling CasADi's function f with stack work arrays."""
    name = f.name()
    return f"""
static int call_{name}(const double **arg, double **res) {{
    int iw[{f.sz_iw() + 1}];
    double w[{f.sz_w() + 1}];
    const double *a[{max(f.sz_arg(), 1)}] = {{0}};
    double *r[{max(f.sz_res(), 1)}] = {{0}};
    for (int i = 0; i < {f.n_in()}; i++) a[i] = arg[i];
    for (int i = 0; i < {f.n_out()}; i++) r[i] = res[i];
    return {name}(a, r, iw, w, 0);
}}
"""


_DEFINITION = re.compile(r"^(?!static\b|typedef\b|extern\b|enum\b|struct\b)[A-Za-z_][\w \*]*?\b([A-Za-z_]\w*)\s*[\(\[=]")


def external_symbols(paths) -> list[str]:
    """Names of the functions and variables the C files define with external linkage."""
    names = set()
    for path in paths:
        for line in Path(path).read_text().splitlines():
            m = _DEFINITION.match(line)
            if m and not line.rstrip().endswith(";") or (m and "=" in line):
                names.add(m.group(1))
    return sorted(names)


def write_namespace(out_dir: Path, identifier: str, c_files) -> Path:
    """namespace.h: every external symbol of c_files renamed <identifier>_<name>, so that the sources
    of several FMUs can be compiled into one program (the FMI functions are prefixed by the
    standard's FMI2_FUNCTION_PREFIX / FMI3_FUNCTION_PREFIX instead)."""
    defines = "".join(f"#define {n} {identifier}_{n}\n" for n in external_symbols(c_files)
                      if not n.startswith(f"{identifier}_"))
    path = Path(out_dir) / "namespace.h"
    path.write_text(f"/* generated by beermat_fmi.fmu_build.codegen: {identifier}'s internal symbols */\n"
                    f"#ifndef NAMESPACE_H\n#define NAMESPACE_H\n{defines}#endif\n")
    return path


def _int_array(name: str, values) -> str:
    values = list(values) or [0]
    return f"static const int {name}[{len(values)}] = {{{', '.join(str(int(v)) for v in values)}}};\n"


def _events_c(events: list[ca.Function]) -> str:
    """model_events over the per-chart (g, dg/dt) Functions."""
    signature = ("int model_events(int chart, double t, const double *x, const double *u, const double *p, "
                 "double *g, double *gdot) {")
    if not events:
        return f"\n{signature}\n    (void)chart; (void)t; (void)x; (void)u; (void)p; (void)g; (void)gdot;\n    return 0;\n}}\n"
    cases = "".join(f"    case {k}: return call_{f.name()}(arg, res);\n" for k, f in enumerate(events))
    return f"""
{signature}
    double gd[MODEL_NEVENT];
    const double *arg[4] = {{&t, x, u, p}};
    double *res[2] = {{g, gdot ? gdot : gd}};
    switch (model_mode(chart, p)) {{
{cases}    default: return -1;
    }}
}}
"""


def _resets_c(spec: ModelSpec) -> str:
    """model_reset over the per-event reset Functions (the same in every chart)."""
    cases = "".join(f"    case {i}: return call_{spec.resets[i].name()}(arg, res) ? -1 : 1;\n" for i in sorted(spec.resets))
    return f"""
int model_reset(int event, int chart, double t, const double *x, const double *u, const double *p,
                double *x_new, double *stop) {{
    const double *arg[4] = {{&t, x, u, p}};
    double *res[2] = {{x_new, stop}};
    (void)chart; (void)arg; (void)res;
    switch (event) {{
{cases}    default: return 0;
    }}
}}
"""


def _config_h(spec: ModelSpec) -> str:
    """model_config.h: the model's sizes and event indices."""
    ident = spec.identifier
    return f"""/* generated by beermat_fmi.fmu_build.codegen for {ident} */
#ifndef MODEL_CONFIG_H
#define MODEL_CONFIG_H
#define MODEL_IDENTIFIER "{ident}"
#define MODEL_NX {spec.n_x}
#define MODEL_NU {spec.n_u}
#define MODEL_NP {spec.n_p}
#define MODEL_NY {spec.n_y}
#define MODEL_NCHART {spec.n_chart}
#define MODEL_NEVENT {spec.n_event}
#define MODEL_STOP_EVENT {-1 if spec.stop_event is None else spec.stop_event}
#define MODEL_CHART_EVENT {-1 if spec.chart_event is None else spec.chart_event}
#define MODEL_RESET_MASK {sum(1 << i for i in spec.resets)}u
#endif
"""


def _mode_c(spec: ModelSpec) -> str:
    """model_mode: the chart and the options' codes in p as the index of the generated variant."""
    checks = "".join(f"    c = (int)p[{i}];\n    if (c < 0 || c >= {n}) return -1;\n    v = v * {n} + c;\n"
                     for i, n in spec.variant_params)
    return f"""
int model_mode(int chart, const double *p) {{
    int v = 0{", c" if checks else ""};
    (void)p;
{checks}    if (chart < 0 || chart >= MODEL_NCHART) return -1;
    return chart * {spec.n_variant} + v;
}}
"""


def _equations_c(spec: ModelSpec, jacs: list) -> str:
    """model_rhs, model_outputs and model_jac (dense from the sparse Jacobian) over the generated Functions."""
    return f"""
int model_rhs(int chart, double t, const double *x, const double *u, const double *p, double *xdot) {{
    const double *arg[4] = {{&t, x, u, p}};
    double *res[1] = {{xdot}};
    switch (model_mode(chart, p)) {{
{"".join(f"    case {k}: return call_{f.name()}(arg, res);{chr(10)}" for k, f in enumerate(spec.rhs))}    default: return -1;
    }}
}}

int model_outputs(int chart, double t, const double *x, const double *u, const double *p, double *y) {{
    const double *arg[4] = {{&t, x, u, p}};
    double *res[1] = {{y}};
    switch (chart) {{
{"".join(f"    case {k}: return call_{f.name()}(arg, res);{chr(10)}" for k, f in enumerate(spec.outputs))}    default: return -1;
    }}
}}

int model_jac(int chart, double t, const double *x, const double *u, const double *p, double *J, double *T) {{
    double nz[MODEL_NX * MODEL_NX];
    const double *arg[4] = {{&t, x, u, p}};
    double *res[2] = {{nz, T}};
    const int *colind, *row;
    int status;
    switch (model_mode(chart, p)) {{
{"".join(f"    case {k}: status = call_{J.name()}(arg, res); colind = jac_colind{k}; row = jac_row{k}; break;{chr(10)}" for k, J in enumerate(jacs))}    default: return -1;
    }}
    memset(J, 0, sizeof(double) * MODEL_NX * MODEL_NX);
    for (int c = 0; c < MODEL_NX; c++)
        for (int k = colind[c]; k < colind[c + 1]; k++) J[row[k] + c * MODEL_NX] = nz[k];
    return status;
}}
"""


def _input_rate_c(rates: list) -> str:
    """model_rhs_input_rate over the per-mode (t, x, u, p, du) -> (df/du) du Functions."""
    cases = "".join(f"    case {k}: return call_{f.name()}(arg, res);\n" for k, f in enumerate(rates))
    return f"""
int model_rhs_input_rate(int chart, double t, const double *x, const double *u, const double *p,
                         const double *du, double *rate) {{
    const double *arg[5] = {{&t, x, u, p, du}};
    double *res[1] = {{rate}};
    switch (model_mode(chart, p)) {{
{cases}    default: return -1;
    }}
}}
"""


def _chart_update_c(spec: ModelSpec) -> str:
    """model_chart_update: the chart rule, then the transition map to the chart it picks."""
    if spec.n_chart > 1:
        next_cases = "".join(f"    case {k}: status = call_{f.name()}(arg, res); break;\n"
                             for k, f in enumerate(spec.chart_next))
        change_cases = "".join(f"        case {i * spec.n_chart + f}: status = call_{fn.name()}(carg, cres); break;\n"
                               for (i, f), fn in spec.chart_change.items())
        return f"""
int model_chart_update(int *chart, double *x) {{
    double next_code, xn[MODEL_NX];
    const double *arg[1] = {{x}};
    double *res[1] = {{&next_code}};
    int status, next;
    switch (*chart) {{
{next_cases}    default: return -1;
    }}
    if (status) return -1;
    next = (int)next_code;
    if (next == *chart) return 0;
    if (next < 0 || next >= MODEL_NCHART) return -1;
    {{
        const double *carg[1] = {{x}};
        double *cres[1] = {{xn}};
        switch (*chart * MODEL_NCHART + next) {{
{change_cases}        default: return -1;
        }}
    }}
    if (status) return -1;
    memcpy(x, xn, sizeof xn);
    *chart = next;
    return 1;
}}
"""
    return "\nint model_chart_update(int *chart, double *x) { (void)chart; (void)x; return 0; }\n"


def _casadi_sources(spec: ModelSpec, functions: list, out_dir: Path) -> Path:
    """<id>_casadi.c/.h: CasADi's code of every Function, warning-free under -Wall -Wextra."""
    cg = ca.CodeGenerator(f"{spec.identifier}_casadi.c", {"with_header": True, "with_export": False,
                                                           "casadi_real": "double", "casadi_int": "int"})
    for f in functions:
        cg.add(f)
    cg.generate(str(out_dir) + "/")
    casadi_c = out_dir / f"{spec.identifier}_casadi.c"
    casadi_c.write_text(_silence_unused_parameters(casadi_c.read_text()))
    return casadi_c


def generate(spec: ModelSpec, out_dir: Path) -> list[Path]:
    """Write the model's C sources into out_dir; return their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ident = spec.identifier
    jacs = spec.jacobians()
    events = spec.event_rates()
    rates = spec.input_rates()
    resets = [spec.resets[i] for i in sorted(spec.resets)]
    functions = [*spec.rhs, *jacs, *rates, *spec.outputs, *events, *spec.chart_next, *spec.chart_change.values(),
                 *resets, *spec.extra]
    casadi_c = _casadi_sources(spec, functions, out_dir)
    (out_dir / "model_config.h").write_text(_config_h(spec))
    shared_lists.write(out_dir)
    active = sorted({j for J in jacs for j in range(spec.n_x)
                     if J.sparsity_out(0).colind()[j + 1] > J.sparsity_out(0).colind()[j]})
    glue = [f'/* generated by beermat_fmi.fmu_build.codegen: the model interface of {ident} */\n',
            '#include <math.h>\n#include <string.h>\n#include "model.h"\n',
            f'#include "{ident}_casadi.h"\n']
    glue += [_caller(f) for f in functions if f not in spec.extra]
    for k, J in enumerate(jacs):
        sp = J.sparsity_out(0)
        glue.append(_int_array(f"jac_colind{k}", sp.colind()))
        glue.append(_int_array(f"jac_row{k}", sp.row()))
    glue += [_mode_c(spec), _events_c(events), _resets_c(spec), _equations_c(spec, jacs), _input_rate_c(rates),
              _chart_update_c(spec)]
    glue.append(f"const int model_jac_active[{max(len(active), 1)}] = {{{', '.join(map(str, active)) or '0'}}};\n")
    glue.append(f"const int model_n_jac_active = {len(active)};\n")
    glue.append(lu_c(jacs, spec.n_x, active))
    nonzeros = sorted(r + c * spec.n_x for r, c in jacobian_entries(jacs))
    glue.append(f"const int model_jac_nonzeros[{max(len(nonzeros), 1)}] = {{{', '.join(map(str, nonzeros)) or '0'}}};\n")
    glue.append(f"const int model_n_jac_nonzeros = {len(nonzeros)};\n")
    nominals = spec.nominals or (1.0,) * spec.n_x
    glue.append(f"const double model_nominals[{spec.n_x}] = {{{', '.join(repr(float(v)) for v in nominals)}}};\n")
    model_c = out_dir / f"{ident}_model.c"
    model_c.write_text("".join(glue))
    write_namespace(out_dir, ident, [model_c, *(C_DIR / n for n in INTERNAL_C)])
    return [casadi_c, out_dir / f"{ident}_casadi.h", out_dir / "model_config.h", model_c]
