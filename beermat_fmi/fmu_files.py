"""Finding the FMUs: a given file, or the project's own, built on demand."""

from __future__ import annotations

import os
from pathlib import Path

from beermat_fmi.fmu_build import compiler

MODELS = {"full": "BeerMat", "effective": "BeerMatEffective"}


def default_build_dir() -> Path:
    """$BEERMAT_FMI_BUILD, else a folder in the cache keyed by the sources."""
    if os.environ.get("BEERMAT_FMI_BUILD"):
        return Path(os.environ["BEERMAT_FMI_BUILD"])
    from beermat_fmi.native import source_key
    return compiler.cache_dir() / f"fmus-{source_key()}"


def fmu_path(fmu: str | Path = "full", fmi_version: int = 3, build_dir: Path | None = None) -> Path:
    """The FMU file: ``fmu`` as a path, or a model name ('full', 'effective'), built if missing."""
    if str(fmu) in MODELS:
        if fmi_version not in (2, 3):
            raise ValueError(f"unknown FMI version {fmi_version!r}; valid: 2, 3")
        folder = Path(build_dir) if build_dir else default_build_dir()
        path = folder / f"{MODELS[str(fmu)]}-fmi{fmi_version}.fmu"
        if not path.exists():
            from beermat_fmi.fmu_build.fmu import build_fmu
            build_fmu(str(fmu), fmi_version, folder, platforms=["native"])   # for this machine's use
        return path
    path = Path(fmu)
    if not path.is_file():
        raise FileNotFoundError(f"no FMU file {str(fmu)!r}; give a .fmu path or a model: {', '.join(MODELS)}")
    return path
