"""The installed package: one top-level name, every source subpackage in the wheel, the layers'
import arrows, and a simulation that never imports SymPy."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import solardeploy
from solardeploy.tests.conftest import source_checkout

PACKAGE = Path(solardeploy.__file__).resolve().parent
LAYERS = ("modeling", "codegen", "generated", "runtime", "validation", "benchmarks", "tests")
#: what each production layer may import of the package (besides itself); validation, benchmarks
#: and tests may import everything, the top-level modules (cli, pipeline) every layer
ALLOWED = {
    "modeling": set(),
    "codegen": {"modeling"},
    "runtime": {"modeling"},
    "generated": set(),
}


def _imports(path: Path) -> set[str]:
    """Absolute module names a source file imports (at any depth: lazy imports count too)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _layer_files(layer: str) -> list[Path]:
    return sorted(p for p in (PACKAGE / layer).rglob("*.py") if "__pycache__" not in p.parts)


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_layers_import_only_downstream(layer):
    bad = []
    for path in _layer_files(layer):
        for name in _imports(path):
            parts = name.split(".")
            if parts[0] != "solardeploy" or len(parts) < 2:
                continue
            target = parts[1]
            if target != layer and target not in ALLOWED[layer]:
                bad.append(f"{path.relative_to(PACKAGE)} imports {name}")
    assert bad == []


def test_runtime_imports_neither_sympy_nor_the_generator():
    bad = [f"{p.relative_to(PACKAGE)} imports {n}" for p in _layer_files("runtime") for n in _imports(p)
           if n.split(".")[0] == "sympy" or n.startswith("solardeploy.codegen")]
    assert bad == []


def _module_level_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    return {a.name for node in tree.body if isinstance(node, ast.Import) for a in node.names} | {
        node.module for node in tree.body if isinstance(node, ast.ImportFrom) and node.module}


def test_no_production_module_imports_validation_benchmarks_or_tests():
    """Only the command line reaches validation and the benchmarks, and only inside the validate and
    bench commands."""
    production = [*(PACKAGE / n for n in ("__init__.py", "__main__.py", "pipeline.py")),
                  *(p for layer in ALLOWED for p in _layer_files(layer))]
    apart = ("solardeploy.validation", "solardeploy.benchmarks", "solardeploy.tests")
    bad = [f"{p.relative_to(PACKAGE)} imports {n}" for p in production for n in _imports(p)
           if n.startswith(apart)]
    assert bad == []
    cli = PACKAGE / "cli.py"
    top_level = _module_level_imports(cli)
    assert not any(n.startswith(apart) for n in top_level)
    assert {n for n in _imports(cli) if n.startswith(apart)} == {
        "solardeploy.validation.validate", "solardeploy.benchmarks.bench"}


def test_the_bench_runs_the_registrys_sections_in_their_order():
    from solardeploy.benchmarks.bench import section_table
    from solardeploy.modeling.name_tables import BENCH_SECTIONS

    assert tuple(section_table(1, False)) == BENCH_SECTIONS.names


def test_simulate_imports_no_sympy(tmp_path):
    """The default simulation in a fresh process: SymPy is never loaded (nor the generator)."""
    code = ("import sys\n"
            "from solardeploy.cli import main\n"
            f"rc = main(['simulate', '--scenario', 'free', '--no-plots', '--out', {str(tmp_path / 'out')!r}])\n"
            "loaded = sorted(m for m in sys.modules if m.split('.')[0] == 'sympy' "
            "or m.startswith('solardeploy.codegen'))\n"
            "print('LOADED', loaded)\n"
            "sys.exit(rc)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "LOADED []" in proc.stdout
    assert (tmp_path / "out" / "summary.json").is_file()


def test_python_dash_m_runs_the_command(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "solardeploy", "config"], capture_output=True, text=True,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "valid (a 3-panel solar array" in proc.stdout


def _source_packages(root: Path) -> set[str]:
    found = {"solardeploy"}
    for layer in LAYERS:
        for init in (root / layer).rglob("__init__.py"):
            if "__pycache__" not in init.parts:
                found.add(".".join(["solardeploy", *init.parent.relative_to(root).parts]))
    return found


@pytest.mark.slow  # default-run time (issue 35): CI's slow set runs it
def test_wheel_holds_one_top_level_package_with_every_subpackage(tmp_path):
    checkout = source_checkout()
    if checkout is None:
        pytest.skip("needs the source checkout (set SOLARDEPLOY_SOURCE or install from a local folder)")
    source = tmp_path / "source"  # a copy: no build/ folder of an earlier build can leak into the wheel
    shutil.copytree(checkout, source,
                    ignore=shutil.ignore_patterns(".git", "build", "*.egg-info", "__pycache__"))
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path),
                           str(source)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (wheel,) = tmp_path.glob("solardeploy-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert top == {"solardeploy"}
    in_wheel = {".".join(Path(n).parent.parts) for n in names if n.endswith("/__init__.py")}
    assert _source_packages(checkout) <= in_wheel
    # and the files the runtime reads at run time
    for data in ("solardeploy/codegen/sim_core/sim_api.c", "solardeploy/codegen/sim_core/examples/deploy.c",
                 "solardeploy/generated/array3_stribeck/sim_api.c", "solardeploy/modeling/schema.py",
                 "solardeploy/generated/manifest.json", "solardeploy/tests/data/reference.toml"):
        assert data in names
    assert "solardeploy/setup.py" not in names


def test_installed_package_has_every_source_module():
    """What is installed is what the checkout holds (a left-out subpackage fails here too)."""
    checkout = source_checkout()
    if checkout is None:
        pytest.skip("needs the source checkout (set SOLARDEPLOY_SOURCE or install from a local folder)")
    installed = {p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*.py")
                 if "__pycache__" not in p.parts}
    source = {p.relative_to(checkout).as_posix() for layer in LAYERS for p in (checkout / layer).rglob("*.py")
              if "__pycache__" not in p.parts}
    assert source <= installed


#: the test extra's independent codes, and the project functions that need each (validation/)
OPTIONAL = {"pinocchio": ("pinocchio", "pinocchio_comparison", "pinocchio_tree", "pinocchio_configuration",
                          "pinocchio_joint_configuration", "time_pinocchio_aba"),
            "mujoco": ("mujoco", "mujoco_comparison", "mujoco_tree"),
            "fmpy": ("fmpy",), "Basilisk": ("Basilisk",), "html5lib": ("html5lib",),
            "hypothesis": ("hypothesis",)}


def _skips(node: ast.AST) -> set[str]:
    """The packages ``pytest.importorskip`` is called for inside ``node``."""
    return {c.args[0].value for c in ast.walk(node) if isinstance(c, ast.Call)
            and getattr(c.func, "attr", getattr(c.func, "id", "")) == "importorskip"
            and c.args and isinstance(c.args[0], ast.Constant)}


def _uses(node: ast.AST) -> set[str]:
    """The optional packages ``node`` imports or calls into."""
    names = set()
    for n in ast.walk(node):
        if isinstance(n, ast.Import):
            names |= {a.name.split(".")[0] for a in n.names}
        elif isinstance(n, ast.ImportFrom):
            names |= {(n.module or "").split(".")[0], *(a.name for a in n.names)}
        elif isinstance(n, ast.Name):
            names.add(n.id)
    return {pkg for pkg, marks in OPTIONAL.items() if names & set(marks)}


def test_every_test_that_needs_the_test_extra_skips_without_it():
    """The default suite passes with the base install alone (measured: 526 passed, 14 skipped, each
    skip naming the missing package): every test module or test function that imports one of the
    test extra's codes, or calls a reference built on one, asks ``pytest.importorskip`` for it."""
    bad = []
    for path in sorted(Path(__file__).parent.rglob("test_*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        outside = [n for n in tree.body if not isinstance(n, ast.FunctionDef | ast.ClassDef)]
        module_skips = _skips(ast.Module(outside, []))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef):
                missing = _uses(node) - module_skips - _skips(node)
                if missing:
                    bad.append(f"{path.name}::{node.name} needs {sorted(missing)}")
        top = ast.Module([n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)], [])
        if _uses(top) - module_skips:
            bad.append(f"{path.name} imports {sorted(_uses(top) - module_skips)} at its top")
    assert bad == []


def test_the_installed_package_holds_the_data_files_it_reads():
    """Every package-data file the code opens through importlib.resources is installed with it (a
    package-data key that names no package drops its files from the wheel, silently)."""
    from importlib import resources

    for package, name in (("solardeploy.runtime.report", "deployment_view.js"),
                          ("solardeploy.benchmarks", "results_first_use.json"),
                          ("solardeploy.runtime.montecarlo", "default_dispersions.toml"),
                          ("solardeploy.codegen", "templates/sim_tables.h.j2"),
                          ("solardeploy.codegen", "templates/parameters.h.j2")):
        assert resources.files(package).joinpath(name).is_file(), (package, name)
