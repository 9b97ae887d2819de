import math

import numpy as np
import pytest

from beermat_fmi.model import (SWITCH_THRESHOLD, FullParameters, InitialConditions, best_chart,
                               change_chart, full_model, initial_state, select_chart)
from beermat_fmi.model.charts import paper_chart_change
from beermat_fmi.model.checks import random_states


def test_selection_keeps_chart_inside_band_and_leaves_it_outside():
    D = np.array([0.79, 0.6, math.sqrt(1 - 0.79 ** 2 - 0.36)])
    assert select_chart(D, "x") == 0                    # |D_x| = 0.79 < 0.8: stay
    D = np.array([SWITCH_THRESHOLD, 0.6, 0.0])          # on the boundary: the indicator 0.8 - |D_x| is 0.0
    assert select_chart(D, "x") == best_chart(D) == 2    # as at a located state event: leave
    D = np.array([0.81, 0.55, math.sqrt(1 - 0.81 ** 2 - 0.55 ** 2)])
    assert select_chart(D, "x") == best_chart(D) == 2
    with pytest.raises(ValueError, match="threshold must lie in"):
        select_chart(D, 0, threshold=0.5)


def test_no_chattering_between_equal_components():
    D = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)        # |D_x| = |D_y|
    k = select_chart(D, 2)
    assert all(select_chart(D, k) == k for _ in range(5))
    # wobbling around the tie keeps the chart: the band is 1/sqrt(3) .. 0.8
    for eps in (1e-9, -1e-9, 1e-3, -1e-3):
        Dw = np.array([1 + eps, 1 - eps, 0.0])
        assert select_chart(Dw / np.linalg.norm(Dw), k) == k


def test_new_chart_is_well_inside_the_band():
    rng = np.random.default_rng(0)
    for _ in range(1000):
        D = rng.normal(size=3)
        D /= np.linalg.norm(D)
        assert abs(D[best_chart(D)]) <= 1 / math.sqrt(3) + 1e-15 < SWITCH_THRESHOLD


def test_paper_algorithm_matches_change_for_one_hand_worked_case():
    # z chart, theta = pi/2, phi = 0: D = e_x. To the y chart (odd permutation (3, 2, 1)).
    th_f, ph_f, dth_f, dph_f, dps_f = paper_chart_change(2, 1, math.pi / 2, 0.0, 1.0, 2.0, 3.0)
    assert th_f == pytest.approx(math.pi / 2)            # D_y = 0
    assert ph_f == pytest.approx(math.pi / 2)            # atan2(D_x, D_z) = atan2(1, 0)
    # Ddot = dth D_theta + dph sin(th) D_phi = (0, 2, -1); in the y chart
    # D_theta = (cos th sin ph, -sin th, cos ph cos th) = (0, -1, 0): dth_f = -2
    assert dth_f == pytest.approx(-2.0)
    assert dph_f == pytest.approx(1.0)                    # D_phi = (cos ph, 0, -sin ph) = (0, 0, -1)
    x = np.array([0, 0, 0, math.pi / 2, 0.0, 0, 0, 0, 0, 1.0, 2.0, 3.0])
    y = change_chart(x, "z", "y")
    assert y[[3, 4, 9, 10, 11]] == pytest.approx([th_f, ph_f, dth_f, dph_f, dps_f])


def test_change_is_identity_within_a_chart_and_preserves_outputs():
    p = FullParameters().vector()
    x = random_states(1, seed=5, theta_margin=0.6)[:, 0]
    assert np.array_equal(change_chart(x, 1, 1), x)
    for f in (0, 2):
        y = change_chart(x, 1, f)
        a = np.array(full_model(1).outputs(x, [0, 0, 0], p)).ravel()
        b = np.array(full_model(f).outputs(y, [0, 0, 0], p)).ravel()
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12)


def test_initial_state_at_the_z_pole_uses_a_regular_chart():
    k, x = initial_state(InitialConditions())        # theta0 = 0
    assert k in (0, 1) and math.sin(x[3]) == pytest.approx(1.0)
    assert x[11] == pytest.approx(49.0) and x[9] == 0 and x[10] == pytest.approx(0.0, abs=1e-12)
    k, x = initial_state(InitialConditions(theta0=1.0, phi0=0.5, dtheta0=2.0, dphi0=-1.0), chart="z")
    assert k == 2 and x[[3, 4, 9, 10, 11]] == pytest.approx([1.0, 0.5, 2.0, -1.0, 49.0])


def _axis_and_omega_numpy(theta, phi, dtheta, dphi, dpsi):
    """The z chart's D and omega = dtheta D_phi + dphi e_z + dpsi D, typed in NumPy."""
    D = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])
    D_phi = np.array([-math.sin(phi), math.cos(phi), 0.0])
    return D, dtheta * D_phi + dphi * np.array([0.0, 0.0, 1.0]) + dpsi * D


@pytest.mark.parametrize("D", [(0, 0, 1), (0, 0, -1), (3e-10, 0, 1), (0.6, 0, 0.8), (0, 0.3, -math.sqrt(0.91)),
                               (1, 0, 0), (-0.48, 0.6, 0.64)])
def test_z_chart_initial_conditions_represent_any_axis_and_rate(D):
    from beermat_fmi.model.charts import z_chart_initial_conditions
    D = np.asarray(D, float) / np.linalg.norm(D)
    rng = np.random.default_rng(int(1000 * (D[0] + 2 * D[1] + 3 * D[2])) % 2 ** 32)
    for omega in [rng.normal(size=3) * 20 for _ in range(5)] + [np.zeros(3), 50 * D]:
        ic = z_chart_initial_conditions(D, omega)
        assert all(math.isfinite(v) for v in ic.values())
        D_back, omega_back = _axis_and_omega_numpy(*(ic[n] for n in ("theta0", "phi0", "dtheta0", "dphi0", "dpsi0")))
        assert np.allclose(D_back, D, atol=1e-9)
        assert np.allclose(omega_back, omega, atol=1e-9 * (1 + np.linalg.norm(omega)))   # D within 1e-9 of a pole
    with pytest.raises(ValueError, match="unit vector"):
        z_chart_initial_conditions(2 * D, np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        z_chart_initial_conditions(D, [np.nan, 0, 0])
