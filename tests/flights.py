"""Test flights shared by the identification tests and the CLI tests (known true values)."""

import numpy as np

from beermat_fmi.fits.flightdata import FlightData
from beermat_fmi.model.effective import y_closed_form

Y_TRUE = dict(tau=0.395, t_i=0.0733, c2eps=0.30)     # the closed form y(t), about the paper's set 1
T = np.arange(0, 0.9, 0.002)                          # 500 fps
SIGMA = 0.0025                                        # the paper's tracking noise, m

FULL_TRUE = {"c_magnus": 3.0, "c_drag0": 0.2, "c_dyn": 0.5}   # the paper's guesses, the defaults
FULL_THROWS = ((5000, 0), (10000, 5000), (15000, 0))          # shooter rpm (UL, UR)


def closed_form_y(seed, sigma=SIGMA):
    """y(t) at T from the closed form with Y_TRUE plus Gaussian noise (m)."""
    rng = np.random.default_rng(seed)
    return y_closed_form(T, Y_TRUE["tau"], Y_TRUE["t_i"], Y_TRUE["c2eps"]) + rng.normal(0, sigma, T.size)


def full_model_flights(fmu, throws=FULL_THROWS, coefficients=FULL_TRUE, t_end=0.5):
    """Noise-free flights at 500 fps from a full-model FMU (its own solver, rtol 1e-10)."""
    from beermat_fmi.runtime.simulate import simulate
    from beermat_fmi.model.throws import rpm_to_throw, throw_start_values
    flights = []
    for ul, ur in throws:
        v0, w0 = rpm_to_throw(ul, ur)
        values = {**throw_start_values(v0, w0), "rtol": 1e-10, "floor": False, **coefficients}
        r = simulate(fmu, values=values, stop_time=t_end, output_interval=0.002, outputs=["x", "y", "z"])
        n = int(round(t_end / 0.002))
        flights.append(FlightData(r["time"][:n], r["x"][:n], r["y"][:n], r["z"][:n], {"omega0": w0}))
    return flights


def with_noise(flights, seed, sigma=SIGMA):
    """The flights with Gaussian noise of sigma (m) on x, y and z."""
    rng = np.random.default_rng(seed)
    return [FlightData(f.t, *(c + rng.normal(0, sigma, f.t.size) for c in (f.x, f.y, f.z)), f.meta)
            for f in flights]


def fmu_flights(fmu, starts, coefficients=FULL_TRUE, t_end=0.5, wind=None):
    """Noise-free flights at 500 fps from a full-model FMU (rtol 1e-10) for explicit start values (each a
    dict of the FMU's initial conditions, plus '# omega0' from dpsi0) and an optional constant wind (m/s)."""
    from beermat_fmi.runtime.simulate import simulate
    flights = []
    for start in starts:
        values = {"rtol": 1e-10, "floor": False, **coefficients, **start}
        r = simulate(fmu, values=values, stop_time=t_end, output_interval=0.002, outputs=["x", "y", "z"], wind=wind)
        n = int(round(t_end / 0.002))
        flights.append(FlightData(r["time"][:n], r["x"][:n], r["y"][:n], r["z"][:n], {"omega0": start["dpsi0"]}))
    return flights


def heading_start(ul, ur, degrees, **extra):
    """The FMU's start values of the shooter's throw at ul, ur rpm heading at the angle degrees from +x."""
    import math
    from beermat_fmi.model.throws import rpm_to_throw, throw_start_values
    v0, w0 = rpm_to_throw(ul, ur)
    a = math.radians(degrees)
    return {**throw_start_values(v0, w0), "vx0": v0 * math.cos(a), "vy0": v0 * math.sin(a), **extra}
