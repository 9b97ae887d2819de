"""The calibration's result: coefficients, errors, per-row comparison, the verdict in numbers, JSON."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beermat_fmi.fits.calibration_flights import Launch
from beermat_fmi.fits.calibration_outer import OuterFit, _pulls
from beermat_fmi.fits.identify import fit_lambda

#: what the verdict says the model lacks where it cannot reproduce a table
MISSING_PHYSICS = ("The full model has no counterpart of the effective theory's c_rot term (the tilt torque "
                   "~ rho r A^2 omega0^2, which the paper added a posteriori to match these data): at equal "
                   "v0/omega0 the table's lambda hardly depends on the spin, as the effective theory's "
                   "lambda(v0/omega0) says, while the full model's (lift, drag, Magnus force, laminar damping) "
                   "changes with it ('calibrate --extension spin_torque' adds that term as a torque)")
#: the same where the flights had a model extension (the spin_torque extension is that counterpart)
EXTENDED_PHYSICS = ("Even with the {} extension the calibrated model's lambda changes with the spin at equal "
                    "v0/omega0, where the table's hardly does")


def _lambda_fit(ratio, lam) -> dict | None:
    ok = np.isfinite(lam)
    if ok.sum() < 3:
        return None
    return fit_lambda(ratio[ok], lam[ok]).as_dict()


#: the verdict's spin test: the table's lambda "hardly depends on the spin" where, at equal v0/omega0,
#: its largest and smallest differ by at most this factor (and the model's by over 1.2 times as much)
SPIN_SPREAD = 1.2
#: the verdict calls a deviation systematic where at least this share of the rows fitted deviate the same way
SYSTEMATIC_SHARE = 0.75


def _rows_named(rows, indices) -> str:
    return ", ".join(rows[i].fit for i in indices)


@dataclass
class Calibration:
    """The calibrated coefficients, their errors, and the per-row comparison."""
    rows: list
    weighted: OuterFit
    unweighted: OuterFit | None         # None where not asked for
    default: np.ndarray                 # (lambda, t_i) per row with the base's coefficients
    base: dict                          # the base's values of the calibrated coefficients
    ratios: np.ndarray                  # v0/omega0 per row (m)
    launch: Launch
    omega0: np.ndarray                  # spin per row (rad/s)
    all_rows: OuterFit | None = None    # the fit on every row, where rows were left out (else None)
    validation: dict | None = None      # leave-one-set-out predictions (calibrate(validate=True))
    extension: str | None = None        # the model extension flown (model.full.EXTENSIONS), if any

    def lambda_fits(self) -> dict:
        """The paper's lambda(v0/omega0) fit (unweighted) to the measured and to the simulated lambda."""
        measured = np.array([r.lam for r in self.rows])
        return {"measured": _lambda_fit(self.ratios, measured),
                "calibrated": _lambda_fit(self.ratios, self.weighted.simulated[:, 0]),
                "calibrated_unweighted": (None if self.unweighted is None
                                          else _lambda_fit(self.ratios, self.unweighted.simulated[:, 0])),
                "default": _lambda_fit(self.ratios, self.default[:, 0])}

    @property
    def left_out(self) -> list:
        """Indices of the rows left out of the fit (their flights lose the shape at the all-rows optimum)."""
        return [i for i in range(len(self.rows)) if i not in self.weighted.used]

    def verdict(self) -> list[str]:
        """What the calibration can and cannot do, in numbers."""
        w, rows = self.weighted, self.rows
        out = self._left_out_account()
        used = [i for i in w.used if i not in w.failures]
        pulls = _pulls(w.simulated, rows)
        off = [f"{rows[i].fit} (lambda {pulls[i, 0]:+.0f} sigma, t_i {pulls[i, 1]:+.0f} sigma)" for i in used
               if not np.all(np.abs(pulls[i]) <= 3)]
        if off:
            out.append(f"no choice of {', '.join(w.values)} reproduces the table within its errors "
                       f"(chi2/dof = {w.chi2_dof:.3g}): {len(off)} of the {len(w.used)} rows fitted are off by more "
                       f"than 3 errors: " + "; ".join(off))
            out += self._systematic(used, pulls) + self._spin_dependence()
        lost = [i for i in w.used if i in w.failures]
        if lost:
            out.append(f"the calibrated model's flights of row(s) {_rows_named(rows, lost)} lack the closed form's "
                       "shape: " + "; ".join(f"{rows[i].fit}: {w.failures[i]}" for i in lost))
        for n in w.at_bounds:
            interval = w.intervals.get(n)
            within = ("" if not interval else " (profile-likelihood interval: "
                      + " .. ".join("open" if v is None else f"{v:.3g}" for v in interval) + ")")
            out.append(f"{n} ends on a bound of its range ({w.values[n]:.3g}): the table asks for a value beyond "
                       f"it; held there, without an error{within}")
        if w.undetermined:
            out.append(f"the table does not determine {', '.join(w.undetermined)} (error larger than the value)")
        if not w.converged:
            out.append("the least squares stopped at its limit of evaluations before converging: the values "
                       "may not be the optimum (start elsewhere: a finer --grid)")
        return out

    def _left_out_account(self) -> list[str]:
        """The rows left out, why, chi2/dof with and without them, and whether they drive the optimum."""
        left, first, w = self.left_out, self.all_rows, self.weighted
        if not left or first is None:
            return []
        out = [f"row(s) {_rows_named(self.rows, left)} left out of the fit and of chi2/dof: at the optimum of all "
               f"{len(self.rows)} rows their flights lack the closed form's shape ("
               + "; ".join(f"{self.rows[i].fit}: {first.failures[i]}" for i in left)
               + f"); chi2/dof = {w.chi2_dof:.3g} on the {len(w.used)} rows fitted, {first.chi2_dof:.3g} with them "
               "counted as 100 % misses"]
        shifts = {n: (first.values[n] - w.values[n]) / w.errors[n] for n in w.values if w.errors.get(n)}
        driven = {n: v for n, v in shifts.items() if abs(v) > 2}
        if driven:
            out.append(f"row(s) {_rows_named(self.rows, left)} drive the all-rows optimum: counted, they move "
                       + ", ".join(f"{n} by {v:+.0f} sigma" for n, v in driven.items())
                       + " from the fit without them (the values given here)")
        return out

    def _systematic(self, used: list, pulls: np.ndarray) -> list[str]:
        """lambda and t_i off the same way on most rows fitted: the size of the excess or deficit."""
        out = []
        for k, what in ((0, "lambda"), (1, "t_i")):
            measured = np.array([self.rows[i].lam if k == 0 else self.rows[i].t_i for i in used])
            rel = self.weighted.simulated[used, k] / measured - 1
            for sign, word in ((1, "above"), (-1, "below")):
                same = sign * rel > 0
                if same.sum() >= SYSTEMATIC_SHARE * len(used) and np.max(sign * pulls[used, k]) > 3:
                    r = 100 * np.abs(rel[same])
                    out.append(f"the calibrated model's {what} is {word} the table's on {int(same.sum())} of the "
                               f"{len(used)} rows fitted (by {r.min():.0f} .. {r.max():.0f} %, pulls up to "
                               f"{np.max(sign * pulls[used, k]) * sign:+.0f} sigma): a systematic "
                               f"{'excess' if sign > 0 else 'deficit'}, not scatter")
        return out

    def _spin_dependence(self) -> list[str]:
        """Rows of (nearly) equal v0/omega0 thrown at different spins: where the table's lambda hardly
        changes with the spin (by at most SPIN_SPREAD) but the calibrated model's does, say so with the
        numbers."""
        out = []
        omega = self.omega0
        groups, current = [], []
        for i in np.argsort(self.ratios):
            if current and self.ratios[i] > 1.05 * self.ratios[current[0]]:
                groups.append(current)
                current = []
            current.append(int(i))
        groups.append(current)
        for g in groups:
            omegas = {round(float(omega[i]), 1): i for i in g}       # one row per spin
            if len(omegas) < 2:
                continue
            idx = [omegas[w] for w in sorted(omegas)]
            meas = np.array([self.rows[i].lam for i in idx])
            sim = self.weighted.simulated[idx, 0]
            if not np.all(np.isfinite(sim)):
                continue
            spread_meas, spread_sim = meas.max() / meas.min(), sim.max() / sim.min()
            if spread_meas <= SPIN_SPREAD and spread_sim > 1.2 * spread_meas:
                out.append(f"at v0/omega0 = {self.ratios[idx[0]]:.3f} m, omega0 = "
                           + ", ".join(f"{w:g}" for w in sorted(omegas)) + " rad/s: the table's lambda "
                           + ", ".join(f"{v:.2f}" for v in meas) + " 1/s, the calibrated model's "
                           + ", ".join(f"{v:.2f}" for v in sim) + " 1/s. "
                           + (MISSING_PHYSICS if self.extension is None else EXTENDED_PHYSICS.format(self.extension)))
        return out

    def as_dict(self) -> dict:
        fits = self.lambda_fits()
        cal = fits["calibrated"] or {}
        w, u = self.weighted, self.unweighted

        def opt(v):
            return None if v is None or not np.isfinite(v) else float(v)
        sets = [{"fit": r.fit, "set": r.set, "u_l_rpm": r.u_l, "u_r_rpm": r.u_r, "v0_over_omega0": float(x),
                 "lambda": r.lam, "lambda_err": r.lam_err, "t_i": r.t_i, "t_i_err": r.t_i_err,
                 "lambda_calibrated": opt(c[0]), "t_i_calibrated": opt(c[1]),
                 "lambda_calibrated_unweighted": opt(cu[0]), "t_i_calibrated_unweighted": opt(cu[1]),
                 "lambda_default": opt(d[0]), "t_i_default": opt(d[1]), "fitted": i in w.used,
                 "shape_calibrated": w.failures.get(i)}
                for i, (r, x, c, cu, d) in enumerate(zip(self.rows, self.ratios, w.simulated,
                                                         np.full_like(w.simulated, np.nan) if u is None else u.simulated,
                                                         self.default))]
        first = self.all_rows
        return {"lambda0": cal.get("lambda0"), "lambda0_err": cal.get("lambda0_err"),
                "lambda1": cal.get("lambda1"), "lambda1_err": cal.get("lambda1_err"),
                "chi2_dof": w.chi2_dof, "dof": w.dof, "coefficients": w.values, "coefficients_err": w.errors,
                "coefficients_interval": w.intervals,
                "correlation": _correlation(w.cov), "undetermined": w.undetermined,
                "rows_fitted": [self.rows[i].fit for i in w.used],
                "rows_left_out": [{"fit": self.rows[i].fit, "reason": first.failures[i]} for i in self.left_out]
                if first is not None else [],
                "chi2_dof_all_rows": w.chi2_dof if first is None else first.chi2_dof,
                "coefficients_all_rows": w.values if first is None else first.values,
                "default_coefficients": self.base,
                "unweighted": None if u is None else {
                    "coefficients": u.values, "coefficients_err": u.errors, "rss_dof": u.chi2_dof,
                    "lambda_fit": fits["calibrated_unweighted"]},
                "lambda_fit_measured": fits["measured"], "lambda_fit_default": fits["default"],
                "launch": {"height": self.launch.height, "theta0": self.launch.theta0, "fps": self.launch.fps,
                           "window": self.launch.window, "longest_flight": self.launch.longest},
                "evaluations": w.evaluations + (0 if u is None else u.evaluations), "verdict": self.verdict(),
                "validation": self.validation, "extension": self.extension, "sets": sets}


def _correlation(cov: np.ndarray) -> list:
    d = np.sqrt(np.maximum(np.diag(cov), 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        c = cov / np.outer(d, d)
    return [[None if not np.isfinite(v) else float(v) for v in row] for row in c]


