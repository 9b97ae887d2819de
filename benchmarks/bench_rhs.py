"""Right-hand-side benchmark: the full model's generated rhs with one function per laminar form,
dispatched in C (as the FMUs have it), against one function holding both forms behind CasADi's
if_else (the generated C then evaluates both branches).

Both are compiled the same way into native libraries from the same CasADi expressions; measured
per evaluation at the paper's initial state: the time (median of 5 batches of 2e5 calls) and, with
valgrind's callgrind, the instructions (the difference of 2e4 and 1e4 calls, so start-up cancels).

Run: python3 benchmarks/bench_rhs.py   (about two minutes)
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from beermat_fmi.fmu_build import compiler
from beermat_fmi.model.full import LAMINAR_FORMS as LAMINAR, model as full_model_description
from beermat_fmi.model import FullParameters, InitialConditions, initial_state
from beermat_fmi.runtime.native import build_native

DRIVER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
typedef int (*rhs_fn)(int, double, const double *, const double *, const double *, double *);
int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    rhs_fn rhs = (rhs_fn)dlsym(lib, "bm_rhs");
    long n = atol(argv[2]);
    int chart = atoi(argv[3]);
    double x[16], u[3] = {0, 0, 0}, p[64], dx[16], sink = 0;
    for (int i = 0; i < 16; i++) x[i] = atof(argv[4 + i % 12]);
    for (int i = 0; i < 64; i++) p[i] = 0;
    FILE *f = fopen(argv[16], "r");
    for (int i = 0; i < 64 && fscanf(f, "%lf", &p[i]) == 1; i++) {}
    fclose(f);
    for (long k = 0; k < n; k++) { rhs(chart, 0.0, x, u, p, dx); sink += dx[0]; }
    printf("%g\n", sink);
    return 0;
}
"""


def if_else_spec():
    """The full model with both laminar forms in one function per chart (CasADi if_else on p[-1])."""
    spec = full_model_description().spec()
    rhs = []
    for k in range(spec.n_chart):
        t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", spec.n_x), ca.SX.sym("u", spec.n_u), ca.SX.sym("p", spec.n_p)
        forms = [spec.rhs[k * spec.n_variant + v](t, x, u, p) for v in range(len(LAMINAR))]
        rhs.append(ca.Function(f"BeerMat_rhs{k}", [t, x, u, p], [ca.if_else(p[-1] == 0, forms[0], forms[1])]))
    spec.rhs, spec.variant_params = rhs, ()
    return spec


def instructions(library: Path, chart: int, x0, p, tmp: Path) -> float | None:
    """Instructions per rhs call by callgrind (None without valgrind)."""
    if not shutil.which("valgrind"):
        return None
    driver = tmp / "driver"
    (tmp / "driver.c").write_text(DRIVER)
    subprocess.run([compiler.compiler(), "-O2", str(tmp / "driver.c"), "-o", str(driver), "-ldl"], check=True)
    (tmp / "p.txt").write_text(" ".join(repr(float(v)) for v in p))

    def total(n):
        out = tmp / f"cg.{n}"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(driver), str(library),
                        str(n), str(chart), *map(repr, map(float, x0)), str(tmp / "p.txt")],
                       check=True, capture_output=True)
        for line in out.read_text().splitlines():
            if line.startswith("summary:") or line.startswith("totals:"):
                return int(line.split()[1])
        raise RuntimeError("no callgrind summary")
    return (total(20000) - total(10000)) / 10000


def main():
    chart, x0 = initial_state(InitialConditions())
    p = np.append(FullParameters().vector(), 0.0)          # laminar: invariant (code 0)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        libs = {"one function per form (the FMUs)": build_native(full_model_description().spec(),
                                                           tmp / f"dispatch{compiler.shared_library_suffix()}"),
                "both forms behind if_else": build_native(if_else_spec(),
                                                                 tmp / f"ifelse{compiler.shared_library_suffix()}")}
        results = {}
        for name, lib in libs.items():
            rhs = lib.rhs(x0, p, chart=chart)
            times = [lib.time_functions(x0, p, chart=chart, repeats=200000)[0] for _ in range(5)]
            results[name] = (float(np.median(times)), instructions(lib.path, chart, x0, p, tmp), rhs)
        (dispatch, if_else) = results.values()
        assert np.array_equal(dispatch[2], if_else[2]), "the two builds must compute the same derivatives"
        for name, (sec, ins, _) in results.items():
            print(f"{name:36s} {sec * 1e9:7.1f} ns per evaluation, "
                  f"{'n/a' if ins is None else f'{ins:6.0f}'} instructions")
        print(f"if_else / one function per form: time {if_else[0] / dispatch[0]:.2f}x"
              + ("" if dispatch[1] is None else f", instructions {if_else[1] / dispatch[1]:.2f}x")
              + " (same derivatives, bit for bit)")


if __name__ == "__main__":
    main()
