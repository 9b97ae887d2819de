"""The embedded solvers (one C implementation): orders, stiffness, events, failures."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from beermat_fmi.fmu_build.shared_lists import SOLVER_METHODS
from beermat_fmi.runtime.integrate import fly
from beermat_fmi.model import FullParameters, InitialConditions, initial_state
from beermat_fmi.model.scipy_flight import fly_scipy
from beermat_fmi.runtime.native import SolverError, full_native
from solver_problems import (blow_up, damped_rotation, limit_cycle, nan_below, non_normal, prothero_robinson,
                             robertson, square_root, stiff_rotation, time_dependent, van_der_pol)


def _slope(hs, errs):
    return np.polyfit(np.log(hs), np.log(errs), 1)[0]


def _cycle_exact(t, r0=0.5):
    r = 1 / math.sqrt(1 + (1 / r0 ** 2 - 1) * math.exp(-2 * t))
    return np.array([r * math.cos(t), r * math.sin(t)])


@pytest.mark.slow
def test_convergence_order_fixed_step():
    """Global error at t = 4 of y' = cos(t) y (y = exp(sin t)) and of the limit cycle."""
    expsin, cycle = time_dependent(), limit_cycle()
    exact = math.exp(math.sin(4.0))
    for method, order, hs in (("ROW23", 2, [0.04, 0.02, 0.01, 0.005]), ("DOPRI54", 5, [0.1, 0.05, 0.025])):
        errs = [abs(expsin.integrate([1.0], [], [4.0], method=method, h_fixed=h).x[-1][0] - exact) for h in hs]
        assert _slope(hs, errs) == pytest.approx(order, abs=0.2), method
    # the limit cycle: ROW23 order 2; (DOPRI5's small 5th-order error constants make it look like 6 here)
    hs = [0.04, 0.02, 0.01, 0.005]
    errs = [np.linalg.norm(cycle.integrate([0.5, 0], [], [2.0], method="ROW23", h_fixed=h).x[-1]
                           - _cycle_exact(2.0)) for h in hs]
    assert _slope(hs, errs) == pytest.approx(2, abs=0.2)


@pytest.mark.parametrize("method", ["DOPRI54", "ROW23"])
def test_tolerance_proportionality(method):
    lib = limit_cycle()
    rtols = [1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
    errs = [np.linalg.norm(lib.integrate([0.5, 0], [], [5.0], method=method, rtol=r, atol=r * 1e-2).x[-1]
                           - _cycle_exact(5.0)) for r in rtols]
    assert all(b < a for a, b in zip(errs, errs[1:]))
    assert 0.6 < _slope(rtols, errs) < 1.3


@pytest.mark.slow
def test_van_der_pol_stiff():
    lib = van_der_pol()
    ref = solve_ivp(lambda t, y: [y[1], 1000 * (1 - y[0] ** 2) * y[1] - y[0]], (0, 3000), [2, 0],
                    method="Radau", rtol=1e-10, atol=1e-10, dense_output=True)
    runs = {m: lib.integrate([2, 0], [1000.0], [3000.0], method=m, rtol=1e-8, atol=1e-8, log_steps=10 ** 6)
            for m in ("ROW23", "DOPRI54", "auto")}
    assert runs["ROW23"].stats["steps"] * 50 < runs["DOPRI54"].stats["steps"]
    for m, r in runs.items():
        assert r.x[-1][0] == pytest.approx(ref.y[0, -1], rel=1e-4), m
    auto = runs["auto"]
    assert auto.stats["steps"] * 50 < runs["DOPRI54"].stats["steps"]
    # switch points: auto starts stiff (at x = 2 the slow manifold: DOPRI54's first step would lie outside
    # its stability region), leaves the Rosenbrock method for the fast jumps of y1 (where |y2| is large)
    # and returns
    switch_t = auto.step_t[np.nonzero(np.diff(auto.step_method))[0]]
    assert auto.step_method[0] == SOLVER_METHODS.index("RODAS4") and len(switch_t) >= 5
    jumps = [t for t in np.linspace(1, 3000, 300000) if abs(ref.sol(t)[1]) > 10]
    jump_starts = [jumps[0]] + [b for a, b in zip(jumps, jumps[1:]) if b - a > 1]
    to_dopri = switch_t[0::2]
    for tj in jump_starts:       # a DOPRI54 phase starts at each jump (period 1614 s; within 5 s)
        assert np.min(np.abs(to_dopri - tj)) < 5.0
    assert len(to_dopri) == len(jump_starts)


@pytest.mark.slow
def test_robertson_stiff():
    lib = robertson()
    f = lambda t, y: [-0.04 * y[0] + 1e4 * y[1] * y[2], 0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2, 3e7 * y[1] ** 2]
    ref = solve_ivp(f, (0, 40), [1, 0, 0], method="Radau", rtol=1e-10, atol=1e-14).y[:, -1]
    row = lib.integrate([1, 0, 0], [], [40.0], method="ROW23", rtol=1e-7, atol=1e-12)
    dop = lib.integrate([1, 0, 0], [], [40.0], method="DOPRI54", rtol=1e-7, atol=1e-12)
    auto = lib.integrate([1, 0, 0], [], [40.0], method="auto", rtol=1e-7, atol=1e-12)
    assert row.stats["steps"] * 10 < dop.stats["steps"] and auto.stats["nswitch"] >= 1
    for r in (row, dop, auto):
        assert r.x[-1] == pytest.approx(ref, rel=1e-5, abs=1e-11)


def _stiff_beer_mat():
    return FullParameters().replace(c_dyn=2e4)    # laminar damping rate ~ 4e5 /s


def test_stiff_beer_mat_switches_to_row23_and_matches_radau():
    params = _stiff_beer_mat()
    t_eval = np.array([0.0, 0.25, 0.5])
    ref = fly_scipy(params, 0.5, t_eval=t_eval, method="Radau", rtol=1e-10, atol=1e-12)
    runs = {m: fly(params, 0.5, t_eval=t_eval, method=m, rtol=1e-8, atol=1e-10) for m in ("ROW23", "DOPRI54", "auto")}
    loose = {m: fly(params, 0.5, t_eval=t_eval, method=m, rtol=1e-5, atol=1e-8) for m in ("ROW23", "DOPRI54")}
    assert loose["ROW23"].native.stats["steps"] * 10 < loose["DOPRI54"].native.stats["steps"]
    assert runs["auto"].native.stats["nswitch"] >= 1 and runs["auto"].native.stats["steps_row"] > 0
    for m, r in runs.items():
        assert np.abs(r.position - ref.position).max() < 1e-6, m


@pytest.mark.parametrize("method", ["RODAS4", "ROW23"])
def test_a_rejected_first_rosenbrock_step_retries_at_a_tenth(method):
    """The stiff disk's first step (Hairer's estimate, from accuracy alone) lands in its fast transient,
    where the error falls far more slowly than h^(q+1): the retries at a tenth (as RODAS and RADAU5
    do) take one or two rejections where the controller's own factor took four to six; the flight
    still agrees with SciPy's Radau."""
    params = _stiff_beer_mat()
    ref = fly_scipy(params, 0.5, t_eval=np.array([0.0, 0.5]), method="Radau", rtol=1e-10, atol=1e-12)
    for rtol in (1e-4, 10 ** -4.5, 1e-6):
        run = fly(params, 0.5, t_eval=np.array([0.0, 0.5]), method=method, rtol=rtol, atol=rtol * 1e-3)
        assert run.native.stats["rejected"] <= 2, (rtol, run.native.stats)
        assert np.abs(run.position[-1] - ref.position[-1]).max() < 300 * rtol, rtol


@pytest.mark.parametrize("c_dyn, rtol", [(1e3, 10 ** -7.5), (5e3, 1e-9)])
def test_auto_leaves_dopri54_where_stiffness_holds_its_steps_inside_the_boundary(c_dyn, rtol):
    """A moderately stiff disk: the laminar mode, driven by the slow flight, holds DOPRI54's steps at
    h rho(J) = 2.43 (c_dyn = 1e3) and 3.10 (5e3), inside the stability region, at every tolerance, where
    Hairer's test (3.25) never fires. auto must find RODAS4 and take about its work (it took 3.6 and 12
    times its right-hand sides), and both agree with SciPy's DOP853."""
    params = FullParameters().replace(c_dyn=c_dyn)
    ref = fly_scipy(params, 0.5, t_eval=np.array([0.0, 0.5]), rtol=1e-13, atol=1e-15).position[-1]
    runs = {m: fly(params, 0.5, t_eval=np.array([0.0, 0.5]), method=m, rtol=rtol, atol=rtol * 1e-3)
            for m in ("auto", "RODAS4")}
    assert runs["auto"].native.stats["nfev"] < 1.3 * runs["RODAS4"].native.stats["nfev"], runs["auto"].native.stats
    for m, run in runs.items():
        assert np.abs(run.position[-1] - ref).max() < 1e3 * rtol, m


def test_auto_leaves_dopri54_for_a_decaying_oscillation_held_near_the_imaginary_axis():
    """y - g rotating at 1e4 rad/s and decaying at 1e3 /s (eigenvalues at 95.7 degrees, where DOPRI54's
    stability region reaches only |h lambda| = 2.6): once the rotation has decayed, DOPRI54 is held at
    h |lambda| = 2.65, below Hairer's 3.25, and took 20 times RODAS4's right-hand sides. auto must come
    within 1.3 times RODAS4's work, and y keep to the exact solution (expm)."""
    from scipy.linalg import expm
    a, b, y0 = 1e3, 1e4, np.array([0.1, 1.0])
    exact = np.array([math.sin(1.0), math.cos(1.0)]) + expm(np.array([[-a, -b], [b, -a]])) @ (y0 - [0.0, 1.0])
    runs = {m: damped_rotation().integrate(y0, [a, b], [1.0], method=m, rtol=1e-4, atol=1e-7)
            for m in ("auto", "RODAS4")}
    assert runs["auto"].stats["nfev"] < 1.3 * runs["RODAS4"].stats["nfev"], runs["auto"].stats
    for m, run in runs.items():
        assert np.abs(run.x[-1] - exact).max() < 1e-2, m


def test_auto_stays_on_dopri_for_the_papers_throw():
    r = fly(FullParameters(), 1.0, method="auto", floor=True)
    assert r.native.stats["nswitch"] == 0 and r.native.stats["steps_row"] == 0


@pytest.mark.slow
def test_floor_event_time_matches_tight_reference():
    params = FullParameters()
    ref = fly_scipy(params, 2.0, floor=True, rtol=1e-13, atol=1e-15)
    for method in ("DOPRI54", "auto", "ROW23"):
        r = fly(params, 2.0, floor=True, method=method, rtol=1e-11 if method != "ROW23" else 1e-12, atol=1e-13)
        assert abs(r.landing_time - ref.landing_time) < 1e-9, method
        assert abs(r.position[-1, 2]) < 1e-8


@pytest.mark.slow
def test_embedded_solvers_agree_with_dop853_through_chart_switches():
    params, t_eval = FullParameters(), np.linspace(0, 6, 61)
    ref = fly_scipy(params, 6.0, t_eval=t_eval, rtol=1e-12, atol=1e-13)
    for method in ("auto", "DOPRI54"):
        r = fly(params, 6.0, t_eval=t_eval, method=method, rtol=1e-11, atol=1e-13)
        assert set(r.chart) == {0, 2}                      # the switch happened
        assert np.abs(r.position - ref.position).max() < 1e-7
        assert np.abs(r.axis - ref.axis).max() < 1e-8


def test_chart_invariance_on_the_embedded_solver():
    from beermat_fmi.model.charts import state_from_axis
    params, t_eval = FullParameters(), np.linspace(0, 3, 31)
    a = fly(params, 3.0, t_eval=t_eval, rtol=1e-11, atol=1e-13)
    # the same start carried by chart y instead of x
    ic = InitialConditions()
    x_y = state_from_axis([0, 0, ic.z0], [ic.vx0, ic.vy0, ic.vz0], [0, 0, 1.0], [0, 0, ic.dpsi0], 1)
    b = fly(params, 3.0, (1, x_y), t_eval=t_eval, rtol=1e-11, atol=1e-13)
    assert np.abs(a.position - b.position).max() < 1e-8 and np.abs(a.axis - b.axis).max() < 1e-8


def test_targets_are_reached_exactly_and_stats_are_counted():
    r = limit_cycle().integrate([0.5, 0], [], [0.1, 0.3, 0.7], method="DOPRI54")
    assert list(r.t) == [0.1, 0.3, 0.7]
    assert r.stats["nfev"] >= 6 * r.stats["steps"] and r.stats["njev"] == 0
    r = limit_cycle().integrate([0.5, 0], [], [1.0], method="ROW23")
    assert r.stats["njev"] == r.stats["steps"] and r.stats["nlu"] >= r.stats["steps"]


@pytest.mark.slow
def test_blow_up_fails_with_the_time():
    with pytest.raises(SolverError, match=r"(underflow|non-finite).* at t = (0\.99|1\.0)"):
        blow_up().integrate([1.0], [], [2.0], method="DOPRI54")


@pytest.mark.parametrize("kwargs, words", [
    (dict(rtol=0.0), "rtol must be > 0"), (dict(atol=-1.0), "atol must be > 0"),
    (dict(rtol=float("nan")), "rtol must be > 0"), (dict(method="RK4"), "unknown solver 'RK4'"),
])
def test_bad_solver_settings(kwargs, words):
    with pytest.raises((SolverError, ValueError), match=words):
        limit_cycle().integrate([0.5, 0], [], [1.0], **kwargs)


def test_bad_state_and_times():
    lib = full_native()
    p = FullParameters().vector()
    with pytest.raises(SolverError, match="initial state is not finite"):
        lib.integrate([np.nan] + [0.0] * 11, p, [1.0])
    with pytest.raises(ValueError, match="x0 must have 12 entries"):
        lib.integrate([0.0] * 3, p, [1.0])
    with pytest.raises(ValueError, match="ascending"):
        lib.integrate([0.0] * 12, p, [1.0, 0.5])


@pytest.mark.parametrize("method", ["DOPRI54", "ROW23", "RODAS4"])
def test_a_step_whose_stage_is_not_finite_is_retried_shorter(method):
    """y' = -y with NaN below 0: the long steps' stages overshoot below 0 (a non-finite stage), and such
    an attempt must be rejected and retried shorter, never accepted, so that the flight reaches 60 s on
    exp(-t); accepting one ends in "non-finite state"."""
    run = nan_below().integrate([1.0], [], [60.0], method=method, rtol=1e-2, atol=1e-6)
    assert run.stats["rejected"] > 10
    assert 0 <= run.x[-1][0] < 1e-5


@pytest.mark.parametrize("method", ["ROW23", "RODAS4"])
def test_a_non_finite_jacobian_fails_with_the_time(method):
    with pytest.raises(SolverError, match=r"non-finite Jacobian at t = 0 s"):
        square_root().integrate([0.0], [], [1.0], method=method)
    run = square_root().integrate([1.0], [], [1.0], method=method, rtol=1e-8, atol=1e-10)   # away from 0: fine
    assert run.x[-1][0] == pytest.approx(2.25, rel=1e-6)                                    # (1 + t/2)^2


def test_native_library_compiles_warning_free():
    assert full_native().warnings == ""


@pytest.mark.slow
@pytest.mark.parametrize("experiment", ["all_forces", "no_lever", "no_magnus_no_drag0"])
def test_papers_experiments_on_the_embedded_solvers_agree_with_dop853(experiment):
    from beermat_fmi.model.experiments import EXPERIMENTS, run_experiment
    ref = run_experiment(experiment, rtol=1e-12, atol=1e-13)
    params = FullParameters().replace(**EXPERIMENTS[experiment])
    r = fly(params, 6.0, t_eval=ref.flight.t, method="auto", rtol=1e-11, atol=1e-13)
    assert np.abs(r.position - ref.flight.position).max() < 1e-6
    assert np.abs(r.axis - ref.flight.axis).max() < 1e-7
    assert np.degrees(r["backspin_angle"][-1]) == pytest.approx(ref.backspin_deg[-1], abs=1e-4)


def test_the_benchmark_floor_records_the_flight_it_times():
    """flight_floor (benchmarks/bench_overhead.py) records the flight bm_time_flight flies: its recording
    problem leaves the steps as they are (the same statistics as a separate plain flight), it records every
    rhs and Jacobian evaluation the statistics count, and gives each a positive cost (no Jacobian: none)."""
    lib = full_native()
    chart, x0 = initial_state(InitialConditions())
    for params, method in ((FullParameters(), "DOPRI54"), (FullParameters().replace(c_dyn=2e4), "RODAS4")):
        _, _, stats = lib.time_flight(x0, params.vector(), 0.5, chart=chart, method=method, rtol=1e-5,
                                      atol=1e-8, repeats=1)
        times, floor_stats = lib.flight_floor(x0, params.vector(), 0.5, chart=chart, method=method, rtol=1e-5,
                                              atol=1e-8, repeats=2, min_time=0.01)
        assert floor_stats == stats
        assert times["points"] == (stats["nfev"], stats["njev"])
        assert times["flight"] > 0 and times["rhs"] > 0
        assert (times["jac"] > 0 and times["lu"] >= 0) if stats["njev"] else times["jac"] == times["lu"] == 0


def test_auto_starts_stiff_by_the_spectral_radius_not_by_a_norm():
    """y' = A y, A = [[-1, a], [0, -1]]: at auto's first step h rho(A) is far inside DOPRI54's stability
    region while h ||A|| is far outside; auto starts (and stays) with DOPRI54 (a norm bound may only
    shorten the spectral radius's test where it decides it the same way)."""
    a = 1e3
    run = non_normal().integrate([1.0, 0.0], [a], [2.0], method="auto", rtol=1e-6, atol=1e-9, log_steps=10 ** 4)
    A = np.array([[-1.0, a], [0.0, -1.0]])
    h0 = run.step_h[0]
    assert h0 * max(abs(np.linalg.eigvals(A))) < 0.1 and h0 * np.linalg.norm(A, 2) > 10 * 3.25
    assert run.step_method[0] == SOLVER_METHODS.index("DOPRI54") and run.stats["nswitch"] == 0
    np.testing.assert_allclose(run.x[-1], [math.exp(-2.0), 0.0], rtol=1e-5)


def test_auto_goes_back_to_dopri54_once_h_rho_stays_below_one():
    """Prothero-Robinson with a stiffness that fades, lambda(t) = 1e5 exp(-3 t) (rho(J) = lambda exactly):
    auto starts with RODAS4 and returns to DOPRI54 within 40 Rosenbrock steps (3 checks 10 steps apart,
    and the steps up to the next check) of h lambda falling below 1; y keeps to sin t."""
    decay = 3.0
    run = prothero_robinson().integrate([0.0], [1e5, decay], [6.0], method="auto", rtol=1e-7, atol=1e-10,
                                        log_steps=10 ** 5)
    dopri = SOLVER_METHODS.index("DOPRI54")
    assert run.step_method[0] != dopri and run.step_method[-1] == dopri and run.stats["nswitch"] == 2
    back = int(np.argmax(run.step_method == dopri))
    h_lambda = run.step_h[:back] * 1e5 * np.exp(-decay * run.step_t[:back])
    assert 0 < np.sum(h_lambda < 1.0) <= 40
    assert abs(run.x[-1][0] - math.sin(6.0)) < 1e-6


@pytest.mark.parametrize("mu", [1e8, 1e160, 1e300])
def test_the_spectral_radius_is_found_also_where_its_squares_overflow(mu):
    """A stiff rotation (eigenvalues +-i mu, trace 0: neither bound decides) starting on its slow solution:
    auto's first step h0 lies far outside DOPRI54's stability region, so it starts with RODAS4, also
    where mu^2 overflows a double."""
    run = stiff_rotation().integrate([0.0, 1.0], [mu], [1.0], method="auto", rtol=1e-6, atol=1e-9, log_steps=10)
    assert run.step_h[0] * mu > 10 * 3.25
    assert run.step_method[0] == SOLVER_METHODS.index("RODAS4") and np.all(np.isfinite(run.x))
