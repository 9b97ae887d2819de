"""The runtime toolkit: simulate, rpm throws, predict, sweeps, lambda fit, CLI end to end."""

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from beermat_fmi.fmu_build.interface import DEFAULT_ATOL, DEFAULT_RTOL

from beermat_fmi.identify import fit_lambda, fit_paper_lambda, paper_flights
from beermat_fmi.integrate import fly
from beermat_fmi.model import FullParameters, ParameterError
from beermat_fmi.predict import prediction_table, tau_max, throw_decay_rate
from beermat_fmi.simulate import simulate
from beermat_fmi.sweep import orientation_throws, sweep, write_table
from beermat_fmi.throws import rpm_to_throw


@pytest.fixture
def build_dir(fmus, monkeypatch):
    folder = fmus[("full", 3)].parent
    monkeypatch.setenv("BEERMAT_FMI_BUILD", str(folder))
    return folder


def test_rpm_reproduces_every_row_of_the_papers_set_table():
    from importlib import resources
    with resources.files("beermat_fmi").joinpath("data", "paper_flight_sets.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 11
    for row in rows:
        v0, w0 = rpm_to_throw(float(row["u_l_rpm"]), float(row["u_r_rpm"]))
        assert round(v0, 1) == pytest.approx(float(row["v0_m_per_s"]), abs=0.051), row["set"]
        assert round(w0, 1) == pytest.approx(float(row["omega0_rad_per_s"]), abs=0.051), row["set"]
        assert round(v0 / w0, 2) == pytest.approx(float(row["v0_over_omega0_m"]), abs=0.0051), row["set"]


def test_simulate_matches_the_toolkit_and_reports_the_landing(build_dir):
    r = simulate("full", values={"floor": True}, stop_time=1.2)
    ref = fly(FullParameters(), 1.2, floor=True, rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL)
    assert r.landing_time == pytest.approx(ref.landing_time, abs=1e-8)
    assert r.landing_point == pytest.approx(tuple(ref.position[-1, :2]), abs=1e-8)
    s = r.summary()
    assert 0.2 < s["tau"] < 0.6 and s["final_tilt"] == pytest.approx(r["backspin_angle"][-1])
    assert r["time"][1] == pytest.approx(0.002)            # the paper's 500 fps by default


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


def test_predict_against_the_effective_theory():
    from beermat_fmi.model import disk
    d = disk("beer_mat")
    # tau_max = log 2 m / (rho pi r^3 lambda0) by hand
    assert tau_max(d) == pytest.approx(math.log(2) * 0.0059 / (1.25 * math.pi * 0.053 ** 3 * 12.4), rel=1e-12)
    lam = throw_decay_rate(d, 2.6, 49.4)
    assert math.log(2) / lam < tau_max(d)                 # a throw with v0 > 0 is less stable
    table = {row["disk"]: row["tau_max"] for row in prediction_table()}
    assert table["discus"] > table["cd"] > table["beer_mat"] > table["playing_card"]
    with pytest.raises(ValueError, match="lambda0 must be > 0"):
        tau_max(d, lambda0=-1.0)


def test_lambda_fit_reproduces_the_paper_to_its_printed_digits():
    fit = fit_paper_lambda()
    assert (round(fit.lambda0, 1), round(fit.lambda0_err, 1)) == (12.4, 1.5)
    assert (round(fit.lambda1, 1), round(fit.lambda1_err, 1)) == (10.7, 0.7)
    ratio, lam, err = paper_flights("rpm")
    # the same linear least squares by numpy
    k, A = 1.25 * 0.053 / 0.0059, math.pi * 0.053 ** 2
    M = np.stack([k * ratio ** 2, k * A * np.ones_like(ratio)], 1)
    sol = np.linalg.lstsq(M, lam, rcond=None)[0]
    assert (fit.lambda1, fit.lambda0) == pytest.approx(tuple(sol), rel=1e-7)
    with pytest.raises(ValueError, match="at least 3 flights"):
        fit_lambda([0.1, 0.2], [1.0, 2.0])


@pytest.mark.slow
def test_sweep_serial_vs_local_cluster_two_workers(build_dir, tmp_path):
    throws = orientation_throws(60, seed=3) + [{"m": -1.0}] + orientation_throws(20, seed=4)
    serial = sweep(throws, stop_time=1.0, scheduler="serial", batch_size=7)
    dask2 = sweep(throws, stop_time=1.0, n_workers=2, batch_size=7)
    dask1 = sweep(throws, stop_time=1.0, n_workers=1, batch_size=13)
    assert serial == dask2 == dask1                        # independent of workers and batches
    bad = serial[60]
    assert bad["error"] and "m must be > 0" in bad["error"] and bad["landing_time"] is None
    assert all(r["error"] is None for i, r in enumerate(serial) if i != 60)   # the sweep went on
    out = write_table(serial, tmp_path / "sweep.csv")
    rows = list(csv.DictReader(open(out)))
    assert len(rows) == len(throws) and rows[0]["throw"] == "0"
    with pytest.raises(ValueError, match="unknown table format"):
        write_table(serial, tmp_path / "sweep.xlsx")


@pytest.mark.slow
def test_sweep_rows_equal_single_simulations(build_dir):
    throws = orientation_throws(3, seed=5)
    rows = sweep(throws, stop_time=1.5, scheduler="serial")
    for t, row in zip(throws, rows):
        r = simulate("full", values=t, stop_time=1.5)
        # one communication step against 2 ms steps: equal to the solver's tolerance
        assert row["landing_time"] == pytest.approx(r.landing_time, abs=1e-7)
        assert row["landing_x"] == pytest.approx(r.landing_point[0], abs=1e-6)


@pytest.mark.slow
def test_thousand_random_orientations_end_in_backspin(build_dir):
    throws = orientation_throws(1000, seed=2)
    rows = sweep(throws, stop_time=6.0, common={"floor": False}, n_workers=2)
    tilt = np.degrees([r["final_tilt"] for r in rows])
    vh = np.array([r["final_vh"] for r in rows])
    converged = tilt < 10
    assert converged.mean() > 0.9
    # the exceptions: the disk lost its forward speed (falls nearly vertically, the backspin
    # axis -e_z x v_h is undefined), or it converges more slowly (near topspin): by 12 s
    slow = [t for t, c, v in zip(throws, converged, vh) if not c and v >= 1.0]
    assert all(v < 1.0 for c, v in zip(converged, vh) if not c and v < 1.0)
    later = sweep(slow, stop_time=12.0, common={"floor": False}, scheduler="serial") if slow else []
    assert all(np.degrees(r["final_tilt"]) < 10 for r in later)


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "beermat_fmi", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


@pytest.mark.slow
def test_cli_simulate_predict_identify_sweep(build_dir, tmp_path):
    r = _cli("simulate", "--json", "--set", "c_magnus=2", "--rpm", "5000,0", "--plot", "p.png", "--csv", "f.csv",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert {"landing_time", "landing_x", "landing_y", "tau", "final_tilt"} <= set(s)
    assert (tmp_path / "p.png").stat().st_size > 10_000 and (tmp_path / "f.csv").exists()
    r = _cli("predict", "--json", "--preset", "cd", "--v0", "5", "--omega0", "60", cwd=tmp_path)
    p = json.loads(r.stdout)
    assert r.returncode == 0 and p["disk"] == "cd" and p["tau"] < p["tau_max"]
    r = _cli("predict", "--all", "--json", cwd=tmp_path)
    assert len(json.loads(r.stdout)["predictions"]) == 5
    r = _cli("identify", "lambda", "--json", cwd=tmp_path)
    lam = json.loads(r.stdout)
    assert set(lam) >= {"lambda0", "lambda0_err", "lambda1", "lambda1_err"} and round(lam["lambda0"], 1) == 12.4
    r = _cli("sweep", "--orientations", "20", "--scheduler", "serial", "--out", "s.csv", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["throws"] == 20 and (tmp_path / "s.csv").exists()
    bad = _cli("simulate", "--set", "mass=1", cwd=tmp_path)
    assert bad.returncode == 2 and "unknown parameter 'mass'" in bad.stderr
    bad = _cli("predict", "--preset", "coaster", cwd=tmp_path)
    assert bad.returncode == 2 and "unknown disk preset 'coaster'" in bad.stderr
    bad = _cli("simulate", "--rpm", "fast", cwd=tmp_path)
    assert bad.returncode == 2 and "--rpm takes UL,UR" in bad.stderr


@pytest.mark.slow
def test_cli_demo_writes_plots(fmus, tmp_path):
    import shutil
    build = tmp_path / "build"
    build.mkdir()
    for p in fmus.values():
        shutil.copy(p, build / p.name)
    r = _cli("demo", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["flights"]["CS"]["landing_time"] == pytest.approx(report["flights"]["ME"]["landing_time"], abs=1e-5)
    assert round(report["lambda"]["lambda1"], 1) == 10.7
    for plot in report["plots"]:
        assert (tmp_path / plot).stat().st_size > 10_000


def test_readme_variables_table_is_current(fmus):
    from pathlib import Path
    from beermat_fmi.docs import section, variables_markdown
    readme = Path(__file__).parent.parent / "README.md"
    assert section(readme) == variables_markdown([fmus[("full", 3)], fmus[("effective", 3)]]).strip(), \
        "the README's FMU variables are stale: run python3 -m beermat_fmi.docs README.md"


@pytest.mark.slow
def test_sweep_on_an_existing_scheduler(build_dir):
    from dask.distributed import LocalCluster
    throws = orientation_throws(12, seed=7)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = sweep(throws, stop_time=1.0, scheduler=cluster.scheduler_address, batch_size=5)
    assert cluster.scheduler_address.startswith("tcp://")
    assert remote == sweep(throws, stop_time=1.0, scheduler="serial")


@pytest.mark.slow
def test_a_sweep_leaves_the_temporary_folder_as_it_found_it(build_dir, tmp_path):
    import glob
    import subprocess
    import sys
    import tempfile

    def ours():
        tmp = tempfile.gettempdir()
        return set(glob.glob(f"{tmp}/*/modelDescription.xml")) | set(glob.glob(f"{tmp}/beermat-sweep-*"))
    before = ours()
    code = ("from beermat_fmi.sweep import sweep, orientation_throws\n"
            "rows = sweep(orientation_throws(3), 'full', scheduler='serial', stop_time=0.5)\n"
            "assert len(rows) == 3 and all(r['error'] is None for r in rows)\n")
    # run outside the source tree, so that the installed package is imported
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert ours() - before == set()


def test_the_tests_never_write_into_the_users_cache():
    from pathlib import Path

    from beermat_fmi.fmu_build.compiler import cache_dir
    home_cache = Path.home() / ".cache" / "beermat-fmi"
    assert home_cache not in cache_dir().parents and cache_dir() != home_cache


def test_start_values_are_coerced_to_the_variables_type():
    from types import SimpleNamespace
    from beermat_fmi.simulate import coerce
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


def test_sweep_summary_counts_backspin_within_ten_degrees_of_the_flown_throws():
    from beermat_fmi.sweep import summary
    rows = [{"error": "", "final_tilt": np.radians(9.9)}, {"error": "", "final_tilt": np.radians(10.1)},
            {"error": "m must be > 0", "final_tilt": float("nan")}, {"error": "m must be > 0", "final_tilt": 0.0}]
    assert summary(rows) == {"throws": 4, "failed": 2, "backspin_fraction": 0.5, "errors": ["m must be > 0"]}
    assert summary([])["backspin_fraction"] == 0.0
