"""Every example runs (well under a minute each) and writes its figure."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).parent.parent / "examples"
FIGURES = {"y_of_t": "y_of_t.png", "x_and_z": "x_and_z.png", "orientation": "orientation.png",
           "lambda_fit": "lambda_fit.png", "characteristic_times": "characteristic_times.png",
           "zero_spin": "zero_spin_landing.png", "identify_trajectories": "identify_trajectories.png"}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(FIGURES))
def test_example_writes_its_figure(fmus, tmp_path, name):
    env = dict(os.environ, BEERMAT_FMI_BUILD=str(fmus[("full", 3)].parent))
    start = time.time()
    proc = subprocess.run([sys.executable, str(EXAMPLES / f"{name}.py"), str(tmp_path)], capture_output=True,
                          text=True, env=env, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / FIGURES[name]).stat().st_size > 10_000
    assert time.time() - start < 60


def test_plain_fmpy_example(fmus, tmp_path):
    proc = subprocess.run([sys.executable, str(EXAMPLES / "plain_fmpy.py"), str(fmus[("full", 3)])],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "landed at t = 0.79" in proc.stdout
