"""Sweep benchmark: throws per second of the full model (random orientations of the paper's throw,
each flown to the landing or 2 s), and how well Dask workers use their cores.

1. The paper's throw, flown the same way three ways: compiled alone (C, no FMI; the FMU's
   default tolerances), through the FMU with FMPy's low-level API (reset, set, initialise,
   doStep, get), and by the batch path (the FMU's own core driven from C for a whole batch,
   `beermat_fmi.runtime.batch`).
2. Sweeps of N throws in this process and on a running LocalCluster of 1 and 2 worker processes
   (one thread each; the cluster's start is timed apart), for both backends. Per-core efficiency
   = throughput / (workers x the in-process throughput of the same backend), measured in pairs
   (each repetition times the in-process and the Dask sweep one after the other, so both see the
   same load on this shared machine; the median of the 5 ratios), for a sweep of 1e5 throws
   (a sweep costs Dask about 0.3 s besides the flights: task set-up, the rows' trip back);
   target >= 0.85 for
   the batch backend with 2 workers (the machine has 2 cores, shared with the client process and
   Dask's scheduler; idle, the scheduler and each worker take 3-4 % of a core). Also printed: two
   plain processes flying the same batch at once, the machine's own parallel efficiency.
Every figure is the median of 5 repetitions in this run: compare the ratios, not the seconds.

Run: python3 benchmarks/bench_sweep.py   (about five minutes)
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import time

import numpy as np

from beermat_fmi.runtime.batch import batch_library
from beermat_fmi.fmu_build.interface import DEFAULT_ATOL, DEFAULT_RTOL
from beermat_fmi.runtime.fmu_files import fmu_path
from beermat_fmi.model import FullParameters, InitialConditions, initial_state
from beermat_fmi.runtime.native import full_native
from beermat_fmi.runtime.sweep import ThrowRunner, orientation_throws, sweep

N = {"batch": 100000, "fmpy": 4000}
REPEATS = 5


def median(fn, repeats=REPEATS):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _fly_alone(n: int) -> float:
    """Seconds for one process to fly n throws in one batch call (a pool worker)."""
    lib = batch_library(fmu_path("full", 3))
    throws = orientation_throws(n, seed=0)
    t0 = time.perf_counter()
    lib.fly(throws, [0.0, 2.0], ["x"])
    return time.perf_counter() - t0


def machine_parallel_efficiency(n: int = 10000) -> float:
    """Two plain processes flying the same batch at once against one alone (median of 5)."""
    import multiprocessing
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_fly_alone, [100, 100])
        ratios = []
        for _ in range(REPEATS):
            alone = pool.apply(_fly_alone, (n,))
            both = max(pool.map(_fly_alone, [n, n]))
            ratios.append(alone / both)
    return float(np.median(ratios))


def main():
    import dask
    from dask.distributed import Client, LocalCluster
    path = fmu_path("full", 3)
    throws = orientation_throws(max(N.values()), seed=0)
    chart, x0 = initial_state(InitialConditions())
    compiled, _, _ = full_native().time_flight(x0, FullParameters().vector(), 2.0, chart=chart,
                                               rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL, stop_at_event=True,
                                               repeats=500)
    runner = ThrowRunner(str(path), 2.0)
    runner.run({})
    per_fmpy = median(lambda: [runner.run({}) for _ in range(1000)]) / 1000
    lib = batch_library(path)
    per_batch = median(lambda: lib.fly([{}] * 5000, [0.0, 2.0], ["x"])) / 5000
    print(f"the paper's throw, compiled (C, no FMI):               {compiled * 1e3:8.3f} ms")
    print(f"one throw, FMU through FMPy (reset, set, init, step):   {per_fmpy * 1e3:8.3f} ms  "
          f"({per_fmpy / compiled:.2f}x the compiled flight)")
    print(f"one throw, batch path (the FMU's core from C):          {per_batch * 1e3:8.3f} ms  "
          f"({per_batch / compiled:.2f}x the compiled flight; {per_fmpy / per_batch:.1f}x faster than FMPy)")
    efficiency = {}
    scratch = tempfile.mkdtemp(prefix="beermat-bench-dask-")      # the workers' scratch, removed at exit
    atexit.register(shutil.rmtree, scratch, True)
    for workers in (1, 2):
        t0 = time.perf_counter()
        with dask.config.set({"temporary-directory": scratch}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                                   local_directory=scratch)
        client = Client(cluster)
        start = time.perf_counter() - t0
        try:
            for backend, n in N.items():
                sample = throws[:n]
                sweep(sample[:workers * 10], path, stop_time=2.0, scheduler=cluster.scheduler_address,
                      backend=backend)                          # workers load the FMU and its library
                pairs = []
                for _ in range(REPEATS):     # paired: each repetition times both, under the same load
                    serial = median(lambda: sweep(sample, path, stop_time=2.0, scheduler="serial",
                                                  backend=backend), 1)
                    parallel = median(lambda: sweep(sample, path, stop_time=2.0,
                                                    scheduler=cluster.scheduler_address, backend=backend), 1)
                    pairs.append((serial, parallel))
                serial, parallel = (float(np.median(v)) for v in zip(*pairs))
                eff = float(np.median([s_ / (workers * d_) for s_, d_ in pairs]))
                efficiency[(backend, workers)] = eff
                print(f"sweep of {n:6d} throws, {backend:5s}: in process {n / serial:7.0f} throws/s, "
                      f"{workers} Dask worker(s) {n / parallel:7.0f} throws/s: per-core efficiency {eff:.2f}")
        finally:
            client.close()
            cluster.close()
        print(f"  (starting the cluster of {workers} took {start:.1f} s, not included above)")
    print(f"two plain processes flying a batch at once (no Dask): efficiency {machine_parallel_efficiency():.2f}")
    eff = efficiency[("batch", 2)]
    print(f"target: batch per-core efficiency with 2 workers >= 0.85: {eff:.2f} "
          f"({'met' if eff >= 0.85 else 'NOT met'}); os.cpu_count() = {os.cpu_count()}")


if __name__ == "__main__":
    main()
