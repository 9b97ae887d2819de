"""Sweep benchmark: throws per second of the full model (random orientations of the paper's throw, each flown
to the landing or 2 s), how well Dask workers use their cores, and the first simulate(output_times=...).

1. One throw, flown by the simplest FMPy loop (reset, one setFloat64 of the throw's values, initialise, one
   doStep, one getFloat64 and getBoolean of the row's values) and by the sweep's own runner (the same
   calls, the row made from them), per throw over the same 4000 throws: the sweep's backend should be no
   slower (target ratio <= 1.0).
2. A sweep of N = 60000 throws in this process and on a running 2-worker cluster (the toolkit's
   local_cluster and a Client of it, started before the clock and given to sweep), measured in
   SWEEP_PAIRS pairs (each times the in-process and the Dask sweep one after the other, so both see the
   same load on this shared machine; the median of the ratios): per-core efficiency = Dask throughput /
   (2 x in-process throughput), target >= 0.95. Also printed: a plain multiprocessing.Pool(2) flying the
   two halves, the machine's own parallel efficiency.
3. The first simulate(output_times=...) in a fresh process with an empty cache (the FMU given as a
   file): nothing to compile, target <= 1 s for the call (the imports before it are printed apart).
Every other figure is the median of REPEATS repetitions in this run: compare the ratios, not the seconds.

Run: python3 benchmarks/bench_sweep.py   (about two minutes)
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from beermat_fmi.runtime.fmu_files import fmu_path
from beermat_fmi.runtime.sweep import ThrowRunner, local_cluster, orientation_throws, sweep

N = 60000
N_PER_THROW = 4000
STOP = 2.0
REPEATS = 5
SWEEP_PAIRS = 9         # the sweeps' pairs: this machine's noise is as wide as the gap to the target
ROW = ("t_landing", "x", "y", "vx", "vy", "backspin_angle", "spin")


def median(fn, repeats=None):
    times = []
    for _ in range(repeats or REPEATS):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


class NaiveLoop:
    """The simplest FMPy loop over throws: one FMI 3 CS instance, reset between them."""

    def __init__(self, path):
        from fmpy import extract, instantiate_fmu, read_model_description
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.dir = extract(str(path))
        self.fmu = instantiate_fmu(self.dir, md, "CoSimulation")

    def run(self, throws):
        f, vr = self.fmu, self.vr
        get_vr, landed_vr = [vr[n] for n in ROW], [vr["landed"]]
        out = []
        for t in throws:
            f.reset()
            f.setFloat64([vr[n] for n in t], list(t.values()))
            f.enterInitializationMode(startTime=0.0)
            f.exitInitializationMode()
            f.doStep(0.0, STOP)
            out.append((f.getFloat64(get_vr), f.getBoolean(landed_vr)))
        return out

    def close(self):
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def per_throw(path) -> tuple[float, float]:
    throws = orientation_throws(N_PER_THROW, seed=1)
    naive, runner = NaiveLoop(path), ThrowRunner(str(path), STOP)
    try:
        naive.run(throws[:10])
        [runner.run(t) for t in throws[:10]]
        pairs = [(median(lambda: naive.run(throws), 1), median(lambda: [runner.run(t) for t in throws], 1))
                 for _ in range(REPEATS)]
    finally:
        naive.close()
        runner.close()
    a, b = (float(np.median(v)) / N_PER_THROW for v in zip(*pairs))
    return a, b


def _fly_half(args):
    path, lo, hi = args
    runner = ThrowRunner(str(path), STOP)
    try:
        throws = orientation_throws(N, seed=0)[lo:hi]
        t0 = time.perf_counter()
        for t in throws:
            runner.run(t)
        return time.perf_counter() - t0
    finally:
        runner.close()


def machine_parallel_efficiency(path) -> float:
    """Two plain processes flying the two halves at once against one flying all (median)."""
    import multiprocessing
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_fly_half, [(path, 0, 10), (path, 10, 20)])
        ratios = []
        for _ in range(REPEATS):
            alone = pool.apply(_fly_half, ((path, 0, N),))
            t0 = time.perf_counter()
            pool.map(_fly_half, [(path, 0, N // 2), (path, N // 2, N)])
            ratios.append(alone / (2 * (time.perf_counter() - t0)))
    return float(np.median(ratios))


FIRST_CALL = """
import json, sys, time
t0 = time.perf_counter()
from beermat_fmi.runtime.simulate import simulate
t1 = time.perf_counter()
r = simulate(sys.argv[1], output_times=[0.0, 0.25, 0.5, 0.75, 1.0], outputs=["x", "z"])
t2 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "call": t2 - t1, "x": float(r["x"][-1])}))
"""


def first_output_times_call(path) -> dict:
    """The first simulate(output_times=...) of a fresh process whose cache is empty (median of REPEATS)."""
    runs = []
    for _ in range(REPEATS):
        with tempfile.TemporaryDirectory(prefix="beermat-bench-cache-") as cache:
            env = {**os.environ, "BEERMAT_FMI_CACHE": cache}
            proc = subprocess.run([sys.executable, "-c", FIRST_CALL, str(path)], capture_output=True, text=True,
                                  env=env, cwd=cache, timeout=300)
            if proc.returncode != 0:
                raise SystemExit(f"the first simulate(output_times=...) failed:\n{proc.stderr[-2000:]}")
            runs.append(json.loads(proc.stdout))
            if os.listdir(cache):
                raise SystemExit(f"simulate(output_times=...) wrote into the cache: {os.listdir(cache)}")
    return {k: float(np.median([r[k] for r in runs])) for k in ("import", "call")}


def main():
    from dask.distributed import Client
    path = fmu_path("full", 3)
    naive, backend = per_throw(path)
    print(f"one throw, the simplest FMPy loop:        {naive * 1e6:7.1f} us")
    print(f"one throw, the sweep's own runner (FMPy): {backend * 1e6:7.1f} us  (ratio {backend / naive:.2f}; "
          f"target <= 1.0: {'met' if backend <= naive else 'NOT met'})")
    throws = orientation_throws(N, seed=0)
    t0 = time.perf_counter()
    cluster = local_cluster(2)
    client = Client(cluster)
    started = time.perf_counter() - t0
    try:
        sweep(throws[:40], path, stop_time=STOP, scheduler=client)     # the workers load the FMU
        pairs = []
        for _ in range(SWEEP_PAIRS):     # paired: each repetition times both, under the same load
            serial = median(lambda: sweep(throws, path, stop_time=STOP, scheduler="serial"), 1)
            parallel = median(lambda: sweep(throws, path, stop_time=STOP, scheduler=client), 1)
            pairs.append((serial, parallel))
    finally:
        client.close()
        cluster.close()
        cluster.remove_scratch()
    serial, parallel = (float(np.median(v)) for v in zip(*pairs))
    eff = float(np.median([s / (2 * p) for s, p in pairs]))
    print(f"sweep of {N} throws: in process {N / serial:6.0f} throws/s, 2 Dask workers {N / parallel:6.0f} "
          f"throws/s: per-core efficiency {eff:.2f} (the {SWEEP_PAIRS} pairs: "
          f"{', '.join(f'{s / (2 * p):.2f}' for s, p in pairs)}); the cluster's start ({started:.1f} s) not timed")
    print(f"two plain processes (multiprocessing.Pool(2)) flying the halves: efficiency "
          f"{machine_parallel_efficiency(path):.2f} (the machine's own)")
    first = first_output_times_call(path)
    print(f"first simulate(output_times=...) in a fresh process, empty cache: {first['call']:.2f} s "
          f"(after {first['import']:.2f} s of imports); nothing compiled, nothing written to the cache")
    print(f"targets: per-core efficiency with 2 workers >= 0.95: {eff:.2f} ({'met' if eff >= 0.95 else 'NOT met'}); "
          f"first simulate(output_times=...) <= 1 s: {first['call']:.2f} s "
          f"({'met' if first['call'] <= 1.0 else 'NOT met'}); os.cpu_count() = {os.cpu_count()}")


if __name__ == "__main__":
    main()
