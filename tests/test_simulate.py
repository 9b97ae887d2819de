"""simulate(): the FMU through FMPy with presets, rpm, wind, start values and bad input."""

import numpy as np
import pytest

from beermat_fmi.fmu_build.interface import DEFAULT_ATOL, DEFAULT_RTOL
from beermat_fmi.runtime.integrate import fly
from beermat_fmi.model import FullParameters, ParameterError
from beermat_fmi.runtime.simulate import simulate
from beermat_fmi.model.throws import rpm_to_throw


def test_simulate_matches_the_toolkit_and_reports_the_landing(build_dir):
    r = simulate("full", values={"floor": True}, stop_time=1.2)
    ref = fly(FullParameters(), 1.2, floor=True, rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL)
    assert r.landing_time == pytest.approx(ref.landing_time, abs=1e-8)
    assert r.landing_point == pytest.approx(tuple(ref.position[-1, :2]), abs=1e-8)
    s = r.summary()
    assert 0.2 < s["t_tilt_halved"] < 0.6 and s["final_tilt_deg"] == pytest.approx(np.degrees(r["backspin_angle"][-1]))
    assert r["time"][1] == pytest.approx(0.002)            # the paper's 500 fps by default


def test_relative_tolerance_reaches_cvode_and_the_embedded_solver(build_dir):
    """relative_tolerance: FMPy's CVode in Model Exchange, the FMU's rtol in Co-Simulation (FMPy's path and
    the output_times path alike), unless rtol is set; checked against SciPy's DOP853 on the CasADi model."""
    import numpy as np
    from beermat_fmi.model.scipy_flight import fly_scipy
    times = np.arange(0, 0.8, 0.002)
    reference = fly_scipy(FullParameters(), 0.8, t_eval=times).position

    def distance(**kwargs):
        r = simulate("full", stop_time=0.8, outputs=["x", "y", "z"], **kwargs)
        n = min(r["x"].size, times.size)
        return np.max(np.abs(np.stack([r[c][:n] for c in "xyz"], 1) - reference[:n]))
    assert distance(interface="me") > 1e-6                     # CVode at the DefaultExperiment's 1e-4
    assert distance(interface="me", relative_tolerance=1e-9) < 5e-9
    assert distance(interface="cs") > 5e-8
    assert distance(interface="cs", relative_tolerance=1e-9) < 2e-9   # atol keeps its 1e-7 (times each nominal)
    assert distance(output_times=times, relative_tolerance=1e-9) < 2e-9
    assert distance(interface="cs", relative_tolerance=1e-9, values={"rtol": 1e-4}) > 5e-8   # rtol set: it wins
    from beermat_fmi.runtime.simulate import SimulationError
    with pytest.raises(SimulationError, match=r"FMPy's CVode failed in Model Exchange: At t = 0\.\d+, mxstep steps "
                                              r"taken .* give a smaller output_interval"):
        simulate("full", interface="me", relative_tolerance=1e-10, output_interval=0.5, stop_time=1.0)
    for bad in (0.0, 1.0, float("nan"), "tight"):
        with pytest.raises(ValueError, match="relative_tolerance must be a number in"):
            simulate("full", relative_tolerance=bad)


def test_model_exchange_changes_chart_where_the_importer_locates_the_crossing(build_dir):
    """A tumbling throw in the chart-dependent laminar = paper form, through FMPy's CVode (Model Exchange,
    tolerance 1e-10): the chart changes at the chart indicator's located root whatever the communication
    step, so 2 ms and 20 ms steps fly the same flight as SciPy's (its own event location). The rule kept
    the chart at the root where the indicator is exactly 0.0 and changed it at the next communication
    point: 2 cm and 3.7 degrees apart after 1 s at 20 ms. Co-Simulation changes chart after the embedded
    solver's step past the boundary (not located): 5.9 mm off within the second."""
    import re
    import numpy as np
    from beermat_fmi.model import InitialConditions
    from beermat_fmi.model.scipy_flight import fly_scipy
    from flights import heading_start
    start = heading_start(5000, 4000, 0)
    times = np.arange(0, 1.0 + 1e-9, 0.02)
    initial = InitialConditions(**{k: start[k] for k in InitialConditions.field_names()})
    reference = fly_scipy(FullParameters(), 1.0, initial, laminar="paper", t_eval=times)
    (switch_time, _, _), = reference.switches
    for step in (0.002, 0.02):
        r = simulate("full", interface="me", relative_tolerance=1e-10, stop_time=1.0, output_interval=step,
                     values={**start, "laminar": "paper", "floor": False}, outputs=["x", "y", "z"], log_events=True)
        (changed,) = [float(m) for _, _, text in r.log for m in re.findall(r"chart changed .* at t = (\S+) s", text)]
        assert changed == pytest.approx(switch_time, abs=1e-7)
        at = np.searchsorted(r["time"], times - 1e-9)          # the sample times (events add rows)
        flown = np.stack([r[c][at] for c in "xyz"], 1)
        assert np.max(np.abs(flown - reference.position)) < 1e-7
    cs = simulate("full", relative_tolerance=1e-10, stop_time=1.0, output_interval=0.02,
                  values={**start, "laminar": "paper", "floor": False}, outputs=["x", "y", "z"])
    off = np.max(np.abs(np.stack([cs[c] for c in "xyz"], 1) - reference.position))
    assert off == pytest.approx(5.9e-3, rel=0.15)   # docs/fmus.md's number: CS changes chart after its step


@pytest.mark.slow
def test_simulate_with_preset_rpm_wind_and_me(build_dir, tmp_path):
    r = simulate("full", interface="me", preset="cd", rpm=(10000, 5000), wind=(1.0, 0.0, 0.0), stop_time=1.0)
    v0, w0 = rpm_to_throw(10000, 5000, disk_radius=0.06)
    assert r.start_values["vx0"] == pytest.approx(v0) and r.start_values["dpsi0"] == pytest.approx(w0)
    assert r.start_values["m"] == 0.016 and r["z"][0] == pytest.approx(0.98)
    calm = simulate("full", interface="me", preset="cd", rpm=(10000, 5000), stop_time=1.0)
    assert r["x"][-1] > calm["x"][-1]                      # a tail wind carries it further
    csv_path = r.to_csv(tmp_path / "f.csv")
    head = csv_path.read_text().splitlines()[0].split(",")
    assert head[0] == "time" and "backspin_angle" in head
    png = r.plot(tmp_path / "f.png")
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("kwargs, words", [
    (dict(values={"mass": 1.0}), "unknown parameter 'mass'; valid: "),
    (dict(preset="coaster"), "unknown disk preset 'coaster'; valid: beer_mat"),
    (dict(values={"m": "heavy"}), "m takes a number, got 'heavy'"),
    (dict(interface="xx"), "unknown interface 'xx'; valid: cs, me"),
    (dict(stop_time=-1.0), "stop_time must be a positive time"),
    (dict(wind=(1.0, float("nan"), 0.0)), "wind must be"),
])
def test_simulate_bad_input(build_dir, kwargs, words):
    with pytest.raises((ValueError, ParameterError), match=words.replace("(", r"\(")):
        simulate("full", **kwargs)


def test_simulate_unknown_file_and_fmu_error():
    with pytest.raises(FileNotFoundError, match="no FMU file 'nope.fmu'; give a .fmu path or a model: full, effective"):
        simulate("nope.fmu")


def test_start_values_are_coerced_to_the_variables_type():
    from types import SimpleNamespace
    from beermat_fmi.runtime.simulate import coerce
    for kind in ("Integer", "Int32"):
        var = SimpleNamespace(name="n", type=kind)
        assert coerce(var, "3") == 3 and isinstance(coerce(var, 4.0), int)
        with pytest.raises(ValueError, match="n takes an integer, got 1.5"):
            coerce(var, 1.5)
    assert coerce(SimpleNamespace(name="b", type="Boolean"), "False") is False
    with pytest.raises(ValueError, match="b is Boolean"):
        coerce(SimpleNamespace(name="b", type="Boolean"), "maybe")
    with pytest.raises(ValueError, match="r takes a number"):
        coerce(SimpleNamespace(name="r", type="Float64"), "fast")


def test_a_preset_sets_its_disk_and_throw_and_values_override_it(build_dir):
    from beermat_fmi.model import preset
    p = preset("cd")
    r = simulate("full", preset="cd", values={"z0": 1.1}, stop_time=0.5)
    sv = r.start_values
    assert (sv["m"], sv["r"], sv["d"]) == (p.disk.m, p.disk.r, p.disk.d)
    assert (sv["vx0"], sv["dpsi0"], sv["z0"]) == (p.throw.v0, p.throw.omega0, 1.1)
    assert r["vx"][0] == pytest.approx(p.throw.v0) and r["z"][0] == pytest.approx(1.1)
    e = simulate("effective", preset="frisbee", stop_time=0.5)
    assert e.start_values["omega0"] == preset("frisbee").throw.omega0


def test_fly_states_are_the_flights_states_without_its_outputs():
    """fly_states (the calibration's y(t)) is fly without the outputs: the same times, positions and landing,
    and those of SciPy's DOP853 on the CasADi right-hand side (an independent integration)."""
    from beermat_fmi.model.scipy_flight import fly_scipy
    from beermat_fmi.runtime.integrate import fly_states
    flight = fly(FullParameters(), 2.0, floor=True)
    t, states, charts, res = fly_states(FullParameters(), 2.0, floor=True)
    assert res.event_time == flight.landing_time and flight.landing_time is not None
    assert np.array_equal(t, flight.t) and np.array_equal(charts, flight.chart)
    assert np.array_equal(states[:, 0:3], flight.position)      # the position outputs are the states
    ref = fly_scipy(FullParameters(), 2.0, t_eval=t[:-1], floor=True)
    assert ref.t.size == t.size - 1                             # every frame before the landing
    assert np.max(np.abs(states[:-1, 0:3] - ref.position)) < 1e-7
    assert res.event_time == pytest.approx(ref.landing_time, abs=1e-8)
    assert states[-1, 2] == pytest.approx(0.0, abs=1e-9)          # ends on the floor
