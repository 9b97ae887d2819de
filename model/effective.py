"""The effective theory (section "Effective theory", appendix "The x- and z-components").

State (8): x, y, z, vx, vy, vz, vartheta, dvartheta with D = (0, sin vt, cos vt);
vartheta = -pi/2 is backspin (stable), +pi/2 topspin, 0 sidespin.

  dd vt = -K (c_pot v^2 + c_rot A omega0^2) cos vt - 2 c_damp_theta omega0^2 d vt,
  m dd x = -m g (0, -eps sin vt cos vt, 1 - eps cos^2 vt) - c_damp_x rho A dx,

with K = rho r A / I, I = m r^2 / 4, A = pi r^2, v = |dx|. The closed forms
(lambda, tau, y(t), x(t), z(t)) follow the paper's approximations.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np
from scipy.special import sici

from beermat_fmi.fmu_build.ode import OdeModel

from .floor import FLOOR_NOTES, declare_floor
from .icon import icon_png
from .parameters import (Disk, EffectiveConstants, EffectiveInitialConditions, EffectiveParameters, Environment,
                         declare, in_plane_inertia)

STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "vartheta", "dvartheta")
OUTPUT_NAMES = ("x", "y", "z", "vx", "vy", "vz", "vartheta", "lambda")
PARAMETER_NAMES = EffectiveParameters.names()

#: c2 of Eq. (eqn_eff_sol_x2) for the harmonic vartheta(t) from sidespin:
#: the final y velocity is -g eps Si(pi) / (2 lambda) = -c2 g eps tau.
C2_HARMONIC = float(sici(math.pi)[0]) / (2 * math.log(2))


def _named(p):
    return dict(zip(PARAMETER_NAMES, ca.vertsplit(p)))


def decay_rate_expression(P: dict, v):
    """Slow decay rate lambda of the tilt linearised about backspin (1/s), for every parameter set.

    The linearised tilt obeys d'' + 2 damp d' + stiff d = 0 with eigenvalues
    -damp +- sqrt(damp^2 - stiff); lambda is minus the largest real part:
    damp - sqrt(damp^2 - stiff) when overdamped, damp when underdamped.
    """
    A = ca.pi * P["r"] ** 2
    I = P["m"] * P["r"] ** 2 / 4
    K = P["rho"] * P["r"] * A / I
    damp = P["c_damp_theta"] * P["omega0"] ** 2
    stiff = K * (P["c_pot"] * v ** 2 + P["c_rot"] * A * P["omega0"] ** 2)
    disc = damp ** 2 - stiff
    return ca.if_else(disc > 0, damp - ca.sqrt(ca.fmax(disc, 0)), damp)


@functools.lru_cache(maxsize=None)
def effective_model():
    """Named Functions rhs(x, p), jac_x(x, p), outputs(x, p) of the effective ODE."""
    x = ca.SX.sym("x", 8)
    p = ca.SX.sym("p", len(PARAMETER_NAMES))
    P = _named(p)
    m, r, rho, g, w0 = P["m"], P["r"], P["rho"], P["g"], P["omega0"]
    A = ca.pi * r ** 2
    I = in_plane_inertia(m, r)
    K = rho * r * A / I
    vel, vt, dvt = x[3:6], x[6], x[7]
    v2 = ca.dot(vel, vel)
    ddvt = (-K * (P["c_pot"] * v2 + P["c_rot"] * A * w0 ** 2) * ca.cos(vt)
            - 2 * P["c_damp_theta"] * w0 ** 2 * dvt)
    acc = (-g * ca.vertcat(0, -P["eps"] * ca.sin(vt) * ca.cos(vt), 1 - P["eps"] * ca.cos(vt) ** 2)
           - P["c_damp_x"] * rho * A / m * vel)
    f = ca.vertcat(vel, acc, dvt, ddvt)
    lam = decay_rate_expression(P, ca.sqrt(v2))
    rhs = ca.Function("rhs_effective", [x, p], [f], ["x", "p"], ["xdot"])
    jac = ca.Function("jac_x_effective", [x, p], [ca.jacobian(f, x)], ["x", "p"], ["J"])
    out = ca.Function("outputs_effective", [x, p], [ca.vertcat(x[0:7], lam)], ["x", "p"], ["y"])
    return rhs, jac, out


# ---- closed forms (NumPy) -------------------------------------------------

def _damping_and_stiffness(params: EffectiveParameters, v0: float) -> tuple[float, float]:
    """(c_damp omega0^2, K (c_pot v0^2 + c_rot A omega0^2)) of the linearised tilt (1/s, 1/s^2)."""
    P = params.flat()
    A, I = math.pi * P["r"] ** 2, P["m"] * P["r"] ** 2 / 4
    damp = P["c_damp_theta"] * P["omega0"] ** 2
    stiff = P["rho"] * P["r"] * A / I * (P["c_pot"] * v0 ** 2 + P["c_rot"] * A * P["omega0"] ** 2)
    return damp, stiff


def is_stable(params: EffectiveParameters, v0: float) -> bool:
    """The stability (overdamping) condition (c_damp omega0^2)^2 > K (c_pot v0^2 + c_rot A omega0^2)."""
    damp, stiff = _damping_and_stiffness(params, v0)
    return damp ** 2 > stiff


def decay_rate(params: EffectiveParameters, v0: float) -> float:
    """Exact lambda (1/s) of the harmonic tilt at speed v0; raises if not overdamped."""
    damp, stiff = _damping_and_stiffness(params, v0)
    if not damp ** 2 > stiff:
        raise ValueError(f"flight at v0={v0} m/s, omega0={params.omega0} rad/s is not overdamped "
                         f"((c_damp omega0^2)^2 = {damp ** 2:.4g} <= K(...) = {stiff:.4g})")
    return damp - math.sqrt(damp ** 2 - stiff)


def decay_rate_approx(lambda0: float, lambda1: float, m: float, r: float, rho: float,
                      v0: float, omega0: float) -> float:
    """lambda = (rho r / m)(lambda1 v0^2/omega0^2 + lambda0 A), Eq. (eqn_approx_sol_lambda) (1/s)."""
    return rho * r / m * (lambda1 * v0 ** 2 / omega0 ** 2 + lambda0 * math.pi * r ** 2)


def stable_time(lam: float) -> float:
    """tau = log 2 / lambda (s): when the tilt has halved."""
    return math.log(2) / lam


def y_closed_form(t, tau: float, t_i: float, c2eps: float, g: float = 9.81):
    """y(t) = -c2 g eps tau t_i log(1 + exp((t - tau)/t_i)), Eq. (eqn_eff_sol_x2) (m)."""
    t = np.asarray(t, dtype=float)
    return -c2eps * g * tau * t_i * np.logaddexp(0.0, (t - tau) / t_i)


def x_closed_form(t, v0: float, tau_x: float):
    """x(t) = v0 tau_x (1 - exp(-t/tau_x)), Eq. (eqn_eff_sol_x1) (m)."""
    t = np.asarray(t, dtype=float)
    return v0 * tau_x * -np.expm1(-t / tau_x)


def z_closed_form(t, h: float, eps: float, tau_z: float, c_rel: float, tau: float,
                  t_i: float, g: float = 9.81):
    """z(t) of Eq. (eqn_eff_sol_x3) (m)."""
    t = np.asarray(t, dtype=float)
    return (h - g * (1 - eps) * tau_z * (t + tau_z * np.expm1(-t / tau_z))
            - g * (c_rel - 1 + eps) * tau_z * t_i * np.logaddexp(0.0, (t - tau) / t_i))


# ---- the FMU BeerMatEffective ----------------------------------------------

DESCRIPTION = ("Effective theory of a flying spinning thin disk "
               "(Ostmeyer, Schuermann, Urbach, Eur. Phys. J. Plus 136, 769 (2021))")
#: (unit, description) of each state
STATES = {"x": ("m", "position x (initial flight direction)"), "y": ("m", "position y (sideways)"),
          "z": ("m", "height"), "vx": ("m/s", "velocity x"), "vy": ("m/s", "velocity y"), "vz": ("m/s", "velocity z"),
          "vartheta": ("rad", "tilt: 0 sidespin, -pi/2 backspin, +pi/2 topspin"), "dvartheta": ("rad/s", "tilt rate")}
NOMINALS = {"vx": 5.0, "vy": 1.0, "vz": 1.0}
LAMBDA_DESCRIPTION = ("slow decay rate of the tilt linearised about backspin at the current speed (minus the largest "
                      "real part of its eigenvalues; defined in every regime)")


def model() -> OdeModel:
    """The effective theory as an OdeModel (the FMU BeerMatEffective): 8 states, the floor z = 0 as a
    switchable stop event, the output lambda."""
    m = OdeModel("BeerMatEffective", DESCRIPTION, stop_time=2.0, step_size=0.002, icon=icon_png(), notes=FLOOR_NOTES)
    physical = declare(m, (Disk, Environment), names=("m", "r", "rho", "g"))
    w0 = EffectiveParameters.OMEGA0
    omega0 = m.parameter("omega0", EffectiveParameters().omega0, w0["unit"], w0["description"], low=w0["low"],
                         low_open=w0["low_open"])
    p = ca.vertcat(*physical, omega0, *declare(m, (EffectiveConstants,)))
    starts = declare(m, (EffectiveInitialConditions,), initial=True)
    x = ca.vertcat(*(m.state(n, 0.0, unit, text, NOMINALS.get(n), n != "dvartheta") for n, (unit, text) in STATES.items()))
    m.start(x, ca.vertcat(*starts))
    rhs, _, outputs = effective_model()
    m.derivative(x, rhs(x, p))
    m.output("lambda", outputs(x, p)[7], "1/s", LAMBDA_DESCRIPTION)
    declare_floor(m, x[2])
    return m
