"""Faults and hostile input: damaged caches, runs that cannot finish, Ctrl-C and SIGTERM, stale output
folders, nonsense configurations. Each test reproduces a reported case and asserts its outcome."""

from __future__ import annotations

import ast
import ctypes
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import solardeploy
from solardeploy.modeling.config import ConfigError, load_config, load_config_for
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.model_store import COMMITTED_TREE, ModelFilesError, cache_tree, find_model, read_tree
from solardeploy.runtime.native.compiler import CompileError, compile_shared
from solardeploy.runtime.native.library_cache import host_library
from solardeploy.runtime.run_folder import RunFolderError, read_run
from solardeploy.runtime.scenarios import SCENARIOS, run_scenario

PACKAGE = Path(solardeploy.__file__).resolve().parent
STUCK = "[friction]\nmu_static = 1000.0\nmu_dynamic = 1000.0\n"  # the hinges never break away
#: DOPRI5 through a stick that never breaks: at its stability limit, about 1e5 steps per second of
#: deployment, so these runs take minutes (the default integrator finishes them in milliseconds)
SLOW = ("--method", "dopri5")
PROBE_C = "double probe_twice(double x) { return 2.0 * x; }\n"


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("SOLARDEPLOY_CACHE", str(folder))
    return folder


def _solardeploy(*args: str, cwd: Path, env: dict | None = None, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "solardeploy", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _session_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    # zombies of the session still answer; count only live processes
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            return True
    return False


# ----------------------------------------------------------------------------- compiled libraries
@pytest.mark.parametrize("damage", ["truncated", "random bytes", "empty"])
def test_damaged_cached_library_is_rebuilt_not_loaded(cache, damage, capfd):
    lib = host_library("probe", {"probe.c": PROBE_C})
    original = lib.read_bytes()
    data = {"truncated": original[: len(original) // 2],
            "random bytes": np.random.default_rng(0).bytes(len(original)), "empty": b""}[damage]
    lib.write_bytes(data)
    capfd.readouterr()
    again = host_library("probe", {"probe.c": PROBE_C})
    assert "failed its digest check" in capfd.readouterr().err
    assert again == lib and again.read_bytes() != data
    probe = ctypes.CDLL(str(again)).probe_twice
    probe.restype, probe.argtypes = ctypes.c_double, [ctypes.c_double]
    assert probe(21.0) == 42.0


def test_several_sources_build_one_library_and_a_failing_one_names_itself(tmp_path):
    """Sources compiled in parallel and linked: the functions of every file are in the library;
    one file that does not compile fails the build with its own name, leaving no library behind
    (nor objects beside where it would be)."""
    good = tmp_path / "twice.c"
    good.write_text("double probe_twice(double x);\n" + PROBE_C)
    other = tmp_path / "thrice.c"
    other.write_text("double probe_thrice(double x);\ndouble probe_thrice(double x) { return 3.0 * x; }\n")
    lib = compile_shared([good, other], tmp_path / "out" / "libboth.so")
    both = ctypes.CDLL(str(lib))
    for name, factor in (("probe_twice", 2.0), ("probe_thrice", 3.0)):
        fn = getattr(both, name)
        fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
        assert fn(7.0) == factor * 7.0
    broken = tmp_path / "broken.c"
    broken.write_text("double probe_broken(double x) { return x +; }\n")
    with pytest.raises(CompileError, match=r"broken\.c"):
        compile_shared([good, broken, other], tmp_path / "fail" / "libfail.so")
    assert not any((tmp_path / "fail").iterdir())


def test_interrupted_parallel_compile_leaves_no_compiler_running():
    """Ctrl-C while compilers run in parallel: the interrupt comes through at once and every
    process the build started is gone."""
    from solardeploy.runtime.native import compiler

    started: list[subprocess.Popen] = []
    real_popen = subprocess.Popen

    def recording_popen(*args, **kwargs):
        proc = real_popen(*args, **kwargs)
        started.append(proc)
        return proc

    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))  # as Ctrl-C, to this process only
    t0 = time.monotonic()
    timer.start()
    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(compiler.subprocess, "Popen", recording_popen)
            with pytest.raises(KeyboardInterrupt):
                compiler._run_compilers([["sleep", "30"], ["sleep", "30"], ["sleep", "30"]], 2)
    finally:
        timer.cancel()
    assert time.monotonic() - t0 < 5.0
    assert len(started) == 2 and all(proc.poll() is not None for proc in started)


# ----------------------------------------------------------------------------- generated trees
def test_flipped_byte_in_a_cached_casadi_file_is_caught_and_repaired(cache):
    cfg = load_config_for(panels=1)
    model = ensure_model(cfg)
    clean = run_scenario(cfg, SCENARIOS["free"])
    target = model.folder / "forward_dynamics.casadi"
    data = bytearray(target.read_bytes())
    data[len(data) // 3] ^= 0x10
    target.write_bytes(bytes(data))
    with pytest.raises(ModelFilesError, match=r"forward_dynamics\.casadi does not match"):
        find_model(cfg)
    repaired = ensure_model(cfg)
    again = run_scenario(cfg, SCENARIOS["free"])
    assert repaired.folder == model.folder
    np.testing.assert_array_equal(again.x, clean.x)


def test_truncated_manifest_is_caught_and_repaired(cache):
    cfg = load_config_for(panels=1)
    model = ensure_model(cfg)
    manifest = cache_tree(cfg) / "manifest.json"
    manifest.write_bytes(manifest.read_bytes()[:1000])
    with pytest.raises(ModelFilesError, match="not a readable solardeploy manifest"):
        find_model(cfg)
    assert ensure_model(cfg).entry == model.entry


def test_damaged_copy_of_the_committed_tree_names_the_file(tmp_path):
    tree = tmp_path / "tree"
    shutil.copytree(COMMITTED_TREE, tree)
    assert read_tree(tree, "array3_stribeck") is not None
    target = tree / "array3_stribeck" / "energy.casadi"
    target.write_bytes(target.read_bytes()[:-7])
    with pytest.raises(ModelFilesError, match=r"energy\.casadi does not match"):
        read_tree(tree, "array3_stribeck")


def test_cache_is_never_unpickled(cache, tmp_path):
    """A pickle-shaped payload where the old derivation cache lived is never executed: nothing in
    the package reads pickle (or marshal, shelve) at all."""
    marker = tmp_path / "pwned"
    payload = (b"cos\nsystem\n(V" + f"touch {marker}".encode() + b"\ntR.")
    cache.mkdir(parents=True)
    for n in (2, 4):
        (cache / f"model-{n}-stribeck-0000000000000000.pkl").write_bytes(payload)
    proc = subprocess.run([sys.executable, "-m", "solardeploy", "derive", "--panels", "1"],
                          capture_output=True, text=True, env={**os.environ, "SOLARDEPLOY_CACHE": str(cache)})
    assert proc.returncode == 0, proc.stderr
    assert not marker.exists()
    readers = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            readers += [f"{path.name}: {n}" for n in names if n.split(".")[0] in {"pickle", "marshal", "shelve",
                                                                               "dill", "cloudpickle"}]
    assert readers == []


# ----------------------------------------------------------------------------- runs that cannot finish
def test_stuck_friction_reports_unlatched_hinges_within_budget_and_keeps_finished_runs(tmp_path):
    (tmp_path / "stuck.toml").write_text(STUCK)
    t0 = time.perf_counter()
    proc = _solardeploy("simulate", "--config", "stuck.toml", "--scenario", "free", "friction",
                        "--no-plots", "--max-wall", "3", "--out", "out", *SLOW, cwd=tmp_path)
    out, err = proc.communicate(timeout=120)
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 1
    assert elapsed < 3 + 30  # budget plus start-up and writing, not minutes
    assert "wall-clock budget of 3 s exceeded" in out
    assert ("hinges 0 (bus-yoke), 1 (yoke-panel 1), 2 (panel 1-panel 2), 3 (panel 2-panel 3) had not latched "
            "by t =") in out
    assert "Traceback" not in err
    assert (tmp_path / "out" / "trajectory_free.csv").is_file()  # the finished scenario is written
    record = read_run(tmp_path / "out")
    assert record["status"] == "partial" and list(record["failures"]) == ["friction"]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "partial" and "friction" in summary["failed"]
    assert list(summary["scenarios"]) == ["free"]


def test_ctrl_c_stops_within_two_seconds_with_130_and_leaves_no_process(tmp_path):
    (tmp_path / "stuck.toml").write_text(STUCK)
    proc = _solardeploy("simulate", "--config", "stuck.toml", "--out", "out", *SLOW, cwd=tmp_path,
                        start_new_session=True)
    time.sleep(4.0)  # inside the C integration of the stuck scenarios
    assert proc.poll() is None
    t0 = time.perf_counter()
    os.killpg(proc.pid, signal.SIGINT)  # what the terminal sends on Ctrl-C
    _, err = proc.communicate(timeout=30)
    assert time.perf_counter() - t0 < 2.0
    assert proc.returncode == 130
    assert "Traceback" not in err and "interrupted" in err
    time.sleep(0.5)
    assert not _session_alive(proc.pid)
    with pytest.raises(RunFolderError, match="interrupted"):  # the folder says it is not a finished run
        read_run(tmp_path / "out")


def test_sigterm_to_the_parent_alone_leaves_no_writer(tmp_path):
    proc = _solardeploy("simulate", "--scenario", "free", "friction", "--out", "out", cwd=tmp_path,
                        start_new_session=True)
    deadline = time.time() + 120
    children: list[str] = []
    while time.time() < deadline and proc.poll() is None:
        children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
        if children:
            break
        time.sleep(0.02)
    if not children:
        pytest.fail("the run ended before its forked writers could be observed")
    os.kill(proc.pid, signal.SIGTERM)
    proc.communicate(timeout=30)
    time.sleep(1.0)
    assert not _session_alive(proc.pid)


def test_an_interrupted_run_into_an_old_folder_is_detectable(tmp_path):
    first = _solardeploy("simulate", "--scenario", "free", "--no-plots", "--out", "out", cwd=tmp_path)
    assert first.wait(timeout=120) == 0
    assert read_run(tmp_path / "out")["status"] == "complete"
    (tmp_path / "stuck.toml").write_text(STUCK)
    second = _solardeploy("simulate", "--config", "stuck.toml", "--scenario", "friction", "--no-plots",
                          "--out", "out", *SLOW, cwd=tmp_path, start_new_session=True)
    time.sleep(4.0)
    os.killpg(second.pid, signal.SIGKILL)  # not even a chance to clean up
    second.wait(timeout=30)
    with pytest.raises(RunFolderError):
        read_run(tmp_path / "out")
    assert not (tmp_path / "out" / "trajectory_free.csv").exists()  # the old run's files are gone


# ----------------------------------------------------------------------------- nonsense configurations
@pytest.mark.parametrize(("toml", "key"), [
    ("[hinges]\ndeployed_angle = [-1.57, 3.14, 3.14, 3.14]\n", "hinges.deployed_angle[0]"),
    ("[scenario]\ninitial_angles = [1.6, 0.0, 0.0, 0.0]\n", "scenario.initial_angles[0]"),
    ("[scenario]\ninitial_angles = [-0.1, 0.0, 0.0, 0.0]\n", "scenario.initial_angles[0]"),
    ("[latch]\nx1_offset = 0.01\nx2_offset = 0.02\n", "latch.x1_offset"),
    ("[panel]\ncount = 40\n", "panel.count"),
])
def test_physically_meaningless_configuration_is_refused_by_name(tmp_path, toml, key):
    path = tmp_path / "bad.toml"
    path.write_text(toml)
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        load_config(path)


def test_panel_count_beyond_the_integrator_is_refused_before_any_work(tmp_path):
    t0 = time.perf_counter()
    proc = _solardeploy("generate", "--panels", "33", "--out", "out", cwd=tmp_path)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert "must be <= 31" in err and "Traceback" not in err
    assert time.perf_counter() - t0 < 20
    assert not (tmp_path / "out").exists()


def test_a_duration_beyond_memory_is_refused_by_name(tmp_path):
    (tmp_path / "long.toml").write_text("[scenario]\nduration = 1e9\n")
    proc = _solardeploy("simulate", "--config", "long.toml", "--no-plots", "--out", "out", cwd=tmp_path)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert "scenario.duration = 1000000000.0" in err and "GiB" in err and "Traceback" not in err
