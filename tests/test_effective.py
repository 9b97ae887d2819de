import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from beermat_fmi.model import Disk, EffectiveConstants, EffectiveParameters, Environment
from beermat_fmi.model import effective as eff


def test_lambda_exact_vs_approx_and_the_papers_form():
    prm = EffectiveParameters(omega0=49.4)
    lam = eff.decay_rate(prm, 2.6)
    c = prm.constants
    m, r, rho = Disk().m, Disk().r, Environment().rho
    approx = eff.decay_rate_approx(c.lambda0, c.lambda1, m, r, rho, 2.6, 49.4)
    # paper: rho r / m (lambda1 v^2/w^2 + lambda0 A) with the paper's lambda0 = 12.4, lambda1 = 10.7
    by_hand = rho * r / m * (10.7 * (2.6 / 49.4) ** 2 + 12.4 * math.pi * r ** 2)
    assert approx == pytest.approx(by_hand, rel=1e-12)
    assert lam == pytest.approx(approx, rel=0.05) and lam > approx   # sqrt(1-x) < 1 - x/2
    assert eff.stable_time(lam) == pytest.approx(math.log(2) / lam)


def test_underdamped_flight_is_reported():
    prm = EffectiveParameters(omega0=5.0)
    assert not eff.is_stable(prm, 10.0)
    with pytest.raises(ValueError, match="not overdamped"):
        eff.decay_rate(prm, 10.0)


def test_c2_of_the_harmonic_tilt_by_quadrature():
    lam = 1.7
    integral, _ = quad(lambda t: math.sin(-math.pi / 2 + math.pi / 2 * math.exp(-lam * t))
                       * math.cos(-math.pi / 2 + math.pi / 2 * math.exp(-lam * t)), 0, 60 / lam, limit=400)
    # y-dot(inf) = g eps * integral = -c2 g eps tau
    assert -integral / (math.log(2) / lam) == pytest.approx(eff.C2_HARMONIC, rel=1e-9)


def test_closed_forms_have_the_papers_asymptotes():
    t = np.array([0.0, 0.01, 5.0])
    y = eff.y_closed_form(t, tau=0.4, t_i=0.02, c2eps=0.3)
    assert abs(y[1]) < 1e-6
    assert y[2] == pytest.approx(-0.3 * 9.81 * 0.4 * (5.0 - 0.4), rel=1e-12)
    assert eff.x_closed_form(np.array([1e-6, 50.0]), 2.6, 0.8) == pytest.approx([2.6e-6, 2.6 * 0.8], rel=1e-5)
    h, e, tz, cr, tau, ti = 0.98, 0.3, 0.05, 2.0, 0.5, 0.03
    z_small = eff.z_closed_form(1e-3, h, e, tz, cr, tau, ti)
    assert (h - z_small) / (0.5 * 9.81 * (1 - e) * 1e-6) == pytest.approx(1.0, rel=0.02)   # free fall
    t_late = 20.0
    z_late = eff.z_closed_form(t_late, h, e, tz, cr, tau, ti)
    assert z_late == pytest.approx(h - 9.81 * cr * tz * (t_late - (tau - (1 - e) / cr * (tau - tz))), rel=1e-9)


def test_effective_ode_relaxes_to_backspin_at_rate_lambda():
    rhs, jac, out = eff.effective_model()
    prm = EffectiveParameters(omega0=49.4, constants=EffectiveConstants(c_damp_x=0.0, eps=0.0))
    p = prm.vector()
    x0 = [0, 0, 0.98, 2.6, 0, 0, -math.pi / 2 + 1e-3, 0]

    # with g = 0 and no damping the speed is constant: the decay rate is lambda exactly
    p[PN.index("g")] = 0.0
    sol = solve_ivp(lambda _t, y: np.array(rhs(y, p)).ravel(), (0, 3.0), x0, rtol=1e-11, atol=1e-14,
                    method="DOP853", dense_output=True)
    dev = [sol.sol(t)[6] + math.pi / 2 for t in (2.0, 3.0)]
    rate = math.log(dev[0] / dev[1])
    assert rate == pytest.approx(eff.decay_rate(prm, 2.6), rel=1e-6)
    assert float(out(sol.y[:, -1], p)[7]) == pytest.approx(eff.decay_rate(prm, 2.6), rel=1e-12)
    J = np.array(jac(x0, p))
    h = 1e-7
    fd = (np.array(rhs(np.add(x0, [0] * 6 + [h, 0]), p)) - np.array(rhs(np.add(x0, [0] * 6 + [-h, 0]), p))) / (2 * h)
    assert J[:, 6] == pytest.approx(fd.ravel(), rel=1e-6, abs=1e-9)


PN = eff.PARAMETER_NAMES
