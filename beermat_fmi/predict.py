"""Predictions of the effective theory: stable flight times of any thin disk (SI units)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from beermat_fmi.model import PRESETS, Disk
from beermat_fmi.model.effective import decay_rate_approx, stable_time

#: the paper's fit (section "Results and Discussion"), reproduced by beermat_fmi.identify
PAPER_LAMBDA0, PAPER_LAMBDA1 = 12.4, 10.7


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
               lambda0: float = PAPER_LAMBDA0, lambda1: float = PAPER_LAMBDA1, rho: float = 1.25) -> dict:
    """tau_max of a disk, and tau of a throw (v0, omega0) if given."""
    out = {"disk": name, "m": disk.m, "r": disk.r, "lambda0": lambda0, "lambda1": lambda1,
           "tau_max": tau_max(disk, lambda0, rho)}
    if v0 is not None and omega0 is not None:
        lam = throw_decay_rate(disk, v0, omega0, lambda0, lambda1, rho)
        out.update(v0=v0, omega0=omega0, **{"lambda": lam, "tau": stable_time(lam)})
    return out


def prediction_table(lambda0: float = PAPER_LAMBDA0, rho: float = 1.25) -> list[dict]:
    """tau_max for every preset."""
    return [prediction(p.disk, name, lambda0=lambda0, rho=rho) for name, p in PRESETS.items()]


def fitted_lambdas(path: str | Path) -> tuple[float, float]:
    """(lambda0, lambda1) in 1/s from the JSON written by ``identify lambda|effective --json``."""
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
    return values[0], values[1]
