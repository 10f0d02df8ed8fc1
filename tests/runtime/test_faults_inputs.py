"""Faults of inputs, caches and the compiler: every error names the file, option or folder, says what
is wrong, and exits with the documented code (2 for bad input) without a traceback; a compiler that
fails once never changes a result for good; killed builds leave nothing behind for ever."""

from __future__ import annotations

import ctypes
import os
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from solardeploy.modeling.config import MAX_FILE_BYTES, ConfigError, load_config
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.integrate import simulate
from solardeploy.runtime.native import compiler
from solardeploy.runtime.native.library_cache import host_library
from solardeploy.runtime.native.simulation_library import simulation_library
from solardeploy.runtime.scenarios import SCENARIOS, initial_state, scenario_parameters
from solardeploy.runtime.tuning.spec import load_tuning_spec
from solardeploy.tests.conftest import solardeploy_cli, unprivileged

PROBE_C = "double probe_twice(double x);\ndouble probe_twice(double x) { return 2.0 * x; }\n"
FREE = ("simulate", "--scenario", "free", "--no-plots")


def _cli_unprivileged(*args: str, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([*unprivileged(), sys.executable, "-m", "solardeploy", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def _read_only(folder: Path) -> None:
    for path in [folder, *folder.rglob("*")]:
        mode = path.stat().st_mode
        path.chmod(mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def _writable(folder: Path) -> None:
    for path in [folder, *folder.rglob("*")]:
        path.chmod(path.stat().st_mode | stat.S_IWUSR)


def _one_line_error(proc: subprocess.CompletedProcess, code: int = 2) -> str:
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc.stderr


def _simulate_with_read_only_cache(cache: Path, cwd: Path) -> subprocess.CompletedProcess:
    """``simulate`` of the free scenario with ``cache`` made read-only for the run."""
    _read_only(cache)
    try:
        return _cli_unprivileged(*FREE, "--out", "out", cwd=cwd,
                                 env={**os.environ, "SOLARDEPLOY_CACHE": str(cache)})
    finally:
        _writable(cache)


def test_an_empty_read_only_cache_is_named(tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    err = _one_line_error(_simulate_with_read_only_cache(cache, tmp_path))
    assert f"the cache folder {cache}" in err and "not writable" in err and "SOLARDEPLOY_CACHE" in err


def test_a_read_only_cache_holding_a_damaged_library_is_named(tmp_path):
    model = ensure_model(load_config())
    built = Path(simulation_library(model).lib._name)
    cache = tmp_path / "cache"
    target = cache / "lib" / built.parent.name
    shutil.copytree(built.parent, target)
    lib = target / built.name
    lib.write_bytes(lib.read_bytes()[: lib.stat().st_size // 2])
    err = _one_line_error(_simulate_with_read_only_cache(cache, tmp_path))
    assert "failed its digest check" in err and "not writable" in err


def test_a_cache_path_that_is_a_file_is_named(tmp_path):
    cache = tmp_path / "cache"
    cache.write_text("not a folder")
    proc = solardeploy_cli(*FREE, "--out", "out", cwd=tmp_path,
                           env={**os.environ, "SOLARDEPLOY_CACHE": str(cache)})
    err = _one_line_error(proc)
    assert str(cache) in err and "is a file" in err
    assert cache.read_text() == "not a folder"


def test_an_unwritable_out_is_named(tmp_path):
    parent = tmp_path / "ro"
    parent.mkdir()
    _read_only(parent)
    try:
        proc = _cli_unprivileged(*FREE, "--out", "ro/out", cwd=tmp_path, env=dict(os.environ))
    finally:
        _writable(parent)
    err = _one_line_error(proc)
    assert "--out = 'ro/out'" in err and "not writable" in err


def test_an_out_that_is_a_file_is_named(tmp_path):
    (tmp_path / "out").write_text("a user's file\n")
    err = _one_line_error(solardeploy_cli(*FREE, "--out", "out", cwd=tmp_path))
    assert "--out = 'out'" in err and "existing file" in err
    assert (tmp_path / "out").read_text() == "a user's file\n"


@pytest.mark.parametrize("case", ["missing", "folder", "binary", "params = 5", "bounds = 3",
                                  "bounds of one number"])
def test_a_bad_tuning_file_is_named(tmp_path, case):
    path = tmp_path / "t.toml"
    if case == "folder":
        path.mkdir()
    elif case == "binary":
        path.write_bytes(bytes([0xD0, 0x00, 0xFF, 0x13]) * 100)
    elif case != "missing":
        text = {"params = 5": "params = 5", "bounds = 3": "bounds = 3",
                "bounds of one number": 'bounds = { "control.kp[0]" = [1.0] }'}[case]
        path.write_text(f"[tuning]\n{text}\n")
    expected = {"missing": "cannot read", "folder": "is a folder", "binary": "not a text file",
                "params = 5": "tuning.params = 5", "bounds = 3": "tuning.bounds = 3",
                "bounds of one number": "tuning.bounds.control.kp[0]"}[case]
    with pytest.raises(ConfigError) as info:
        load_tuning_spec(str(path))
    assert expected in str(info.value)
    if case in ("missing", "folder", "binary"):
        assert f"--tuning = {str(path)!r}" in str(info.value)


def test_a_bad_tuning_file_is_refused_by_the_command(tmp_path):
    (tmp_path / "t.toml").write_bytes(bytes([0xD0, 0xFF]) * 50)
    err = _one_line_error(solardeploy_cli("tune", "--tuning", "t.toml", cwd=tmp_path))
    assert "--tuning = 't.toml'" in err and "utf-8' codec" not in err


def test_tune_refuses_an_out_folder_before_the_work(tmp_path):
    (tmp_path / "adir").mkdir()
    t0 = time.perf_counter()
    err = _one_line_error(solardeploy_cli("tune", "--max-iter", "1", "--out", "adir", cwd=tmp_path))
    assert time.perf_counter() - t0 < 30  # refused at once, not after a tuning
    assert "--out = 'adir'" in err and "is a folder" in err


def test_an_oversized_configuration_is_refused_at_once_and_not_echoed(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text('[panel]\nmass = "' + "x" * (MAX_FILE_BYTES + 10) + '"\n')
    t0 = time.perf_counter()
    err = _one_line_error(solardeploy_cli("config", str(path), cwd=tmp_path))
    assert time.perf_counter() - t0 < 20
    assert "at most" in err and len(err) < 400


def test_a_long_value_is_cut_when_echoed(tmp_path):
    (tmp_path / "long.toml").write_text('[panel]\nmass = "' + "x" * 100_000 + '"\n')
    err = _one_line_error(solardeploy_cli("config", "long.toml", cwd=tmp_path))
    assert "panel.mass" in err and "100002 characters" in err and len(err) < 400


@pytest.mark.parametrize(("args", "toml", "named"), [
    (("--rtol", "1e-300"), None, "--rtol"),
    ((), "[scenario]\nduration = 1e-300\n", "scenario.duration"),
])
def test_tolerances_and_durations_the_integrator_cannot_meet_are_bad_input(tmp_path, args, toml, named):
    extra = ()
    if toml:
        (tmp_path / "c.toml").write_text(toml)
        extra = ("--config", "c.toml")
    err = _one_line_error(solardeploy_cli(*FREE, *args, *extra, "--out", "out", cwd=tmp_path))
    assert named in err and "h_min" not in err
    assert not (tmp_path / "out").exists()


def test_a_non_finite_parameter_is_refused_before_integration():
    cfg = load_config()
    model = ensure_model(cfg)
    sc = SCENARIOS["friction"]
    p = scenario_parameters(cfg, model, sc)
    p[model.parameter_position("latch.x2_offset")] = np.nan
    with pytest.raises(ValueError, match=r"parameter latch\.x2_offset = nan"):
        simulate(model, p, initial_state(cfg, model), 5.0, sc.control)
    x0 = initial_state(cfg, model)
    x0[0] = np.inf
    with pytest.raises(ValueError, match="initial state"):
        simulate(model, scenario_parameters(cfg, model, sc), x0, 5.0, sc.control)


def test_a_non_finite_configuration_value_is_refused(tmp_path):
    (tmp_path / "nan.toml").write_text("[latch]\nx2_offset = nan\n")
    with pytest.raises(ConfigError, match=r"latch\.x2_offset = nan: must be finite"):
        load_config(tmp_path / "nan.toml")


def _flaky_compiler(tmp_path: Path, fail_when: str, times: int) -> Path:
    """A gcc wrapper that fails (as a full disk would) on its first ``times`` calls whose arguments
    contain ``fail_when``."""
    counter = tmp_path / "failures"
    counter.write_text("0")
    script = tmp_path / "cc"
    script.write_text(f"""#!/bin/sh
case "$*" in
  *{fail_when}*)
    n=$(cat {counter})
    if [ "$n" -lt {times} ]; then
      echo $((n + 1)) > {counter}
      echo "cc1: fatal error: error writing to /tmp/ccX.s: No space left on device" >&2
      exit 1
    fi;;
esac
exec gcc "$@"
""")
    script.chmod(0o755)
    return script


def test_a_compiler_failing_once_is_reported_as_that_and_caches_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("SOLARDEPLOY_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(_flaky_compiler(tmp_path, "/lib/probe-", 1)))
    compiler.host_flags.cache_clear()
    try:
        with pytest.raises(compiler.CompileError, match="No space left on device") as info:
            host_library("probe", {"probe.c": PROBE_C})
        assert "rejects" not in str(info.value)
        libs = list((tmp_path / "cache" / "lib").rglob("*.so*"))
        assert [p.name for p in libs if p.suffix != ".c"] == []  # no library, no digest record, no temporary
        lib = host_library("probe", {"probe.c": PROBE_C})  # the next build is the normal one
        assert compiler.host_flags() == compiler.HOST_FLAGS
        again = host_library("probe", {"probe.c": PROBE_C})
        assert again == lib
        fn = ctypes.CDLL(str(lib)).probe_twice
        fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
        assert fn(21.0) == 42.0
    finally:
        compiler.host_flags.cache_clear()


def test_flags_the_compiler_rejects_are_found_by_a_probe_and_keyed_apart(tmp_path, monkeypatch, capfd):
    monkeypatch.setenv("SOLARDEPLOY_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(_flaky_compiler(tmp_path, "-march=native", 1000)))
    compiler.host_flags.cache_clear()
    try:
        lib = host_library("probe", {"probe.c": PROBE_C})
        assert compiler.host_flags() == ()
        assert "rejects -fno-semantic-interposition -march=native" in capfd.readouterr().err
    finally:
        compiler.host_flags.cache_clear()
    assert lib.is_file()


def test_temporaries_of_killed_builds_are_removed_on_the_next_build(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("SOLARDEPLOY_CACHE", str(cache))
    dead = subprocess.Popen(["true"])
    dead.wait()
    folder = cache / "lib" / "probe-0123456789abcdef0123"
    folder.mkdir(parents=True)
    stale = [folder / f"libprobe.so.{dead.pid}.tmp", cache / "models" / f".manifest.json.{dead.pid}.tmp"]
    build_dir = folder / f"libprobe.so.{dead.pid}.a1b2c3d4"
    live = folder / f"libprobe.so.{os.getpid()}.tmp"
    mine = folder / "notes.txt"
    for path in [*stale, live, mine]:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"x")
    build_dir.mkdir()
    (build_dir / "0_probe.o").write_bytes(b"x")
    from solardeploy.modeling import cache as cache_module

    cache_module.remove_stale_temporaries.cache_clear()
    host_library("probe", {"probe.c": PROBE_C})
    assert not any(p.exists() for p in stale) and not build_dir.exists()
    assert live.exists() and mine.exists()  # a live process's temporary, and a file not of ours


@pytest.mark.parametrize("option", ["--config", "--dispersions"])
@pytest.mark.parametrize("kind", ["FIFO", "device"])
def test_an_input_that_is_not_a_regular_file_is_refused_at_once(tmp_path, option, kind):
    """A FIFO nobody writes (it hung --config and --dispersions) and a device (/dev/zero raised
    MemoryError) are refused by name, before any read, exit 2."""
    if kind == "FIFO":
        path = tmp_path / "input.toml"
        os.mkfifo(path)
    else:
        path = Path("/dev/zero")
    command = ("montecarlo", "--runs", "1", "--scheduler", "serial") if option == "--dispersions" else FREE
    t0 = time.perf_counter()
    proc = solardeploy_cli(*command, option, str(path), "--out", "run", cwd=tmp_path, timeout=60)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert time.perf_counter() - t0 < 30
    line = proc.stderr.strip().splitlines()[-1]
    assert f"{option} = '{path}': is not a regular file" in line and "Traceback" not in proc.stderr
    assert not (tmp_path / "run").exists()


def test_tune_does_not_replace_a_file_of_the_users(tmp_path):
    """tune --out t.toml replaced the user's file; one it wrote itself (its header) it may replace."""
    mine = tmp_path / "t.toml"
    mine.write_text("[panel]\ncount = 3\n")
    proc = solardeploy_cli("tune", "--out", "t.toml", "--max-iter", "1", cwd=tmp_path)
    assert proc.returncode == 2
    assert "exists, and solardeploy did not write it; it is not replaced" in proc.stderr
    assert mine.read_text() == "[panel]\ncount = 3\n"


def test_the_python_api_takes_str_paths_and_names_a_bad_argument(tmp_path):
    """Every request and options dataclass checks its fields when made: str or PathLike paths (made
    Paths), lists for tuples, and a TypeError or ValueError naming the class, the field and the
    value for None, NaN and wrong types (an AttributeError far inside, before)."""
    from solardeploy.pipeline import FmuRequest
    from solardeploy.runtime.integrator_options import IntegratorOptions
    from solardeploy.runtime.studies.linearize import LinearizeRequest
    from solardeploy.runtime.studies.montecarlo import MonteCarloRequest
    from solardeploy.runtime.studies.simulate import SimulateRequest
    from solardeploy.runtime.studies.tune import TuningRequest

    cfg = load_config()
    request = SimulateRequest(cfg, str(tmp_path / "run"), ["free"])
    assert request.out == tmp_path / "run" and request.scenarios == ("free",)
    assert MonteCarloRequest(cfg, str(tmp_path / "mc"), dispersions=str(tmp_path / "d.toml")).dispersions == (
        tmp_path / "d.toml")
    refused = [
        (lambda: SimulateRequest(None, tmp_path / "run"), TypeError,
         r"SimulateRequest\(config = None\): must be a Config"),
        (lambda: SimulateRequest(cfg, None), TypeError, r"SimulateRequest\(out = None\): must be a path"),
        (lambda: SimulateRequest(cfg, "r", max_wall=float("nan")), ValueError,
         r"SimulateRequest\(max_wall = nan\): must be a finite number"),
        (lambda: SimulateRequest(cfg, "r", scenarios="free"), TypeError,
         r"scenarios = 'free'\): must be a tuple"),
        (lambda: SimulateRequest(cfg, "r", plots="no"), TypeError, r"plots = 'no'\): must be True or False"),
        (lambda: MonteCarloRequest(cfg, "mc", runs=2.5), TypeError,
         r"MonteCarloRequest\(runs = 2.5\): must be an integer"),
        (lambda: MonteCarloRequest(cfg, "mc", runs=True), TypeError, r"runs = True\): must be an integer"),
        (lambda: MonteCarloRequest(cfg, "mc", options=None), TypeError,
         r"options = None\): must be a IntegratorOptions"),
        (lambda: TuningRequest(cfg, "t.toml", ftol=float("inf")), ValueError, r"TuningRequest\(ftol = inf\)"),
        (lambda: TuningRequest(cfg, "t.toml", max_iter=None), TypeError,
         r"max_iter = None\): must be an integer"),
        (lambda: LinearizeRequest(cfg, 3), TypeError, r"LinearizeRequest\(out = 3\): must be a path"),
        (lambda: IntegratorOptions(max_steps=float("nan")), TypeError,
         r"IntegratorOptions\(max_steps = nan\): must be an integer"),
        (lambda: IntegratorOptions(rtol=float("nan")), ValueError,
         r"IntegratorOptions\(rtol = nan\): must be a finite number"),
        (lambda: IntegratorOptions(method=None), TypeError,
         r"IntegratorOptions\(method = None\): must be a string"),
        (lambda: FmuRequest(cfg, None), TypeError, r"FmuRequest\(out = None\)"),
    ]
    for make, kind, message in refused:
        with pytest.raises(kind, match=message):
            make()


@pytest.mark.parametrize("step", ["1e-300", "5", "nan"])
def test_a_fixed_step_outside_what_the_core_can_take_is_refused_by_name(tmp_path, step):
    """1e-300 s once made a doStep of 1 s run for a minute: the fixed methods take 1e-9 s to 1 s,
    and anything else is refused before a model is loaded, naming the option and the range."""
    proc = solardeploy_cli(*FREE, "--method", "rk4", "--step", step, "--out", "out", cwd=tmp_path)
    err = _one_line_error(proc)
    if step == "nan":  # refused when the options are made: not a finite number at all
        assert "IntegratorOptions(step = nan): must be a finite number" in err
    else:
        assert "integrator.step (--step)" in err and "from 1e-09 s to 1.0 s" in err
    assert not (tmp_path / "out").exists()


HUGE = "1" + "0" * 400  #: an integer beyond the double range
HOSTILE_NUMBERS = [
    ("huge_integer_in_toml", ("--config", "a.toml"), "[bus]\nmass = " + HUGE + "\n",
     r"a\.toml: bus\.mass = an integer of 401 digits: beyond the range of a double"),
    ("huge_integer_in_set", ("--set", "panel.mass[0]=" + HUGE), None,
     r"--set panel\.mass\[0\] = an integer of 401 digits: beyond the range of a double"),
    ("100000_digits", ("--set", "bus.mass=" + "1" * 100_000), None,
     r"--set bus\.mass: a number of more than \d+ digits"),
    ("nested_3000_deep", ("--config", "a.toml"), "[bus]\nmass = " + "[" * 3000 + "1" + "]" * 3000 + "\n",
     r"a\.toml: arrays or tables nested too deep to read"),
    ("quoted_key_beside_its_table", ("--config", "a.toml"), '"panel.flex" = 3\n[panel.flex]\njoints = 1\n',
     r"panel\.flex = 3: must be the table \[panel\.flex\]"),
    ("huge_panel_count_in_toml", ("--config", "a.toml"), "[panel]\ncount = 99999999999999999999\n",
     r"panel\.count = 99999999999999999999: must be <= 31"),
    ("huge_panels_option", ("--panels", "99999999999999999999"), None,
     r"--panels = 99999999999999999999: must be <= 31"),
]


@pytest.mark.parametrize(("args", "text", "message"), [c[1:] for c in HOSTILE_NUMBERS],
                         ids=[c[0] for c in HOSTILE_NUMBERS])
def test_numbers_are_parsed_with_their_bounds_first(tmp_path, args, text, message):
    """Each once raised OverflowError, RecursionError, TypeError, Python's 4300-digit message or
    MemoryError after half a minute (it sized arrays before checking the count): now one line
    naming the key, at once, and no folder written."""
    import re

    if text is not None:
        (tmp_path / "a.toml").write_text(text)
    t0 = time.perf_counter()
    proc = solardeploy_cli("simulate", "--scenario", "free", "--no-plots", *args, "--out", "out", cwd=tmp_path,
                           timeout=60)
    err = _one_line_error(proc)
    assert re.search(message, err), err
    assert len(err) < 600 and time.perf_counter() - t0 < 30 and not (tmp_path / "out").exists()
