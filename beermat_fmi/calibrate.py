"""Calibrate full-model coefficients to per-flight tables (the paper's fit results).

Each table row is a set thrown by the shooting apparatus (treadmills at u_l, u_r rpm) and the closed-form
fit of its filmed y(t): lambda = log 2 / tau and t_i, with errors. The calibration throws the full model
as the set was thrown, records y(t) at the camera's frame rate from the launch to the landing, applies
the same closed-form fit (``identify.fit_flight``) and adjusts the chosen coefficients until the
simulated lambda and t_i match the table's.

How the outer problem gets its derivatives: the simulated (lambda, t_i) are smooth functions of the
coefficients wherever the inner fit's optimum is unique (its optimality conditions define it
implicitly), so the outer Gauss-Newton (SciPy's trust-region reflective least squares, bounds >= 0)
takes them by forward differences of the whole chain -- compiled full model (rtol 1e-9) and inner fit
(IPOPT to 1e-10) -- with relative steps of 1e-4, well above the chain's noise. The covariance of the
coefficients comes from that Jacobian at the optimum (the inner fits' dependence included) and is scaled
by chi2/dof, as the paper scaled its lambda0, lambda1 errors by RSS/dof. A start is picked on a coarse
grid first: the chain is not convex, and flights far from the closed form's shape make the inner fit
fail (those rows then count as a fixed penalty).
"""

from __future__ import annotations

import csv
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beermat_fmi.flightdata import FlightData
from beermat_fmi.identify import fit_flight, fit_lambda, _table
from beermat_fmi.model import FullParameters, InitialConditions
from beermat_fmi.throws import LAUNCH_HEIGHT, rpm_to_throw

#: the coefficients calibrated by default: the Magnus force (the sideways push of a fast spin), the
#: lift's lever arm (the tilt torque) and the dynamic laminar damping of the axis (spin-dependent)
DEFAULT_COEFFICIENTS = ("c_magnus", "c_lever", "c_dyn")
TABLE_COLUMNS = ("fit", "set", "lambda_per_s", "lambda_err_per_s", "t_i_s", "t_i_err_s", "u_l_rpm", "u_r_rpm")
FAILED = 30.0            # residual (in units of the row's errors, or 1/s unweighted) of a row whose fit failed
RTOL, ATOL = 1e-9, 1e-12
DIFF_STEP = 1e-4
MAX_NFEV = 25            # outer iterations' function evaluations (the Jacobian's are extra)
#: what the verdict says the model lacks where it cannot reproduce a table
MISSING_PHYSICS = ("The full model has no counterpart of the effective theory's c_rot term (the tilt torque "
                   "~ rho r A^2 omega0^2, which the paper added a posteriori to match these data): the table's "
                   "lambda depends on v0/omega0 alone, as the effective theory's lambda(v0/omega0), while the full "
                   "model's (lift, drag, Magnus force, laminar damping) falls as the spin grows at equal v0/omega0")


class CalibrationError(ValueError):
    """A table or a request the calibration cannot use; the message says what."""


@dataclass(frozen=True)
class TableRow:
    """One fitted flight: its set's treadmills (rpm) and the closed-form fit's lambda (1/s), t_i (s)."""
    fit: str
    set: str
    u_l: float
    u_r: float
    lam: float
    lam_err: float
    t_i: float
    t_i_err: float


def paper_rows() -> list[TableRow]:
    """The paper's 13 fitted flights with their sets' treadmill speeds (the project's copy of its tables)."""
    sets = {row["set"]: row for row in _table("paper_flight_sets.csv")}
    return [_row({**row, "u_l_rpm": sets[row["set"]]["u_l_rpm"], "u_r_rpm": sets[row["set"]]["u_r_rpm"]}, i + 2,
                 "the paper's table") for i, row in enumerate(_table("paper_fit_results.csv"))]


def _row(raw: dict, line: int, source: str) -> TableRow:
    values = {}
    for name in TABLE_COLUMNS[2:]:
        try:
            values[name] = float(raw[name])
        except (TypeError, ValueError):
            raise CalibrationError(f"{source}, line {line}: {name} must be a number, got {raw[name]!r}") from None
        if not math.isfinite(values[name]):
            raise CalibrationError(f"{source}, line {line}: {name} must be finite, got {raw[name]!r}")
    for name in ("lambda_per_s", "lambda_err_per_s", "t_i_s", "t_i_err_s"):
        if values[name] <= 0:
            raise CalibrationError(f"{source}, line {line}: {name} must be > 0, got {values[name]:g}")
    if values["u_l_rpm"] == values["u_r_rpm"]:
        raise CalibrationError(f"{source}, line {line}: u_l_rpm = u_r_rpm throws without spin")
    return TableRow(str(raw["fit"]), str(raw["set"]), values["u_l_rpm"], values["u_r_rpm"], values["lambda_per_s"],
                    values["lambda_err_per_s"], values["t_i_s"], values["t_i_err_s"])


def read_table(path: str | Path) -> list[TableRow]:
    """A user's table: CSV with the columns TABLE_COLUMNS (the paper's fit table plus the sets' rpm)."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"no table file {path}")
    with path.open(newline="") as f:
        reader = csv.DictReader(row for row in f if not row.lstrip().startswith("#"))
        header = reader.fieldnames or []
        missing = [c for c in TABLE_COLUMNS if c not in header]
        if missing:
            raise CalibrationError(f"{path}: missing column(s) {', '.join(missing)}; "
                                   f"a table needs {', '.join(TABLE_COLUMNS)}")
        rows = [_row(raw, i + 2, str(path)) for i, raw in enumerate(reader)]
    if len(rows) < 3:
        raise CalibrationError(f"{path}: {len(rows)} row(s); the calibration needs at least 3")
    return rows


@dataclass(frozen=True)
class Launch:
    """How the apparatus throws a set: flat (the plastic guides are horizontal, so the spin axis is
    vertical), horizontally along x from the table's height, filmed at fps from the launch to the landing
    (or for window s)."""
    height: float = LAUNCH_HEIGHT     # m
    theta0: float = 0.0               # rad, the axis's initial tilt from vertical (about the flight direction)
    fps: float = 500.0                # 1/s, the camera
    window: float | None = None       # s, the filmed time (None: until the landing)

    def __post_init__(self):
        if not (math.isfinite(self.height) and self.height > 0):
            raise CalibrationError(f"launch height must be > 0 m, got {self.height!r}")
        if not (math.isfinite(self.theta0) and abs(self.theta0) < math.pi / 2):
            raise CalibrationError(f"launch tilt must be within +-90 deg, got {math.degrees(self.theta0)!r} deg")
        if not (math.isfinite(self.fps) and self.fps >= 20):
            raise CalibrationError(f"fps must be >= 20 frames/s, got {self.fps!r}")
        if self.window is not None and not (math.isfinite(self.window) and self.window > 0):
            raise CalibrationError(f"window must be > 0 s, got {self.window!r}")

    def initial(self, v0: float, omega0: float) -> InitialConditions:
        # D tilted by theta0 towards -y (phi0 = -pi/2 for theta0 > 0: the axis leans about the x axis)
        return InitialConditions(z0=self.height, vx0=v0, vz0=0.0, theta0=abs(self.theta0),
                                 phi0=-math.pi / 2 if self.theta0 >= 0 else math.pi / 2, dpsi0=omega0)


def simulated_fit(params: FullParameters, u_l: float, u_r: float, launch: Launch = Launch()):
    """The closed-form fit (identify.fit_flight) of the full model's y(t) for a set, or None where the
    fit fails or ends on a bound of its range (the flight does not have the closed form's shape)."""
    from beermat_fmi.integrate import fly
    v0, omega0 = rpm_to_throw(u_l, u_r, disk_radius=params.disk.r)
    t_end = 10.0 if launch.window is None else launch.window
    t_eval = np.arange(int(t_end * launch.fps) + 1) / launch.fps
    try:
        flight = fly(params, t_end, launch.initial(v0, omega0), floor=True, t_eval=t_eval, rtol=RTOL, atol=ATOL)
    except RuntimeError:
        return None
    t, y = np.asarray(flight.t), np.asarray(flight["y"])
    if flight.landing_time is not None:                # the camera's frames only, not the event's instant
        keep = t <= np.floor(flight.landing_time * launch.fps) / launch.fps + 1e-12
        t, y = t[keep], y[keep]
    try:
        fit = fit_flight(FlightData(t, None, y, None), eps_interval=False)
    except (RuntimeError, ValueError):
        return None
    return None if fit.at_bounds else fit          # tau or t_i on a bound: the shape is not the closed form's


def simulate_table(params: FullParameters, rows: list[TableRow], launch: Launch = Launch()) -> np.ndarray:
    """(lambda 1/s, t_i s) of every row as the full model flies it (NaN where the inner fit fails);
    rows of one set are flown once."""
    fits = {}
    for row in rows:
        key = (row.u_l, row.u_r)
        if key not in fits:
            fits[key] = simulated_fit(params, row.u_l, row.u_r, launch)
    out = np.full((len(rows), 2), np.nan)
    for k, row in enumerate(rows):
        fit = fits[(row.u_l, row.u_r)]
        if fit is not None:
            out[k] = fit.lam, fit.t_i
    return out


def synthetic_rows(params: FullParameters, treadmills, *, lam_rel_err: float = 0.01, t_i_rel_err: float = 0.02,
                   seed: int | None = None, launch: Launch = Launch()) -> list[TableRow]:
    """A table made by the full model with params: one row per (u_l, u_r) rpm, the errors relative to the
    values, and (with seed) Gaussian noise of those errors on lambda and t_i (recovery tests, planning)."""
    rng = None if seed is None else np.random.default_rng(seed)
    rows = []
    for k, (u_l, u_r) in enumerate(treadmills):
        fit = simulated_fit(params, u_l, u_r, launch)
        if fit is None:
            raise CalibrationError(f"treadmills {u_l:g}/{u_r:g} rpm: the model's flight does not have the closed "
                                   "form's shape; choose other sets or coefficients")
        lam_err, t_i_err = lam_rel_err * fit.lam, t_i_rel_err * fit.t_i
        lam = fit.lam + (0 if rng is None else rng.normal(0, lam_err))
        t_i = fit.t_i + (0 if rng is None else rng.normal(0, t_i_err))
        rows.append(TableRow(str(k + 1), str(k + 1), float(u_l), float(u_r), lam, lam_err, t_i, t_i_err))
    return rows


def write_table(rows: list[TableRow], path: str | Path) -> Path:
    """rows as a CSV table in TABLE_COLUMNS (what read_table and `calibrate --table` read)."""
    path = Path(path)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TABLE_COLUMNS)
        for r in rows:
            w.writerow([r.fit, r.set, r.lam, r.lam_err, r.t_i, r.t_i_err, r.u_l, r.u_r])
    return path


def _residuals(sim: np.ndarray, rows: list[TableRow], weighted: bool) -> np.ndarray:
    lam = np.array([r.lam for r in rows])
    if weighted:
        r = np.concatenate([(sim[:, 0] - lam) / np.array([r.lam_err for r in rows]),
                            (sim[:, 1] - np.array([r.t_i for r in rows])) / np.array([r.t_i_err for r in rows])])
    else:                                   # the paper's lambda fit: the lambda residuals alone, in 1/s
        r = sim[:, 0] - lam
    return np.where(np.isfinite(r), r, FAILED)


@dataclass
class OuterFit:
    """One least-squares calibration (weighted or not)."""
    values: dict                    # name -> calibrated value
    errors: dict                    # name -> standard error (covariance scaled by chi2/dof)
    cov: np.ndarray
    chi2_dof: float                 # weighted: chi2/dof; unweighted: RSS/dof in (1/s)^2
    dof: int
    simulated: np.ndarray           # (lambda, t_i) per row at the calibrated values
    evaluations: int
    undetermined: list = field(default_factory=list)


def _fit(rows, names, base, launch, weighted, lower, upper, grid, progress) -> OuterFit:
    from scipy.optimize import least_squares
    count = [0]

    def simulate(q):
        count[0] += 1
        if progress is not None:
            progress(1)
        return simulate_table(base.replace(**dict(zip(names, map(float, q)))), rows, launch)

    def residuals(q):
        return _residuals(simulate(q), rows, weighted)
    start = min(grid, key=lambda q: float(np.sum(residuals(np.array(q)) ** 2)))
    scale = np.maximum(np.abs(start), 1e-2)
    sol = least_squares(residuals, np.array(start, float), bounds=(lower, upper), x_scale=scale,
                        diff_step=DIFF_STEP, method="trf", xtol=1e-8, ftol=1e-10, max_nfev=MAX_NFEV)
    r, J = sol.fun, sol.jac
    dof = max(r.size - len(names), 1)
    chi2_dof = float(r @ r / dof)
    try:
        cov = np.linalg.pinv(J.T @ J) * chi2_dof
    except np.linalg.LinAlgError:
        cov = np.full((len(names),) * 2, np.inf)
    err = np.sqrt(np.maximum(np.diag(cov), 0))
    column = np.linalg.norm(J, axis=0)
    undetermined = [n for n, c, e, v in zip(names, column, err, sol.x)
                    if c == 0 or not np.isfinite(e) or e > max(abs(v), 1e-3)]
    return OuterFit(dict(zip(names, map(float, sol.x))), dict(zip(names, map(float, err))), cov, chi2_dof, dof,
                    simulate(sol.x), count[0], undetermined)


def _lambda_fit(ratio, lam) -> dict | None:
    ok = np.isfinite(lam)
    if ok.sum() < 3:
        return None
    return fit_lambda(ratio[ok], lam[ok]).as_dict()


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

    def lambda_fits(self) -> dict:
        """The paper's lambda(v0/omega0) fit (unweighted) to the measured and to the simulated lambda."""
        measured = np.array([r.lam for r in self.rows])
        return {"measured": _lambda_fit(self.ratios, measured),
                "calibrated": _lambda_fit(self.ratios, self.weighted.simulated[:, 0]),
                "calibrated_unweighted": (None if self.unweighted is None
                                          else _lambda_fit(self.ratios, self.unweighted.simulated[:, 0])),
                "default": _lambda_fit(self.ratios, self.default[:, 0])}

    def verdict(self) -> list[str]:
        """What the calibration can and cannot do, in numbers: the rows off by more than 3 errors."""
        w = self.weighted
        pulls = np.column_stack([(w.simulated[:, 0] - [r.lam for r in self.rows]) / [r.lam_err for r in self.rows],
                                 (w.simulated[:, 1] - [r.t_i for r in self.rows]) / [r.t_i_err for r in self.rows]])
        off = [f"{r.fit} (lambda {p[0]:+.0f} sigma, t_i {p[1]:+.0f} sigma)" for r, p in zip(self.rows, pulls)
               if np.all(np.isfinite(p)) and not np.all(np.abs(p) <= 3)]
        out = []
        if off:
            out.append(f"no choice of {', '.join(w.values)} reproduces the table within its errors "
                       f"(chi2/dof = {w.chi2_dof:.3g}): {len(off)} of {len(self.rows)} rows are off by more than "
                       f"3 errors: " + "; ".join(off) + ". " + MISSING_PHYSICS)
        failed = [r.fit for r, s in zip(self.rows, w.simulated) if not np.all(np.isfinite(s))]
        if failed:
            out.append(f"the calibrated model's flights of row(s) {', '.join(failed)} do not have the closed "
                       "form's shape (the y(t) fit fails)")
        if w.undetermined:
            out.append(f"the table does not determine {', '.join(w.undetermined)} (error larger than the value)")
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
                 "lambda_default": opt(d[0]), "t_i_default": opt(d[1])}
                for r, x, c, cu, d in zip(self.rows, self.ratios, w.simulated,
                                          np.full_like(w.simulated, np.nan) if u is None else u.simulated,
                                          self.default)]
        return {"lambda0": cal.get("lambda0"), "lambda0_err": cal.get("lambda0_err"),
                "lambda1": cal.get("lambda1"), "lambda1_err": cal.get("lambda1_err"),
                "chi2_dof": w.chi2_dof, "dof": w.dof, "coefficients": w.values, "coefficients_err": w.errors,
                "correlation": _correlation(w.cov), "undetermined": w.undetermined,
                "default_coefficients": self.base,
                "unweighted": None if u is None else {
                    "coefficients": u.values, "coefficients_err": u.errors, "rss_dof": u.chi2_dof,
                    "lambda_fit": fits["calibrated_unweighted"]},
                "lambda_fit_measured": fits["measured"], "lambda_fit_default": fits["default"],
                "launch": {"height": self.launch.height, "theta0": self.launch.theta0, "fps": self.launch.fps,
                           "window": self.launch.window},
                "evaluations": w.evaluations + (0 if u is None else u.evaluations), "verdict": self.verdict(), "sets": sets}


def _correlation(cov: np.ndarray) -> list:
    d = np.sqrt(np.maximum(np.diag(cov), 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        c = cov / np.outer(d, d)
    return [[None if not np.isfinite(v) else float(v) for v in row] for row in c]


def calibrate(rows: list[TableRow] | None = None, names=DEFAULT_COEFFICIENTS, *,
              base: FullParameters | None = None, launch: Launch = Launch(), grid_points: int = 3,
              unweighted: bool = True, progress=None) -> Calibration:
    """Calibrate the named full-model coefficients to the table rows (default: the paper's), weighted by
    the rows' errors and, separately, unweighted in lambda as the paper fitted lambda0, lambda1.

    The start is the best point of a grid of grid_points values per coefficient (0.25x .. 2x the base's
    value, or 0 .. 1 where it is 0); progress(1) is called after every simulated table. unweighted=False
    skips the unweighted calibration.
    """
    rows = paper_rows() if rows is None else list(rows)
    base = FullParameters() if base is None else base
    names = tuple(names)
    valid = set(FullParameters().aerodynamics.field_names())
    unknown = [n for n in names if n not in valid]
    if unknown or not names or len(set(names)) != len(names):
        raise CalibrationError(f"coefficients must be distinct names of {', '.join(sorted(valid))}; "
                               f"got {', '.join(names) or 'none'}")
    if len(names) >= len(rows):
        raise CalibrationError(f"{len(names)} coefficients from {len(rows)} rows: give fewer coefficients")
    if not 1 <= grid_points <= 7:
        raise CalibrationError(f"grid_points must be 1 .. 7, got {grid_points}")
    flat = base.flat()
    lower = np.zeros(len(names))
    upper = np.array([math.pi / 2 if n.startswith("alpha") else np.inf for n in names])
    axes = [[flat[n]] if grid_points == 1 else
            (list(np.geomspace(0.25 * flat[n], 2 * flat[n], grid_points)) if flat[n] > 0
             else list(np.linspace(0, 1, grid_points))) for n in names]
    grid = [np.minimum(q, np.where(np.isfinite(upper), upper, np.inf)) for q in itertools.product(*axes)]
    ratios = np.array([np.divide(*rpm_to_throw(r.u_l, r.u_r, disk_radius=base.disk.r)) for r in rows])
    default = simulate_table(base, rows, launch)
    weighted = _fit(rows, names, base, launch, True, lower, upper, grid, progress)
    plain = _fit(rows, names, base, launch, False, lower, upper, [np.array(list(weighted.values.values()))],
                 progress) if unweighted else None
    return Calibration(rows, weighted, plain, default, {n: flat[n] for n in names}, ratios, launch)
