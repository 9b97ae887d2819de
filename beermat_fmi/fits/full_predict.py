"""Predictions with the calibrated full model: tau of any disk's throw, with the coefficients' uncertainty."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beermat_fmi.fits.calibrate import DIFF_STEP, Launch, shape_problem, throw_fit
from beermat_fmi.fits.flight_tables import CalibrationError
from beermat_fmi.fits.full_fit import FITTABLE
from beermat_fmi.model import FullParameters


#: s: a predicted flight is flown to its landing or for this long (a frisbee glides for seconds)
PREDICTED_FLIGHT = 60.0


@dataclass(frozen=True)
class CalibratedCoefficients:
    """Coefficients with their standard errors and correlation matrix (order of values)."""
    values: dict
    errors: dict
    correlation: tuple
    source: str

    def covariance(self) -> np.ndarray:
        e = np.array([self.errors[n] for n in self.values])
        return np.array(self.correlation, float) * np.outer(e, e)

    @classmethod
    def shipped(cls) -> "CalibratedCoefficients":
        """The preset beer_mat_calibrated's coefficients (the paper's table, weighted calibration)."""
        from beermat_fmi.model import preset
        p = preset("beer_mat_calibrated")
        return cls(dict(p.coefficients), dict(p.coefficient_errors), p.coefficient_correlation,
                   "the preset beer_mat_calibrated: calibrated to the paper's table")

    @classmethod
    def from_json(cls, path: str | Path) -> "CalibratedCoefficients":
        """From the JSON of `beermat-fmi calibrate --json` (coefficients, coefficients_err, correlation)."""
        path = Path(path)
        try:
            data = json.loads(path.read_text().strip().splitlines()[-1])
        except FileNotFoundError:
            raise CalibrationError(f"no calibration file {path}") from None
        except (json.JSONDecodeError, IndexError):
            raise CalibrationError(f"{path}: not the JSON of 'beermat-fmi calibrate --json'") from None
        if not isinstance(data, dict) or not {"coefficients", "coefficients_err", "correlation"} <= set(data):
            raise CalibrationError(f"{path}: needs coefficients, coefficients_err and correlation "
                                   "(the output of 'beermat-fmi calibrate --json')")
        values, errors = data["coefficients"], data["coefficients_err"]
        names = list(values)
        for n in names:
            if n not in FITTABLE:
                raise CalibrationError(f"{path}: {n!r} is not an aerodynamic coefficient")
            if errors.get(n, 0.0) is None:          # held on a bound: no error
                errors[n] = 0.0
            for what, v in (("value", values[n]), ("error", errors.get(n))):
                if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                    raise CalibrationError(f"{path}: the {what} of {n} must be a number >= 0, got {v!r}")
        corr = np.array([[0.0 if c is None else c for c in row] for row in data["correlation"]], float)
        if corr.shape != (len(names), len(names)):
            raise CalibrationError(f"{path}: correlation must be {len(names)} x {len(names)}")
        return cls({n: float(values[n]) for n in names}, {n: float(errors[n]) for n in names},
                   tuple(map(tuple, corr)), f"the calibration in {path.name}")


def predict_full(disk, v0: float, omega0: float, height: float, coefficients: CalibratedCoefficients) -> dict:
    """tau = log 2 / lambda and t_i of a throw flown by the full model with the calibrated coefficients
    (the disk's m, r, d; the other parameters the defaults), fitted by the closed form as the calibration
    does, with standard errors from the coefficients' covariance (forward differences, linear propagation).
    tau is None where the flight does not have the closed form's shape."""
    params = FullParameters(disk=disk).replace(**coefficients.values)
    launch = Launch(height=height, max_flight=PREDICTED_FLIGHT)
    out = {"model": "full", "coefficients": coefficients.values, "coefficients_from": coefficients.source,
           "v0": v0, "omega0": omega0, "h": height}
    fit = throw_fit(params, v0, omega0, launch)
    problem = ("the closed-form fit of its y(t) fails" if fit is None
               else shape_problem(fit.lam, fit.t_i, fit.rms, launch))
    if problem:
        return {**out, "tau": None, "tau_err": None, "lambda": None, "lambda_err": None, "t_i": None,
                "note": f"the full model's flight does not have the closed form's shape ({problem}): no tau"}
    grads = []
    for name, value in coefficients.values.items():
        step = 10 * DIFF_STEP * max(abs(value), 1e-2)
        moved = throw_fit(params.replace(**{name: value + step}), v0, omega0, launch,
                          start=(fit.tau, fit.t_i, fit.c2eps))
        grads.append(np.nan if moved is None else (moved.tau - fit.tau) / step)
    g = np.array(grads)
    var = float(g @ coefficients.covariance() @ g) if np.all(np.isfinite(g)) else math.nan
    tau_err = math.sqrt(var) if var >= 0 else math.nan
    return {**out, "tau": fit.tau, "tau_err": None if not math.isfinite(tau_err) else tau_err,
            "lambda": fit.lam, "lambda_err": None if not math.isfinite(tau_err) else fit.lam * tau_err / fit.tau,
            "t_i": fit.t_i}
