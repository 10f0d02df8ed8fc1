"""The FMU's Model Exchange at an integrator's trial states: fmi2Discard where the model equations
have no solution (the LuGre friction loop far outside the bristles' steady state), an instance that
stays usable, results that do not depend on where memory lands, and an FMU clean under
MemorySanitizer and valgrind in both interfaces for every friction law and flexible panels."""

from __future__ import annotations

import ctypes
import hashlib
import shutil
import subprocess
import sys
import zipfile
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from solardeploy.modeling.config import load_config_for
from solardeploy.pipeline import FmuRequest, build_fmu

fmpy = pytest.importorskip("fmpy", reason="fmpy (test extra) is not installed")
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Model  # noqa: E402
from fmpy.model_description import read_model_description  # noqa: E402

#: FMPy's Model Exchange with a CVode that retries a discarded evaluation (docs/other-tools.md)
DISCARD_RETRYING_RUN = '''
import hashlib, sys
import numpy as np, fmpy, fmpy.sundials
from fmpy.fmi1 import FMICallException

class DiscardRetryingCVode(fmpy.sundials.CVodeSolver):
    def f(self, t, y, ydot, user_data):
        try:
            return super().f(t, y, ydot, user_data)
        except FMICallException as error:
            return 1 if "(discard)" in str(error) else -1

fmpy.sundials.CVodeSolver = DiscardRetryingCVode
result = fmpy.simulate_fmu(sys.argv[1], fmi_type="ModelExchange")
print("completed", result["time"][-1], hashlib.sha256(np.array(result.tolist()).tobytes()).hexdigest())
'''


@pytest.fixture(scope="module")
def lugre_fmu(tmp_path_factory) -> Path:
    return build_fmu(FmuRequest(load_config_for(friction_law="lugre"),
                                tmp_path_factory.mktemp("fmu") / "array3_lugre.fmu")).path


def _model_exchange_instance(fmu: Path, folder: Path) -> FMU2Model:
    """An instance in Continuous-Time Mode at the start (FMPy's logger prints its messages)."""
    md = read_model_description(str(fmu))
    unzipped = fmpy.extract(str(fmu), unzipdir=str(folder))
    instance = FMU2Model(guid=md.guid, unzipDirectory=unzipped,
                         modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
    instance.instantiate()
    instance.setupExperiment(startTime=0.0)
    instance.enterInitializationMode()
    instance.exitInitializationMode()
    while instance.newDiscreteStates()[0]:
        pass
    instance.enterContinuousTimeMode()
    return instance


def _pointer(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _derivatives(instance: FMU2Model, x: np.ndarray) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=float)
    instance.setContinuousStates(_pointer(x), x.size)
    dx = np.zeros(x.size)
    instance.getDerivatives(_pointer(dx), x.size)
    return dx


def test_a_state_without_a_friction_fixed_point_is_discarded_and_the_instance_stays_usable(lugre_fmu, tmp_path,
                                                                                          capfd):
    """Every state scaled by 1e3 (bristle deflections 1e-3 m, 700 times mu_static / sigma0): the
    load-dependent friction loop has no fixed point there. fmi2GetDerivatives returns fmi2Discard
    (FMI 2.0, 2.1.3: an iterative solver in the model did not converge), not fmi2Error; the log
    names the friction loop and its residual; the derivatives at the start state are then exactly
    those before it."""
    instance = _model_exchange_instance(lugre_fmu, tmp_path)
    nx = read_model_description(str(lugre_fmu)).numberOfContinuousStates
    x0 = np.zeros(nx)
    instance.getContinuousStates(_pointer(x0), nx)
    before = _derivatives(instance, x0)
    with pytest.raises(FMICallException, match=r"fmi2GetDerivatives failed with status 2 \(discard\)"):
        _derivatives(instance, x0 * 1e3 + 1e-3)
    log = capfd.readouterr().out
    assert "[DISCARD] the model equations at t = 0 s: the friction loop did not converge at the given " \
           "state (relative residual" in log, log
    assert np.array_equal(_derivatives(instance, x0), before)
    instance.terminate()
    instance.freeInstance()


@pytest.mark.slow
def test_model_exchange_is_deterministic_across_processes(lugre_fmu):
    """FMPy's CVode driver at its defaults, retrying discarded evaluations, in 30 fresh processes
    (address-space randomisation on): 30 of 30 complete the 40 s, all with the same result bit for
    bit. (Stock FMPy 0.3 raises inside its CVode callback on fmi2Discard or fmi2Error, and the
    value the callback then returns is uninitialised: valgrind names cvNlsResidual; 4 of 10
    processes completed before.)"""
    results = []
    for _ in range(30):
        proc = subprocess.run([sys.executable, "-c", DISCARD_RETRYING_RUN, str(lugre_fmu)],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-3000:]
        results.append(proc.stdout.strip().splitlines()[-1])
    assert len(set(results)) == 1, results
    assert results[0].startswith("completed 40.0 "), results[0]


def _master_source() -> str:
    return resources.files("solardeploy.tests").joinpath("data", "fmu_master.c").read_text()


def _sanitizer_available(tmp_path: Path) -> bool:
    if not shutil.which("clang"):
        return False
    probe = tmp_path / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    built = subprocess.run(["clang", "-fsanitize=memory", str(probe), "-o", str(tmp_path / "probe")],
                           capture_output=True)
    return built.returncode == 0 and subprocess.run([str(tmp_path / "probe")]).returncode == 0


def _built_master(fmu: Path, folder: Path, compiler: list[str]) -> Path:
    src = folder / "src"
    with zipfile.ZipFile(fmu) as archive:
        for name in archive.namelist():
            if name.startswith("sources/"):
                archive.extract(name, src)
    (folder / "fmu_master.c").write_text(_master_source())
    exe = folder / "master"
    proc = subprocess.run([*compiler, "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{src / 'sources'}",
                           str(folder / "fmu_master.c"), *map(str, sorted((src / "sources").glob("*.c"))),
                           "-o", str(exe), "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return exe


def _run(command: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(command, capture_output=True, text=True, timeout=900)


@pytest.mark.slow
@pytest.mark.parametrize(("law", "sets"), [("stribeck", ()), ("lugre", ()), ("torque", ()),
                                           ("stribeck", ("panel.flex.joints=1",))])
def test_the_fmu_reads_no_uninitialised_memory_in_either_interface(law, sets, tmp_path):
    """The FMU's sources with a C master (tests/data/fmu_master.c: Model Exchange by an adaptive
    Runge-Kutta that honours fmi2Discard, latch events, every variable read, an FMU state restored,
    a state far outside the domain; Co-Simulation in 10 ms steps), 40 s of the default deployment:
    under MemorySanitizer (clang) no report; under valgrind memcheck (GCC -O2 build) no error; and
    both builds print the same checksum of the final states and outputs."""
    if not _sanitizer_available(tmp_path):
        pytest.skip("clang with MemorySanitizer is not installed here (apt-get install clang)")
    if not shutil.which("valgrind"):
        pytest.skip("valgrind is not installed here")
    fmu = build_fmu(FmuRequest(load_config_for(friction_law=law, sets=sets), tmp_path / "model.fmu")).path
    msan = _built_master(fmu, tmp_path / "msan", ["clang", "-O1", "-g", "-fsanitize=memory",
                                                  "-fsanitize-memory-track-origins", "-fno-omit-frame-pointer"])
    plain = _built_master(fmu, tmp_path / "gcc", ["gcc", "-O2", "-g"])
    for mode in ("me", "cs"):
        checked = _run([str(msan), mode, "40"])
        assert checked.returncode == 0 and "MemorySanitizer" not in checked.stderr, \
            (checked.stdout + checked.stderr)[-4000:]
        assert checked.stdout.strip().endswith(" 0 failures"), checked.stdout[-2000:]
        memcheck = _run(["valgrind", "--error-exitcode=3", "--track-origins=yes", "-q", str(plain), mode, "40"])
        assert memcheck.returncode == 0, (memcheck.stdout + memcheck.stderr)[-4000:]
        checksum = [line for line in checked.stdout.splitlines() if "checksum" in line]
        assert checksum and checksum == [line for line in memcheck.stdout.splitlines() if "checksum" in line]
        if mode == "me" and law == "lugre":  # the state far outside the domain: no friction fixed point
            assert int(checked.stdout.strip().splitlines()[-1].split()[0]) >= 1
        digest = hashlib.sha256(checked.stdout.encode()).hexdigest()
        assert digest == hashlib.sha256(_run([str(msan), mode, "40"]).stdout.encode()).hexdigest()
