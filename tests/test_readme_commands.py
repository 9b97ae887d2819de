"""The README's two commands and the test lanes: CI runs exactly the README's test command."""

import re
import tomllib
from pathlib import Path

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
