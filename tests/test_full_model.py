import math

import numpy as np
import pytest

from beermat_fmi.model import FullParameters, InitialConditions, STATE_NAMES, full_model, initial_state
from beermat_fmi.model.charts import state_from_axis
from beermat_fmi.model.paper_reference import paper_rhs

P = FullParameters()


def _state(D, v, omega):
    D = np.asarray(D, float) / np.linalg.norm(D)
    k = int(np.argmin(abs(D)))
    return k, state_from_axis([0, 0, 1.0], v, D, omega, k)


@pytest.mark.parametrize("name, D, v", [
    ("v = 0", [0.3, 0.2, 1.0], [0.0, 0.0, 0.0]),
    ("v parallel D (face-on)", [0.0, 0.0, 1.0], [0.0, 0.0, -3.0]),
    ("v perpendicular D (alpha = 0)", [0.0, 0.0, 1.0], [3.0, 0.0, 0.0]),
    ("v = 0 and no spin", [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
])
def test_rhs_and_jacobian_finite_at_special_flows(name, D, v):
    spin = 0.0 if "no spin" in name else 49.0
    k, x = _state(D, v, spin * np.asarray(D, float) / np.linalg.norm(D))
    m = full_model(k)
    f = np.array(m.rhs(x, [0, 0, 0], P.vector())).ravel()
    J = np.array(m.jac_x(x, [0, 0, 0], P.vector()))
    y = np.array(m.outputs(x, [0, 0, 0], P.vector())).ravel()
    assert np.isfinite(f).all() and np.isfinite(J).all() and np.isfinite(y).all(), name


def test_face_on_flow_has_drag_only():
    k, x = _state([0, 0, 1.0], [0, 0, -3.0], [0, 0, 49.0])
    f = np.array(full_model(k).rhs(x, [0, 0, 0], P.vector())).ravel()
    A = math.pi * P.disk.r ** 2
    c = P.aerodynamics.c_drag0 + P.aerodynamics.c_drag_alpha   # sin(alpha) = 1
    expected = -P.environment.g + 0.5 * P.environment.rho * c * A * 9.0 / P.disk.m
    assert f[8] == pytest.approx(expected, rel=1e-12)
    assert abs(f[6]) < 1e-12 and abs(f[7]) < 1e-12


def test_wind_enters_as_air_relative_velocity():
    k, x = initial_state(InitialConditions(theta0=0.7, phi0=0.3))
    wind = np.array([0.4, -1.0, 0.3])
    m = full_model(k)
    moved = x.copy()
    moved[6:9] -= wind
    f_wind = np.array(m.rhs(x, wind, P.vector())).ravel()
    f_still = np.array(m.rhs(moved, [0, 0, 0], P.vector())).ravel()
    # accelerations equal; only the kinematic dx/dt = v differs
    assert np.allclose(f_wind[6:], f_still[6:], rtol=1e-13, atol=1e-13)
    assert np.allclose(f_wind[6:], paper_rhs(x, wind, P.flat(), k)[6:], rtol=1e-12, atol=1e-12)


def test_jacobian_sparsity_position_and_psi_columns_empty():
    J = full_model("z").jac_x.sparsity_out(0)
    empty = [STATE_NAMES[j] for j in range(12) if not J.get_col().count(j)]
    assert empty == ["x", "y", "z", "psi"]
    assert J.nnz() == 51


def test_outputs_at_the_papers_start():
    k, x = initial_state(InitialConditions())
    y = np.array(full_model(k).outputs(x, [0, 0, 0], P.vector())).ravel()
    assert np.allclose(y[6:9], [0, 0, 1], atol=1e-15)      # D = e_z
    assert y[9] == pytest.approx(49.0)                     # spin
    assert y[10] == pytest.approx(math.atan2(0.05, 2.62))  # alpha: air from above at vz0 > 0
    assert y[11] == pytest.approx(math.pi / 2)             # sidespin


def test_backspin_angle_zero_in_backspin_and_pi_in_topspin():
    for D, spin, want in (([0, -1, 0], 30.0, 0.0), ([0, 1, 0], -30.0, 0.0), ([0, 1, 0], 30.0, math.pi)):
        k, x = _state(D, [3.0, 0, 0], spin * np.asarray(D, float))
        y = np.array(full_model(k).outputs(x, [0, 0, 0], P.vector())).ravel()
        assert y[11] == pytest.approx(want, abs=1e-12)


def test_unknown_chart_and_laminar_form():
    with pytest.raises(ValueError, match="unknown chart 'w'"):
        full_model("w")
    with pytest.raises(ValueError, match="unknown laminar form 'turbulent'; valid: invariant, paper"):
        full_model("z", "turbulent")
