"""The full 12-state rigid-body model of a flying spinning disk: its equations in CasADi.

State (chart k): position (x, y, z), Euler angles (theta, phi, psi) of the
symmetry axis D in chart k, velocity (vx, vy, vz) and the rates
(p_theta, p_phi, p_psi) = (dtheta, dphi, dpsi). Input: the wind (air
velocity) w. Parameters: ``FullParameters.names()``.

Forces (appendix "Forces"), all with the air-relative velocity u = v - w:
turbulent drag, lift with c = pi sin(2 alpha) and the stall sigmoid, the
lift-induced torque with lever c_lever r towards the leading edge, the Magnus
force, laminar damping of the axis motion, skin friction on the spin, and the
potential T.D. Every torque M enters as the generalised forces
F_theta = M.D_phi, F_phi = M.e_k, F_psi = M.D (omega = dtheta D_phi +
dphi e_k + dpsi D).

Rewritten against singularities: 1/sin(beta) cancels against sin(2 alpha)
(the lift is pi rho A S (u.D)/|u| ((u.D) u - u^2 D)), the leading-edge unit
vector e never appears (the torque is -c_lever r pi rho A S (u.D)|u_perp|/|u|
u x D), and (f_phi - cos th f_psi)/sin th = -M.D_theta / I removes the
paper's 1/sin^2 theta, leaving one 1/sin theta that a well-chosen chart keeps
bounded. Norms are sqrt(q + 1e-300), so v = 0 and v || D give finite values
and finite derivatives.

Laminar damping: ``laminar="invariant"`` (default) is the torque -k (D x dD/dt)
plus skin friction as the torque -k_s spin D, projected onto every coordinate
(F_phi = -k sin^2 th dphi - k_s spin cos th); it does not depend on the chart.
``laminar="paper"`` is the appendix literally (F_phi = -k sin th dphi, skin
friction on psi only), whose trajectory depends on where charts switch.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca

from .geometry import axis_frame, chart_index
from .parameters import LAMINAR_FORMS, FullParameters, in_plane_inertia

STATE_NAMES = ("x", "y", "z", "theta", "phi", "psi",
               "vx", "vy", "vz", "p_theta", "p_phi", "p_psi")
INPUT_NAMES = ("wind_x", "wind_y", "wind_z")
OUTPUT_NAMES = ("x", "y", "z", "vx", "vy", "vz", "Dx", "Dy", "Dz",
                "spin", "alpha", "backspin_angle")
PARAMETER_NAMES = FullParameters.names()
_TINY = 1e-300  # keeps sqrt and atan2 finite, with finite derivatives, at 0


def _norm(v):
    return ca.sqrt(ca.dot(v, v) + _TINY)


def laminar_form(laminar: str) -> str:
    if laminar not in LAMINAR_FORMS:
        raise ValueError(f"unknown laminar form {laminar!r}; valid: {', '.join(LAMINAR_FORMS)}")
    return laminar


#: Optional physics, off by default (not in the shipped FMUs; `calibrate --extension`): name -> its
#: parameters (name, default, unit, description), appended to the parameter vector.
#: spin_torque: the effective theory's a-posteriori c_rot term made a torque of the full model, of the
#: lift torque's form with rho r A^2 spin^2 for its pi c_lever r rho A |u|^2 (a tilt torque that grows with
#: the spin, which the tables' spin-independent lambda at equal v0/omega0 asks for).
EXTENSIONS = {"spin_torque": (("c_rot", 0.0, "1", "spin tilt torque -c_rot rho r A^2 spin^2 sin(alpha) (u x D)/|u|"),)}


def extension_parameters(extension: str | None) -> tuple:
    """The parameter names an extension adds (none for None); an unknown extension is named."""
    if extension is None:
        return ()
    if extension not in EXTENSIONS:
        raise ValueError(f"unknown model extension {extension!r}; known: {', '.join(EXTENSIONS)}")
    return tuple(name for name, *_ in EXTENSIONS[extension])


@dataclass(frozen=True)
class Symbols:
    """The CasADi symbols of the full model, created in one place; ``extra``: an extension's parameters,
    after PARAMETER_NAMES in p."""
    x: ca.SX
    wind: ca.SX
    p: ca.SX
    extra: tuple = ()

    @classmethod
    def create(cls, extension: str | None = None) -> "Symbols":
        extra = extension_parameters(extension)
        return cls(ca.SX.sym("x", len(STATE_NAMES)), ca.SX.sym("wind", 3),
                   ca.SX.sym("p", len(PARAMETER_NAMES) + len(extra)), extra)

    def param(self, name: str) -> ca.SX:
        if name in self.extra:
            return self.p[len(PARAMETER_NAMES) + self.extra.index(name)]
        return self.p[PARAMETER_NAMES.index(name)]

    def state(self, name: str) -> ca.SX:
        return self.x[STATE_NAMES.index(name)]


def kinematics(s: Symbols, chart: int):
    """Geometric quantities of a state: frame, angular velocity, spin about D."""
    th, ph = s.state("theta"), s.state("phi")
    pth, pph, pps = s.state("p_theta"), s.state("p_phi"), s.state("p_psi")
    D, D_th, D_ph, e_k = axis_frame(th, ph, chart)
    omega = pth * D_ph + pph * e_k + pps * D
    spin = pps + ca.cos(th) * pph
    return dict(D=D, D_theta=D_th, D_phi=D_ph, e_k=e_k, omega=omega, spin=spin,
                position=s.x[0:3], velocity=s.x[6:9])


def aerodynamics(s: Symbols, kin: dict):
    """Air-relative flow quantities: u, |u|, sin(alpha), |alpha|, |u_perp|."""
    D = kin["D"]
    u = kin["velocity"] - s.wind
    speed = _norm(u)
    uD = ca.dot(u, D)
    u_perp = _norm(u - uD * D)
    return dict(u=u, speed=speed, uD=uD, u_perp=u_perp, sin_alpha=uD / speed,
                abs_alpha=ca.atan2(ca.fabs(uD), u_perp))


def forces_and_torques(s: Symbols, kin: dict, air: dict):
    """Translational forces (N) and torques (N m) on the disk, and the laminar constants."""
    P = s.param
    r, d = P("r"), P("d")
    rho, eta = P("rho"), P("eta")
    A = ca.pi * r ** 2
    D, u, speed, uD = kin["D"], air["u"], air["speed"], air["uD"]
    stall = 1 / (1 + ca.exp((air["abs_alpha"] - P("alpha0")) / P("sigma_alpha")))
    c_drag = P("c_drag0") + P("c_drag_alpha") * air["sin_alpha"] ** 2
    drag = -0.5 * rho * c_drag * A * speed * u
    lift = ca.pi * rho * A * stall * air["sin_alpha"] * (uD * u - ca.dot(u, u) * D)
    magnus = rho * P("c_magnus") * d * A * kin["spin"] * ca.cross(D, u)
    lift_torque = (-P("c_lever") * r * ca.pi * rho * A * stall * air["sin_alpha"]
                   * air["u_perp"] * ca.cross(u, D))
    T = ca.vertcat(P("T_x"), P("T_y"), P("T_z"))
    potential_torque = ca.cross(T, D)
    if "c_rot" in s.extra:                     # the spin_torque extension
        lift_torque = lift_torque - (P("c_rot") * r * rho * A ** 2 * kin["spin"] ** 2 * air["sin_alpha"]
                                     * ca.cross(u, D) / speed)
    k_lam = (P("c_vis") * eta + P("c_dyn") * speed * r * rho) * r * A
    k_skin = P("c_skin") * eta * r * A
    return dict(drag=drag, lift=lift, magnus=magnus, lift_torque=lift_torque,
                potential_torque=potential_torque, k_lam=k_lam, k_skin=k_skin,
                force=drag + lift + magnus)


def rhs_expression(s: Symbols, chart: int, laminar: str = "invariant"):
    """dx/dt of the full model in chart k (CasADi SX)."""
    laminar_form(laminar)
    kin = kinematics(s, chart)
    air = aerodynamics(s, kin)
    F = forces_and_torques(s, kin, air)
    m, r, g = s.param("m"), s.param("r"), s.param("g")
    I = in_plane_inertia(m, r)
    th = s.state("theta")
    pth, pph, pps = s.state("p_theta"), s.state("p_phi"), s.state("p_psi")
    st, ct = ca.sin(th), ca.cos(th)
    D, D_th, D_ph = kin["D"], kin["D_theta"], kin["D_phi"]
    spin = kin["spin"]
    # torques common to both laminar forms
    torque = F["lift_torque"] + F["potential_torque"]
    lam_theta = -F["k_lam"] * pth                        # F_theta of the laminar damping
    if laminar == "invariant":
        # -k (D x dD/dt) and -k_s spin D: (f_phi - ct f_psi)/st = -M.D_theta/I
        lam_torque = -F["k_lam"] * (pth * D_ph - st * pph * D_th)
        torque_all = torque + lam_torque - F["k_skin"] * spin * D
        g_phi = -ca.dot(torque_all, D_th) / I
    else:
        # paper: F_phi = -k st dphi, F_psi = -k_s spin, no skin term on phi
        g_phi = (-ca.dot(torque, D_th) - F["k_lam"] * pph
                 + ct * F["k_skin"] * spin / st) / I
    f_theta = (ca.dot(torque, D_ph) + lam_theta) / I
    f_psi = (ca.dot(torque, D) - F["k_skin"] * spin) / I
    acc = F["force"] / m - g * ca.vertcat(0, 0, 1)
    dp_theta = -st * pph * (ct * pph + 2 * pps) + f_theta
    dp_phi = (2 * pth * pps + g_phi) / st
    dp_psi = st * pth * pph + 0.5 * f_psi - ct * dp_phi
    return ca.vertcat(kin["velocity"], pth, pph, pps, acc, dp_theta, dp_phi, dp_psi)


def outputs_expression(s: Symbols, chart: int):
    """Outputs of DESIGN.md: position, velocity, D, spin, alpha, backspin angle."""
    kin = kinematics(s, chart)
    air = aerodynamics(s, kin)
    D, v = kin["D"], kin["velocity"]
    spin_axis = ca.if_else(kin["spin"] >= 0, D, -D)
    # backspin axis -e_z x v_h (unnormalised: the angle does not depend on its length)
    back = ca.vertcat(v[1], -v[0], 0)
    backspin_angle = ca.atan2(_norm(ca.cross(spin_axis, back)), ca.dot(spin_axis, back))
    return ca.vertcat(kin["position"], v, D, kin["spin"], air["abs_alpha"], backspin_angle)


def invariants_expression(s: Symbols, chart: int):
    """Chart-free quantities: energy (J), angular momentum (kg m^2/s), omega, D."""
    kin = kinematics(s, chart)
    m, r, g = s.param("m"), s.param("r"), s.param("g")
    I = in_plane_inertia(m, r)
    T = ca.vertcat(s.param("T_x"), s.param("T_y"), s.param("T_z"))
    v, omega, D, spin = kin["velocity"], kin["omega"], kin["D"], kin["spin"]
    pth, pph, pps = s.state("p_theta"), s.state("p_phi"), s.state("p_psi")
    ct = ca.cos(s.state("theta"))
    e_rot = 0.5 * I * (pth ** 2 + (1 + ct ** 2) * pph ** 2 + 4 * ct * pph * pps + 2 * pps ** 2)
    energy = 0.5 * m * ca.dot(v, v) + e_rot + m * g * s.x[2] + ca.dot(T, D)
    L = I * (omega + spin * D)
    return dict(energy=energy, angular_momentum=L, omega=omega, D=D, spin=spin)


@dataclass(frozen=True)
class FullModel:
    """Named CasADi Functions of the full model in one chart.

    rhs(x, wind, p) -> xdot; jac_x(x, wind, p) -> d xdot/dx (AD; the model is
    autonomous, so d xdot/dt = 0); outputs(x, wind, p) -> y; invariants(x, p)
    -> (energy, L, omega, D, spin); aero(x, wind, p) -> (lift torque, force).
    """
    chart: int
    laminar: str
    rhs: ca.Function
    jac_x: ca.Function
    outputs: ca.Function
    invariants: ca.Function
    aero: ca.Function


@functools.lru_cache(maxsize=None)
def full_model(chart: int | str = "z", laminar: str = "invariant") -> FullModel:
    """The full model's Functions in chart k (cached)."""
    k = chart_index(chart)
    laminar_form(laminar)
    s = Symbols.create()
    f = rhs_expression(s, k, laminar)
    tag = f"{'xyz'[k]}_{laminar}"
    args, names = [s.x, s.wind, s.p], ["x", "wind", "p"]
    rhs = ca.Function(f"rhs_{tag}", args, [f], names, ["xdot"])
    jac = ca.Function(f"jac_x_{tag}", args, [ca.jacobian(f, s.x)], names, ["J"])
    out = ca.Function(f"outputs_{'xyz'[k]}", args, [outputs_expression(s, k)], names, ["y"])
    inv = invariants_expression(s, k)
    invariants = ca.Function(f"invariants_{'xyz'[k]}", [s.x, s.p],
                             [inv["energy"], inv["angular_momentum"], inv["omega"], inv["D"], inv["spin"]],
                             ["x", "p"], ["energy", "L", "omega", "D", "spin"])
    kin = kinematics(s, k)
    F = forces_and_torques(s, kin, aerodynamics(s, kin))
    aero = ca.Function(f"aero_{'xyz'[k]}", args, [F["lift_torque"], F["force"]],
                       names, ["lift_torque", "force"])
    return FullModel(k, laminar, rhs, jac, out, invariants, aero)
