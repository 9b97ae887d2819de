"""Sweeps: many throws of a Co-Simulation FMU in parallel with Dask, one row per throw.

A throw is a dict of start values (any parameters of the FMU). A disk FMU's row holds its landing, tilt
and spin (RESULT_FIELDS); any other FMU's row holds every numeric output at the stop time (final_<name>).

Each worker keeps one FMPy instance per FMU, reset between throws, and flies its share of the throws
in a few large tasks. A failing throw is recorded with its error; the sweep goes on. Rows come back in
the order of the throws, so results do not depend on the number of workers.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import hashlib
import math
import os
import pickle
import shutil
import sys
import tempfile
import weakref
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from fmpy.fmi1 import FMICallException

from beermat_fmi.runtime.fmu_files import fmu_path
from beermat_fmi.runtime.instances import (PreparedCalls, coerce, initialize, instantiate_logging, load_fmu,
                                           settable, value_reader)
from beermat_fmi.runtime.simulate import halving_time, set_value, tilt_from_backspin, tilt_variable
from beermat_fmi.output_files import atomic, check_file

if TYPE_CHECKING:
    from dask.distributed import Client

#: a disk throw's row: the landing (s, m), the final tilt from backspin (degrees), spin (rad/s) and horizontal
#: speed (m/s), the time the tilt from backspin has halved (s; sampled sweeps only) and the error
RESULT_FIELDS = ("landing_time", "landing_x", "landing_y", "final_tilt_deg", "final_spin", "final_vh", "t_tilt_halved",
                 "error")
#: what makes an FMU a disk FMU here (with a tilt variable: backspin_angle or vartheta)
DISK_VARIABLES = {"landed", "t_landing", "x", "y", "vx", "vy"}
_NUMERIC = ("Real", "Float64", "Integer", "Int32", "Boolean")


def is_disk(variables) -> bool:
    """The variables (names) are a disk FMU's: the landing, positions, velocities and a tilt."""
    return DISK_VARIABLES <= set(variables) and tilt_variable(variables) in variables


def numeric_outputs(variables: dict) -> list[str]:
    """The names of the Float64, Int32 and Boolean outputs (FMPy variables by name)."""
    return [n for n, v in variables.items() if v.causality == "output" and v.type in _NUMERIC]
BACKENDS = ("auto", "fmpy")
_RUNNERS: dict = {}


def _throw_row(landed, t_landing, x, y, vx, vy, tilt, spin, times, sampled: bool) -> dict:
    return {"landing_time": float(t_landing) if landed else None, "landing_x": float(x) if landed else None,
            "landing_y": float(y) if landed else None, "final_tilt_deg": math.degrees(float(tilt[-1])),
            "final_spin": None if spin is None else float(spin), "final_vh": math.hypot(vx, vy),
            "t_tilt_halved": halving_time(times, tilt) if sampled else None, "error": None}


def _failed_row(message: str) -> dict:
    row = {k: None for k in RESULT_FIELDS}
    row["error"] = message
    return row


def _output_times(stop_time: float, interval) -> np.ndarray:
    if not interval:
        return np.array([0.0, stop_time])
    n = int(round(stop_time / interval))
    return np.arange(n + 1) * interval


#: the environment variable naming local_cluster's scratch folder (removed after the sweep, also when it
#: is interrupted), in which its workers keep the sweep's FMU and its extraction
SCRATCH_ENV = "BEERMAT_SWEEP_SCRATCH"


def _scratch() -> str | None:
    """The scratch folder of the local_cluster this process works for, else None (the temp folder)."""
    base = os.environ.get(SCRATCH_ENV)
    return base if base and os.path.isdir(base) else None


class ThrowRunner:
    """One CS instance of an FMU (FMPy's low-level API), reset between throws."""

    def __init__(self, path: str, stop_time: float, output_interval: float | None = None):
        from fmpy import extract, read_model_description
        self.md = read_model_description(path)
        self.version = 3 if self.md.fmiVersion.startswith("3") else 2
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.stop_time, self.interval = stop_time, output_interval
        self.messages: list[str] = []
        messages = self.messages     # the logger holds the list, not the runner: dropped, the runner goes at once
        self._dir = extract(path, unzipdir=tempfile.mkdtemp(dir=_scratch()))
        self._remove = weakref.finalize(self, shutil.rmtree, self._dir, True)   # the extraction goes with it
        self.fmu = load_fmu(self._dir, self.md, self.version, "cs", "sweep")
        self._callbacks = instantiate_logging(self.fmu, self.version,
                                              lambda status, category, message: messages.append(message))
        self._tilt = tilt_variable(self.vars)
        self._spin = "spin" if "spin" in self.vars else None
        self.disk = is_disk(self.vars)
        self.outputs = numeric_outputs(self.vars)
        self._read_outputs = value_reader(self.fmu, self.version, self.vars, self.outputs)   # (non-disk rows)
        self._fresh = True
        self._calls = PreparedCalls(self.fmu, self.version)
        self._times = _output_times(stop_time, output_interval)
        self._settable = {n: (v, v.type in ("Real", "Float64")) for n, v in self.vars.items() if settable(v)}
        if self.disk:                       # what a row reads at the end, in one call per type
            self._read_landed = self._calls.reader([self.vars["landed"].valueReference], "bool")
            self._read_tilt = self._calls.reader([self.vars[self._tilt].valueReference])
            self._read_row = self._calls.reader([self.vars[n].valueReference for n in (
                "t_landing", "x", "y", "vx", "vy", self._tilt, *([self._spin] if self._spin else []))])

    def _set_all(self, values: dict) -> None:
        """The throw's start values, the Float64 ones in one call (as a plain FMPy loop would)."""
        reals_vr, reals = [], []
        for name, value in values.items():
            var, real = self._settable.get(name, (None, False))
            if var is None:
                raise ValueError(f"unknown parameter {name!r}")
            if real:
                reals_vr.append(var.valueReference)
                reals.append(value if type(value) is float else coerce(var, value))   # (a float is one already)
            else:
                set_value(self.fmu, self.version, var, value)
        if reals_vr:
            self._calls.set_reals(reals_vr, reals)

    def _tilt_value(self) -> float:
        return float(tilt_from_backspin(self._tilt, self._read_tilt()[0]))

    def _start(self, values: dict) -> None:
        if not self._fresh:
            self.fmu.reset()
        self._fresh = False
        self._set_all(values)
        initialize(self.fmu, self.version)

    def close(self) -> None:
        """Free the instance and remove the extraction now (else when the runner is dropped)."""
        if self._remove.alive:
            self.fmu.freeInstance()
            self._remove()

    def run(self, values: dict) -> dict:
        self.messages.clear()
        try:
            self._start(values)
            if not self.disk:
                for i in range(1, self._times.size):
                    self._calls.do_step(self._times[i - 1], self._times[i] - self._times[i - 1])
                return {**{f"final_{n}": v for n, v in zip(self.outputs, self._read_outputs())}, "error": None}
            tilt = []
            if self.interval:                                   # the tilt at every sample (its halving time)
                tilt.append(self._tilt_value())
                for i in range(1, self._times.size):
                    self._calls.do_step(self._times[i - 1], self._times[i] - self._times[i - 1])
                    tilt.append(self._tilt_value())
            else:
                self._calls.do_step(0.0, self.stop_time)
            landed = bool(self._read_landed()[0])
            t_land, x, y, vx, vy, last_tilt, *spin = self._read_row()
            if not self.interval:
                tilt.append(float(tilt_from_backspin(self._tilt, last_tilt)))
            return _throw_row(landed, t_land, x, y, vx, vy, tilt, spin[0] if spin else None, self._times,
                              bool(self.interval))
        except FMICallException as err:   # the FMU refused: its own words, else FMPy's
            return _failed_row("; ".join(self.messages[-3:]) or str(err))
        except Exception as err:   # the throw failed: record why and go on
            detail = "; ".join(self.messages[-3:])
            return _failed_row(f"{err}" + (f": {detail}" if detail else ""))


class _WorkerFile:
    """The sweep's FMU written into a temporary folder of this worker process (removed with it,
    at the latest when the process ends)."""

    def __init__(self, data: bytes):
        self.folder = Path(tempfile.mkdtemp(prefix=f"beermat-sweep-{os.getpid()}-", dir=_scratch()))
        self.path = self.folder / "sweep.fmu"
        self.path.write_bytes(data)
        weakref.finalize(self, shutil.rmtree, self.folder, True)


def _worker_fmu(fmu_bytes: bytes) -> tuple[str, Path]:
    key = hashlib.sha256(fmu_bytes).hexdigest()
    if key not in _RUNNERS:
        _RUNNERS[key] = _WorkerFile(fmu_bytes)
    return key, _RUNNERS[key].path


def run_batch(fmu, stop_time: float, interval, batch: list[dict]) -> list[dict]:
    """Run a batch of throws (fmu: the FMU's path, or its bytes in a Dask worker)."""
    if isinstance(fmu, (bytes, bytearray)):
        key, path = _worker_fmu(bytes(fmu))
    else:
        path = Path(fmu)
        key = hashlib.sha256(path.read_bytes()).hexdigest()   # by contents: an FMU rebuilt at the same path is new
    runner_key = (key, stop_time, interval)
    if runner_key not in _RUNNERS:
        _RUNNERS[runner_key] = ThrowRunner(str(path), stop_time, interval)
    runner = _RUNNERS[runner_key]
    return [runner.run(values) for values in batch]


class _Throws:
    """A batch of throws handed to a Dask task as one object (Dask does not walk through it looking
    for futures, as it would through a list of thousands of dicts)."""

    def __init__(self, throws: list[dict]):
        self.throws = throws


def _numbered_rows(start: int, batch: list[dict], results: list[dict]) -> list[dict]:
    return [{"throw": start + i, **values, **row} for i, (values, row) in enumerate(zip(batch, results))]


def run_batch_packed(fmu, stop_time: float, interval, start: int, batch: _Throws) -> bytes:
    """The sweep's rows of a batch (numbered from start), pickled for the trip back from a Dask
    worker: Dask returns one bytes object at once, while a list of thousands of dicts costs it
    more to send than flying the throws; the rows are made here, in parallel, not in the client."""
    rows = _numbered_rows(start, batch.throws, run_batch(fmu, stop_time, interval, batch.throws))
    return pickle.dumps(rows, protocol=pickle.HIGHEST_PROTOCOL)


#: Dask settings of the toolkit's LocalCluster, made for tasks that compute: no statistical profiler (it
#: samples each worker's stack every 10 ms), the system and memory monitors and the event loop's tick rare
COMPUTE_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.system-monitor.interval": "60s",
                  "distributed.admin.tick.interval": "1s", "distributed.worker.memory.monitor-interval": "10s"}


def local_cluster(n_workers: int):
    """A Dask LocalCluster of n_workers single-threaded worker processes with COMPUTE_CONFIG (what sweep
    starts when given no scheduler; start one yourself to keep it between sweeps). Dask's files and the
    workers' copies and extractions of FMUs go into a scratch folder of its own, even if a worker is
    killed; ``cluster.remove_scratch()`` removes it after ``cluster.close()`` (else it goes with the
    cluster object, at the latest when this process ends)."""
    import dask
    from dask.distributed import LocalCluster
    scratch = tempfile.mkdtemp(prefix="beermat-sweep-dask-")
    before = os.environ.get(SCRATCH_ENV)
    os.environ[SCRATCH_ENV] = scratch           # inherited by the worker processes
    try:
        with dask.config.set({**COMPUTE_CONFIG, "temporary-directory": scratch}):
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                                   local_directory=scratch)
    except BaseException:
        shutil.rmtree(scratch, ignore_errors=True)
        raise
    finally:
        if before is None:
            os.environ.pop(SCRATCH_ENV, None)
        else:
            os.environ[SCRATCH_ENV] = before
    cluster.remove_scratch = weakref.finalize(cluster, shutil.rmtree, scratch, True)
    return cluster


def _on_cluster(client, path: Path, stop_time: float, interval, throws: list[dict], batch_size, progress: bool):
    """The rows of the throws flown by the client's workers, in the throws' order."""
    from dask.distributed import as_completed, progress as show_progress

    from beermat_fmi.progress import shown
    workers = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
    shared = client.scatter(path.read_bytes(), broadcast=True)   # (at every sweep: a future kept from an
    # earlier sweep made Dask's scheduler hand the tasks out out of order, the large ones last)
    futures = {}
    for start, batch in _batches(throws, batch_size, max(workers, 1)):
        future = client.submit(run_batch_packed, shared, stop_time, interval, start, _Throws(batch), pure=False)
        futures[future.key] = (start, future)
    if progress and shown():                      # Dask's bar, on the terminal's stderr (stdout stays data)
        with contextlib.redirect_stdout(sys.stderr):
            show_progress([f for _, f in futures.values()])
    done = {}
    for future, packed in as_completed([f for _, f in futures.values()], with_results=True):
        done[futures[future.key][0]] = pickle.loads(packed)   # while the other tasks still fly
    return [row for start in sorted(done) for row in done[start]]


@functools.lru_cache(maxsize=8)
def _settable_names(digest: str, path: str) -> tuple[frozenset, bool]:
    """(the names a throw may set, whether it is a disk FMU) of the FMU with this digest."""
    from fmpy import read_model_description
    variables = {v.name: v for v in read_model_description(path).modelVariables}
    return frozenset(n for n, v in variables.items() if settable(v)), is_disk(variables)


def _check_names(path: Path, throws: list[dict]) -> None:
    """Every value a throw sets is a parameter of the FMU (before any work)."""
    names, disk = _settable_names(hashlib.sha256(path.read_bytes()).hexdigest(), str(path))
    unknown = sorted({k for t in throws for k in t} - names)
    if unknown:
        hint = "" if disk else " (this is no disk FMU: give the values to vary, e.g. --vary NAME=LOW:HIGH:N)"
        raise ValueError(f"{path.name} has no parameter {', '.join(repr(n) for n in unknown)}; parameters: "
                         f"{', '.join(sorted(names))}{hint}")


def check_backend(backend: str) -> str:
    """The backend by name: every throw flies through FMPy ('auto' and 'fmpy' alike). The C batch path
    ('batch') was removed: it flew a throw only 1.2-1.3 times as fast as FMPy and compiled at first use."""
    if backend == "batch":
        raise ValueError("the batch backend was removed (it flew a throw only 1.2-1.3 times as fast as FMPy and "
                         "compiled at first use): use backend 'auto' or 'fmpy'")
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid: {', '.join(BACKENDS)}")
    return "fmpy"


#: the tasks' sizes when none is given ("guided", as OpenMP calls it): each task takes 1/(GUIDED_SHARE x
#: workers) of the throws still left, so the first are large (each task costs Dask a few ms and a trip of
#: its rows back) and the last small, and the workers finish together also when throws differ in cost;
#: none smaller than 1/(SMALLEST_SHARE x workers) of all
GUIDED_SHARE = 2
SMALLEST_SHARE = 48


def _batches(throws: list[dict], batch_size: int | None, workers: int) -> list[tuple]:
    """(index of the first throw, throws) of tasks of batch_size throws, or guided sizes (GUIDED_SHARE)."""
    n, out, i = len(throws), [], 0
    smallest = max(1, math.ceil(n / (workers * SMALLEST_SHARE)))
    while i < n:
        size = batch_size or max(smallest, math.ceil((n - i) / (workers * GUIDED_SHARE)))
        out.append((i, throws[i:i + size]))
        i += size
    return out


def _is_client(value) -> bool:
    from dask.distributed import Client
    return isinstance(value, Client)


def sweep(throws: list[dict], fmu: str | Path = "full", *, fmi_version: int = 3, stop_time: float = 2.0,
          output_interval: float | None = None, common: dict | None = None, scheduler: str | Client | None = None,
          n_workers: int | None = None, batch_size: int | None = None, progress: bool = False,
          backend: str = "auto") -> list[dict]:
    """Fly every throw (a dict of start values, merged over ``common``); one result row per throw.

    scheduler: None for a LocalCluster on this machine's cores (n_workers >= 1), "serial" for this
    process, the address of a running Dask scheduler ("tcp://HOST:PORT"), or a dask.distributed.Client
    (left open). backend: "auto" or "fmpy" (the same: FMPy's low-level API, one instance per worker).
    batch_size: throws per task (default: guided, the first tasks large and the last small; see
    GUIDED_SHARE).
    """
    if not throws:
        raise ValueError("no throws to sweep")
    check_backend(backend)
    if not (math.isfinite(stop_time) and stop_time > 0):
        raise ValueError(f"stop_time must be a positive time in s, got {stop_time!r}")
    if output_interval is not None and not (math.isfinite(output_interval) and 0 < output_interval <= stop_time):
        raise ValueError(f"output_interval must be a time in s in (0, stop_time], got {output_interval!r}")
    if batch_size is not None and not (isinstance(batch_size, int) and batch_size > 0):
        raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
    if n_workers is not None and not (isinstance(n_workers, int) and n_workers >= 1):
        raise ValueError(f"the number of workers (--workers) must be an integer >= 1, got {n_workers!r}")
    if scheduler is not None and not isinstance(scheduler, str) and not _is_client(scheduler):
        raise ValueError(f"scheduler: None, 'serial', a scheduler's address or a dask.distributed.Client; "
                         f"got {scheduler!r}")
    bad = next((t for t in throws if not isinstance(t, dict)), None)
    if bad is not None:
        raise ValueError(f"each throw must be a dict of start values by name, got {bad!r}")
    path = fmu_path(fmu, fmi_version)                 # an FMU archive, checked (after the arguments: it may build)
    merged = [{**common, **t} for t in throws] if common else list(throws)   # the throws' dicts stay the caller's
    _check_names(path, merged)
    if scheduler == "serial":
        return _numbered_rows(0, merged, run_batch(path, stop_time, output_interval, merged))
    if _is_client(scheduler):                         # the caller's: left open
        return _on_cluster(scheduler, path, stop_time, output_interval, merged, batch_size, progress)
    from dask.distributed import Client
    cluster = local_cluster(n_workers or os.cpu_count() or 1) if scheduler is None else None
    client = Client(cluster if cluster is not None else scheduler)
    try:
        return _on_cluster(client, path, stop_time, output_interval, merged, batch_size, progress)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
            cluster.remove_scratch()


#: a throw "ends in backspin" when its final tilt is within this of the backspin orientation (rad)
BACKSPIN_WITHIN = float(np.radians(10.0))


def summary(rows: list[dict], backspin_within: float = BACKSPIN_WITHIN) -> dict:
    """Counts of a sweep: throws, failed, the fraction of the flown ones whose final tilt is within
    backspin_within (rad) of backspin, and up to five distinct error messages."""
    failed = [r for r in rows if r["error"]]
    out = {"throws": len(rows), "failed": len(failed), "errors": sorted({r["error"] for r in failed})[:5]}
    if not rows or any("final_tilt_deg" in r for r in rows):        # a disk FMU's rows
        tilt = [math.radians(r["final_tilt_deg"]) for r in rows if not r["error"]]
        out["backspin_fraction"] = sum(t < backspin_within for t in tilt) / max(1, len(tilt))
    return out


def check_table_path(path: str | Path) -> Path:
    """The table path if it can be written (.csv, or .parquet with pandas and pyarrow installed), before any
    work is done; ValueError naming the problem otherwise."""
    path = Path(path)
    if path.suffix not in (".csv", ".parquet"):
        raise ValueError(f"unknown table format {path.suffix!r}; valid: .csv, .parquet")
    if path.suffix == ".parquet":
        from importlib.util import find_spec
        missing = [name for name in ("pandas", "pyarrow") if find_spec(name) is None]
        if missing:
            raise ValueError(f"Parquet output needs {' and '.join(missing)}, not installed: "
                             "pip install 'beermat-fmi[parquet]', or write a .csv")
    return check_file(path, "the table")


def write_table(rows: list[dict], path: str | Path) -> Path:
    """Rows as CSV (.csv) or Parquet (.parquet, needs pandas and pyarrow)."""
    path = check_table_path(path)
    names = list(dict.fromkeys(k for row in rows for k in row))
    if path.suffix == ".parquet":
        import pandas as pd
        with atomic(path) as tmp:
            pd.DataFrame(rows, columns=names).to_parquet(tmp)
        return path
    with atomic(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=names)
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return path


def orientation_throws(n: int, seed: int = 0) -> list[dict]:
    """n throws with the axis D uniform on the sphere (n >= 1)."""
    from beermat_fmi.model.throws import random_orientations
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"the number of orientations must be a whole number >= 1, got {n!r}")
    return random_orientations(n, seed)


def grid_throws(v0s, omega0s) -> list[dict]:
    return [{"vx0": float(v), "dpsi0": float(w)} for v in v0s for w in omega0s]


def vary_throws(ranges: dict) -> list[dict]:
    """Every combination of the values {name: sequence of values} (the last name varies fastest)."""
    import itertools
    if not ranges:
        raise ValueError("nothing to vary")
    names = list(ranges)
    return [dict(zip(names, map(float, combo))) for combo in itertools.product(*(ranges[n] for n in names))]


def parse_vary(text: str) -> tuple[str, np.ndarray]:
    """'NAME=LOW:HIGH:N' as (name, N values from LOW to HIGH)."""
    name, sep, spec = text.partition("=")
    parts = spec.split(":")
    try:
        low, high, n = float(parts[0]), float(parts[1]), int(parts[2])
    except (ValueError, IndexError):
        raise ValueError(f"--vary takes NAME=LOW:HIGH:N, got {text!r}") from None
    if not sep or not name.strip() or len(parts) != 3 or n < 1 or not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f"--vary takes NAME=LOW:HIGH:N with N >= 1 and finite ends, got {text!r}")
    return name.strip(), np.linspace(low, high, n)


def table_throws(path: str | Path) -> list[dict]:
    """One throw per row of a CSV table whose header names the start values."""
    path = Path(path)
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(row for row in f if not row.startswith("#")))
    except OSError as exc:
        raise ValueError(f"cannot read the table {path}: {exc}") from None
    if not rows:
        raise ValueError(f"{path}: no rows (a header naming the start values, then one row per throw)")
    throws = []
    for i, row in enumerate(rows, 2):
        try:
            throws.append({k.strip(): float(v) for k, v in row.items()})
        except (TypeError, ValueError, AttributeError):
            raise ValueError(f"{path}:{i}: every value must be a number, got {row}") from None
    return throws


__all__ = ["sweep", "local_cluster", "write_table", "ThrowRunner", "orientation_throws", "grid_throws", "vary_throws", "parse_vary",
           "table_throws", "halving_time", "RESULT_FIELDS", "BACKENDS"]
