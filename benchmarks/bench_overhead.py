"""Solver overhead: a Co-Simulation flight against the cost of its own right-hand side.

Run: python3 benchmarks/bench_overhead.py   (about a minute)

For the paper's throw (1 s, floor off) and the stiff variant (c_dyn = 2e4, 0.5 s), at the loosest
tolerance (auto, rtol in half decades, atol = rtol/1000) whose end position is within 1e-6 m and
1e-9 m of SciPy DOP853 at rtol 1e-13 on the CasADi right-hand side, it times one flight
  - in the compiled loop (the embedded solver called from C, repeated there), and
  - through FMPy's low-level API (fmi2Reset, fmi2SetReal, initialisation, one fmi2DoStep over the
    flight, fmi2GetReal: FMU2Slave's ctypes functions with their arguments prepared once; the FMI 2
    Co-Simulation FMU reused),
and divides each by the flight's floor n_rhs t_rhs + n_jac t_jac + n_lu t_lu: its evaluation counts
times the cost of one right-hand side, Jacobian and LU factorisation, each timed in C on the very
points that flight evaluated them at (so that the floor sees the same arguments, branches and
library paths as the flight). Medians of repetitions; the ratios, not the seconds, are the result.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # no idle BLAS threads spinning beside the timed loop

import gc
import shutil
import time

import numpy as np
from fmpy import extract, instantiate_fmu, read_model_description
from fmpy.fmi2 import fmi2Boolean, fmi2False, fmi2Integer, fmi2Real, fmi2True, fmi2ValueReference

from beermat_fmi.model import FullParameters, InitialConditions, initial_state
from beermat_fmi.model.scipy_flight import fly_scipy
from beermat_fmi.runtime.fmu_files import fmu_path
from beermat_fmi.runtime.native import full_native

RTOLS = [10.0 ** (-k / 2) for k in range(6, 27)]      # 1e-3 ... 1e-13
LEVELS = (1e-6, 1e-9)
TARGET_COMPILED, TARGET_FMPY = 1.3, 1.5
ROUNDS = 7


def median(fn, rounds=ROUNDS, min_time=0.05):
    """Median over rounds of the mean time per call within a round (each round at least min_time; the
    garbage collector off, as timeit does)."""
    gc.disable()
    try:
        return _median(fn, rounds, min_time)
    finally:
        gc.enable()


def _median(fn, rounds, min_time):
    out, per_call = None, []
    for _ in range(rounds):
        calls, t0 = 0, time.perf_counter()
        while True:
            out = fn()
            calls += 1
            if time.perf_counter() - t0 >= min_time:
                break
        per_call.append((time.perf_counter() - t0) / calls)
    return float(np.median(per_call)), out


class CsFlight:
    """The FMI 2 CS FMU through FMPy's low-level API (FMU2Slave's fmi2* functions with their arguments
    prepared once, as a master stepping many flights would): one instance, reset between flights."""

    def __init__(self, unzipdir, md):
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = instantiate_fmu(unzipdir, md, "CoSimulation")
        self.c = self.fmu.component
        vr = self.vr
        self.real_vr = (fmi2ValueReference * 3)(vr["rtol"], vr["atol"], vr["c_dyn"])
        self.real = (fmi2Real * 3)()
        self.bool_vr, self.bool = (fmi2ValueReference * 1)(vr["floor"]), (fmi2Boolean * 1)(fmi2False)
        self.out_vr, self.out = (fmi2ValueReference * 3)(vr["x"], vr["y"], vr["z"]), (fmi2Real * 3)()
        self.count_vr, self.count = (fmi2ValueReference * 2)(vr["n_rhs"], vr["n_jac"]), (fmi2Integer * 2)()

    def set_up(self, params: FullParameters, rtol: float):
        self.real[0], self.real[1], self.real[2] = rtol, rtol * 1e-3, params.flat()["c_dyn"]

    def fly(self, t_end: float):
        f, c = self.fmu, self.c
        status = [f.fmi2Reset(c), f.fmi2SetReal(c, self.real_vr, 3, self.real),
                  f.fmi2SetBoolean(c, self.bool_vr, 1, self.bool),
                  f.fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0),
                  f.fmi2EnterInitializationMode(c), f.fmi2ExitInitializationMode(c),
                  f.fmi2DoStep(c, 0.0, t_end, fmi2True), f.fmi2GetReal(c, self.out_vr, 3, self.out),
                  f.fmi2GetInteger(c, self.count_vr, 2, self.count)]
        if any(status):
            raise SystemExit(f"an FMI call failed: statuses {status}")
        return np.array(self.out[:]), tuple(self.count[:])

    def close(self):
        self.fmu.freeInstance()


def main():
    lib = full_native()
    chart, x0 = initial_state(InitialConditions())
    problems = (("paper's throw, 1 s", FullParameters(), 1.0),
                ("stiff, c_dyn = 2e4, 0.5 s", FullParameters().replace(c_dyn=2e4), 0.5))
    path = fmu_path("full", 2)
    md = read_model_description(str(path))
    unzipdir = extract(str(path))
    cs = CsFlight(unzipdir, md)
    verdicts = []
    try:
        print(f"{'problem':<27}{'level':>7}{'rtol':>7}{'n_rhs':>7}{'n_jac':>6}{'n_lu':>5}{'t_rhs':>9}"
              f"{'floor':>10}{'compiled':>10}{'ratio':>7}{'FMPy':>10}{'ratio':>7}")
        for name, params, t_end in problems:
            p = params.vector()
            ref = fly_scipy(params, t_end, t_eval=np.array([0.0, t_end]), rtol=1e-13, atol=1e-15).position[-1]
            for level in LEVELS:
                rtol = next(r for r in RTOLS
                            if np.max(np.abs(lib.integrate(x0, p, np.array([t_end]), chart=chart, rtol=r,
                                                           atol=r * 1e-3).x[-1][0:3] - ref)) <= level)
                floors, flights = [], []
                for _ in range(ROUNDS):
                    times, stats = lib.flight_floor(x0, p, t_end, chart=chart, rtol=rtol, atol=rtol * 1e-3,
                                                    repeats=max(3, int(0.05 / 1e-4)), min_time=0.05)
                    floors.append(stats["nfev"] * times["rhs"] + stats["njev"] * times["jac"]
                                  + stats["nlu"] * times["lu"])
                    flights.append(times["flight"])
                floor, compiled = float(np.median(floors)), float(np.median(flights))
                cs.set_up(params, rtol)
                fmpy_sec, (pos, (n_rhs, n_jac)) = median(lambda: cs.fly(t_end))
                if (n_rhs, n_jac) != (stats["nfev"], stats["njev"]):
                    raise SystemExit(f"the FMU and the compiled loop took different steps: {n_rhs, n_jac} vs "
                                     f"{stats['nfev'], stats['njev']}")
                if np.max(np.abs(pos - ref)) > level:
                    raise SystemExit(f"{name}: the FMU's flight misses {level:g} m")
                r_c, r_f = compiled / floor, fmpy_sec / floor
                verdicts += [(f"{name} at {level:g} m, compiled loop", r_c, TARGET_COMPILED),
                             (f"{name} at {level:g} m, through FMPy", r_f, TARGET_FMPY)]
                print(f"{name:<27}{level:>7.0e}{rtol:>7.0e}{stats['nfev']:>7}{stats['njev']:>6}{stats['nlu']:>5}"
                      f"{times['rhs'] * 1e9:>6.0f} ns{floor * 1e3:>7.3f} ms{compiled * 1e3:>7.3f} ms{r_c:>7.2f}"
                      f"{fmpy_sec * 1e3:>7.3f} ms{r_f:>7.2f}")
    finally:
        cs.close()
        shutil.rmtree(unzipdir, ignore_errors=True)
    print("\ntargets: time / floor (floor = n_rhs t_rhs + n_jac t_jac + n_lu t_lu, measured in this run)")
    for text, ratio, target in verdicts:
        print(f"  {text:<52}{ratio:>6.2f}   target <= {target}   {'met' if ratio <= target else 'NOT met'}")


if __name__ == "__main__":
    main()
