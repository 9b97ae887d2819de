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
import contextlib
import functools
import math
from dataclasses import dataclass
from importlib import resources

import casadi as ca
import numpy as np

from beermat_fmi.model.effective import decay_rate_approx
from beermat_fmi.model.parameters import Disk, Environment
from beermat_fmi.model.throws import rpm_to_throw

_DISK, _AIR = Disk(), Environment()     # the beer mat in air: the defaults


@dataclass(frozen=True)
class LambdaFit:
    lambda0: float
    lambda0_err: float
    lambda1: float
    lambda1_err: float
    rms: float          # sqrt(RSS/dof): 1/s unweighted, dimensionless (chi/dof) weighted
    n: int
    correlation: float = 0.0     # of lambda0 and lambda1
    weighted: bool = False

    def as_dict(self) -> dict:
        return {"lambda0": self.lambda0, "lambda0_err": self.lambda0_err, "lambda1": self.lambda1,
                "lambda1_err": self.lambda1_err, "correlation": self.correlation,
                ("chi2_dof" if self.weighted else "rms"): self.rms ** 2 if self.weighted else self.rms, "n": self.n}


def paper_table(name: str) -> list[dict]:
    """Rows of one of the paper's tables shipped in beermat_fmi/data (paper_flight_sets.csv,
    paper_fit_results.csv), as dicts of strings."""
    with resources.files("beermat_fmi").joinpath("data", name).open() as f:
        return list(csv.DictReader(f))


def paper_flights(v0_source: str = "rpm", r: float = _DISK.r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(v0/omega0 in m, lambda in 1/s, lambda error) of the paper's 13 fitted flights."""
    sets = {row["set"]: row for row in paper_table("paper_flight_sets.csv")}
    ratio, lam, err = [], [], []
    for row in paper_table("paper_fit_results.csv"):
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


def fit_lambda(ratio, lam, err=None, *, m: float = _DISK.m, r: float = _DISK.r, rho: float = _AIR.rho,
               weighted: bool = False) -> LambdaFit:
    """lambda0, lambda1 (1/s) with errors, by least squares solved with CasADi (IPOPT)."""
    ratio, lam = np.asarray(ratio, float), np.asarray(lam, float)
    if ratio.shape != lam.shape or ratio.size < 3:
        raise ValueError(f"need at least 3 flights with v0/omega0 and lambda, got {ratio.size}")
    if not (np.all(np.isfinite(ratio)) and np.all(np.isfinite(lam))):
        raise ValueError("v0/omega0 and lambda must be finite")
    w = 1 / np.asarray(err, float) if weighted else np.ones_like(lam)
    q = ca.SX.sym("q", 2)                     # lambda1, lambda0
    model = decay_rate_approx(q[1], q[0], m, r, rho, ca.DM(ratio), 1.0)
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
                     float(math.sqrt(r_ @ r_ / dof)), int(lam.size), float(cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])),
                     bool(weighted))


def fit_paper_lambda() -> LambdaFit:
    """The paper's fit from its shipped tables."""
    ratio, lam, err = paper_flights("rpm")
    return fit_lambda(ratio, lam, err)


# ---- per-flight fit of the closed form y(t) ---------------------------------------

G = Environment().g        # m/s^2


@dataclass(frozen=True)
class FlightFit:
    tau: float
    tau_err: float
    t_i: float
    t_i_err: float
    c2eps: float
    c2eps_err: float
    rms: float          # m, sqrt(RSS/dof)
    dof: int
    tau_x: float | None = None
    tau_x_err: float | None = None
    z_fit: dict | None = None      # eps, tau_z, c_rel, h (and _err) from z(t), tau and t_i from y(t)
    at_bounds: tuple = ()          # names of fitted values on a bound of their search range

    @property
    def lam(self) -> float:
        return math.log(2) / self.tau

    @property
    def lam_err(self) -> float:
        return math.log(2) * self.tau_err / self.tau ** 2

    def as_dict(self) -> dict:
        return {"tau": self.tau, "tau_err": self.tau_err, "t_i": self.t_i, "t_i_err": self.t_i_err,
                "c2eps": self.c2eps, "c2eps_err": self.c2eps_err, "lambda": self.lam, "lambda_err": self.lam_err,
                "rms": self.rms, "dof": self.dof, "tau_x": self.tau_x, "tau_x_err": self.tau_x_err,
                **(self.z_fit or {}), "at_bounds": list(self.at_bounds)}

    def warnings(self, noise: float | None = None) -> list[str]:
        """What a reader of this fit must know: values on a bound of their range, a residual far above
        the noise (m: the file's declared noise, else the track's own estimate), an undetermined eps."""
        out = [f"{name} sits at a bound of its search range: the data do not determine it" for name in self.at_bounds
               if name != "tau_z"]
        if "tau_z" in self.at_bounds:
            out.append(f"tau_z sits at the upper bound of its range ({TAU_Z_RANGE[1]:g} s): z(t) shows no finite "
                       "vertical damping time, and eps, c_rel are those of that limit (z quadratic in t before tau)")
        if self.z_fit is not None and None in self.z_fit.get("eps_interval", [0, 0]):
            lo, hi = self.z_fit["eps_interval"]
            out.append(f"z(t) pins eps only from {'one side' if (lo, hi) != (None, None) else 'neither side'}: its "
                       f"68 % profile interval is [{'0' if lo is None else f'{lo:.2f}'}, "
                       f"{'1' if hi is None else f'{hi:.2f}'}] (the Gauss-Newton eps_err does not apply)")
        if noise is not None and noise > 0 and self.rms > 2 * noise:
            out.append(f"the residual ({1e3 * self.rms:.2f} mm rms) is {self.rms / noise:.1f} times the noise "
                       f"({1e3 * noise:.2f} mm): the closed form y(t) does not describe this flight well, so tau "
                       "and its error are not to be trusted")
        return out


def _softplus(s):
    return ca.fmax(s, 0) + ca.log(1 + ca.exp(-ca.fabs(s)))


def _y_model(q, t, e):          # q: tau, t_i, c2eps; e: g
    return -q[2] * e[0] * q[0] * q[1] * _softplus((t - q[0]) / q[1])


def _x_model(q, t, e):          # q: tau_x, x offset; e: v0, t0
    return q[1] + e[0] * q[0] * (1 - ca.exp(-(t - e[1]) / q[0]))


def _z_model(q, t, e):          # q: eps, tau_z, c_rel, h; e: tau, t_i, g, t0
    tt = t - e[3]
    return (q[3] - e[2] * (1 - q[0]) * q[1] * (tt - q[1] * (1 - ca.exp(-tt / q[1])))
            - e[2] * (q[2] - 1 + q[0]) * q[1] * e[1] * _softplus((tt - e[0]) / e[1]))


_MODELS = {"y": (_y_model, 3, 1), "x": (_x_model, 2, 2), "z": (_z_model, 4, 4)}


def _bucket(n: int) -> int:
    """The padded sample count a fit of n samples uses: one solver serves every n up to it."""
    return max(64, 1 << (int(n) - 1).bit_length())


@functools.lru_cache(maxsize=32)
def _fit_functions(kind: str, n: int):
    """IPOPT solver and (Jacobian, residual) Function of a closed form over up to n samples (cached):
    the data are parameters (t, d and a weight w that is 0 on padding), so one solver serves all
    flights of up to n samples."""
    model, nq, ne = _MODELS[kind]
    q, t, d, w, e = ca.SX.sym("q", nq), ca.SX.sym("t", n), ca.SX.sym("d", n), ca.SX.sym("w", n), ca.SX.sym("e", ne)
    p = ca.vertcat(t, d, w, e)
    r = w * (model(q, t, e) - d)
    solver = ca.nlpsol(f"fit_{kind}", "ipopt", {"x": q, "p": p, "f": 0.5 * ca.sumsqr(r)},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-12,
                        "ipopt.max_iter": 300})
    return solver, ca.Function(f"jac_{kind}", [q, p], [ca.jacobian(r, q), r])


def _parameters(t, data, extra, weights=None) -> tuple[np.ndarray, int]:
    """The solver's parameter vector (t, data, weights, extra), padded to the bucket of len(t); weights
    multiply the residuals (default 1)."""
    n = len(t)
    size = _bucket(n)
    pad = size - n
    w = np.ones(n) if weights is None else np.asarray(weights, float)
    return np.concatenate([t, np.full(pad, t[-1]), data, np.zeros(pad), w, np.zeros(pad), extra]), size


def _scaled_covariance(J: np.ndarray, rss: float, n: int) -> np.ndarray:
    """Gauss-Newton covariance pinv(J^T J) scaled by RSS/dof (n samples, J's columns parameters)."""
    return np.linalg.pinv(J.T @ J) * rss / (n - J.shape[1])


def _covariance(kind: str, t, data, extra, q) -> np.ndarray:
    """Gauss-Newton covariance of a closed-form fit at q, scaled by RSS/dof."""
    p, size = _parameters(t, data, extra)
    J, r = (np.array(v) for v in _fit_functions(kind, size)[1](q, p))
    return _scaled_covariance(J, float(r.ravel() @ r.ravel()), len(t))


def _least_squares(kind: str, t, data, extra, starts, lbq, ubq,
                   weights=None) -> tuple[np.ndarray, np.ndarray, float]:
    """Minimise |weights (model(q) - data)|^2 with IPOPT from each start; (q, covariance scaled by RSS/dof,
    RSS)."""
    p, size = _parameters(t, data, extra, weights)
    solver, jac = _fit_functions(kind, size)
    best = None
    for q0 in starts:
        qhat = np.array(solver(x0=q0, p=p, lbx=lbq, ubx=ubq)["x"]).ravel()
        if not solver.stats()["success"]:
            continue
        J, r = (np.array(v) for v in jac(qhat, p))
        rss = float(r.ravel() @ r.ravel())
        if best is None or rss < best[2]:
            best = (qhat, J, rss)
    if best is None:
        raise RuntimeError(f"the closed-form {kind}(t) fit did not converge from any of {len(starts)} starts "
                           f"(IPOPT: {solver.stats()['return_status']}); does the flight look like the model?")
    qhat, J, rss = best
    return qhat, _scaled_covariance(J, rss, len(t)), rss


def y_start_values(t: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """(tau, t_i, c2eps) from the data: the late straight line y = -c2eps g tau (t - tau)."""
    late = t >= t[0] + 0.75 * (t[-1] - t[0])
    b, a = np.polyfit(t[late], y[late], 1)
    tau = -a / b if b != 0 else 0.5 * t[-1]
    tau = float(np.clip(tau, 0.05 * t[-1], 0.9 * t[-1]))
    return tau, 0.15 * tau, float(-b / (G * tau))


def y_by_projection(t: np.ndarray, y: np.ndarray, g: float = G) -> list[float]:
    """(tau, t_i, c2eps) of the best fit on a grid of (tau, t_i): at fixed tau, t_i the closed form
    is linear in c2eps (variable projection), so every grid point is a one-line least squares."""
    span = t[-1] - t[0]
    tau = np.geomspace(0.01 * span, 3.0 * span, 48)[:, None, None]
    t_i = np.geomspace(0.002 * span, span, 32)[None, :, None]
    f = -g * tau * t_i * np.logaddexp(0.0, (t[None, None, :] - tau) / t_i)     # y = c2eps * f
    ff = np.sum(f * f, axis=2)
    c2eps = np.clip(np.sum(f * y, axis=2) / np.where(ff > 0, ff, np.inf), -100.0, 100.0)
    rss = np.sum((c2eps[:, :, None] * f - y) ** 2, axis=2)
    i, j = np.unravel_index(int(np.argmin(rss)), rss.shape)
    return [float(tau[i, 0, 0]), float(t_i[0, j, 0]), float(c2eps[i, j])]


def fit_flight(data, g: float = G, eps_interval: bool = True, weights=None, start=None) -> FlightFit:
    """Fit y(t) = -c2 g eps tau t_i log(1 + exp((t - tau)/t_i)) (and x(t) if present) by least squares:
    IPOPT from the best point of a grid over (tau, t_i) (y_by_projection) and from the data's late
    straight line (y_start_values). weights (per sample, in [0, 1]) multiply the y(t) residuals: the
    calibration's last frame enters with the fraction of its frame interval flown. start (tau, t_i,
    c2eps): IPOPT from there alone (the calibration's fit of a nearby flight, 3x faster), the grid and
    the line where it fails or ends on a bound."""
    t, y = np.asarray(data.t, float), np.asarray(data.y, float)
    if t.size < 6:
        raise ValueError(f"{t.size} samples: at least 6 are needed to fit 3 parameters")
    if weights is not None:
        weights = np.asarray(weights, float)
        if weights.shape != t.shape or not np.all((weights >= 0) & (weights <= 1)):
            raise ValueError(f"weights: one per sample, each in [0, 1]; got shape {weights.shape}")
    lower, upper = [1e-4, 1e-5, -100.0], [10 * t[-1], 2 * t[-1], 100.0]

    def on_bounds(q):
        return tuple(name for name, v, lo, hi in zip(("tau", "t_i", "c2eps"), q, lower, upper)
                     if min(abs(v - lo), abs(hi - v)) <= 1e-6 * max(abs(lo), abs(hi), 1.0))
    found = None
    if start is not None and all(lo < v < hi for v, lo, hi in zip(start, lower, upper)):
        with contextlib.suppress(RuntimeError):
            found = _least_squares("y", t, y, [g], [list(map(float, start))], lower, upper, weights)
        if found is not None and on_bounds(found[0]):
            found = None
    if found is None:
        found = _least_squares("y", t, y, [g], [y_by_projection(t, y, g), list(y_start_values(t, y))],
                               lower, upper, weights)
    qhat, cov, rss = found
    at_bounds = on_bounds(qhat)
    dof = t.size - 3
    err = np.sqrt(np.maximum(np.diag(cov), 0))
    tau_x = tau_x_err = None
    if data.x is not None and "v0" in data.meta:
        v0 = float(data.meta["v0"])
        ph, pc, _ = _least_squares("x", t, np.asarray(data.x, float), [v0, t[0]], [[1.0, float(data.x[0])]],
                                   [1e-3, -1e3], [1e3, 1e3])
        tau_x, tau_x_err = float(ph[0]), float(math.sqrt(max(pc[0, 0], 0)))
    z_fit = (_fit_z(t, np.asarray(data.z, float), float(qhat[0]), float(qhat[1]), g, eps_interval, cov[:2, :2])
             if data.z is not None else None)
    if z_fit is not None and z_fit["tau_z"] >= TAU_Z_RANGE[1] * (1 - 1e-6):
        at_bounds += ("tau_z",)
    return FlightFit(float(qhat[0]), float(err[0]), float(qhat[1]), float(err[1]), float(qhat[2]), float(err[2]),
                     float(math.sqrt(rss / dof)), dof, tau_x, tau_x_err, z_fit, at_bounds)


#: the z fit's range of tau_z (s) and the grid its start is chosen on
TAU_Z_RANGE = (1e-3, 100.0)
_TAU_Z_GRID = np.geomspace(*TAU_Z_RANGE, 121)


def _z_basis(tt: np.ndarray, tau_z: float, soft: np.ndarray, g: float) -> np.ndarray:
    """Columns multiplying h, 1 - eps and c_rel - 1 + eps in the appendix's z(t) at fixed tau_z."""
    return np.stack([np.ones_like(tt), -g * tau_z * (tt + tau_z * np.expm1(-tt / tau_z)), tau_z * soft], 1)


def z_by_projection(t: np.ndarray, z: np.ndarray, tau: float, t_i: float, g: float) -> tuple[list, bool]:
    """((eps, tau_z, c_rel, h), feasible) minimising the z(t) least squares by variable projection:
    at fixed tau_z the model is linear in h, 1 - eps and c_rel - 1 + eps, so the problem is one
    dimensional in tau_z. A grid over TAU_Z_RANGE finds the global minimum's neighbourhood (the
    full problem has local minima an arbitrary start falls into), Brent's method refines it.
    tau_z is searched within TAU_Z_RANGE (the optimum may lie on its bound); feasible: 0 <= eps <= 1
    and c_rel >= 0 there (else the values are clipped)."""
    from scipy.optimize import minimize_scalar
    tt = t - t[0]
    soft = -g * t_i * np.logaddexp(0.0, (tt - tau) / t_i)

    def solve(tau_z):
        A = _z_basis(tt, tau_z, soft, g)
        coef = np.linalg.lstsq(A, z, rcond=None)[0]
        return float(np.sum((A @ coef - z) ** 2)), coef

    def ok(coef):
        return 0.0 <= 1.0 - coef[1] <= 1.0 and coef[1] + coef[2] >= 0.0
    fits = [solve(tz) for tz in _TAU_Z_GRID]
    i = min(range(len(fits)), key=lambda k: (not ok(fits[k][1]), fits[k][0]))
    lo, hi = np.log(_TAU_Z_GRID[max(i - 1, 0)]), np.log(_TAU_Z_GRID[min(i + 1, len(fits) - 1)])
    best = minimize_scalar(lambda s: solve(math.exp(s))[0], bounds=(lo, hi), method="bounded",
                           options={"xatol": 1e-10})
    tau_z = math.exp(best.x)
    rss, coef = solve(tau_z)
    if rss > fits[i][0]:
        tau_z, (rss, coef) = float(_TAU_Z_GRID[i]), fits[i]
    h, a, b = coef
    q = [float(np.clip(1.0 - a, 0.0, 1.0)), float(tau_z), float(max(a + b, 0.0)), float(h)]
    return q, bool(ok(coef))


def eps_profile_interval(t: np.ndarray, z: np.ndarray, tau: float, t_i: float, g: float) -> list:
    """The 68 % profile-likelihood interval of eps in the z(t) fit, [lo, hi] (None where it reaches 0 or 1
    without closing): the profile P(eps) is the RSS minimised over tau_z (a grid over TAU_Z_RANGE refined by
    Brent's method) and h, c_rel (linear at fixed eps, tau_z; c_rel >= 0); the interval is where
    P(eps) - min P <= min P / dof (Delta chi^2 = 1, the noise from the residuals)."""
    from scipy.optimize import brentq, minimize_scalar
    tt = t - t[0]
    soft = -g * t_i * np.logaddexp(0.0, (tt - tau) / t_i)

    bases = {float(tz): _z_basis(tt, tz, soft, g) for tz in _TAU_Z_GRID}

    def rss(eps, tau_z):
        A = bases.get(float(tau_z))
        A = _z_basis(tt, tau_z, soft, g) if A is None else A     # columns: h, 1 - eps, c_rel - 1 + eps
        rhs = z - A[:, 1] * (1.0 - eps)
        coef = np.linalg.lstsq(A[:, [0, 2]], rhs, rcond=None)[0]
        if coef[1] + 1.0 - eps < 0.0:                    # c_rel < 0: refit at the bound c_rel = 0
            rhs = rhs - A[:, 2] * (eps - 1.0)
            coef0 = np.sum(rhs) / rhs.size
            return float(np.sum((rhs - coef0) ** 2))
        return float(np.sum((A[:, [0, 2]] @ coef - rhs) ** 2))

    def profile(eps):
        values = [rss(eps, tz) for tz in _TAU_Z_GRID]
        i = int(np.argmin(values))
        lo, hi = np.log(_TAU_Z_GRID[max(i - 1, 0)]), np.log(_TAU_Z_GRID[min(i + 1, len(values) - 1)])
        refined = minimize_scalar(lambda s_: rss(eps, math.exp(s_)), bounds=(lo, hi), method="bounded",
                                  options={"xatol": 1e-8})
        return min(values[i], float(refined.fun))

    coarse = np.linspace(0.0, 1.0, 41)
    k = int(np.argmin([profile(e) for e in coarse]))
    best = minimize_scalar(profile, bounds=(coarse[max(k - 1, 0)], coarse[min(k + 1, 40)]), method="bounded",
                           options={"xatol": 1e-7})
    eps_hat, floor = float(best.x), float(best.fun)
    level = floor * (1.0 + 1.0 / max(t.size - 4, 1))
    lo = None if profile(0.0) <= level else float(brentq(lambda e: profile(e) - level, 0.0, eps_hat, xtol=1e-6))
    hi = None if profile(1.0) <= level else float(brentq(lambda e: profile(e) - level, eps_hat, 1.0, xtol=1e-6))
    return [lo, hi]


def _fit_z(t: np.ndarray, z: np.ndarray, tau: float, t_i: float, g: float, interval: bool = True,
           y_cov: np.ndarray | None = None) -> dict:
    """The appendix's z(t) (eps, tau_z, c_rel, h) with tau, t_i of the y fit: by variable projection,
    and where that optimum violates a bound, by IPOPT with the bounds from it; with ``interval`` also
    eps's profile-likelihood interval (eps_profile_interval). ``y_cov``: the 2 x 2 covariance of (tau, t_i)
    from the y fit, whose spread eps_err and the interval then include (eps moves with them: its
    derivatives by finite differences of the projection)."""
    extra = [tau, t_i, g, t[0]]
    q, feasible = z_by_projection(t, z, tau, t_i, g)
    if feasible:
        qhat, cov = np.array(q), _covariance("z", t, z, extra, q)
    else:
        qhat, cov, _ = _least_squares("z", t, z, extra, [q], [0.0, TAU_Z_RANGE[0], 0.0, -1e3],
                                      [1.0, TAU_Z_RANGE[1], 1e3, 1e3])
    err = np.sqrt(np.maximum(np.diag(cov), 0))
    names = ("eps", "tau_z", "c_rel", "h")
    out = {**dict(zip(names, map(float, qhat))), **{f"{n}_err": float(e) for n, e in zip(names, err)}}
    spread = 0.0
    if y_cov is not None:
        def eps_at(tau_, t_i_):
            return z_by_projection(t, z, tau_, t_i_, g)[0][0]
        h_tau, h_ti = 1e-4 * tau, 1e-4 * t_i           # central differences of eps by tau and t_i
        grad = np.array([(eps_at(tau + h_tau, t_i) - eps_at(tau - h_tau, t_i)) / (2 * h_tau),
                         (eps_at(tau, t_i + h_ti) - eps_at(tau, t_i - h_ti)) / (2 * h_ti)])
        spread = float(math.sqrt(max(grad @ np.asarray(y_cov) @ grad, 0.0)))
        out["eps_err"] = float(math.hypot(out["eps_err"], spread))
    if interval:
        lo, hi = eps_profile_interval(t, z, tau, t_i, g)
        e = out["eps"]
        lo = None if lo is None or e - math.hypot(e - lo, spread) <= 0.0 else e - math.hypot(e - lo, spread)
        hi = None if hi is None or e + math.hypot(hi - e, spread) >= 1.0 else e + math.hypot(hi - e, spread)
        out["eps_interval"] = [lo, hi]
    return out


def closed_form_bias(t_end: float = 1.0, constants=None) -> list[dict]:
    """lambda of the closed form fitted to noise-free effective-ODE flights / the ODE's lambda, per paper set.

    The closed form applies the harmonic solution from vartheta = 0, far from the
    backspin minimum it linearises about, so its tau is biased: the ODE-level
    fit, not the closed form, should define the constants.
    """
    from beermat_fmi.fits.flightdata import FlightData
    from beermat_fmi.model import EffectiveConstants, EffectiveParameters
    from beermat_fmi.model import effective as eff
    from beermat_fmi.fits.synthetic import effective_flights
    out = []
    for s in paper_table("paper_flight_sets.csv"):
        v0, omega0 = rpm_to_throw(float(s["u_l_rpm"]), float(s["u_r_rpm"]))
        prm = EffectiveParameters(omega0=omega0, constants=constants or EffectiveConstants())
        flight = effective_flights([(v0, omega0)], t_end=t_end, noise=0.0, constants=constants)[0]
        fit = fit_flight(FlightData(flight.t, None, flight.y, None))
        out.append({"set": s["set"], "v0": v0, "omega0": omega0, "lambda_ode": eff.decay_rate(prm, v0),
                    "lambda_closed_form": fit.lam, "ratio": fit.lam / eff.decay_rate(prm, v0)})
    return out
