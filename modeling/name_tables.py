"""Every name table of solardeploy, each defined once: control modes, scenarios, integrator
methods, bench sections, compiler flags and the files a run writes.

Codegen emits the C enums and name lists from these registries, the runtime and the command line
read their choices from them; nothing is held equal by a test alone. A new entry of any table is
one new row here (and, for a control mode, its exported function; for a scenario, its setup in
runtime/scenarios.py; for an integrator method, its C stepper). This module is light (no SymPy,
CasADi or numpy): the command line builds its help from it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar


class _Named(Protocol):
    @property
    def name(self) -> str: ...


T = TypeVar("T", bound=_Named)


class Registry(Generic[T]):
    """An ordered table of named entries; looking up a name it lacks is a ValueError that names the
    setting (``key``), the value and the allowed names."""

    def __init__(self, key: str, entries: tuple[T, ...]) -> None:
        names = [e.name for e in entries]
        if len(set(names)) != len(names):
            raise ValueError(f"{key}: a name appears twice in {names}")
        self.key = key
        self.entries = entries
        self._by_name = {e.name: e for e in entries}

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._by_name)

    def __getitem__(self, name: str) -> T:
        return self.get(name)

    def get(self, name: object, key: str | None = None) -> T:
        """The entry ``name``; ValueError naming ``key`` (default: the registry's), the value and the
        allowed names."""
        entry = self._by_name.get(name) if isinstance(name, str) else None
        if entry is None:
            raise ValueError(f"{key or self.key} = {name!r}: allowed {', '.join(self.names)}")
        return entry

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __iter__(self) -> Iterator[T]:
        return iter(self.entries)

    def __len__(self) -> int:
        return len(self.entries)


# ----------------------------------------------------------------------------- control modes
@dataclass(frozen=True)
class ControlMode:
    """An attitude control mode: its number (as the C integrator takes it) and the exported
    function it evaluates (None: no control torque)."""

    name: str
    number: int
    function: str | None
    doc: str


#: every control mode; a new controller is one new entry (and its exported function)
CONTROL_MODES: Registry[ControlMode] = Registry("control", (
    ControlMode("none", 0, None, "no control torque"),
    ControlMode("pd", 1, "pd_controller", "plain PD with the base gains"),
    ControlMode("fuzzy", 2, "controller", "fuzzy adaptive PD (exact Mamdani law)"),
    ControlMode("fuzzy_smooth", 3, "controller_smooth", "smooth fuzzy adaptive PD (for tuning)"),
))


# ----------------------------------------------------------------------------- scenarios
@dataclass(frozen=True)
class ScenarioRow:
    """A built-in scenario: its title, friction on or off, its control mode and whether the last
    wing lags (two wings only: its friction times ``scenario.lagging_friction_factor``)."""

    name: str
    title: str
    friction: bool
    control: str
    lagging_wing: bool = False

    def __post_init__(self) -> None:
        CONTROL_MODES.get(self.control, f"scenario {self.name}: control")


#: every built-in scenario, in the order the command line lists them (runtime/scenarios.py gives each
#: its setup); a user's scenario may not take one of these names
BUILT_IN_SCENARIOS: Registry[ScenarioRow] = Registry("scenario", (
    ScenarioRow("free", "(1) no friction, no control", False, "none"),
    ScenarioRow("friction", "(2) friction, no control", True, "none"),
    ScenarioRow("friction_pd", "(3) friction + PD", True, "pd"),
    ScenarioRow("friction_fuzzy", "(4) friction + fuzzy adaptive PD", True, "fuzzy"),
    ScenarioRow("friction_fuzzy_smooth", "(4s) friction + smooth fuzzy PD (the tuning variant)", True,
                "fuzzy_smooth"),
    ScenarioRow("lagging_wing", "(5) two wings, wing 2's friction scaled, no control", True, "none", True),
    ScenarioRow("lagging_wing_fuzzy", "(5f) two wings, wing 2's friction scaled, fuzzy adaptive PD", True,
                "fuzzy", True),
))
#: what ``solardeploy simulate`` runs without --scenario (with two wings also the lagging wing's)
DEFAULT_SCENARIOS = ("free", "friction", "friction_pd", "friction_fuzzy")
TWO_WING_SCENARIOS = tuple(s.name for s in BUILT_IN_SCENARIOS if s.lagging_wing)


# ----------------------------------------------------------------------------- integrator methods
@dataclass(frozen=True)
class IntegratorMethod:
    """A method of the simulation core: its number (the C enum ``<MODEL>_SIM_METHOD_<NAME>``),
    whether it takes fixed steps (``integrator.step``; the tolerances do not apply) and what it is."""

    name: str
    number: int
    fixed_step: bool
    doc: str


#: the integration methods; the C enum, the core's check of a method number, the FMU's list, the
#: runtime's check and the command line's --method choices are all made from this table
INTEGRATOR_METHODS: Registry[IntegratorMethod] = Registry("integrator.method", (
    IntegratorMethod("dopri5", 0, False, "Dormand-Prince 5(4), explicit, dense output of order 4"),
    IntegratorMethod("ros34pw2", 1, False, "Rosenbrock-W ROS34PW2 (Rang, Angermann 2005), L-stable, order 3"),
    IntegratorMethod("auto", 2, False, "DOPRI5 while not stiff, ROS34PW2 while stiff (Hairer's stiffness "
                                       "test)"),
    IntegratorMethod("rk4", 3, True, "fixed steps of options.fixed_step: classical RK4 (explicit: the step "
                                     "must suit the stiffness)"),
    IntegratorMethod("frame", 4, True, "fixed frames of options.fixed_step: one ROS34PW2 step (L-stable, "
                                       "linearly implicit), split into FRAME_SUBSTEPS substeps where a latch "
                                       "crossing or a stop contact lies in the frame"),
))
FIXED_STEP_METHODS = tuple(m.name for m in INTEGRATOR_METHODS if m.fixed_step)
#: the steps the fixed methods take, s: below 1e-9 s a deployment of seconds is 1e9 steps (no budget
#: is that large), above 1 s a frame spans a whole latch-up; the core and the runtime refuse others
FIXED_STEP_RANGE: tuple[float, float] = (1e-9, 1.0)
if [m.number for m in INTEGRATOR_METHODS] != list(range(len(INTEGRATOR_METHODS))):
    raise AssertionError("INTEGRATOR_METHODS: numbered 0, 1, ... in order (the core checks 0 <= method < n)")


# ----------------------------------------------------------------------------- error control
@dataclass(frozen=True)
class ErrorControl:
    """Which components of y = [x; quadratures] the adaptive methods' error norm averages over:
    its number in the core's ``options.error_control`` and what it is."""

    name: str
    number: int
    doc: str


#: integrator.error_control (--error-control). "positions" is what ADAMS' GSTIFF/I3 does by default
#: (its integration error is monitored on the displacements, not the velocities). It is not the
#: default, for rigid or flexible panels: measured (docs/measured.md, "Error control on the
#: positions") at M = 4, scenario (4), it takes 10.1k steps against 41.9k, but the peak hinge axial
#: loads and bending moments move by 5 % and the panel root bending moments by 0.9 % (19 % and 18 %
#: at M = 2), where the full norm stays within 1e-4 of a run at rtol 1e-9: the loads follow the
#: accelerations, which the uncontrolled rates carry
ERROR_CONTROLS: Registry[ErrorControl] = Registry("integrator.error_control", (
    ErrorControl("all", 0, "every state and the scalar quadratures (the default)"),
    ErrorControl("positions", 1, "the positions (bus position and attitude, hinge angles, flexible joints' "
                                 "rotations), the friction law's internal states and the quadratures; not "
                                 "the rates (faster, with flexible panels about 4x; the loads less accurate)"),
))


def method_list() -> str:
    """'0 (dopri5), 1 (ros34pw2), ...': the integration methods by number (the C core's and the FMU's
    error messages)."""
    return ", ".join(f"{m.number} ({m.name})" for m in INTEGRATOR_METHODS)


def error_control_list() -> str:
    """'0 (all), 1 (positions)': the error controls by number (the FMU's parameter and messages)."""
    return ", ".join(f"{e.number} ({e.name})" for e in ERROR_CONTROLS)


# ----------------------------------------------------------------------------- bench sections
@dataclass(frozen=True)
class BenchSection:
    """A section of ``solardeploy bench`` (benchmarks/bench.py runs it); ``in_default``: run by a
    bench without --section (the user section runs only when named)."""

    name: str
    doc: str
    in_default: bool = True


BENCH_SECTIONS: Registry[BenchSection] = Registry("bench --section", (
    BenchSection("derivation", "symbolic derivation time and expression size"),
    BenchSection("generation", "generate and compile, cold"),
    BenchSection("c_speed", "generated C against Pinocchio's aba and CasADi"),
    BenchSection("simulation", "the default deployment's integration"),
    BenchSection("tuning", "the adjoint tuning graph"),
    BenchSection("fmu", "building and stepping the FMU"),
    BenchSection("fixed_step", "the fixed-step methods against the adaptive one"),
    BenchSection("basilisk", "the Basilisk module"),
    BenchSection("montecarlo", "a Monte Carlo sweep"),
    BenchSection("scale", "cost against the panel count"),
    BenchSection("wings", "two wings against one"),
    BenchSection("flexible", "flexible panels against rigid ones"),
    BenchSection("user", "the README's commands as a user runs them, cold and warm: the record the README "
                         "and docs quote (benchmarks/user_timings.json)", in_default=False),
    BenchSection("fit", "solardeploy fit on the shipped ground-test example, warm, with the model runs "
                        "counted", in_default=False),
    BenchSection("rig", "the ground rig's cost in forward_dynamics against the flight model's",
                 in_default=False),
))


# ----------------------------------------------------------------------------- compiler flags
#: the C standard every generated file is written to (the packages' CMake: C_STANDARD 99)
C_STANDARD_FLAG = "-std=c99"
#: the warnings every generated C file compiles without: the packages' Makefile (WERROR=1) and CMake
#: (<MODEL>_WERROR) add them
WARNING_FLAGS: tuple[str, ...] = ("-Wall", "-Wextra", "-Werror")
#: what the runtime's compiles of generated C pass: the standard and the warnings
STRICT_FLAGS: tuple[str, ...] = (C_STANDARD_FLAG, *WARNING_FLAGS)
#: the runtime's libraries compile CasADi's C as CasADi writes it: its kernels take parameters they
#: may not use (the committed C of generated/ silences those with (void) casts instead)
RUNTIME_WARNING_FLAGS: tuple[str, ...] = (*STRICT_FLAGS, "-Wno-unused-parameter")


# ----------------------------------------------------------------------------- file names
RUN_RECORD_FILE = "run.json"  #: what a run folder holds, written last (runtime/run_folder.py)
SUMMARY_FILE = "summary.json"  #: simulate: every scenario's summary
EVENTS_FILE = "events.csv"  #: simulate: the latch and stop events
REPORT_FILE = "report.html"  #: the self-contained report
REPORT_PDF_FILE = "report.pdf"  #: the report printed (report --pdf)
CONFIG_COPY_FILE = "config.toml"  #: the configuration a run used, as it read it
RUNS_FILE = "runs.jsonl"  #: montecarlo: one record per finished run
REJECTED_RUNS_FILE = "runs.rejected.jsonl"  #: montecarlo: the lines of runs.jsonl set aside on resuming
SWEEP_FILE = "sweep.json"  #: montecarlo: the sweep's definition (what --resume continues)
RUNS_TABLE_FILE = "runs.csv"  #: montecarlo: the runs as a table
STATISTICS_FILE = "statistics.json"  #: montecarlo: the statistics and the verdict
#: the files each command writes into its --out folder (glob patterns), besides run.json
COMMAND_OUTPUTS: dict[str, tuple[str, ...]] = {
    "simulate": (SUMMARY_FILE, EVENTS_FILE, "trajectory_*.csv", "trajectory_*.npz", "*.svg", "*.png",
                 CONFIG_COPY_FILE, REPORT_FILE, REPORT_PDF_FILE),
    "montecarlo": (RUNS_FILE, REJECTED_RUNS_FILE, SWEEP_FILE, RUNS_TABLE_FILE, STATISTICS_FILE, "*.png",
                   CONFIG_COPY_FILE, REPORT_FILE, REPORT_PDF_FILE),
    "linearize": ("linear.npz", "linear.mat", "modes.json", CONFIG_COPY_FILE),
    "fit": ("fitted.toml", "fit.json", "fit_residuals.csv", "fit.png", CONFIG_COPY_FILE, REPORT_FILE),
}
MANIFEST_FILE = "manifest.json"  #: a generated tree's record of its models and files' hashes
#: the format of manifest.json that generate writes and the runtime reads (3: each model recorded once,
#: as ``structure``: modeling/model_spec.py)
MANIFEST_FORMAT = 3
