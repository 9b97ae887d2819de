"""The calibration's outer least squares: residuals of coefficient values, the fit with its covariance,
the rows left out, profile-likelihood intervals and leave-one-set-out predictions."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from beermat_fmi.fits import calibration_flights as flights
from beermat_fmi.fits import profiles
from beermat_fmi.fits.flight_tables import TableRow

DIFF_STEP = 1e-4
#: a table's y(t) fits start from the last table's where no coefficient moved by more than this fraction
WARM_DISTANCE = 0.05


def _pulls(sim: np.ndarray, rows: list[TableRow]) -> np.ndarray:
    """(simulated - measured) / error of lambda and t_i per row, shape (rows, 2)."""
    measured = np.array([(r.lam, r.t_i) for r in rows])
    errors = np.array([(r.lam_err, r.t_i_err) for r in rows])
    return (sim - measured) / errors


def _residuals(sim: np.ndarray, rows: list[TableRow], weighted: bool) -> np.ndarray:
    """Residuals of the simulated (lambda, t_i) against the rows; a row whose flight lacks the closed
    form's shape counts as a 100 % miss (simulated 0): worse than any row that keeps it within a factor 2,
    so the search keeps away from coefficients that lose rows (the fit then leaves out the rows lost at
    its optimum: see calibrate)."""
    sim = np.where(np.isfinite(sim), sim, 0.0)
    if weighted:
        return _pulls(sim, rows).T.ravel()          # the lambda pulls, then the t_i pulls
    return sim[:, 0] - np.array([r.lam for r in rows])   # the paper's lambda fit: lambda alone, in 1/s


@dataclass
class OuterFit:
    """One least-squares calibration (weighted or not) on the rows `used` (indices into the table)."""
    values: dict                    # name -> calibrated value
    errors: dict                    # name -> standard error (covariance scaled by chi2/dof); None on a bound
    cov: np.ndarray
    chi2_dof: float                 # weighted: chi2/dof; unweighted: RSS/dof in (1/s)^2 -- of the rows used
    dof: int
    simulated: np.ndarray           # (lambda, t_i) of every row of the table at the calibrated values
    evaluations: int
    undetermined: list = field(default_factory=list)
    at_bounds: list = field(default_factory=list)    # held on a bound of its range (no error)
    intervals: dict = field(default_factory=dict)    # name -> profile-likelihood [lo, hi] (None: open)
    used: list = field(default_factory=list)         # the rows fitted (indices)
    failures: dict = field(default_factory=dict)     # row index -> why its flight lacks the shape here
    jacobian: np.ndarray | None = None               # d residuals / d values, the rows used
    converged: bool = True                           # False: the least squares stopped at its evaluation limit


class _Outer:
    """The outer least squares of one calibration: residuals of coefficient values, the fit, profiles.
    Every row of the table is flown (the report needs them all); the rows `used` enter the residuals."""

    def __init__(self, rows, names, base, launch, weighted, lower, upper, pool, progress, tables=None):
        self.rows, self.names, self.base, self.launch, self.weighted = rows, names, base, launch, weighted
        self.lower, self.upper, self.pool, self.progress = lower, upper, pool, progress
        self.used = list(range(len(rows)))
        self.count = 0
        self._tables = {} if tables is None else tables   # values -> flown table: each is flown once
        self._starts, self._last = {}, None                 # the table flown last: its sets' y(t) fits, its q
        self.scout = None                                    # an _Outer that ranks a grid's points (best_start)

    def flown(self, q) -> np.ndarray:
        """fly_table at coefficient values q (once per distinct q: the grid's best start, the least
        squares' first point and its optimum are the same tables). Each set's y(t) fit starts from its fit
        in the table flown last where that is within WARM_DISTANCE (in this process: the order, and so
        every result, is the same whatever the pool does; 2.5x faster, equal to 1e-14); the others, the
        grid's far-apart points among them, search from scratch."""
        key = tuple(map(float, q))
        if key not in self._tables:
            self.count += 1
            if self.progress is not None:
                self.progress(1)
            last = self._last
            near = last is not None and np.all(np.abs(np.subtract(key, last)) <= WARM_DISTANCE
                                               * np.maximum(np.abs(last), 1e-2))
            fitted = {}
            self._tables[key] = flights.fly_table({**self.base, **dict(zip(self.names, key))}, self.rows,
                                          self.launch, self.pool, starts=self._starts if near else None,
                                          fitted=fitted)
            self._starts, self._last = fitted, np.array(key)
        return self._tables[key]

    def simulate(self, q) -> np.ndarray:
        return flights._shaped(self.flown(q), self.rows, self.launch)

    def failures(self, q) -> dict:
        """Row index -> why its flight lacks the closed form's shape at q."""
        return flights.shape_failures(self.flown(q), self.rows, self.launch)

    def residuals(self, q) -> np.ndarray:
        used = self.used
        return _residuals(self.simulate(q)[used], [self.rows[i] for i in used], self.weighted)

    def _least_squares(self, f, start, lower, upper, max_nfev):
        from scipy.optimize import least_squares
        return least_squares(f, np.array(start, float), bounds=(lower, upper), x_scale=np.maximum(np.abs(start), 1e-2),
                             diff_step=DIFF_STEP, method="trf", xtol=1e-8, ftol=1e-10, max_nfev=max_nfev)

    def best_start(self, grid) -> np.ndarray:
        """The grid point of least chi2 (the only one where the grid has one point), ranked on the tables
        of `scout` where set (the same calibration filmed by a coarser camera: a far corner's flights are
        fitted 5x faster)."""
        if len(grid) == 1:
            return np.array(grid[0], float)
        judge = self if self.scout is None else self.scout
        judge.used = list(self.used)
        return np.array(min(grid, key=lambda q: float(np.sum(judge.residuals(np.array(q)) ** 2))), float)

    def fit(self, grid, max_nfev: int) -> OuterFit:
        names, lower, upper = self.names, self.lower, self.upper
        start = self.best_start(grid)
        sol = self._least_squares(self.residuals, start, lower, upper, max_nfev)
        r, J = sol.fun, sol.jac
        span = np.where(np.isfinite(upper), upper - lower, np.abs(sol.x) + 1.0)
        bound = (sol.x - lower <= 1e-6 * span) | (upper - sol.x <= 1e-6 * span)
        free = ~bound
        dof = max(r.size - int(free.sum()), 1)
        chi2_dof = float(r @ r / dof)
        cov = np.full((len(names),) * 2, np.nan)      # a coefficient on its bound has no error (held there)
        cov[np.ix_(free, free)] = self._covariance(J[:, free], r, dof)
        err = np.sqrt(np.maximum(np.diag(cov), 0))
        column = np.linalg.norm(J, axis=0)
        undetermined = [n for n, c, e, v, f in zip(names, column, err, sol.x, free)
                        if f and (c == 0 or not np.isfinite(e) or e > max(abs(v), 1e-3))]
        held = np.where(sol.x - lower <= 1e-6 * span, lower, np.where(upper - sol.x <= 1e-6 * span, upper, sol.x))
        return OuterFit(dict(zip(names, map(float, held))),               # a value on its bound: the bound itself
                        {n: (float(e) if f else None) for n, e, f in zip(names, err, free)}, cov, chi2_dof, dof,
                        self.simulate(sol.x), self.count, undetermined, [n for n, b in zip(names, bound) if b],
                        used=list(self.used), failures=self.failures(sol.x),
                        jacobian=np.array(J), converged=bool(sol.status > 0))

    def _covariance(self, Jf: np.ndarray, r: np.ndarray, dof: int) -> np.ndarray:
        """The free coefficients' covariance, scaled by chi2/dof. Weighted: pinv(J^T J) chi2/dof. Unweighted
        (residuals in 1/s, rows of different errors): the sandwich A J^T S J A, A = pinv(J^T J), S the
        rows' lambda variances times their scale: sum r^2/variance over its expectation for those variances
        (dof for a weighted fit) -- the plain pinv(J^T J) RSS/dof assumes equal errors and covers 40 % instead
        of 68 % on the paper's rows (tests/test_calibrate.py)."""
        A = np.linalg.pinv(Jf.T @ Jf)
        if self.weighted:
            return A * float(r @ r) / dof
        var = np.array([self.rows[i].lam_err for i in self.used]) ** 2
        M = np.eye(r.size) - Jf @ A @ Jf.T             # residuals = M (noise): E[sum r^2/var] = tr(M S M / var)
        expected = float(np.trace((M * var) @ M.T / var[:, None]))
        return A @ (Jf.T * var) @ Jf @ A * float(np.sum(r * r / var)) / max(expected, 1e-300)

    def fit_rows_that_fit(self, grid, max_nfev: int, rounds: int = 3) -> tuple[OuterFit, OuterFit]:
        """(the fit on the rows whose flights keep the closed form's shape at its optimum, the fit on all
        rows): where rows lose the shape at the all-rows optimum they are left out and the fit is repeated
        from there, until none of the rows fitted loses it (at most `rounds` repeats). The all-rows fit
        counts the lost rows as 100 % misses; left out, they no longer inflate chi2/dof and the errors."""
        first = fit = self.fit(grid, max_nfev)
        for _ in range(rounds):
            lost = [i for i in self.used if i in fit.failures]
            if not lost or len(self.used) - len(lost) <= len(self.names):
                break
            self.used = [i for i in self.used if i not in lost]
            fit = self.fit([np.array(list(fit.values.values()))], max_nfev)
        return fit, first

    def profile(self, fit: OuterFit, k: int, steps: int = 10, bisections: int = 5) -> list:
        """Profile-likelihood interval [lo, hi] of coefficient k: where chi2, the others refitted, rises by
        the fit's chi2/dof (Delta chi2 = 1 in the units the errors are scaled to). None: open within the
        range searched (steps doublings of the first step: its error, or 1 % of its value)."""
        names, lower, upper = self.names, self.lower, self.upper
        q_hat = np.array(list(fit.values.values()))
        others = [i for i in range(len(names)) if i != k]
        threshold = fit.chi2_dof * fit.dof + fit.chi2_dof

        def assemble(v, qo):
            q = q_hat.copy()
            q[k] = v
            q[others] = qo
            return q

        def chi2_at(v, start):
            if not others:
                r = self.residuals(assemble(v, []))
                return float(r @ r), start
            sol = self._least_squares(lambda qo: self.residuals(assemble(v, qo)), start, lower[others],
                                      upper[others], 15)
            return float(sol.fun @ sol.fun), sol.x
        first = fit.errors[names[k]] or 0.01 * max(abs(q_hat[k]), abs(self.base[names[k]]), 1e-2)
        return profiles.interval(chi2_at, float(q_hat[k]), first, float(lower[k]), float(upper[k]), threshold,
                                 q_hat[others], steps, bisections)



def _validate(outer: _Outer, fit: OuterFit, max_nfev: int) -> dict:
    """Leave-one-set-out: per set, the weighted fit on the rows of the other sets (from the full fit's
    optimum, its rows left out there left out here too) predicts the set's lambda and t_i. Pulls are
    (predicted - measured) / the table's error; "pull_*_model" also count the prediction's spread (the
    training fit's covariance through the full fit's Jacobian). The in-sample pulls are the full fit's."""
    rows, names = outer.rows, outer.names
    n_used = len(fit.used)
    J_rows = {i: (fit.jacobian[k], fit.jacobian[n_used + k]) for k, i in enumerate(fit.used)}
    in_sample = _pulls(fit.simulated, rows)
    out_rows, fits = [], []
    for s in dict.fromkeys(r.set for r in rows):
        held_out = [i for i, r in enumerate(rows) if r.set == s]
        outer.used = [i for i in fit.used if i not in held_out]
        if len(outer.used) <= len(names):
            continue
        trained, _ = outer.fit_rows_that_fit([np.array(list(fit.values.values()))], max_nfev)
        fits.append({"set": s, "coefficients": trained.values, "chi2_dof": trained.chi2_dof,
                     "rows_fitted": [rows[i].fit for i in trained.used], "converged": trained.converged})
        pulls = _pulls(trained.simulated, rows)
        free = np.array([trained.errors[n] is not None for n in names])
        cov = np.nan_to_num(trained.cov)[np.ix_(free, free)]
        for i in held_out:
            spread = [math.nan if j is None else math.sqrt(max(float(j[free] @ cov @ j[free]), 0.0))
                      for j in J_rows.get(i, (None, None))]
            entry = {"fit": rows[i].fit, "set": s, "shape": trained.failures.get(i)}
            for k, what in ((0, "lambda"), (1, "t_i")):
                p = pulls[i, k]
                entry[f"{what}_predicted"] = None if not np.isfinite(trained.simulated[i, k]) else float(trained.simulated[i, k])
                entry[f"pull_{what}"] = None if not np.isfinite(p) else float(p)
                entry[f"pull_{what}_model"] = (None if not (np.isfinite(p) and np.isfinite(spread[k]))
                                               else float(p / math.sqrt(1 + spread[k] ** 2)))
                entry[f"pull_{what}_in_sample"] = None if not np.isfinite(in_sample[i, k]) else float(in_sample[i, k])
            out_rows.append(entry)
    outer.used = list(fit.used)
    both = [e for e in out_rows if None not in (e["pull_lambda"], e["pull_t_i"], e["pull_lambda_in_sample"],
                                                  e["pull_t_i_in_sample"])]
    return {"rows": out_rows, "fits": fits,
            "chi2_predictive": float(sum(e["pull_lambda"] ** 2 + e["pull_t_i"] ** 2 for e in both)),
            "chi2_in_sample": float(sum(e["pull_lambda_in_sample"] ** 2 + e["pull_t_i_in_sample"] ** 2 for e in both)),
            "residuals": 2 * len(both),
            "not_predicted": [e["fit"] for e in out_rows if e not in both]}


