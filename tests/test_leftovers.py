"""Nothing left behind: the temporary folder and the user's cache are as they were."""

import pytest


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
