"""check --model: a model's generated C against its CasADi description; a wrong line planted into the
generated sources fails the item it belongs to (and the command)."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from beermat_fmi.fmu_build.fmu import load_interface, write_sources
from beermat_fmi.fmu_build.verify import verify

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
VDP = f"{EXAMPLES / 'own_model_vdp.py'}:model"


def run(*args, cwd):
    return subprocess.run([sys.executable, "-m", "beermat_fmi", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600)


def sources_with(model: str, tmp_path: Path, function: str, mutate) -> Path:
    """The model's generated sources with the CasADi function `function`'s body changed by mutate(body)."""
    itf = load_interface(model)
    src = tmp_path / "sources"
    src.mkdir()
    write_sources(itf, 3, src)
    path = src / f"{itf.identifier}_casadi.c"
    code = path.read_text()
    name = re.search(rf"/\* {function}:.*\*/\nstatic int (casadi_f\d+)\(", code).group(1)
    start = code.index(f"static int {name}(")
    end = code.index("\n}\n", start)
    body = code[start:end]
    changed = mutate(body)
    assert changed != body, "the mutation changed nothing"
    path.write_text(code[:start] + changed + code[end:])
    return src


def by_name(checks):
    return {c.name: c for c in checks}


def test_the_van_der_pol_models_generated_code_passes_check(tmp_path):
    proc = run("check", "--model", VDP, "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["passed"] and len(report["checks"]) == 8
    assert {c["name"] for c in report["checks"]} >= {"right-hand side", "Jacobian df/dx (CasADi)",
                                                      "directional derivative J v", "adjoint derivative v^T J"}


def _plus_for_minus(body: str) -> str:
    """The last subtraction of the function made an addition."""
    i = body.rindex("-a")
    return body[:i] + "+" + body[i + 1:]


def test_a_wrong_line_in_the_generated_rhs_fails_check(tmp_path):
    src = sources_with(VDP, tmp_path, "VanDerPol_rhs0", _plus_for_minus)
    checks = by_name(verify(VDP, sources=src))
    assert not checks["right-hand side"].passed
    assert not checks["Jacobian df/dx (central differences of the C rhs)"].passed
    assert checks["Jacobian df/dx (CasADi)"].passed and checks["outputs"].passed
    proc = run("check", "--model", VDP, "--sources", str(src), cwd=tmp_path)
    assert proc.returncode == 1 and "FAILED" in proc.stdout and "failed: right-hand side" in proc.stdout


def test_a_wrong_line_in_the_generated_jacobian_fails_check(tmp_path):
    src = sources_with(VDP, tmp_path, "VanDerPol_jac0", _plus_for_minus)
    checks = by_name(verify(VDP, sources=src))
    assert checks["right-hand side"].passed
    assert not checks["Jacobian df/dx (CasADi)"].passed


@pytest.mark.slow
def test_wrong_event_reset_and_chart_code_fails_check(tmp_path):
    ball = f"{EXAMPLES / 'own_model_bouncing_ball.py'}:model"
    good = by_name(verify(ball))
    assert all(c.passed for c in good.values()) and good["reset of event indicator 0"].points == 20
    (tmp_path / "a").mkdir()
    src = sources_with(ball, tmp_path / "a", "BouncingBall_reset0", lambda b: b.replace("res[0][1]=", "res[0][1]=1.+", 1))
    assert not by_name(verify(ball, sources=src))["reset of event indicator 0"].passed
    pendulum = f"{EXAMPLES / 'own_model_two_charts.py'}:model"
    good = by_name(verify(pendulum))
    assert good["chart rule and transition maps"].points > 0 and all(c.passed for c in good.values())
    (tmp_path / "b").mkdir()
    src = sources_with(pendulum, tmp_path / "b", "SphericalPendulum_cc01",
                       lambda b: b.replace("res[0][2]=", "res[0][2]=0.5*", 1))
    assert not by_name(verify(pendulum, sources=src))["chart rule and transition maps"].passed
