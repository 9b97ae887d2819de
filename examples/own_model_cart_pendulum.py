"""A pendulum on a cart driven by a force input (FMI 2.0 / 3.0, ME + CS).

    beermat-fmi build --model examples/own_model_cart_pendulum.py:model --out build

A cart of mass M on a frictionless rail, a point mass m on a massless rod of length l whose
joint has viscous friction b (a torque -b omega; 0 by default); the force F on the cart is an
input a master may change every communication step. The angle
stays in (-pi, pi]: the model has two charts, alike but for the wrap of theta between them,
so a pendulum driven over the top changes chart there (charts are a builder feature: see
own_model_two_charts.py for charts that differ).
"""

import casadi as ca

from beermat_fmi.fmu_build import OdeModel


def model() -> OdeModel:
    m = OdeModel("CartPendulum", "Pendulum on a cart pushed by a force F", stop_time=10.0, step_size=0.01,
                 charts=("a", "b"))
    M = m.parameter("M", 1.0, "kg", "mass of the cart", low=0.0, low_open=True)
    mp = m.parameter("m", 0.2, "kg", "mass of the pendulum bob", low=0.0, low_open=True)
    l = m.parameter("l", 0.5, "m", "length of the rod", low=0.0, low_open=True)
    g = m.parameter("g", 9.81, "m/s2", "gravitational acceleration", low=0.0)
    b = m.parameter("b", 0.0, "N.m.s", "viscous friction of the pendulum's joint", low=0.0)
    F = m.input("F", 0.0, "N", "horizontal force on the cart")
    x = m.state("x", 0.0, "m", "cart position")
    th = m.state("theta", 0.3, "rad", "pendulum angle from the downward vertical")
    v = m.state("v", 0.0, "m/s", "cart velocity")
    w = m.state("omega", 0.0, "rad/s", "angular velocity of the pendulum")
    s, c = ca.sin(th), ca.cos(th)
    a = (F + mp * s * (l * w**2 + g * c) + b * c * w / l) / (M + mp * s**2)   # cart acceleration (Lagrange)
    m.derivative(x, v)
    m.derivative(th, w)
    m.derivative(v, a)
    m.derivative(w, -(a * c + g * s) / l - b * w / (mp * l**2))
    m.output("energy", 0.5 * (M + mp) * v**2 + mp * l * v * w * c + 0.5 * mp * l**2 * w**2 - mp * g * l * c,
             "J", "kinetic plus potential energy (changes only by the work of F and the friction)")
    m.chart_rule(ca.pi - ca.fabs(th), {"a": 1, "b": 0}, "theta_wrap",
                 "pi - |theta|: theta is wrapped into (-pi, pi] (a change of chart) where it falls through 0")
    wrapped = {th: th - 2 * ca.pi * ca.sign(th)}
    m.chart_change("a", "b", wrapped)
    m.chart_change("b", "a", wrapped)
    return m


if __name__ == "__main__":          # python3 examples/own_model_cart_pendulum.py [OUTDIR]: build its FMUs (default build/)
    import sys

    from beermat_fmi.fmu_build import build_fmus
    print(*build_fmus(model(), sys.argv[1] if len(sys.argv) > 1 else "build"), sep="\n")
