"""A spherical pendulum in two coordinate charts (FMI 2.0 / 3.0, ME + CS).

    beermat-fmi build --model examples/own_model_two_charts.py:model --out build

A bob of mass m on a massless rod of length l, free to swing in every direction. Its direction n is
given by a polar angle theta and an azimuth phi about a chart's axis: e_z in the chart "z", e_x in
the chart "x". Each chart is singular at its poles (n = +-axis, where phi is undefined), and the bob
hanging straight down is a pole of the z chart: a swing through the bottom cannot be written in one
chart. The equations come from the Lagrangian in each chart; the chart rule leaves a chart where
|cos theta| reaches 0.8 for the other one (where |cos theta| < 0.6 then: no chattering). The start
is given in the z chart by initial parameters and re-expressed in the chart the bob starts in.
"""

import casadi as ca

from beermat_fmi.fmu_build import OdeModel

CHARTS = ("z", "x")
AXES = {"z": (2, 0, 1), "x": (0, 1, 2)}        # the chart's polar axis, then the axes phi is measured in


def direction(theta, phi, chart):
    """The unit vector n of (theta, phi) in a chart (Cartesian components x, y, z)."""
    a, b, c = AXES[chart]
    n = [None] * 3
    n[a], n[b], n[c] = ca.cos(theta), ca.sin(theta) * ca.cos(phi), ca.sin(theta) * ca.sin(phi)
    return ca.vertcat(*n)


def tangents(theta, phi, chart):
    """dn/dtheta and dn/dphi in a chart."""
    a, b, c = AXES[chart]
    d_theta, d_phi = [None] * 3, [None] * 3
    d_theta[a], d_theta[b], d_theta[c] = -ca.sin(theta), ca.cos(theta) * ca.cos(phi), ca.cos(theta) * ca.sin(phi)
    d_phi[a], d_phi[b], d_phi[c] = 0, -ca.sin(theta) * ca.sin(phi), ca.sin(theta) * ca.cos(phi)
    return ca.vertcat(*d_theta), ca.vertcat(*d_phi)


def angles(n, dn, chart):
    """(theta, phi, dtheta, dphi) in a chart of the direction n moving at dn/dt."""
    a, b, c = AXES[chart]
    theta, phi = ca.atan2(ca.sqrt(n[b] ** 2 + n[c] ** 2), n[a]), ca.atan2(n[c], n[b])
    e_theta, e_phi = tangents(theta, phi, chart)
    return theta, phi, ca.dot(dn, e_theta), ca.dot(dn, e_phi) / ca.sin(theta) ** 2


def model() -> OdeModel:
    m = OdeModel("SphericalPendulum", "Spherical pendulum in two charts (z and x polar axes)", stop_time=5.0,
                 step_size=0.01, charts=CHARTS)
    mass = m.parameter("m", 1.0, "kg", "mass of the bob", low=0.0, low_open=True)
    l = m.parameter("l", 1.0, "m", "length of the rod", low=0.0, low_open=True)
    g = m.parameter("g", 9.81, "m/s2", "gravitational acceleration", low=0.0)
    theta0 = m.initial_parameter("theta0", 2.0, "rad", "initial polar angle from the upward z axis", low=0.0,
                                 high=ca.pi)
    phi0 = m.initial_parameter("phi0", 0.0, "rad", "initial azimuth about the z axis")
    dtheta0 = m.initial_parameter("dtheta0", 0.0, "rad/s", "initial rate of theta (z chart)")
    dphi0 = m.initial_parameter("dphi0", 0.0, "rad/s", "initial rate of phi (z chart)")
    th = m.state("theta", unit="rad", description="polar angle of n from the chart's axis")
    ph = m.state("phi", unit="rad", description="azimuth of n about the chart's axis")
    w = m.state("dtheta", unit="rad/s", description="rate of theta")
    v = m.state("dphi", unit="rad/s", description="rate of phi")
    n = {k: direction(th, ph, k) for k in CHARTS}
    gravity = {k: [-g / l * ca.jacobian(n[k][2], q) for q in (th, ph)] for k in CHARTS}   # Q_theta, Q_phi
    s, c = ca.sin(th), ca.cos(th)
    m.derivative([th, ph, w, v], {k: ca.vertcat(w, v, s * c * v ** 2 + gravity[k][0],      # Lagrange, per chart:
                                                (gravity[k][1] - 2 * s * c * w * v) / s ** 2)  # (s^2 phi')' = Q_phi
                                  for k in CHARTS})
    n0, (t0, p0) = direction(theta0, phi0, "z"), tangents(theta0, phi0, "z")
    dn0 = t0 * dtheta0 + p0 * dphi0
    m.start([th, ph, w, v], {k: ca.vertcat(*angles(n0, dn0, k)) for k in CHARTS})
    m.initial_chart(ca.if_else(ca.fabs(ca.cos(theta0)) < 0.8, 0, 1))
    m.chart_rule(0.8 - ca.fabs(ca.cos(th)), {"z": 1, "x": 0}, "chart_indicator",
                 "0.8 - |cos theta|: the chart changes where it falls through 0")
    for i, f in (("z", "x"), ("x", "z")):
        e_theta, e_phi = tangents(th, ph, i)
        dn = e_theta * w + e_phi * v
        m.chart_change(i, f, dict(zip((th, ph, w, v), angles(n[i], dn, f))))
    for axis, name in enumerate("xyz"):
        m.output(name, {k: l * n[k][axis] for k in CHARTS}, "m", f"bob position {name} (pivot at the origin)")
    m.output("energy", {k: 0.5 * mass * l ** 2 * (w ** 2 + ca.sin(th) ** 2 * v ** 2) + mass * g * l * n[k][2]
                        for k in CHARTS}, "J", "kinetic plus potential energy (conserved)")
    return m


if __name__ == "__main__":          # python3 examples/own_model_two_charts.py [OUTDIR]: build its FMUs (default build/)
    import sys

    from beermat_fmi.fmu_build import build_fmus
    print(*build_fmus(model(), sys.argv[1] if len(sys.argv) > 1 else "build"), sep="\n")
