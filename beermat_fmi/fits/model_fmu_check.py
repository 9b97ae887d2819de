"""A model fit checked by the model's FMU: each run flown by the Co-Simulation FMU (its embedded solver at
rtol 1e-10) from the fitted values over the run's data, its residual reported beside the fit's."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from beermat_fmi.fits.model_fit import ModelFit


def fmu_check(fit: ModelFit, fmu: str | Path | None = None) -> list[dict]:
    """Per run: the rms of the FMU's flight against the data and the largest distance from the fit's flight,
    per column (the FMU: `fmu`, else built from the fitted model for this machine into a temporary folder)."""
    from fmpy import simulate_fmu

    from beermat_fmi.fmu_build import build_fmu
    problem = fit.problem
    with tempfile.TemporaryDirectory(prefix="beermat-fmu-check-") as tmp:
        path = Path(fmu) if fmu else build_fmu(problem.model, 3, tmp, platforms=["native"])
        out = []
        for i, (run, data, values) in enumerate(zip(problem.runs, problem.data, fit.values)):
            t = run["t"]
            start = {**values, "rtol": 1e-10, "atol": 1e-12}
            start.update({k: v for k, v in data.meta.items() if not isinstance(v, float)})   # options
            start.update({k: v for k, v in {**data.meta, **problem.fixed}.items()
                          if k in {v.name for v in problem.low.itf.by_kind("input")}})
            dt = float(np.min(np.diff(t)))
            r = simulate_fmu(str(path), fmi_type="CoSimulation", start_time=float(t[0]), stop_time=float(t[-1]),
                             output_interval=dt, start_values=start, output=list(run["columns"]))
            row = {"run": data.source}
            for name, measured in run["columns"].items():
                flown = np.interp(t, r["time"], r[name])
                ok = np.isfinite(measured)
                row[name] = {"rms_data": float(np.sqrt(np.mean((flown[ok] - measured[ok]) ** 2))),
                             "max_from_fit": float(np.max(np.abs(flown - fit.flights[i].column(name))))}
            out.append(row)
    return out
