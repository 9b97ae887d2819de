"""Nothing left behind: the temporary folder and the user's cache are as they were."""

import pytest


@pytest.mark.slow
def test_a_sweep_leaves_the_temporary_folder_as_it_found_it(build_dir, tmp_path):
    import os
    import subprocess
    import sys

    scratch = tmp_path / "tmp"                     # the temp folder of the sweep's processes, to be left empty
    scratch.mkdir()
    code = ("from beermat_fmi.runtime.sweep import sweep, orientation_throws\n"
            "if __name__ == '__main__':\n"
            "    for scheduler in ('serial', None):\n"
            "        rows = sweep(orientation_throws(3), 'full', scheduler=scheduler, stop_time=0.5, n_workers=1)\n"
            "        assert len(rows) == 3 and all(r['error'] is None for r in rows)\n"
            "    from dask.distributed import Client\n"          # a cluster of one's own, closed, its scratch
            "    from beermat_fmi.runtime.sweep import local_cluster\n"   # left to the end of the process
            "    cluster = local_cluster(1)\n"
            "    client = Client(cluster)\n"
            "    assert len(sweep(orientation_throws(2), 'full', scheduler=cluster.scheduler_address, "
            "stop_time=0.5)) == 2\n"
            "    client.close()\n"
            "    cluster.close()\n")
    # run outside the source tree, so that the installed package is imported
    (tmp_path / "sweep_twice.py").write_text(code)           # a LocalCluster's workers import the script
    proc = subprocess.run([sys.executable, "sweep_twice.py"], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path, env={**os.environ, "TMPDIR": str(scratch)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert list(scratch.iterdir()) == []     # no extracted FMU, no sweep folder, no Dask dask-scratch-space


def test_the_tests_never_write_into_the_users_cache():
    from pathlib import Path

    from beermat_fmi.fmu_build.compiler import cache_dir
    home_cache = Path.home() / ".cache" / "beermat-fmi"
    assert home_cache not in cache_dir().parents and cache_dir() != home_cache


def test_a_dropped_throw_runner_removes_its_extraction_at_once(build_dir):
    """Dropped, a ThrowRunner goes by reference counting (no cycle through its logger), so its extraction
    goes too, also in a pool process that is terminated right after (no garbage collection to wait for)."""
    import gc
    import os

    from beermat_fmi.runtime.sweep import ThrowRunner
    gc.disable()
    try:
        runner = ThrowRunner(str(build_dir / "BeerMat-fmi3.fmu"), 0.5)
        assert runner.run({})["error"] is None
        folder = runner._dir
        assert os.path.isdir(folder)
        del runner
        assert not os.path.exists(folder)
    finally:
        gc.enable()
    closed = ThrowRunner(str(build_dir / "BeerMat-fmi2.fmu"), 0.5)
    closed.close()
    closed.close()                                           # twice: nothing left to do
    assert not os.path.exists(closed._dir)
