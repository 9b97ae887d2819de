"""Chart changes of the full model and the chart-selection rule.

A chart change keeps the axis D, the angular-velocity vector omega and
everything else physical; only (theta, phi, p_theta, p_phi, p_psi) are
re-expressed. ``chart_change(i, f)`` does it geometrically (from D and
dD/dt = omega x D) as a CasADi Function that can be code-generated;
``paper_chart_change`` is the paper's algorithm "Coordinate transformation
from x_i to x_f" verbatim, kept as an independent reference.

Verified (``checks.check_paper_chart_algorithm``): the paper's formulas are
right for all six (i, f) pairs with the chart convention of ``geometry``,
where (i, f, r) even means f = i + 1 (mod 3). psi is carried over unchanged:
no force depends on it, and its zero is a matter of convention.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from .full import STATE_NAMES, Symbols, kinematics
from .geometry import angles_of_axis, axis_frame, chart_index

#: switch away from chart k once |D_k| exceeds this (sin theta >= 0.6 in the chart
#: used); the new chart has |D_f| <= 1/sqrt(3), so equal |D_i| cannot chatter.
SWITCH_THRESHOLD = 0.8


@functools.lru_cache(maxsize=None)
def chart_change(initial: int | str, final: int | str) -> ca.Function:
    """CasADi Function x_i -> x_f re-expressing a full-model state in another chart."""
    i, f = chart_index(initial), chart_index(final)
    s = Symbols.create()
    kin = kinematics(s, i)
    D, omega, spin = kin["D"], kin["omega"], kin["spin"]
    D_dot = ca.cross(omega, D)
    theta_f, phi_f = angles_of_axis(D, f)
    _, D_th_f, D_ph_f, _ = axis_frame(theta_f, phi_f, f)
    pth_f = ca.dot(D_dot, D_th_f)
    pph_f = ca.dot(D_dot, D_ph_f) / ca.sin(theta_f)
    pps_f = spin - ca.cos(theta_f) * pph_f
    x = s.x
    x_f = ca.vertcat(x[0:3], theta_f, phi_f, x[5], x[6:9], pth_f, pph_f, pps_f)
    return ca.Function(f"chart_change_{'xyz'[i]}{'xyz'[f]}", [x], [x_f], ["x"], ["x_new"])


def change_chart(x: np.ndarray, initial: int | str, final: int | str) -> np.ndarray:
    """Numeric chart change of one state vector."""
    if chart_index(initial) == chart_index(final):
        return np.array(x, dtype=float)
    return np.array(chart_change(initial, final)(x)).ravel()


def axis_of(x: np.ndarray, chart: int | str) -> np.ndarray:
    """The unit axis D of state x in chart k (numeric)."""
    k = chart_index(chart)
    th, ph = x[STATE_NAMES.index("theta")], x[STATE_NAMES.index("phi")]
    c = (math.cos(th), math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph))
    D = np.empty(3)
    D[k], D[(k + 1) % 3], D[(k + 2) % 3] = c
    return D


def best_chart(D: np.ndarray) -> int:
    """The chart whose axis is most nearly perpendicular to D (lowest index on ties)."""
    return int(np.argmin(np.abs(np.asarray(D, dtype=float))))


def select_chart(D: np.ndarray, current: int | str,
                 threshold: float = SWITCH_THRESHOLD) -> int:
    """Chart to use next: keep ``current`` while |D_current| <= threshold, else the best.

    The hysteresis band between 1/sqrt(3) and ``threshold`` means a freshly
    selected chart is kept for a finite time, so there is no chattering.
    """
    k = chart_index(current)
    if not 1 / math.sqrt(3) < threshold < 1:
        raise ValueError(f"threshold must lie in (1/sqrt(3), 1), got {threshold!r}")
    return k if abs(D[k]) <= threshold else best_chart(D)


def paper_chart_change(i: int, f: int, theta: float, phi: float,
                       dtheta: float, dphi: float, dpsi: float):
    """The paper's algorithm literally (charts 0, 1, 2 = x1, x2, x3): new angles and rates."""
    D = axis_of(np.array([0, 0, 0, theta, phi, 0, 0, 0, 0, 0, 0, 0.0]), i)
    L3 = math.cos(theta) * dphi + dpsi
    theta_f = math.acos(D[f])
    phi_f = math.atan2(D[(f + 2) % 3], D[(f + 1) % 3])
    st, ct, sp, cp = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
    if f == (i + 1) % 3:  # (i, f, r) an even permutation
        dtheta_f = (sp * st * dphi - cp * ct * dtheta) / math.sqrt(1 - cp ** 2 * st ** 2)
        dphi_f = -(sp * dtheta + cp * ct * st * dphi) / (ct ** 2 + sp ** 2 * st ** 2)
    else:
        dtheta_f = -(ct * sp * dtheta + cp * st * dphi) / math.sqrt(1 - sp ** 2 * st ** 2)
        dphi_f = (cp * dtheta - ct * sp * st * dphi) / (ct ** 2 + cp ** 2 * st ** 2)
    dpsi_f = L3 - math.cos(theta_f) * dphi_f
    return theta_f, phi_f, dtheta_f, dphi_f, dpsi_f


def state_from_axis(position, velocity, D, omega, chart: int | str, psi: float = 0.0) -> np.ndarray:
    """A full-model state in chart k from position, velocity, axis D and omega (SI)."""
    k = chart_index(chart)
    D = np.asarray(D, dtype=float)
    if not np.isfinite(D).all() or abs(np.linalg.norm(D) - 1) > 1e-9:
        raise ValueError(f"D must be a finite unit vector, got {D!r}")
    D_dot = np.cross(np.asarray(omega, dtype=float), D)
    theta = math.acos(max(-1.0, min(1.0, D[k])))
    phi = math.atan2(D[(k + 2) % 3], D[(k + 1) % 3])
    frame = axis_frame(theta, phi, k)
    D_th, D_ph = (np.array(ca.DM(v)).ravel() for v in frame[1:3])
    spin = float(np.dot(omega, D))
    pth = float(D_dot @ D_th)
    pph = float(D_dot @ D_ph) / math.sin(theta)
    pps = spin - math.cos(theta) * pph
    return np.concatenate([position, [theta, phi, psi], velocity, [pth, pph, pps]]).astype(float)


IC_NAMES = ("x0", "y0", "z0", "vx0", "vy0", "vz0", "theta0", "phi0", "dtheta0", "dphi0", "dpsi0")


def _initial_axis_and_omega(ic):
    """D and omega from the initial conditions (axis angles and rates in the z chart)."""
    th, ph, dth, dph, dps = (ic[IC_NAMES.index(n)] for n in ("theta0", "phi0", "dtheta0", "dphi0", "dpsi0"))
    D, _, D_ph, e_z = axis_frame(th, ph, "z")
    return D, dth * D_ph + dph * e_z + dps * D


@functools.lru_cache(maxsize=None)
def initial_state_function(chart: int | str) -> ca.Function:
    """CasADi Function ic -> (D, x in chart k), ic ordered as IC_NAMES (SI)."""
    k = chart_index(chart)
    ic = ca.SX.sym("ic", len(IC_NAMES))
    D, omega = _initial_axis_and_omega(ic)
    theta, phi = angles_of_axis(D, k)
    _, D_th, D_ph, _ = axis_frame(theta, phi, k)
    D_dot = ca.cross(omega, D)
    pph = ca.dot(D_dot, D_ph) / ca.sin(theta)
    x = ca.vertcat(ic[0:3], theta, phi, 0, ic[3:6], ca.dot(D_dot, D_th), pph,
                   ca.dot(omega, D) - ca.cos(theta) * pph)
    return ca.Function(f"initial_state_{'xyz'[k]}", [ic], [D, x], ["ic"], ["D", "x"])


def initial_state(ic, chart: int | str | None = None):
    """(chart, state) of :class:`InitialConditions` (axis given in the z chart).

    The axis is re-expressed in ``chart`` or, by default, the best chart, so
    that theta0 = 0 (D = e_z, singular in the z chart) is a regular start.
    """
    vector = [getattr(ic, n) for n in IC_NAMES]
    if chart is None:
        D = np.array(initial_state_function(0)(vector)[0]).ravel()
        chart = best_chart(D)
    k = chart_index(chart)
    return k, np.array(initial_state_function(k)(vector)[1]).ravel()
