"""Identification from the paper's tables: lambda0, lambda1 by least squares as a CasADi NLP.

The paper fits lambda = (rho r / m)(lambda1 v0^2/omega0^2 + lambda0 A) to the
13 per-flight lambda of its Table (fit results). Found here (and tested):
its printed lambda0 = 12.4(15), lambda1 = 10.7(7) come from the *unweighted*
fit of all 13 flights with v0 and omega0 computed from the treadmill rpm
(gear radius 10 mm, r = 5.3 cm), errors from the Gauss-Newton covariance
scaled by RSS/dof. The rounded v0, omega0 columns of the sets table give
lambda1 = 10.61 instead; weighting by the per-flight errors gives 13.3, 8.1.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from importlib import resources

import casadi as ca
import numpy as np

from beermat_fmi.throws import rpm_to_throw


@dataclass(frozen=True)
class LambdaFit:
    lambda0: float
    lambda0_err: float
    lambda1: float
    lambda1_err: float
    rms: float          # 1/s, sqrt(RSS/dof)
    n: int

    def as_dict(self) -> dict:
        return {"lambda0": self.lambda0, "lambda0_err": self.lambda0_err,
                "lambda1": self.lambda1, "lambda1_err": self.lambda1_err, "rms": self.rms, "n": self.n}


def _table(name: str) -> list[dict]:
    with resources.files("beermat_fmi").joinpath("data", name).open() as f:
        return list(csv.DictReader(f))


def paper_flights(v0_source: str = "rpm", r: float = 0.053) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(v0/omega0 in m, lambda in 1/s, lambda error) of the paper's 13 fitted flights."""
    sets = {row["set"]: row for row in _table("paper_flight_sets.csv")}
    ratio, lam, err = [], [], []
    for row in _table("paper_fit_results.csv"):
        s = sets[row["set"]]
        if v0_source == "rpm":
            v0, omega0 = rpm_to_throw(float(s["u_l_rpm"]), float(s["u_r_rpm"]), disk_radius=r)
        elif v0_source == "table":
            v0, omega0 = float(s["v0_m_per_s"]), float(s["omega0_rad_per_s"])
        else:
            raise ValueError(f"unknown v0_source {v0_source!r}; valid: rpm, table")
        ratio.append(v0 / omega0)
        lam.append(float(row["lambda_per_s"]))
        err.append(float(row["lambda_err_per_s"]))
    return np.array(ratio), np.array(lam), np.array(err)


def fit_lambda(ratio, lam, err=None, *, m: float = 0.0059, r: float = 0.053, rho: float = 1.25,
               weighted: bool = False) -> LambdaFit:
    """lambda0, lambda1 (1/s) with errors, by least squares solved with CasADi (IPOPT)."""
    ratio, lam = np.asarray(ratio, float), np.asarray(lam, float)
    if ratio.shape != lam.shape or ratio.size < 3:
        raise ValueError(f"need at least 3 flights with v0/omega0 and lambda, got {ratio.size}")
    if not (np.all(np.isfinite(ratio)) and np.all(np.isfinite(lam))):
        raise ValueError("v0/omega0 and lambda must be finite")
    w = 1 / np.asarray(err, float) if weighted else np.ones_like(lam)
    k = rho * r / m
    A = math.pi * r ** 2
    q = ca.SX.sym("q", 2)                     # lambda1, lambda0
    model = k * (q[0] * ca.DM(ratio ** 2) + q[1] * A)
    resid = ca.DM(w) * (model - ca.DM(lam))
    solver = ca.nlpsol("lambda_fit", "ipopt", {"x": q, "f": 0.5 * ca.sumsqr(resid)},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"})
    sol = solver(x0=[10.0, 10.0])
    if not solver.stats()["success"]:
        raise RuntimeError(f"lambda fit did not converge: {solver.stats()['return_status']}")
    qhat = np.array(sol["x"]).ravel()
    J = np.array(ca.Function("J", [q], [ca.jacobian(resid, q)])(qhat))
    r_ = np.array(ca.Function("r", [q], [resid])(qhat)).ravel()
    dof = lam.size - 2
    cov = np.linalg.inv(J.T @ J) * (r_ @ r_) / dof
    return LambdaFit(float(qhat[1]), float(math.sqrt(cov[1, 1])), float(qhat[0]), float(math.sqrt(cov[0, 0])),
                     float(math.sqrt(r_ @ r_ / dof)), int(lam.size))


def fit_paper_lambda() -> LambdaFit:
    """The paper's fit from its shipped tables."""
    ratio, lam, err = paper_flights("rpm")
    return fit_lambda(ratio, lam, err)
