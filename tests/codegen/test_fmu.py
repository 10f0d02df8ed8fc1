"""The FMI 2.0 FMU against solardeploy's own simulation: FMPy's validator, both interfaces over 15 s
of the friction scenario, a parameter set through FMI, FMU state round trips, calls in the wrong
state, and a rebuild of the binary from the archive's sources with CMake."""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from solardeploy.modeling.config import load_config
from solardeploy.pipeline import FmuRequest, build_fmu
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.scenarios import SCENARIOS, run_scenario

fmpy = pytest.importorskip("fmpy", reason="fmpy (test extra) is not installed")
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

T_END = 15.0
ANGLES = [f"theta[{k}]" for k in range(4)]


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory) -> Path:
    return build_fmu(FmuRequest(load_config(), tmp_path_factory.mktemp("fmu") / "array3_stribeck.fmu")).path


@pytest.fixture(scope="module")
def reference():
    """solardeploy simulate --scenario friction, sampled every 1 ms."""
    cfg = load_config()
    tr = run_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(output_step=1e-3))
    return cfg, tr


def _latch_times(t: np.ndarray, theta: np.ndarray, latch_on: np.ndarray) -> np.ndarray:
    """First crossing of each hinge's latch angle, linearly interpolated between samples."""
    times = []
    for k in range(theta.shape[1]):
        i = int(np.argmax(theta[:, k] >= latch_on[k]))
        assert theta[i, k] >= latch_on[k], f"hinge {k + 1} never latched"
        f = (latch_on[k] - theta[i - 1, k]) / (theta[i, k] - theta[i - 1, k])
        times.append(t[i - 1] + f * (t[i] - t[i - 1]))
    return np.array(times)


def test_validator_reports_no_problem(fmu_path):
    assert validate_fmu(str(fmu_path)) == []
    names = set(zipfile.ZipFile(fmu_path).namelist())
    assert {"modelDescription.xml", "binaries/linux64/array3_stribeck.so", "sources/fmu_runtime.c",
            "sources/array3_stribeck.c", "sources/CMakeLists.txt"} <= names


def test_the_binary_holds_a_baseline_and_an_avx2_forward_dynamics_and_the_sources_stay_c99(fmu_path):
    """The portable binary's kernel is multi-versioned (codegen.fmu.FMU_CLONE_TARGETS): both clones are
    in its symbol table and the loader resolves the exported name through an IFUNC; the shipped
    sources hold no trace of the GNU-only declaration (they rebuild anywhere)."""
    archive = zipfile.ZipFile(fmu_path)
    binary = archive.read("binaries/linux64/array3_stribeck.so")
    for target in (b"arch_x86_64_v3", b"default"):
        assert b"array3_stribeck_forward_dynamics." + target in binary, target
    readelf = shutil.which("readelf")
    if readelf:
        with_clones = Path(archive.extract("binaries/linux64/array3_stribeck.so", fmu_path.parent / "unzipped"))
        symbols = subprocess.run([readelf, "--dyn-syms", "-W", str(with_clones)], capture_output=True,
                                 text=True, check=True).stdout
        exported = [line for line in symbols.splitlines() if line.endswith(" array3_stribeck_forward_dynamics")]
        assert exported and "IFUNC" in exported[0], exported
    for name in archive.namelist():
        if name.startswith("sources/"):
            assert b"target_clones" not in archive.read(name), name


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_both_interfaces_match_solardeploy_over_15_s(fmu_path, reference, fmi_type):
    cfg, tr = reference
    result = fmpy.simulate_fmu(str(fmu_path), fmi_type=fmi_type, stop_time=T_END, output_interval=1e-3,
                               relative_tolerance=1e-9, output=ANGLES)
    theta_fmu = np.column_stack([result[a] for a in ANGLES])
    end = int(np.searchsorted(tr.t, T_END))
    assert abs(tr.t[end] - T_END) < 1e-12 and abs(result["time"][-1] - T_END) < 1e-9
    assert np.max(np.abs(theta_fmu[-1] - tr.x[end, 7:11])) < 1e-4
    latch_on = np.array(cfg.hinges.deployed_angle) + cfg.latch.x2_offset
    fmu_latch = _latch_times(result["time"], theta_fmu, latch_on)
    assert np.max(np.abs(fmu_latch - tr.latch_time)) < 2e-3


def test_a_parameter_set_through_fmi_acts_like_the_same_toml_change(fmu_path, reference, tmp_path):
    cfg, tr = reference
    k_drive = [cfg.springs.k_drive, 1.3 * cfg.springs.k_drive, 1.3 * cfg.springs.k_drive, cfg.springs.k_drive]
    result = fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", stop_time=T_END, output_interval=1e-2,
                               start_values={f"springs.k_drive[{k}]": v for k, v in enumerate(k_drive)},
                               output=ANGLES)  # per hinge: two of the four springs stiffer
    (tmp_path / "stiffer.toml").write_text(f"[springs]\nk_drive = {k_drive!r}\n")
    stiffer = run_scenario(load_config(tmp_path / "stiffer.toml"), SCENARIOS["friction"])
    at = int(np.searchsorted(stiffer.t, 5.0))
    row = int(np.searchsorted(result["time"], 5.0))
    theta_fmu = np.array([result[a][row] for a in ANGLES])
    assert np.max(np.abs(theta_fmu - stiffer.x[at, 7:11])) < 1e-4
    nominal = tr.x[int(np.searchsorted(tr.t, 5.0)), 7:11]
    assert np.max(np.abs(theta_fmu - nominal)) > 1e-2  # and the change did change the motion


def _slave(fmu_path: Path, tmp_path: Path):
    md = fmpy.read_model_description(str(fmu_path))
    unzipped = fmpy.extract(str(fmu_path), str(tmp_path / "unzipped"))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="test")
    return slave, {v.name: v.valueReference for v in md.modelVariables}


def test_fmu_state_round_trips(fmu_path, tmp_path):
    slave, vr = _slave(fmu_path, tmp_path)
    refs = [vr[a] for a in ANGLES] + [vr["radial_load[0]"]]
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.doStep(0.0, 9.0)
    saved = slave.getFMUState()
    slave.doStep(9.0, 3.0)  # through the first latch impacts
    first = slave.getReal(refs)
    slave.setFMUState(saved)
    slave.doStep(9.0, 3.0)
    second = slave.getReal(refs)
    slave.freeFMUState(saved)
    slave.terminate()
    slave.freeInstance()
    assert first == second
    assert first[0] != 0.0


def test_a_call_in_the_wrong_state_is_an_error_not_a_crash(fmu_path, tmp_path):
    slave, vr = _slave(fmu_path, tmp_path)
    slave.instantiate()
    with pytest.raises(FMICallException):
        slave.doStep(0.0, 0.1)  # before initialization
    with pytest.raises(FMICallException):
        slave.exitInitializationMode()  # never entered
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.doStep(0.0, 0.1)  # and the instance still works
    assert slave.getReal([vr["theta[0]"]])[0] > 0.0
    slave.terminate()
    with pytest.raises(FMICallException):
        slave.doStep(0.1, 0.1)  # after terminate
    slave.freeInstance()


def test_hinge_variables_name_the_bodies_their_hinge_joins(fmu_path):
    md = fmpy.read_model_description(str(fmu_path))
    docs = {v.name: v.description for v in md.modelVariables}
    assert "hinge 0 (bus-yoke)" in docs["theta[0]"] and "hinge 1 (yoke-panel 1)" in docs["radial_load[1]"]
    assert "hinge 3 (panel 2-panel 3)" in docs["tau_friction[3]"]


def test_non_finite_values_and_times_are_refused(fmu_path, tmp_path):
    """A NaN parameter, start value or communication point is an fmi2Error, and sets nothing."""
    slave, vr = _slave(fmu_path, tmp_path)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    x2 = vr["latch.x2_offset"]
    before = slave.getReal([x2])[0]
    for refs, values in (([x2], [float("nan")]), ([vr["theta[0]"]], [float("inf")]),
                         ([vr["latch.x1_offset"], x2], [-0.02, float("nan")])):
        with pytest.raises(FMICallException):
            slave.setReal(refs, values)
    assert slave.getReal([x2])[0] == before and slave.getReal([vr["latch.x1_offset"]])[0] != -0.02
    slave.exitInitializationMode()
    for t, h in ((float("nan"), 0.1), (0.0, float("nan")), (0.0, float("inf"))):
        with pytest.raises(FMICallException):
            slave.doStep(t, h)
    slave.freeInstance()


@pytest.mark.parametrize(("name", "value", "named"), [
    ("panel.mass[0]", -1.0, "panel.mass[0] = -1: must be > 0"),
    ("yoke.mass", 0.0, "yoke.mass = 0: must be > 0"),
    ("latch.k", -2e4, "latch.k = -20000: must be >= 0"),
    ("friction.mu_dynamic", -0.1, "friction.mu_dynamic = -0.1: must be >= 0"),
    ("friction.preload", -5.0, "friction.preload = -5: must be >= 0"),
    ("bus.inertia[0,0]", -700.0, "bus.inertia (from p[1]): must be positive definite"),
    ("latch.x2_offset", -0.02, "latch.x1_offset = -0.01"),
])
def test_a_non_physical_parameter_is_refused_by_name_at_initialization(fmu_path, tmp_path, capfd, name, value,
                                                                       named):
    """The physical checks of the configuration, on the FMU's parameters: fmi2Error when it leaves
    initialization, the parameter named in the log (FMPy's logger prints it)."""
    slave, vr = _slave(fmu_path, tmp_path)
    slave.instantiate(loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr[name]], [value])
    with pytest.raises(FMICallException):
        slave.exitInitializationMode()
    log = capfd.readouterr().out
    assert named in log, log
    slave.freeInstance()


def test_model_exchange_checks_the_parameters_before_the_next_evaluation(fmu_path, tmp_path, capfd):
    """Model Exchange: a non-physical parameter set after initialization reaches the core at the
    next evaluation of the derivatives, which is fmi2Error naming it; corrected, they evaluate."""
    from fmpy.fmi2 import FMU2Model

    md = fmpy.read_model_description(str(fmu_path))
    unzipped = fmpy.extract(str(fmu_path), str(tmp_path / "me"))
    model = FMU2Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.modelExchange.modelIdentifier,
                      instanceName="me")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    n_x = md.numberOfContinuousStates
    dx = (ctypes.c_double * n_x)()

    def derivatives() -> list[float]:
        model.getDerivatives(dx, n_x)
        return list(dx)

    model.instantiate(loggingOn=True)
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.exitInitializationMode()  # Event Mode: where a tunable parameter may be set
    assert all(map(math.isfinite, derivatives()))
    model.setReal([vr["friction.preload"]], [-5.0])
    with pytest.raises(FMICallException):
        derivatives()
    assert "set_parameters: parameter friction.preload = -5: must be >= 0" in capfd.readouterr().out
    model.setReal([vr["friction.preload"]], [100.0])
    assert all(map(math.isfinite, derivatives()))
    model.terminate()
    model.freeInstance()


def test_parameters_set_one_at_a_time_are_checked_before_the_next_step(fmu_path, tmp_path, capfd):
    """In Step Mode a parameter may pass through an invalid combination (x1 >= x2 for a moment);
    the core takes p before the next fmi2DoStep, where a non-physical one is refused by name and a
    corrected one goes on."""
    slave, vr = _slave(fmu_path, tmp_path)
    slave.instantiate(loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.doStep(0.0, 0.5)
    slave.setReal([vr["latch.x1_offset"]], [0.0])  # above x2 = -0.005 for a moment
    slave.setReal([vr["latch.x1_offset"]], [-0.02])
    slave.doStep(0.5, 0.5)
    slave.setReal([vr["panel.mass[1]"]], [-3.0])
    with pytest.raises(FMICallException):
        slave.doStep(1.0, 0.5)
    assert "fmi2DoStep: set_parameters: parameter panel.mass[1] = -3: must be > 0" in capfd.readouterr().out
    slave.setReal([vr["panel.mass[1]"]], [12.0])
    slave.doStep(1.0, 0.5)
    assert slave.getReal([vr["theta[0]"]])[0] > 0.0
    slave.terminate()
    slave.freeInstance()


@pytest.mark.slow  # default-run time: CI's slow set runs it
def test_the_source_fmu_rebuilds_with_cmake(fmu_path, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed")
    with zipfile.ZipFile(fmu_path) as archive:
        archive.extractall(tmp_path / "fmu")
    build = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(tmp_path / "fmu" / "sources"), "-B", str(build),
                    "-DCMAKE_BUILD_TYPE=Release"], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True)
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(fmu_path) as src, zipfile.ZipFile(rebuilt, "w") as dst:
        for item in src.namelist():
            data = src.read(item)
            if item == "binaries/linux64/array3_stribeck.so":
                data = (build / "array3_stribeck.so").read_bytes()
            dst.writestr(item, data)
    a = fmpy.simulate_fmu(str(fmu_path), stop_time=2.0, output_interval=0.5, output=ANGLES)
    b = fmpy.simulate_fmu(str(rebuilt), stop_time=2.0, output_interval=0.5, output=ANGLES)
    for name in ANGLES:
        np.testing.assert_allclose(b[name], a[name], rtol=1e-10, atol=1e-12)


def test_a_foreign_or_short_state_is_refused_unread(fmu_path, tmp_path):
    """fmi2SetFMUstate takes only states its own instance handed out: a short buffer, a copy of a
    real state's bytes and another instance's state are refused (fmi2Error) and the instance goes on."""
    import ctypes

    slave, vr = _slave(fmu_path, tmp_path)
    other, _ = _slave(fmu_path, tmp_path / "other")
    for s in (slave, other):
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
    foreign_state = other.getFMUState()
    short = ctypes.create_string_buffer(16)
    for state in (ctypes.cast(short, ctypes.c_void_p), foreign_state):
        with pytest.raises(FMICallException):
            slave.setFMUState(state)
    own = slave.getFMUState()
    slave.doStep(0.0, 1.0)
    slave.setFMUState(own)  # a state of its own is taken
    slave.doStep(0.0, 1.0)
    assert slave.getReal([vr["theta[0]"]])[0] > 0.0
    slave.freeFMUState(own)
    other.freeFMUState(foreign_state)
    for s in (slave, other):
        s.terminate()
        s.freeInstance()


def test_one_do_step_has_bounded_work(fmu_path, tmp_path):
    """doStep(0, 1e9) returns within seconds with a non-OK status and the time it reached, and the
    instance goes on from there."""
    import time

    from fmpy.fmi2 import fmi2LastSuccessfulTime

    slave, _ = _slave(fmu_path, tmp_path)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    t0 = time.perf_counter()
    with pytest.raises(FMICallException):
        slave.doStep(0.0, 1e9)
    assert time.perf_counter() - t0 < 60.0
    reached = slave.getRealStatus(fmi2LastSuccessfulTime)
    assert 0.0 < reached < 1e9
    slave.doStep(reached, 0.01)
    slave.terminate()
    slave.freeInstance()


def _every_real(md) -> list[int]:
    return [v.valueReference for v in md.modelVariables if v.type == "Real"]


def test_every_real_variable_is_readable_wherever_fmi_allows_it_in_co_simulation(fmu_path, tmp_path):
    """A master that reads every declared Real after fmi2EnterInitializationMode, after
    fmi2ExitInitializationMode and after each fmi2DoStep: every call succeeds, with finite values; a
    derivative read in Co-Simulation is the right-hand side at the communication point (so it
    equals Model Exchange's at the same state)."""
    md = fmpy.read_model_description(str(fmu_path))
    slave, vr = _slave(fmu_path, tmp_path)
    refs = _every_real(md)
    der = [vr[f"der({a})"] for a in ANGLES]
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    at_init = slave.getReal(refs)
    slave.exitInitializationMode()
    after_init = slave.getReal(refs)
    assert all(map(math.isfinite, at_init)) and all(map(math.isfinite, after_init))
    assert at_init == after_init  # the start values did not change in between
    t = 0.0
    for _ in range(6):
        slave.doStep(t, 2.0)
        t += 2.0
        values = slave.getReal(refs)
        assert all(map(math.isfinite, values))
    # the hinge rates' derivatives at t are the model's: checked against Model Exchange at that state
    state = slave.getReal([vr[s] for s in _state_names(md)])
    co_sim = slave.getReal(der)
    slave.terminate()
    slave.freeInstance()
    assert co_sim == _model_exchange_derivatives(fmu_path, tmp_path, md, state, t, der)


def _state_names(md) -> list[str]:
    """The continuous states in their order: the variables the derivatives are of ('der(x)' -> x)."""
    return [d.variable.name[4:-1] for d in md.derivatives]


def _model_exchange_derivatives(fmu_path, tmp_path, md, state, t, der) -> list[float]:
    from fmpy.fmi2 import FMU2Model

    unzipped = fmpy.extract(str(fmu_path), str(tmp_path / "me_check"))
    model = FMU2Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.modelExchange.modelIdentifier,
                      instanceName="me")
    n_x = md.numberOfContinuousStates
    model.instantiate()
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.exitInitializationMode()
    model.enterContinuousTimeMode()
    model.setTime(t)
    model.setContinuousStates((ctypes.c_double * n_x)(*state), n_x)
    out = model.getReal(der)
    model.terminate()
    model.freeInstance()
    return out


def test_every_real_variable_is_readable_wherever_fmi_allows_it_in_model_exchange(fmu_path, tmp_path):
    """Model Exchange: every declared Real read after fmi2EnterInitializationMode, in Event Mode
    and in Continuous-Time Mode after new states, all finite."""
    from fmpy.fmi2 import FMU2Model

    md = fmpy.read_model_description(str(fmu_path))
    unzipped = fmpy.extract(str(fmu_path), str(tmp_path / "me"))
    model = FMU2Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.modelExchange.modelIdentifier,
                      instanceName="me")
    refs = _every_real(md)
    n_x = md.numberOfContinuousStates
    model.instantiate()
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    assert all(map(math.isfinite, model.getReal(refs)))
    model.exitInitializationMode()
    assert all(map(math.isfinite, model.getReal(refs)))
    model.enterContinuousTimeMode()
    x = (ctypes.c_double * n_x)()
    model.getContinuousStates(x, n_x)
    x[len(x) - 1] += 1e-3  # any new state: the variables follow it
    model.setTime(0.5)
    model.setContinuousStates(x, n_x)
    assert all(map(math.isfinite, model.getReal(refs)))
    model.terminate()
    model.freeInstance()


@pytest.mark.parametrize("mode, law, scenario", [(2, "fuzzy", "friction_fuzzy"), (1, "pd", "friction_pd")])
def test_the_fmu_closes_the_loop_with_the_law_control_mode_selects(fmu_path, mode, law, scenario):
    """control_mode selects a law of the control-law table: the FMU in Co-Simulation then equals
    solardeploy's closed-loop scenario (latch times within 1e-6 s, final attitude within 1e-6 deg);
    with none (the default) the attitude is the uncontrolled run's."""
    md = fmpy.read_model_description(str(fmu_path))
    assert next(v for v in md.modelVariables if v.name == "control_mode").start == "0"
    cfg = load_config()
    tr = run_scenario(cfg, SCENARIOS[scenario])
    outputs = [f"latch_time[{k}]" for k in range(4)] + [f"e[{i}]" for i in range(3)]
    res = fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", stop_time=40.0, output_interval=0.5,
                            start_values={"control_mode": mode}, output=outputs)
    latch = np.array([res[f"latch_time[{k}]"][-1] for k in range(4)])
    assert np.max(np.abs(latch - tr.latch_time)) < 1e-6
    final = np.degrees([res[f"e[{i}]"][-1] for i in range(3)])
    assert np.max(np.abs(final - np.degrees(tr["e"][-1]))) < 1e-6
    assert np.max(np.abs(np.degrees(tr["e"][-1]))) > 1e-4  # the law left a visible error to compare
    free = fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", stop_time=40.0, output_interval=0.5,
                             output=["e[0]"])
    assert abs(free["e[0]"][-1] - tr["e"][-1, 0]) > 1e-6  # none: not the closed loop


def test_a_control_mode_outside_the_table_is_refused_by_name(fmu_path, tmp_path, capfd):
    slave, _ = _slave(fmu_path, tmp_path)
    slave.instantiate(loggingOn=True)
    with pytest.raises(FMICallException):
        slave.setInteger([1], [7])
    assert "control_mode = 7: allowed 0 (none), 1 (pd), 2 (fuzzy), 3 (fuzzy_smooth)" in capfd.readouterr().out
    slave.freeInstance()


@pytest.fixture(scope="module")
def exchange_and_co_simulation(fmu_path):
    """FMPy's Model Exchange (its CVode with event handling) and Co-Simulation, both at rtol 1e-8,
    20 s with a 1 ms output grid (Model Exchange: its step ends), with their event rows."""
    outputs = ([f"latch_time[{k}]" for k in range(4)] + [f"latch_engaged[{k}]" for k in range(4)] + ANGLES
               + [f"radial_load[{k}]" for k in range(4)] + [f"radial_load_peak[{k}]" for k in range(4)]
               + ["friction_work", "latch_work"] + [f"latch_impulse[{k}]" for k in range(4)])
    me = fmpy.simulate_fmu(str(fmu_path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8,
                           stop_time=20.0, output_interval=1e-3, output=outputs)
    cs = fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", relative_tolerance=1e-8, stop_time=20.0,
                           output_interval=1e-3, output=outputs)
    return me, cs


def test_model_exchange_gives_the_latch_times_works_and_held_peaks_of_co_simulation(exchange_and_co_simulation):
    """Model Exchange under FMPy's CVode (rtol 1e-8; FMPy's absolute tolerance is rtol times the
    FMU's nominals) against Co-Simulation (the core's DOPRI5 at rtol 1e-8, itself 1e-8 s from
    rtol 1e-12): every pawl engages and holds; the latch times agree to 1e-5 s (measured 2.6-5.3 us:
    CVode's global error over the 11 s of deployment, a few microradians of theta, not the event
    location, which the next test checks); the friction and latch works and the latch impulses,
    integrated by CVode as continuous states, to 1e-5 relative (measured 4e-7 for the works); the
    held peaks, sampled at CVode's step ends (the 1 ms grid and the events), within 1 % of
    Co-Simulation's loads on the same grid
    (measured 0.65 %) and never above Co-Simulation's refined peaks."""
    me, cs = exchange_and_co_simulation
    me_latch = np.array([me[f"latch_time[{k}]"][-1] for k in range(4)])
    cs_latch = np.array([cs[f"latch_time[{k}]"][-1] for k in range(4)])
    assert np.all(cs_latch > 10.0) and np.max(np.abs(me_latch - cs_latch)) < 1e-5, (me_latch, cs_latch)
    assert all(me[f"latch_engaged[{k}]"][-1] == 1.0 for k in range(4))
    for work in ("friction_work", "latch_work", *(f"latch_impulse[{k}]" for k in range(4))):
        assert abs(cs[work][-1]) > 1e-2
        assert abs(me[work][-1] / cs[work][-1] - 1.0) < 1e-5, (work, me[work][-1], cs[work][-1])
    held = np.array([me[f"radial_load_peak[{k}]"][-1] for k in range(4)])
    sampled = np.array([cs[f"radial_load[{k}]"].max() for k in range(4)])
    refined = np.array([cs[f"radial_load_peak[{k}]"].max() for k in range(4)])
    assert np.all(np.abs(held / sampled - 1.0) < 1e-2), (held, sampled)
    assert np.all(held <= refined * (1.0 + 1e-3)), (held, refined)
    assert np.all(np.diff(me["radial_load_peak[0]"]) >= 0.0)  # held since the start: it never falls


def test_model_exchange_engages_each_pawl_where_its_hinge_crosses_x2(exchange_and_co_simulation, fmu_path):
    """The event indicators locate each engagement on CVode's own trajectory: at the event row
    where latch_engaged[k] turns 1, theta_k is x2 to 1e-9 rad (CVode's root finding), and
    latch_time[k] is that row's time."""
    me, _ = exchange_and_co_simulation
    md = fmpy.read_model_description(str(fmu_path))
    start = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter" and v.start}
    for k in range(4):
        x2 = start[f"hinges.deployed_angle[{k}]"] + start["latch.x2_offset"]
        row = int(np.argmax(me[f"latch_engaged[{k}]"] == 1.0))
        assert row > 0 and me[f"latch_engaged[{k}]"][row - 1] == 0.0
        assert abs(me[f"theta[{k}]"][row] - x2) < 1e-9, (k, me[f"theta[{k}]"][row] - x2)
        assert me[f"latch_time[{k}]"][row] == me["time"][row]


def test_a_model_exchange_state_restored_gives_the_same_continuation_bit_for_bit(fmu_path, tmp_path):
    """A small Model Exchange importer (RK4, 20 us steps, an event at each indicator sign change)
    from Co-Simulation's state at 11.0 s through hinge 1's engagement at 11.075 s and its impact:
    fmi2GetFMUstate before, the run, fmi2SetFMUstate and the same run again give bit-identical
    states, outputs and latch states; the restored instance starts unlatched again."""
    from fmpy.fmi2 import FMU2Model

    md = fmpy.read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    n_x, n_z = md.numberOfContinuousStates, md.numberOfEventIndicators
    states = _state_names(md)
    cs = fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", relative_tolerance=1e-10, stop_time=11.0,
                           output_interval=0.5, output=states)
    x_start = [float(cs[name][-1]) for name in states]
    unzipped = fmpy.extract(str(fmu_path), str(tmp_path / "me_state"))
    model = FMU2Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.modelExchange.modelIdentifier,
                      instanceName="me")
    model.instantiate()
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.exitInitializationMode()
    model.newDiscreteStates()
    model.enterContinuousTimeMode()
    x = (ctypes.c_double * n_x)(*x_start)
    model.setTime(11.0)
    model.setContinuousStates(x, n_x)
    watched = [vr[f"latch_engaged[{k}]"] for k in range(4)] + [vr["radial_load_peak[0]"], vr["friction_work"]]

    def rates(t, y):
        model.setTime(t)
        model.setContinuousStates((ctypes.c_double * n_x)(*y), n_x)
        dx = (ctypes.c_double * n_x)()
        model.getDerivatives(dx, n_x)
        return np.array(dx[:])

    def indicators():
        z = (ctypes.c_double * n_z)()
        model.getEventIndicators(z, n_z)
        return np.array(z[:])

    def run() -> tuple[list[float], int]:
        t, y, h, events = 11.0, np.array(x_start), 2e-5, 0
        z = indicators()
        for _ in range(5000):  # to 11.1 s
            k1 = rates(t, y)
            k2 = rates(t + h / 2, y + h / 2 * k1)
            k3 = rates(t + h / 2, y + h / 2 * k2)
            k4 = rates(t + h, y + h * k3)
            t, y = t + h, y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            model.setTime(t)
            model.setContinuousStates((ctypes.c_double * n_x)(*y), n_x)
            model.completedIntegratorStep()
            z_new = indicators()
            if np.any(np.sign(z_new) != np.sign(z)):
                model.enterEventMode()
                model.newDiscreteStates()
                model.enterContinuousTimeMode()
                z_new, events = indicators(), events + 1
            z = z_new
        return list(y) + model.getReal(watched), events

    saved = model.getFMUState()
    first, events = run()
    model.setFMUState(saved)
    assert model.getReal(watched[:4]) == [0.0, 0.0, 0.0, 0.0]
    second, _ = run()
    model.freeFMUState(saved)
    model.terminate()
    model.freeInstance()
    assert first == second
    assert first[n_x + 1] == 1.0 and events >= 2  # hinge 1 engaged and hit its over-travel stop


def test_co_simulation_steps_the_frame_method_as_simulate_does(fmu_path):
    """integration_method = 4 (frame) and fixed_step = 1 ms: FMPy's Co-Simulation at 10 ms
    communication steps gives simulate --method frame --step 0.001's latch times (the same core and
    frames: to 1e-9 s); an unknown method is refused by name."""
    md = fmpy.read_model_description(str(fmu_path))
    methods = next(v for v in md.modelVariables if v.name == "integration_method")
    assert "4 (frame)" in methods.description and "3 (rk4)" in methods.description
    outputs = [f"latch_time[{k}]" for k in range(4)]
    cs = fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", stop_time=15.0, output_interval=0.01,
                           start_values={"integration_method": 4, "fixed_step": 1e-3}, output=outputs)
    tr = run_scenario(load_config(), SCENARIOS["friction"],
                      IntegratorOptions(method="frame", step=1e-3, output_step=0.01))
    fmu_latch = np.array([cs[name][-1] for name in outputs])
    assert np.max(np.abs(fmu_latch - tr.latch_time)) < 1e-9, (fmu_latch, tr.latch_time)
    with pytest.raises(FMICallException):
        fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", stop_time=1.0,
                          start_values={"integration_method": 9})


def test_co_simulation_takes_the_error_control_simulate_takes(fmu_path):
    """error_control = 1 (positions) reaches the core: FMPy's Co-Simulation latches at other times
    than with the full norm (measured: 0.8 ms apart at hinge 0), each near simulate's with the same
    norm (the two paths' adaptive steps are not the same: measured 2.5e-7 s apart with the full norm,
    0.8 ms with positions, which controls the rates' error less); an unknown error control is
    refused by name."""
    md = fmpy.read_model_description(str(fmu_path))
    control = next(v for v in md.modelVariables if v.name == "error_control")
    assert "1 (positions)" in control.description and "0 (all)" in control.description
    outputs = [f"latch_time[{k}]" for k in range(4)]
    latch, gap = {}, {}
    for number, name in ((0, "all"), (1, "positions")):
        cs = fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", stop_time=15.0, output_interval=0.01,
                               start_values={"error_control": number}, output=outputs)
        tr = run_scenario(load_config(), SCENARIOS["friction"], IntegratorOptions(error_control=name))
        latch[name] = np.array([cs[o][-1] for o in outputs])
        gap[name] = np.max(np.abs(latch[name] - tr.latch_time))
    assert gap["all"] < 1e-6 and gap["positions"] < 2e-3, gap
    assert np.max(np.abs(latch["all"] - latch["positions"])) > 1e-5  # another norm, other steps
    with pytest.raises(FMICallException):
        fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", stop_time=1.0,
                          start_values={"error_control": 2})


@pytest.mark.parametrize("method", [3, 4], ids=["rk4", "frame"])
def test_the_fixed_methods_keep_the_do_step_budget(fmu_path, tmp_path, method):
    """integration_method rk4 or frame at fixed_step = 1e-4 s with dostep_max_steps = 1000:
    doStep(0, 1 s) stops at the budget (fmi2Discard) at t = 0.1 s, and the next doStep goes on
    from there; a fixed_step of 1e-300 s is refused at initialization, naming the option."""
    from fmpy.fmi2 import fmi2LastSuccessfulTime

    md = fmpy.read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave, _ = _slave(fmu_path, tmp_path)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.setInteger([vr["integration_method"], vr["dostep_max_steps"]], [method, 1000])
    slave.setReal([vr["fixed_step"]], [1e-4])
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    with pytest.raises(FMICallException):
        slave.doStep(0.0, 1.0)
    reached = slave.getRealStatus(fmi2LastSuccessfulTime)
    assert abs(reached - 0.1) < 1e-9
    with pytest.raises(FMICallException):
        slave.doStep(reached, 1.0 - reached)
    assert abs(slave.getRealStatus(fmi2LastSuccessfulTime) - 0.2) < 1e-9
    slave.terminate()
    slave.freeInstance()
    tiny, _ = _slave(fmu_path, tmp_path / "tiny")
    tiny.instantiate()
    tiny.setupExperiment(startTime=0.0)
    tiny.setInteger([vr["integration_method"]], [method])
    tiny.setReal([vr["fixed_step"]], [1e-300])
    with pytest.raises(FMICallException):
        tiny.enterInitializationMode()
        tiny.exitInitializationMode()
    tiny.freeInstance()
