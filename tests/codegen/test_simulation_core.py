"""The one simulation core: the runtime compiles exactly the tree's C, and simulate, the FMU
(Co-Simulation through FMPy) and a C program linked against the installed package give the same
numbers; the fixed-step mode allocates nothing and is what the tuning graph computes; the FMU's
hostile-call suite runs clean under AddressSanitizer and UBSan."""

from __future__ import annotations

import ctypes
import hashlib
import shutil
import subprocess
import zipfile
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from solardeploy.modeling.config import load_config
from solardeploy.pipeline import FmuRequest, build_fmu, ensure_model
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.native.compiler import c_compiler, host_flags
from solardeploy.runtime.native.simulation_library import double_pointer, library_files, simulation_library
from solardeploy.runtime.scenarios import SCENARIOS, initial_state, run_scenario, scenario_parameters

RTOL = 1e-8


def _data(name: str) -> str:
    return resources.files("solardeploy.tests").joinpath("data", name).read_text()


def test_the_runtime_compiles_exactly_the_c_files_the_manifest_lists():
    """The library's cache folder holds the tree's files byte for byte (no patched or regenerated
    C), and the manifest's simulation_c_sources are the C files compiled."""
    model = ensure_model(load_config())
    library = simulation_library(model)
    built = Path(library.lib._name).parent
    files = library_files(model)
    assert set(files) >= {Path(rel).name for rel in model.entry["simulation_c_sources"]}
    for name, data in files.items():
        on_disk = (model.folder / name).read_bytes()
        assert data == on_disk
        assert (built / name).read_bytes() == on_disk, f"{name} was changed before compiling"
        assert hashlib.sha256(on_disk).hexdigest() == model.tree_files[f"{model.name}/{name}"]
    compiled = sorted(Path(r).name for r in model.entry["simulation_c_sources"])
    assert sorted(p.name for p in built.glob("*.c")) == compiled


def _c_options(library, **fields):
    opts = library.options_type()
    library.symbol("options_default")(ctypes.byref(opts))
    for key, value in fields.items():
        setattr(opts, key, value)
    return opts


def test_advance_does_not_depend_on_how_the_run_is_cut():
    """advance(40) in one call and in 4000 calls of 0.01 s end in the same state, bit for bit
    (the state at a stop comes from the dense output, the steps do not end there)."""
    cfg = load_config()
    model = ensure_model(cfg)
    library = simulation_library(model)
    p = scenario_parameters(cfg, model, SCENARIOS["friction_fuzzy"])
    x0 = initial_state(cfg, model)
    ends = []
    for cuts in (1, 4000):
        handle = ctypes.c_void_p()
        opts = _c_options(library, t_stop=40.0, control_mode=model.control_modes["fuzzy"]["number"])
        assert library.symbol("create")(double_pointer(p), double_pointer(x0), ctypes.byref(opts),
                                        ctypes.byref(handle), None, 0) == 0
        for j in range(1, cuts + 1):
            assert library.symbol("advance")(handle, 40.0 * j / cuts) == 0
        x, t = np.zeros(model.n_x), ctypes.c_double()
        library.symbol("state")(handle, ctypes.byref(t), double_pointer(x))
        library.symbol("free")(handle)
        ends.append(x)
    assert np.array_equal(ends[0], ends[1])


@pytest.fixture(scope="module")
def c_program(tmp_path_factory):
    """The generated deploy example built with CMake against the installed package (the same
    floating-point flags as the runtime's library: -march=native and contraction)."""
    cmake = shutil.which("cmake")
    if cmake is None:
        pytest.skip("cmake is not installed")
    model = ensure_model(load_config())
    tmp = tmp_path_factory.mktemp("c_package")
    flags = " ".join(["-O2", *host_flags()])
    run = lambda *cmd, **kw: subprocess.run(cmd, check=True, capture_output=True, text=True, **kw)  # noqa: E731
    run(cmake, "-S", str(model.folder), "-B", str(tmp / "build"), f"-DCMAKE_C_FLAGS={flags}",
        "-DCMAKE_BUILD_TYPE=None", f"-DCMAKE_INSTALL_PREFIX={tmp / 'prefix'}")
    run(cmake, "--build", str(tmp / "build"), "-j2")
    run(cmake, "--install", str(tmp / "build"))
    app = tmp / "app"
    app.mkdir()
    shutil.copy(model.folder / "examples" / "deploy.c", app / "deploy.c")
    (app / "CMakeLists.txt").write_text(
        f"cmake_minimum_required(VERSION 3.14)\nproject(app C)\nfind_package({model.name} CONFIG REQUIRED)\n"
        f"add_executable(deploy deploy.c)\ntarget_link_libraries(deploy PRIVATE solardeploy::{model.name})\n")
    run(cmake, "-S", str(app), "-B", str(app / "build"), f"-DCMAKE_PREFIX_PATH={tmp / 'prefix'}",
        f"-DCMAKE_C_FLAGS={flags}", "-DCMAKE_BUILD_TYPE=None")
    run(cmake, "--build", str(app / "build"))
    return app / "build" / "deploy"


def _parse(stdout: str) -> dict[str, list[float]]:
    rows: dict[str, list[float]] = {}
    for line in stdout.splitlines():
        key, *values = line.split()
        if key == "t":
            rows[f"theta@{float(values[0]):g}"] = [float(v) for v in values[2:]]
        else:
            rows[key] = [float(v) for v in values if _is_float(v)]
    return rows


def _is_float(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def test_simulate_the_fmu_and_a_c_program_agree(c_program, tmp_path):
    """The friction scenario at rtol 1e-8: hinge angles at 15 s and 40 s to 1e-10 rad, latch times
    to 1e-9 s, peak radial loads to 1e-9 relative, between simulate, the FMU in FMPy Co-Simulation
    (0.01 s communication steps) and the C program."""
    fmpy = pytest.importorskip("fmpy", reason="fmpy (test extra) is not installed")
    cfg = load_config()
    model = ensure_model(cfg)
    theta = model.state_slice("theta")
    n_h = model.n_hinges
    tr = run_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(rtol=RTOL, atol=1e-2 * RTOL))
    at = {t: tr.x[int(np.argmin(abs(tr.t - t))), theta] for t in (15.0, 40.0)}
    # the C program (stowed start = the scenario's initial state at the defaults)
    assert np.array_equal(initial_state(cfg, model)[theta], cfg.hinges.stowed_angle)
    out = subprocess.run([str(c_program), "40", "none", repr(RTOL)], capture_output=True, text=True, check=True)
    rows = _parse(out.stdout)
    for t in (15.0, 40.0):
        assert np.max(np.abs(np.array(rows[f"theta@{t:g}"]) - at[t])) < 1e-10
    assert np.max(np.abs(np.array(rows["latch_time"]) - tr.latch_time)) < 1e-9
    assert np.max(np.abs(np.array(rows["peak_radial"]) / tr.step_peaks["radial_load"] - 1)) < 1e-9
    # the FMU
    fmu = build_fmu(FmuRequest(cfg, tmp_path / "model.fmu", native=True)).path
    names = [f"theta[{k}]" for k in range(n_h)] + [f"radial_load_peak[{k}]" for k in range(n_h)] + \
        [f"latch_time[{k}]" for k in range(n_h)]
    result = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=40.0, output_interval=0.01,
                               relative_tolerance=RTOL, output=names)
    for t in (15.0, 40.0):
        i = int(np.argmin(abs(result["time"] - t)))
        assert abs(result["time"][i] - t) < 1e-9
        fmu_theta = np.array([result[f"theta[{k}]"][i] for k in range(n_h)])
        assert np.max(np.abs(fmu_theta - at[t])) < 1e-10
    fmu_latch = np.array([result[f"latch_time[{k}]"][-1] for k in range(n_h)])
    assert np.max(np.abs(fmu_latch - tr.latch_time)) < 1e-9
    fmu_peak = np.array([np.max(result[f"radial_load_peak[{k}]"]) for k in range(n_h)])
    assert np.max(np.abs(fmu_peak / tr.step_peaks["radial_load"] - 1)) < 1e-9


@pytest.mark.slow  # default-run time: CI's slow set runs it
def test_the_portable_fmu_differs_only_by_rounding():
    """Built without the runtime's host flags (no -march=native, no contraction: the FMU as
    shipped), the 15 s hinge angles stay within 1e-7 rad of simulate's at rtol 1e-8."""
    fmpy = pytest.importorskip("fmpy", reason="fmpy (test extra) is not installed")
    import tempfile
    cfg = load_config()
    model = ensure_model(cfg)
    tr = run_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(rtol=RTOL, atol=1e-2 * RTOL))
    with tempfile.TemporaryDirectory() as tmp:
        fmu = build_fmu(FmuRequest(cfg, Path(tmp) / "model.fmu")).path
        result = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=15.0, output_interval=0.01,
                                   relative_tolerance=RTOL,
                                   output=[f"theta[{k}]" for k in range(model.n_hinges)])
    i = int(np.argmin(abs(tr.t - 15.0)))
    fmu_theta = np.array([result[f"theta[{k}]"][-1] for k in range(model.n_hinges)])
    assert np.max(np.abs(fmu_theta - tr.x[i, model.state_slice("theta")])) < 1e-7


def _compile(sources: list[Path], output: Path, include: list[Path], flags: list[str]) -> None:
    proc = subprocess.run([c_compiler(), "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", *flags,
                           *(f"-I{d}" for d in include), *map(str, sources), "-o", str(output), "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_the_fixed_step_mode_allocates_nothing_after_create(tmp_path):
    """12 s of 1 ms fixed steps through the latch impacts and 100 adaptive advances: no malloc,
    calloc, realloc or free (counted through --wrap)."""
    model = ensure_model(load_config())
    text = _data("no_alloc.c").replace("@MODEL@", model.name).replace("@UPPER@", model.name.upper())
    (tmp_path / "no_alloc.c").write_text(text)
    sources = [tmp_path / "no_alloc.c", *(model.folder.parent / rel for rel in model.entry["c_sources"])]
    exe = tmp_path / "no_alloc"
    _compile(sources, exe, [model.folder], ["-Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=free"])
    proc = subprocess.run([str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "allocations 0" in proc.stdout


def _hostile_core(tmp_path: Path, flags: list[str]) -> subprocess.CompletedProcess:
    """tests/data/core_hostile.c against the default model's simulation core, built with ``flags``."""
    model = ensure_model(load_config())
    text = _data("core_hostile.c").replace("@MODEL@", model.name).replace("@UPPER@", model.name.upper())
    (tmp_path / "core_hostile.c").write_text(text)
    core = [model.folder.parent / rel for rel in model.entry["simulation_c_sources"]]
    sources = [tmp_path / "core_hostile.c", *core]
    exe = tmp_path / "core_hostile"
    _compile(sources, exe, [model.folder], flags)
    return subprocess.run([str(exe)], capture_output=True, text=True, timeout=600)


def test_the_c_apis_hostile_calls_are_refused_at_the_shipped_optimisation(tmp_path):
    """At -O2 (the Makefile's and CMake's default): a handle freed twice is refused, not freed
    again, and calls on a freed handle return BAD_HANDLE (the tag's clearing is a store the compiler
    keeps); sim_series refuses NULL pointers and a NaN parameter; rk4 and frame stop at
    max_steps_per_call with the time reached; a fixed step outside [1e-9, 1] s is refused by name."""
    proc = _hostile_core(tmp_path, ["-O2", "-Wl,--wrap=free"])
    assert proc.returncode == 0 and "0 failures" in proc.stdout, proc.stdout + proc.stderr[-3000:]


@pytest.mark.slow
def test_the_c_apis_hostile_calls_run_clean_under_sanitizers(tmp_path):
    """The same calls (but those on a freed handle, which ASan reports as the use-after-free they
    are) under -fsanitize=address,undefined: every status as stated, no sanitizer report."""
    if not _asan_available(tmp_path):
        pytest.skip("the compiler cannot build and run -fsanitize=address,undefined programs here")
    proc = _hostile_core(tmp_path, ["-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                                    "-DNO_FREED_HANDLES"])
    assert proc.returncode == 0 and "0 failures" in proc.stdout, proc.stdout + proc.stderr[-3000:]
    assert "ERROR: AddressSanitizer" not in proc.stderr and "runtime error" not in proc.stderr


def _asan_available(tmp_path: Path) -> bool:
    probe = tmp_path / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    proc = subprocess.run([c_compiler(), "-fsanitize=address,undefined", str(probe), "-o",
                           str(tmp_path / "probe")], capture_output=True, text=True)
    return proc.returncode == 0 and subprocess.run([str(tmp_path / "probe")]).returncode == 0


@pytest.mark.slow
def test_the_fmu_hostile_call_suite_runs_clean_under_sanitizers(tmp_path):
    """The FMU's sources (its archive) with a C harness of hostile calls (NaN, infinite,
    backwards and out-of-order communication points, a DoStep of 1e9 s past a step budget,
    short, copied and foreign FMU states, unknown value references, calls after terminate, a
    non-physical parameter at initialization and before a step, an instance freed twice or
    used after its free, a pointer that is no instance),
    built with -fsanitize=address,undefined: every status as stated, no sanitizer report."""
    if not _asan_available(tmp_path):
        pytest.skip("the compiler cannot build and run -fsanitize=address,undefined programs here")
    cfg = load_config()
    fmu = build_fmu(FmuRequest(cfg, tmp_path / "model.fmu")).path
    src = tmp_path / "src"
    with zipfile.ZipFile(fmu) as archive:
        for name in archive.namelist():
            if name.startswith("sources/"):
                archive.extract(name, src)
    sources = sorted((src / "sources").glob("*.c"))
    (tmp_path / "hostile.c").write_text(_data("fmu_hostile.c"))
    exe = tmp_path / "hostile"
    names = ensure_model(cfg).parameter_names
    positions = [f"-DP_PANEL_MASS0={names.index('panel.mass[0]')}",
                 f"-DP_LATCH_X1={names.index('latch.x1_offset')}"]
    _compile([tmp_path / "hostile.c", *sources], exe, [src / "sources"],
             ["-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer",
              *positions])
    proc = subprocess.run([str(exe)], capture_output=True, text=True, timeout=600,
                          env={"ASAN_OPTIONS": "detect_leaks=1", "UBSAN_OPTIONS": "print_stacktrace=1"})
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    assert "0 failures" in proc.stdout
    assert "ERROR: AddressSanitizer" not in proc.stderr and "runtime error" not in proc.stderr


def test_the_tuning_graph_computes_what_the_fixed_step_mode_simulates():
    """The tuning horizon (CasADi graph built from the manifest's fixed-step tableau) and
    <model>_sim_step_fixed of the C core at the same step, law and gains: the same states over 3 s
    to 1e-11 (relative to each state's scale)."""
    from solardeploy.runtime.tuning.graph import ClosedLoop
    from solardeploy.runtime.tuning.spec import TuningSpec

    cfg = load_config()
    spec = TuningSpec(duration=3.0, step=1e-3)
    loop = ClosedLoop(cfg, spec, compiled=False)
    gains = loop.gains0()
    states = np.asarray(loop._horizon(loop.y0, gains))[:loop.model.n_x]
    model = loop.model
    library = simulation_library(model)
    p = loop.p_with(gains)
    handle = ctypes.c_void_p()
    opts = _c_options(library, control_mode=model.control_modes[spec.law]["number"])
    assert library.symbol("create")(double_pointer(p), double_pointer(loop.x0), ctypes.byref(opts),
                                    ctypes.byref(handle), None, 0) == 0
    x, t = np.zeros(model.n_x), ctypes.c_double()
    worst = 0.0
    for k in range(loop.n_steps):
        assert library.symbol("step_fixed")(handle, spec.step) == 0
        if (k + 1) % 500 == 0:
            library.symbol("state")(handle, ctypes.byref(t), double_pointer(x))
            scale = np.maximum(np.abs(states[:, k]), 1e-3)
            worst = max(worst, float(np.max(np.abs(x - states[:, k]) / scale)))
    library.symbol("free")(handle)
    assert abs(t.value - 3.0) < 1e-12
    assert worst < 1e-11
