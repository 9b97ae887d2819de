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


def stale_reason(path: Path, model: str, fmi_version: int, interface=None) -> str | None:
    """None if the FMU file at path is this installation's build of the disk model (its sources/ are
    the sources generated now and it has a binary for this machine), else why it is not. interface:
    the model's FmuInterface if already loaded."""
    import tempfile
    import zipfile

    from beermat_fmi.fmu_build.fmu import load_interface, platform_dir, write_sources
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            shipped = {n[len("sources/"):]: z.read(n) for n in names if n.startswith("sources/") and n[-1] != "/"}
    except (zipfile.BadZipFile, OSError) as err:
        return f"not an FMU archive ({err})"
    if not any(n.startswith(f"binaries/{platform_dir(fmi_version)}/") for n in names):
        return f"no binary for this machine (binaries/{platform_dir(fmi_version)})"
    with tempfile.TemporaryDirectory() as tmp:
        itf = interface or load_interface(model_reference(model))
        generated = write_sources(itf, fmi_version, Path(tmp))
        differing = [n for n in generated if shipped.get(n) != (Path(tmp) / n).read_bytes()]
    if differing:
        return f"built by another version of beermat-fmi (its {differing[0]} differs from this version's)"
    return None


def current_disk_fmus(build_dir: Path, notes: list | None = None) -> list[Path]:
    """The four disk FMUs in build_dir, each built anew if missing or stale (stale_reason); the rebuilt
    ones and why are appended to notes."""
    from beermat_fmi.fmu_build.fmu import load_interface
    build_dir = Path(build_dir)
    paths = []
    for model, identifier in MODELS.items():
        itf = None                                   # loaded once for both versions
        for version in (2, 3):
            path = build_dir / f"{identifier}-fmi{version}.fmu"
            if path.exists() and itf is None:
                itf = load_interface(model_reference(model))
            reason = "missing" if not path.exists() else stale_reason(path, model, version, itf)
            if reason:
                build_disk_fmus(build_dir, models=(model,), versions=(version,))
                if notes is not None:
                    notes.append(f"built {path.name}: {reason}")
            paths.append(path)
    return paths


def source_key() -> str:
    """A digest of the model and code-generation sources (names the cached libraries and FMUs they build),
    found without importing CasADi (a simulate of a built FMU does not need it)."""
    import importlib.metadata
    import importlib.util
    import beermat_fmi.fmu_build as builder              # its public names load on first use (no CasADi)
    model_dir = Path(importlib.util.find_spec("beermat_fmi.model").submodule_search_locations[0])
    build_dir = Path(builder.__file__).parent
    files = sorted(model_dir.glob("*.py")) + sorted(build_dir.glob("*.py")) + sorted((build_dir / "c").glob("*"))
    return compiler.digest([f for f in files if f.is_file()], importlib.metadata.version("casadi"),
                           " ".join(compiler.CFLAGS))


def default_build_dir() -> Path:
    """$BEERMAT_FMI_BUILD, else a folder in the cache keyed by the sources."""
    if os.environ.get("BEERMAT_FMI_BUILD"):
        return Path(os.environ["BEERMAT_FMI_BUILD"])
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
