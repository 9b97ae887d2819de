"""The figures a reader gets: angles in degrees, what was flown named, error bars and formulas shown."""

import json
import subprocess
import sys

import matplotlib
import pytest

matplotlib.use("Agg")

from beermat_fmi import figures  # noqa: E402

pytestmark = pytest.mark.slow      # the slow lane: pytest -m slow (CI runs both lanes)


def test_the_orientation_experiments_are_in_degrees_and_say_what_changed():
    fig = figures.orientation_figure()
    axes = fig.axes
    assert len(axes) == 3 and all(ax.get_ylabel() == "angle from backspin / deg" for ax in axes)
    assert [ax.get_title() for ax in axes] == list(figures.TITLES.values())
    elevation = axes[0].lines[0].get_ydata()
    assert elevation[0] == pytest.approx(-90.0, abs=0.1) and abs(elevation[-1]) < 2      # flat, then backspin
    assert "6 s without floor" in fig._suptitle.get_text()


def test_the_lambda_fit_shows_its_error_bars_and_formula():
    fig = figures.lambda_figure()
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("λ₀ = 12.4 ± 1.5 /s" in t and "λ₁ = 10.7 ± 0.7 /s" in t for t in labels)
    caps = [c for c in ax.containers if hasattr(c, "has_yerr") and c.has_yerr]
    assert len(caps) == 1 and len(caps[0].lines[1]) == 2                                   # error bars with caps
    assert ax.get_xlim()[0] == 0 and ax.get_ylim()[0] == 0


def test_the_cli_writes_every_figure(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "beermat_fmi", "figures", "--out", "figs", "--json"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    paths = json.loads(proc.stdout)["figures"]
    assert sorted(p.split("/")[-1] for p in paths) == sorted(figures.FIGURES)
    assert all((tmp_path / p).stat().st_size > 20_000 for p in paths)
