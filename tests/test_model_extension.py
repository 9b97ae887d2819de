"""The full model's optional spin_torque extension (off by default; `calibrate --extension spin_torque`)."""

import casadi as ca
import numpy as np
import pytest

from beermat_fmi.model import FullParameters, InitialConditions
from beermat_fmi.model.full import EXTENSIONS, PARAMETER_NAMES, full_model
from beermat_fmi.runtime.integrate import fly
from beermat_fmi.runtime.native import full_native


def spin_torque(x, p, c_rot, chart):
    """-c_rot rho r A^2 spin^2 sin(alpha) (u x D)/|u| in numpy, from the state's D and spin (no wind)."""
    _, _, omega, D, spin = (np.array(v, float).ravel() for v in full_model(chart).invariants(x, p))
    P = dict(zip(PARAMETER_NAMES, p))
    A = np.pi * P["r"] ** 2
    u = np.asarray(x[6:9], float)
    speed = np.linalg.norm(u)
    return -c_rot * P["rho"] * P["r"] * A ** 2 * spin[0] ** 2 * (u @ D / speed) * np.cross(u, D) / speed


@pytest.mark.parametrize("chart", [0, 1, 2])
def test_the_extension_adds_its_torque_to_the_angular_momentums_rate(chart):
    """dL/dt = dL/dx . f: the extended model's minus the shipped model's equals the torque computed here, at
    a tilted, wobbling, descending state in each chart (the torque, its direction and how it enters the
    generalised forces)."""
    p = list(FullParameters().vector())
    x = np.array([0.1, -0.2, 0.9, 0.7, 1.1 + 0.5 * chart, 0.3, 6.0, 0.8, -1.2, 1.5, -2.0, 60.0])
    xs = ca.SX.sym("x", 12)
    L = full_model(chart).invariants(xs, p)[1]
    dL_dx = ca.Function("dL", [xs], [ca.jacobian(L, xs)])(x).full()
    c_rot = 0.4
    plain, extended = full_native(), full_native(extension="spin_torque")
    f0 = plain.rhs(x, p, chart=chart)
    f1 = extended.rhs(x, p + [c_rot], chart=chart)
    torque = spin_torque(x, p, c_rot, chart)
    assert np.linalg.norm(torque) > 1e-6
    assert dL_dx @ (f1 - f0) == pytest.approx(torque, rel=1e-9, abs=1e-12 * np.linalg.norm(torque))
    assert np.array_equal(extended.rhs(x, p + [0.0], chart=chart), f0)       # off: the shipped model


def test_off_by_default_it_flies_the_shipped_model_bit_for_bit():
    params = FullParameters()
    initial = InitialConditions(vx0=5.0, dpsi0=60.0)
    plain = fly(params, 0.5, initial, rtol=1e-9)
    off = fly(params, 0.5, initial, rtol=1e-9, extension="spin_torque")
    on = fly(params, 0.5, initial, rtol=1e-9, extension="spin_torque", extra={"c_rot": 0.3})
    assert np.array_equal(np.asarray(plain["y"]), np.asarray(off["y"]))
    assert np.max(np.abs(np.asarray(on["y"]) - np.asarray(plain["y"]))) > 1e-3


def test_bad_extension_requests_are_named():
    with pytest.raises(ValueError, match="unknown model extension 'wings'; known: spin_torque"):
        fly(FullParameters(), 0.1, extension="wings")
    with pytest.raises(ValueError, match="c_lift: not parameters of the extension spin_torque"):
        fly(FullParameters(), 0.1, extension="spin_torque", extra={"c_lift": 1.0})
    with pytest.raises(ValueError, match="c_rot: parameters of an extension, but no extension given"):
        fly(FullParameters(), 0.1, extra={"c_rot": 1.0})
    assert list(EXTENSIONS) == ["spin_torque"]
