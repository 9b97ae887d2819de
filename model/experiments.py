"""The paper's three numerical experiments (appendix "Numerical simulation", Results).

All start from the paper's initial conditions (D = e_z, sidespin, in the x
chart since theta = 0 is singular in the z chart) and fly 6 s with the
floor ignored: all forces (converges to backspin), c_lever = 0 (no torque,
the orientation stays), and c_magnus = c_drag0 = 0 (oscillates about
backspin without converging).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .parameters import FullParameters, InitialConditions
from .scipy_flight import Flight, fly_scipy

EXPERIMENTS = {
    "all_forces": {},
    "no_lever": {"c_lever": 0.0},
    "no_magnus_no_drag0": {"c_magnus": 0.0, "c_drag0": 0.0},
}


def orientation_errors(flight: Flight) -> tuple[np.ndarray, np.ndarray]:
    """(azimuth, elevation) of the spin axis from the backspin axis (rad).

    The spin axis is sign(spin) D; the backspin axis -e_z x v_h/|v_h|. The
    elevation is the paper's theta - pi/2 (up to sign), the azimuth its
    phi - phi0 - 3 pi/2: both vanish at backspin.
    """
    s = flight.axis * np.where(flight["spin"] >= 0, 1.0, -1.0)[:, None]
    v = flight.outputs[:, 3:6]
    b = np.stack([v[:, 1], -v[:, 0]], axis=1)
    b /= np.linalg.norm(b, axis=1)[:, None]
    cross = b[:, 0] * s[:, 1] - b[:, 1] * s[:, 0]
    azimuth = np.arctan2(cross, np.sum(b * s[:, :2], axis=1))
    elevation = np.arcsin(np.clip(s[:, 2], -1, 1))
    return azimuth, elevation


def _azimuth_overshoot(azimuth: np.ndarray, elevation: np.ndarray) -> float:
    """Degrees the azimuth swings past backspin, once the axis is tilted (|elevation| < 60°).

    Before that the azimuth of a near-vertical axis means nothing. The side
    the azimuth approaches from is its sign when the axis first tilts; the
    overshoot is the largest azimuth on the other side afterwards (0 if none).
    """
    tilted = np.nonzero(np.abs(elevation) < np.radians(60))[0]
    if not tilted.size:
        return 0.0
    az = azimuth[tilted[0]:]
    return float(np.degrees(max(0.0, np.max(-np.sign(az[0]) * az))))


@dataclass
class ExperimentResult:
    name: str
    flight: Flight
    report_times: tuple
    backspin_deg: np.ndarray     # at report_times
    azimuth_overshoot_deg: float  # largest azimuth on the far side after it first crosses 0

    def summary(self) -> str:
        at = ", ".join(f"{t:g} s: {a:.2f}°" for t, a in zip(self.report_times, self.backspin_deg))
        return f"{self.name}: backspin angle {at}; azimuth overshoot {self.azimuth_overshoot_deg:.2f}°"


def run_experiment(name: str, t_end: float = 6.0, report_times=(0.5, 1.0, 2.0, 6.0),
                   rtol: float = 1e-9, atol: float = 1e-12) -> ExperimentResult:
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; valid: {', '.join(EXPERIMENTS)}")
    params = FullParameters().replace(**EXPERIMENTS[name])
    t_eval = np.union1d(np.linspace(0, t_end, 1201), report_times)
    flight = fly_scipy(params, t_end, InitialConditions(), t_eval=t_eval, rtol=rtol, atol=atol)
    idx = [int(np.argmin(abs(flight.t - t))) for t in report_times]
    backspin = np.degrees(flight["backspin_angle"][idx])
    azimuth, elevation = orientation_errors(flight)
    overshoot = _azimuth_overshoot(azimuth, elevation)
    return ExperimentResult(name, flight, tuple(report_times), backspin, overshoot)
