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
(IPOPT to 1e-12) -- with relative steps of 1e-4, well above the chain's noise. The covariance of the
coefficients comes from that Jacobian at the optimum (the inner fits' dependence included) and is scaled
by chi2/dof, as the paper scaled its lambda0, lambda1 errors by RSS/dof. A start is picked on a coarse
grid first: the chain is not convex, and flights far from the closed form's shape make the inner fit
fail (such a row counts as a 100 % miss of its lambda and t_i; rows lost at the optimum are then left
out and the fit repeated without them, so they do not inflate chi2/dof and the errors). A camera frame
enters the filmed window continuously (weighted by the part of its interval flown before the landing),
so lambda and t_i have no jumps as the landing moves.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import os

import numpy as np

from beermat_fmi.fits.calibration_flights import (ATOL, RTOL, Launch, _worker_pool, fly_table, shape_failures,
                                                  shape_problem, simulate_table, simulated_fit, synthetic_rows,
                                                  throw_fit)
from beermat_fmi.fits.calibration_outer import DIFF_STEP, WARM_DISTANCE, OuterFit, _Outer, _validate
from beermat_fmi.fits.calibration_report import MISSING_PHYSICS, SPIN_SPREAD, SYSTEMATIC_SHARE, Calibration
from beermat_fmi.fits.defaults import CALIBRATION_COEFFICIENTS
from beermat_fmi.fits.flight_tables import CalibrationError, TableRow, paper_rows
from beermat_fmi.fits.full_fit import FITTABLE
from beermat_fmi.model import FullParameters
from beermat_fmi.model.throws import rpm_to_throw

__all__ = ["ATOL", "DEFAULT_COEFFICIENTS", "DIFF_STEP", "MAX_NFEV", "MISSING_PHYSICS", "RTOL", "SPIN_SPREAD",
           "SYSTEMATIC_SHARE", "WARM_DISTANCE", "Calibration", "CalibrationError", "Launch", "OuterFit", "TableRow",
           "calibrate", "fly_table", "paper_rows", "shape_failures", "shape_problem", "simulate_table",
           "simulated_fit", "synthetic_rows", "throw_fit"]

#: the coefficients calibrated by default: the Magnus force (the sideways push of a fast spin), the
#: lift's lever arm (the tilt torque), the dynamic laminar damping of the axis (spin-dependent) and the
#: drag at zero angle of attack -- all four the paper's table determines or bounds (c_magnus ends on its
#: bound 0; with c_drag0 held at 0.2 sets 3 and 4 lose the closed form's shape and chi2/dof is 1.09e3 on
#: the 9 other rows, against 488 on all 13 with it free)
DEFAULT_COEFFICIENTS = CALIBRATION_COEFFICIENTS
#: 1/s: the start grid's points are ranked on flights filmed at this frame rate (5x fewer frames to fit)
GRID_FPS = 100.0
MAX_NFEV = 100           # outer iterations' function evaluations (the Jacobian's are extra)


def calibrate(rows: list[TableRow] | None = None, names=DEFAULT_COEFFICIENTS, *,
              base: FullParameters | None = None, launch: Launch = Launch(), grid_points: int = 3,
              unweighted: bool = True, workers: int | None = None, profile: str = "auto",
              validate: bool = False, extension: str | None = None, start: dict | None = None,
              progress=None) -> Calibration:
    """Calibrate the named full-model coefficients to the table rows (default: the paper's), weighted by
    the rows' errors and, separately, unweighted in lambda as the paper fitted lambda0, lambda1.

    The start is the best point of a grid of grid_points values per coefficient (0.1x .. 2x the base's
    value, or 0 .. 1 where it is 0); progress(1) is called after every simulated table. unweighted=False
    skips the unweighted calibration. profile: 'auto' gives profile-likelihood intervals for the
    coefficients on a bound or not determined, 'all' for every one, 'none' for none. validate: also
    leave-one-set-out predictions (Calibration.validation; one weighted fit per set). extension: a model
    extension of model.full.EXTENSIONS (off by default), whose parameters may then be named; start: values
    (name -> value) the grid centres on instead of the base's. The sets of a table are flown on
    ``workers`` processes (default: one per core; 1: in this process).
    """
    from beermat_fmi.model.full import EXTENSIONS, extension_parameters
    rows = paper_rows() if rows is None else list(rows)
    base = FullParameters() if base is None else base
    names = tuple(names)
    try:
        added = extension_parameters(extension)
    except ValueError as e:
        raise CalibrationError(str(e)) from None
    valid = set(FITTABLE) | set(added)
    unknown = [n for n in names if n not in valid]
    if unknown or not names or len(set(names)) != len(names):
        raise CalibrationError(f"coefficients must be distinct names of {', '.join(sorted(valid))}; "
                               f"got {', '.join(names) or 'none'}")
    if len(names) >= len(rows):
        raise CalibrationError(f"{len(names)} coefficients from {len(rows)} rows: give fewer coefficients")
    if profile not in ("auto", "all", "none"):
        raise CalibrationError(f"profile must be auto, all or none, got {profile!r}")
    if not 1 <= grid_points <= 7:
        raise CalibrationError(f"grid_points must be 1 .. 7, got {grid_points}")
    flat = {**base.flat(), **{name: default for name, default, *_ in EXTENSIONS.get(extension, ())}}
    for n, v in (start or {}).items():
        if n not in names or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise CalibrationError(f"start: {n} = {v!r}: give values >= 0 of the calibrated coefficients")
    defaults = {n: flat[n] for n in names}
    flat.update(start or {})
    lower = np.zeros(len(names))
    upper = np.array([math.pi / 2 if n.startswith("alpha") else np.inf for n in names])
    axes = [[flat[n]] if grid_points == 1 else
            (list(np.geomspace(0.1 * flat[n], 2 * flat[n], grid_points)) if flat[n] > 0
             else list(np.linspace(0, 1, grid_points))) for n in names]
    grid = [np.minimum(q, upper) for q in itertools.product(*axes)]
    throws = np.array([rpm_to_throw(r.u_l, r.u_r, disk_radius=base.disk.r) for r in rows])
    ratios = throws[:, 0] / throws[:, 1]
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if workers < 1:
        raise CalibrationError(f"workers must be >= 1, got {workers}")
    with contextlib.ExitStack() as stack:
        pool = None
        if workers > 1 and len({(r.u_l, r.u_r) for r in rows}) > 1:
            pool = stack.enter_context(_worker_pool(workers))
        default = simulate_table(base, rows, launch, pool)
        outer = _Outer(rows, names, flat, launch, True, lower, upper, pool, progress)
        if launch.fps > GRID_FPS:
            outer.scout = _Outer(rows, names, flat, dataclasses.replace(launch, fps=GRID_FPS), True, lower, upper,
                                 pool, progress)
        weighted, first = outer.fit_rows_that_fit(grid, MAX_NFEV)
        chosen = names if profile == "all" else [] if profile == "none" else \
            weighted.at_bounds + weighted.undetermined
        weighted.intervals = {n: outer.profile(weighted, names.index(n)) for n in names if n in chosen}
        validation = _validate(outer, weighted, MAX_NFEV) if validate else None
        weighted.evaluations = outer.count + (outer.scout.count if outer.scout else 0)
        plain = None
        if unweighted:                              # the same rows, from the weighted optimum
            lam_only = _Outer(rows, names, flat, launch, False, lower, upper, pool, progress, outer._tables)
            lam_only.used = list(weighted.used)
            plain = lam_only.fit([np.array(list(weighted.values.values()))], MAX_NFEV // 2)
    return Calibration(rows, weighted, plain, default, defaults, ratios, launch, throws[:, 1],
                       None if first is weighted else first, validation, extension)
