"""A bouncing ball: a state event with a state reset (FMI 2.0 / 3.0, ME + CS).

    beermat-fmi build --model examples/own_model_bouncing_ball.py:model --out build

The floor h = 0 reverses the velocity with a coefficient of restitution e; a rebound
slower than v_min ends the bouncing (the ball rests: the motion stops), so the
accumulation of ever shorter bounces (Zeno) is never integrated.
"""

import casadi as ca

from beermat_fmi.fmu_build import OdeModel


def model() -> OdeModel:
    m = OdeModel("BouncingBall", "A ball bouncing on the floor h = 0", stop_time=3.0)
    g = m.parameter("g", 9.81, "m/s2", "gravitational acceleration", low=0.0)
    e = m.parameter("e", 0.7, "1", "coefficient of restitution", low=0.0, high=1.0)
    v_min = m.parameter("v_min", 0.1, "m/s", "rebound speed below which the ball rests", low=0.0)
    h = m.state("h", start=1.0, unit="m", description="height")
    v = m.state("v", start=0.0, unit="m/s", description="velocity (up)")
    m.derivative(h, v)
    m.derivative(v, -g)
    rebound = -e * v
    m.event("floor", h, unit="m", description="height above the floor",
            reset={h: 0.0, v: ca.if_else(rebound < v_min, 0.0, rebound)}, stop_when=rebound < v_min)
    return m


if __name__ == "__main__":          # python3 examples/own_model_bouncing_ball.py [OUTDIR]: build its FMUs (default build/)
    import sys

    from beermat_fmi.fmu_build import build_fmus
    print(*build_fmus(model(), sys.argv[1] if len(sys.argv) > 1 else "build"), sep="\n")
