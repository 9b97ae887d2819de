"""The platforms an FMU carries binaries for: their folder names, compilers and how to run their programs.

FMI 3.0 names a platform by its tuple (``x86_64-linux``). FMI 2.0.4 standardises ``win64`` and
``linux64`` for 64-bit x86 and, for any other platform, the FMI 3.0 tuple (section 2.3), so ARM
Linux is ``aarch64-linux`` in both. Every binary links the C runtime statically where the platform
has no system one (MinGW: no libgcc or winpthread DLLs) and needs only libc and libm on Linux.
"""

from __future__ import annotations

import os
import platform as _host
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path


class CompileError(RuntimeError):
    """The C compiler failed (or is missing); the message holds its output."""


def system_compiler() -> str:
    """This machine's C compiler: $CC, else cc, gcc or clang on PATH."""
    for candidate in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if candidate and shutil.which(candidate):
            return candidate
    raise CompileError("no C compiler found: install gcc (or set CC) to build native code")


@dataclass(frozen=True)
class Platform:
    """One target: where its binary goes, how it is compiled, how its programs run on this machine."""
    name: str                  # the name on the command line
    fmi2_folder: str           # binaries/<folder> in an FMI 2 FMU
    fmi3_folder: str           # binaries/<folder> in an FMI 3 FMU
    cross_compiler: str        # the cross compiler's executable
    package: str               # the Debian package that installs it
    suffix: str                # shared library suffix
    flags: tuple               # compiler flags besides the common ones
    link: tuple                # linker flags
    runner: tuple              # the command that runs one of its programs on another machine (emulator)
    runner_package: str        # the Debian package that installs the runner

    def folder(self, fmi_version: int) -> str:
        return self.fmi2_folder if fmi_version == 2 else self.fmi3_folder

    @property
    def is_native(self) -> bool:
        return self.name == native().name

    def compiler(self) -> str | None:
        """The C compiler for this platform on this machine (the system one for the native platform),
        or None."""
        if self.is_native:
            return system_compiler()
        return shutil.which(self.cross_compiler)

    def missing(self) -> str:
        """Why this platform cannot be built here, naming the package to install."""
        return (f"no C compiler for {self.name}: {self.cross_compiler} is not on PATH "
                f"(install the Debian package {self.package})")

    def run_command(self) -> list[str] | None:
        """The prefix that runs one of this platform's programs here (none for the native platform), or
        None if nothing can."""
        if self.is_native:
            return []
        return list(self.runner) if shutil.which(self.runner[0]) else None


#: included first into every Linux compilation unit: the math functions at symbol versions glibc 2.17 has
GLIBC_COMPAT = str(Path(__file__).parent / "c" / "glibc_compat.h")
_UNIX = ("-fPIC", "-fvisibility=hidden")
_LINUX = (*_UNIX, "-include", GLIBC_COMPAT)
PLATFORMS = {
    "linux64": Platform("linux64", "linux64", "x86_64-linux", "x86_64-linux-gnu-gcc", "gcc-x86-64-linux-gnu",
                        ".so", _LINUX, ("-lm",), ("qemu-x86_64", "-L", "/usr/x86_64-linux-gnu"), "qemu-user"),
    "win64": Platform("win64", "win64", "x86_64-windows", "x86_64-w64-mingw32-gcc", "gcc-mingw-w64-x86-64",
                      ".dll", ("-fvisibility=hidden",),
                      # a static C runtime; no time stamp and a fixed image base (the default one hashes
                      # the output path), so that the DLL is the same bytes every build; stripped
                      ("-static", "-static-libgcc", "-s", "-Wl,--no-insert-timestamp",
                       "-Wl,--disable-auto-image-base", "-lm"), ("wine",), "wine64"),
    "aarch64-linux": Platform("aarch64-linux", "aarch64-linux", "aarch64-linux", "aarch64-linux-gnu-gcc",
                              "gcc-aarch64-linux-gnu", ".so", _LINUX, ("-lm",),
                              ("qemu-aarch64", "-L", "/usr/aarch64-linux-gnu"), "qemu-user"),
}


def native() -> Platform:
    """The platform this Python runs on (must be one the builder knows)."""
    machine = _host.machine().lower()
    if sys.platform.startswith("linux") and machine in ("x86_64", "amd64"):
        name = "linux64"
    elif sys.platform.startswith("linux") and machine in ("aarch64", "arm64"):
        name = "aarch64-linux"
    elif sys.platform == "win32" and machine in ("x86_64", "amd64"):
        name = "win64"
    else:
        raise RuntimeError(f"no FMU platform for this machine ({sys.platform}, {machine}); known: "
                           f"{', '.join(PLATFORMS)}")
    return PLATFORMS[name]


def resolve(names=None) -> tuple[list[Platform], list[Platform]]:
    """The platforms to build and those skipped. ``names`` None: every platform with a compiler here
    (the native one always); otherwise exactly those named (ValueError for an unknown name or a missing
    compiler, naming the package)."""
    host = native()
    if names is None:
        chosen, skipped = [host], []
        for p in PLATFORMS.values():
            if p is not host:
                (chosen if p.compiler() else skipped).append(p)
        return chosen, skipped
    names = [names] if isinstance(names, str) else list(names)
    chosen = []
    for name in dict.fromkeys(names):
        if name == "native":
            name = host.name
        if name not in PLATFORMS:
            raise ValueError(f"unknown platform {name!r}; valid: {', '.join(PLATFORMS)}, native")
        p = PLATFORMS[name]
        if p.compiler() is None:
            raise ValueError(p.missing())
        if p not in chosen:
            chosen.append(p)
    if not chosen:
        raise ValueError(f"no platform given; valid: {', '.join(PLATFORMS)}, native")
    return chosen, []


def cross_environment() -> dict:
    """Environment for running cross programs quietly (Wine without its debug chatter)."""
    return {**os.environ, "WINEDEBUG": "-all"}
