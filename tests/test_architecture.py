"""The architecture holds: the FMU builder knows no model, project modules import each other without
cycles (module- and function-level imports alike), and files and functions stay small."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
#: source folders and the package names they are installed as (pyproject.toml)
PACKAGES = {"beermat_fmi": ROOT / "beermat_fmi", "beermat_fmi.model": ROOT / "model",
            "beermat_fmi.fmu_build": ROOT / "fmu_build"}
MAX_FILE_LINES, MAX_FUNCTION_LINES = 500, 80


def project_modules() -> dict:
    """{module name: path} of every Python file of the installed packages."""
    modules = {}
    for package, folder in PACKAGES.items():
        for path in sorted(folder.rglob("*.py")):
            name = ".".join((package, *path.relative_to(folder).with_suffix("").parts))
            modules[name.removesuffix(".__init__")] = path
    return modules


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(modules: dict) -> dict:
    """{module: set of project modules it imports anywhere in its file (top level or inside functions)}."""
    graph = {}
    for name, path in modules.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                where = _resolve(name, path.name == "__init__.py", node)
                found = [f"{where}.{a.name}" if f"{where}.{a.name}" in modules else where for a in node.names]
            else:
                continue
            for target in found:
                while target and target not in modules:          # 'a.b.func' -> 'a.b'
                    target = target.rpartition(".")[0]
                if target:
                    parts = target.split(".")
                    for i in range(1, len(parts) + 1):           # importing a.b.c runs a and a.b first
                        ancestor = ".".join(parts[:i])
                        if ancestor in modules and not name.startswith(ancestor + ".") and ancestor != name:
                            targets.add(ancestor)
        graph[name] = targets
    return graph


def cycles(graph: dict) -> list:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_fmu_builder_imports_no_model_and_nothing_else_of_the_project():
    graph = imports(project_modules())
    builder = {m: t for m, t in graph.items() if m.startswith("beermat_fmi.fmu_build")}
    assert builder, "no builder modules found"
    outside = {m: sorted(t for t in ts if not t.startswith("beermat_fmi.fmu_build")) for m, ts in builder.items()}
    assert {m: ts for m, ts in outside.items() if ts} == {}


def test_the_project_modules_import_each_other_without_cycles():
    assert cycles(imports(project_modules())) == []


def test_the_checks_see_a_planted_import_and_a_cycle(tmp_path):
    """The two tests above would fail: a builder module importing the model, and a cycle."""
    (tmp_path / "a.py").write_text("def f():\n    from beermat_fmi.model import full\n")
    (tmp_path / "b.py").write_text("from . import a\n")
    (tmp_path / "__init__.py").write_text("")
    modules = {"beermat_fmi.fmu_build.a": tmp_path / "a.py", "beermat_fmi.fmu_build.b": tmp_path / "b.py",
               "beermat_fmi.model.full": ROOT / "model" / "full.py", "beermat_fmi.model": ROOT / "model" / "__init__.py"}
    graph = imports(modules)
    assert "beermat_fmi.model.full" in graph["beermat_fmi.fmu_build.a"]
    assert "beermat_fmi.fmu_build.a" in graph["beermat_fmi.fmu_build.b"]
    assert cycles({"x": {"y"}, "y": {"z"}, "z": {"x"}, "w": {"x"}}) == [["x", "y", "z"]]


@pytest.mark.parametrize("folder", ["beermat_fmi", "model", "fmu_build"])
def test_no_python_file_is_over_500_lines_and_no_function_over_80(folder):
    long_files, long_functions = [], []
    for path in sorted((ROOT / folder).rglob("*.py")):
        text = path.read_text()
        if len(text.splitlines()) > MAX_FILE_LINES:
            long_files.append(f"{path.relative_to(ROOT)}: {len(text.splitlines())} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long_functions.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: {n} lines")
    assert long_files == [] and long_functions == []


def test_the_flat_layouts_module_names_still_import_the_same_modules():
    import importlib

    import beermat_fmi
    for old, new in beermat_fmi.MOVED.items():
        assert importlib.import_module(f"beermat_fmi.{old}") is importlib.import_module(new), old
    from beermat_fmi.simulate import simulate               # the README's former paths
    from beermat_fmi.runtime.simulate import simulate as moved
    assert simulate is moved
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("beermat_fmi.no_such_module")


@pytest.mark.parametrize("module", ["beermat_fmi.runtime.simulate", "beermat_fmi.runtime.fmu_files",
                                    "beermat_fmi.fmu_build", "beermat_fmi.cli"])
def test_running_fmus_does_not_import_casadi(module, tmp_path):
    """Running an FMU through FMPy needs no CasADi: these import without it (a fresh interpreter, outside
    the source tree: the installed package), and the builder's public names still resolve on first use."""
    import subprocess
    import sys
    code = (f"import sys, {module}; assert 'casadi' not in sys.modules, 'casadi imported'; "
            "from beermat_fmi.fmu_build import OdeModel, build_fmu, FmuInterface; assert 'casadi' in sys.modules")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr


def test_the_clis_simulate_of_a_built_fmu_does_not_import_casadi(build_dir, tmp_path):
    """beermat-fmi simulate full (the FMU built, found by the sources' key) and simulate FILE.fmu: no CasADi,
    so the command starts in the time of its imports and FMPy alone."""
    import os
    import subprocess
    import sys
    code = ("import sys, io, contextlib; from beermat_fmi import cli\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    assert cli.main(['simulate', sys.argv[1], '--stop-time', '0.05']) == 0\n"
            "assert 'casadi' not in sys.modules, 'casadi imported'\n")
    env = {k: v for k, v in os.environ.items() if k != "BEERMAT_FMI_BUILD"}
    subprocess.run([sys.executable, "-m", "beermat_fmi", "simulate", "full", "--stop-time", "0.01"], env=env,
                   capture_output=True, timeout=600, cwd=tmp_path)              # 'full' built once into the cache
    for fmu in ("full", str(build_dir / "BeerMat-fmi3.fmu")):
        proc = subprocess.run([sys.executable, "-c", code, fmu], capture_output=True, text=True, timeout=120,
                              cwd=tmp_path, env=env)
        assert proc.returncode == 0, proc.stderr
