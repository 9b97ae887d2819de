"""Sweep benchmark: throws per second (full model, paper's throw to the landing) for 1 and 2 workers,
and the per-throw overhead of the FMI/FMPy path against one compiled flight.

Run: python3 benchmarks/bench_sweep.py   (about a minute). Compare the ratios, not the seconds.
"""

import time

from beermat_fmi.model import FullParameters, InitialConditions, initial_state
from beermat_fmi.native import full_native
from beermat_fmi.sweep import ThrowRunner, orientation_throws, sweep
from beermat_fmi.fmus import fmu_path

N = 4000


def main():
    path = str(fmu_path("full", 3))
    throws = orientation_throws(N, seed=0)
    chart, x0 = initial_state(InitialConditions())
    compiled, _, _ = full_native().time_flight(x0, FullParameters().vector(), 2.0, chart=chart,
                                               stop_at_event=True, repeats=500)
    runner = ThrowRunner(path, 2.0)
    runner.run(throws[0])
    t0 = time.perf_counter()
    for t in throws[:2000]:
        runner.run(t)
    per_throw = (time.perf_counter() - t0) / 2000
    print(f"one compiled flight to the landing (C, no FMI):        {compiled * 1e3:8.3f} ms")
    print(f"one throw through the FMU (reset, set, init, doStep):  {per_throw * 1e3:8.3f} ms   "
          f"({per_throw / compiled:.1f}x the compiled flight; overhead {(per_throw - compiled) * 1e3:.3f} ms)")
    rates = {}
    for workers, scheduler in ((None, "serial"), (1, None), (2, None)):
        t0 = time.perf_counter()
        rows = sweep(throws, path, stop_time=2.0, scheduler=scheduler, n_workers=workers, batch_size=500)
        dt = time.perf_counter() - t0
        label = "in process" if scheduler else f"{workers} Dask worker(s), incl. cluster start"
        rates[label] = N / dt
        failed = sum(r["error"] is not None for r in rows)
        print(f"sweep of {N} throws, {label:<36}: {N / dt:8.0f} throws/s  ({failed} failed)")
    best = max(rates.values())
    print(f"throughput per core: {1 / per_throw:.0f} throws/s in process (target >= 3000 per core: "
          f"{'met' if 1 / per_throw >= 3000 else 'NOT met'}); best sweep {best:.0f} throws/s")


if __name__ == "__main__":
    main()
