"""Compiling and running test programs for each FMU platform (natively, under Wine, under QEMU)."""

import os
import re
import subprocess
import zipfile
from pathlib import Path

import pytest

from beermat_fmi.fmu_build.platforms import PLATFORMS, native

C_DIR = Path(__file__).parent / "c"
#: CI sets this: a missing cross compiler or emulator fails the tests instead of skipping them
REQUIRED = os.environ.get("BEERMAT_REQUIRE_CROSS") == "1"


def require(platform) -> None:
    """Skip (or, in CI, fail) when this machine cannot build or run programs for platform."""
    problem = None
    if platform.compiler() is None:
        problem = platform.missing()
    elif platform.run_command() is None:
        problem = (f"nothing runs {platform.name} programs here: {platform.runner[0]} is not on PATH "
                   f"(install the Debian package {platform.runner_package})")
    if problem and REQUIRED:
        pytest.fail(problem)
    if problem:
        pytest.skip(problem)


def all_platforms() -> list:
    host = native()
    return [host] + [p for n, p in PLATFORMS.items() if n != host.name]


def extract(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


def compile_program(platform, sources, out: Path, flags=(), libs=()) -> Path:
    """An executable for platform (Windows: statically linked .exe)."""
    exe = out.with_suffix(".exe") if platform.suffix == ".dll" else out
    link = ["-static"] if platform.suffix == ".dll" else list(libs)
    cmd = [platform.compiler(), "-O2", "-std=c99", *flags, *map(str, sources), "-o", str(exe), *link, "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"{' '.join(cmd)}\n{proc.stderr[-3000:]}"
    return exe


def run_program(platform, exe: Path, args, cwd: Path, wine_prefix: Path, timeout=600):
    """Run a program built for platform; stdout with Windows line ends made plain. Wine keeps its prefix
    and its server folder (made in TMPDIR, otherwise left in /tmp) in the test session's folder."""
    scratch = wine_prefix / "tmp"
    scratch.mkdir(exist_ok=True)
    env = {**os.environ, "WINEPREFIX": str(wine_prefix), "WINEDEBUG": "-all", "TMPDIR": str(scratch)}
    proc = subprocess.run([*platform.run_command(), str(exe), *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env=env)
    return proc.returncode, proc.stdout.replace("\r\n", "\n"), proc.stderr


def library_path(platform, version: int, identifier: str) -> str:
    rel = f"binaries/{platform.folder(version)}/{identifier}{platform.suffix}"
    return rel.replace("/", "\\") if platform.suffix == ".dll" else rel


def exported_symbols(platform, binary: Path) -> set:
    """The names a shared library exports."""
    if platform.suffix == ".dll":
        out = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(binary)], capture_output=True, text=True,
                             check=True).stdout
        table = out.split("[Ordinal/Name Pointer] Table", 1)[1].split("\n\n", 1)[0]
        return {line.split()[-1] for line in table.splitlines() if re.search(r"\[\s*\d+\]", line)}
    out = subprocess.run(["readelf", "--dyn-syms", "-W", str(binary)], capture_output=True, text=True,
                         check=True).stdout
    names = set()
    for line in out.splitlines():
        cols = line.split()
        if len(cols) >= 8 and cols[3] == "FUNC" and cols[4] == "GLOBAL" and cols[6] != "UND":
            names.add(cols[7].split("@")[0])
    return names


def needed_libraries(platform, binary: Path) -> set:
    """The shared libraries a binary loads (DLL imports, ELF NEEDED entries)."""
    if platform.suffix == ".dll":
        out = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(binary)], capture_output=True, text=True,
                             check=True).stdout
        return set(re.findall(r"DLL Name: (\S+)", out))
    out = subprocess.run(["readelf", "-d", "-W", str(binary)], capture_output=True, text=True, check=True).stdout
    return set(re.findall(r"\(NEEDED\)\s+Shared library: \[(\S+)\]", out))


def fmi_functions(header: Path, version: int) -> set:
    """Every function an FMU must export, from the standard's fmi<v>Functions.h."""
    return set(re.findall(rf"FMI{version}_Export\s+fmi{version}\w+TYPE\s+(fmi{version}\w+)\s*;", header.read_text()))
