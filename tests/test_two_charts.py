"""A user's model with charts, computed start values and options (examples/own_model_two_charts.py and
small models written here), built to FMI 2 / 3 and checked against SciPy in other coordinates."""

import math
import runpy
from pathlib import Path

import casadi as ca
import fmpy
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from beermat_fmi.fmu_build import OdeModel, build_fmus

EXAMPLE = Path(__file__).parent.parent / "examples" / "own_model_two_charts.py"
G, L = 9.81, 1.0


def cartesian(t_end, r0, v0, grid):
    """The pendulum as a constrained point in Cartesian coordinates (SciPy DOP853): r'' = -g e_z + lam r,
    lam from |r| = l kept (r . r'' + |r'|^2 = 0)."""
    def f(_, y):
        r, v = y[:3], y[3:]
        lam = (G * r[2] - v @ v) / L ** 2
        return np.concatenate([v, lam * r - np.array([0.0, 0.0, G])])
    return solve_ivp(f, (0, t_end), np.concatenate([r0, v0]), method="DOP853", rtol=1e-12, atol=1e-12,
                     t_eval=grid).y


def start_cartesian(theta0, phi0, dtheta0, dphi0):
    """Position and velocity of the bob from the angles in the z chart (written out, not the model's)."""
    st, ct, sp, cp = math.sin(theta0), math.cos(theta0), math.sin(phi0), math.cos(phi0)
    r = L * np.array([st * cp, st * sp, ct])
    v = L * (dtheta0 * np.array([ct * cp, ct * sp, -st]) + dphi0 * np.array([-st * sp, st * cp, 0.0]))
    return r, v


@pytest.fixture(scope="module")
def pendulum(tmp_path_factory):
    out = tmp_path_factory.mktemp("pendulum")
    return {int(p.name[-5]): p for p in build_fmus(runpy.run_path(str(EXAMPLE))["model"](), out, platforms=["native"])}


THROWS = {"through the bottom": dict(theta0=2.0, phi0=0.0, dtheta0=0.0, dphi0=0.0),
          "around the bottom": dict(theta0=2.2, phi0=0.3, dtheta0=0.5, dphi0=0.4),
          "started at the pole": dict(theta0=math.pi, phi0=0.0, dtheta0=3.0, dphi0=0.0)}


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
@pytest.mark.parametrize("throw", THROWS)
def test_the_spherical_pendulum_swings_through_the_pole_as_scipy_in_cartesian_coordinates(pendulum, version,
                                                                                          interface, throw):
    start = THROWS[throw]
    grid = np.linspace(0, 3.0, 301)
    ref = cartesian(3.0, *start_cartesian(**start), grid)
    r = fmpy.simulate_fmu(str(pendulum[version]), fmi_type=interface, stop_time=3.0, output_interval=0.01,
                          start_values={**start, "rtol": 1e-10, "atol": 1e-12}, relative_tolerance=1e-10,
                          record_events=False, output=["x", "y", "z", "energy", "chart"])
    got = np.vstack([r["x"], r["y"], r["z"]])
    assert min(abs(ref[2] + L)) < 1e-3 if throw != "around the bottom" else True     # it passes the pole
    assert set(r["chart"]) == {0, 1}                                                 # in both charts
    tol = 1e-7 if interface == "CoSimulation" else 1e-5
    assert np.max(np.abs(got - ref[:3])) < tol
    energy0 = G * start_cartesian(**start)[0][2] + 0.5 * np.sum(start_cartesian(**start)[1] ** 2)
    assert np.max(np.abs(r["energy"] - energy0)) < tol * 10


def test_the_start_is_computed_in_the_chart_the_rule_picks():
    m = runpy.run_path(str(EXAMPLE))["model"]()
    itf = m.interface()
    assert itf.ic_names == ("theta0", "phi0", "dtheta0", "dphi0")
    for theta0, chart in ((2.0, 0), (math.pi, 1), (0.3, 1), (1.0, 0)):
        ic = [theta0, 0.2, 0.7, -0.3]
        k = int(itf.initial_chart(ic, [1.0, L, G]))
        assert k == chart
        x = np.array(itf.init[k](ic, [1.0, L, G])).ravel()
        r, v = start_cartesian(theta0, 0.2, 0.7, -0.3)
        y = np.array(itf.spec.outputs[k](0, x, [], [1.0, L, G])).ravel()
        assert y[4:7] == pytest.approx(r, abs=1e-12)                 # x, y, z after the four angle states


def _option_model():
    m = OdeModel("Decay", "x' = -k x or -k x^3", stop_time=1.0)
    k = m.parameter("k", 2.0, "1/s", "rate", low=0.0)
    m.option("law", ("linear", "cubic"), "linear", "the decay law")
    x = m.state("x", 1.0)
    m.derivative(x, -k * x, variant={"law": "linear"})
    m.derivative(x, -k * x ** 3, variant={"law": "cubic"})
    return m


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_an_option_chooses_the_equations_in_the_fmu(tmp_path, version, interface):
    path = {int(p.name[-5]): p for p in build_fmus(_option_model(), tmp_path, platforms=["native"])}[version]
    for law, exact in (("linear", math.exp(-2.0)), ("cubic", 1 / math.sqrt(1 + 4.0))):
        r = fmpy.simulate_fmu(str(path), fmi_type=interface, stop_time=1.0, output_interval=0.1,
                              start_values={"law": law, "rtol": 1e-10, "atol": 1e-12}, relative_tolerance=1e-10)
        assert r["x"][-1] == pytest.approx(exact, rel=1e-7), law
    md = fmpy.read_model_description(str(path))
    law = next(v for v in md.modelVariables if v.name == "law")
    assert law.type == "String" and law.start == "linear"


def test_mistakes_in_charts_and_options_are_named():
    with pytest.raises(ValueError, match="two or more distinct"):
        OdeModel("One", charts=("a",))
    m = OdeModel("Two", charts=("a", "b"))
    x = m.state("x", 1.0)
    with pytest.raises(ValueError, match="no expression for chart\\(s\\) b"):
        m.derivative(x, {"a": -x})
    with pytest.raises(ValueError, match="unknown chart 'c'"):
        m.derivative(x, {"a": -x, "c": x})
    m.derivative(x, -x)
    with pytest.raises(ValueError, match="2 charts but no chart_rule"):
        m.spec()
    with pytest.raises(ValueError, match="states only"):
        m.chart_rule(m.parameter("k", 1.0) - x, {"a": 1, "b": 0})
        m.chart_change("a", "b", {x: -x})
        m.chart_change("b", "a", {x: -x})
        m.spec()
    m2 = OdeModel("Three", charts=("a", "b", "c"))
    y = m2.state("y", 1.0)
    m2.derivative(y, -y)
    m2.chart_rule(1 - y, lambda k: y)
    m2.chart_change("a", "b", {y: y})
    with pytest.raises(ValueError, match="from chart a to c, but no chart_change"):
        m2.spec()
    o = OdeModel("Opt")
    with pytest.raises(ValueError, match="two or more distinct"):
        o.option("law", ("only",))
    o.option("law", ("a", "b"))
    z = o.state("z", 1.0)
    with pytest.raises(ValueError, match="'c' is no value of option law"):
        o.derivative(z, -z, variant={"law": "c"})
    o.derivative(z, -z, variant={"law": "a"})
    with pytest.raises(ValueError, match="given twice"):
        o.derivative(z, z)
    with pytest.raises(ValueError, match="no derivative for the state z for \\{'law': 'b'\\}"):
        o.spec()
    s = OdeModel("Start")
    q = s.parameter("q", 1.0)
    w = s.state("w", start=2 * q)
    s.derivative(w, -w)
    with pytest.raises(ValueError, match="the start values use symbols .*: w"):
        s.state("v", start=w)
        s.derivative(s.states[-1].symbol, 0)
        s.spec()


def test_an_initial_parameter_is_for_start_values_only():
    m = OdeModel("Launch")
    a = m.initial_parameter("angle0", 0.5, "rad", "launch angle")
    x = m.state("x", start=ca.cos(a), unit="m")
    m.derivative(x, a)
    with pytest.raises(ValueError, match="no state, input, parameter or time of this model: angle0"):
        m.spec()
