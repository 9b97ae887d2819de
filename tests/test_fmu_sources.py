"""Source-code FMUs compiled together: with the standard's function prefix, the sources of two
FMUs link into one program that runs both, and every symbol they define carries its FMU's name."""

import subprocess
import zipfile

import pytest

MAIN = {2: r"""
#include <stdio.h>
#include <stdlib.h>
#include "fmi2FunctionTypes.h"
#define DECLARE(P) \
    fmi2Component P##fmi2Instantiate(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *, \
                                     fmi2Boolean, fmi2Boolean); \
    fmi2Status P##fmi2SetupExperiment(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real); \
    fmi2Status P##fmi2EnterInitializationMode(fmi2Component); \
    fmi2Status P##fmi2ExitInitializationMode(fmi2Component); \
    fmi2Status P##fmi2DoStep(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean); \
    fmi2Status P##fmi2GetReal(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *); \
    void P##fmi2FreeInstance(fmi2Component);
DECLARE(BeerMat_)
DECLARE(BeerMatEffective_)
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m;
}
#define RUN(P, TOKEN, VR) do { \
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL}; \
    fmi2Component c = P##fmi2Instantiate("both", fmi2CoSimulation, TOKEN, "", &cb, fmi2False, fmi2False); \
    fmi2Real x = -1; fmi2ValueReference vr = VR; \
    if (!c || P##fmi2SetupExperiment(c, 0, 0, 0, 0, 0) || P##fmi2EnterInitializationMode(c) || \
        P##fmi2ExitInitializationMode(c) || P##fmi2DoStep(c, 0, 0.3, 1) || P##fmi2GetReal(c, &vr, 1, &x)) return 1; \
    printf("%.17g\n", x); P##fmi2FreeInstance(c); } while (0)
int main(void) { RUN(BeerMat_, TOKEN_A, VR_A); RUN(BeerMatEffective_, TOKEN_B, VR_B); return 0; }
"""}


def _sources(path, dest):
    with zipfile.ZipFile(path) as z:
        for name in z.namelist():
            if name.startswith("sources/"):
                z.extract(name, dest)
    return dest / "sources"


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_two_source_fmus_compile_into_one_program_without_clashes(fmus, version, tmp_path):
    from fmpy import read_model_description
    objects, tokens, x_vr = [], [], []
    for model, ident in (("full", "BeerMat"), ("effective", "BeerMatEffective")):
        src = _sources(fmus[(model, version)], tmp_path / ident)
        md = read_model_description(fmus[(model, version)])
        tokens.append(md.guid)
        x_vr.append(next(v.valueReference for v in md.modelVariables if v.name == "x"))
        for c in sorted(src.glob("*.c")):
            obj = tmp_path / ident / (c.stem + ".o")
            subprocess.run(["gcc", "-c", "-O1", "-std=c99", "-Wall", "-Wextra", "-Werror",
                            f"-DFMI{version}_FUNCTION_PREFIX={ident}_", f"-I{src}", str(c), "-o", str(obj)],
                           check=True, capture_output=True, text=True)
            objects.append((ident, obj))
    for ident, obj in objects:                  # every defined global symbol carries its FMU's name
        nm = subprocess.run(["nm", "-g", "--defined-only", str(obj)], check=True, capture_output=True, text=True)
        names = [line.split()[-1] for line in nm.stdout.splitlines() if line.strip()]
        assert names and all(n.startswith(ident + "_") for n in names), (obj.name, names[:5])
    main = tmp_path / "main.c"
    if version == 3:                            # linking is the test: duplicate symbols would fail it
        main.write_text("int main(void) { return 0; }\n")
        subprocess.run(["gcc", str(main), *[str(o) for _, o in objects], "-lm", "-o", str(tmp_path / "both")],
                       check=True, capture_output=True, text=True)
        return
    main.write_text(MAIN[2])
    exe = tmp_path / "both"
    subprocess.run(["gcc", "-std=c99", f"-I{tmp_path / 'BeerMat' / 'sources'}", f'-DTOKEN_A="{tokens[0]}"',
                    f'-DTOKEN_B="{tokens[1]}"', f"-DVR_A={x_vr[0]}", f"-DVR_B={x_vr[1]}", str(main),
                    *[str(o) for _, o in objects], "-lm", "-o", str(exe)], check=True, capture_output=True, text=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
    x_full, x_effective = map(float, out)
    assert 0.6 < x_full < 0.9 and 0.6 < x_effective < 0.9      # 0.3 s at ~2.6 m/s, each its own model
