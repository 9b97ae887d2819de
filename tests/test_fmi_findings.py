"""What a hostile importer found, fixed: a defined stop time is enforced, a late start time integrates as an
early one, repeated Boolean value references beyond the variable count work, a foreign state block handed
back for reuse is refused before anything is written, and messages name the FMI function."""

import ctypes
import math

import pytest
from fmpy.fmi1 import FMICallException

from fmi_helpers import Opened


def _setup(o, start, stop):
    """fmiXSetupExperiment / fmi3EnterInitializationMode with a defined stop time."""
    if o.version == 2:
        o.fmu.setupExperiment(startTime=start, stopTime=stop)
        o.fmu.enterInitializationMode()
    else:
        o.fmu.enterInitializationMode(startTime=start, stopTime=stop)
    o.fmu.exitInitializationMode()


@pytest.mark.parametrize("version", [2, 3])
def test_a_step_past_a_defined_stop_time_is_an_error(fmus, version):
    with Opened(fmus[("effective", version)], version, "cs") as o:
        _setup(o, 0.0, 0.2)
        o.do_step(0.0, 0.1)
        o.do_step(0.1, 0.1)                                     # to the stop time itself: fine
        with pytest.raises(FMICallException):
            o.do_step(0.2, 0.1)
        assert f"fmi{version}DoStep: the step to t = 0.30000000000000004 s passes the experiment's stop time 0.2" \
               in o.messages()
    with Opened(fmus[("effective", version)], version, "cs") as o:
        with pytest.raises(FMICallException):
            _setup(o, 1.0, 0.5)
        assert "stop time 0.5 s must be finite and not before the start time 1 s" in o.messages()


def _landing(o, t0, h=0.01, n=150):
    """(x, y, t_landing) after n steps, and (time since t0, x) after 30."""
    t, early = t0, None
    for k in range(n):
        o.do_step(t, h)
        t += h
        if k == 29:
            early = (t - t0, o.get("x")[0])
    return (*o.get("x", "y", "t_landing"), early)


@pytest.mark.parametrize("version", [2, 3])
def test_a_flight_from_a_late_start_time_lands_where_the_one_from_zero_lands(fmus, version):
    """The embedded solver integrates in the time since the start: from 1e12 s the landing point is the one
    from 0 (the communication points themselves are 1e12 + k h, rounded to 1.2e-4 s)."""
    with Opened(fmus[("full", version)], version, "cs") as o:
        o.init(start_time=0.0)
        x0, y0, t_land0, (tau0, early0) = _landing(o, 0.0)
    with Opened(fmus[("full", version)], version, "cs", name="late") as o:
        o.init(start_time=1e12)
        x, y, t_land, (tau, early) = _landing(o, 1e12)
    assert math.hypot(x - x0, y - y0) < 1e-9
    assert abs(tau - tau0) < 1e-3 and early == pytest.approx(early0, abs=2.62e-3)   # on the way (t rounded at 1e12)
    assert t_land - 1e12 == pytest.approx(t_land0, abs=2e-4)           # t_landing is an absolute time
    with Opened(fmus[("full", version)], version, "cs", name="too-late") as o:
        o.init(start_time=1e15)
        with pytest.raises(FMICallException):
            o.do_step(1e15, 0.01)
        assert "below the time resolution" in o.messages() and "physical" not in o.messages()


def test_fmi3_booleans_with_more_values_than_the_fmu_has_variables(fmus):
    for value in (False, True):
        with Opened(fmus[("full", 3)], 3, "cs") as o:
            n = 2 * len(o.md.modelVariables) + 3                    # repeated value references, legal
            vr = [o.vr["floor"]] * n
            o.fmu.setBoolean(vr, [value] * n)
            o.init()
            assert o.fmu.getBoolean(vr) == [value] * n


@pytest.mark.parametrize("version", [2, 3])
def test_a_foreign_state_block_given_for_reuse_is_refused(fmus, version):
    with Opened(fmus[("effective", version)], version, "cs", name="a") as a, \
            Opened(fmus[("full", version)], version, "cs", name="b") as b:
        a.init()
        b.init()
        foreign = a.fmu.getFMUState() if version == 3 else a.fmu.getFMUstate()
        lib, c = b.fmu.dll, b.fmu.component
        get = getattr(lib, f"fmi{version}Get{'FMUstate' if version == 2 else 'FMUState'}")
        state = ctypes.c_void_p(foreign.value if hasattr(foreign, "value") else foreign)
        assert get(c, ctypes.byref(state)) != 0                      # an error, and nothing written into it
        assert "the state given for reuse is another FMU's" in b.messages()
        blob = ctypes.create_string_buffer(16)                       # not a state at all
        state = ctypes.c_void_p(ctypes.addressof(blob))
        assert get(c, ctypes.byref(state)) != 0 and blob.raw == b"\0" * 16
        assert "not an FMU state of beermat-fmi" in b.messages()
        own = b.save_state()
        de = getattr(lib, "fmi2DeSerializeFMUstate" if version == 2 else "fmi3DeserializeFMUState")
        state = ctypes.c_void_p(foreign.value if hasattr(foreign, "value") else foreign)
        data = ctypes.create_string_buffer(own, len(own))
        as_bytes = ctypes.cast(data, ctypes.POINTER(ctypes.c_ubyte)) if version == 3 else data
        assert de(c, as_bytes, ctypes.c_size_t(len(own)), ctypes.byref(state)) != 0
        name = "fmi2DeSerializeFMUstate" if version == 2 else "fmi3DeserializeFMUState"
        assert f"{name}: the state given for reuse is another FMU's" in b.messages()
        garbage = ctypes.create_string_buffer(b"\x01" * len(own), len(own))
        as_bytes = ctypes.cast(garbage, ctypes.POINTER(ctypes.c_ubyte)) if version == 3 else garbage
        assert de(c, as_bytes, ctypes.c_size_t(len(own)), ctypes.byref(ctypes.c_void_p())) != 0
        assert f"{name}: not an FMU state of beermat-fmi" in b.messages()


@pytest.mark.parametrize("version", [2, 3])
def test_a_start_below_the_floor_names_the_function(fmus, version):
    with Opened(fmus[("full", version)], version, "cs") as o:
        with pytest.raises(FMICallException):
            o.init(z0=-0.1)
        assert f"fmi{version}ExitInitializationMode: the initial state lies beyond the stop event" in o.messages()


@pytest.mark.parametrize("version", [2, 3])
def test_strings_with_more_values_than_the_fmu_has_variables(fmus, version):
    """Repeated value references beyond the variable count: every value checked, then all set (no buffer of
    the variable count to overflow)."""
    with Opened(fmus[("full", version)], version, "cs") as o:
        n = 3 * len(o.md.modelVariables)
        vr = [o.vr["laminar"]] * n
        o.fmu.setString(vr, ["paper"] * n)
        o.init()
        assert o.fmu.getString(vr[:1]) == [b"paper"] or o.fmu.getString(vr[:1]) == ["paper"]
    with Opened(fmus[("full", version)], version, "cs") as o:
        with pytest.raises(FMICallException):
            o.fmu.setString(vr, ["paper"] * (n - 1) + ["laminar-ish"])
        assert "unknown laminar 'laminar-ish'" in o.messages()


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_a_state_of_another_fmu_with_the_same_size_is_refused_by_its_token(tmp_path, version):
    """Two builds of one model with another default: the same state size, other tokens."""
    from beermat_fmi.fmu_build import OdeModel, build_fmus

    def decay(k):
        m = OdeModel("Decay", "x' = -k x", stop_time=1.0)
        x = m.state("x", 1.0)
        m.derivative(x, -m.parameter("k", k) * x)
        return m
    a = {p.name: p for p in build_fmus(decay(1.0), tmp_path / "a", platforms=["native"])}[f"Decay-fmi{version}.fmu"]
    b = {p.name: p for p in build_fmus(decay(2.0), tmp_path / "b", platforms=["native"])}[f"Decay-fmi{version}.fmu"]
    with Opened(a, version, "cs", name="a") as first, Opened(b, version, "cs", name="b") as second:
        first.init()
        second.init()
        state = first.save_state()
        assert len(state) == len(second.save_state())
        with pytest.raises(FMICallException):
            second.restore_state(state)
        assert "the state is of another FMU (token" in second.messages()
