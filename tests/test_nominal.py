"""A state's nominal scales the embedded solvers' error test (absolute tolerance atol * nominal, as FMPy's
CVode in Model Exchange): checked by the solver's unit invariance (the same model with a state in units 1024
times smaller and nominal 1024 takes the same steps) and by two Van der Pol builds that differ
only in v's nominal."""

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from scipy.integrate import solve_ivp

SCALE = 1024.0          # a power of two: the scaled model's arithmetic is the unscaled one's, exactly
MU, X0, T_END = 5.0, 2.0, 3.0


def van_der_pol(identifier, v_scale=1.0, v_nominal=None):
    """x'' = mu (1 - x^2) x' - x with the state w = v_scale * x' (nominal v_nominal)."""
    from beermat_fmi.fmu_build import OdeModel
    m = OdeModel(identifier, "Van der Pol oscillator", stop_time=T_END)
    mu = m.parameter("mu", MU, low=0.0, description="nonlinear damping")
    x = m.state("x", start=X0, description="position")
    w = m.state("w", start=0.0, description="scaled velocity", nominal=v_nominal)
    v = w / v_scale
    m.derivative(x, v)
    m.derivative(w, v_scale * (mu * (1 - x**2) * v - x))
    return m


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    from beermat_fmi.fmu_build import build_fmu
    out = tmp_path_factory.mktemp("nominal")
    models = {"plain": van_der_pol("VdpPlain"), "scaled": van_der_pol("VdpScaled", SCALE, SCALE),
              "scaled_no_nominal": van_der_pol("VdpScaledBare", SCALE),
              "nominal_1": van_der_pol("VdpNominal1", v_nominal=1.0),
              "nominal_1000": van_der_pol("VdpNominal1000", v_nominal=1000.0)}
    return {k: build_fmu(m, 3, out, platforms=["native"]) for k, m in models.items()}


def fly(path, method, rtol=1e-6, atol=1e-7):
    r = simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=T_END, output_interval=0.01,
                     start_values={"rtol": rtol, "atol": atol, "solver": method}, output=["x", "w", "n_steps", "n_rhs"])
    return r["x"], r["w"], int(r["n_steps"][-1]), int(r["n_rhs"][-1])


@pytest.mark.parametrize("method", ["DOPRI54", "RODAS4", "auto"])
def test_a_state_in_other_units_with_its_nominal_takes_the_same_steps(builds, method):
    x, v, steps, n_rhs = fly(builds["plain"], method)
    xs, ws, steps_s, n_rhs_s = fly(builds["scaled"], method)
    assert (steps_s, n_rhs_s) == (steps, n_rhs)
    # DOPRI54 bit for bit; a Rosenbrock method's pivoting sees the rescaled Jacobian: to rounding
    np.testing.assert_allclose(xs, x, rtol=1e-12, atol=0)
    np.testing.assert_allclose(ws / SCALE, v, rtol=1e-12, atol=1e-15)
    _, _, steps_bare, _ = fly(builds["scaled_no_nominal"], method)    # the nominal is what makes it so
    assert steps_bare != steps


def test_van_der_pol_with_v_nominal_1_and_1000_takes_different_steps(builds):
    ref = solve_ivp(lambda _, y: [y[1], MU * (1 - y[0] ** 2) * y[1] - y[0]], (0, T_END), [X0, 0.0],
                    method="DOP853", rtol=1e-12, atol=1e-12, t_eval=np.arange(0, T_END + 1e-9, 0.01)).y
    x1, v1, steps1, _ = fly(builds["nominal_1"], "DOPRI54", atol=1e-6)
    x1000, v1000, steps1000, _ = fly(builds["nominal_1000"], "DOPRI54", atol=1e-6)
    assert steps1000 < steps1                      # v's error is weighed 1000 times less
    error1, error1000 = np.max(np.abs(v1 - ref[1])), np.max(np.abs(v1000 - ref[1]))
    assert error1 < 1e-5 < error1000 < 1e-2        # and its error grows accordingly, within atol * nominal
    assert np.max(np.abs(x1 - ref[0])) < 1e-5


def test_model_exchange_reports_the_same_nominals(builds):
    """FMPy's CVode scales its absolute tolerance by the nominals the FMU reports."""
    import ctypes
    import shutil
    from fmpy import extract, instantiate_fmu
    path = builds["nominal_1000"]
    md = read_model_description(str(path))
    assert [v.nominal for v in md.modelVariables if v.name in ("x", "w")] == [None, "1000.0"]   # FMPy keeps the text
    unzipdir = extract(str(path))
    try:
        fmu = instantiate_fmu(unzipdir, md, "ModelExchange")
        try:
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            nominals = (ctypes.c_double * 2)()
            assert fmu.getNominalsOfContinuousStates(nominals, 2) == 0 and list(nominals) == [1.0, 1000.0]
        finally:
            fmu.freeInstance()
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
