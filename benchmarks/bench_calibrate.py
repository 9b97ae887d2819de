"""Calibration benchmark: how the outer problem gets its derivatives, and what a calibration costs.

1. The outer optimiser on one synthetic table (7 sets of the paper, made by the full model with
   c_magnus = 0.3 and the default c_lever, 1 % / 2 % noise on lambda / t_i), calibrating c_magnus and c_lever
   from c_magnus = 1, c_lever = 0.3: beermat_fmi.fits.calibrate (trust-region Gauss-Newton, forward-difference
   Jacobian through the compiled model and the inner closed-form fit) against SciPy's Nelder-Mead on chi2
   (derivative-free, xatol 1e-7, fatol 1e-8), both serial, from the same start. Equal accuracy: chi2 at
   the two end points within 0.25 of each other and the points within 0.25 of the Gauss-Newton errors.
   Printed: simulated tables, seconds and chi2 of each, and the ratio. What differs besides the method:
   nothing (the same residuals and forward chain).
2. The paper's table with the default settings (c_magnus, c_lever, c_dyn, c_drag0, 3-point start grid,
   weighted and unweighted), on one process and on one per core: wall time, simulated tables, and the
   time of one simulated table -- its inner y(t) fits searched from scratch and warm-started from a
   nearby table's (what the calibration does within 5 % of the last table; equal results to 1e-12);
   target: under 60 s on 2 idle cores.

Run: python3 benchmarks/bench_calibrate.py   (about 6 minutes). Compare the ratios, not the seconds.
"""

import os
import time

import numpy as np
from scipy.optimize import minimize

from beermat_fmi.fits import calibrate as cal
from beermat_fmi.fits import calibration_outer as outer
from beermat_fmi.fits.flight_tables import paper_rows
from beermat_fmi.model import FullParameters

TRUTH = FullParameters().replace(c_magnus=0.3)
SETS = [(5000, 0), (10000, 0), (10000, 5000), (10500, 5000), (13000, 5000), (15000, -3000), (15000, 0)]
NAMES = ("c_magnus", "c_lever")
START = FullParameters().replace(c_magnus=1.0, c_lever=0.3)


def outer_methods() -> None:
    rows = cal.synthetic_rows(TRUTH, SETS, seed=1)
    t0 = time.perf_counter()
    ours = cal.calibrate(rows, NAMES, base=START, grid_points=1, unweighted=False, workers=1)
    t_ours = time.perf_counter() - t0
    n_ours = ours.weighted.evaluations
    count = [0]

    def chi2(q):
        count[0] += 1
        if np.any(q < 0):
            return 1e12
        r = outer._residuals(cal.simulate_table(START.replace(**dict(zip(NAMES, q))), rows), rows, True)
        return float(r @ r)
    t0 = time.perf_counter()
    nm = minimize(chi2, [START.flat()[n] for n in NAMES], method="Nelder-Mead",
                  options={"xatol": 1e-7, "fatol": 1e-8, "maxfev": 2000})
    t_nm = time.perf_counter() - t0
    q_ours = np.array(list(ours.weighted.values.values()))
    err = np.array(list(ours.weighted.errors.values()))
    apart = np.abs(nm.x - q_ours) / err
    chi2_ours = ours.weighted.chi2_dof * ours.weighted.dof
    print("1. outer optimiser, synthetic table (7 sets, c_magnus and c_lever, serial)")
    print(f"   Gauss-Newton (forward differences): {n_ours:4d} tables, {t_ours:6.1f} s -> "
          + ", ".join(f"{n} = {v:.5f} +- {e:.5f}" for n, v, e in zip(NAMES, q_ours, err)) + f", chi2 {chi2_ours:.3f}")
    print(f"   Nelder-Mead (derivative-free):       {count[0]:4d} tables, {t_nm:6.1f} s -> "
          + ", ".join(f"{n} = {v:.5f}" for n, v in zip(NAMES, nm.x)) + f", chi2 {nm.fun:.3f}")
    equal = apart.max() < 0.25 and abs(nm.fun - chi2_ours) < 0.25
    print(f"   apart by {apart.max():.3f} errors, chi2 by {nm.fun - chi2_ours:+.3f} (equal accuracy: both < 0.25: "
          f"{'yes' if equal else 'NO'})")
    print(f"   ratio Nelder-Mead / Gauss-Newton: {count[0] / n_ours:.1f}x tables, {t_nm / t_ours:.1f}x time")


def paper_table() -> None:
    print("2. the paper's table, default settings (4 coefficients, start grid, weighted + unweighted)")
    rows = paper_rows()
    q = FullParameters().replace(c_magnus=0.0, c_lever=0.82, c_dyn=0.27, c_drag0=1.1)
    nearby = [q.replace(c_lever=0.82 * (1 + 1e-4 * k)) for k in range(1, 6)]
    reps, cold, warm, apart = 3, [], [], 0.0
    for _ in range(reps):
        t0 = time.perf_counter()
        tables = [cal.fly_table(p, rows) for p in nearby]
        cold.append((time.perf_counter() - t0) / len(nearby))
        starts = {}
        cal.fly_table(q, rows, fitted=starts)
        t0 = time.perf_counter()
        warmed = [cal.fly_table(p, rows, starts=starts) for p in nearby]
        warm.append((time.perf_counter() - t0) / len(nearby))
        apart = max(apart, max(float(np.nanmax(np.abs(a - b) / np.abs(b))) for a, b in zip(warmed, tables)))
    t_cold, t_warm = float(np.median(cold)), float(np.median(warm))
    print(f"   one simulated table (11 sets, serial): {t_cold:.3f} s searched from scratch, {t_warm:.3f} s warm-started "
          f"(ratio {t_cold / t_warm:.2f}x; results apart by {apart:.1e} relative)")
    times = {}
    for workers in (1, os.cpu_count() or 1):
        t0 = time.perf_counter()
        c = cal.calibrate(workers=workers)
        times[workers] = time.perf_counter() - t0
        n = c.weighted.evaluations + c.unweighted.evaluations
        print(f"   {workers} process(es): {times[workers]:6.1f} s, {n} tables "
              f"(target < 60 s: {'yes' if times[workers] < 60 else 'NO'}); chi2/dof {c.weighted.chi2_dof:.3g}")
    if len(times) > 1:
        print(f"   ratio 1 process / {max(times)} processes: {times[1] / times[max(times)]:.2f}x")


if __name__ == "__main__":
    outer_methods()
    paper_table()
