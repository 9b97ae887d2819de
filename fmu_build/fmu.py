"""Building FMUs: generated C + the shared FMI layer, compiled and packed with modelDescription.xml.

``build_fmu(model, fmi_version, out_dir)`` writes ``<Id>-fmi<v>.fmu`` holding
Model Exchange and Co-Simulation, ``binaries/`` for each platform built
(fmu_build.platforms), ``sources/`` (everything needed to rebuild, plus
``buildDescription.xml`` for FMI 3), ``documentation/index.html`` and the
model's icon if it has one; the archive is reproducible (fmu_build.archive).
"""

from __future__ import annotations

import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import casadi as ca
import fmpy

from . import archive, codegen, compiler, icons
from .model_description import (BuildError, base_units, build_description, documentation,  # noqa: F401
                                model_description, token)                                  # (re-exported)
from .platforms import native as native_platform, resolve as resolve_platforms
from .interface import FmuInterface
from .shared_lists import CAUSALITIES, SETTINGS, SOLVER_MAX_STATES, VARIABLE_KINDS, VARIABLE_TYPES


FMI_HEADERS = {2: ["fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"],
               3: ["fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"]}
SHARED_C = [*codegen.SOLVER_C, "solver.h", "solver_internal.h", "model.h", "model_problem.c", "model_problem.h",
            *codegen.CORE_C, "fmu_common.h", "fmu_internal.h", "fmu_types.h", "state_io.h"]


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


# ---- derivative and initialisation Functions -------------------------------

def _output_derivatives(spec, k: int) -> ca.Function:
    """Mode k's (t, x, u, p, du1, du2) -> (dy/dt, d2y/dt2): the outputs' time derivatives along the
    motion, the inputs moving with first and second derivatives du1, du2 (exact, by AD)."""
    f, y = spec.rhs[k], spec.outputs[k // spec.n_variant]
    t, x, u, p = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate("txup"))
    du1, du2 = ca.SX.sym("du1", spec.n_u), ca.SX.sym("du2", spec.n_u)
    xdot = f(t, x, u, p)

    def rate(e):
        r = ca.jtimes(e, x, xdot) + ca.densify(ca.jacobian(e, t))
        if spec.n_u:
            r += ca.jtimes(e, u, du1) + ca.jtimes(e, du1, du2)
        return r
    y1 = rate(y(t, x, u, p))
    return ca.Function(f"{spec.identifier}_od{k}", [t, x, u, p, du1, du2], [y1, rate(y1)])


def _fmu_functions(itf: FmuInterface) -> tuple[list, list, list, list]:
    spec = itf.spec
    dd, ad = [], []
    od = [_output_derivatives(spec, k) for k in range(len(spec.rhs))]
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
    return dd, ad, od, init


def _c_number(x: float) -> str:
    return repr(float(x)) if x == x and abs(x) != float("inf") else "0.0"


def _variable_table(itf: FmuInterface) -> tuple[list, list]:
    """The C rows of the variable table and the option arrays of its String variables."""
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
    return rows, option_arrays


def _fmu_header(itf: FmuInterface) -> str:
    """fmu_model.h: the sizes, the token and the generated FMU functions' declarations."""
    return f"""/* generated by beermat_fmi.fmu_build.fmu for {itf.identifier} */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H
#include "fmu_types.h"
#include "model_config.h"
#define FMU_NVARS {len(itf.variables)}
#define FMU_NIC {len(itf.ic_names)}
#define FMU_TOKEN "{token(itf)}"
extern const FmuVar fmu_vars[FMU_NVARS];
extern const int fmu_state_output_index[MODEL_NX];
extern const int fmu_setting_vr[FMU_N_SETTINGS];
int fmu_model_initial_state(const double *ic, const double *p, int *chart, double *x);
int fmu_model_directional(int chart, double t, const double *x, const double *u, const double *p,
                          const double *sx, const double *su, double *dxdot, double *dy);
int fmu_model_adjoint(int chart, double t, const double *x, const double *u, const double *p,
                      const double *bxdot, const double *by, double *bx, double *bu);
int fmu_model_output_derivatives(int chart, double t, const double *x, const double *u, const double *p,
                                 const double *du1, const double *du2, double *y1, double *y2);
#endif
"""


def _initial_state_c(init: list) -> str:
    """fmu_model_initial_state over the (ic, p) -> x Functions per chart and (ic, p) -> chart (the last)."""
    return f"""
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


def _fmu_c(itf: FmuInterface, dd, ad, od, init) -> tuple[str, str]:
    """fmu_model.h and <Id>_fmu.c: the variable table and the generated FMU functions."""
    spec = itf.spec
    rows, option_arrays = _variable_table(itf)
    state_out = [spec.output_names.index(n) if n in spec.output_names else -1 for n in spec.state_names]
    codes = {v.index: vr for vr, v in enumerate(itf.variables) if v.kind == "setting"}
    setting_vr = [codes.get(code, -1) for code in range(len(SETTINGS))]
    cases_dd = "".join(f"    case {k}: return call_{f.name()}(arg, res);\n" for k, f in enumerate(dd))
    cases_ad = "".join(f"    case {k}: return call_{f.name()}(arg, res);\n" for k, f in enumerate(ad))
    cases_od = "".join(f"    case {k}: return call_{f.name()}(arg, res);\n" for k, f in enumerate(od))
    body = f"""/* generated by beermat_fmi.fmu_build.fmu: variables and FMU functions of {itf.identifier} */
#include <math.h>
#include <string.h>
#include "fmu_model.h"
#include "model.h"
#include "{spec.identifier}_casadi.h"
{"".join(codegen._caller(f) for f in [*dd, *ad, *od, *init])}
{"".join(option_arrays)}
const FmuVar fmu_vars[FMU_NVARS] = {{
{chr(10).join(rows)}
}};
const int fmu_state_output_index[MODEL_NX] = {{{", ".join(map(str, state_out))}}};
const int fmu_setting_vr[FMU_N_SETTINGS] = {{{", ".join(map(str, setting_vr))}}};   /* by setting code */
{_initial_state_c(init)}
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

int fmu_model_output_derivatives(int chart, double t, const double *x, const double *u, const double *p,
                                 const double *du1, const double *du2, double *y1, double *y2) {{
    const double *arg[6] = {{&t, x, u, p, du1, du2}};
    double *res[2] = {{y1, y2}};
    switch (model_mode(chart, p)) {{
{cases_od}    default: return -1;
    }}
}}
"""
    return _fmu_header(itf), body




# ---- build ----------------------------------------------------------------

def write_sources(itf: FmuInterface, fmi_version: int, dest: Path) -> list[str]:
    """All C sources of the FMU into dest; returns their names."""
    dd, ad, od, init = _fmu_functions(itf)
    spec = itf.spec
    spec.extra = [*dd, *ad, *od, *init]
    codegen.generate(spec, dest)
    header, body = _fmu_c(itf, dd, ad, od, init)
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
               *codegen.SOLVER_C, "model_problem.c", *codegen.CORE_C, f"fmi{fmi_version}Functions.c"]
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
