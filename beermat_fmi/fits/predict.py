"""Predictions of the effective theory: stable flight times of any thin disk (SI units)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from dataclasses import dataclass

from beermat_fmi.model import PRESETS, Disk, paper
from beermat_fmi.model.effective import decay_rate_approx, stable_time

#: the paper's fit (model.paper), reproduced by beermat_fmi.fits.identify
PAPER_LAMBDA0, PAPER_LAMBDA1 = paper.LAMBDA0, paper.LAMBDA1


@dataclass(frozen=True)
class Lambdas:
    """lambda0, lambda1 (1/s) with their standard errors and correlation (0 errors: exact values)."""
    lambda0: float = PAPER_LAMBDA0
    lambda1: float = PAPER_LAMBDA1
    lambda0_err: float = 0.0
    lambda1_err: float = 0.0
    correlation: float = 0.0
    source: str = "given"

    @classmethod
    def paper(cls) -> "Lambdas":
        """The paper's fit with its covariance, from the project's copy of its tables."""
        from beermat_fmi.fits.identify import fit_paper_lambda
        f = fit_paper_lambda()
        return cls(f.lambda0, f.lambda1, f.lambda0_err, f.lambda1_err, f.correlation, "the paper's fit")

    def variance(self, d0: float, d1: float) -> float:
        """Variance of a quantity with derivatives d0, d1 by lambda0, lambda1 (linear propagation)."""
        c = self.correlation * self.lambda0_err * self.lambda1_err
        return d0 * d0 * self.lambda0_err ** 2 + 2 * d0 * d1 * c + d1 * d1 * self.lambda1_err ** 2


def _time_interval(rate: float, rate_err: float) -> list:
    """The 1-sigma interval of log 2 / rate for rate +- rate_err (s; None: unbounded)."""
    hi = rate - rate_err
    return [stable_time(rate + rate_err), stable_time(hi) if hi > 0 else None]


def tau_max(disk: Disk, lambda0: float = PAPER_LAMBDA0, rho: float = 1.25) -> float:
    """Longest stable flight tau_max = log 2 / lambda(v0/omega0 -> 0) = log 2 m / (rho pi r^3 lambda0) (s)."""
    if not (lambda0 > 0 and math.isfinite(lambda0)):
        raise ValueError(f"lambda0 must be > 0 1/s, got {lambda0!r}")
    if not (rho > 0 and math.isfinite(rho)):
        raise ValueError(f"rho must be > 0 kg/m3, got {rho!r}")
    return stable_time(decay_rate_approx(lambda0, 0.0, disk.m, disk.r, rho, 0.0, 1.0))


def throw_decay_rate(disk: Disk, v0: float, omega0: float, lambda0: float = PAPER_LAMBDA0,
                     lambda1: float = PAPER_LAMBDA1, rho: float = 1.25) -> float:
    """lambda(v0, omega0) = (rho r / m)(lambda1 v0^2/omega0^2 + lambda0 A) (1/s)."""
    if not (omega0 != 0 and math.isfinite(omega0) and math.isfinite(v0)):
        raise ValueError(f"omega0 must be finite and non-zero (rad/s), got {omega0!r}")
    return decay_rate_approx(lambda0, lambda1, disk.m, disk.r, rho, v0, omega0)


def prediction(disk: Disk, name: str = "", v0: float | None = None, omega0: float | None = None,
               lambdas: Lambdas | None = None, rho: float = 1.25) -> dict:
    """tau_max of a disk, and lambda and tau of a throw (v0, omega0) if given, each with its standard
    error and 1-sigma interval from the errors and correlation of lambda0, lambda1 (linear propagation of
    the rate; the interval is that of log 2 / rate)."""
    if (v0 is None) != (omega0 is None):
        raise ValueError("give v0 and omega0 together (a throw), or neither (tau_max only)")
    lam = lambdas or Lambdas()
    out = {"disk": name, "m": disk.m, "r": disk.r, "lambda0": lam.lambda0, "lambda0_err": lam.lambda0_err,
           "lambda1": lam.lambda1, "lambda1_err": lam.lambda1_err, "correlation": lam.correlation,
           "lambdas_from": lam.source}
    longest = tau_max(disk, lam.lambda0, rho)               # lambda of v0/omega0 -> 0 is lambda0 alone
    relative = lam.lambda0_err / lam.lambda0
    rate0 = math.log(2) / longest
    out.update(tau_max=longest, tau_max_err=longest * relative,
               tau_max_interval=_time_interval(rate0, rate0 * relative))
    if v0 is not None:
        rate = throw_decay_rate(disk, v0, omega0, lam.lambda0, lam.lambda1, rho)
        d0 = throw_decay_rate(disk, v0, omega0, 1.0, 0.0, rho)            # lambda is linear in lambda0, lambda1
        d1 = throw_decay_rate(disk, v0, omega0, 0.0, 1.0, rho)
        rate_err = math.sqrt(max(lam.variance(d0, d1), 0.0))
        out.update(v0=v0, omega0=omega0, **{"lambda": rate, "lambda_err": rate_err, "tau": stable_time(rate),
                                            "tau_err": stable_time(rate) * rate_err / rate,
                                            "tau_interval": _time_interval(rate, rate_err)})
    return out


def prediction_table(lambdas: Lambdas | None = None, rho: float = 1.25) -> list[dict]:
    """tau_max (with its error and interval) for every preset's disk (a calibrated preset repeats its
    disk's: the effective theory does not see the full model's coefficients)."""
    return [prediction(p.disk, name, lambdas=lambdas, rho=rho) for name, p in PRESETS.items() if not p.coefficients]


def fitted_lambdas(path: str | Path) -> Lambdas:
    """lambda0, lambda1 (1/s) with their errors and correlation (where the file has them) from the JSON
    written by ``identify lambda|effective --json``."""
    path = Path(path)
    try:
        fit = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"no fit file {str(path)!r}") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not JSON ({err.msg}, line {err.lineno})") from None
    if not isinstance(fit, dict) or not {"lambda0", "lambda1"} <= set(fit):
        raise ValueError(f"{path}: needs 'lambda0' and 'lambda1' (the output of identify lambda|effective --json)")
    values = []
    for name in ("lambda0", "lambda1"):
        value = fit[name]
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ValueError(f"{path}: {name} must be a number > 0 (1/s), got {value!r}")
        values.append(float(value))
    errors = []
    for name in ("lambda0_err", "lambda1_err"):
        value = fit.get(name, 0.0)
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise ValueError(f"{path}: {name} must be a number >= 0 (1/s), got {value!r}")
        errors.append(float(value))
    corr = fit.get("correlation")
    corr = float(corr) if isinstance(corr, (int, float)) and -1 <= corr <= 1 else 0.0   # effective fits: a matrix
    return Lambdas(values[0], values[1], errors[0], errors[1], corr, f"the fit in {path.name}")
