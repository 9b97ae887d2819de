"""Chart geometry of the symmetry axis D (appendix "Details on the coordinate transformation").

In chart k (0 = x, 1 = y, 2 = z) the polar angle theta is measured from axis
k and the azimuth phi turns from axis k+1 towards axis k+2 (indices mod 3),
so that every chart is a cyclic, right-handed relabelling of the same frame:

    (D_k, D_k+1, D_k+2) = (cos th, sin th cos ph, sin th sin ph).

This reproduces the paper's Eq. (def_d_gen) for all three charts, and with it
the paper's equations of motion stay form-invariant across charts.
"""

from __future__ import annotations

import casadi as ca

CHARTS = ("x", "y", "z")


def chart_index(chart: int | str) -> int:
    """Chart as an index 0, 1, 2 from 'x', 'y', 'z' or an int; anything else raises."""
    if isinstance(chart, str) and chart in CHARTS:
        return CHARTS.index(chart)
    if isinstance(chart, int) and not isinstance(chart, bool) and chart in (0, 1, 2):
        return chart
    raise ValueError(f"unknown chart {chart!r}; valid: 'x', 'y', 'z' (or 0, 1, 2)")


def _place(k: int, a0, a1, a2):
    """The vector whose components k, k+1, k+2 (mod 3) are a0, a1, a2."""
    out = [None, None, None]
    out[k], out[(k + 1) % 3], out[(k + 2) % 3] = a0, a1, a2
    return ca.vertcat(*out)


def axis_frame(theta, phi, chart: int | str):
    """D, D_theta, D_phi and the chart axis e_k for angles (theta, phi) of chart k.

    D_theta = dD/dtheta and D_phi = (dD/dphi)/sin(theta) are the unit vectors of
    increasing theta and phi; (D, D_theta, D_phi) is a right-handed orthonormal
    frame with D_theta x D_phi = D.
    """
    k = chart_index(chart)
    st, ct, sp, cp = ca.sin(theta), ca.cos(theta), ca.sin(phi), ca.cos(phi)
    D = _place(k, ct, st * cp, st * sp)
    D_theta = _place(k, -st, ct * cp, ct * sp)
    D_phi = _place(k, 0, -sp, cp)
    e_k = _place(k, 1, 0, 0)
    return D, D_theta, D_phi, e_k


def angles_of_axis(D, chart: int | str):
    """(theta, phi) of the unit vector D in chart k."""
    k = chart_index(chart)
    theta = ca.acos(ca.fmin(1.0, ca.fmax(-1.0, D[k])))
    phi = ca.atan2(D[(k + 2) % 3], D[(k + 1) % 3])
    return theta, phi
