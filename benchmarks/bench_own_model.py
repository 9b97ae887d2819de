"""Your own model: the Van der Pol FMU of the public builder side by side with CasADi's own export.

The same model (x' = v, v' = mu (1 - x^2) v - x, mu = 1000, x(0) = 2, v(0) = 0, v nominal 1000),
once through beermat_fmi.fmu_build (examples/own_model_vdp.py) and once through CasADi's
DaeBuilder.export_fmu + compile_fmu + pack_fmu. Printed:

1. What each FMU offers: FMI versions, interfaces, problems `fmpy validate` finds.
2. Flights of 2000 s (output every 1 s) through FMPy's simulate_fmu, error = max |x - x_ref|
   over the output points against SciPy's Radau (rtol = atol = 1e-11) on the CasADi right-hand
   side; times are medians of 3 repetitions measured in this run:
   - Model Exchange, both FMUs, FMPy's CVode at relative tolerances 1e-4 .. 1e-10 (an FMPy
     "mxstep" failure is reported as such; retried with output every 0.1 s, which gives CVode
     more steps per call);
   - Co-Simulation (beermat-fmi only; CasADi's FMU has none), solver auto and DOPRI54, rtol = atol
     1e-4 .. 1e-10.
3. Ratios at equal measured accuracy: for each accuracy level, each peer's fastest run reaching
   it (each FMU extracted once beforehand, so that no time includes FMPy's unzipping). What differs besides the tool: ME runs are integrated by FMPy's CVode (BDF) in a Python
   loop calling the FMU; CS runs integrate inside the FMU with its embedded solvers.

Run: python3 benchmarks/bench_own_model.py   (about a minute)
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import casadi as ca
import fmpy
import numpy as np
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from beermat_fmi.fmu_build import build_fmus, load_model
from bench_cosim import median_time

ROOT = Path(__file__).resolve().parent.parent
T_END, DT, MU = 2000.0, 1.0, 1000.0
TOLS = (1e-4, 1e-6, 1e-8, 1e-10)
LEVELS = (1e-3, 1e-6)


def casadi_fmu(out: Path) -> Path:
    """The Van der Pol FMU of CasADi's DaeBuilder (it writes into the working directory)."""
    dae = ca.DaeBuilder("VanDerPolCasADi")
    mu = dae.add("mu", "parameter", "tunable", dict(start=MU))
    x = dae.add("x", "output", dict(start=2.0))
    v = dae.add("v", "output", dict(start=0.0, nominal=1000.0))
    dae.eq(dae.der(x), v)
    dae.eq(dae.der(v), mu * (1 - x**2) * v - x)
    here = os.getcwd()
    os.chdir(out)
    try:
        files = dae.export_fmu(dict(no_warning=True))
        files = dae.compile_fmu(files, dict(include_dirs=[str(Path(fmpy.__file__).parent / "c-code")]))
        return out / dae.pack_fmu(files, {})
    finally:
        os.chdir(here)


def reference() -> np.ndarray:
    f = load_model(f"{ROOT / 'examples' / 'own_model_vdp.py'}:model").spec().rhs[0]
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 2)
    jac = ca.Function("J", [t, x], [ca.jacobian(f(t, x, ca.SX(0, 1), MU), x)])
    grid = np.arange(0.0, T_END + DT / 2, DT)
    sol = solve_ivp(lambda t, x: np.array(f(t, x, [], MU)).ravel(), (0.0, T_END), [2.0, 0.0], method="Radau",
                    jac=lambda t, x: jac(t, x).full(), rtol=1e-11, atol=1e-11, t_eval=grid)
    return sol.y[0]


def flight(path, x_ref, **kw):
    """(seconds, error, note) of one simulate_fmu flight of an extracted FMU (path: its folder, so that
    no run times FMPy's unzipping), or (None, None, why) if it fails. The temp folder is a scratch folder
    of our own meanwhile, removed afterwards (the timed calls are unchanged)."""
    scratch, previous = tempfile.mkdtemp(), tempfile.tempdir
    tempfile.tempdir = scratch
    try:
        return _flight(path, x_ref, **kw)
    finally:
        tempfile.tempdir = previous
        shutil.rmtree(scratch, ignore_errors=True)


def _flight(path, x_ref, **kw):
    def run(interval):
        r = fmpy.simulate_fmu(str(path), stop_time=T_END, output_interval=interval, output=["x"], **kw)
        return r["x"][::int(round(DT / interval))]
    for interval in (DT, DT / 10):
        try:
            seconds, x = median_time(lambda: run(interval), repeats=3)
        except Exception as err:                       # FMPy's CVode gives up (mxstep), or the FMU fails
            why = str(err).split(":")[-1].strip()[:60]
            continue
        note = "" if interval == DT else "output every 0.1 s"
        return seconds, float(np.max(np.abs(x - x_ref))), note
    return None, None, f"fails ({why})"


def main() -> None:
    x_ref = reference()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ours = build_fmus(load_model(f"{ROOT / 'examples' / 'own_model_vdp.py'}:model"), tmp)
        theirs = casadi_fmu(tmp)
        print("1. What each FMU offers")
        for name, path in [("beermat-fmi", p) for p in ours] + [("CasADi DaeBuilder.export_fmu", theirs)]:
            md = fmpy.read_model_description(str(path))
            interfaces = [i for i, d in (("ME", md.modelExchange), ("CS", md.coSimulation)) if d is not None]
            problems = validate_fmu(str(path))
            print(f"  {name:30s} FMI {md.fmiVersion}  interfaces {'+'.join(interfaces):6s} "
                  f"fmpy validate: {len(problems)} problem(s)"
                  + (f" ({problems[0].splitlines()[0][:70]} ...)" if problems else ""))
        runs = {}
        print(f"\n2. Van der Pol mu = {MU:g}, {T_END:g} s, max |x - x_ref| over {len(x_ref)} points; median of 3 "
              f"(each FMU extracted once: no run times the unzipping)")
        print(f"  {'peer':42s} {'tol':>7s} {'time/s':>8s} {'error':>9s}")
        ours3, theirs = fmpy.extract(str(ours[1]), str(tmp / "ours")), fmpy.extract(str(theirs), str(tmp / "theirs"))
        for tol in TOLS:
            peers = [("beermat-fmi ME (FMPy CVode)", ours3, dict(fmi_type="ModelExchange", relative_tolerance=tol)),
                     ("CasADi ME (FMPy CVode)", theirs, dict(fmi_type="ModelExchange", relative_tolerance=tol)),
                     ("beermat-fmi CS solver auto", ours3, dict(start_values={"rtol": tol, "atol": tol})),
                     ("beermat-fmi CS solver DOPRI54", ours3,
                      dict(start_values={"rtol": tol, "atol": tol, "solver": "DOPRI54"}))]
            for name, path, kw in peers:
                seconds, err, note = flight(path, x_ref, **kw)
                runs.setdefault(name, []).append((tol, seconds, err))
                shown = "-" if seconds is None else f"{seconds:8.3f} {err:9.2e}"
                print(f"  {name:42s} {tol:7.0e} {shown:>18s} {note}")
        print("\n3. Fastest run reaching each accuracy level (ratio: time / beermat-fmi CS auto's time)")
        for level in LEVELS:
            best = {name: min((s for _, s, e in r if s is not None and e <= level), default=None)
                    for name, r in runs.items()}
            base = best["beermat-fmi CS solver auto"]
            cells = []
            for name, seconds in best.items():
                cells.append(f"{name}: " + ("does not reach it" if seconds is None else
                                            f"{seconds:.3f} s" + (f" ({seconds / base:.1f}x)" if base else "")))
            print(f"  error <= {level:g}:\n    " + "\n    ".join(cells))
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
