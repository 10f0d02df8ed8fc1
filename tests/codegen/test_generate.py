"""The generated tree: up to date, deterministic, compiled C equal to CasADi, other panel counts,
and the stand-alone C example against the same RK4 integration done through CasADi."""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from solardeploy.codegen.generate import reference_configs, render_tree, tree_differences, write_tree
from solardeploy.modeling.config import load_config_for
from solardeploy.pipeline import compile_and_check, ensure_model
from solardeploy.runtime.model_store import COMMITTED_TREE as GENERATED_DIR
from solardeploy.runtime.model_store import parameter_vector
from solardeploy.runtime.native.compiler import compile_executable
from solardeploy.tests.conftest import source_checkout

PACKAGE = GENERATED_DIR.parent


def test_committed_tree_is_up_to_date():
    files, _ = render_tree(reference_configs())
    assert tree_differences(files, GENERATED_DIR) == []


def test_manifest_names_functions_and_parameters():
    manifest = json.loads((GENERATED_DIR / "manifest.json").read_text())
    assert manifest["default"] == "array3_stribeck"
    assert set(manifest["models"]) == {"array3_stribeck", "array3_lugre", "array3_torque"}  # every law
    entry = manifest["models"]["array3_stribeck"]
    names = [p["name"] for p in entry["parameters"]]
    assert "latch.cmax" in names and "bus.inertia[0,1]" in names and "hinges.root_point[2]" in names
    assert entry["parameters"][names.index("latch.cmax")]["default"] == 2000.0
    fns = {f["name"]: f for f in entry["functions"]}
    assert {"mass_matrix", "forward_dynamics", "energy", "momentum", "controller"} <= set(fns)
    fd = fns["forward_dynamics"]
    assert [i["name"] for i in fd["inputs"]] == ["x", "tau_c", "p"]
    assert [o["name"] for o in fd["outputs"]][:3] == ["x_dot", "wrench", "tau_friction"]
    assert fd["outputs"][1]["shape"] == [6, 4]
    for f in entry["functions"]:
        assert (GENERATED_DIR / f["file"]).exists()
        # each function is defined in the C file the manifest names, and in no other
        defining = [rel for rel in entry["c_sources"] if f"int {f['c_symbol']}(const casadi_real** arg"
                    in (GENERATED_DIR / rel).read_text()]
        assert defining == [f["c_source"]]
    assert set(entry["simulation_c_sources"]) < set(entry["c_sources"])
    text = "".join(p.read_text(errors="replace") for p in GENERATED_DIR.rglob("*") if p.is_file()
                   and p.suffix in {".c", ".h", ".json", ".md", ".txt", ""})
    assert str(PACKAGE) not in text  # no absolute paths
    assert str(PACKAGE.parent) not in text
    checkout = source_checkout()
    assert checkout is None or str(checkout) not in text


def test_generation_is_deterministic_across_hash_seeds(tmp_path):
    """Two fresh generator processes (empty derivation caches) under different hash seeds."""
    def run(seed: int) -> Path:
        out = tmp_path / f"out{seed}"
        env = {**os.environ, "PYTHONHASHSEED": str(seed), "SOLARDEPLOY_CACHE": str(tmp_path / f"c{seed}")}
        subprocess.run([sys.executable, "-m", "solardeploy", "generate", "--no-compile", "--out", str(out)],
                       check=True, env=env, cwd=tmp_path, capture_output=True)
        return out
    with ThreadPoolExecutor(2) as pool:
        a, b = pool.map(run, (1, 4242))
    files_a = {p.relative_to(a): p.read_bytes() for p in a.rglob("*") if p.is_file()}
    files_b = {p.relative_to(b): p.read_bytes() for p in b.rglob("*") if p.is_file()}
    assert len(files_a) > 20
    assert files_a == files_b
    committed = {p.relative_to(GENERATED_DIR): p.read_bytes() for p in GENERATED_DIR.rglob("*")
                 if p.is_file() and "__pycache__" not in p.parts}
    assert files_a == committed


def test_check_command_names_stale_files_and_the_fix(tmp_path):
    files, _ = render_tree(reference_configs())
    out = tmp_path / "tree"
    manifest = json.loads(files["manifest.json"])
    older = dict(manifest, files={**manifest["files"],
                                  "array3_stribeck/obsolete.casadi": hashlib.sha256(b"old").hexdigest()})
    older_files = {**files, "array3_stribeck/obsolete.casadi": b"old",  # an older generator wrote it
                   "manifest.json": json.dumps(older).encode()}
    write_tree(older_files, out)
    write_tree(files, out)  # no longer produced: removed, since the old manifest lists it as written
    assert not (out / "array3_stribeck" / "obsolete.casadi").exists()
    write_tree(older_files, out)
    target = out / "array3_stribeck" / "energy.casadi"
    target.write_bytes(target.read_bytes() + b" ")
    (out / "array3_stribeck" / "deploy.o").write_bytes(b"a user's build product")
    # the old manifest (with obsolete.casadi) is what the folder holds now
    proc = subprocess.run([sys.executable, "-m", "solardeploy", "generate", "--check", "--out", str(out)],
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 1
    assert "differs: array3_stribeck/energy.casadi" in proc.stderr
    assert "extra: array3_stribeck/obsolete.casadi" in proc.stderr
    assert "deploy.o" not in proc.stderr  # not the generator's file
    assert f"solardeploy generate --out {out}" in proc.stderr  # the command that fixes this folder
    assert "array3_stribeck/energy.casadi" in manifest["files"]


def test_generate_never_removes_files_it_did_not_write(tmp_path):
    """The reported data loss: user files in --out survive; a foreign folder is refused outright."""
    out = tmp_path / "d"
    (out / "sub").mkdir(parents=True)
    (out / "a.txt").write_text("x")
    (out / "sub" / "b.csv").write_text("y")
    (out / ".hidden").mkdir()
    (out / ".hidden" / "c").write_text("z")
    proc = subprocess.run([sys.executable, "-m", "solardeploy", "generate", "--no-compile", "--friction",
                           "stribeck", "--out", str(out)], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 2
    assert "holds no solardeploy tree" in proc.stderr and "Traceback" not in proc.stderr
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == [
        ".hidden/c", "a.txt", "sub/b.csv"]
    # in a folder that holds a tree, the user's own files stay through regeneration
    tree = tmp_path / "tree"
    files, _ = render_tree(reference_configs()[:1])
    write_tree(files, tree)
    (tree / "notes.txt").write_text("mine")
    (tree / "array3_stribeck" / "build").mkdir()
    (tree / "array3_stribeck" / "build" / "lib.a").write_bytes(b"!<arch>")
    write_tree(files, tree)
    assert (tree / "notes.txt").read_text() == "mine"
    assert (tree / "array3_stribeck" / "build" / "lib.a").exists()
    assert tree_differences(files, tree) == []


def test_generate_outside_a_checkout_needs_out(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "solardeploy", "generate", "--no-compile"],
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 2
    assert "--out is required" in proc.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("panels", [1, 2, 4])
def test_other_panel_counts_generate_compile_and_match(tmp_path, panels):
    """N = 1, 2, 4 panels: derive, render, write, compile (-Wall -Wextra -Werror), load, compare."""
    cfg = load_config_for(panels=panels)
    files, rendered = render_tree([cfg])
    write_tree(files, tmp_path)
    worst = compile_and_check(rendered, tmp_path)
    assert max(worst[rendered[0].name].values()) < 1e-12
    assert rendered[0].model.n_hinges == panels + 1


def test_committed_c_matches_casadi():
    _, rendered = render_tree(reference_configs())
    worst = compile_and_check(rendered, GENERATED_DIR)
    for name, errs in worst.items():
        assert max(errs.values()) < 1e-12, (name, errs)


def _casadi_rk4(fd: ca.Function, p: np.ndarray, x0: np.ndarray, h: float, steps: int,
                pawl: tuple[slice, list[int], np.ndarray] | None = None) -> np.ndarray:
    """RK4 over forward_dynamics; with ``pawl`` = (theta's columns, the positions of latch.engaged[k]
    in p, x2 per hinge) each pawl engages at the first step end at or past x2 (the fixed-step mode's
    rule, docs/model.md)."""
    x, q = ca.SX.sym("x", x0.size), ca.SX.sym("p", p.size)
    tau = ca.DM.zeros(3)

    def f(z):
        return fd(z, tau, q)[0]
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    step = ca.Function("rk4_step", [x, q], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    p, state = p.copy(), np.asarray(x0, dtype=float)
    for _ in range(steps):
        state = np.asarray(step(state, p)).ravel()
        if pawl is not None:
            theta, engaged_at, x2 = pawl
            for k, i in enumerate(engaged_at):
                if state[theta][k] >= x2[k]:
                    p[i] = 1.0
    return state


@pytest.mark.slow  # default-run time (issue 35): CI's slow set runs it
def test_fixed_step_mode_matches_an_independent_rk4_and_its_example_runs(tmp_path):
    """<model>_sim_step_fixed (the core's RK4) over 15 s at 1 ms from the stowed state against
    RK4 written here in CasADi over the saved forward_dynamics: the same state to 1e-9; and the
    generated real-time example builds from the tree (C99, -Werror) and reports every hinge latched."""
    import ctypes

    from solardeploy.runtime.native.simulation_library import double_pointer, simulation_library

    cfg = load_config_for()
    model = ensure_model(cfg)
    folder = GENERATED_DIR / model.name
    p = parameter_vector(cfg, model)
    x0 = np.zeros(model.n_x)  # the stowed state the examples start from
    x0[model.state_slice("quat").start] = 1.0
    x0[model.state_slice("theta")] = cfg.hinges.stowed_angle
    t_end, h = 15.0, 1e-3
    library = simulation_library(model)
    opts = library.options_type()
    library.symbol("options_default")(ctypes.byref(opts))
    handle = ctypes.c_void_p()
    assert library.symbol("create")(double_pointer(p), double_pointer(x0), ctypes.byref(opts),
                                    ctypes.byref(handle), None, 0) == 0
    for _ in range(round(t_end / h)):
        assert library.symbol("step_fixed")(handle, h) == 0
    x_c, t = np.zeros(model.n_x), ctypes.c_double()
    library.symbol("state")(handle, ctypes.byref(t), double_pointer(x_c))
    library.symbol("free")(handle)
    assert t.value == pytest.approx(t_end)
    x2 = np.asarray(cfg.hinges.deployed_angle) + cfg.latch.x2_offset
    engaged_at = [model.parameter_position(f"latch.engaged[{k}]") for k in range(model.n_hinges)]
    x_py = _casadi_rk4(model.function("forward_dynamics"), p, x0, h, round(t_end / h),
                       (model.state_slice("theta"), engaged_at, x2))
    assert np.max(np.abs(x_c - x_py)) < 1e-9
    # and it did deploy: every hinge inside its latch (above the release angle) at 15 s
    deployed = np.array(cfg.hinges.deployed_angle)
    assert np.all(x_c[model.state_slice("theta")] > deployed + cfg.latch.x1_offset)
    # linked from the simulation core's files alone: an executable has no unresolved symbol
    sources = [folder / "examples" / "realtime.c",
               *(folder.parent / r for r in model.entry["simulation_c_sources"])]
    exe = compile_executable(sources, tmp_path / "realtime", include_dirs=[folder], optimisation="-O1")
    for method in ("rk4", "frame"):  # both fixed methods of the example deploy
        out = subprocess.run([str(exe), str(t_end), str(h), "none", method], capture_output=True, text=True,
                             check=True).stdout
        assert out.startswith(f"method {method}, substepped frames "), out
        latch_line = next(line for line in out.splitlines() if line.startswith("latch_time"))
        latch = [float(v) for v in latch_line.split()[1:]]
        assert len(latch) == model.n_hinges and all(0.0 < v < t_end for v in latch)
    # the timing line states the ratio to real time the right way round
    timing = re.search(r"worst ([0-9.]+) us .*?\(([0-9.e+]+)x (faster|slower) than real time", out)
    assert timing, out
    worst_s, ratio = float(timing[1]) * 1e-6, float(timing[2])
    assert (timing[3] == "faster") == (worst_s <= h)
    assert ratio == pytest.approx(max(h / worst_s, worst_s / h), rel=1e-2)
    sources[0] = folder / "examples" / "deploy.c"  # the adaptive example builds -Werror too and deploys
    exe = compile_executable(sources, tmp_path / "deploy", include_dirs=[folder], optimisation="-O1")
    out = subprocess.run([str(exe), "15"], capture_output=True, text=True, check=True).stdout
    latch = [float(v) for v in out.splitlines()[1].split()[1:]]
    assert len(latch) == model.n_hinges and all(0.0 < v < t_end for v in latch)


def test_generate_compiles_each_model_while_the_next_renders_and_checks_it(tmp_path):
    """`generate` with its compile (runtime: each model's library built from a staged copy of its
    files while the next model renders): every model's compiled C equals its CasADi evaluation, the
    compile stage is reported, and the tree is byte for byte the one `--no-compile` writes."""
    def run(*extra: str) -> tuple[subprocess.CompletedProcess, dict]:
        out = tmp_path / ("compiled" if not extra else "plain")
        proc = subprocess.run([sys.executable, "-m", "solardeploy", "generate", "--panels", "1", *extra,
                               "--out", str(out)],
                              env=os.environ, cwd=tmp_path, capture_output=True, text=True, timeout=600)
        files = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
        return proc, files

    compiled, with_compile = run()
    assert compiled.returncode == 0, compiled.stderr[-2000:]
    assert compiled.stdout.count("compiled C matches CasADi") == 3, compiled.stdout  # the three laws
    assert "compile the C of 3 model(s)" in compiled.stderr
    plain, without = run("--no-compile")
    assert plain.returncode == 0, plain.stderr[-2000:]
    assert with_compile == without
