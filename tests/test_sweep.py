"""Sweeps of many throws: serial, on a Dask cluster, equal to single flights, the summary."""

import csv
import math

import numpy as np
import pytest

from beermat_fmi.runtime.simulate import simulate
from beermat_fmi.runtime.sweep import GUIDED_SHARE, SMALLEST_SHARE, _batches, orientation_throws, sweep, write_table


@pytest.mark.parametrize("n, workers", [(60000, 2), (81, 1), (5, 4), (1, 2)])
def test_guided_batches_cover_every_throw_once_in_order_and_shrink(n, workers):
    throws = list(range(n))
    batches = _batches(throws, None, workers)
    assert [x for _, batch in batches for x in batch] == throws
    assert all(start == batch[0] for start, batch in batches)
    sizes = [len(batch) for _, batch in batches]
    smallest = -(-n // (workers * SMALLEST_SHARE))
    assert sizes[0] == max(smallest, -(-n // (workers * GUIDED_SHARE)))     # a share of all at first
    assert all(a >= b for a, b in zip(sizes, sizes[1:]))                   # then smaller and smaller
    assert all(s >= smallest for s in sizes[:-1])
    if n >= 1000:
        assert sizes[-2] * workers * SMALLEST_SHARE < 1.1 * n               # the last ones small
    fixed = [len(b) for _, b in _batches(throws, 7, workers)]                # batch_size: that size
    assert fixed[:-1] == [7] * (len(fixed) - 1) and 0 < fixed[-1] <= 7 and sum(fixed) == n


@pytest.mark.slow
def test_sweep_serial_vs_local_cluster_two_workers(build_dir, tmp_path):
    throws = orientation_throws(60, seed=3) + [{"m": -1.0}] + orientation_throws(20, seed=4)
    serial = sweep(throws, stop_time=1.0, scheduler="serial", batch_size=7)
    dask2 = sweep(throws, stop_time=1.0, n_workers=2, batch_size=7)
    dask1 = sweep(throws, stop_time=1.0, n_workers=1)      # guided batch sizes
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
    tilt = np.array([r["final_tilt_deg"] for r in rows])
    vh = np.array([r["final_vh"] for r in rows])
    converged = tilt < 10
    assert converged.mean() > 0.9
    # the exceptions: the disk lost its forward speed (falls nearly vertically, the backspin
    # axis -e_z x v_h is undefined), or it converges more slowly (near topspin): by 12 s
    slow = [t for t, c, v in zip(throws, converged, vh) if not c and v >= 1.0]
    assert all(v < 1.0 for c, v in zip(converged, vh) if not c and v < 1.0)
    later = sweep(slow, stop_time=12.0, common={"floor": False}, scheduler="serial") if slow else []
    assert all(r["final_tilt_deg"] < 10 for r in later)


@pytest.mark.slow
def test_sweep_on_an_existing_scheduler(build_dir, tmp_path):
    import dask
    from dask.distributed import LocalCluster
    throws = orientation_throws(12, seed=7)
    with dask.config.set({"temporary-directory": str(tmp_path)}), \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                         local_directory=str(tmp_path)) as cluster:       # its scratch in pytest's folder
        remote = sweep(throws, stop_time=1.0, scheduler=cluster.scheduler_address, batch_size=5)
    assert cluster.scheduler_address.startswith("tcp://")
    assert remote == sweep(throws, stop_time=1.0, scheduler="serial")


@pytest.mark.slow
def test_sweep_on_a_client_of_ones_own_leaves_it_open(build_dir, tmp_path):
    import shutil
    import dask
    from dask.distributed import Client, LocalCluster
    from beermat_fmi.runtime.fmu_files import fmu_path
    throws = orientation_throws(10, seed=8)
    other = tmp_path / "other.fmu"
    shutil.copy(fmu_path("full", 2), other)
    with dask.config.set({"temporary-directory": str(tmp_path)}), \
            LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                         local_directory=str(tmp_path)) as cluster, Client(cluster) as client:
        first = sweep(throws, stop_time=1.0, scheduler=client)
        again = sweep(throws, stop_time=1.0, scheduler=client)
        fmi2 = sweep(throws, other, stop_time=1.0, scheduler=client)    # another FMU on the same client
        assert client.status == "running"                               # left open
    assert first == again == sweep(throws, stop_time=1.0, scheduler="serial")
    assert fmi2 == sweep(throws, other, stop_time=1.0, scheduler="serial")


@pytest.mark.parametrize("scheduler", [3, object(), ["tcp://x"]])
def test_a_scheduler_of_another_kind_is_refused_before_any_work(scheduler):
    with pytest.raises(ValueError, match="scheduler: None, 'serial', a scheduler's address or a dask"):
        sweep([{}], "no-such.fmu", scheduler=scheduler)


def test_sweep_summary_counts_backspin_within_ten_degrees_of_the_flown_throws():
    from beermat_fmi.runtime.sweep import summary
    rows = [{"error": "", "final_tilt_deg": 9.9}, {"error": "", "final_tilt_deg": 10.1},
            {"error": "m must be > 0", "final_tilt_deg": float("nan")}, {"error": "m must be > 0", "final_tilt_deg": 0.0}]
    assert summary(rows) == {"throws": 4, "failed": 2, "backspin_fraction": 0.5, "errors": ["m must be > 0"]}
    assert summary([])["backspin_fraction"] == 0.0


def test_the_removed_batch_backend_is_named_before_any_work():
    from beermat_fmi.runtime.sweep import sweep
    with pytest.raises(ValueError, match="the batch backend was removed .* use backend 'auto' or 'fmpy'"):
        sweep([{}], "/no/such.fmu", backend="batch")
    with pytest.raises(ValueError, match="unknown backend 'fast'; valid: auto, fmpy"):
        sweep([{}], "/no/such.fmu", backend="fast")
    with pytest.raises(ValueError, match="each throw must be a dict of start values by name, got 5"):
        sweep([{}, 5], "/no/such.fmu")


@pytest.mark.slow
def test_a_serial_sweep_flies_the_fmu_a_path_holds_now(build_dir, tmp_path):
    """An FMU rebuilt (here: replaced) at the same path is flown as it is now, not as extracted before."""
    import shutil
    from beermat_fmi.runtime.fmu_files import fmu_path
    path = tmp_path / "model.fmu"
    shutil.copy(fmu_path("full", 3), path)
    full = sweep([{}], path, stop_time=0.5, scheduler="serial")
    shutil.copy(fmu_path("effective", 3), path)
    now = sweep([{}], path, stop_time=0.5, scheduler="serial")
    assert now == sweep([{}], fmu_path("effective", 3), stop_time=0.5, scheduler="serial") != full


@pytest.mark.parametrize("version", [2, 3])
def test_the_runner_reads_what_fmpys_own_calls_read(fmus, version):
    """ThrowRunner's prepared low-level calls (value-reference arrays made once) against FMPy's convenience
    methods on an instance of its own: the same landing, position, velocity, tilt and spin bit for bit, over
    throws that set different parameters, FMI 2 and 3; and, sampled every 0.1 s, the same tilts at every
    sample (its last one, and the time the tilt halves, from them)."""
    import shutil

    from fmpy import extract, instantiate_fmu, read_model_description

    from beermat_fmi.runtime.sweep import ThrowRunner
    path = str(fmus[("full", version)])
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = extract(path)
    fmu = instantiate_fmu(unzipdir, md, "CoSimulation")
    runner, sampled = ThrowRunner(path, 1.5), ThrowRunner(path, 1.5, 0.1)
    set_reals, get_reals = (fmu.setReal, fmu.getReal) if version == 2 else (fmu.setFloat64, fmu.getFloat64)
    names = ["t_landing", "x", "y", "vx", "vy", "backspin_angle", "spin"]
    def start(throw):
        fmu.reset()
        set_reals([vr[n] for n in throw], list(throw.values()))
        if version == 2:
            fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()

    halved = 0
    try:
        for throw in orientation_throws(3, seed=2) + [{"vx0": 3.1, "dpsi0": 20.0, "z0": 0.7, "m": 0.004}]:
            start(throw)
            fmu.doStep(0.0, 1.5)
            t_land, x, y, vx, vy, _, spin = get_reals([vr[n] for n in names])
            row = runner.run(throw)
            assert row["error"] is None and bool(fmu.getBoolean([vr["landed"]])[0])
            assert (row["landing_time"], row["landing_x"], row["landing_y"]) == (t_land, x, y)
            assert (row["final_vh"], row["final_spin"]) == (float(np.hypot(vx, vy)), spin)
            start(throw)
            times, tilts = np.linspace(0.0, 1.5, 16), [get_reals([vr["backspin_angle"]])[0]]
            for t0, t1 in zip(times[:-1], times[1:]):
                fmu.doStep(t0, t1 - t0)
                tilts.append(get_reals([vr["backspin_angle"]])[0])
            row = sampled.run(throw)
            assert row["final_tilt_deg"] == math.degrees(tilts[-1])
            half = next((k for k, a in enumerate(tilts) if a <= tilts[0] / 2), None)
            if half is None:
                assert row["t_tilt_halved"] is None
            else:
                assert times[half - 1] <= row["t_tilt_halved"] <= times[half]
            halved += half is not None
        assert halved >= 2
    finally:
        sampled.close()
        runner.close()
        fmu.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)
