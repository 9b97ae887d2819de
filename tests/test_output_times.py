"""simulate(output_times=...): one Co-Simulation flight, one doStep to each time through FMPy.

References: FMPy's own simulate_fmu on the same FMU (the same steps, so the same values bit for bit) and
SciPy's DOP853 on the CasADi right-hand side (tests/oracle.py) for the flights themselves.
"""

import math
import threading
import zipfile

import numpy as np
import pytest

from oracle import TUMBLING, full_reference
from beermat_fmi.runtime.simulate import simulate

pytestmark = pytest.mark.slow      # the slow lane: pytest -m slow (CI runs both lanes)


def _rewrite(src, dst, old: bytes, new: bytes):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            zout.writestr(item, data.replace(old, new) if item.filename == "modelDescription.xml" else data)


def test_simulate_at_output_times_equals_simulate_fmu(fmus, tmp_path):
    path = fmus[("full", 3)]
    times = np.linspace(0.0, 1.0, 26)
    a = simulate(path, output_times=times, values=TUMBLING, wind=(1.0, -0.5, 0.0))
    b = simulate(path, output_interval=0.04, stop_time=1.0, values=TUMBLING, wind=(1.0, -0.5, 0.0),
                 until_landing=False)                    # output_times samples every time asked for
    assert set(a.columns) == set(b.columns)
    for name in a.columns:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        assert a[name].dtype == b[name].dtype
    assert a.summary() == b.summary()
    irregular = [0.0, 0.013, 0.4, 0.41, 1.7, 1.9]
    r = simulate(path, output_times=irregular, outputs=["x", "landed"])
    assert list(r["time"]) == irregular and bool(r["landed"][-1]) and r["x"][-1] == r["x"][-2]
    foreign = tmp_path / "foreign.fmu"                   # any Co-Simulation FMU, not only beermat-fmi's
    _rewrite(path, foreign, b'generationTool="beermat-fmi', b'generationTool="other')
    np.testing.assert_array_equal(simulate(foreign, output_times=irregular, outputs=["x"])["x"], r["x"])
    for kwargs, words in (({"interface": "me"}, "needs interface cs"),
                          ({"wind": [[0, 1, 2, 3], [1, 1, 2, 3]]}, "constant"),
                          ({"output_times": [0.5, 0.2]}, "strictly ascending"),
                          ({"outputs": ["laminar"]}, "is a String"),
                          ({"values": {"m": -1.0}}, "m must be > 0")):
        args = {"fmu": path, "output_times": times, **kwargs}
        with pytest.raises((ValueError, RuntimeError), match=words):
            simulate(args.pop("fmu"), **args)


@pytest.mark.parametrize("version", [2, 3])
def test_output_times_flights_against_scipy(fmus, version):
    for values in ({"rtol": 1e-10, "atol": 1e-12}, {**TUMBLING, "rtol": 1e-10, "atol": 1e-12}):
        r = simulate(fmus[("full", version)], output_times=[0.0, 2.0], values=values,
                     outputs=["t_landing", "x", "y", "vx", "Dz"])
        flight, landing = full_reference(values, 2.0)
        assert landing is not None and r["t_landing"][-1] == pytest.approx(landing, abs=1e-9)
        for name in ("x", "y", "vx", "Dz"):
            assert r[name][-1] == pytest.approx(float(flight[name][-1]), abs=1e-7), name


@pytest.mark.parametrize("version", [2, 3])
def test_rows_after_a_terminal_landing_repeat_the_landing(fmus, version):
    times = np.linspace(0.0, 2.0, 21)
    for flag in (True, False):
        r = simulate(fmus[("full", version)], output_times=times, values={"terminate_on_landing": flag},
                     outputs=["x", "landed", "t_landing"])
        after = times > r["t_landing"][-1]
        assert r["landed"][after].all() and np.all(r["x"][after] == r["x"][-1]) and 0.7 < r["t_landing"][-1] < 0.9


def test_threads_fly_at_once(fmus):
    from beermat_fmi.runtime.sweep import orientation_throws
    throws = orientation_throws(4, seed=3)
    times = [0.0, 0.5, 1.0]
    alone = [simulate(fmus[("full", 3)], output_times=times, values=t, outputs=["x", "y", "Dz"]) for t in throws]
    results = [None] * len(throws)

    def work(i):
        results[i] = simulate(fmus[("full", 3)], output_times=times, values=throws[i], outputs=["x", "y", "Dz"])
    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(throws))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(alone, results):
        for name in ("x", "y", "Dz"):
            np.testing.assert_array_equal(a[name], b[name])


def test_a_flat_start_from_axis_and_omega_flies_in_the_fmu(fmus):
    """A flat disk (D = e_z, singular in the z chart) with any angular velocity, given to the FMU
    through z_chart_initial_conditions: the FMU starts with that D and spin and tilts along omega x D."""
    from beermat_fmi.model.charts import z_chart_initial_conditions
    D, omega = np.array([0.0, 0.0, 1.0]), np.array([3.0, -4.0, 60.0])
    ic = z_chart_initial_conditions(D, omega)
    h = 1e-5
    r = simulate(fmus[("full", 3)], output_times=[0.0, h], values={**ic, "rtol": 1e-10, "atol": 1e-12},
                 outputs=["Dx", "Dy", "Dz", "spin"])
    d0, d1 = np.array([r["Dx"], r["Dy"], r["Dz"]]).T
    assert np.allclose(d0, D, atol=1e-15) and r["spin"][0] == pytest.approx(omega @ D, rel=1e-12)
    assert np.allclose((d1 - D) / h, np.cross(omega, D), rtol=1e-3, atol=1e-3)


def test_bad_throws_of_a_sweep_fail_alone_with_the_fmus_message(fmus):
    from beermat_fmi.runtime.sweep import sweep
    bad = {1: ({"m": -1.0}, "m must be > 0"), 2: ({"theta0": math.nan}, "theta0 must be finite"),
           3: ({"laminar": "bogus"}, "unknown laminar 'bogus'"), 4: ({"solver": "RK4"}, "unknown solver 'RK4'"),
           5: ({"z0": -0.1}, "beyond the stop event"), 6: ({"rtol": 0.0}, "rtol must be >= 1e-12"),
           7: ({"floor": "maybe"}, "floor is Boolean"), 8: ({"c_dyn": "x"}, "c_dyn takes a number")}
    throws = [{}] + [t for t, _ in bad.values()] + [{}]
    rows = sweep(throws, fmus[("full", 3)], stop_time=1.0, scheduler="serial")
    for j, (_, words) in bad.items():
        assert rows[j]["error"] is not None and words in rows[j]["error"], (j, rows[j]["error"])
        assert rows[j]["landing_x"] is None
    assert rows[0]["error"] is None and rows[-1]["error"] is None
    assert {k: v for k, v in rows[0].items() if k != "throw"} == {k: v for k, v in rows[-1].items() if k != "throw"}


def test_halving_time_of_an_exponential_decay():
    from beermat_fmi.runtime.simulate import halving_time
    lam = 3.7
    t = np.linspace(0.0, 1.0, 201)
    assert halving_time(t, 0.8 * np.exp(-lam * t)) == pytest.approx(math.log(2) / lam, rel=1e-4)
    t2 = np.array([0.0, 0.1, 0.2])
    assert halving_time(t2, [1.0, 0.8, 0.4]) == pytest.approx(0.1 + 0.1 * 0.3 / 0.4)   # linear in the step
    assert halving_time(t2, [1.0, 0.9, 0.8]) is None and halving_time(t2, [0.0, 0.0, 0.0]) is None
