"""The README's two commands and the test lanes: CI runs exactly the README's test command."""

import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent


def _readme_commands():
    text = (ROOT / "README.md").read_text().split("## The two commands", 1)[1].split("\n## ", 1)[0]
    return [line.strip() for line in text.splitlines() if line.startswith("    python3 -m pip install")]


def test_ci_runs_the_readmes_test_command_with_both_lanes():
    main, tests = _readme_commands()
    assert main == "python3 -m pip install . && beermat-fmi demo"
    install, run = (part.strip() for part in tests.split("&&"))
    ci = (ROOT / ".ci" / "run").read_text()
    assert run == 'pytest -m "slow or not slow"' and ci.rstrip().splitlines()[-1] == run
    assert re.search(r'pip install .*"\.\[dev\]"', ci) and install == 'python3 -m pip install ".[dev]"'


def test_plain_pytest_is_the_fast_lane():
    options = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert "-m 'not slow'" in options["addopts"]
    assert any(m.startswith("slow:") for m in options["markers"])


def test_readme_variables_table_is_current(fmus):
    from beermat_fmi.docs import section, variables_markdown
    readme = ROOT / "README.md"
    assert section(readme) == variables_markdown([fmus[("full", 3)], fmus[("effective", 3)]]).strip(), \
        "the README's FMU variables are stale: run python3 -m beermat_fmi.docs README.md"


def test_the_readmes_python_api_runs_as_shown(build_dir, tmp_path, monkeypatch):
    """Every import of the README's Python API section, and its flights (the sweep with 4 instead of 1000
    throws, serially), run as written."""
    block = (ROOT / "README.md").read_text().split("## Python API", 1)[1].split("\n## ", 1)[0]
    code = "\n".join(line[4:] for line in block.splitlines() if line.startswith("    "))
    code = code.replace("orientation_throws(1000), stop_time=6.0", "orientation_throws(4), stop_time=1.0")
    code = code.replace("n_workers=2", 'scheduler="serial"')
    assert code.count("import") >= 10 and "orientation_throws(4)" in code and 'scheduler="serial"' in code
    monkeypatch.chdir(tmp_path)
    scope = {"path_to_fmu": str(build_dir / "BeerMat-fmi3.fmu")}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["r"].landing_time > 0 and (tmp_path / "f.csv").exists() and (tmp_path / "f.png").exists()
    assert len(scope["rows"]) == 4 and scope["result"].values.shape == (2, 3, 2)


@pytest.mark.slow
def test_the_readmes_calibration_numbers_are_a_runs():
    """Every number the README's calibration section quotes, from one calibration of the paper's table and
    the predict --model full of set 1."""
    from beermat_fmi.calibrate import CalibratedCoefficients, calibrate, predict_full
    from beermat_fmi.model import Disk
    from beermat_fmi.throws import rpm_to_throw
    text = (ROOT / "README.md").read_text().split("## Calibrating the full model", 1)[1].split("\n## ", 1)[0]
    text = " ".join(text.split())
    c = calibrate()
    out, fits = c.as_dict(), c.lambda_fits()
    w, e = out["coefficients"], out["coefficients_err"]
    u = out["unweighted"]["lambda_fit"]
    default = fits["default"]
    v0, omega0 = rpm_to_throw(5000, 0)
    full = predict_full(Disk(), v0, omega0, 0.98, CalibratedCoefficients.shipped())
    sets = {s["fit"]: s for s in out["sets"]}
    quoted = [
        "c_magnus ends on its bound 0" if w["c_magnus"] < 1e-9 and e["c_magnus"] is None else "c_magnus moved",
        f"its profile-likelihood interval is 0 .. {out['coefficients_interval']['c_magnus'][1]:.2g}",
        f"c_lever = {w['c_lever']:.3f} ± {e['c_lever']:.3f}", f"c_dyn = {w['c_dyn']:.3f} ± {e['c_dyn']:.3f}",
        f"correlation {out['correlation'][1][2]:.2f}".replace("-", "−"),
        f"χ²/dof = {out['chi2_dof']:.3g}".replace("e+0", "e"),
        f"λ₀ = {out['lambda0']:.2f} ± {out['lambda0_err']:.2f}, λ₁ = {out['lambda1']:.2f} ± {out['lambda1_err']:.2f}",
        f"{u['lambda0']:.2f} ± {u['lambda0_err']:.2f}, {u['lambda1']:.2f} ± {u['lambda1_err']:.2f}",
        f"λ₀ = {default['lambda0']:.0f} ± {default['lambda0_err']:.0f}, λ₁ = {default['lambda1']:.0f} ± "
        f"{default['lambda1_err']:.0f} on the {default['n']} flights".replace("-", "−"),
        f"{sum('off by more than' in v for v in out['verdict']) and len(out['verdict'][0].split(': ', 1)[1].split(';'))}"
        " of 13 rows are off",
        ", ".join(f"{sets[k]['lambda_calibrated']:.2f}" for k in ("1", "2", "9")) + " s⁻¹",
        f"τ = {full['tau']:.3f} ± {full['tau_err']:.3f} s",
    ]
    missing = [q for q in quoted if q not in text]
    assert missing == [], missing
    assert sets["4"]["lambda_calibrated"] is None and "set 4" in text
