"""Test ODEs as CasADi expressions, compiled with the embedded solvers."""

import casadi as ca

from beermat_fmi.fmu_build import OdeModel
from beermat_fmi.runtime.native import native_model


def _sym(n_x, n_p):
    return ca.SX.sym("t"), ca.SX.sym("x", n_x), ca.SX.sym("p", n_p)


def ode_spec(identifier, t, x, p, xdot, event_index=None):
    """The ModelSpec of dx/dt = xdot(t, x, p) written as an OdeModel (outputs: the states; x[event_index]
    falling through 0 stops the motion)."""
    m = OdeModel(identifier)
    states = [m.state(f"x{i}") for i in range(x.numel())]
    params = [m.parameter(f"p{i}", 0.0) for i in range(p.numel())]
    old = ca.vertcat(t, x, p)
    new = ca.vertcat(m.time, *states, *params)
    m.derivative(states, ca.substitute(xdot, old, new))
    if event_index is not None:
        m.event("stop", states[event_index], stop=True)
    return m.spec()


def van_der_pol():
    """y1' = y2, y2' = mu (1 - y1^2) y2 - y1 (MATLAB's vdp form; mu = p)."""
    t, x, p = _sym(2, 1)
    return native_model("test-vanderpol", lambda: ode_spec(
        "vdp", t, x, p, ca.vertcat(x[1], p[0] * (1 - x[0] ** 2) * x[1] - x[0])))


def robertson():
    t, y, p = _sym(3, 0)
    return native_model("test-robertson", lambda: ode_spec("rober", t, y, p, ca.vertcat(
        -0.04 * y[0] + 1e4 * y[1] * y[2],
        0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2,
        3e7 * y[1] ** 2)))


def limit_cycle():
    """r' = r (1 - r^2), angle' = 1: r(t) = 1/sqrt(1 + (1/r0^2 - 1) e^(-2t))."""
    t, x, p = _sym(2, 0)
    q = 1 - x[0] ** 2 - x[1] ** 2
    return native_model("test-limitcycle", lambda: ode_spec(
        "cyc", t, x, p, ca.vertcat(-x[1] + x[0] * q, x[0] + x[1] * q)))


def time_dependent():
    """y' = cos(t) y: y = exp(sin t) (non-autonomous: tests df/dt in ROW23)."""
    t, x, p = _sym(1, 0)
    return native_model("test-expsin-1d", lambda: ode_spec("expsin", t, x, p, ca.cos(t) * x[0]))


def blow_up():
    """y' = y^2, y(0) = 1: y = 1/(1 - t), singular at t = 1."""
    t, x, p = _sym(1, 0)
    return native_model("test-blowup", lambda: ode_spec("blow", t, x, p, x[0] ** 2))


def dahlquist():
    """y' = lambda y (lambda = p): one step of size h multiplies y by the method's R(h lambda)."""
    t, x, p = _sym(1, 1)
    return native_model("test-dahlquist", lambda: ode_spec("dahl", t, x, p, p[0] * x[0]))


def stiff_oscillator():
    """x0' = x1, x1' = -k x0 - c x1 (k, c = p), x2' = x0 (passive: no derivative depends on it); linear:
    x(t) = expm(A t) x(0)."""
    t, x, p = _sym(3, 2)
    return native_model("test-stiff-oscillator", lambda: ode_spec(
        "osc", t, x, p, ca.vertcat(x[1], -p[0] * x[0] - p[1] * x[1], x[0])))


def non_normal():
    """y' = A y with A = [[-1, a], [0, -1]] (a = p): its spectral radius 1 whatever a, its norm about |a|."""
    t, x, p = _sym(2, 1)
    return native_model("test-non-normal", lambda: ode_spec(
        "nonnormal", t, x, p, ca.vertcat(-x[0] + p[0] * x[1], -x[1])))


def square_root():
    """y' = sqrt(y): at y = 0 the derivative is 0 and the Jacobian 1 / (2 sqrt(y)) infinite."""
    t, x, p = _sym(1, 0)
    return native_model("test-sqrt", lambda: ode_spec("sqrty", t, x, p, ca.sqrt(x[0])))


def prothero_robinson():
    """y' = -lambda(t) (y - sin t) + cos t with lambda(t) = p0 exp(-p1 t): y = sin t from y(0) = 0, stiff
    while h lambda(t) is large, then not."""
    t, x, p = _sym(1, 2)
    lam = p[0] * ca.exp(-p[1] * t)
    return native_model("test-prothero-robinson", lambda: ode_spec(
        "prorob", t, x, p, -lam * (x[0] - ca.sin(t)) + ca.cos(t)))


def stiff_rotation():
    """y' = M (y - g) + g' with M = [[0, -mu], [mu, 0]] (mu = p), g = (sin t, cos t): y = g from y(0) = g(0);
    the eigenvalues +-i mu, trace 0."""
    t, x, p = _sym(2, 1)
    g, dg = ca.vertcat(ca.sin(t), ca.cos(t)), ca.vertcat(ca.cos(t), -ca.sin(t))
    d = x - g
    return native_model("test-stiff-rotation", lambda: ode_spec(
        "rotation", t, x, p, ca.vertcat(-p[0] * d[1], p[0] * d[0]) + dg))


def damped_rotation():
    """y' = M (y - g) + g' with M = [[-a, -b], [b, -a]] (a, b = p), g = (sin t, cos t): the eigenvalues
    -a +- i b; y - g = exp(M t) (y(0) - g(0)), a rotation at b rad/s that decays at a 1/s."""
    t, x, p = _sym(2, 2)
    g, dg = ca.vertcat(ca.sin(t), ca.cos(t)), ca.vertcat(ca.cos(t), -ca.sin(t))
    d = x - g
    return native_model("test-damped-rotation", lambda: ode_spec(
        "damprot", t, x, p, ca.vertcat(-p[0] * d[0] - p[1] * d[1], p[1] * d[0] - p[0] * d[1]) + dg))



def nan_below():
    """y' = -y (y = exp(-t) from 1, never below 0), and NaN where y < 0: a stage that overshoots below 0 is
    not finite (as the Rosenbrock methods' once their steps are long: RODAS4's second stage lies at
    y (1 - 1.544 gamma h / (1 + gamma h)), below 0 from h = 7.4)."""
    t, x, p = _sym(1, 0)
    return native_model("test-nan-below", lambda: ode_spec(
        "nanbelow", t, x, p, ca.if_else(x[0] < 0, ca.DM.nan(), -x[0])))
