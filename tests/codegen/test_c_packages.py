"""The generated C as a product for other build systems: two models in one program, an installed
CMake package found by find_package, the pkg-config file, the Makefile out of the source folder.
Each consumer's numbers must equal the CasADi evaluation of the model's saved functions."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from solardeploy.codegen.library_files import CORE_SOURCES
from solardeploy.runtime.model_store import COMMITTED_TREE, read_tree
from solardeploy.runtime.native.compiler import compile_executable
from solardeploy.tests.conftest import solardeploy_cli
from solardeploy.tests.numeric import random_x

MODELS = ("array3_stribeck", "array3_lugre")


def _state(model, rng: np.random.Generator) -> np.ndarray:
    return random_x(model.block_ranges, rng, np.zeros(model.n_hinges), angles=(0.2, 1.2), position=0.0,
                    velocity=0.05, rate=0.05, hinge_rates=0.05, bristles=0.05)


def _consumer_source(names: tuple[str, ...], states: dict[str, np.ndarray]) -> str:
    """A C program printing x_dot of forward_dynamics of each model at a given state (default p)."""
    lines = ["#include <stdio.h>", "#include <string.h>"]
    lines += [f'#include "{n}.h"\n#include "{n}_parameters.h"' for n in names]
    lines += ["int main(void) {", "    int i;"]
    for n in names:
        fd, upper = f"{n}_forward_dynamics", n.upper()
        x = ", ".join(repr(float(v)) for v in states[n])
        lines += [
            "    {",
            f"        static const double x[{upper}_N_X] = {{{x}}};",
            "        const double tau[3] = {0.1, -0.2, 0.05};",
            f"        double x_dot[{upper}_N_X], residual;",
            f"        const casadi_real *arg[{fd}_SZ_ARG];",
            f"        casadi_real *res[{fd}_SZ_RES];",
            f"        casadi_int iw[{fd}_SZ_IW + 1];",
            f"        casadi_real w[{fd}_SZ_W + 1];",
            f"        if (strcmp({n}_structure_hash(), {upper}_STRUCTURE_HASH) != 0) return 3;",
            f"        arg[0] = x; arg[1] = tau; arg[2] = {n}_p_default;",
            "        res[0] = x_dot; res[1] = NULL; res[2] = NULL; res[3] = &residual; res[4] = NULL;",
            f"        if ({fd}(arg, res, iw, w, 0)) return 1;",
            f'        for (i = 0; i < {upper}_N_X; ++i) printf("{n} %d %.17g\\n", i, x_dot[i]);',
            "    }",
        ]
    lines += ["    return 0;", "}", ""]
    return "\n".join(lines)


def _check_output(stdout: str, names: tuple[str, ...], states: dict[str, np.ndarray],
                  tree: Path = COMMITTED_TREE) -> None:
    values: dict[str, dict[int, float]] = {n: {} for n in names}
    for line in stdout.split("\n"):
        if line:
            n, i, v = line.split()
            values[n][int(i)] = float(v)
    for n in names:
        model = read_tree(tree, n)
        p = np.array([q["default"] for q in model.entry["parameters"]])
        ref = np.asarray(model.function("forward_dynamics")(states[n], [0.1, -0.2, 0.05], p)[0]).ravel()
        got = np.array([values[n][i] for i in range(model.n_x)])
        assert np.max(np.abs(got - ref)) <= 1e-12 * max(1.0, float(np.max(np.abs(ref)))), n


def _states(names: tuple[str, ...], tree: Path = COMMITTED_TREE) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    return {n: _state(read_tree(tree, n), rng) for n in names}


@pytest.mark.slow  # default-run time (issue 35): CI's slow set runs it
def test_two_models_link_into_one_program(tmp_path):
    states = _states(MODELS)
    (tmp_path / "both.c").write_text(_consumer_source(MODELS, states))
    # every function file of both models in one program: no symbol of one model clashes with the other's
    manifest = json.loads((COMMITTED_TREE / "manifest.json").read_text())["models"]
    functions = [COMMITTED_TREE / rel for n in MODELS for rel in manifest[n]["c_sources"]
                 if Path(rel).name not in CORE_SOURCES]
    exe = compile_executable([tmp_path / "both.c", *functions],
                             tmp_path / "both", include_dirs=[COMMITTED_TREE / n for n in MODELS])
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    _check_output(out, MODELS, states)


def _need(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        pytest.skip(f"{tool} is not installed")
    return path


def _install(source: Path, name: str, root: Path) -> Path:
    """The model folder ``source`` configured without a prefix, built (warnings as errors) and
    installed with ``cmake --install --prefix`` (the README's route: the prefix is chosen at install
    time, not at configure time) into a fresh prefix under ``root``."""
    prefix, build = root / "prefix", root / "build"
    subprocess.run(["cmake", "-S", str(source), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release",
                    f"-D{name.upper()}_WERROR=ON"], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build), "-j2"], check=True, capture_output=True)
    subprocess.run(["cmake", "--install", str(build), "--prefix", str(prefix)], check=True, capture_output=True)
    return prefix


@pytest.fixture(scope="module")
def installed_prefix(tmp_path_factory) -> Path:
    """array3_stribeck configured, built (warnings as errors) and installed into a fresh prefix."""
    _need("cmake")
    return _install(COMMITTED_TREE / MODELS[0], MODELS[0], tmp_path_factory.mktemp("cmake"))


def _find_package_consumer(name: str, source: str, prefix: Path, root: Path) -> str:
    """The standard output of a CMake project that finds the installed package and runs ``source``."""
    app = root / "app"
    app.mkdir(parents=True)
    (app / "main.c").write_text(source)
    (app / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.14)\nproject(consumer C)\n"
        f"find_package({name} 0.1 CONFIG REQUIRED)\n"
        f"add_executable(app main.c)\ntarget_link_libraries(app PRIVATE solardeploy::{name})\n")
    build = root / "build"
    subprocess.run(["cmake", "-S", str(app), "-B", str(build), f"-DCMAKE_PREFIX_PATH={prefix}"],
                   check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True)
    return subprocess.run([str(build / "app")], capture_output=True, text=True, check=True).stdout


def test_find_package_consumer_matches_casadi(installed_prefix, tmp_path):
    name = MODELS[0]
    states = _states((name,))
    out = _find_package_consumer(name, _consumer_source((name,), states), installed_prefix, tmp_path)
    _check_output(out, (name,), states)


def _wing_layout_source(name: str) -> str:
    """A C program printing, for each wing, where its hinge angles, rates (and bristle states)
    start in x, from the installed header's macros."""
    upper = name.upper()
    lines = ["#include <stdio.h>", f'#include "{name}_parameters.h"', "int main(void) {",
             f'    printf("wings %d %d\\n", {upper}_N_WINGS, {upper}_HINGES_PER_WING);']
    for w in (1, 2):
        for block in ("THETA", "THETA_DOT"):
            lines.append(f'    printf("wing{w} {block.lower()} %d\\n", {upper}_X_{block}_WING{w});')
    lines += ["    return 0;", "}", ""]
    return "\n".join(lines)


@pytest.mark.slow  # a two-wing model is generated, then its package built and installed
def test_the_two_wing_package_installs_with_its_wing_layout_and_matches_casadi(tmp_path):
    """Two wings of 3 panels as a C user gets them: generated into a tree of its own, built with
    warnings as errors and installed by CMake, found by find_package. forward_dynamics equals the
    CasADi evaluation at random states, and the header's per-wing offsets are each wing's hinges
    (wing 2's angles right after wing 1's, its hinge names wing 2's)."""
    _need("cmake")
    tree = tmp_path / "tree"
    proc = solardeploy_cli("generate", "--wings", "2", "--friction", "stribeck", "--no-compile",
                           "--out", str(tree), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    name = "array3x2_stribeck"
    model = read_tree(tree, name)
    assert model.wings == 2 and model.n_hinges == 8 and model.spec.panels == 3
    prefix = _install(tree / name, name, tmp_path / "cmake")
    states = _states((name,), tree)
    out = _find_package_consumer(name, _consumer_source((name,), states), prefix, tmp_path / "fd")
    _check_output(out, (name,), states, tree)

    out = _find_package_consumer(name, _wing_layout_source(name), prefix, tmp_path / "layout")
    printed = dict(line.rsplit(" ", 1) for line in out.splitlines())
    assert printed["wings 2"] == "4"
    theta, theta_dot = model.state_slice("theta"), model.state_slice("theta_dot")
    for w, label in ((0, "wing 1"), (1, "wing 2")):
        start = int(printed[f"wing{w + 1} theta"])
        assert start == theta.start + 4 * w
        assert int(printed[f"wing{w + 1} theta_dot"]) == theta_dot.start + 4 * w
        names = list(model.structure.hinge_names)[start - theta.start:start - theta.start + 4]
        assert all(label in n for n in names), names
        assert model.entry["wing_blocks"][f"wing{w + 1}"]["theta"] == {
            "start": start, "stop": start + 4, "unit": "rad", "doc": f"hinge angles of wing {w + 1}",
            "nominal": 1.0}


def test_pkg_config_consumer_matches_casadi(installed_prefix, tmp_path):
    _pkg_config_consumer(installed_prefix, tmp_path)


def test_the_installed_package_is_relocatable(installed_prefix, tmp_path):
    """The installed tree copied elsewhere (a package manager's staging, a moved prefix) still
    serves both consumers: the .pc file and the CMake config find their prefix from where they are."""
    moved = tmp_path / "elsewhere" / "prefix"
    shutil.copytree(installed_prefix, moved, symlinks=True)
    pc = next(moved.glob("lib*/pkgconfig")) / f"{MODELS[0]}.pc"
    assert str(installed_prefix) not in pc.read_text()  # no absolute path of the first prefix
    _pkg_config_consumer(moved, tmp_path / "pc")
    states = _states((MODELS[0],))
    out = _find_package_consumer(MODELS[0], _consumer_source((MODELS[0],), states), moved, tmp_path / "fp")
    _check_output(out, (MODELS[0],), states)


def _pkg_config_consumer(prefix: Path, tmp_path: Path) -> None:
    """A C program built with ``pkg-config --cflags --libs`` against ``prefix`` matches CasADi."""
    _need("pkg-config")
    tmp_path.mkdir(parents=True, exist_ok=True)
    name = MODELS[0]
    states = _states((name,))
    (tmp_path / "main.c").write_text(_consumer_source((name,), states))
    pc_dirs = [str(d) for d in prefix.glob("lib*/pkgconfig")]
    env = {**os.environ, "PKG_CONFIG_PATH": os.pathsep.join(pc_dirs)}
    flags = subprocess.run(["pkg-config", "--cflags", "--libs", "--static", name], env=env,
                           capture_output=True, text=True, check=True).stdout.split()
    cc = shutil.which(os.environ.get("CC", "gcc")) or "cc"
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", str(tmp_path / "main.c"), *flags,
                    "-o", str(tmp_path / "app")], check=True, capture_output=True)
    out = subprocess.run([str(tmp_path / "app")], capture_output=True, text=True, check=True).stdout
    _check_output(out, (name,), states)


def test_makefile_builds_out_of_the_source_folder_with_c99_kept(tmp_path):
    _need("make")
    name = MODELS[0]
    source = tmp_path / "src"
    shutil.copytree(COMMITTED_TREE / name, source)
    before = sorted(p.name for p in source.iterdir())
    # CFLAGS given on the command line must not drop -std=c99 (it comes after, so it wins)
    proc = subprocess.run(["make", "-f", str(source / "Makefile"), f"BUILD={tmp_path / 'out'}", "WERROR=1",
                           "CFLAGS=-O1 -std=gnu89"], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    compile_line = next(line for line in proc.stdout.splitlines() if " -c " in line)
    assert compile_line.index("-std=c99") > compile_line.index("-std=gnu89")
    assert (tmp_path / "out" / f"lib{name}.a").is_file() and (tmp_path / "out" / f"lib{name}.so").is_file()
    assert sorted(p.name for p in source.iterdir()) == before  # nothing written into the model folder
