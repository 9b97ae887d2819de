"""The build step pyproject.toml cannot say: an installed package carries the time of its sources.

A wheel built from a git checkout records the last commit's time (or $SOURCE_DATE_EPOCH) in
beermat_fmi/fmu_build/_source_date.py, so that FMUs built by the installed package, without git, carry
the same generationDateAndTime and archive dates as those built in the checkout (fmu_build.archive)."""

import os
import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


def _source_date() -> int | None:
    if os.environ.get("SOURCE_DATE_EPOCH", "").isdigit():
        return int(os.environ["SOURCE_DATE_EPOCH"])
    try:
        out = subprocess.run(["git", "-C", str(Path(__file__).parent), "log", "-1", "--format=%ct"],
                             capture_output=True, text=True, timeout=30).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        return None
    return int(out) if out.isdigit() else None


class BuildPyWithSourceDate(build_py):
    def run(self):
        super().run()
        date = _source_date()
        if date is not None:
            target = Path(self.build_lib) / "beermat_fmi" / "fmu_build" / "_source_date.py"
            target.write_text(f'"""Written by setup.py: the time of the sources this package was built from."""\n'
                              f"SOURCE_DATE = {date}\n")


setup(cmdclass={"build_py": BuildPyWithSourceDate})
