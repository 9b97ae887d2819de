"""Your own model: the Van der Pol oscillator as FMI 2.0 and 3.0 units (ME + CS).

    beermat-fmi build --model examples/own_model_vdp.py:model --out build

writes build/VanDerPol-fmi2.fmu and build/VanDerPol-fmi3.fmu. With mu = 1000 the
oscillator is stiff: the Co-Simulation solver `auto` switches to a Rosenbrock method.
"""

from beermat_fmi.fmu_build import OdeModel


def model() -> OdeModel:
    m = OdeModel("VanDerPol", "Van der Pol oscillator x'' = mu (1 - x^2) x' - x", stop_time=3000.0)
    mu = m.parameter("mu", 1000.0, low=0.0, description="nonlinear damping")
    x = m.state("x", start=2.0, description="position")
    v = m.state("v", start=0.0, description="velocity dx/dt", nominal=1000.0)
    m.derivative(x, v)
    m.derivative(v, mu * (1 - x**2) * v - x)
    return m


if __name__ == "__main__":          # python3 examples/own_model_vdp.py [OUTDIR]: build its FMUs (default build/)
    import sys

    from beermat_fmi.fmu_build import build_fmus
    print(*build_fmus(model(), sys.argv[1] if len(sys.argv) > 1 else "build"), sep="\n")
