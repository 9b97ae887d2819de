"""Call-sequence fuzzing of the FMUs (Hypothesis): random legal and illegal FMI calls with wild values,
start times far from 0, starts below the floor, tolerances anywhere in (0, 1e300], wind changed
between steps, corrupted FMU states, and states restored in another process.

CI runs a bounded number of examples; the long run (every property, 4 FMU variants each):
    BEERMAT_FUZZ_EXAMPLES=25000 pytest tests/test_fuzz.py -k never_crash
"""

import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from beermat_fmi.fmu_build.interface import DEFAULT_ATOL, DEFAULT_RTOL
from beermat_fmi.runtime.integrate import fly
from beermat_fmi.model import FullParameters
from beermat_fmi.runtime.native import full_native
from fmi_helpers import FMICallException, Opened

pytestmark = pytest.mark.slow      # the slow lane: pytest -m slow (CI runs both lanes)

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
START_TIME = st.one_of(st.sampled_from([0.0, -5.0, 1e3, 1e6, 5.25e5, 1.7e9, 1e9]), st.floats(-1e9, 1e9))
TOLERANCE = st.one_of(st.floats(1e-320, 1e300), st.sampled_from([1e-12, 0.1, 1e-13, 0.2, 1e300, 5e-324]))
EDGE = st.one_of(
    st.tuples(st.just("enter_init_at"), START_TIME, st.one_of(st.none(), TOLERANCE)),
    st.tuples(st.just("set_named"), st.sampled_from(["rtol", "atol"]), TOLERANCE),
    st.tuples(st.just("set_named"), st.sampled_from(["z0", "vz0"]), st.floats(-2, 0.5)),
    st.tuples(st.just("set_named"), st.sampled_from(["wind_x", "wind_y", "wind_z"]), st.floats(-20, 20)),
    st.tuples(st.just("step_from_now"), st.floats(1e-6, 0.5)),
    st.tuples(st.just("deserialize"), st.binary(max_size=64), st.integers(0, 10 ** 6)),
)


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
        n = o.md.numberOfEventIndicators
        g = np.empty(max(n, 1))
        f.getEventIndicators(g.ctypes.data_as(o.dp), n)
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
    elif name == "enter_init_at":
        if v == 2:
            f.setupExperiment(tolerance=action[2], startTime=action[1])
            f.enterInitializationMode()
        else:
            f.enterInitializationMode(tolerance=action[2], startTime=action[1])
    elif name == "set_named" and action[1] in o.vr:
        (f.setReal if v == 2 else f.setFloat64)([o.vr[action[1]]], [action[2]])
    elif name == "step_from_now" and o.kind == "cs":
        t = (f.getReal if v == 2 else f.getFloat64)([o.vr["time"]])[0]
        f.doStep(t, action[1])
    elif name == "deserialize":                     # a real state truncated or with one byte flipped, or garbage
        good = o.save_state()
        k = action[2] % len(good)
        blob = (action[1] if action[2] % 5 == 0 else good[:k] if action[2] % 3 == 0
                else good[:k] + bytes([good[k] ^ 0x41]) + good[k + 1:])
        try:
            o.restore_state(blob)
        except FMICallException as err:
            assert err.status == 3 and o.log and o.log[-1][2]
        else:
            raise AssertionError("a corrupted state was accepted")


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_random_call_sequences_never_crash(fmus, version, kind):
    import ctypes
    path = fmus[("full", version)]

    base = Opened(path, version, kind, instantiate=False)

    @SETTINGS
    @given(st.lists(st.one_of(ACTION, EDGE), max_size=25))
    def run(actions):
        o = Opened(path, version, kind, unzipped=base.dir, md=base.md)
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
        RUNS["sequences"] += 1
    try:
        run()
    finally:
        base.close()
    _report()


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
        ref = fly(FullParameters(), t, method=solver, wind=wind, t_eval=np.array(points), rtol=DEFAULT_RTOL,
                  atol=DEFAULT_ATOL)                 # the FMU's defaults: the same steps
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


RUNS = {"sequences": 0}
COUNT_FILE = os.environ.get("BEERMAT_FUZZ_COUNT_FILE")


def _report():
    """Add the sequences run to BEERMAT_FUZZ_COUNT_FILE (the long run's count), if set."""
    if COUNT_FILE:
        path = Path(COUNT_FILE)
        before = int(path.read_text()) if path.exists() else 0
        path.write_text(str(before + RUNS["sequences"]))
        RUNS["sequences"] = 0


WORKER = Path(__file__).parent / "state_worker.py"


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_states_restored_in_another_process_continue_as_the_original(fmus, version):
    path = fmus[("full", version)]
    examples = max(3, EXAMPLES // 10)         # each example starts a Python process

    @settings(max_examples=examples, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(START_TIME.filter(lambda t: abs(t) < 1e9), st.lists(st.floats(1e-3, 0.1), min_size=1, max_size=8),
           st.tuples(st.floats(-3, 3), st.floats(-3, 3)), st.sampled_from(["auto", "DOPRI54", "ROW23"]))
    def run(t0, steps, wind, solver):
        with Opened(path, version, "cs") as o, tempfile.TemporaryDirectory() as tmp:
            o.init(start_time=t0, solver=solver, wind_x=wind[0], wind_y=wind[1])
            t = t0
            for h in steps:
                o.do_step(t, h)
                t += h
            state = Path(tmp) / "state.bin"
            state.write_bytes(o.save_state())
            o.set(wind_x=-wind[0])                # an input change after the save: the restore undoes it
            expected = []
            o.restore_state(state.read_bytes())
            for k in range(5):
                o.do_step(t + 0.02 * k, 0.02)
                expected.append([v.hex() for v in o.get("x", "y", "z", "vx", "time")])
            code = (f"import sys, json; sys.path.insert(0, {str(WORKER.parent)!r})\n"
                    "from fmi_helpers import Opened\n"
                    f"o = Opened({str(path)!r}, {version}, 'cs')\n"
                    f"o.restore_state(open({str(state)!r}, 'rb').read())\n"
                    "rows = []\n"
                    f"for k in range(5):\n    o.do_step({t!r} + 0.02 * k, 0.02)\n"
                    "    rows.append([v.hex() for v in o.get('x', 'y', 'z', 'vx', 'time')])\n"
                    "o.close()\nprint(json.dumps(rows))\n")
            proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                                  cwd=tmp)           # outside the source tree: the installed package
            assert proc.returncode == 0, proc.stderr[-2000:]
            assert json.loads(proc.stdout) == expected
    run()
