import json
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_check_command_json(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "beermat_fmi", "check", "--json"],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["passed"] is True
    names = [c["name"] for c in report["checks"]]
    assert any("Euler-Lagrange" in n for n in names) and len(names) >= 20
    assert all(c["passed"] for c in report["checks"])


def test_help_and_unknown_command(tmp_path):
    def run(*args):
        return subprocess.run([sys.executable, "-m", "beermat_fmi", *args], capture_output=True,
                              text=True, cwd=tmp_path)
    out = run("--help")
    assert out.returncode == 0 and "check" in out.stdout
    bad = run("fly-away")
    assert bad.returncode == 2 and "invalid choice" in bad.stderr


@pytest.mark.slow
def test_build_command_writes_valid_fmus(tmp_path):
    from fmpy.validation import validate_fmu
    proc = subprocess.run([sys.executable, "-m", "beermat_fmi", "build", "--out", str(tmp_path / "out"),
                           "--model", "effective", "--fmi-version", "3", "--json"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    paths = json.loads(proc.stdout)["fmus"]
    assert [p.split("/")[-1] for p in paths] == ["BeerMatEffective-fmi3.fmu"]
    assert validate_fmu(paths[0]) == []
    bad = subprocess.run([sys.executable, "-m", "beermat_fmi", "build", "--fmi-version", "4"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and "invalid choice: '4'" in bad.stderr


def test_version_is_the_projects(tmp_path):
    import tomllib
    from pathlib import Path
    proc = subprocess.run([sys.executable, "-m", "beermat_fmi", "--version"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)        # not in the source tree: the installed package
    version = tomllib.loads((Path(__file__).parent.parent / "pyproject.toml").read_text())["project"]["version"]
    assert proc.returncode == 0 and proc.stdout.strip() == f"beermat-fmi {version}"
