"""simulate and sweep for any FMU: a user's FMUs (no disk contract) through the command line, against SciPy on
the same equations in NumPy and the bouncing ball's closed form."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
G = 9.81


def run(*args, cwd):
    return subprocess.run([sys.executable, "-m", "beermat_fmi", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600)


@pytest.fixture(scope="module")
def user_fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("user-fmus")
    for name in ("own_model_vdp.py", "own_model_bouncing_ball.py"):
        proc = run("build", "--model", f"{EXAMPLES / name}:model", "--out", str(out), "--fmi-version", "3",
                   "--platforms", "native", cwd=out)
        assert proc.returncode == 0, proc.stderr
    return {"vdp": out / "VanDerPol-fmi3.fmu", "ball": out / "BouncingBall-fmi3.fmu"}


def vdp_end(mu, x0=2.0, t_end=3.0):
    sol = solve_ivp(lambda _, y: [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]], (0, t_end), [x0, 0.0], method="DOP853",
                    rtol=1e-12, atol=1e-12)
    return sol.y[:, -1]


@pytest.mark.slow
def test_simulate_a_users_fmu_reports_its_final_outputs(user_fmus, tmp_path):
    tight = ["--set", "rtol=1e-10", "--set", "atol=1e-12"]
    proc = run("simulate", str(user_fmus["vdp"]), "--set", "mu=5", "--set", "x=1.5", *tight, "--stop-time", "3",
               "--json", "--plot", str(tmp_path / "vdp.png"), "--outputs", "x,v", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert [summary["final"]["x"], summary["final"]["v"]] == pytest.approx(vdp_end(5.0, 1.5), abs=1e-7)
    assert summary["stop_time"] == 3.0 and summary["events"] == []
    import matplotlib.image
    assert matplotlib.image.imread(tmp_path / "vdp.png").ndim == 3
    text = run("simulate", str(user_fmus["vdp"]), "--set", "mu=5", "--stop-time", "1", cwd=tmp_path)
    assert text.returncode == 0 and "recorded 501 samples up to t = 1 s" in text.stdout and "  x = " in text.stdout
    bad = run("simulate", str(user_fmus["vdp"]), "--outputs", "x,w", cwd=tmp_path)
    assert bad.returncode == 2 and "unknown output(s) w" in bad.stderr
    for option, what in ((["--rpm", "5000,0"], "rpm needs a disk FMU"), (["--preset", "cd"], "a preset needs a disk FMU"),
                         (["--csv", "f.csv"], "a flight file needs a disk FMU")):
        bad = run("simulate", str(user_fmus["vdp"]), "--stop-time", "0.1", *option, cwd=tmp_path)
        assert bad.returncode == 2 and what in bad.stderr, bad.stderr


@pytest.mark.slow
def test_simulate_a_users_fmu_in_model_exchange_lists_its_events(user_fmus, tmp_path):
    proc = run("simulate", str(user_fmus["ball"]), "--interface", "me", "--stop-time", "1.2", "--tolerance", "1e-10",
               "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    events = json.loads(proc.stdout)["events"]
    first = math.sqrt(2 * 1.0 / G)                                  # the drop from 1 m, then rebounds at 0.7 v
    second = first + 2 * 0.7 * G * first / G
    assert events[:2] == pytest.approx([first, second], abs=1e-6)


@pytest.mark.slow
def test_sweep_over_a_parameter_of_a_users_fmu(user_fmus, tmp_path):
    mus = np.linspace(0.5, 20.0, 4)
    proc = run("sweep", "--fmu", str(user_fmus["vdp"]), "--vary", "mu=0.5:20:4", "--set", "rtol=1e-10",
               "--set", "atol=1e-12", "--stop-time", "3", "--scheduler", "serial", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for row, mu in zip(json.loads(proc.stdout)["rows"], mus):
        assert row["mu"] == pytest.approx(mu) and [row["final_x"], row["final_v"]] == pytest.approx(vdp_end(mu),
                                                                                                    abs=1e-6)
    gone = run("sweep", "--fmu", str(user_fmus["vdp"]), "--vary", "mu=1:2:2", "--backend", "batch", cwd=tmp_path)
    assert gone.returncode == 2 and "invalid choice: 'batch'" in gone.stderr
    (tmp_path / "throws.csv").write_text("mu,x\n1.0,1.0\n2.0,1.5\n")
    table = run("sweep", "--fmu", str(user_fmus["vdp"]), "--table", "throws.csv", "--stop-time", "3", "--set",
                "rtol=1e-10", "--set", "atol=1e-12", "--scheduler", "serial", "--out", "rows.csv", cwd=tmp_path)
    assert table.returncode == 0, table.stderr
    lines = (tmp_path / "rows.csv").read_text().splitlines()
    header = lines[0].split(",")
    second = dict(zip(header, lines[2].split(",")))
    assert float(second["final_x"]) == pytest.approx(vdp_end(2.0, 1.5)[0], abs=1e-6)
    missing = run("sweep", "--fmu", str(user_fmus["vdp"]), "--scheduler", "serial", cwd=tmp_path)
    assert missing.returncode == 2 and "this is no disk FMU: give the values to vary" in missing.stderr


def test_a_file_that_is_no_fmu_is_named_in_one_line(tmp_path):
    """simulate and sweep of an empty file, a non-zip and a zip without modelDescription.xml: exit 2, one line."""
    import zipfile
    (tmp_path / "empty.fmu").write_bytes(b"")
    (tmp_path / "garbage.fmu").write_bytes(b"not a zip")
    (tmp_path / "a.csv").write_text("t,x\n0,1\n")
    with zipfile.ZipFile(tmp_path / "nomd.fmu", "w") as z:
        z.writestr("x.txt", "hi")
    for name, what in (("empty.fmu", "an empty file"), ("garbage.fmu", "not a zip archive"),
                       ("a.csv", "not a zip archive"), ("nomd.fmu", "the zip archive holds no modelDescription.xml")):
        for command in (["simulate", name], ["sweep", "--fmu", name, "--scheduler", "serial"]):
            proc = run(*command, cwd=tmp_path)
            assert proc.returncode == 2 and proc.stderr.count("\n") == 1, (command, proc.stderr)
            assert f"{name} is not an FMU: {what}" in proc.stderr and "Traceback" not in proc.stderr
