"""``solardeploy bench``: the speed figures the issues ask for, measured side by side in one run.

Sections (a section whose tool is missing fails the run, naming what is missing):
- derivation: a fresh ``solardeploy derive --no-cache`` process (SymPy import included);
- generation: a fresh ``solardeploy generate --friction stribeck`` (derive + translate + write +
  compile -O0 + check), the C size, and the -O2 compile time of the full model C;
- C speed: ns per call of forward_dynamics with the friction loop, of the articulated-body
  recursion alone (rigid_dynamics) and of the dense Kane forms they replaced, from one C harness,
  against Pinocchio's aba on the same tree timed by a C++ harness, all at -O3 -march=native;
- simulation: scenario (4) wall time in-process (the default method and tolerance against DOPRI5
  at the former default, with steps and the results' change), the default four-scenario CLI run (plots
  included) as a fresh process, and MuJoCo stepping the frictionless tree for 40 s at 1e-4 s;
- tuning: the ratio of one cost+gradient evaluation to one cost evaluation (2, 6, 10 parameters),
  and a whole default ``solardeploy tune`` run as a fresh process;
- montecarlo: 200 runs of the friction scenario, serial and on a LocalCluster, against the sum
  of the single-run times; the first run on a fresh worker;
- scale: generate time, C lines, SX instructions and -O2 compile time for 1, 3, 7 (and 15) panels;
- fmu: the FMU's build time and its Co-Simulation of the 40 s friction scenario through a C master
  and under FMPy against solardeploy's own run of the same scenario, side by side;
- fixed_step: the fixed-step (real-time) mode at 1 ms: mean and worst step time against the budget.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

from solardeploy.benchmarks.bench_fit import bench_fit
from solardeploy.benchmarks.bench_flexible import bench_flexible
from solardeploy.benchmarks.bench_rig import bench_rig
from solardeploy.benchmarks.bench_user import bench_user
from solardeploy.codegen.c_emission import emit_c_files
from solardeploy.codegen.functions import build_functions
from solardeploy.codegen.library_files import CORE_SOURCES
from solardeploy.modeling.config import Config, load_config, load_config_for
from solardeploy.modeling.model import derive_cached
from solardeploy.modeling.model_spec import StateLayout
from solardeploy.runtime.native.compiler import compile_shared


def timed_run(cmd: list[str], env: dict | None = None) -> tuple[float, str]:
    """Wall seconds of the command and its stderr; RuntimeError with the stderr if it fails."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, env=env, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return time.perf_counter() - t0, proc.stderr


def _timed_process(cmd: list[str], env: dict | None = None) -> float:
    return timed_run(cmd, env)[0]


def bench_derivation(results: dict) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "SOLARDEPLOY_CACHE": tmp}
        results["derive_reference_s"] = _timed_process(
            [sys.executable, "-m", "solardeploy", "derive", "--no-cache"], env)


def _sx_instructions(function) -> int:
    """SX instructions of a function (an MX composition: its parts inlined into one SX function)."""
    return int((function.expand() if function.is_a("MXFunction") else function).n_instructions())


def _function_files(tree: Path, name: str) -> list[Path]:
    """The C files of the model's functions in ``tree`` (its manifest's, without the simulation core)."""
    entry = json.loads((tree / "manifest.json").read_text())["models"][name]
    return [tree / rel for rel in entry["c_sources"] if Path(rel).name not in CORE_SOURCES]


def bench_generation(results: dict, full_o2: bool) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "SOLARDEPLOY_CACHE": str(Path(tmp) / "cache")}
        results["generate_reference_fresh_s"] = _timed_process(
            [sys.executable, "-m", "solardeploy", "generate", "--friction", "stribeck", "--out",
             str(Path(tmp) / "out")], env)
        c_files = _function_files(Path(tmp) / "out", "array3_stribeck")
        results["c_source_bytes"] = sum(f.stat().st_size for f in c_files)
        results["c_source_lines"] = sum(f.read_text().count("\n") for f in c_files)
        if full_o2:
            t0 = time.perf_counter()
            compile_shared(c_files, Path(tmp) / "full.so", optimisation="-O2")
            results["compile_full_c_O2_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        compile_shared(c_files, Path(tmp) / "full0.so", optimisation="-O0")
        results["compile_full_c_O0_s"] = time.perf_counter() - t0


#: panel counts of the scale section (``--quick`` stops at 7)
SCALE_PANELS = (1, 3, 7, 15, 30)


def bench_scale(results: dict, panels: tuple[int, ...]) -> None:
    """How generation grows with the panel count: generate time (fresh process), C lines, SX
    instructions of forward_dynamics, -O2 compile time of the model C (every exported function,
    its files compiled in parallel), and the first use as ``simulate --panels N`` meets it:
    generation into an empty cache and the simulation library's build
    (:mod:`solardeploy.benchmarks.first_use`)."""
    import casadi as ca

    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "SOLARDEPLOY_CACHE": str(Path(tmp) / "cache")}
        for n in panels:
            out = Path(tmp) / f"n{n}"
            seconds = _timed_process([sys.executable, "-m", "solardeploy", "generate", "--panels", str(n),
                                      "--friction", "stribeck", "--no-compile", "--out", str(out)], env)
            name = f"array{n}_stribeck"
            c_files = _function_files(out, name)
            fd = ca.Function.load(str(out / name / "forward_dynamics.casadi"))
            t0 = time.perf_counter()
            compile_shared(c_files, Path(tmp) / f"{name}.so", optimisation="-O2")
            rows[n] = {"generate_s": seconds, "c_lines": sum(f.read_text().count("\n") for f in c_files),
                       "forward_dynamics_sx_instructions": _sx_instructions(fd),
                       "compile_O2_s": time.perf_counter() - t0}
            fresh = {**os.environ, "SOLARDEPLOY_CACHE": str(Path(tmp) / f"first_use_{n}")}
            report = subprocess.run([sys.executable, "-m", "solardeploy.benchmarks.first_use", str(n)],
                                    check=True, capture_output=True, text=True, env=fresh).stdout
            rows[n]["first_use_s"] = json.loads(report)[str(n)]["total_s"]
            print(f"bench: scale {n} panels: {rows[n]}", file=sys.stderr, flush=True)
    for n, row in rows.items():
        for key, value in row.items():
            results[f"scale_{n}p_{key}"] = value
    first, last = panels[0], panels[-1]
    for key in ("c_lines", "forward_dynamics_sx_instructions", "compile_O2_s", "generate_s", "first_use_s"):
        growth = rows[last][key] / rows[first][key]
        results[f"scale_{key}_growth_{first}p_to_{last}p"] = growth
    results["scale_hinge_ratio"] = (last + 1) / (first + 1)  # linear growth would equal this


#: flags of every program the C-speed section compares (ours and Pinocchio's). Contraction is
#: named because the language modes differ: g++ -std=c++17 fuses a * b + c by default, while gcc
#: -std=c99 (ISO C) does not, so without it only the C++ side had fused multiply-adds (measured:
#: forward_dynamics 1.79 -> 1.46 us with it, Pinocchio's aba 1.34 us either way)
SPEED_FLAGS = ("-O3", "-march=native", "-ffp-contract=fast")


def bench_c_speed(results: dict, calls: int) -> None:
    """ns per call, side by side in one run: the O(n) forward_dynamics (friction loop) and the
    articulated-body recursion alone (rigid_dynamics, given hinge torques), the dense Kane forms
    they replaced, all in one C harness, and Pinocchio's aba in a C++ harness with the same flags."""
    from solardeploy.benchmarks.c_timing import TimedCall, time_functions
    from solardeploy.benchmarks.pinocchio_harness import time_pinocchio_aba
    from solardeploy.codegen.functions import (
        build_kane_forward_dynamics,
        build_kane_frictionless_dynamics,
        build_rigid_dynamics,
    )

    cfg = load_config()
    model = derive_cached(cfg.model_spec)
    fns = build_functions(model)
    p = model.params.values(cfg)
    n = model.n_hinges
    layout = model.spec.layout
    theta, speeds = layout.slice("theta"), slice(layout.n_q, layout.n_x)
    rng = np.random.default_rng(0)
    x = np.zeros(layout.n_x)
    x[layout.block("quat").start] = 1.0
    x[theta] = rng.uniform(0.3, 1.2, n)
    x[speeds] = rng.normal(scale=0.05, size=layout.n_x - layout.n_q)
    tau_c = np.array([0.1, -0.2, 0.05])
    tau_hinge = rng.normal(size=n)
    ix = layout.block("theta").start
    calls_by_name = {
        "forward_dynamics": TimedCall(fns["forward_dynamics"], [x, tau_c, p], ix),
        "rigid_dynamics": TimedCall(build_rigid_dynamics(model), [x, tau_hinge, tau_c, p], ix),
        "kane_forward_dynamics": TimedCall(build_kane_forward_dynamics(model), [x, tau_c, p], ix),
        "kane_frictionless": TimedCall(build_kane_frictionless_dynamics(model), [x, tau_c, p], ix)}
    for name, call in calls_by_name.items():
        results[f"{name}_sx_instructions"] = call.function.n_instructions()
    timed = time_functions(calls_by_name, calls, SPEED_FLAGS)
    timed_o2 = time_functions({"forward_dynamics": calls_by_name["forward_dynamics"]}, calls, ("-O2",))
    for name, ns in timed.items():
        results[f"c_{name}_ns"] = ns
    results["c_forward_dynamics_O2_ns"] = timed_o2["forward_dynamics"]
    aba_ns = time_pinocchio_aba(cfg, *aba_inputs(cfg, layout, x, tau_c, tau_hinge), calls, SPEED_FLAGS)
    results["pinocchio_aba_cpp_ns"] = aba_ns
    results["speed_flags"] = " ".join(SPEED_FLAGS)
    results["ratio_forward_dynamics_over_pinocchio_aba"] = timed["forward_dynamics"] / aba_ns
    results["ratio_rigid_dynamics_over_pinocchio_aba"] = timed["rigid_dynamics"] / aba_ns
    results["ratio_kane_forward_dynamics_over_pinocchio_aba"] = timed["kane_forward_dynamics"] / aba_ns


def bench_simulation(results: dict, quick: bool = False) -> None:
    """Scenario (4), 40 s, in-process: the default (auto at its tolerance) against DOPRI5 at the
    former default rtol 1e-8 and at the same tolerance, interleaved, best of five each; steps,
    right-hand sides and the change of latch times and peak attitude against DOPRI5 at 1e-10."""
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.integrate import IntegratorOptions
    from solardeploy.runtime.metrics import derived_series, summary
    from solardeploy.runtime.scenarios import SCENARIOS, run_scenario, scenario_parameters

    cfg = load_config()
    model = ensure_model(cfg)
    sc = SCENARIOS["friction_fuzzy"]
    p = scenario_parameters(cfg, model, sc)
    default = IntegratorOptions()
    runs = {"default": default, "dopri5_rtol1e-8": IntegratorOptions(rtol=1e-8, atol=1e-10, method="dopri5"),
            "dopri5_default_rtol": IntegratorOptions(rtol=default.rtol, atol=default.atol, method="dopri5")}
    run_scenario(cfg, SCENARIOS["free"])  # builds/loads the library outside the timing
    walls: dict[str, list[float]] = {name: [] for name in runs}
    last = {}
    for _ in range(2 if quick else 5):
        for name, options in runs.items():
            last[name] = run_scenario(cfg, sc, options)
            walls[name].append(last[name].wall_time)
    ref_tr = run_scenario(cfg, sc, IntegratorOptions(rtol=1e-10, atol=1e-12, method="dopri5"))
    ref = summary(model, p, ref_tr, derived_series(model, p, ref_tr))
    for name, tr in last.items():
        d = summary(model, p, tr, derived_series(model, p, tr))
        results[f"scenario4_{name}"] = {
            "method": runs[name].method, "rtol": runs[name].rtol, "wall_s": min(walls[name]),
            "steps": tr.steps, "steps_ros34pw2": tr.steps_stiff, "rejected": tr.rejected,
            "rhs_evaluations": tr.evaluations, "w_matrices": tr.jacobians, "switches": tr.switches,
            "latch_time_change_s": float(np.max(np.abs(np.subtract(d.first_latch_time,
                                                                   ref.first_latch_time)))),
            "peak_attitude_change_deg": float(np.max(np.abs(np.subtract(d.peak_attitude,
                                                                        ref.peak_attitude))))}
    best = {name: min(w) for name, w in walls.items()}
    results["scenario4_wall_s"] = best["default"]
    results["ratio_scenario4_default_over_dopri5_rtol1e-8"] = best["default"] / best["dopri5_rtol1e-8"]
    with tempfile.TemporaryDirectory() as tmp:
        results["simulate_cli_default_s"] = _timed_process(
            [sys.executable, "-m", "solardeploy", "simulate", "--out", tmp])
    import mujoco

    from solardeploy.validation.mujoco_tree import mjcf

    mj = mujoco.MjModel.from_xml_string(mjcf(cfg, 1e-4))
    data = mujoco.MjData(mj)
    t0 = time.perf_counter()
    steps = 100_000 if quick else 400_000  # 10 s or 40 s of deployment
    for _ in range(steps):  # bare mj_step (springs and cable loops native, no latch callback)
        mujoco.mj_step(mj, data)
    results["mujoco_mj_step_40s_at_1e-4_s"] = (time.perf_counter() - t0) * 400_000 / steps


#: a fresh process to its first cost and gradient with a tuned selection no run used before (issue
#: 48: the first iteration within 5 s, warm cache): the graph and one adjoint sweep, no compile
FIRST_GRADIENT = """
from solardeploy.modeling.config import load_config
from solardeploy.runtime.tuning.graph import ClosedLoop
from solardeploy.runtime.tuning.spec import load_tuning_spec
loop = ClosedLoop(load_config(), load_tuning_spec(None, ["control.kp[1]", "control.kd[2]", "control.kp[0]"]))
loop.evaluate(loop.gains0())
"""


def bench_tuning(results: dict, quick: bool = False) -> None:
    from solardeploy.benchmarks.tuning_gradient_cost import gradient_cost_ratio

    # --quick: the largest set alone (every set shares one compiled step; the sets cost their graphs)
    results.update(gradient_cost_ratio(load_config(), repeats=1, counts=(10,)) if quick
                   else gradient_cost_ratio(load_config()))
    results["tune_first_gradient_new_selection_s"] = _timed_process([sys.executable, "-c", FIRST_GRADIENT])
    if quick:
        results["tune_cli_default_s"] = "not run with --quick (a whole default tune run)"
        return
    with tempfile.TemporaryDirectory() as tmp:  # a whole default run, as users start it
        results["tune_cli_default_s"] = _timed_process(
            [sys.executable, "-m", "solardeploy", "tune", "--out", str(Path(tmp) / "tuned.toml")])


def _cosim_master(tmp: Path) -> Path:
    """benchmarks/csrc/cosim_master.c compiled (C99, -O2) against the FMI headers."""
    from importlib import resources

    from solardeploy.runtime.native.compiler import compile_executable

    src = Path(str(resources.files("solardeploy.benchmarks").joinpath("csrc", "cosim_master.c")))
    fmi = Path(str(resources.files("solardeploy.codegen").joinpath("fmi")))
    exe = tmp / "cosim_master"
    compile_executable([src], exe, include_dirs=[fmi], extra_flags=["-ldl"])
    return exe


def bench_fmu(results: dict) -> None:
    """FMU build time, and Co-Simulation of the 40 s friction scenario at 0.01 s communication
    steps (4000 fmi2DoStep calls, the hinge angles read at each point) against solardeploy's own
    run of the same scenario, side by side, interleaved, best of five: through a C master
    (benchmarks/csrc/cosim_master.c: what the FMU costs) and through FMPy's simulate_fmu (what a
    Python master adds); the FMU as shipped (portable: no -march=native, no contraction) and built
    with the runtime's flags (``solardeploy fmu --native``)."""
    import fmpy
    from fmpy import extract, read_model_description

    from solardeploy.pipeline import FmuRequest, build_fmu
    from solardeploy.runtime.scenarios import SCENARIOS, run_scenario

    cfg = load_config()
    duration = cfg.scenario.duration
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        fmu = build_fmu(FmuRequest(cfg, Path(tmp) / "model.fmu")).path
        results["fmu_build_s"] = time.perf_counter() - t0
        # solardeploy fmu --native
        native = build_fmu(FmuRequest(cfg, Path(tmp) / "native.fmu", native=True)).path
        master = _cosim_master(Path(tmp))

        def binary_of(path: Path) -> tuple[Path, str, list[str]]:
            md = read_model_description(str(path))
            unzipped = Path(extract(str(path), unzipdir=str(Path(tmp) / path.stem)))
            refs = {v.name: v.valueReference for v in md.modelVariables}
            return (unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so", md.guid,
                    [str(refs[f"theta[{k}]"]) for k in range(cfg.hinge_count)])

        portable, fast = binary_of(fmu), binary_of(native)
        walls_c, walls_native, walls_py, walls_sd = [], [], [], []
        for _ in range(5):
            for (binary, guid, angles), walls in ((portable, walls_c), (fast, walls_native)):
                out = subprocess.run([str(master), str(binary), guid, repr(duration), "0.01", "1e-06", *angles],
                                     capture_output=True, text=True, check=True).stdout.split()
                walls.append(float(out[1]))
            t0 = time.perf_counter()
            fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=duration, output_interval=0.01,
                              output=[f"theta[{k}]" for k in range(cfg.hinge_count)])
            walls_py.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            run_scenario(cfg, SCENARIOS["friction"])
            walls_sd.append(time.perf_counter() - t0)
    results["fmu_cosimulation_c_master_friction_40s_s"] = min(walls_c)
    results["fmu_native_cosimulation_c_master_friction_40s_s"] = min(walls_native)
    results["ratio_fmu_native_c_master_over_simulate"] = min(walls_native) / min(walls_sd)
    results["fmu_cosimulation_fmpy_friction_40s_s"] = min(walls_py)
    results["simulate_friction_40s_s"] = min(walls_sd)
    results["ratio_fmu_c_master_over_simulate"] = min(walls_c) / min(walls_sd)
    results["ratio_fmu_fmpy_over_simulate"] = min(walls_py) / min(walls_sd)


def bench_fixed_step(results: dict) -> None:
    """The fixed-step (real-time) modes at 1 ms on the reference array, side by side: the generated
    example ``examples/realtime.c`` built with the model's library (-O2, as CMake's Release builds
    it), 40 s of the friction deployment under the fuzzy controller, each method best of three runs,
    pinned to one core with ``taskset`` where it exists: the mean, p99, p99.9 and worst wall time of
    one frame against the 1 ms budget. frame: one ROS34PW2 step, substepped (at most
    FRAME_SUBSTEPS) around the latch impacts; rk4: four right-hand sides a step."""
    from solardeploy.codegen.sim_tables import FRAME_SUBSTEPS
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.native.compiler import compile_executable

    model = ensure_model(load_config())
    pin = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    results["fixed_step_pinned_to_one_core"] = bool(pin)
    results["fixed_step_frame_substeps_at_most"] = FRAME_SUBSTEPS
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "realtime"
        compile_executable([model.folder / "examples" / "realtime.c",
                            *(model.folder.parent / rel for rel in model.entry["c_sources"])], exe,
                           include_dirs=[model.folder])
        for method in ("frame", "rk4"):
            runs = []
            for _ in range(3):
                text = subprocess.run([*pin, str(exe), "40", "0.001", "fuzzy", method], capture_output=True,
                                      text=True, check=True).stdout
                words = text.split()
                mean, worst = float(words[words.index("mean") + 1]), float(words[words.index("worst") + 1])
                p99, p999 = float(words[words.index("p99") + 1]), float(words[words.index("p99.9") + 1])
                substepped = int(words[words.index("frames") + 1].rstrip(","))
                latch = next(line for line in text.splitlines() if line.startswith("latch_time"))
                peaks = next(line for line in text.splitlines() if line.startswith("peak_radial"))
                runs.append((worst, mean, p99, p999, substepped, latch, peaks))
            worst, mean, p99, p999, substepped, latch, peaks = min(runs)
            key = f"fixed_step_1ms_{method}"
            results[f"{key}_mean_step_us"] = mean
            results[f"{key}_p99_step_us"] = p99
            results[f"{key}_p99.9_step_us"] = p999
            results[f"{key}_worst_step_us"] = worst
            results[f"{key}_worst_over_budget"] = worst * 1e-6 / 1e-3
            results[f"{key}_substepped_frames"] = substepped
            results[f"{key}_latch_times_s"] = latch.split()[1:]
            results[f"{key}_peak_radial_N"] = peaks.split()[1:]


def bench_basilisk(results: dict, quick: bool = False) -> None:
    """The Basilisk coupling (solardeploy.basilisk): the friction deployment with no commanded torque,
    the module alone in a dynamics task at 10 Hz, 100 Hz and 1 kHz, against simulate of the same
    scenario and duration (40 s; --quick 10 s), side by side in one run: wall time, its ratio to
    simulate's and the cost of one task update (the module's Python: messages, the core's calls)."""
    from Basilisk.utilities import SimulationBaseClass, macros

    from solardeploy.basilisk import DeployingArray
    from solardeploy.runtime.scenarios import SCENARIOS, run_scenario

    duration = 10.0 if quick else 40.0
    cfg = load_config()
    walls_sd = []
    for _ in range(3):
        t0 = time.perf_counter()
        run_scenario(cfg, replace(SCENARIOS["friction"], duration=duration))
        walls_sd.append(time.perf_counter() - t0)
    results[f"basilisk_simulate_friction_{duration:g}s_s"] = min(walls_sd)
    for rate, label in ((0.1, "10Hz"), (0.01, "100Hz"), (0.001, "1kHz")):
        array = DeployingArray(cfg, duration=duration)
        sim = SimulationBaseClass.SimBaseClass()
        sim.CreateNewProcess("process").addTask(sim.CreateNewTask("dynamics", macros.sec2nano(rate)))
        sim.AddModelToTask("dynamics", array)
        sim.InitializeSimulation()
        sim.ConfigureStopTime(macros.sec2nano(duration))
        t0 = time.perf_counter()
        sim.ExecuteSimulation()
        wall = time.perf_counter() - t0
        results[f"basilisk_{label}_{duration:g}s_s"] = wall
        results[f"basilisk_{label}_over_simulate"] = wall / min(walls_sd)
        results[f"basilisk_{label}_per_update_us"] = wall / round(duration / rate) * 1e6


def bench_montecarlo(results: dict, runs: int = 200) -> None:
    """Monte Carlo throughput: serial and on a LocalCluster (one worker per core), each against
    the serial sum of the single-run times measured in the same sweep; the first run on a fresh
    worker."""
    from distributed import Client, LocalCluster

    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.integrate import IntegratorOptions
    from solardeploy.runtime.montecarlo.dispersions import load_dispersions
    from solardeploy.runtime.montecarlo.runs import SweepSpec, run_batch
    from solardeploy.runtime.montecarlo.sweep import run_sweep

    cfg = load_config()
    model = ensure_model(cfg)
    spec = SweepSpec(cfg.to_dict(), tuple(load_dispersions(None, model.parameter_names)), "friction",
                     IntegratorOptions(), 0, 120.0, ensure_model)
    cores = os.cpu_count() or 1
    run_batch(spec, [0])  # this process's library loaded outside the timing
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        serial = run_sweep(spec, runs, Path(tmp) / "serial", "serial")
        wall_serial = time.perf_counter() - t0
        single = sum(r["wall_time_s"] for r in serial.values())
        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address="127.0.0.1:0")
        results["montecarlo_cluster_start_s"] = time.perf_counter() - t0
        try:
            with Client(cluster) as client:
                t0 = time.perf_counter()
                client.submit(run_batch, spec, [0], pure=False).result()
                results["montecarlo_first_run_fresh_worker_s"] = time.perf_counter() - t0
                client.run(lambda: None)
            t0 = time.perf_counter()
            local = run_sweep(spec, runs, Path(tmp) / "local", cluster.scheduler_address, workers=cores)
            wall_local = time.perf_counter() - t0
            local_sum = sum(r["wall_time_s"] for r in local.values())  # read while the records exist
        finally:
            cluster.close()
    results["montecarlo_runs"] = runs
    results["montecarlo_single_run_sum_s"] = single
    results["montecarlo_serial_s"] = wall_serial
    results["montecarlo_serial_runs_per_s"] = runs / wall_serial
    results["montecarlo_serial_overhead"] = wall_serial / single - 1.0
    results["montecarlo_local_s"] = wall_local
    results["montecarlo_local_runs_per_s"] = runs / wall_local
    results["montecarlo_local_runs_per_s_per_core"] = runs / wall_local / cores
    results["montecarlo_local_overhead_vs_ideal"] = wall_local / (single / cores) - 1.0
    results["montecarlo_local_single_run_sum_s"] = local_sum
    # what Dask itself adds: the sweep's wall against its own runs' times spread over the workers
    results["montecarlo_local_overhead_vs_own_runs"] = (
        wall_local / (results["montecarlo_local_single_run_sum_s"] / cores) - 1.0)


def _flat(results: dict, prefix: str = ""):
    """(dotted key, value) of every number of the nested results: one table row each."""
    for key, value in results.items():
        if isinstance(value, dict):
            yield from _flat(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def aba_inputs(cfg: Config, layout: StateLayout, x: np.ndarray, tau_c: np.ndarray, tau_hinge: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pinocchio's q, v and tau of state x (:func:`pinocchio_configuration`: the bus at the origin,
    identity attitude), the control torque tau_c (N m, bus axes) and hinge torques tau_hinge."""
    from solardeploy.validation.pinocchio_tree import pinocchio_joint_configuration, tree_order

    angles = x[layout.slice("theta")]
    if layout.n_flex:  # the joint coordinates [theta; flex], in Pinocchio's (tree) order below
        angles = np.concatenate([angles, x[layout.slice("flex")]])
    order = tree_order(cfg)
    q = pinocchio_joint_configuration(cfg, angles)
    v = x[layout.n_q:layout.n_q + layout.n_u]
    v = np.concatenate([v[:6], v[6:][order]])
    return q, v, np.concatenate([np.zeros(3), tau_c, np.asarray(tau_hinge)[order]])


def _state_at(layout: StateLayout, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.zeros(layout.n_x)
    x[layout.block("quat").start] = 1.0
    x[layout.slice("theta")] = rng.uniform(0.3, 1.2, n)
    x[layout.n_q:] = rng.normal(scale=0.05, size=layout.n_x - layout.n_q)
    return x


def bench_wings(results: dict, calls: int, full: bool) -> None:
    """Two wings against one, side by side: forward_dynamics (friction loop) of both in one C
    harness, scenario (4) interleaved (best of 3 or 5), SX instructions per hinge; with ``full``,
    first use (generation + compile) of 2 wings x 7 panels and 1 wing x 15 panels."""
    from solardeploy.benchmarks.c_timing import TimedCall, time_functions
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.scenarios import SCENARIOS, run_scenario

    calls_by_name, configs, layouts = {}, {}, {}
    for wings in (1, 2):
        cfg = load_config_for(wings=wings)
        model = derive_cached(cfg.model_spec, with_kane=False)
        functions = build_functions(model)
        fd = functions["forward_dynamics"]
        layout = model.spec.layout
        x = _state_at(layout, model.n_hinges)
        inputs = [x, np.array([0.1, -0.2, 0.05]), model.params.values(cfg)]
        calls_by_name[f"wings{wings}"] = TimedCall(fd, inputs, layout.block("theta").start)
        per_hinge = fd.n_instructions() / model.n_hinges
        results[f"wings{wings}_forward_dynamics_sx_instructions_per_hinge"] = per_hinge
        c_lines = sum(t.count("\n") for t in emit_c_files(functions, cfg.model_name)[0].values())
        results[f"wings{wings}_c_lines_per_hinge"] = c_lines / model.n_hinges
        configs[wings], layouts[wings] = cfg, layout
    timed = {}
    for _ in range(2):  # one harness per model (both functions are named forward_dynamics), alternated
        for k, c in calls_by_name.items():
            ns = time_functions({"forward_dynamics": c}, calls, SPEED_FLAGS)["forward_dynamics"]
            timed[k] = min(timed.get(k, float("inf")), ns)
    results["c_forward_dynamics_wings1_ns"] = timed["wings1"]
    results["c_forward_dynamics_wings2_ns"] = timed["wings2"]
    results["ratio_forward_dynamics_two_wings_over_one"] = timed["wings2"] / timed["wings1"]
    if full:  # Pinocchio's aba on each tree (a minute of g++ for each harness the first time)
        from solardeploy.benchmarks.pinocchio_harness import time_pinocchio_aba

        for wings, cfg in configs.items():
            x, tau_c = calls_by_name[f"wings{wings}"].inputs[:2]
            tau_hinge = np.random.default_rng(1).normal(size=cfg.hinge_count)
            inputs = aba_inputs(cfg, layouts[wings], x, tau_c, tau_hinge)
            aba = time_pinocchio_aba(cfg, *inputs, calls, SPEED_FLAGS)
            results[f"pinocchio_aba_wings{wings}_ns"] = aba
            results[f"ratio_forward_dynamics_over_pinocchio_aba_wings{wings}"] = timed[f"wings{wings}"] / aba
    for cfg in configs.values():
        ensure_model(cfg)
        run_scenario(cfg, SCENARIOS["free"])  # libraries built or loaded outside the timing
    walls: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(5 if full else 3):
        for wings, cfg in configs.items():
            walls[wings].append(run_scenario(cfg, SCENARIOS["friction_fuzzy"]).wall_time)
    results["scenario4_wings1_wall_s"], results["scenario4_wings2_wall_s"] = min(walls[1]), min(walls[2])
    results["ratio_scenario4_two_wings_over_one"] = min(walls[2]) / min(walls[1])
    if not full:
        results["wings_first_use"] = "not run with --quick (two first uses of large models, about a minute)"
        return
    for label, panels, wings in (("2x7", 7, 2), ("1x15", 15, 1)):
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "SOLARDEPLOY_CACHE": tmp}
            seconds, stderr = timed_run(
                [sys.executable, "-m", "solardeploy", "simulate", "--panels", str(panels), "--wings",
                 str(wings), "--scenario", "free", "--set", "scenario.duration=1", "--no-plots", "--out",
                 str(Path(tmp) / "run")], env)
            # the whole command (start-up, generation, compile, a 1 s run, its report), and the
            # compile as the command reports it
            results[f"first_use_generate_and_compile_{label}_s"] = seconds
            compiled = re.search(r"compiled in ([0-9.]+) s", stderr)
            results[f"first_use_compile_{label}_s"] = float(compiled.group(1)) if compiled else None
            name = load_config_for(None, panels, "stribeck", wings=wings).model_name
            c_files = [f for tree in Path(tmp, "models").glob(f"{name}-*") for f in _function_files(tree, name)]
            results[f"c_lines_per_hinge_{label}"] = sum(f.read_text().count("\n") for f in c_files) / (
                wings * (panels + 1))


def section_table(calls: int, full_o2: bool) -> dict[str, Callable[[dict], None]]:
    """Each section of the bench by name, in order (the command line's BENCH_SECTIONS); without
    ``full_o2`` (``--quick``) each is cut to what shows its figure in a few seconds: fewer
    repeats and runs, no whole tuning run, the scale section at 1 and 3 panels."""
    quick = not full_o2
    return {"derivation": bench_derivation, "generation": lambda r: bench_generation(r, full_o2),
            "c_speed": lambda r: bench_c_speed(r, calls), "simulation": lambda r: bench_simulation(r, quick),
            "tuning": lambda r: bench_tuning(r, quick), "fmu": bench_fmu, "fixed_step": bench_fixed_step,
            "basilisk": lambda r: bench_basilisk(r, quick),
            "montecarlo": lambda r: bench_montecarlo(r, 40 if quick else 200),
            "scale": lambda r: bench_scale(r, SCALE_PANELS[:2] if quick else SCALE_PANELS),
            "wings": lambda r: bench_wings(r, calls, full_o2),
            "flexible": lambda r: bench_flexible(r, calls, SPEED_FLAGS, quick), "user": bench_user,
            "fit": bench_fit, "rig": lambda r: bench_rig(r, calls, SPEED_FLAGS)}


#: the sections that time Pinocchio's aba (its harness: about a minute of g++ on first use)
PINOCCHIO_SECTIONS = ("c_speed", "wings", "flexible")


def first_use_builds(sections: Sequence[str]) -> list[Future]:
    """The first-use compiles the chosen sections need (the Pinocchio harness; the tuning steps
    of the default configuration), started at once in threads: on a cold cache they run side by
    side on the cores before the timed sections (each is cached after: a warm bench skips them)."""
    from solardeploy.benchmarks.pinocchio_harness import harness
    from solardeploy.benchmarks.tuning_gradient_cost import MECHANISM_SPEC
    from solardeploy.runtime.tuning.graph import prepare_compiled_steps
    from solardeploy.runtime.tuning.spec import TUNABLE, TuningSpec

    jobs: list[Callable[[], object]] = []
    if any(s in sections for s in PINOCCHIO_SECTIONS):
        jobs.append(lambda: harness(SPEED_FLAGS))
    if "tuning" in sections:
        from solardeploy.pipeline import ensure_model

        config = load_config()
        ensure_model(config)
        jobs.append(lambda: prepare_compiled_steps(config, [TuningSpec(params=TUNABLE), MECHANISM_SPEC]))
    pool = ThreadPoolExecutor(max_workers=max(1, len(jobs)), thread_name_prefix="bench-build")
    futures = [pool.submit(job) for job in jobs]
    pool.shutdown(wait=False)
    return futures


def run_bench(out: Path, calls: int, full_o2: bool, sections: list[str]) -> dict:
    """Run the chosen sections, print a table, write JSON; returns the results."""
    if shutil.which(os.environ.get("CC", "gcc")) is None:
        raise RuntimeError("no C compiler: the benchmark needs gcc (or $CC)")
    results: dict = {"machine_cpus": os.cpu_count()}
    table = section_table(calls, full_o2)
    t0 = time.perf_counter()
    builds = first_use_builds(sections)
    if builds:
        print("bench: the first-use builds, side by side ...", file=sys.stderr, flush=True)
        for build in builds:
            build.result()  # before any timing: a compile beside a timed section would slow it
        results["first_use_builds_s"] = time.perf_counter() - t0
        print(f"bench: the first-use builds done in {results['first_use_builds_s']:.1f} s", file=sys.stderr,
              flush=True)
    for name in sections:
        t0 = time.perf_counter()
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        try:
            table[name](results)
        except ImportError as exc:  # an independent code of the test extra is missing
            raise RuntimeError(f"bench section {name!r} needs {exc.name}: install it "
                               f"(pip install {exc.name}, or the checkout's test extra: "
                               "pip install '.[test]')") from exc
        print(f"bench: {name} done in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    rows = list(_flat(results))
    width = max(len(k) for k, _ in rows) + 2
    for key, value in rows:
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}{shown}")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
    print(f"wrote {out}")
    return results



