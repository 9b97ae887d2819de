"""The FMUs at the edges a co-simulation master and a careless user reach: start times far from
0, starts on or below the floor, tolerances at the ends of their ranges, parameters near the
largest double, underdamped tilts, terminated runs, a step that can never finish, and Model
Exchange importers that handle only state events. References are SciPy (DOP853) on the CasADi
right-hand sides and closed forms, never the project's C solvers."""

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmi_helpers import FMICallException, Opened, expect_error
from oracle import TUMBLING, full_reference

ALL = [("full", 2), ("full", 3), ("effective", 2), ("effective", 3)]


def _cs_landing(path, version, start_time=0.0, step=0.05, stop=3.0, **values):
    """Fly CS from start_time until landed; (t_landing - start_time, outputs at the end)."""
    with Opened(path, version, "cs") as o:
        o.init(start_time=start_time, **values)
        t = start_time
        for _ in range(int(stop / step)):
            o.do_step(t, step)
            t += step
        landed = bool(o.fmu.getBoolean([o.vr["landed"]])[0])
        return o.get("t_landing")[0] - start_time, landed, o.get("x", "z", "time")


# ---- start times -----------------------------------------------------------------------

def _run_isolated(code: str, timeout: float = 120):
    """Run Python code in a fresh process (a hang fails the test instead of blocking the suite)."""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout,
                          cwd=Path(__file__).parent)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


@pytest.mark.slow
@pytest.mark.parametrize("key", ALL)
def test_landing_at_large_start_times_is_where_it_is_at_zero(fmus, key):
    code = f"""
from test_fmu_edges import _cs_landing
for t0 in (0.0, 1e6, 1.7e9):
    dt, landed, end = _cs_landing({str(fmus[key])!r}, {key[1]}, start_time=t0)
    print(repr(t0), repr(dt), landed, repr(end[2]))
"""
    rows = [line.split() for line in _run_isolated(code).splitlines()]
    dts = {float(r[0]): float(r[1]) for r in rows}
    assert all(r[2] == "True" for r in rows)
    for t0, dt in dts.items():
        ulp = math.ulp(t0) if t0 else 0.0
        # the landing comes the same time after the start, to the precision doubles have at t0
        assert abs(dt - dts[0.0]) <= 1e-8 + 64 * ulp, (t0, dt, dts[0.0])
        assert 0.5 < dt < 1.0


def test_model_exchange_at_an_epoch_start_time_lands_after_the_same_flight_time(fmus):
    # FMPy's simulate_fmu cannot run there (its isclose(time, stop_time) holds at once for t ~ 1e9 s),
    # so the Model Exchange loop is SciPy's, stopping at the FMU's state events
    times = {t0: _me_state_events_only(fmus[("full", 2)], 1.5, start_time=t0)[2] - t0 for t0 in (0.0, 1.7e9)}
    assert times[1.7e9] == pytest.approx(times[0.0], abs=1e-8 + 64 * math.ulp(1.7e9))
    assert 0.5 < times[0.0] < 1.0


# ---- lambda of the effective model -------------------------------------------------------

def _linearised_rate(o):
    """-max Re(eig) of the tilt equation linearised about backspin, from the FMU's own derivatives
    by central differences (Model Exchange)."""
    f = o.fmu
    names = [v.name for v in o.md.modelVariables if v.derivative is not None]
    n = len(names)
    dp = __import__("ctypes").POINTER(__import__("ctypes").c_double)
    x0 = np.zeros(n)
    f.getContinuousStates(x0.ctypes.data_as(dp), n)
    i, j = names.index("der(vartheta)"), names.index("der(dvartheta)")
    base = x0.copy()
    base[6], base[7] = -math.pi / 2, 0.0
    J = np.zeros((2, 2))
    for col, k in enumerate((6, 7)):
        rows = []
        for sign in (1, -1):
            x = base.copy()
            x[k] += sign * 1e-6
            f.setContinuousStates(x.ctypes.data_as(dp), n)
            dx = np.zeros(n)
            (f.getDerivatives if o.version == 2 else f.getContinuousStateDerivatives)(dx.ctypes.data_as(dp), n)
            rows.append(dx[[i, j]])
        J[:, col] = (rows[0] - rows[1]) / 2e-6
    f.setContinuousStates(base.ctypes.data_as(dp), n)
    return -max(np.linalg.eigvals(J).real), o.get("lambda")[0]


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("omega0", [49.4, 25.0, 10.0, 3.0])      # overdamped ... strongly underdamped
def test_lambda_is_the_slow_decay_rate_in_every_regime(fmus, version, omega0):
    with Opened(fmus[("effective", version)], version, "me") as o:
        o.init(omega0=omega0, vartheta0=-math.pi / 2)
        o.fmu.enterContinuousTimeMode()
        expected, lam = _linearised_rate(o)
        assert math.isfinite(lam)
        assert lam == pytest.approx(expected, rel=1e-6)


# ---- the floor at the start ----------------------------------------------------------------

@pytest.mark.parametrize("key", ALL)
def test_a_start_below_the_floor_is_an_error_at_initialisation(fmus, key):
    with Opened(fmus[key], key[1], "cs") as o:
        o.set(z0=-0.1)
        o.fmu.setupExperiment() if key[1] == 2 else None
        o.fmu.enterInitializationMode()
        assert expect_error(o.fmu.exitInitializationMode)
        assert "beyond the stop event: floor_indicator = -0.1 < 0 (set floor = false" in o.messages()
    with Opened(fmus[key], key[1], "cs") as o:            # without the floor it flies
        o.init(z0=-0.1, floor=False)
        o.do_step(0.0, 0.1)
        assert o.get("z")[0] < -0.1


@pytest.mark.parametrize("key", ALL)
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_a_start_on_the_floor_moving_down_is_a_landing_at_the_start_time(fmus, key, kind):
    with Opened(fmus[key], key[1], kind) as o:
        o.init(start_time=5.0, z0=0.0, vz0=-0.2)
        assert list(o.fmu.getBoolean([o.vr["landed"]])) == [True]
        assert o.get("t_landing", "z") == [5.0, 0.0]
        if kind == "cs":
            o.do_step(5.0, 0.5)
            assert o.get("z", "time") == [0.0, 5.5]
        else:                                           # at rest: every derivative is zero
            assert o.get("der(z)", "der(x)", "der(vz)") == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("key", ALL)
def test_a_start_on_the_floor_moving_up_flies(fmus, key):
    dt, landed, end = _cs_landing(fmus[key], key[1], z0=0.0, vz0=1.5)
    assert landed and dt > 0.2


def test_start_on_the_floor_with_terminate_on_landing_terminates_at_the_first_step(fmus):
    with Opened(fmus[("full", 2)], 2, "cs") as o:
        o.init(z0=0.0, vz0=0.0, terminate_on_landing=True)
        assert expect_error(o.fmu.doStep, 0.0, 0.1) == 2          # fmi2Discard: terminate
        expect_error(o.fmu.doStep, 0.0, 0.1)
        assert "the simulation has terminated" in o.messages()


# ---- tolerances at the ends of their ranges ------------------------------------------------

@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name, value", [("rtol", 1.0), ("rtol", 1e300), ("rtol", 1e-13), ("rtol", 0.0),
                                         ("atol", 1.0), ("atol", 1e300), ("atol", 1e-16)])
def test_tolerances_outside_their_range_are_errors_naming_the_range(fmus, version, name, value):
    with Opened(fmus[("full", version)], version, "cs") as o:
        with pytest.raises(FMICallException):
            o.set(**{name: value})
        assert f"{name} must be" in o.messages()
        fn = "fmi2SetReal" if version == 2 else "fmi3SetFloat64"
        assert o.messages().startswith(fn)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("tolerance", [1.0, 1e300])
def test_an_importer_tolerance_outside_the_range_is_an_error(fmus, version, tolerance):
    with Opened(fmus[("full", version)], version, "cs") as o:
        f = o.fmu
        if version == 2:
            assert expect_error(f.setupExperiment, tolerance=tolerance)
        else:
            assert expect_error(f.enterInitializationMode, tolerance=tolerance)
        assert "the importer's tolerance for rtol must be <= 0.1" in o.messages()


# atol 0.1 allows each state an error of a tenth of its nominal (0.5 m/s in vx, 5 rad/s in p_psi), rtol 0.1 a
# tenth of its size: the flight still lands, within a metre of the reference after 1.8 m
@pytest.mark.parametrize("rtol, atol, bound", [(1e-12, 1e-15, 1e-9), (1e-12, 0.1, 1.0), (0.1, 1e-15, 0.5),
                                               (0.1, 0.1, 1.0)])
@pytest.mark.slow
@pytest.mark.parametrize("solver", ["auto", "ROW23", "DOPRI54"])
def test_the_ends_of_the_tolerance_ranges_land_near_the_reference(fmus, rtol, atol, bound, solver):
    flight, landing = full_reference({}, 2.0)
    x_ref = float(flight["x"][-1])
    with Opened(fmus[("full", 2)], 2, "cs") as o:
        o.init(rtol=rtol, atol=atol, solver=solver)
        o.do_step(0.0, 2.0)
        assert list(o.fmu.getBoolean([o.vr["landed"]])) == [True]
        x, t_land = o.get("x", "t_landing")
    assert abs(x - x_ref) <= bound and abs(t_land - landing) <= bound, (x - x_ref, t_land - landing)


# ---- what is wrong, said plainly -------------------------------------------------------------

@pytest.mark.parametrize("name, value", [("c_lever", 1e300), ("rho", 1e300)])
def test_parameters_near_the_largest_double_fail_naming_the_fastest_state(fmus, name, value):
    with Opened(fmus[("full", 2)], 2, "cs") as o:
        o.init(**{name: value})
        status = expect_error(o.fmu.doStep, 0.0, 0.1)
        assert status == 3
        text = o.messages()
        assert "check that the parameters are physical" in text or "non-finite" in text, text
        assert "step size underflow at t = 0" not in text


def test_an_astronomically_viscous_disk_flies_as_the_viscous_limit(fmus):
    """eta = 1e300: the laminar damping's rate (~1e300 /s) is out of every explicit method's reach, and
    auto, seeing it at the first step, takes RODAS4 (L-stable, stiffly accurate), which resolves the
    damping's limit: the flight agrees with SciPy's Radau at eta = 1e10, already in that limit."""
    from beermat_fmi.model import FullParameters
    from beermat_fmi.model.scipy_flight import fly_scipy
    ref = fly_scipy(FullParameters().replace(eta=1e10), 0.1, t_eval=np.array([0.0, 0.1]), method="Radau",
                    rtol=1e-10, atol=1e-12).position[-1]
    with Opened(fmus[("full", 2)], 2, "cs") as o:
        o.init(eta=1e300)
        o.do_step(0.0, 0.1)
        position = np.array(o.get("x", "y", "z"))
    assert np.all(np.abs(position - ref) < 1e-5), position - ref


@pytest.mark.parametrize("version", [2, 3])
def test_a_step_after_termination_says_so(fmus, version):
    with Opened(fmus[("full", version)], version, "cs") as o:
        o.init(terminate_on_landing=True)
        t = 0.0
        for _ in range(40):
            try:
                o.do_step(t, 0.05)                      # FMI 3: OK with terminateSimulation
            except FMICallException:                    # FMI 2: fmi2Discard at the landing
                break
            if o.get("t_landing")[0] > 0:
                break
            t += 0.05
        t_landing = o.get("t_landing")[0]
        assert 0 < t_landing < 2
        o.log.clear()
        assert expect_error(o.fmu.doStep, t, 0.05) == 3
        text = o.messages()
        assert "the simulation has terminated (stop event floor_indicator at t = " in text
        assert float(text.rsplit("t = ", 1)[1].split()[0]) == t_landing


@pytest.mark.parametrize("version", [2, 3])
def test_co_simulation_logs_every_chart_change(fmus, version):
    throw = dict(TUMBLING, floor=False)
    with Opened(fmus[("full", version)], version, "cs", loggingOn=True) as o:
        if version == 2:
            o.fmu.setDebugLogging(True, [])
        o.init(**throw)
        charts, t = [], 0.0
        for _ in range(100):
            o.do_step(t, 0.02)
            t += 0.02
            charts.append(o.fmu.getInteger([o.vr["chart"]])[0] if version == 2 else o.fmu.getInt32([o.vr["chart"]])[0])
        changes = [m for _, cat, m in o.log if "chart changed" in m]
        assert all(cat == "logEvents" for _, cat, m in o.log if "chart changed" in m)
    flight, _ = full_reference(throw, 2.0, floor=False)
    assert len(changes) == len(flight.switches) >= 2
    for message, (t_switch, old, new) in zip(changes, flight.switches):
        assert f"from {old} to {new}" in message
        # the solver changes chart after the step that crossed the boundary: within one step of it
        assert t_switch - 1e-9 <= float(message.split("t = ")[1].split()[0]) <= t_switch + 0.02


# ---- a step that cannot finish -------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_a_step_that_needs_too_many_solver_steps_fails_bounded(fmus, version):
    with Opened(fmus[("full", version)], version, "cs") as o:
        o.init(floor=False, rtol=1e-12, atol=1e-15, solver="DOPRI54")
        start = time.perf_counter()
        assert expect_error(o.fmu.doStep, 0.0, 1e5) == 3
        elapsed = time.perf_counter() - start
        steps = (o.fmu.getInteger if version == 2 else o.fmu.getInt32)([o.vr["n_steps"]])[0]
        rejected_and_accepted_limit = 1_000_000
        assert "too many steps (1000000 in one call)" in o.messages()
        # the limit counts attempts: at rtol 1e-12 over 1e5 s of free fall roundoff rejects many of them
        assert 0.5 * rejected_and_accepted_limit <= steps <= rejected_and_accepted_limit
        assert elapsed < 60


# ---- Model Exchange with an importer that handles state events only -------------------------

def _me_state_events_only(path, duration, start_time=0.0, **values):
    """Integrate the FMU's Model Exchange equations with SciPy for `duration` s, handling state events
    (sign changes of the event indicators) and nothing else: no completedIntegratorStep at all.
    Returns (outputs at the end, the number of events, t_landing)."""
    import ctypes
    with Opened(path, 2, "me") as o:
        o.init(start_time=start_time, **values)
        f = o.fmu
        n = len([v for v in o.md.modelVariables if v.derivative is not None])
        ni = o.md.numberOfEventIndicators
        dp = ctypes.POINTER(ctypes.c_double)
        f.enterContinuousTimeMode()

        def states():
            x = np.zeros(n)
            f.getContinuousStates(x.ctypes.data_as(dp), n)
            return x

        def rhs(t, x):
            x = np.ascontiguousarray(x)
            f.setTime(t)
            f.setContinuousStates(x.ctypes.data_as(dp), n)
            dx = np.zeros(n)
            f.getDerivatives(dx.ctypes.data_as(dp), n)
            return dx

        def indicator(i):
            def g(t, x):
                rhs(t, x)
                z = np.zeros(ni)
                f.getEventIndicators(z.ctypes.data_as(dp), ni)
                return z[i]
            g.terminal, g.direction = True, -1
            return g

        t, x, events = start_time, states(), 0
        t_end = start_time + duration
        while t < t_end:
            sol = solve_ivp(rhs, (t, t_end), x, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True,
                            events=[indicator(i) for i in range(ni)])
            t, x = sol.t[-1], sol.y[:, -1]
            if sol.status == 1:                          # step just past the root, as importers do
                t_past = min(t + 1e-12 + 8 * math.ulp(t), t_end)
                x, t = sol.sol(t_past), t_past
            rhs(t, x)
            if sol.status == 1:
                events += 1
                f.enterEventMode()
                f.newDiscreteStates()
                f.enterContinuousTimeMode()
                x = states()
                if events > 1000:
                    raise AssertionError("event chattering")
        return o.get("x", "y", "z", "Dx", "Dy", "Dz"), events, o.get("t_landing")[0]


@pytest.mark.slow
def test_model_exchange_changes_chart_at_state_events_alone(fmus):
    throw = dict(TUMBLING, floor=False)
    got, events, _ = _me_state_events_only(fmus[("full", 2)], 2.0, **throw)
    flight, _ = full_reference(throw, 2.0, floor=False)
    assert events == len(flight.switches) >= 2
    expected = [float(flight[n][-1]) for n in ("x", "y", "z", "Dx", "Dy", "Dz")]
    assert got == pytest.approx(expected, abs=1e-7)


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_model_exchange_terminates_at_the_landing_with_terminate_on_landing(fmus, version):
    """newDiscreteStates/updateDiscreteStates ask the importer to terminate at the landing (SciPy's time)."""
    from fmpy import simulate_fmu
    from oracle import full_reference
    _, landing = full_reference({}, 2.0)
    kept = simulate_fmu(fmus[("full", version)], fmi_type="ModelExchange", stop_time=2.0, relative_tolerance=1e-9,
                        output=["z", "landed"])
    ended = simulate_fmu(fmus[("full", version)], fmi_type="ModelExchange", stop_time=2.0, relative_tolerance=1e-9,
                         start_values={"terminate_on_landing": True}, output=["z", "landed"])
    assert kept["time"][-1] == pytest.approx(2.0) and kept["landed"][-1]
    assert ended["time"][-1] == pytest.approx(landing, abs=1e-5) and abs(ended["z"][-1]) < 1e-6   # at the floor
