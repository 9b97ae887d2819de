"""The appendix's forces and EOM typed in literally (NumPy), as an independent reference.

Nothing here is used to simulate: it exists so that the checks can compare
the singularity-free CasADi model of ``full.py`` with the paper's own
formulas (1/sin beta, the leading-edge vector e, f_phi/sin^2 theta) at
generic states, where both are defined.
"""

from __future__ import annotations

import math

import numpy as np

from .charts import axis_of


def _frame(theta: float, phi: float, k: int):
    """D, D_theta, D_phi in chart k from the paper's Eq. (def_d_gen), component by component."""
    st, ct, sp, cp = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
    table = {
        2: ((cp * st, sp * st, ct), (cp * ct, sp * ct, -st), (-sp, cp, 0.0)),
        0: ((ct, cp * st, sp * st), (-st, cp * ct, ct * sp), (0.0, -sp, cp)),
        1: ((sp * st, ct, cp * st), (ct * sp, -st, cp * ct), (cp, 0.0, -sp)),
    }
    return tuple(np.array(v) for v in table[k])


def generalized_forces(x, wind, p: dict, k: int, laminar: str = "invariant"):
    """(F_x vector, F_theta, F_phi, F_psi) of the appendix at state x in chart k."""
    th, ph = x[3], x[4]
    dth, dph, dps = x[9], x[10], x[11]
    D, D_th, D_ph = _frame(th, ph, k)
    assert np.allclose(D, axis_of(x, k))
    st, ct = math.sin(th), math.cos(th)
    r, d, rho, eta = p["r"], p["d"], p["rho"], p["eta"]
    A = math.pi * r ** 2
    v = np.asarray(x[6:9]) - np.asarray(wind)   # aerodynamics sees the air-relative velocity
    vn = np.linalg.norm(v)
    vd = v @ D
    beta = math.acos(vd / vn)
    alpha = math.pi / 2 - beta
    # turbulent drag
    F_drag = -0.5 * rho * (p["c_drag0"] + p["c_drag_alpha"] * math.sin(alpha) ** 2) * A * vn * v
    # lift with the stall sigmoid
    c_lift = math.pi * math.sin(2 * alpha) / (1 + math.exp((abs(alpha) - p["alpha0"]) / p["sigma_alpha"]))
    F_tilde = 0.5 * rho * c_lift * A / math.sin(beta)
    F_lift = F_tilde * (vd * v - vn ** 2 * D)
    # lift-induced torque, lever c_lever r along the leading edge e
    e = (v - vd * D) / (vn * math.sin(beta))
    F_Phi = -p["c_lever"] * r * (F_lift @ D) * e
    F_theta = F_Phi @ D_th
    F_phi = (F_Phi @ D_ph) * st
    # Magnus force
    spin = dps + ct * dph
    F_magnus = rho * p["c_magnus"] * d * A * spin * np.cross(D, v)
    # laminar damping of the axis and skin friction
    k_lam = (p["c_vis"] * eta + p["c_dyn"] * vn * r * rho) * r * A
    k_skin = p["c_skin"] * eta * r * A
    F_theta += -k_lam * dth
    if laminar == "paper":
        F_phi += -k_lam * st * dph
    else:  # torque -k (D x dD/dt) and -k_s spin D projected onto phi
        F_phi += -k_lam * st ** 2 * dph - k_skin * spin * ct
    F_psi = -k_skin * spin
    return F_drag + F_lift + F_magnus, F_theta, F_phi, F_psi


def paper_eom(x, F_x, F_theta, F_phi, F_psi, p: dict, k: int):
    """The appendix's first-order EOM (with the T.D torque) for given generalised forces."""
    th, ph = x[3], x[4]
    dth, dph, dps = x[9], x[10], x[11]
    m, r, g = p["m"], p["r"], p["g"]
    I = m * r ** 2 / 4
    T = np.array([p["T_x"], p["T_y"], p["T_z"]])
    _, D_th, D_ph = _frame(th, ph, k)
    st, ct = math.sin(th), math.cos(th)
    # reduced forces f_q; the potential T.D contributes -T.D_theta and -st T.D_phi
    f_x = np.asarray(F_x) / m
    f_theta = (F_theta - T @ D_th) / I
    f_phi = (F_phi - st * (T @ D_ph)) / I
    f_psi = F_psi / I
    dv = -g * np.array([0, 0, 1.0]) + f_x
    dp_theta = -st * dph * (ct * dph + 2 * dps) + f_theta
    dp_phi = (2 * dth * dps + (f_phi - ct * f_psi) / st) / st
    dp_psi = st * dth * dph + 0.5 * f_psi - ct * dp_phi
    return np.concatenate([x[6:9], [dth, dph, dps], dv, [dp_theta, dp_phi, dp_psi]])


def paper_rhs(x, wind, p: dict, k: int, laminar: str = "invariant"):
    """dx/dt with the appendix's forces and EOM, literally."""
    return paper_eom(x, *generalized_forces(x, wind, p, k, laminar), p, k)
