"""The four FMUs through FMPy: validation, ME and CS, derivatives, FMU state, archive, bad input."""

from ctypes import POINTER, c_double
import resource
import shutil
import subprocess
import zipfile

import numpy as np
import pytest

from beermat_fmi.fmu_build.interface import DEFAULT_ATOL, DEFAULT_RTOL
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from beermat_fmi.runtime.integrate import fly
from beermat_fmi.model import FullParameters
from beermat_fmi.model.scipy_flight import fly_scipy
from fmi_helpers import Opened, expect_error

ALL = [("full", 2), ("full", 3), ("effective", 2), ("effective", 3)]
POSITION = ["x", "y", "z"]


@pytest.mark.parametrize("key", ALL)
def test_validates_cleanly(fmus, key):
    assert validate_fmu(str(fmus[key])) == []


@pytest.mark.parametrize("key", ALL)
def test_archive_layout_and_binary(fmus, key):
    path = fmus[key]
    names = zipfile.ZipFile(path).namelist()
    ident = "BeerMat" if key[0] == "full" else "BeerMatEffective"
    assert path.name == f"{ident}-fmi{key[1]}.fmu"
    assert "modelDescription.xml" in names and "documentation/index.html" in names
    assert any(n.startswith("sources/") and n.endswith("solver.c") for n in names)
    assert ("sources/buildDescription.xml" in names) == (key[1] == 3)
    binary = next(n for n in names if n.startswith("binaries/") and n.endswith(".so"))
    d = Opened(path, key[1], instantiate=False).dir
    so = f"{d}/{binary}"
    needed = subprocess.run(["readelf", "-d", so], capture_output=True, text=True).stdout
    libs = sorted(l.split("[")[1].rstrip("]") for l in needed.splitlines() if "NEEDED" in l)
    assert libs == ["libc.so.6", "libm.so.6"]
    symbols = subprocess.run(["nm", "-D", "--defined-only", so], capture_output=True, text=True).stdout.split()
    exported = [s for s in symbols if s.startswith(("fmi", "bm_", "casadi", "solver", "model"))]
    assert exported and all(s.startswith(f"fmi{key[1]}") for s in exported)


def _sim(path, fmi_type, **kw):
    return simulate_fmu(str(path), fmi_type=fmi_type, stop_time=kw.pop("stop_time", 1.0),
                        output_interval=0.002, **kw)


@pytest.mark.parametrize("model", ["full", "effective"])
def test_me_cvode_euler_and_cs_agree_and_fmi_versions_match(fmus, model):
    out = POSITION
    cs2, cs3 = (_sim(fmus[(model, v)], "CoSimulation", output=out, start_values={"rtol": 1e-10, "atol": 1e-12})
                for v in (2, 3))
    me2, me3 = (_sim(fmus[(model, v)], "ModelExchange", output=out, relative_tolerance=1e-10) for v in (2, 3))
    for n in out:
        assert np.array_equal(cs2[n], cs3[n]) and np.allclose(me2[n], me3[n], rtol=0, atol=1e-12)
    for n in out:   # CS at the ME output times
        assert np.interp(cs2["time"], me2["time"], me2[n]) == pytest.approx(cs2[n], abs=2e-6)
    euler = _sim(fmus[(model, 2)], "ModelExchange", output=out, solver="Euler", stop_time=0.5)
    i = int(np.argmin(abs(cs2["time"] - 0.5)))
    for n in out:   # explicit Euler at FMPy's 2 ms step, before the landing: first-order close
        assert euler[n][-1] == pytest.approx(cs2[n][i], abs=5e-3)


@pytest.mark.slow
def test_cs_me_and_toolkit_agree_on_the_papers_flight_with_landing(fmus):
    path = fmus[("full", 2)]
    ref = fly_scipy(FullParameters(), 2.0, floor=True, rtol=1e-13, atol=1e-15)
    tool = fly(FullParameters(), 2.0, floor=True, rtol=1e-11, atol=1e-13)
    cs = _sim(path, "CoSimulation", stop_time=2.0, output=POSITION, start_values={"rtol": 1e-11, "atol": 1e-13})
    me = _sim(path, "ModelExchange", stop_time=2.0, output=POSITION, relative_tolerance=1e-11)
    landing = np.array([ref.landing_time])
    for res in (cs, me):
        # after the landing the disk rests: the final point is the landing point
        final = np.array([res[n][-1] for n in POSITION])
        assert np.allclose(final, tool.position[-1], atol=1e-6)
        mask = res["time"] < landing[0] - 0.01
        x_tool = np.array([np.interp(res["time"][mask], tool.t, tool.position[:, i]) for i in range(3)]).T
        x_res = np.stack([res[n][mask] for n in POSITION], 1)
        assert np.abs(x_res - x_tool).max() < 1e-6
    assert abs(tool.landing_time - ref.landing_time) < 1e-9
    # the CS landing time, reported when the FMU terminates on landing
    o = Opened(path, 2, "cs").init(rtol=1e-11, atol=1e-13, terminate_on_landing=True)
    status = expect_error(o.fmu.doStep, 0.0, 2.0)
    from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated
    assert status == 2 and o.fmu.getBooleanStatus(fmi2Terminated)
    assert abs(o.fmu.getRealStatus(fmi2LastSuccessfulTime) - ref.landing_time) < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_cs_takes_the_same_steps_as_the_toolkit(fmus, version):
    names = ["x", "y", "z", "vx", "vy", "vz", "Dx", "Dy", "Dz", "spin"]
    res = _sim(fmus[("full", version)], "CoSimulation", stop_time=1.5, output=names, start_values={"floor": False})
    tool = fly(FullParameters(), 1.5, rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL)       # the FMU's defaults
    X = np.stack([res[n] for n in names], 1)
    assert res["time"] == pytest.approx(tool.t, abs=1e-15)
    assert np.abs(X - tool.outputs[:, :10]).max() <= 1e-12 * np.abs(tool.outputs[:, :10]).max()
    assert set(tool.chart) == {0, 2}                               # a chart change on the way


def test_fmi3_early_return_at_landing(fmus):
    o = Opened(fmus[("full", 3)], 3, "cs", earlyReturnAllowed=True).init()
    event, terminate, early, last = o.fmu.doStep(0.0, 2.0)
    assert early and not terminate and 0.79 < last < 0.81
    assert o.get("z")[0] == pytest.approx(0.0, abs=1e-8)
    o2 = Opened(fmus[("full", 3)], 3, "cs").init()          # no early return: rests until 2 s
    _, _, early, last = o2.fmu.doStep(0.0, 2.0)
    assert not early and last == 2.0 and o2.get("x") == o.get("x")


def _me_at(o, x):
    o.fmu.setContinuousStates(x, len(x)) if o.version == 3 else o.fmu.setContinuousStates(x, len(x))


@pytest.mark.parametrize("version", [2, 3])
def test_directional_and_adjoint_derivatives_equal_finite_differences(fmus, version):
    o = Opened(fmus[("full", version)], version, "me").init(theta0=1.0, phi0=0.3, dtheta0=2.0, dphi0=-1.0)
    f = o.fmu
    if version == 2:
        f.enterContinuousTimeMode()
    else:
        f.enterContinuousTimeMode()
    o.set(wind_x=0.5, wind_y=-0.3)
    states = [v for v in o.md.modelVariables if v.name in ("x", "y", "z", "theta", "phi", "psi", "vx", "vy", "vz",
                                                             "p_theta", "p_phi", "p_psi")]
    knowns = [v.valueReference for v in states] + [o.vr["wind_x"], o.vr["wind_y"], o.vr["wind_z"]]
    unknowns = [o.vr[f"der({v.name})"] for v in states] + [o.vr[n] for n in ("Dx", "Dz", "spin", "alpha", "backspin_angle", "vx")]
    state_names = [v.name for v in states]
    x0 = np.array(o.get(*state_names))
    u0 = np.array(o.get("wind_x", "wind_y", "wind_z"))

    def F(x, u):
        xs = np.ascontiguousarray(x, dtype=float)
        f.setContinuousStates(xs.ctypes.data_as(POINTER(c_double)), xs.size)
        o.set(wind_x=u[0], wind_y=u[1], wind_z=u[2])
        return np.array(o.get(*[next(v.name for v in o.md.modelVariables if v.valueReference == r) for r in unknowns]))

    base = F(x0, u0)
    J = np.empty((len(unknowns), len(knowns)))
    for j in range(len(knowns)):
        h = 1e-6 * max(1.0, abs(np.concatenate([x0, u0])[j]))
        e = np.zeros(len(knowns))
        e[j] = h
        J[:, j] = (F(x0 + e[:12], u0 + e[12:]) - F(x0 - e[:12], u0 - e[12:])) / (2 * h)
    F(x0, u0)
    rng = np.random.default_rng(0)
    seed = rng.normal(size=len(knowns))
    dd = np.array(f.getDirectionalDerivative(unknowns, knowns, list(seed)))
    assert dd == pytest.approx(J @ seed, rel=1e-6, abs=1e-6 * np.abs(J @ seed).max())
    if version == 3:
        wbar = rng.normal(size=len(unknowns))
        # (FMPy's default nSensitivity is len(unknowns); the standard's is one per known)
        ad = np.array(f.getAdjointDerivative(unknowns, knowns, list(wbar), nSensitivity=len(knowns)))
        assert ad == pytest.approx(wbar @ J, rel=1e-6, abs=1e-6 * np.abs(wbar @ J).max())
    del base


@pytest.mark.parametrize("model", ["full", "effective"])
def test_declared_dependencies_match_the_jacobian_sparsity(fmus, model):
    from beermat_fmi.fmu_build.fmu import load_interface
    from beermat_fmi.model import MODELS
    md = read_model_description(str(fmus[(model, 3)]))
    itf = load_interface(MODELS[model])
    spec = itf.spec
    import casadi as ca
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", spec.n_x), ca.SX.sym("u", spec.n_u), ca.SX.sym("p", spec.n_p)
    structural = set()
    for k in range(spec.n_chart):
        S = ca.jacobian(spec.rhs[k](t, x, u, p), ca.vertcat(x, u)).sparsity()
        structural.update(zip(*S.get_triplet()))
    states = {v.index: v.vr for v in itf.by_kind("state")}
    inputs = {v.index: v.vr for v in itf.by_kind("input")}
    expected = {}
    for i, j in structural:
        expected.setdefault(states[i], set()).add(states[j] if j < spec.n_x else inputs[j - spec.n_x])
    declared = {}
    for d in md.derivatives:
        declared[d.variable.derivative.valueReference] = {v.valueReference for v in d.dependencies}
    assert declared == {s: expected.get(s, set()) for s in states.values()}
    # every numerically non-zero entry is declared (random states, native model, finite differences)
    if model == "full":
        from beermat_fmi.model import full_model
        from beermat_fmi.model.checks import random_states
        X = random_states(5, seed=9)
        for k in range(3):
            for col in X.T:
                J = np.array(full_model(k).jac_x(col, [0.2, 0.1, 0], FullParameters().vector()))
                for i, j in zip(*np.nonzero(J)):
                    assert states[j] in declared[states[i]]


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_state_round_trip_and_serialization(fmus, version):
    path = fmus[("full", version)]
    o = Opened(path, version, "cs").init()
    t, h = 0.0, 0.01
    for _ in range(30):
        o.do_step(t, h); t += h
    state = o.fmu.getFMUState() if version == 3 else o.fmu.getFMUstate()
    blob = o.fmu.serializeFMUState(state) if version == 3 else o.fmu.serializeFMUstate(state)
    t_saved = t
    for _ in range(40):
        o.do_step(t, h); t += h
    first = o.get("x", "y", "z", "Dx", "spin")
    (o.fmu.setFMUState if version == 3 else o.fmu.setFMUstate)(state)
    t = t_saved
    for _ in range(40):
        o.do_step(t, h); t += h
    assert o.get("x", "y", "z", "Dx", "spin") == first          # exactly
    other = Opened(path, version, "cs", name="other").init()
    restored = o.fmu.deserializeFMUState(blob) if version == 3 else o.fmu.deSerializeFMUstate(blob)
    (other.fmu.setFMUState if version == 3 else other.fmu.setFMUstate)(restored)
    t = t_saved
    for _ in range(40):
        other.do_step(t, h); t += h
    assert other.get("x", "y", "z", "Dx", "spin") == first
    (o.fmu.freeFMUState if version == 3 else o.fmu.freeFMUstate)(state)


def test_two_instances_stay_independent(fmus):
    path = fmus[("full", 2)]
    a = Opened(path, 2, "cs", name="a").init(m=0.006)
    b = Opened(path, 2, "cs", name="b").init(m=0.012, c_magnus=1.0)
    t, h = 0.0, 0.01
    for _ in range(50):
        a.do_step(t, h); b.do_step(t, h); t += h
    alone = Opened(path, 2, "cs", name="alone").init(m=0.006)
    t = 0.0
    for _ in range(50):
        alone.do_step(t, h); t += h
    assert a.get("x", "y", "z") == alone.get("x", "y", "z") != b.get("x", "y", "z")


def _rss_kb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() // 1024


def test_instantiate_free_cycles_do_not_grow_memory(fmus):
    o = Opened(fmus[("full", 3)], 3, "cs", instantiate=False)
    f = o.fmu
    def cycle():
        f.instantiate(logMessage=o._log3)
        f.enterInitializationMode(); f.exitInitializationMode()
        f.doStep(0.0, 0.01)
        f.terminate()
        f.fmi3FreeInstance(f.component)
        f.component = None
    for _ in range(50):
        cycle()
    before = _rss_kb()
    for _ in range(1000):
        cycle()
    assert _rss_kb() - before < 1024        # an instance is ~10 kB: 1000 leaks would be ~10 MB


@pytest.mark.slow
@pytest.mark.parametrize("key", [("full", 2), ("effective", 3)])
def test_rebuild_from_sources_gives_the_same_results(fmus, key, tmp_path):
    from fmpy.build import build_platform_binary
    from fmpy import extract
    src = fmus[key]
    d = tmp_path / "unzipped"
    extract(str(src), str(d))
    for so in d.glob("binaries/*/*.so"):
        so.unlink()
    build_platform_binary(str(d))
    rebuilt = tmp_path / src.name
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", d)
    rebuilt.with_suffix(".zip").rename(rebuilt)
    a = _sim(src, "CoSimulation", output=POSITION)
    b = _sim(rebuilt, "CoSimulation", output=POSITION)
    for n in POSITION:
        assert np.allclose(a[n], b[n], rtol=1e-12, atol=1e-12)


# ---- bad input -----------------------------------------------------------------

@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name, value, words", [
    ("m", -0.01, "m must be > 0"), ("m", 0.0, "m must be > 0"), ("r", 0.0, "r must be > 0"),
    ("m", float("nan"), "m must be finite"), ("rtol", 0.0, "rtol must be >= 1e-12"),
    ("rtol", -1e-6, "rtol must be >= 1e-12"), ("theta0", 4.0, "theta0 must be <= 3.14159"),
])
def test_bad_parameter_values_are_rejected_with_a_message(fmus, version, name, value, words):
    o = Opened(fmus[("full", version)], version, "cs")
    status = expect_error(o.set, **{name: value})
    assert status == 3 and words in o.messages()


@pytest.mark.parametrize("version", [2, 3])
def test_unknown_solver_and_laminar_form(fmus, version):
    o = Opened(fmus[("full", version)], version, "cs")
    assert expect_error(o.set, solver="RK4") == 3
    assert "unknown solver 'RK4'; valid: auto, ROW23, DOPRI54" in o.messages()
    assert expect_error(o.set, laminar="turbulent") == 3 and "unknown laminar 'turbulent'; valid: invariant, paper" in o.messages()
    o.set(solver="ROW23", laminar="paper")
    if version == 2:
        o.fmu.setupExperiment()
    o.fmu.enterInitializationMode()
    got = [s.decode() if isinstance(s, bytes) else s for s in o.fmu.getString([o.vr["solver"], o.vr["laminar"]])]
    assert got == ["ROW23", "paper"]


@pytest.mark.parametrize("version", [2, 3])
def test_nan_input_wrong_vr_and_wrong_state_calls(fmus, version):
    o = Opened(fmus[("full", version)], version, "cs").init()
    assert expect_error(o.set, wind_x=float("nan")) == 3 and "wind_x must be finite" in o.messages()
    getter = o.fmu.getReal if version == 2 else o.fmu.getFloat64
    assert expect_error(getter, [10 ** 6]) == 3 and "unknown value reference 1000000" in o.messages()
    assert expect_error(o.set, m=0.01) == 3 and "m cannot be set in Step Mode" in o.messages()
    assert expect_error(o.fmu.enterInitializationMode) == 3 and "must not be called in Step Mode" in o.messages()
    assert expect_error(o.set, x=1.0) == 3 and "x is not settable" in o.messages()
    assert expect_error(o.do_step, 5.0, 0.01) == 3 and "differs from the FMU's time" in o.messages()
    assert expect_error(o.do_step, 0.0, -0.01) == 3 and "step size must be positive" in o.messages()


@pytest.mark.parametrize("version", [2, 3])
def test_wrong_token_is_rejected(fmus, version):
    o = Opened(fmus[("full", version)], version, "cs", instantiate=False)
    o.fmu.guid = "{00000000-0000-0000-0000-000000000000}"
    assert isinstance(expect_error(o.instantiate), str)
    assert "wrong" in o.messages() and "{00000000-0000" in o.messages()


@pytest.mark.slow
def test_solver_failure_reports_the_time(fmus):
    # a disk so light and damped so hard that DOPRI54 alone hits its step limit: an error, with the time
    o = Opened(fmus[("full", 2)], 2, "cs").init(solver="DOPRI54", c_dyn=1e12, rtol=1e-12, atol=1e-14)
    status = expect_error(o.do_step, 0.0, 1.0)
    assert status == 3 and "failed" in o.messages() and "at t = " in o.messages()


@pytest.mark.parametrize("version", [2, 3])
def test_directional_derivative_in_initialization_mode_is_at_the_initial_state(fmus, version):
    """The standard allows GetDirectionalDerivative in Initialization Mode (initial unknowns): it must
    equal the value right after ExitInitializationMode, at the same initial state."""
    ics = dict(theta0=0.7, phi0=0.3, dtheta0=2.0, dphi0=-1.0, vx0=4.0)
    o = Opened(fmus[("full", version)], version, "me")
    f = o.fmu
    if version == 2:
        f.setupExperiment(startTime=0.0)
    o.set(**ics)
    f.enterInitializationMode() if version == 2 else f.enterInitializationMode(startTime=0.0)
    knowns = [o.vr[n] for n in ("theta", "vx", "p_phi", "wind_x")]
    unknowns = [o.vr[n] for n in ("der(theta)", "der(vx)", "der(p_theta)", "alpha")]
    seed = [0.3, -1.2, 0.5, 2.0]
    during = np.array(f.getDirectionalDerivative(unknowns, knowns, seed))
    if version == 3:
        adjoint_during = np.array(f.getAdjointDerivative(unknowns, knowns, seed, nSensitivity=len(knowns)))
    f.exitInitializationMode()
    after = np.array(f.getDirectionalDerivative(unknowns, knowns, seed))
    assert np.all(np.isfinite(during)) and np.abs(during).max() > 0
    assert during == pytest.approx(after, rel=1e-14, abs=0)
    if version == 3:
        assert adjoint_during == pytest.approx(np.array(f.getAdjointDerivative(unknowns, knowns, seed,
                                                                                nSensitivity=len(knowns))), rel=1e-14)
