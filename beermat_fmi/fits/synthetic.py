"""Synthetic filmed flights of the effective theory: the one generator the fits, their tests and the
benchmarks use.

Each flight is SciPy's DOP853 (rtol 1e-11, atol 1e-12) on the CasADi effective ODE from a launch at
`height` with speed v0 along x and spin omega0, sampled at a camera's frame rate with Gaussian noise
on each coordinate. SI units.
"""

from __future__ import annotations

import numpy as np

from beermat_fmi.fits.flightdata import FlightData
from beermat_fmi.model.paper import LAUNCH_HEIGHT


def effective_flights(throws, *, t_end=0.5, fps: float = 500.0, noise: float = 0.0025, seed: int = 0,
                      constants=None, height: float = LAUNCH_HEIGHT) -> list[FlightData]:
    """One FlightData (t, x, y, z, meta omega0) per (v0 m/s, omega0 rad/s) in throws, each t_end s long
    (one value or one per throw); noise is the standard deviation (m), drawn from one generator
    seeded with `seed` flight after flight."""
    from scipy.integrate import solve_ivp

    from beermat_fmi.model import EffectiveConstants, EffectiveParameters
    from beermat_fmi.model import effective as eff
    if not (fps > 0 and noise >= 0):
        raise ValueError(f"fps must be > 0 and noise >= 0, got fps={fps!r}, noise={noise!r}")
    rhs, _, _ = eff.effective_model()
    rng = np.random.default_rng(seed)
    throws = list(throws)
    ends = list(t_end) if np.ndim(t_end) else [t_end] * len(throws)
    out = []
    for (v0, omega0), end in zip(throws, ends):
        p = EffectiveParameters(omega0=omega0, constants=constants or EffectiveConstants()).vector()
        t = np.arange(0.0, end, 1.0 / fps)
        sol = solve_ivp(lambda _t, y: np.array(rhs(y, p)).ravel(), (0.0, t[-1]), [0, 0, height, v0, 0, 0, 0, 0],
                        t_eval=t, rtol=1e-11, atol=1e-12, method="DOP853")
        X = sol.y[:3] + rng.normal(0.0, noise, (3, t.size)) if noise > 0 else sol.y[:3]
        out.append(FlightData(t, X[0], X[1], X[2], {"omega0": omega0}))
    return out
