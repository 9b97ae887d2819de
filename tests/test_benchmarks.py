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
    text = (ROOT / "docs" / "performance.md").read_text()
    section = text.split(run_all.BEGIN, 1)[1].split(run_all.END, 1)[0]
    assert [line.startswith("date: ") for line in section.splitlines()].count(True) == 1 and "machine: " in section
    for name in run_all.BENCHMARKS:
        assert f"== benchmarks/{name}.py (" in section, name
    assert all((ROOT / "benchmarks" / f"{name}.py").is_file() for name in run_all.BENCHMARKS)


@pytest.mark.slow
def test_the_sweep_benchmark_runs_through_at_a_small_size(build_dir, monkeypatch, capsys):
    """bench_sweep end to end with small sweeps (a smoke test: its figures are the README's, from run_all;
    a local name that shadowed the dask module once broke its second cluster unnoticed)."""
    spec = importlib.util.spec_from_file_location("bench_sweep", ROOT / "benchmarks" / "bench_sweep.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    monkeypatch.setattr(bench, "N", 200)
    monkeypatch.setattr(bench, "N_PER_THROW", 40)
    monkeypatch.setattr(bench, "REPEATS", 1)
    monkeypatch.setattr(bench, "machine_parallel_efficiency", lambda path: 1.0)
    bench.main()
    out = capsys.readouterr().out
    assert "2 Dask workers" in out and "targets: per-core efficiency with 2 workers >= 0.95" in out
    assert "first simulate(output_times=...) in a fresh process, empty cache" in out
