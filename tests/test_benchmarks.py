"""The benchmark runner writes the README's performance section from one run (run_all.py)."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent


def _run_all():
    spec = importlib.util.spec_from_file_location("run_all", ROOT / "benchmarks" / "run_all.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readme_section_is_replaced_between_its_markers(tmp_path):
    run_all = _run_all()
    readme = tmp_path / "README.md"
    readme.write_text(f"# title\nbefore\n{run_all.BEGIN}\nold numbers\n{run_all.END}\nafter\n")
    run_all.into_readme(readme, "date: today\n== benchmarks/bench_x.py (1 s)\nratio 2.0x\n")
    text = readme.read_text()
    assert "old numbers" not in text and text.startswith("# title\nbefore\n") and text.endswith("after\n")
    assert f"{run_all.BEGIN}\n```\ndate: today\n== benchmarks/bench_x.py (1 s)\nratio 2.0x\n```\n{run_all.END}" in text
    readme.write_text("no markers\n")
    with pytest.raises(SystemExit, match="no section"):
        run_all.into_readme(readme, "x\n")


def test_the_readme_quotes_one_run_of_every_benchmark():
    run_all = _run_all()
    text = (ROOT / "README.md").read_text()
    section = text.split(run_all.BEGIN, 1)[1].split(run_all.END, 1)[0]
    assert [line.startswith("date: ") for line in section.splitlines()].count(True) == 1 and "machine: " in section
    for name in run_all.BENCHMARKS:
        assert f"== benchmarks/{name}.py (" in section, name
    assert all((ROOT / "benchmarks" / f"{name}.py").is_file() for name in run_all.BENCHMARKS)
