"""FMUs for x86_64 Linux, x86_64 Windows and aarch64 Linux, tested by running their binaries (Wine, QEMU).

The cross tests need the Debian packages gcc-mingw-w64-x86-64, gcc-aarch64-linux-gnu, qemu-user and
wine64 (.ci/run installs them and sets BEERMAT_REQUIRE_CROSS=1, so that there they fail rather than skip).
"""

import os
import re
import shutil
import struct
import zipfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from beermat_fmi.fmu_build import platforms
from beermat_fmi.fmu_build.fmu import build_fmu
from beermat_fmi.model import MODELS

import cross

KEYS = [("full", 2), ("full", 3), ("effective", 2), ("effective", 3)]
IDENT = {"full": "BeerMat", "effective": "BeerMatEffective"}
ELF_MACHINE = {"linux64": 0x3E, "aarch64-linux": 0xB7}      # e_machine: x86-64, AArch64
PE_AMD64 = 0x8664


@pytest.fixture(scope="module")
def cross_fmus(tmp_path_factory):
    """The four FMUs with binaries for every platform (skipped, or failed in CI, without the compilers)."""
    for p in cross.all_platforms():
        cross.require(p)
    out = tmp_path_factory.mktemp("cross-fmus")
    names = list(platforms.PLATFORMS)
    with ProcessPoolExecutor(max_workers=2) as pool:
        paths = list(pool.map(build_fmu, [MODELS[m] for m, _ in KEYS], [v for _, v in KEYS], [out] * 4, [None] * 4,
                              [names] * 4))
    return dict(zip(KEYS, paths))


@pytest.fixture(scope="module")
def wine_prefix(tmp_path_factory):
    """A Wine prefix of the test session's own (never ~/.wine)."""
    return tmp_path_factory.mktemp("wine")


# ---- which platforms a build takes ---------------------------------------------------------------

def _without_cross_compilers(monkeypatch):
    real, cross_cc = shutil.which, {p.cross_compiler for p in platforms.PLATFORMS.values()}
    monkeypatch.setattr(platforms.shutil, "which", lambda name: None if name in cross_cc else real(name))


def test_a_requested_platform_without_its_compiler_names_the_package(monkeypatch):
    _without_cross_compilers(monkeypatch)
    with pytest.raises(ValueError, match="x86_64-w64-mingw32-gcc is not on PATH "
                                         r"\(install the Debian package gcc-mingw-w64-x86-64\)"):
        platforms.resolve(["win64"])
    with pytest.raises(ValueError, match="unknown platform 'mac'; valid: linux64, win64, aarch64-linux, native"):
        platforms.resolve(["linux64", "mac"])
    chosen, skipped = platforms.resolve(None)        # the default: what this machine can build
    assert [p.name for p in chosen] == [platforms.native().name]
    assert {p.name for p in skipped} == set(platforms.PLATFORMS) - {platforms.native().name}


def test_the_cli_refuses_a_missing_compiler_before_any_work(monkeypatch, tmp_path, capsys):
    from beermat_fmi import cli
    _without_cross_compilers(monkeypatch)
    assert cli.main(["build", "--platforms", "aarch64-linux", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "aarch64-linux-gnu-gcc is not on PATH (install the Debian package gcc-aarch64-linux-gnu)" in err
    assert not (tmp_path / "out").exists()


def test_fmi2_names_x86_as_the_standard_and_arm_by_the_fmi3_tuple():
    """FMI 2.0.4, 2.3: win64 / linux64 mean 64-bit x86; any other platform takes the FMI 3.0 tuple."""
    folders = {n: (p.folder(2), p.folder(3)) for n, p in platforms.PLATFORMS.items()}
    assert folders == {"linux64": ("linux64", "x86_64-linux"), "win64": ("win64", "x86_64-windows"),
                       "aarch64-linux": ("aarch64-linux", "aarch64-linux")}


# ---- the cross-built FMUs -------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("key", KEYS)
def test_every_platform_has_its_binary_of_the_right_machine(cross_fmus, key):
    model, version = key
    with zipfile.ZipFile(cross_fmus[key]) as z:
        for p in cross.all_platforms():
            data = z.read(f"binaries/{p.folder(version)}/{IDENT[model]}{p.suffix}")
            if p.suffix == ".dll":
                pe = struct.unpack_from("<I", data, 0x3C)[0]
                assert data[:2] == b"MZ" and data[pe:pe + 4] == b"PE\0\0"
                assert struct.unpack_from("<H", data, pe + 4)[0] == PE_AMD64
            else:
                assert data[:4] == b"\x7fELF" and struct.unpack_from("<H", data, 18)[0] == ELF_MACHINE[p.name]
    assert validate_fmu(str(cross_fmus[key])) == []


@pytest.mark.slow
@pytest.mark.parametrize("key", KEYS)
def test_binaries_export_exactly_the_fmi_functions_and_need_only_the_system_libraries(cross_fmus, key, tmp_path):
    model, version = key
    root = cross.extract(cross_fmus[key], tmp_path)
    expected = cross.fmi_functions(root / "sources" / f"fmi{version}Functions.h", version)
    assert len(expected) == (75 if version == 3 else 44)         # every function of the standard
    for p in cross.all_platforms():
        binary = root / cross.library_path(p, version, IDENT[model]).replace("\\", "/")
        assert cross.exported_symbols(p, binary) == expected, p.name
        system = {"KERNEL32.dll", "msvcrt.dll"} if p.suffix == ".dll" else {"libc.so.6", "libm.so.6"}
        assert cross.needed_libraries(p, binary) <= system, p.name      # no MinGW runtime DLLs


def _loader_run(fmu: Path, version: int, platform, tmp_path: Path, wine_prefix: Path) -> list[str]:
    root = cross.extract(fmu, tmp_path / platform.name)
    md = read_model_description(str(root))
    token = md.guid if version == 2 else md.instantiationToken
    floats = [str(v.valueReference) for v in md.modelVariables if v.type in ("Real", "Float64")]
    vr_m = next(v.valueReference for v in md.modelVariables if v.name == "m")
    exe = cross.compile_program(platform, [cross.C_DIR / "fmu_loader.c"], tmp_path / f"loader-{platform.name}",
                                flags=[f"-DFMI_VERSION={version}", f"-I{root / 'sources'}"], libs=["-ldl"])
    code, out, err = cross.run_program(platform, exe, [cross.library_path(platform, version, md.coSimulation.modelIdentifier),
                                                       token, str(len(md.derivatives)),
                                                       str(md.numberOfEventIndicators), str(vr_m), ",".join(floats)],
                                       root, wine_prefix)
    assert code == 0 and out.rstrip().endswith("done"), f"{platform.name}: {out[-2000:]} {err[-2000:]}"
    return out.splitlines()


def _difference(native_line: str, other_line: str) -> float:
    """The largest difference of the numbers in two output lines whose words are otherwise equal (inf when
    the words differ), relative to the number or 1 if smaller (SI values: a height of 1e-10 m at the landing
    is zero)."""
    a_words, b_words = native_line.split(), other_line.split()
    if len(a_words) != len(b_words):
        return float("inf")
    worst = 0.0
    for a, b in zip(a_words, b_words):
        try:
            x, y = float(a), float(b)
        except ValueError:
            if a != b:
                return float("inf")
            continue
        if x != y:
            worst = max(worst, abs(x - y) / max(abs(x), abs(y), 1.0))
    return worst


#: how closely each platform's results must match the native ones (relative). The Linux platforms share
#: glibc's libm and IEEE arithmetic without contracted multiply-adds (-std=c99): the same bits. MinGW's
#: libm differs from glibc in the last bit for some arguments (test_the_libm_differs_only_in_the_last_bit);
#: such a bit moves the adaptive solver onto a neighbouring step sequence, which moves the landing by
#: 1.1e-10 relative, as does a change of the mass by one ulp on the native platform (measured), far inside
#: the solver's rtol of 1e-6.
AGREEMENT = {"linux64": 1e-12, "aarch64-linux": 1e-12, "win64": 1e-8}


@pytest.mark.slow
@pytest.mark.parametrize("key", KEYS)
def test_the_shipped_binaries_reproduce_the_native_flight_and_reject_the_same_input(cross_fmus, key, tmp_path,
                                                                                    wine_prefix):
    """Loaded as a tool loads them (dlopen / LoadLibrary), each platform's binary flies the same Co-Simulation
    flight and Model Exchange loop as the native one and logs the same messages (numbers to AGREEMENT)."""
    model, version = key
    runs = {p.name: _loader_run(cross_fmus[key], version, p, tmp_path, wine_prefix) for p in cross.all_platforms()}
    host = runs[platforms.native().name]
    # the native run itself: it landed, and refused a negative mass, a step before initialisation, a bad token
    assert any("stop event (floor_indicator) reached" in line for line in host)
    assert "bad set_m 3" in host and "bad step_before_init 3" in host and "bad wrong_token 1" in host
    assert any(re.search(r"m must be > 0, got -1", line) for line in host)
    for name, lines in runs.items():
        assert len(lines) == len(host), name
        worst = max(_difference(a, b) for a, b in zip(host, lines))
        assert worst <= AGREEMENT[name], f"{name}: relative difference {worst:.3g}"


@pytest.mark.slow
def test_the_libm_differs_only_in_the_last_bit(tmp_path, wine_prefix):
    """The math functions the FMU calls, on 2000 arguments each: glibc on x86_64 and on aarch64 give the
    same bits; MinGW's libm differs in the last bit (1 ulp) for some arguments, never more, and sqrt, fmin,
    fmax, ldexp (exact in IEEE arithmetic) are the same everywhere."""
    results = {}
    for p in cross.all_platforms():
        cross.require(p)
        exe = cross.compile_program(p, [cross.C_DIR / "libm_probe.c"], tmp_path / f"probe-{p.name}")
        code, out, err = cross.run_program(p, exe, [], tmp_path, wine_prefix)
        assert code == 0, err
        results[p.name] = [line.split() for line in out.splitlines()]
    host = results[platforms.native().name]
    for name, rows in results.items():
        assert len(rows) == len(host) == 22000
        ulps = {}
        for (f, x), (g, y) in zip(host, rows):
            assert f == g
            ulps[f] = max(ulps.get(f, 0), abs(int(x, 16) - int(y, 16)))
        assert all(ulps[f] == 0 for f in ("sqrt", "fmin", "fmax", "ldexp")), (name, ulps)
        assert max(ulps.values()) <= (1 if name == "win64" else 0), (name, ulps)


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_the_full_api_driver_passes_on_every_platform(cross_fmus, version, tmp_path, wine_prefix):
    """The C driver of the sanitizer tests (every FMI call, legal and illegal, each status checked),
    compiled with the FMU's sources for each cross platform and run there (natively, it runs under the
    sanitizers and valgrind in test_reliability)."""
    from concurrent.futures import ThreadPoolExecutor
    root = cross.extract(cross_fmus[("full", version)], tmp_path / "fmu")
    sources = sorted((root / "sources").glob("*.c"))
    targets = [p for p in cross.all_platforms() if not p.is_native]

    def build(p):
        return cross.compile_program(p, [cross.C_DIR / f"fmi{version}_driver.c", *sources],
                                     tmp_path / f"driver-{p.name}", flags=[f"-I{root / 'sources'}"])
    with ThreadPoolExecutor(max_workers=len(targets)) as pool:
        exes = list(pool.map(build, targets))
    for p, exe in zip(targets, exes):
        code, out, err = cross.run_program(p, exe, [], tmp_path, wine_prefix)
        assert code == 0 and out.strip() == "OK", f"{p.name}: {out[-2000:]} {err[-2000:]}"


# ---- what tools show, and reproducible archives ----------------------------------------------------

@pytest.mark.parametrize("version", [2, 3])
def test_the_icon_and_the_generation_fields(fmus, version, tmp_path):
    import datetime

    import matplotlib.image
    from lxml import etree
    with zipfile.ZipFile(fmus[("full", version)]) as z:
        names = z.namelist()
        png = z.read("model.png" if version == 2 else "terminalsAndIcons/icon.png")
        if version == 3:
            xml = z.read("terminalsAndIcons/terminalsAndIcons.xml")
    (tmp_path / "icon.png").write_bytes(png)
    assert matplotlib.image.imread(tmp_path / "icon.png").shape == (128, 128, 4)
    assert "documentation/index.html" in names
    if version == 3:
        import fmpy
        schema = etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "schema" / "fmi3"
                                                 / "fmi3TerminalsAndIcons.xsd")))
        assert schema.validate(etree.fromstring(xml)), schema.error_log
    md = read_model_description(str(fmus[("full", version)]))
    assert re.fullmatch(r"beermat-fmi \d+\.\d+\.\d+.*", md.generationTool)
    stamp = datetime.datetime.strptime(md.generationDateAndTime, "%Y-%m-%dT%H:%M:%SZ")
    assert stamp.year >= 2021                      # a real date (of the build's commit or SOURCE_DATE_EPOCH)


@pytest.mark.slow
def test_building_twice_gives_the_same_bytes_and_the_source_date(tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")          # 2023-11-14T22:13:20Z
    names = [p.name for p in cross.all_platforms() if p.compiler()]
    first = build_fmu(MODELS["effective"], 3, tmp_path / "a", platforms=names)
    second = build_fmu(MODELS["effective"], 3, tmp_path / "b", platforms=names)
    assert first.read_bytes() == second.read_bytes()
    with zipfile.ZipFile(first) as z:
        assert {i.date_time for i in z.infolist()} == {(2023, 11, 14, 22, 13, 20)}
    assert read_model_description(str(first)).generationDateAndTime == "2023-11-14T22:13:20Z"
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000001")
    third = build_fmu(MODELS["effective"], 3, tmp_path / "c", platforms=names)
    assert third.read_bytes() != first.read_bytes()               # the date is in it, and only the date
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "yesterday")
    with pytest.raises(ValueError, match="SOURCE_DATE_EPOCH must be whole seconds since 1970, got 'yesterday'"):
        build_fmu(MODELS["effective"], 3, tmp_path / "d", platforms=names)
    shutil.rmtree(tmp_path)


@pytest.mark.slow
def test_the_linux_binaries_need_no_glibc_newer_than_2_17(cross_fmus, tmp_path):
    """objdump -T of every Linux binary: each versioned glibc symbol at 2.17 or older (RHEL 7 on), so the math
    functions at their old versions (fmu_build/c/glibc_compat.h)."""
    import re
    import subprocess
    dumps = {"linux64": "objdump", "aarch64-linux": "aarch64-linux-gnu-objdump"}
    seen = 0
    for (model, version), path in cross_fmus.items():
        with zipfile.ZipFile(path) as z:
            for name in z.namelist():
                if not name.endswith(".so"):
                    continue
                folder = name.split("/")[1]
                tool = dumps["aarch64-linux" if "aarch64" in folder else "linux64"]
                if not shutil.which(tool):                 # the cross compiler's binutils bring it
                    (pytest.fail if cross.REQUIRED else pytest.skip)(f"{tool} is not installed")
                binary = tmp_path / f"{model}{version}-{folder}.so"
                binary.write_bytes(z.read(name))
                out = subprocess.run([tool, "-T", str(binary)], capture_output=True, text=True, check=True).stdout
                versions = {tuple(int(v) for v in m.split(".")) for m in re.findall(r"GLIBC_(\d+(?:\.\d+)+)", out)}
                assert versions and max(versions) <= (2, 17), (name, sorted(versions))
                assert not re.search(r"GLIBC_2\.(2\d|[3-9]\d)", out), name
                seen += 1
    assert seen == 8                                 # four FMUs, two Linux platforms each


@pytest.mark.slow
def test_an_installed_package_without_git_builds_with_its_sources_date(tmp_path):
    """A wheel of this checkout, installed where no git is, stamps its FMUs with the last commit's time (as
    the checkout does), not with the install time."""
    import datetime
    import subprocess
    import sys
    root = Path(__file__).resolve().parents[1]
    commit = subprocess.run(["git", "-C", str(root), "log", "-1", "--format=%ct"], capture_output=True, text=True)
    assert commit.returncode == 0, "the tests run in a git checkout (CI: a fresh clone)"
    env = {k: v for k, v in os.environ.items() if k != "SOURCE_DATE_EPOCH"}
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path / "wheel"), str(root)],
                   check=True, capture_output=True, env=env)
    wheel = next((tmp_path / "wheel").glob("*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(tmp_path / "site"),
                    str(wheel)], check=True, capture_output=True, env=env)
    script = ("import sys; sys.path.insert(0, sys.argv[1]); import beermat_fmi.fmu_build as b; "
              "assert b.__file__.startswith(sys.argv[1]), b.__file__; "
              "print(b.build_fmu('beermat_fmi.model.effective:model', 3, sys.argv[2], platforms=['native']))")
    proc = subprocess.run([sys.executable, "-c", script, str(tmp_path / "site"), str(tmp_path / "out")],
                          capture_output=True, text=True, cwd=tmp_path, env={**env, "GIT_DIR": str(tmp_path / "no-git")})
    assert proc.returncode == 0, proc.stderr
    stamp = read_model_description(proc.stdout.strip()).generationDateAndTime
    expected = datetime.datetime.fromtimestamp(int(commit.stdout), datetime.timezone.utc)
    assert stamp == expected.strftime("%Y-%m-%dT%H:%M:%SZ")
