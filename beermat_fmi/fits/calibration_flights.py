"""The calibration's flights: a set thrown as the apparatus throws it, its simulated film fitted by the
closed form, the shape test, whole tables flown (on a process pool), synthetic tables."""

from __future__ import annotations

import contextlib
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from beermat_fmi.fits.flightdata import FlightData
from beermat_fmi.fits.flight_tables import CalibrationError, TableRow
from beermat_fmi.fits.identify import fit_flight
from beermat_fmi.model import STATE_NAMES, FullParameters, InitialConditions
from beermat_fmi.model.throws import LAUNCH_HEIGHT, rpm_to_throw

RTOL, ATOL = 1e-9, 1e-12     # the full model's flights
#: a flight filmed to its landing that is still in the air after MAX_FLIGHT free-fall times from the
#: launch height (4.5 s from 0.98 m) has no closed-form fit: not a thrown set's flight, but a start grid's
#: corner (the paper's flights land after 1.5 - 2.9 free-fall times; fitting 10 s of film took 3 s)
MAX_FLIGHT = 10.0


@dataclass(frozen=True)
class Launch:
    """How the apparatus throws a set: flat (the plastic guides are horizontal, so the spin axis is
    vertical), horizontally along x from the table's height, filmed at fps from the launch to the landing
    (or for window s)."""
    height: float = LAUNCH_HEIGHT     # m
    theta0: float = 0.0               # rad, the axis's initial tilt from vertical (about the flight direction)
    fps: float = 500.0                # 1/s, the camera
    window: float | None = None       # s, the filmed time (None: until the landing)
    max_flight: float | None = None   # s, the longest flight filmed to its landing (None: MAX_FLIGHT free falls)

    def __post_init__(self):
        if not (math.isfinite(self.height) and self.height > 0):
            raise CalibrationError(f"launch height must be > 0 m, got {self.height!r}")
        if not (math.isfinite(self.theta0) and abs(self.theta0) < math.pi / 2):
            raise CalibrationError(f"launch tilt must be within +-90 deg, got {math.degrees(self.theta0)!r} deg")
        if not (math.isfinite(self.fps) and self.fps >= 20):
            raise CalibrationError(f"fps must be >= 20 frames/s, got {self.fps!r}")
        if self.window is not None and not (math.isfinite(self.window) and self.window > 0):
            raise CalibrationError(f"window must be > 0 s, got {self.window!r}")
        if self.max_flight is not None and not (math.isfinite(self.max_flight) and self.max_flight > 0):
            raise CalibrationError(f"max_flight must be > 0 s, got {self.max_flight!r}")

    @property
    def longest(self) -> float:
        """s: the longest flight filmed to its landing (max_flight, or MAX_FLIGHT free-fall times from the
        height)."""
        return self.max_flight if self.max_flight is not None else MAX_FLIGHT * math.sqrt(2 * self.height / 9.81)

    def initial(self, v0: float, omega0: float) -> InitialConditions:
        # D tilted by theta0 towards -y (phi0 = -pi/2 for theta0 > 0: the axis leans about the x axis)
        return InitialConditions(z0=self.height, vx0=v0, vz0=0.0, theta0=abs(self.theta0),
                                 phi0=-math.pi / 2 if self.theta0 >= 0 else math.pi / 2, dpsi0=omega0)


def simulated_fit(params: FullParameters, u_l: float, u_r: float, launch: Launch = Launch()):
    """The closed-form fit (identify.fit_flight) of the full model's y(t) for a set, or None where the
    fit fails or ends on a bound of its range; shape_problem says whether it has the closed form's shape."""
    v0, omega0 = rpm_to_throw(u_l, u_r, disk_radius=params.disk.r)
    return throw_fit(params, v0, omega0, launch)


def throw_fit(params: FullParameters, v0: float, omega0: float, launch: Launch = Launch(), start=None,
              extension: str | None = None, extra: dict | None = None):
    """simulated_fit for a throw given by v0 (m/s) and omega0 (rad/s). The camera's frames from the
    launch to the landing are fitted, the last one weighted by the fraction of its frame interval flown
    before the landing: a frame enters the film continuously as the landing moves, so the fit's lambda
    and t_i are continuous in the coefficients (with whole frames they jump by ~1e-3 of their value).
    start: the (tau, t_i, c2eps) fit_flight starts from (a nearby flight's). extension, extra: a model
    extension (model.full.EXTENSIONS) and its parameters' values."""
    from beermat_fmi.runtime.integrate import fly_states
    t_end = launch.longest if launch.window is None else launch.window
    t_eval = np.arange(int(t_end * launch.fps) + 1) / launch.fps
    try:                                               # y(t) is a state: no outputs needed
        t, states, _, res = fly_states(params, t_end, launch.initial(v0, omega0), floor=True, t_eval=t_eval,
                                       rtol=RTOL, atol=ATOL, extension=extension, extra=extra)
    except RuntimeError:
        return None
    landing_time = res.event_time
    if launch.window is None and landing_time is None:
        return None                                    # still flying: not a thrown set's flight
    y = states[:, STATE_NAMES.index("y")]
    weights = None
    if landing_time is not None:                       # the camera's frames only, not the event's instant
        frames = landing_time * launch.fps
        keep = t <= np.floor(frames) / launch.fps + 1e-12
        t, y = t[keep], y[keep]
        weights = np.ones(t.size)
        weights[-1] = min(max(frames - (t.size - 1), 0.0), 1.0)
    try:
        fit = fit_flight(FlightData(t, None, y, None), eps_interval=False, weights=weights, start=start)
    except (RuntimeError, ValueError):
        return None
    return None if fit.at_bounds else fit          # tau or t_i on a bound: the shape is not the closed form's


#: The shape test. A simulated flight has the closed form's shape when its y(t) fit converges off the
#: bounds of its range, its t_i spans at least SHAPE_MIN_FRAMES frame intervals (shorter is a kink, not
#: the closed form's gradual onset) and its rms residual (the simulated film is noise-free: the residual
#: is the shape's misfit alone) is at most SHAPE_RMS_FACTOR times the filmed flight's (the table's
#: rms_residual_mm), or SHAPE_RMS_DEFAULT where the table gives none. On the paper's table, flights that
#: keep the shape have 2-9 mm (1.2-4.2 x the table's); degenerate fits 17-200 mm or t_i < 0.1 ms.
SHAPE_RMS_FACTOR = 5.0
SHAPE_RMS_DEFAULT = 0.025        # m
SHAPE_MIN_FRAMES = 2


def shape_problem(lam: float, t_i: float, rms: float, launch: Launch, table_rms: float | None = None) -> str | None:
    """Why a simulated flight's fit (lambda 1/s, t_i s, rms m; NaN: the fit failed) lacks the closed
    form's shape, or None where it has it (see SHAPE_RMS_FACTOR)."""
    if not math.isfinite(lam):
        return (f"the closed-form fit of its y(t) fails or ends on a bound of its range (or it is still flying "
                f"after {launch.longest:.2g} s)")
    if t_i < SHAPE_MIN_FRAMES / launch.fps:
        return f"t_i = {t_i:.2g} s is shorter than {SHAPE_MIN_FRAMES} frames: a kink, not the closed form's onset"
    limit = SHAPE_RMS_DEFAULT if table_rms is None else SHAPE_RMS_FACTOR * table_rms
    if rms > limit:
        yardstick = ("" if table_rms is None else f"{SHAPE_RMS_FACTOR:g} x the filmed flight's "
                     f"{1e3 * table_rms:.3g} mm = ")
        return f"the fit's rms residual {1e3 * rms:.3g} mm exceeds {yardstick}{1e3 * limit:.3g} mm"
    return None


def _split(flat: dict) -> tuple[FullParameters, str | None, dict]:
    """(FullParameters, the extension, its parameters' values) of a flat dict of parameter values."""
    from beermat_fmi.model.full import EXTENSIONS, extension_parameters
    names = set(FullParameters.names())
    extra = {n: v for n, v in flat.items() if n not in names}
    extension = next((e for e in EXTENSIONS if set(extra) <= set(extension_parameters(e))), None) if extra else None
    return FullParameters().replace(**{n: v for n, v in flat.items() if n in names}), extension, extra


def _set_fit(flat: dict, u_l: float, u_r: float, launch: Launch, start=None) -> tuple:
    """(lambda, t_i, rms, (tau, t_i, c2eps)) of one set, NaN and None where the fit fails (a process pool's
    task: plain arguments; flat: FullParameters' values and an extension's; start as for throw_fit)."""
    params, extension, extra = _split(flat)
    fit = throw_fit(params, *rpm_to_throw(u_l, u_r, disk_radius=params.disk.r), launch, start, extension, extra)
    return (math.nan,) * 3 + (None,) if fit is None else (fit.lam, fit.t_i, fit.rms, (fit.tau, fit.t_i, fit.c2eps))


def _process_context():
    """fork where the platform has it: the workers need no importable __main__ (a user's script without
    an `if __name__ == "__main__":` guard works) and start at once; spawn elsewhere."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def _ignore_interrupts() -> None:
    """In a worker: Ctrl-C is the parent's to handle (it ends the pool), no traceback per worker."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _worker_pool(workers: int):
    """A process pool whose queued work is dropped when the calibration fails or is interrupted."""
    pool = ProcessPoolExecutor(workers, mp_context=_process_context(), initializer=_ignore_interrupts)
    try:
        yield pool
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def fly_table(params: FullParameters | dict, rows: list[TableRow], launch: Launch = Launch(), pool=None, starts=None,
              fitted: dict | None = None) -> np.ndarray:
    """(lambda 1/s, t_i s, rms m) of the closed-form fit of every row as the full model flies it (NaN
    where the fit fails); rows of one set are flown once, on pool (a concurrent.futures executor) if given.
    starts: (u_l, u_r) -> the (tau, t_i, c2eps) its fit starts from; fitted (a dict) gets the fits' own.
    params: FullParameters, or a flat dict of values that may hold a model extension's parameters."""
    keys = list(dict.fromkeys((row.u_l, row.u_r) for row in rows))
    flat = dict(params) if isinstance(params, dict) else params.flat()
    tasks = [(flat, u_l, u_r, launch, (starts or {}).get((u_l, u_r))) for u_l, u_r in keys]
    fits = [_set_fit(*task) for task in tasks] if pool is None else list(pool.map(_set_fit, *zip(*tasks)))
    if fitted is not None:
        fitted.update((key, fit[3]) for key, fit in zip(keys, fits) if fit[3] is not None)
    by_set = {key: fit[:3] for key, fit in zip(keys, fits)}
    return np.array([by_set[(row.u_l, row.u_r)] for row in rows], float).reshape(len(rows), 3)


def shape_failures(flown: np.ndarray, rows: list[TableRow], launch: Launch) -> dict:
    """Row index -> why the row's simulated flight (fly_table's line) lacks the closed form's shape."""
    out = {}
    for i, (row, (lam, t_i, rms)) in enumerate(zip(rows, flown)):
        problem = shape_problem(lam, t_i, rms, launch, row.rms)
        if problem:
            out[i] = problem
    return out


def _shaped(flown: np.ndarray, rows: list[TableRow], launch: Launch) -> np.ndarray:
    """(lambda, t_i) per row, NaN where the flight lacks the closed form's shape."""
    sim = flown[:, :2].copy()
    sim[list(shape_failures(flown, rows, launch))] = np.nan
    return sim


def simulate_table(params: FullParameters, rows: list[TableRow], launch: Launch = Launch(), pool=None) -> np.ndarray:
    """(lambda 1/s, t_i s) of every row as the full model flies it, NaN where its flight lacks the closed
    form's shape (shape_problem)."""
    return _shaped(fly_table(params, rows, launch, pool), rows, launch)


def synthetic_rows(params: FullParameters, treadmills, *, lam_rel_err: float = 0.01, t_i_rel_err: float = 0.02,
                   seed: int | None = None, launch: Launch = Launch(), rms: float | None = 0.005) -> list[TableRow]:
    """A table made by the full model with params: one row per (u_l, u_r) rpm, the errors relative to the
    values, and (with seed) Gaussian noise of those errors on lambda and t_i (recovery tests, planning);
    rms (m): the filmed flights' residual the rows give (None: no rms column)."""
    rng = None if seed is None else np.random.default_rng(seed)
    rows = []
    for k, (u_l, u_r) in enumerate(treadmills):
        fit = simulated_fit(params, u_l, u_r, launch)
        if fit is None or shape_problem(fit.lam, fit.t_i, fit.rms, launch):
            raise CalibrationError(f"treadmills {u_l:g}/{u_r:g} rpm: the model's flight does not have the closed "
                                   "form's shape; choose other sets or coefficients")
        lam_err, t_i_err = lam_rel_err * fit.lam, t_i_rel_err * fit.t_i
        lam = fit.lam + (0 if rng is None else rng.normal(0, lam_err))
        t_i = fit.t_i + (0 if rng is None else rng.normal(0, t_i_err))
        rows.append(TableRow(str(k + 1), str(k + 1), float(u_l), float(u_r), lam, lam_err, t_i, t_i_err, rms))
    return rows


