"""Co-simulation benchmark: the full-model FMU driven as a co-simulation master drives it.

1. Work-precision of the paper's throw in Co-Simulation (solver auto, atol = rtol/1000, one
   doStep of 0.5 s): position error at 0.5 s against SciPy DOP853 (rtol 1e-13) on the CasADi
   right-hand side, right-hand-side evaluations, time. The FMU's default tolerance is marked.
2. Communication steps: the same flight in 250 steps of 2 ms against one step, at the loosest
   tolerance reaching 1e-6 m and 1e-9 m (every communication point checked against SciPy):
   ratio of right-hand-side evaluations (target <= 1.3) and of time.
3. Like with like, both driven from Python through FMPy every 2 ms: the Co-Simulation FMU
   (fmi2DoStep + fmi2GetReal of x, y, z at each point) against FMPy's Model Exchange loop with
   CVode and a reused instance (simulate_fmu, output every 2 ms), each at the loosest tolerance
   that reaches the accuracy level at every point. What differs besides the tool: CVode is a
   variable-order BDF/Adams code driven by FMPy's Python event loop; the embedded solver steps
   inside the FMU.
Times are medians of 5 repetitions measured in this run: compare the ratios.

Run: python3 benchmarks/bench_cosim.py   (about two minutes)
"""

from __future__ import annotations

import shutil
import time

import numpy as np
from fmpy import extract, instantiate_fmu, read_model_description, simulate_fmu

from beermat_fmi.fmu_build.interface import DEFAULT_RTOL
from beermat_fmi.runtime.fmu_files import fmu_path
from beermat_fmi.model import FullParameters, InitialConditions
from beermat_fmi.model.scipy_flight import fly_scipy

T_END, STEP = 0.5, 0.002
N_POINTS = int(round(T_END / STEP))
RTOLS = [10.0 ** (-k / 2) for k in range(4, 25)]        # 1e-2 ... 1e-12
LEVELS = (1e-6, 1e-9)


def median_time(fn, repeats=5):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


class CoSimulation:
    """One reused FMI 2 CS instance of the full model."""

    def __init__(self, unzipdir, md):
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = instantiate_fmu(unzipdir, md, "CoSimulation")
        self.fresh = True

    def fly(self, rtol, n_steps):
        f = self.fmu
        if not self.fresh:
            f.reset()
        self.fresh = False
        f.setReal([self.vr["rtol"], self.vr["atol"]], [rtol, rtol * 1e-3])
        f.setBoolean([self.vr["floor"]], [False])
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        h = T_END / n_steps
        pos, xyz = [], [self.vr["x"], self.vr["y"], self.vr["z"]]
        for k in range(n_steps):
            f.doStep(k * h, h)
            pos.append(f.getReal(xyz))
        return np.array(pos), f.getInteger([self.vr["n_rhs"]])[0]


def main():
    path = fmu_path("full", 2)
    md = read_model_description(str(path))
    unzipdir = extract(str(path))
    try:
        t_out = np.arange(1, N_POINTS + 1) * STEP
        ref = fly_scipy(FullParameters(), T_END, InitialConditions(), t_eval=t_out, method="DOP853", rtol=1e-13,
                  atol=1e-15).position
        cs = CoSimulation(unzipdir, md)

        print("== 1. work-precision, one doStep of 0.5 s (auto, atol = rtol/1000)")
        print(f"{'rtol':>8}{'error m':>11}{'f evals':>9}{'time ms':>10}")
        for rtol in RTOLS[::2]:
            sec, (pos, nrhs) = median_time(lambda: cs.fly(rtol, 1))
            mark = "   <- the FMU's default" if rtol == DEFAULT_RTOL else ""
            print(f"{rtol:>8.0e}{np.abs(pos[-1] - ref[-1]).max():>11.1e}{nrhs:>9}{sec * 1e3:>10.3f}{mark}")

        def loosest(run, level):
            for rtol in RTOLS:
                pos, _ = run(rtol)
                if np.abs(pos - ref[-len(pos):]).max() <= level:
                    return rtol
            return None

        verdicts = []
        print("\n== 2. 250 communication steps of 2 ms against one step (every point checked)")
        for level in LEVELS:
            rtol = loosest(lambda r: cs.fly(r, N_POINTS), level)
            one_sec, (_, one_rhs) = median_time(lambda: cs.fly(rtol, 1))
            many_sec, (_, many_rhs) = median_time(lambda: cs.fly(rtol, N_POINTS))
            ratio = many_rhs / one_rhs
            verdicts.append(ratio <= 1.3)
            print(f"{level:g} m (rtol {rtol:.0e}): f evals {many_rhs} vs {one_rhs}: ratio {ratio:.2f} (target <= 1.3: "
                  f"{'met' if ratio <= 1.3 else 'NOT met'}); time {many_sec * 1e3:.2f} vs {one_sec * 1e3:.2f} ms: "
                  f"{many_sec / one_sec:.1f}x (the 250 doStep/getReal calls through FMPy)")

        print("\n== 3. every 2 ms through FMPy: Co-Simulation FMU against Model Exchange with CVode")
        me = instantiate_fmu(unzipdir, md, "ModelExchange")

        def me_fly(rtol):
            me.reset()
            r = simulate_fmu(unzipdir, model_description=md, fmu_instance=me, fmi_type="ModelExchange",
                             relative_tolerance=rtol, output_interval=STEP, stop_time=T_END,
                             start_values={"floor": False}, output=["x", "y", "z"])
            keep = r["time"] > 0
            return np.stack([r["x"][keep], r["y"][keep], r["z"][keep]], axis=1), None
        for level in LEVELS:
            r_cs = loosest(lambda r: cs.fly(r, N_POINTS), level)
            r_me = loosest(me_fly, level)
            t_cs, _ = median_time(lambda: cs.fly(r_cs, N_POINTS))
            if r_me is None:
                print(f"{level:g} m: CS {t_cs * 1e3:.2f} ms (rtol {r_cs:.0e}); ME/CVode reached no tolerance")
                continue
            t_me, _ = median_time(lambda: me_fly(r_me))
            print(f"{level:g} m: CS {t_cs * 1e3:.2f} ms (rtol {r_cs:.0e}), ME/CVode {t_me * 1e3:.2f} ms "
                  f"(rtol {r_me:.0e}): ME / CS = {t_me / t_cs:.1f}x")
        me.freeInstance()
        cs.fmu.freeInstance()
        print(f"\ntarget 1 (250 communication steps <= 1.3x the f evaluations of one): "
              f"{'met' if all(verdicts) else 'NOT met'} at both levels")
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)


if __name__ == "__main__":
    main()
