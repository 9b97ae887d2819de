"""Finding the FMUs: a given file, or the project's own, built on demand."""

from __future__ import annotations

import os
from pathlib import Path

from beermat_fmi.fmu_build import compiler

#: the disk models' names and their FMUs' model identifiers
MODELS = {"full": "BeerMat", "effective": "BeerMatEffective"}


def model_reference(model):
    """What fmu_build.load_interface takes for ``model``: a disk model's name ('full', 'effective') becomes
    its 'package.module:function' reference; anything else (a reference, an OdeModel) is returned as is."""
    if isinstance(model, str) and model in MODELS:
        from beermat_fmi.model import MODELS as REFERENCES
        return REFERENCES[model]
    if isinstance(model, str) and ":" not in model:
        raise ValueError(f"unknown model {model!r}; valid: {', '.join(MODELS)}, path/to/file.py:function or "
                         "package.module:function")
    return model


def build_disk_fmus(out_dir, models=("full", "effective"), versions=(2, 3), platforms=None) -> list[Path]:
    """Build the FMUs of the named models (default: all four disk FMUs) into out_dir."""
    from beermat_fmi.fmu_build.fmu import build_fmu
    return [build_fmu(model_reference(m), v, out_dir, platforms=platforms) for m in models for v in versions]


def default_build_dir() -> Path:
    """$BEERMAT_FMI_BUILD, else a folder in the cache keyed by the sources."""
    if os.environ.get("BEERMAT_FMI_BUILD"):
        return Path(os.environ["BEERMAT_FMI_BUILD"])
    from beermat_fmi.runtime.native import source_key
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
            build_fmu(model_reference(str(fmu)), fmi_version, folder, platforms=["native"])   # for this machine's use
        return path
    path = Path(fmu)
    if not path.is_file():
        raise FileNotFoundError(f"no FMU file {str(fmu)!r}; give a .fmu path or a model: {', '.join(MODELS)}")
    return checked_archive(path)


def checked_archive(path: Path) -> Path:
    """path if it is an FMU archive (a zip file holding modelDescription.xml), else ValueError saying what it is."""
    import zipfile
    if not zipfile.is_zipfile(path):
        size = path.stat().st_size
        raise ValueError(f"{path} is not an FMU: {'an empty file' if size == 0 else 'not a zip archive'} "
                         f"({size} bytes)")
    with zipfile.ZipFile(path) as z:
        if "modelDescription.xml" not in z.namelist():
            raise ValueError(f"{path} is not an FMU: the zip archive holds no modelDescription.xml")
    return path
