"""The system C compiler: building shared libraries from generated and shared C sources."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

from .platforms import CompileError, native, system_compiler as compiler

#: flags every FMU and native library is built with, on every platform (warnings on); each platform adds
#: its own (position-independent code and hidden symbols on Linux, a static C runtime on Windows)
CFLAGS = ["-O2", "-std=c99", "-Wall", "-Wextra"]


__all__ = ["CFLAGS", "CompileError", "compiler", "compile_shared", "compiler_id", "cache_dir", "digest",
           "digest_bytes", "shared_library_suffix"]


def shared_library_suffix() -> str:
    return {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")


def compile_shared(sources: list[Path], output: Path, include_dirs: list[Path],
                   extra_flags: list[str] | None = None, platform=None) -> str:
    """Compile sources into a shared library for ``platform`` (a platforms.Platform; default: this
    machine); return the compiler's warnings (empty if none)."""
    target = platform or native()
    cc = target.compiler()
    if cc is None:
        raise CompileError(target.missing())
    cmd = [cc, *CFLAGS, *target.flags, *(extra_flags or []), "-shared",
           *(f"-I{d}" for d in include_dirs), *map(str, sources), "-o", str(output), *target.link]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise CompileError(f"{' '.join(cmd)}\n{proc.stderr}")
    return proc.stderr


def compiler_id() -> str:
    """The compiler's path and version line (for cache keys: another compiler, another library)."""
    cc = compiler()
    proc = subprocess.run([cc, "--version"], capture_output=True, text=True)
    return f"{shutil.which(cc)} {proc.stdout.splitlines()[0] if proc.stdout else ''}"


def cache_dir() -> Path:
    """Where compiled native libraries are kept ($BEERMAT_FMI_CACHE or ~/.cache/beermat-fmi)."""
    root = os.environ.get("BEERMAT_FMI_CACHE") or Path.home() / ".cache" / "beermat-fmi"
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


def digest(paths: list[Path], *extra: str) -> str:
    """A hash of files' contents and extra strings (for cache keys)."""
    return digest_bytes([(p.name, p.read_bytes()) for p in paths], *extra)


def digest_bytes(named: list[tuple[str, bytes]], *extra) -> str:
    """A hash of (name, contents) pairs and extra strings or bytes (for cache keys)."""
    h = hashlib.sha256()
    for name, data in sorted(named):
        h.update(name.encode())
        h.update(data)
    for e in extra:
        h.update(e if isinstance(e, bytes) else e.encode())
    return h.hexdigest()[:16]
