"""Equations of motion derived by CasADi AD from the appendix's Lagrangian.

L = m/2 |dx|^2 + I/2 (dth^2 + (1 + cos^2 th) dph^2 + 4 cos th dph dps + 2 dps^2)
    - m g z - T.D,

Euler-Lagrange with generalised forces F_q:  d/dt dL/ddq - dL/dq = F_q, i.e.
M(q) ddq = F + dL/dq - (d^2L/ddq dq) dq, solved for the accelerations.
"""

from __future__ import annotations

import functools

import casadi as ca

from .geometry import axis_frame, chart_index
from .parameters import in_plane_inertia


@functools.lru_cache(maxsize=None)
def euler_lagrange(chart: int | str) -> ca.Function:
    """Function (q, dq, F, params=[m, r, g, T_x, T_y, T_z]) -> ddq from the Lagrangian."""
    k = chart_index(chart)
    q = ca.SX.sym("q", 6)        # x, y, z, theta, phi, psi
    dq = ca.SX.sym("dq", 6)
    F = ca.SX.sym("F", 6)        # F_x, F_y, F_z, F_theta, F_phi, F_psi
    par = ca.SX.sym("par", 6)
    m, r, g, T = par[0], par[1], par[2], par[3:6]
    I = in_plane_inertia(m, r)
    th = q[3]
    dth, dph, dps = dq[3], dq[4], dq[5]
    D = axis_frame(q[3], q[4], k)[0]
    kinetic = 0.5 * m * ca.dot(dq[0:3], dq[0:3])
    rotation = 0.5 * I * (dth ** 2 + (1 + ca.cos(th) ** 2) * dph ** 2
                          + 4 * ca.cos(th) * dph * dps + 2 * dps ** 2)
    L = kinetic + rotation - m * g * q[2] - ca.dot(T, D)
    dL_ddq = ca.gradient(L, dq)
    mass = ca.jacobian(dL_ddq, dq)
    coriolis = ca.jacobian(dL_ddq, q) @ dq
    ddq = ca.solve(mass, F + ca.gradient(L, q) - coriolis)
    return ca.Function(f"euler_lagrange_{'xyz'[k]}", [q, dq, F, par], [ddq],
                       ["q", "dq", "F", "par"], ["ddq"])
