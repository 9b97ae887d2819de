"""The embedded solvers and the FMUs against references that share none of their C: the exact
ode23s stability function and local error, and SciPy's DOP853 on the CasADi right-hand side
(random throws with chart changes, wind changed at communication points)."""

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

from fmi_helpers import Opened
from oracle import TUMBLING, effective_reference, full_reference, full_reference_schedule
from solver_problems import dahlquist

pytestmark = pytest.mark.slow      # the slow lane: pytest -m slow (CI runs both lanes)

#: ode23s (Shampine & Reichelt 1997): d = 1/(2 + sqrt 2) = 1 - 1/sqrt 2
D_ODE23S = 1 - 1 / math.sqrt(2)


def r_ode23s(z):
    """The stability function of ode23s's second-order solution, from its coefficients by hand:
    R(z) = (1 + (1 - 2d) z + (d^2 - 2d + 1/2) z^2) / (1 - d z)^2, and d^2 - 2d + 1/2 = 0."""
    d = D_ODE23S
    return (1 + (1 - 2 * d) * z + (d * d - 2 * d + 0.5) * z * z) / (1 - d * z) ** 2


@pytest.mark.parametrize("z", [0.5, -1e-3, -0.1, -1.0, -10.0, -1e3, -1e6])
def test_row23_step_is_the_ode23s_stability_function(z):
    h = 0.01
    y1, _ = dahlquist().one_step([1.0], [z / h], h, method="ROW23")
    assert y1[0] == pytest.approx(r_ode23s(z), rel=1e-10)


def test_row23_is_l_stable():
    h = 0.01
    for z in (-1e8, -1e10, -1e12):
        y1, _ = dahlquist().one_step([1.0], [z / h], h, method="ROW23")
        # R(z) -> (1 - 2d) / (d^2 z) = -4.83 / |z| -> 0; another d (e.g. 1/(2 + sqrt 3)) tends to 0.5
        assert abs(y1[0]) <= 4.9 / abs(z)


@pytest.mark.parametrize("z", [-1e-3, -1e-2, 0.01])
def test_row23_error_estimate_is_its_exact_local_error(z):
    h = 0.01
    y1, err = dahlquist().one_step([1.0], [z / h], h, method="ROW23")
    local = y1[0] - math.exp(z)                       # exact local error of the second-order solution
    assert err[0] / local == pytest.approx(-1.0, abs=5 * abs(z))
    # and it is third order: the local error shrinks 8x when h halves
    y_half, _ = dahlquist().one_step([1.0], [z / h], h / 2, method="ROW23")
    assert (y_half[0] - math.exp(z / 2)) / local == pytest.approx(1 / 8, rel=0.05)


@pytest.mark.parametrize("z", [-0.1, -0.2])
def test_dopri54_step_has_order_five_and_its_estimate_order_five(z):
    h = 0.01
    y1, err = dahlquist().one_step([1.0], [z / h], h, method="DOPRI54")
    y_half, err_half = dahlquist().one_step([1.0], [z / h], h / 2, method="DOPRI54")
    local, local_half = y1[0] - math.exp(z), y_half[0] - math.exp(z / 2)
    assert local_half / local == pytest.approx(1 / 64, rel=0.1)     # local error O(h^6)
    assert err_half[0] / err[0] == pytest.approx(1 / 32, rel=0.1)    # estimate O(h^5) (4th-order embedded)


# ---- the FMUs against SciPy ------------------------------------------------------------------

WIND_SCHEDULE = [(0.2, (0.0, 0.0, 0.0)), (0.2, (1.5, 0.0, 0.0)), (0.2, (0.0, -1.0, 0.3))]


@pytest.mark.parametrize("solver", ["auto", "DOPRI54"])
@pytest.mark.parametrize("rtol", [1e-6, 1e-11])              # the default, and tight
def test_wind_changed_at_communication_points_matches_scipy(fmus, solver, rtol):
    expected = full_reference_schedule({}, WIND_SCHEDULE)
    step = 0.002
    with Opened(fmus[("full", 2)], 2, "cs") as o:
        o.init(floor=False, rtol=rtol, atol=rtol * 1e-3, solver=solver)
        t = 0.0
        for (duration, wind), ref in zip(WIND_SCHEDULE, expected):
            o.set(wind_x=wind[0], wind_y=wind[1], wind_z=wind[2])
            for _ in range(round(duration / step)):
                o.do_step(t, step)
                t += step
            got = o.get("x", "y", "z", "vx", "vy", "vz")
            assert got == pytest.approx([ref[n] for n in ("x", "y", "z", "vx", "vy", "vz")], abs=1e-8)


def _random_throws(n, seed):
    """The tumbling throw (chart changes), then random ones."""
    yield dict(TUMBLING)
    rng = np.random.default_rng(seed)
    for _ in range(n - 1):
        yield dict(z0=rng.uniform(0.8, 1.6), vx0=rng.uniform(1.5, 4.0), vz0=rng.uniform(-0.3, 0.5),
                   theta0=rng.uniform(0.2, math.pi - 0.2), phi0=rng.uniform(0, 2 * math.pi),
                   dtheta0=rng.uniform(-4, 4), dphi0=rng.uniform(-6, 6), dpsi0=rng.uniform(30, 80))


FULL_CHECKED = ("x", "y", "z", "Dx", "Dy", "Dz")


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("solver, rtol, accuracy", [("auto", 1e-10, 1e-7), ("DOPRI54", 1e-10, 1e-7),
                                                    ("ROW23", 1e-10, 1e-6)])
def test_full_model_co_simulation_matches_scipy_at_random_throws(fmus, version, solver, rtol, accuracy):
    t_end, switches = 0.6, 0
    for throw in _random_throws(4, seed=version):
        flight, landing = full_reference(throw, t_end)
        switches += len(flight.switches)
        with Opened(fmus[("full", version)], version, "cs") as o:
            o.init(rtol=rtol, atol=rtol * 1e-2, solver=solver, **throw)
            t = 0.0
            for _ in range(30):                       # 20 ms communication steps
                o.do_step(t, 0.02)
                t += 0.02
            got = o.get(*FULL_CHECKED)
            if landing is not None:
                assert o.get("t_landing")[0] == pytest.approx(landing, abs=accuracy)
        assert got == pytest.approx([float(flight[n][-1]) for n in FULL_CHECKED], abs=accuracy), throw
    assert switches >= 2                              # the throws do change chart


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_full_model_exchange_through_cvode_matches_scipy_at_random_throws(fmus, version):
    t_end, switches = 0.6, 0
    for throw in _random_throws(3, seed=10 + version):
        flight, landing = full_reference(throw, t_end)
        switches += len(flight.switches)
        r = simulate_fmu(fmus[("full", version)], fmi_type="ModelExchange", stop_time=t_end, start_values=throw,
                         relative_tolerance=1e-10, output_interval=0.01, output=list(FULL_CHECKED) + ["t_landing"])
        got = [float(r[n][-1]) for n in FULL_CHECKED]
        assert got == pytest.approx([float(flight[n][-1]) for n in FULL_CHECKED], abs=1e-6), throw
        if landing is not None:
            assert float(r["t_landing"][-1]) == pytest.approx(landing, abs=1e-6)
    assert switches >= 2


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("solver", ["auto", "DOPRI54", "ROW23"])
def test_effective_model_co_simulation_matches_scipy_at_random_throws(fmus, version, solver):
    rng = np.random.default_rng(5)
    for _ in range(3):
        throw = dict(z0=rng.uniform(0.5, 1.5), vx0=rng.uniform(1.5, 4.0), vz0=rng.uniform(-0.3, 0.5),
                     vartheta0=rng.uniform(-math.pi, math.pi), dvartheta0=rng.uniform(-5, 5),
                     omega0=rng.uniform(20, 80))
        landing, x_end = effective_reference(throw, 2.0)
        with Opened(fmus[("effective", version)], version, "cs") as o:
            o.init(rtol=1e-10, atol=1e-12, solver=solver, **throw)
            o.do_step(0.0, 2.0)
            assert o.get("t_landing")[0] == pytest.approx(landing, abs=1e-7)
            assert o.get("x", "y", "z", "vartheta") == pytest.approx([x_end[0], x_end[1], 0.0, x_end[6]], abs=1e-6)


# ---- RODAS4: order, stability, estimate, dense output, against Radau ---------------------------

def _slope(xs, ys):
    return np.polyfit(np.log(xs), np.log(ys), 1)[0]


def test_rodas4_has_order_four_also_for_non_autonomous_problems():
    from solver_problems import limit_cycle, time_dependent
    exact = math.exp(math.sin(4.0))                      # y' = cos(t) y: the df/dt terms matter
    hs = [0.2, 0.1, 0.05, 0.025, 0.0125]
    errs = [abs(time_dependent().integrate([1.0], [], [4.0], method="RODAS4", h_fixed=h).x[-1][0] - exact)
            for h in hs]
    assert _slope(hs, errs) >= 3.8                        # (5 here: this linear problem superconverges)
    r = lambda t: 1 / math.sqrt(1 + 3 * math.exp(-2 * t))    # the limit cycle from r0 = 0.5
    errs = [np.linalg.norm(limit_cycle().integrate([0.5, 0], [], [2.0], method="RODAS4", h_fixed=h).x[-1]
                           - r(2.0) * np.array([math.cos(2.0), math.sin(2.0)])) for h in hs]
    assert _slope(hs, errs) == pytest.approx(4, abs=0.3)


def test_rodas4_is_l_stable_and_its_estimate_third_order():
    for z in (-1e4, -1e8, -1e12):                          # R(z) -> 0: stiffly accurate
        y1, _ = dahlquist().one_step([1.0], [z / 0.01], 0.01, method="RODAS4")
        assert abs(y1[0]) <= 10 / abs(z)
    for z in (-0.5, -2.0, -50.0):                          # |R| < 1 on the negative axis
        y1, _ = dahlquist().one_step([1.0], [z / 0.01], 0.01, method="RODAS4")
        assert abs(y1[0]) < 1
    y1, e1 = dahlquist().one_step([1.0], [-0.2 / 0.01], 0.01, method="RODAS4")
    y2, e2 = dahlquist().one_step([1.0], [-0.2 / 0.01], 0.005, method="RODAS4")
    assert e2[0] / e1[0] == pytest.approx(1 / 16, rel=0.15)                # estimate O(h^4)
    assert (y2[0] - math.exp(-0.1)) / (y1[0] - math.exp(-0.2)) == pytest.approx(1 / 32, rel=0.2)   # O(h^5)


@pytest.mark.parametrize("method", ["RODAS4", "DOPRI54", "ROW23"])
def test_dense_output_between_steps_is_as_accurate_as_the_steps(method):
    """With interpolation, outputs inside steps: their error falls with the tolerance like the solution's."""
    from solver_problems import limit_cycle
    r = lambda t: 1 / np.sqrt(1 + 3 * np.exp(-2 * t))
    t_out = np.linspace(0.013, 5.0, 397)
    exact = np.stack([r(t_out) * np.cos(t_out), r(t_out) * np.sin(t_out)], axis=1)
    rtols = [1e-5, 1e-6, 1e-7, 1e-8]
    errs = [np.abs(limit_cycle().integrate([0.5, 0], [], t_out, method=method, rtol=q, atol=q * 1e-2).x - exact).max()
            for q in rtols]
    assert all(b < a for a, b in zip(errs, errs[1:]))
    assert 0.6 < _slope(rtols, errs) < 1.4


def test_rodas4_matches_radau_on_stiff_problems_with_fewer_steps_than_row23():
    from solver_problems import robertson, van_der_pol
    ref = solve_ivp(lambda t, y: [y[1], 1000 * (1 - y[0] ** 2) * y[1] - y[0]], (0, 3000), [2, 0],
                    method="Radau", rtol=1e-11, atol=1e-11).y[:, -1]
    rodas = van_der_pol().integrate([2, 0], [1000.0], [3000.0], method="RODAS4", rtol=1e-8, atol=1e-8)
    row = van_der_pol().integrate([2, 0], [1000.0], [3000.0], method="ROW23", rtol=1e-8, atol=1e-8)
    assert rodas.x[-1][0] == pytest.approx(ref[0], rel=1e-5)
    assert rodas.stats["steps"] * 3 < row.stats["steps"]
    f = lambda t, y: [-0.04 * y[0] + 1e4 * y[1] * y[2], 0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2,
                      3e7 * y[1] ** 2]
    ref = solve_ivp(f, (0, 40), [1, 0, 0], method="Radau", rtol=1e-11, atol=1e-15).y[:, -1]
    rodas = robertson().integrate([1, 0, 0], [], [40.0], method="RODAS4", rtol=1e-8, atol=1e-13)
    assert rodas.x[-1] == pytest.approx(ref, rel=1e-6, abs=1e-12)


STIFF = dict(c_dyn=2e4)      # the full model's stiff variant: laminar rate ~4e5 /s


def test_auto_takes_rodas4_when_stiff_and_row23_only_when_very_loose():
    """RODAS4 wins by work-precision on the stiff variant from rtol 1e-2 down (docs/solvers.md); ROW23 only
    above; auto starts stiff here (DOPRI54's first step would lie outside its stability region)."""
    from beermat_fmi.fmu_build.shared_lists import SOLVER_METHODS
    from beermat_fmi.runtime.integrate import fly
    from beermat_fmi.model import FullParameters
    rodas, row = SOLVER_METHODS.index("RODAS4"), SOLVER_METHODS.index("ROW23")
    logs = {rtol: fly(FullParameters().replace(**STIFF), 0.3, rtol=rtol, atol=rtol * 1e-3, log_steps=10 ** 5).native
            for rtol in (1e-8, 1e-4, 3e-2)}
    methods = {rtol: set(native.step_method) for rtol, native in logs.items()}
    assert methods[1e-8] == methods[1e-4] == {rodas}
    assert methods[3e-2] == {row}
    assert all(native.step_method[0] != SOLVER_METHODS.index("DOPRI54") for native in logs.values())


@pytest.mark.parametrize("solver", ["auto", "RODAS4"])
def test_stiff_variant_co_simulation_matches_scipy_radau(fmus, solver):
    from beermat_fmi.model import FullParameters, InitialConditions
    from beermat_fmi.model.scipy_flight import fly_scipy
    ref = fly_scipy(FullParameters().replace(**STIFF), 0.5, InitialConditions(), method="Radau", rtol=1e-11, atol=1e-13,
              t_eval=np.array([0.5]))
    with Opened(fmus[("full", 2)], 2, "cs") as o:
        o.init(rtol=1e-9, atol=1e-12, solver=solver, floor=False, **STIFF)
        for k in range(250):
            o.do_step(k * 0.002, 0.002)
        got = o.get("x", "y", "z")
        assert o.fmu.getInteger([o.vr["n_switch"]])[0] >= (1 if solver == "auto" else 0)
    assert got == pytest.approx([float(ref[n][-1]) for n in ("x", "y", "z")], abs=1e-8)


# ---- communication steps that cost (almost) nothing -------------------------------------------

@pytest.mark.parametrize("solver", ["auto", "DOPRI54", "RODAS4", "ROW23"])
@pytest.mark.parametrize("throw", ["paper", "tumbling"])
def test_many_communication_steps_cost_no_more_and_stay_accurate(fmus, solver, throw):
    from beermat_fmi.model import FullParameters, InitialConditions
    from beermat_fmi.model.scipy_flight import fly_scipy
    values = {} if throw == "paper" else dict(TUMBLING)
    n_points, t_end = 250, 0.5
    t_out = np.arange(1, n_points + 1) * (t_end / n_points)
    ref = fly_scipy(FullParameters(), t_end, InitialConditions(**values), t_eval=t_out, **{"method": "DOP853",
                                                                                    "rtol": 1e-12, "atol": 1e-13})
    counts, errors = {}, {}
    for n in (1, n_points):
        h = t_end / n
        with Opened(fmus[("full", 2)], 2, "cs") as o:
            o.init(floor=False, solver=solver, rtol=1e-8, atol=1e-11, **values)
            worst = 0.0
            for k in range(n):
                o.do_step(k * h, h)
                if n == n_points:                          # every communication point against SciPy
                    got = np.array(o.get("x", "y", "z", "Dx", "Dy", "Dz"))
                    want = np.array([ref[c][k] for c in ("x", "y", "z", "Dx", "Dy", "Dz")])
                    worst = max(worst, np.abs(got - want).max())
            counts[n] = o.fmu.getInteger([o.vr["n_rhs"]])[0]
            errors[n] = worst
    assert counts[n_points] <= 1.3 * counts[1]
    assert errors[n_points] < (5e-5 if solver == "ROW23" else 1e-7)     # ROW23: second order


# ---- each laminar form is its own generated function: both match their CasADi model --------------

@pytest.mark.parametrize("laminar", ["invariant", "paper"])
def test_each_laminar_form_matches_scipy_and_its_casadi_model(fmus, laminar):
    import ctypes
    from beermat_fmi.model import FullParameters, full_model
    flight, landing = full_reference({"laminar": laminar}, 2.0)
    with Opened(fmus[("full", 2)], 2, "cs") as o:
        o.init(laminar=laminar, rtol=1e-10, atol=1e-13)
        o.do_step(0.0, 2.0)
        assert o.get("x", "y", "t_landing") == pytest.approx([float(flight["x"][-1]), float(flight["y"][-1]), landing],
                                                             abs=1e-8)
    rng = np.random.default_rng(3)
    with Opened(fmus[("full", 2)], 2, "me") as o:             # derivatives at random states
        o.init(laminar=laminar)
        o.fmu.enterContinuousTimeMode()
        derivatives = [v.name for v in o.md.modelVariables if v.derivative is not None]
        chart = o.fmu.getInteger([o.vr["chart"]])[0]
        for theta in (0.4, 1.1, 2.6):
            x = rng.normal(size=12)
            x[3] = theta
            xs = np.ascontiguousarray(x)
            o.fmu.setContinuousStates(xs.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), 12)
            got = np.array(o.get(*derivatives))
            want = np.array(full_model(int(chart), laminar).rhs(x, [0, 0, 0], FullParameters().vector())).ravel()
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("method", ["RODAS4", "DOPRI54", "ROW23"])
def test_dense_output_inside_steps_keeps_within_the_tolerance(method):
    """The dense output's own error halfway through each step -- its error minus the mean of the global errors
    at the step's two ends -- stays below rtol |x| (x ~ 1 here) on the limit cycle's exact solution: measured
    2e-7 (ROW23), 5e-7 (DOPRI54), 3e-7 (RODAS4) at rtol 1e-6; a dense output of a lower order, e.g. ROW23's
    built from k1 twice, makes 1e-5."""
    from solver_problems import limit_cycle
    rtol = 1e-6
    r = lambda t: 1 / np.sqrt(1 + 3 * np.exp(-2 * t))                       # noqa: E731
    exact = lambda t: np.stack([r(t) * np.cos(t), r(t) * np.sin(t)], axis=1)  # noqa: E731
    fly = lambda t: limit_cycle().integrate([0.5, 0], [], t, method=method, rtol=rtol, atol=1e-8,  # noqa: E731
                                            log_steps=100000)
    ends = fly([5.0])
    steps = np.concatenate([[0.0], ends.step_t])
    middles = 0.5 * (steps[:-1] + steps[1:])
    at_middles, at_ends = fly(middles), fly(steps[1:])
    assert np.array_equal(at_middles.step_t, ends.step_t) and steps.size > 20     # outputs cost no step
    global_error = np.vstack([[0.0, 0.0], at_ends.x - exact(steps[1:])])
    own = at_middles.x - exact(middles) - 0.5 * (global_error[:-1] + global_error[1:])
    assert np.abs(own).max() < rtol, np.abs(own).max()
