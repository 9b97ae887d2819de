"""Sweeps: many throws of a Co-Simulation FMU in parallel with Dask, one row per throw.

Each worker process instantiates the FMU once and resets it between throws.
A failing throw is recorded with its error; the sweep goes on. Rows come back
in the order of the throws, so results do not depend on the number of workers.
"""

from __future__ import annotations

import csv
import hashlib
import math
import os
import shutil
import tempfile
import weakref
import zipfile
from pathlib import Path


from beermat_fmi.fmus import fmu_path
from beermat_fmi.instances import LOAD_LOCK

RESULT_FIELDS = ("landing_time", "landing_x", "landing_y", "final_tilt", "final_spin", "final_vh", "tau", "error")
_RUNNERS: dict = {}


class ThrowRunner:
    """One CS instance of an FMU (FMPy's low-level API), reset between throws."""

    def __init__(self, path: str, stop_time: float, output_interval: float | None = None):
        from fmpy import extract, read_model_description
        self.md = read_model_description(path)
        self.version = 3 if self.md.fmiVersion.startswith("3") else 2
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.stop_time, self.interval = stop_time, output_interval
        self.messages: list[str] = []
        self._dir = extract(path)
        weakref.finalize(self, shutil.rmtree, self._dir, True)     # the extraction goes with the runner
        ident = self.md.coSimulation.modelIdentifier
        if self.version == 2:
            from fmpy.fmi2 import FMU2Slave
            with LOAD_LOCK:
                self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self._dir, modelIdentifier=ident,
                                     instanceName="sweep")
            from ctypes import byref
            from fmpy import calloc, free
            from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                                   fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
            from fmpy.logging import addLoggerProxy
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: self.messages.append(msg.decode()))
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(byref(cb))
            self._cb = cb
            self.fmu.instantiate(callbacks=cb)
        else:
            from fmpy.fmi3 import FMU3Slave
            with LOAD_LOCK:
                self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self._dir, modelIdentifier=ident,
                                     instanceName="sweep")
            self.fmu.instantiate(logMessage=lambda env, status, cat, msg: self.messages.append(msg.decode()))
        self._tilt = "backspin_angle" if "backspin_angle" in self.vars else "vartheta"
        self._spin = "spin" if "spin" in self.vars else None
        self._fresh = True

    def _set(self, name: str, value) -> None:
        from beermat_fmi.simulate import set_value
        if name not in self.vars or self.vars[name].causality != "parameter":
            raise ValueError(f"unknown parameter {name!r}")
        set_value(self.fmu, self.version, self.vars[name], value)

    def _get(self, *names) -> list:
        vrs = [self.vars[n].valueReference for n in names]
        return (self.fmu.getReal if self.version == 2 else self.fmu.getFloat64)(vrs)

    def _tilt_value(self) -> float:
        value = self._get(self._tilt)[0]
        return value if self._tilt == "backspin_angle" else abs(value + math.pi / 2)

    def run(self, values: dict) -> dict:
        self.messages.clear()
        try:
            if not self._fresh:
                self.fmu.reset()
            self._fresh = False
            for name, value in values.items():
                self._set(name, value)
            if self.version == 2:
                self.fmu.setupExperiment(startTime=0.0)
                self.fmu.enterInitializationMode()
            else:
                self.fmu.enterInitializationMode(startTime=0.0)
            self.fmu.exitInitializationMode()
            tilt0, tau = self._tilt_value(), None
            if self.interval:
                n = int(round(self.stop_time / self.interval))
                previous = tilt0
                for i in range(n):
                    self.fmu.doStep(i * self.interval, self.interval)
                    now = self._tilt_value()
                    if tau is None and now <= tilt0 / 2 < previous:
                        frac = (previous - tilt0 / 2) / (previous - now)
                        tau = (i + frac) * self.interval
                    previous = now
            else:
                self.fmu.doStep(0.0, self.stop_time)
            landed = bool(self.fmu.getBoolean([self.vars["landed"].valueReference])[0])
            t_land, x, y, vx, vy = self._get("t_landing", "x", "y", "vx", "vy")
            row = {"landing_time": t_land if landed else None, "landing_x": x if landed else None,
                   "landing_y": y if landed else None, "final_tilt": self._tilt_value(),
                   "final_spin": self._get(self._spin)[0] if self._spin else None,
                   "final_vh": math.hypot(vx, vy), "tau": tau, "error": None}
        except Exception as err:   # the throw failed: record why and go on
            detail = "; ".join(self.messages[-3:])
            row = {k: None for k in RESULT_FIELDS}
            row["error"] = f"{err}" + (f": {detail}" if detail else "")
        return row


def _worker_runner(fmu_bytes: bytes, stop_time: float, interval) -> ThrowRunner:
    key = (hashlib.sha256(fmu_bytes).hexdigest(), stop_time, interval)
    if key not in _RUNNERS:
        folder = Path(tempfile.gettempdir()) / f"beermat-sweep-{os.getpid()}"
        folder.mkdir(exist_ok=True)
        path = folder / f"{key[0][:16]}.fmu"
        path.write_bytes(fmu_bytes)
        _RUNNERS[key] = ThrowRunner(str(path), stop_time, interval)
        weakref.finalize(_RUNNERS[key], shutil.rmtree, folder, True)   # at the latest when the process ends
    return _RUNNERS[key]


def run_batch(fmu_bytes: bytes, stop_time: float, interval, batch: list[dict]) -> list[dict]:
    """Run a batch of throws on this worker's FMU instance."""
    runner = _worker_runner(fmu_bytes, stop_time, interval)
    return [runner.run(values) for values in batch]


def sweep(throws: list[dict], fmu: str | Path = "full", *, fmi_version: int = 3, stop_time: float = 2.0,
          output_interval: float | None = None, common: dict | None = None, scheduler: str | None = None,
          n_workers: int | None = None, batch_size: int = 50, progress: bool = False) -> list[dict]:
    """Fly every throw (a dict of start values, merged over ``common``); one result row per throw.

    scheduler: None for a LocalCluster on this machine's cores (n_workers), "serial" for this
    process, or the address of a running Dask scheduler ("tcp://HOST:PORT").
    """
    if not throws:
        raise ValueError("no throws to sweep")
    if not (math.isfinite(stop_time) and stop_time > 0):
        raise ValueError(f"stop_time must be a positive time in s, got {stop_time!r}")
    path = fmu_path(fmu, fmi_version)
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not an FMU archive")
    data = path.read_bytes()
    merged = [{**(common or {}), **t} for t in throws]
    batches = [merged[i:i + batch_size] for i in range(0, len(merged), batch_size)]
    if scheduler == "serial":
        results = [run_batch(data, stop_time, output_interval, b) for b in batches]
    else:
        from dask.distributed import Client, LocalCluster, progress as show_progress
        cluster = None
        if scheduler is None:
            cluster = LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(scheduler)
        try:
            shared = client.scatter(data, broadcast=True)
            futures = [client.submit(run_batch, shared, stop_time, output_interval, b, pure=False) for b in batches]
            if progress:
                show_progress(futures)
            results = client.gather(futures)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    rows = []
    for i, (values, row) in enumerate(zip(merged, (r for batch in results for r in batch))):
        rows.append({"throw": i, **values, **row})
    return rows


def write_table(rows: list[dict], path: str | Path) -> Path:
    """Rows as CSV (.csv) or Parquet (.parquet, needs pandas and pyarrow)."""
    path = Path(path)
    names = list(dict.fromkeys(k for row in rows for k in row))
    if path.suffix == ".parquet":
        try:
            import pandas as pd
            pd.DataFrame(rows, columns=names).to_parquet(path)
        except ImportError as err:
            raise RuntimeError(f"Parquet output needs pandas and pyarrow ({err}); write a .csv instead") from None
        return path
    if path.suffix != ".csv":
        raise ValueError(f"unknown table format {path.suffix!r}; valid: .csv, .parquet")
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=names)
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return path


def orientation_throws(n: int, seed: int = 0) -> list[dict]:
    from beermat_fmi.throws import random_orientations
    return random_orientations(n, seed)


def grid_throws(v0s, omega0s) -> list[dict]:
    return [{"vx0": float(v), "dpsi0": float(w)} for v in v0s for w in omega0s]


__all__ = ["sweep", "write_table", "ThrowRunner", "orientation_throws", "grid_throws", "RESULT_FIELDS"]
