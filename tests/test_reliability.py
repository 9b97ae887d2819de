"""Hardening: sanitizers and valgrind, the FMI state machine, extreme throws, concurrency, portability."""

import ctypes
import math
import os
import shutil
import subprocess
import sys
import zipfile
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from beermat_fmi.fmu_build.interface import DEFAULT_ATOL, DEFAULT_RTOL

from beermat_fmi.runtime.integrate import fly
from beermat_fmi.model import FullParameters, InitialConditions
from beermat_fmi.runtime.simulate import simulate
from fmi_helpers import Opened, expect_error

pytestmark = pytest.mark.slow      # the slow lane: pytest -m slow (CI runs both lanes)

ALL = [("full", 2), ("full", 3), ("effective", 2), ("effective", 3)]
DRIVERS = Path(__file__).parent / "c"


def _driver(fmus, key, tmp_path, flags):
    src = tmp_path / "src"
    with zipfile.ZipFile(fmus[key]) as z:
        for name in z.namelist():
            if name.startswith("sources/"):
                z.extract(name, src)
    sources = sorted(str(p) for p in (src / "sources").glob("*.c"))
    exe = tmp_path / "driver"
    cmd = ["gcc", "-g", "-std=c99", *flags, f"-I{src / 'sources'}", str(DRIVERS / f"fmi{key[1]}_driver.c"),
           *sources, "-o", str(exe), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


@pytest.mark.slow
@pytest.mark.parametrize("key", ALL)
def test_full_api_under_address_and_undefined_behaviour_sanitizers(fmus, key, tmp_path):
    exe = _driver(fmus, key, tmp_path, ["-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                                        "-fno-omit-frame-pointer"])
    proc = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0"))
    assert proc.returncode == 0 and proc.stdout.strip() == "OK", proc.stderr[-3000:]
    assert "runtime error" not in proc.stderr and "Sanitizer" not in proc.stderr


@pytest.mark.slow
@pytest.mark.parametrize("key", ALL)
def test_full_api_under_valgrind_memcheck(fmus, key, tmp_path):
    assert shutil.which("valgrind"), "valgrind is needed (apt-get install valgrind; .ci/run installs it)"
    exe = _driver(fmus, key, tmp_path, ["-O2"])
    proc = subprocess.run(["valgrind", "-q", "--error-exitcode=9", "--leak-check=full", "--errors-for-leak-kinds=all",
                           str(exe)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and proc.stdout.strip() == "OK", proc.stderr[-3000:]


# ---- the state machine -------------------------------------------------------------

@pytest.mark.parametrize("version", [2, 3])
def test_reset_restores_every_start_value(fmus, version):
    o = Opened(fmus[("full", version)], version, "cs")
    o.set(m=0.01, rtol=1e-8, solver="ROW23", floor=False)
    o.init()
    o.do_step(0.0, 0.1)
    o.fmu.reset()
    if version == 2:
        o.fmu.setupExperiment()
        o.fmu.enterInitializationMode()
    else:
        o.fmu.enterInitializationMode()
    assert o.get("m", "rtol", "time") == [FullParameters().disk.m, DEFAULT_RTOL, 0.0]
    solver = o.fmu.getString([o.vr["solver"]])[0]
    assert (solver.decode() if isinstance(solver, bytes) else solver) == "auto"
    assert list(o.fmu.getBoolean([o.vr["floor"]])) == [True]


@pytest.mark.parametrize("version", [2, 3])
def test_calls_in_the_wrong_state_or_interface(fmus, version):
    path = fmus[("full", version)]
    cs = Opened(path, version, "cs")
    assert expect_error(cs.do_step, 0.0, 0.01) == 3 and "must not be called in Instantiated" in cs.messages()
    assert expect_error(cs.fmu.exitInitializationMode) == 3
    cs.init()
    raw = getattr(cs.fmu.dll, f"fmi{version}EnterContinuousTimeMode")        # an ME function on a CS instance
    raw.restype = ctypes.c_int
    assert raw(ctypes.c_void_p(cs.fmu.component)) == 3
    assert f"fmi{version}EnterContinuousTimeMode is a Model Exchange function; this instance is Co-Simulation" \
        in cs.messages()
    cs.fmu.terminate()
    assert expect_error(cs.fmu.terminate) == 3 and "must not be called in Terminated" in cs.messages()
    assert expect_error(cs.do_step, 0.0, 0.01) == 3
    me = Opened(path, version, "me").init()
    raw = getattr(me.fmu.dll, f"fmi{version}DoStep")                         # a CS function on an ME instance
    raw.restype = ctypes.c_int
    if version == 2:
        status = raw(ctypes.c_void_p(me.fmu.component), ctypes.c_double(0.0), ctypes.c_double(0.01), ctypes.c_int(1))
    else:
        out = [ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()]
        status = raw(ctypes.c_void_p(me.fmu.component), ctypes.c_double(0.0), ctypes.c_double(0.01), ctypes.c_bool(True),
                     *map(ctypes.byref, out))
    assert status == 3 and "is a Co-Simulation function" in me.messages()
    assert expect_error(me.fmu.enterInitializationMode) == 3
    me.fmu.enterContinuousTimeMode()
    assert expect_error(me.fmu.enterContinuousTimeMode) == 3 and "must not be called in Continuous-Time" in me.messages()
    # after an error the instance can still be freed, and a new one works
    me.free()
    again = Opened(path, version, "cs").init()
    again.do_step(0.0, 0.1)


# ---- extreme throws: each a defined outcome ------------------------------------------

EXTREME = {
    # name: (initial conditions, what must hold)
    "no spin (omega0 = 0): tumbles, no NaN, lands": InitialConditions(dpsi0=0.0),
    "pure drop (v0 = 0): falls face-down and lands": InitialConditions(vx0=0.0, vz0=0.0),
    "vertical throw: rises, falls, lands near x = 0": InitialConditions(vx0=0.0, vz0=10.0),
    "face-on (v parallel to D)": InitialConditions(theta0=math.pi / 2, vx0=5.0, vz0=0.0),
    "spin 1e4 rad/s: strong Magnus force, finite": InitialConditions(dpsi0=1e4),
}


@pytest.mark.parametrize("name", sorted(EXTREME))
def test_extreme_throws_are_finite_and_land(fmus, name):
    ic = EXTREME[name]
    values = {n: getattr(ic, n) for n in ("vx0", "vz0", "theta0", "dpsi0")}
    r = simulate(fmus[("full", 3)], values=values, stop_time=3.0)
    assert all(np.isfinite(r[c]).all() for c in r.columns if c not in ("landed",))
    assert r.landing_time is not None and 0.3 < r.landing_time < 3.0
    assert np.allclose(np.linalg.norm(np.stack([r["Dx"], r["Dy"], r["Dz"]], 1), axis=1), 1, atol=1e-12)
    ref = fly(FullParameters(), 3.0, ic, floor=True, rtol=1e-10, atol=1e-12)
    assert r.landing_time == pytest.approx(ref.landing_time, abs=1e-4)
    if "vertical" in name:
        assert abs(r.landing_point[0]) < 0.2 and r["z"].max() > 1.5     # face-on drag: rises ~1 m


def test_launched_in_backspin_stays_and_topspin_is_unstable(fmus):
    path = fmus[("full", 3)]
    back = simulate(path, values={"theta0": math.pi / 2, "phi0": -math.pi / 2, "floor": False}, stop_time=3.0)
    assert np.degrees(back["backspin_angle"]).max() < 1.0                       # stays in backspin
    # exact topspin: no lift torque by symmetry, the axis stays; but the Magnus force turns the flight
    # around, and once vx < 0 the same spin axis is backspin for the new direction of flight
    top = simulate(path, values={"theta0": math.pi / 2, "phi0": math.pi / 2, "floor": False}, stop_time=3.0)
    assert np.abs(top["Dy"]).min() > 0.999
    forward = top["vx"] > 0
    assert forward[0] and not forward[-1] and np.count_nonzero(np.diff(forward.astype(int))) == 1
    assert np.degrees(top["backspin_angle"][forward]).min() > 170
    assert np.degrees(top["backspin_angle"][~forward]).max() < 10


def test_sixty_seconds_without_floor(fmus):
    r = fly(FullParameters(), 60.0, t_eval=np.linspace(0, 60, 6001), rtol=1e-9, atol=1e-12)
    assert np.abs(np.linalg.norm(r.axis, axis=1) - 1).max() < 1e-10
    assert np.all(np.diff(r.energy) < 0)                                        # air only takes energy
    cs = simulate(fmus[("full", 3)], values={"floor": False}, stop_time=60.0, output_interval=0.5)
    assert np.isfinite(cs["z"]).all() and cs["z"][-1] == pytest.approx(r.position[-1, 2], rel=1e-4)


@pytest.mark.parametrize("version", [2, 3])
def test_wind_changing_every_communication_step(fmus, version):
    rng = np.random.default_rng(1)
    o = Opened(fmus[("full", version)], version, "cs").init(floor=False)
    t, h = 0.0, 0.01
    for _ in range(150):
        wx, wy, wz = rng.normal(scale=3.0, size=3)
        o.set(wind_x=wx, wind_y=wy, wind_z=wz)
        o.do_step(t, h)
        t += h
    assert np.isfinite(o.get("x", "y", "z", "Dx", "spin", "alpha")).all()
    # a constant wind set every step gives the constant-wind flight
    a = Opened(fmus[("full", version)], version, "cs", name="a").init(floor=False)
    t = 0.0
    for _ in range(100):
        a.set(wind_x=2.0, wind_y=0.0, wind_z=0.0)
        a.do_step(t, h)
        t += h
    ref = fly(FullParameters(), 1.0, wind=(2.0, 0.0, 0.0), t_eval=np.arange(101) * 0.01, rtol=DEFAULT_RTOL,
              atol=DEFAULT_ATOL)
    assert a.get("x", "y", "z") == pytest.approx(list(ref.position[-1]), abs=1e-12)


# ---- concurrency ----------------------------------------------------------------

def _flight(args):
    path, m, magnus = args
    r = simulate(path, values={"m": m, "c_magnus": magnus}, stop_time=1.0)
    return np.stack([r["x"], r["y"], r["z"]], 1)


def test_instances_in_threads_and_processes_equal_one_at_a_time(fmus):
    jobs = [(fmus[("full", v)], m, c) for v in (2, 3) for m, c in ((0.0059, 3.0), (0.008, 1.0), (0.004, 5.0))]
    alone = [_flight(j) for j in jobs]
    with ThreadPoolExecutor(4) as pool:
        threads = list(pool.map(_flight, jobs))
    with ProcessPoolExecutor(2) as pool:
        processes = list(pool.map(_flight, jobs))
    for a, b, c in zip(alone, threads, processes):
        assert np.array_equal(a, b) and np.array_equal(a, c)


# ---- portability -----------------------------------------------------------------

@pytest.mark.slow
def test_fmus_need_only_fmpy(fmus, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", "fmpy"],
                   check=True, capture_output=True, timeout=600)
    script = (
        "import sys\n"
        "from fmpy import simulate_fmu\n"
        "from fmpy.validation import validate_fmu\n"
        "for path in sys.argv[1:]:\n"
        "    assert validate_fmu(path) == [], path\n"
        "    r = simulate_fmu(path, stop_time=1.5, output=['x', 'z'])\n"
        "    assert abs(r['z'][-1]) < 1e-6 and r['x'][-1] > 1, path\n"
        "print('portable')\n")
    proc = subprocess.run([str(py), "-c", script, *map(str, fmus.values())], capture_output=True, text=True,
                          cwd=tmp_path, timeout=600, env={"PATH": os.environ["PATH"], "HOME": str(tmp_path)})
    assert proc.returncode == 0 and "portable" in proc.stdout, proc.stderr[-2000:]
    check = subprocess.run([str(py), "-c", "import beermat_fmi"], capture_output=True, cwd=tmp_path)
    assert check.returncode != 0                                   # the package is not there
