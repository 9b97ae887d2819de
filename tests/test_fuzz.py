"""Call-sequence fuzzing of the FMUs (Hypothesis): random legal and illegal FMI calls with wild values.

CI runs a bounded number of examples; a longer run:
    BEERMAT_FUZZ_EXAMPLES=2000 pytest tests/test_fuzz.py
"""

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from beermat_fmi.integrate import fly
from beermat_fmi.model import FullParameters
from beermat_fmi.native import full_native
from fmi_helpers import FMICallException, Opened

EXAMPLES = int(os.environ.get("BEERMAT_FUZZ_EXAMPLES", "40"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
WILD = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, -1.0, 1e-300, 0.5, 3.0]))
ACTION = st.one_of(
    st.tuples(st.just("set_real"), st.integers(-2, 90), WILD),
    st.tuples(st.just("get_real"), st.integers(-2, 90)),
    st.tuples(st.just("set_string"), st.integers(-2, 90), st.sampled_from(["auto", "ROW23", "DOPRI54", "", "x"])),
    st.tuples(st.just("set_bool"), st.integers(-2, 90), st.booleans()),
    st.tuples(st.just("do_step"), WILD, st.one_of(WILD, st.floats(1e-4, 0.3))),
    st.tuples(st.just("set_time"), WILD),
    st.tuples(st.just("set_states"), WILD),
    st.sampled_from([("enter_init",), ("exit_init",), ("derivatives",), ("indicators",), ("completed",),
                     ("enter_event",), ("enter_cont",), ("update",), ("reset",), ("terminate",),
                     ("get_state",), ("set_state",), ("serialize",)]),
)
LEGAL_STATUSES = {0, 1, 2, 3}


def _act(o, action, saved):
    f, v, name = o.fmu, o.version, action[0]
    n_vars = len(o.md.modelVariables)
    if name in ("set_real", "get_real", "set_string", "set_bool"):
        vr = action[1] % (n_vars + 3) if action[1] >= 0 else 10 ** 6
        if name == "set_real":
            (f.setReal if v == 2 else f.setFloat64)([vr], [action[2]])
        elif name == "get_real":
            (f.getReal if v == 2 else f.getFloat64)([vr])
        elif name == "set_string":
            f.setString([vr], [action[2]])
        else:
            f.setBoolean([vr], [action[2]])
    elif name == "do_step" and o.kind == "cs":
        f.doStep(action[1], action[2])
    elif name == "set_time" and o.kind == "me":
        f.setTime(action[1])
    elif name == "set_states" and o.kind == "me":
        x = np.full(o.nx, action[1])
        f.setContinuousStates(x.ctypes.data_as(o.dp), o.nx)
    elif name == "derivatives" and o.kind == "me":
        dx = np.empty(o.nx)
        (f.getDerivatives if v == 2 else f.getContinuousStateDerivatives)(dx.ctypes.data_as(o.dp), o.nx)
    elif name == "indicators" and o.kind == "me":
        g = np.empty(1)
        f.getEventIndicators(g.ctypes.data_as(o.dp), 1)
    elif name == "completed" and o.kind == "me":
        f.completedIntegratorStep()
    elif name == "enter_event" and o.kind == "me":
        f.enterEventMode()
    elif name == "enter_cont" and o.kind == "me":
        f.enterContinuousTimeMode()
    elif name == "update" and o.kind == "me":
        f.newDiscreteStates() if v == 2 else f.updateDiscreteStates()
    elif name == "enter_init":
        if v == 2:
            f.setupExperiment()
        f.enterInitializationMode()
    elif name == "exit_init":
        f.exitInitializationMode()
    elif name == "reset":
        f.reset()
    elif name == "terminate":
        f.terminate()
    elif name == "get_state":
        saved.append(f.getFMUstate() if v == 2 else f.getFMUState())
    elif name == "set_state" and saved:
        (f.setFMUstate if v == 2 else f.setFMUState)(saved[-1])
    elif name == "serialize" and saved:
        (f.serializeFMUstate if v == 2 else f.serializeFMUState)(saved[-1])


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_random_call_sequences_never_crash(fmus, version, kind):
    import ctypes
    path = fmus[("full", version)]

    @SETTINGS
    @given(st.lists(ACTION, max_size=25))
    def run(actions):
        o = Opened(path, version, kind)
        o.nx, o.dp = 12, ctypes.POINTER(ctypes.c_double)
        saved = []
        for action in actions:
            before = len(o.log)
            try:
                _act(o, action, saved)
            except FMICallException as err:
                assert err.status in LEGAL_STATUSES, (action, err.status)
                if err.status == 3:       # every error says why
                    assert len(o.log) > before and o.log[-1][2], action
        for s in saved:
            (o.fmu.freeFMUstate if version == 2 else o.fmu.freeFMUState)(s)
        o.free()                          # after anything, the instance can be freed
    run()


@pytest.mark.parametrize("version", [2, 3])
def test_legal_random_schedules_equal_the_direct_simulation(fmus, version):
    path = fmus[("full", version)]

    @SETTINGS
    @given(st.lists(st.floats(1e-4, 0.2), min_size=1, max_size=20),
           st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-1, 1)),
           st.sampled_from(["auto", "DOPRI54", "ROW23"]))
    def run(steps, wind, solver):
        o = Opened(path, version, "cs").init(floor=False, solver=solver, wind_x=wind[0], wind_y=wind[1],
                                             wind_z=wind[2])
        t, points = 0.0, [0.0]
        for h in steps:
            o.do_step(t, h)
            t += h
            points.append(t)
        ref = fly(FullParameters(), t, method=solver, wind=wind, t_eval=np.array(points))
        got = np.array(o.get("x", "y", "z", "vx", "vy", "vz"))
        want = ref.outputs[-1, :6]
        assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max())
        o.free()
    run()


@pytest.mark.parametrize("version", [2, 3])
def test_me_derivatives_at_random_states_equal_the_model(fmus, version):
    import ctypes
    path = fmus[("full", version)]
    lib = full_native()
    state_names = ["x", "y", "z", "theta", "phi", "psi", "vx", "vy", "vz", "p_theta", "p_phi", "p_psi"]

    @SETTINGS
    @given(st.lists(st.floats(-5, 5), min_size=12, max_size=12), st.floats(0.3, 2.8))
    def run(x, theta):
        x[3] = theta
        o = Opened(path, version, "me").init()
        o.fmu.enterContinuousTimeMode()
        chart = int((o.fmu.getInteger if version == 2 else o.fmu.getInt32)([o.vr["chart"]])[0])
        xs = np.ascontiguousarray(x, dtype=float)
        o.fmu.setContinuousStates(xs.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), 12)
        got = np.array(o.get(*[f"der({n})" for n in state_names]))
        want = lib.rhs(xs, FullParameters().vector(), chart=chart)
        assert np.allclose(got, want, rtol=1e-13, atol=1e-13)
        o.free()
    run()
