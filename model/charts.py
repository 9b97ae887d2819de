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

from .rigid_body import STATE_NAMES, Symbols, kinematics
from .geometry import angles_of_axis, axis_frame, chart_index

#: switch away from chart k once |D_k| exceeds this (sin theta >= 0.6 in the chart
#: used); the new chart has |D_f| <= 1/sqrt(3), so equal |D_i| cannot chatter.
SWITCH_THRESHOLD = 0.8


def _orientation_in_chart(D, omega, chart: int):
    """(theta, phi, p_theta, p_phi, p_psi) in chart k of the axis D turning with omega (CasADi)."""
    theta, phi = angles_of_axis(D, chart)
    _, D_th, D_ph, _ = axis_frame(theta, phi, chart)
    D_dot = ca.cross(omega, D)
    pph = ca.dot(D_dot, D_ph) / ca.sin(theta)
    return theta, phi, ca.dot(D_dot, D_th), pph, ca.dot(omega, D) - ca.cos(theta) * pph


@functools.lru_cache(maxsize=None)
def chart_change(initial: int | str, final: int | str) -> ca.Function:
    """CasADi Function x_i -> x_f re-expressing a full-model state in another chart."""
    i, f = chart_index(initial), chart_index(final)
    s = Symbols.create()
    kin = kinematics(s, i)
    theta, phi, pth, pph, pps = _orientation_in_chart(kin["D"], kin["omega"], f)
    x = s.x
    x_f = ca.vertcat(x[0:3], theta, phi, x[5], x[6:9], pth, pph, pps)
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


# ---- the chart-selection rule: defined here once, used by the generated C, the SciPy reference
# ---- flight, the benchmarks and the numeric helpers below

def chart_boundary(theta, threshold=SWITCH_THRESHOLD):
    """threshold - |D_k| = threshold - |cos theta| of the current chart k: > 0 while k is kept
    (CasADi or float); its fall through 0 is the chart change, a state event."""
    return threshold - (ca.fabs(ca.cos(theta)) if isinstance(theta, (ca.SX, ca.MX)) else abs(math.cos(theta)))


@functools.lru_cache(maxsize=None)
def chart_rule() -> ca.Function:
    """CasADi Function (D, chart, threshold) -> the chart to use next.

    Keep ``chart`` while |D_chart| < threshold, else take the chart whose
    axis is most nearly perpendicular to D (argmin |D_k|, lowest index on
    ties). Strict, so the rule moves exactly where the chart-boundary
    indicator (chart_boundary) reaches 0: a state event an importer locates
    with the indicator at 0.0 changes chart there, not at the next
    communication point.
    The hysteresis band between 1/sqrt(3) and ``threshold`` means a freshly
    selected chart is kept for a finite time: no chattering.
    """
    D, k, threshold = ca.SX.sym("D", 3), ca.SX.sym("chart"), ca.SX.sym("threshold")
    a = ca.fabs(D)
    best01 = ca.if_else(a[1] < a[0], 1, 0)
    best = ca.if_else(a[2] < ca.fmin(a[0], a[1]), 2, best01)
    current = ca.if_else(k == 0, a[0], ca.if_else(k == 1, a[1], a[2]))
    return ca.Function("chart_rule", [D, k, threshold], [ca.if_else(current < threshold, k, best)],
                       ["D", "chart", "threshold"], ["next"])


def best_chart(D: np.ndarray) -> int:
    """The chart whose axis is most nearly perpendicular to D (the rule with no chart kept)."""
    return int(chart_rule()(np.asarray(D, dtype=float), 0, -1.0))


def select_chart(D: np.ndarray, current: int | str,
                 threshold: float = SWITCH_THRESHOLD) -> int:
    """Chart to use next by :func:`chart_rule`: keep ``current`` while |D_current| < threshold."""
    k = chart_index(current)
    if not 1 / math.sqrt(3) < threshold < 1:
        raise ValueError(f"threshold must lie in (1/sqrt(3), 1), got {threshold!r}")
    return int(chart_rule()(np.asarray(D, dtype=float), k, threshold))


@functools.lru_cache(maxsize=None)
def next_chart_function(chart: int | str, threshold: float = SWITCH_THRESHOLD) -> ca.Function:
    """CasADi Function x (in chart k) -> the chart to use next, by :func:`chart_rule`."""
    k = chart_index(chart)
    x = ca.SX.sym("x", len(STATE_NAMES))
    D = axis_frame(x[STATE_NAMES.index("theta")], x[STATE_NAMES.index("phi")], k)[0]
    return ca.Function(f"next_chart_{'xyz'[k]}", [x], [chart_rule()(D, k, threshold)], ["x"], ["next"])


@functools.lru_cache(maxsize=None)
def initial_chart_function() -> ca.Function:
    """CasADi Function ic -> the best chart for the initial axis (ic ordered as IC_NAMES)."""
    ic = ca.SX.sym("ic", len(IC_NAMES))
    D, _ = _initial_axis_and_omega(ic)
    return ca.Function("initial_chart", [ic], [chart_rule()(D, 0, -1.0)], ["ic"], ["chart"])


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


@functools.lru_cache(maxsize=None)
def _state_from_axis_function(chart: int) -> ca.Function:
    pos, vel, D, omega, psi = (ca.SX.sym(n, m) for n, m in
                               (("position", 3), ("velocity", 3), ("D", 3), ("omega", 3), ("psi", 1)))
    theta, phi, pth, pph, pps = _orientation_in_chart(D, omega, chart)
    return ca.Function(f"state_from_axis_{'xyz'[chart]}", [pos, vel, D, omega, psi],
                       [ca.vertcat(pos, theta, phi, psi, vel, pth, pph, pps)])


def state_from_axis(position, velocity, D, omega, chart: int | str, psi: float = 0.0) -> np.ndarray:
    """A full-model state in chart k from position, velocity, axis D and omega (SI)."""
    D = np.asarray(D, dtype=float)
    if not np.isfinite(D).all() or abs(np.linalg.norm(D) - 1) > 1e-9:
        raise ValueError(f"D must be a finite unit vector, got {D!r}")
    f = _state_from_axis_function(chart_index(chart))
    return np.array(f(position, velocity, D, np.asarray(omega, dtype=float), psi)).ravel()


IC_NAMES = ("x0", "y0", "z0", "vx0", "vy0", "vz0", "theta0", "phi0", "dtheta0", "dphi0", "dpsi0")
#: sin(theta) below which the z-chart angles of an axis are taken at the pole (theta = 0 or pi)
POLE_SIN = 1e-9


def z_chart_initial_conditions(D, omega) -> dict:
    """theta0, phi0, dtheta0, dphi0, dpsi0 (the axis and its rates in the z chart, as the FMUs and
    InitialConditions take them) of the unit axis D and the angular velocity omega (rad/s).

    At the z chart's poles (D = +-e_z, sin theta < POLE_SIN) the angles are singular; there any
    omega is still represented exactly: dphi0 = 0, dpsi0 = omega . D, and phi0 chosen so that the
    axis tilts along D_phi(phi0) at dtheta0 = |omega - (omega . D) D|. The result is checked by
    mapping it back (a ValueError names what does not match)."""
    D, omega = np.asarray(D, dtype=float).ravel(), np.asarray(omega, dtype=float).ravel()
    if D.size != 3 or omega.size != 3 or not (np.isfinite(D).all() and np.isfinite(omega).all()):
        raise ValueError(f"D and omega must be finite 3-vectors, got {D!r}, {omega!r}")
    if abs(np.linalg.norm(D) - 1) > 1e-9:
        raise ValueError(f"D must be a unit vector, got |D| = {np.linalg.norm(D)!r}")
    if math.hypot(D[0], D[1]) >= POLE_SIN:
        x = state_from_axis(np.zeros(3), np.zeros(3), D, omega, "z")
        names = ("theta", "phi", "p_theta", "p_phi", "p_psi")
        values = [float(x[STATE_NAMES.index(n)]) for n in names]
    else:
        theta = 0.0 if D[2] > 0 else math.pi
        a, b = (np.array(axis_frame(theta, phi, "z")[2]).ravel() for phi in (0.0, math.pi / 2))
        spin = float(omega @ D)
        tilt = omega - spin * D
        values = [theta, math.atan2(tilt @ b, tilt @ a), float(np.linalg.norm(tilt)), 0.0, spin]
    ic = dict(zip(("theta0", "phi0", "dtheta0", "dphi0", "dpsi0"), values))
    D_back, omega_back = (np.array(v).ravel() for v in _axis_and_omega_function()(
        [ic.get(n, 0.0) for n in IC_NAMES]))
    scale = 1.0 + np.linalg.norm(omega)
    if np.linalg.norm(D_back - D) > 1e-8 or np.linalg.norm(omega_back - omega) > 1e-9 * scale:
        raise ValueError(f"cannot express D = {D}, omega = {omega} in the z chart (got back {D_back}, {omega_back})")
    return ic


@functools.lru_cache(maxsize=None)
def _axis_and_omega_function() -> ca.Function:
    ic = ca.SX.sym("ic", len(IC_NAMES))
    return ca.Function("axis_and_omega", [ic], list(_initial_axis_and_omega(ic)), ["ic"], ["D", "omega"])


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
    theta, phi, pth, pph, pps = _orientation_in_chart(D, omega, k)
    x = ca.vertcat(ic[0:3], theta, phi, 0, ic[3:6], pth, pph, pps)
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
