"""The README's two commands and the test lanes: CI runs exactly the README's test command."""

import re
import shlex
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
    page = ROOT / "docs" / "fmus.md"
    assert section(page) == variables_markdown([fmus[("full", 3)], fmus[("effective", 3)]]).strip(), \
        "the FMU variables in docs/fmus.md are stale: run python3 -m beermat_fmi.docs docs/fmus.md"


def test_the_readmes_python_api_runs_as_shown(build_dir, tmp_path, monkeypatch):
    """Every import of the README's Python API section, and its flights (the sweep with 4 instead of 1000
    throws, serially), run as written."""
    block = (ROOT / "README.md").read_text().split("## Python API", 1)[1].split("\n## ", 1)[0]
    code = "\n".join(line[4:] for line in block.splitlines() if line.startswith("    "))
    code = code.replace("orientation_throws(1000), stop_time=6.0", "orientation_throws(4), stop_time=1.0")
    code = code.replace("n_workers=2", 'scheduler="serial"')
    assert code.count("import") >= 10 and "orientation_throws(4)" in code and 'scheduler="serial"' in code
    monkeypatch.chdir(tmp_path)
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["r"].landing_time > 0 and (tmp_path / "f.csv").exists() and (tmp_path / "f.png").exists()
    assert len(scope["rows"]) == 4 and scope["at"]["x"].shape == (3,) and list(scope["at"]["time"]) == [0.0, 0.5, 1.0]



def _end_to_end_session():
    """The README's 'Your own model end to end' block: [(command, lines it shows)]."""
    text = (ROOT / "docs" / "own_model.md").read_text().split("## Your own model end to end", 1)[1].split("```", 2)[1]
    session = []
    for line in text.strip().splitlines():
        if line.startswith("$ "):
            session.append((line[2:], []))
        elif session:
            session[-1][1].append(line)
    return session


def _same_up_to_numbers(shown: str, printed: str, rel: float) -> bool:
    """The printed line has the shown words, and its numbers agree to rel (the data's noise is drawn anew)."""
    number = r"-?\d+\.?\d*(?:e[-+]?\d+)?"
    if re.sub(number, "#", shown) != re.sub(number, "#", printed):
        return False
    return all(abs(float(a) - float(b)) <= rel * max(abs(float(a)), abs(float(b)), 1e-12)
               for a, b in zip(re.findall(number, shown), re.findall(number, printed)))


@pytest.mark.slow
def test_the_readmes_own_model_session_prints_as_shown(tmp_path):
    import shutil
    import subprocess
    import sys
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    session = _end_to_end_session()
    assert [c.split()[1] for c, _ in session] == ["build", "check", "simulate", "sweep", "identify"]
    for command, shown in session:
        proc = subprocess.run([sys.executable, "-m", "beermat_fmi", *shlex.split(command)[1:]], capture_output=True,
                              text=True, cwd=tmp_path, timeout=600)
        assert proc.returncode == 0, (command, proc.stderr)
        printed = proc.stdout.strip().splitlines()
        wanted = [line for line in shown if line != "..."]
        if "..." in shown:                        # the shown lines are the last ones
            printed = printed[len(printed) - len(wanted):]
        assert len(printed) == len(wanted), (command, printed)
        for a, b in zip(wanted, printed):
            assert _same_up_to_numbers(a.strip(), b.strip(), rel=1e-3 if "largest distance" not in a else 10.0), \
                (command, a, b)


def test_the_readme_is_a_newcomers_page_and_links_every_doc():
    """Under 300 lines; every page of docs/ linked from it, every link of it and of docs/ resolving."""
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) < 300
    pages = sorted(p.name for p in (ROOT / "docs").glob("*.md"))
    assert pages and all(f"(docs/{name})" in readme for name in pages), pages
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+\.md)(?:#[^)]*)?\)", path.read_text()):
            assert (path.parent / target).resolve().is_file(), (path.name, target)
        assert "](#" not in path.read_text(), f"{path.name}: a link to a heading that may have moved"


def test_the_tours_commands_are_commands_of_this_version():
    """Each line of the README's five-minute tour parses as the command line it shows."""
    from beermat_fmi import cli
    from beermat_fmi.cli.model_fits import route
    tour = (ROOT / "README.md").read_text().split("## A five-minute tour", 1)[1].split("\n## ", 1)[0]
    lines = [line.split("#", 1)[0].split()[1:] for line in tour.splitlines() if line.startswith("    beermat-fmi ")]
    assert len(lines) >= 6 and {args[0] for args in lines} >= {"build", "simulate", "identify", "calibrate"}
    parser = cli.build_parser()
    for args in lines:
        parser.parse_args(route(args))                    # an unknown option or command exits 2 here
