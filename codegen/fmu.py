"""FMI 2.0 FMUs of a generated model: modelDescription.xml, ``fmu_model.h``, a CMake project, the archive.

The FMU wraps the model's simulation core (the generated tree's ``<model>_sim.h`` and its C, the
same files solardeploy simulate compiles) with the generic FMI layer of ``codegen/fmi/fmu_runtime.c``:
Co-Simulation steps are the core's adaptive advance, Model Exchange evaluates the core's
right-hand side. Everything model-specific (sizes, value references, start state, default p) is
written here from one table, :class:`FmuLayout`, into both the XML and the C header, so the two
cannot disagree. One archive holds Model Exchange and Co-Simulation (:func:`write_fmu_archive`);
the binary is compiled by the caller (the CLI), from these sources.

Variables (structured naming): the states by their manifest names (``theta[0]``, ``quat_w``, ...),
``theta[k]`` and ``theta_dot[k]`` also outputs; their derivatives ``der(...)`` (Model Exchange);
inputs ``tau_c[0..2]`` (N m, bus axes, added to the torque of the core's control mode, none; a model
of a clamped bus, ``bus.fixed``, has no bus states and no such inputs);
outputs: the core's output slots (the results table, modeling/results.py TIME_SERIES; the hinge wrenches left
out) under the trajectory CSV's names (``e[i]``, ``tau_friction[k]``, ``radial_load[k]``,
``radial_load_peak[k]`` (the largest since the previous communication point; in Model Exchange since
the start, at the importer's completed steps and events), energies, momenta, ``friction_residual``);
the quadratures (the works, the control integrals) by name, continuous states and outputs, so that
a Model Exchange importer integrates them; every entry of p as a tunable parameter under
its manifest name, with its unit and default; the Integer parameters ``dostep_max_steps`` and
``control_mode`` (the law the FMU closes the loop with: 0 none, the ``tau_c`` inputs alone, or a
law of the control-law table, sampled as the Real parameter ``control.sample_time`` says).
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

from solardeploy.codegen.core_api import CORE_API
from solardeploy.codegen.library_files import CORE_TEMPLATES
from solardeploy.codegen.sim_tables import EVENT_INDICATORS_PER_HINGE, entry_outputs, output_offsets
from solardeploy.codegen.templates import render
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.modeling.name_tables import ERROR_CONTROLS, INTEGRATOR_METHODS, error_control_list, method_list
from solardeploy.modeling.results import PANEL_SERIES, QUADRATURES, quadrature_columns

#: the flexible panels' output slots (named by panel hinge and section)
PANEL_SERIES_NAMES = frozenset(s.name for s in PANEL_SERIES)

#: the generic FMI layer and the FMI 2.0 headers, shipped in every source FMU
FMI_SOURCES = ("fmu_runtime.c", "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
#: the accepted steps one fmi2DoStep takes at most by default (a few seconds at 10-20 us a step; the
#: Integer parameter dostep_max_steps changes it): past it the call returns fmi2Discard at the time
#: it reached instead of running for hours
DOSTEP_MAX_STEPS = 200_000
#: the core's output slots an FMU leaves out: the hinge wrenches (6 n_h components; the loads carry
#: them) and the bus torque (the FMU's control mode is none: it is the input tau_c)
LEFT_OUT = ("wrench", "tau_c")
#: what a held peak is under each interface (its variables' descriptions)
HELD_PEAK_DOC = ("; Co-Simulation: since the previous communication point, every step of the core and the "
                 "refined peak between; Model Exchange: since the start, at the importer's completed "
                 "integrator steps and events (sampled there, not refined between)")
#: the relative tolerance of the DefaultExperiment (solardeploy simulate's default)
DEFAULT_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Output:
    name: str
    unit: str
    doc: str


@dataclass(frozen=True)
class FmuState:
    """A continuous state of the FMU: the model's state, then the quadratures (integrated by the
    importer in Model Exchange, so that the works are its integrals)."""

    name: str
    unit: str
    doc: str
    nominal: float
    quadrature: bool


@dataclass(frozen=True)
class FmuLayout:
    """Value references of one model's FMU, in the order the C layer stores them."""

    entry: Mapping[str, Any]

    @cached_property
    def spec(self) -> ModelSpec:
        """The model (the entry's ``structure``)."""
        return ModelSpec.from_entry(self.entry)

    def states(self) -> list[FmuState]:
        """The model's states (manifest order), then the quadratures (QUADRATURES order)."""
        model = [FmuState(s["name"], s["unit"], state_description(s["name"], self),
                          float(s.get("nominal", 1.0)), False) for s in self.entry["state"]]
        n_h = self.spec.n_hinges
        return model + [FmuState(name, q.unit, f"{q.doc} (a state: Model Exchange's importer integrates it)",
                                 1.0, True) for q in QUADRATURES for name in q.columns(n_h)]

    @property
    def n_quadratures(self) -> int:
        """The quadratures' entries (a per-hinge one counts once per hinge)."""
        return len(quadrature_columns(self.spec.n_hinges))

    @property
    def n_x(self) -> int:
        """The FMU's continuous states: the model's and the quadratures."""
        return len(self.entry["state"]) + self.n_quadratures

    @property
    def n_model_x(self) -> int:
        return len(self.entry["state"])

    @property
    def n_h(self) -> int:
        return self.spec.n_hinges

    @property
    def n_p(self) -> int:
        return len(self.entry["parameters"])

    def hinge(self, k: int) -> str:
        """'hinge 4 (wing 2 bus-yoke)': hinge k named by the bodies it joins (its wing with two)."""
        return self.spec.structure.label(k)

    def outputs(self) -> list[Output]:
        """The FMU's outputs: the core's output slots in its order, LEFT_OUT left out."""
        return [o for o, _ in self._outputs()]

    def output_index(self) -> list[int]:
        """For each FMU output, its index in the core's output vector."""
        return [i for _, i in self._outputs()]

    def _outputs(self) -> list[tuple[Output, int]]:
        n = self.n_h
        slots = entry_outputs(self.entry)
        offsets = output_offsets(n, slots)
        out: list[tuple[Output, int]] = []
        for slot in slots:
            if slot.name in LEFT_OUT:
                continue
            at = offsets[slot.name][0]
            size = slot.size(n)
            if slot.name == "quadratures":
                continue  # continuous states of the FMU (and outputs)
            if slot.count == "hinges":
                doc = HELD_PEAK_DOC if slot.name.endswith("_peak") else ""
                out += [(Output(f"{slot.name}[{k}]", slot.unit, f"{slot.doc}, {self.hinge(k)}{doc}"), at + k)
                        for k in range(n)]
            elif slot.name in PANEL_SERIES_NAMES:  # flexible panels: [k, s] (panel of hinge k, section s), [k]
                structure = self.spec.structure
                names = (structure.panel_section_names(slot.name) if size > structure.n_panels
                         else [f"{slot.name}[{k}]" for k in structure.panel_hinges])
                out += [(Output(n, slot.unit, slot.doc), at + i) for i, n in enumerate(names)]
            elif size == 1:
                out.append((Output(slot.name, slot.unit, slot.doc), at))
            else:
                out += [(Output(f"{slot.name}[{i}]", slot.unit, slot.doc), at + i) for i in range(size)]
        return out

    @property
    def vr_x(self) -> int:
        return 0

    @property
    def vr_dx(self) -> int:
        return self.n_x

    @property
    def vr_tau(self) -> int:
        return 2 * self.n_x

    @property
    def vr_out(self) -> int:
        return self.vr_tau + 3

    @property
    def vr_p(self) -> int:
        return self.vr_out + len(self.outputs())

    @property
    def vr_sample_time(self) -> int:
        """The Real parameter control.sample_time, after p."""
        return self.vr_p + self.n_p

    def control_modes(self) -> list[dict[str, Any]]:
        """The modes the Integer parameter control_mode takes: the model's (name, number, doc)."""
        return [{"name": n, **m} for n, m in sorted(self.entry["control_modes"].items(),
                                                     key=lambda kv: kv[1]["number"])]

    def control_mode_names(self) -> str:
        """'0 (none), 1 (pd), ...'."""
        return ", ".join(f"{m['number']} ({m['name']})" for m in self.control_modes())

    def state_is_output(self, state: FmuState) -> bool:
        return state.quadrature or state.name.startswith(("theta[", "theta_dot["))


def state_description(name: str, lay: FmuLayout) -> str:
    """'state: angle of hinge 0 (bus-yoke)' for a hinge's state, 'state' otherwise."""
    for base, what in (("theta[", "angle"), ("theta_dot[", "rate")):
        if name.startswith(base) and name.endswith("]") and name[len(base):-1].isdigit():
            k = int(name[len(base):-1])
            return f"state: {what} of {lay.hinge(k)} (hinges numbered from 0)"
    return "state"


def fmu_guid(entry: Mapping[str, Any], start: list[float], p_start: list[float],
             sample_time: float = 0.0) -> str:
    """A GUID (8-4-4-4-12 hex) from the model's structure, parameter values, start state and (when
    not 0) the control law's default sample time."""
    record = json.dumps([entry["identity"], p_start, start, *([sample_time] if sample_time else [])],
                        sort_keys=True)
    digest = hashlib.sha256(record.encode()).hexdigest()
    return "{" + "-".join((digest[:8], digest[8:12], digest[12:16], digest[16:20], digest[20:32])) + "}"


def model_header(name: str, entry: Mapping[str, Any], start: list[float], p_start: list[float],
                 guid: str, sample_time: float = 0.0) -> str:
    """``fmu_model.h``: what fmu_runtime.c needs of the model (its simulation core's names)."""
    lay = FmuLayout(entry)
    sim = f"{name}_sim"
    up = name.upper()
    return render(
        "fmu_model.h", name=name, sim=sim, up=up, guid=guid, structure_hash=entry["identity"]["structure_hash"],
        lay=lay, n_out=len(lay.outputs()), x_start=list(start) + [0.0] * lay.n_quadratures,
        nominals=[st.nominal for st in lay.states()], p_start=p_start, dostep_max_steps=DOSTEP_MAX_STEPS,
        sample_time=sample_time, control_modes=[m["number"] for m in lay.control_modes()],
        control_mode_names=lay.control_mode_names(), n_methods=len(INTEGRATOR_METHODS),
        method_names=method_list(), method_default=INTEGRATOR_METHODS["auto"].number,
        n_error_controls=len(ERROR_CONTROLS), error_control_names=error_control_list(),
        output_index=lay.output_index(),
        load_blocks=("RADIAL_LOAD", "AXIAL_LOAD", "BENDING_MOMENT", "RADIAL_LOAD_PEAK", "AXIAL_LOAD_PEAK",
                     "BENDING_MOMENT_PEAK"),
        calls=[c.name for c in CORE_API if c.fmu])  # the calls fmu_runtime.c makes


#: the instruction sets the FMU binary's forward_dynamics is compiled for besides the baseline x86-64
#: (GCC function multi-versioning: the loader picks the best the CPU has; the rest of the binary stays
#: baseline; what it gains: docs/measured.md "The FMU's kernel")
FMU_CLONE_TARGETS = ("arch=x86-64-v3", "default")


def fmu_clone_declarations(model_name: str) -> str:
    """A header forced into the FMU binary's compile (never shipped in its sources): forward_dynamics
    (the function every right-hand side calls) declared with ``target_clones`` over
    :data:`FMU_CLONE_TARGETS` and ``flatten``, so that each clone holds the kernel inlined into it."""
    return render("fmu_clones.h", name=model_name, targets=FMU_CLONE_TARGETS)


@dataclass(frozen=True)
class Variable:
    """A Real ScalarVariable of modelDescription.xml."""

    name: str
    vr: int
    causality: str
    variability: str
    unit: str
    doc: str
    initial: str | None = None
    start: str | None = None  #: repr of the start value
    derivative: int | None = None  #: 1-based index of the state it is the derivative of
    nominal: str | None = None  #: repr of the nominal value (a continuous state's)


def model_description(name: str, entry: Mapping[str, Any], start: list[float], p_start: list[float],
                      guid: str, generator: str, sources: list[str], sample_time: float = 0.0) -> str:
    """modelDescription.xml (FMI 2.0, Model Exchange and Co-Simulation): the variables and the model
    structure from :class:`FmuLayout`, rendered by ``templates/modelDescription.xml.j2``."""
    lay = FmuLayout(entry)
    variables: list[Variable] = []
    index_of: dict[int, int] = {}  # value reference -> 1-based index in ModelVariables

    def add(v: Variable) -> None:
        variables.append(v)
        index_of[v.vr] = len(variables)

    states = lay.states()
    for i, st in enumerate(states):
        causality = "output" if lay.state_is_output(st) else "local"
        add(Variable(st.name, lay.vr_x + i, causality, "continuous", st.unit, st.doc,
                     "calculated" if st.quadrature else "exact",
                     None if st.quadrature else repr(float(start[i])), nominal=repr(st.nominal)))
    for i, st in enumerate(states):
        unit = f"{st.unit}/s" if st.unit != "1" else "1/s"
        add(Variable(f"der({st.name})", lay.vr_dx + i, "local", "continuous", unit,
                     f"time derivative of {st.name}", "calculated", derivative=index_of[lay.vr_x + i]))
    for i in range(0 if lay.spec.fixed_base else 3):  # a clamped bus takes no torque: no inputs
        add(Variable(f"tau_c[{i}]", lay.vr_tau + i, "input", "continuous", "N*m",
                     "control torque on the bus, bus axes", start=repr(0.0)))
    for j, o in enumerate(lay.outputs()):
        add(Variable(o.name, lay.vr_out + j, "output", "continuous", o.unit, o.doc, "calculated"))
    for j, q in enumerate(entry["parameters"]):
        add(Variable(q["name"], lay.vr_p + j, "parameter", "tunable", q["unit"], "model parameter", "exact",
                     repr(float(p_start[j]))))
    units = sorted({u for u in ([st.unit for st in states] + [q["unit"] for q in entry["parameters"]]
                               + [o.unit for o in lay.outputs()] + ["N*m", "1/s"]
                               + [f"{st.unit}/s" for st in states if st.unit != "1"])})
    outputs = [index_of[lay.vr_x + i] for i, st in enumerate(states) if lay.state_is_output(st)]
    outputs += [index_of[lay.vr_out + j] for j in range(len(lay.outputs()))]
    derivatives = [index_of[lay.vr_dx + i] for i in range(lay.n_x)]
    calculated_states = [index_of[lay.vr_x + i] for i, st in enumerate(states) if st.quadrature]
    unknowns = sorted(set([index_of[lay.vr_out + j] for j in range(len(lay.outputs()))] + derivatives
                          + calculated_states))
    description = (f"solardeploy {name}: spacecraft bus with {lay.spec.structure.description}, "
                   f"{lay.spec.friction_law} hinge friction")
    return render("modelDescription.xml", name=name, guid=guid, generator=generator, description=description,
                  sources=[f for f in sources if f.endswith(".c")], units=units,
                  tolerance=repr(DEFAULT_TOLERANCE), variables=variables, dostep_max_steps=DOSTEP_MAX_STEPS,
                  outputs=outputs, derivatives=derivatives, unknowns=unknowns,
                  control_modes=lay.control_mode_names(), vr_sample_time=lay.vr_sample_time,
                  methods=method_list(), method_default=INTEGRATOR_METHODS["auto"].number,
                  error_controls=error_control_list(), sample_time=repr(float(sample_time)),
                  event_indicators=EVENT_INDICATORS_PER_HINGE * lay.n_h)


def cmake_project(name: str, c_files: list[str]) -> str:
    """sources/CMakeLists.txt: rebuilds the FMU's binary from its sources (the model's C files
    ``c_files`` and fmu_runtime.c) elsewhere."""
    sources = " ".join(c_files)
    return f"""cmake_minimum_required(VERSION 3.14)
project({name}_fmu C)
# Builds binaries/<platform>/{name}.<so|dll|dylib> of the FMU from sources/ (FMI 2.0).
add_library({name} SHARED fmu_runtime.c {sources})
set_target_properties({name} PROPERTIES PREFIX "" C_STANDARD 99 C_STANDARD_REQUIRED ON
                      C_VISIBILITY_PRESET default)
target_include_directories({name} PRIVATE ${{CMAKE_CURRENT_SOURCE_DIR}})
if(UNIX)
  target_link_libraries({name} PRIVATE m)
endif()
"""


def fmi_source(file: str) -> bytes:
    """One of FMI_SOURCES, as shipped with solardeploy."""
    return resources.files("solardeploy.codegen").joinpath("fmi", file).read_bytes()


def fmu_sources(name: str, tree: Path, entry: Mapping[str, Any], start: list[float], p_start: list[float],
                generator: str, sample_time: float = 0.0) -> tuple[dict[str, bytes], str]:
    """(``sources/...`` and ``modelDescription.xml`` of the archive, the GUID). ``start`` is the
    start state, ``p_start`` the parameter values (the configuration's), ``sample_time`` the
    start of control.sample_time (the configuration's). The model's files are the tree's (its
    library C and headers, the simulation core)."""
    guid = fmu_guid(entry, start, p_start, sample_time)
    files = {f"sources/{f}": fmi_source(f) for f in FMI_SOURCES}
    library = [Path(rel).name for rel in entry["simulation_c_sources"]]
    model_files = [*library, f"{name}.h", f"{name}_parameters.h", f"{name}_sim.h",
                   "sim_tables.h", *(f for f in CORE_TEMPLATES if f.endswith(".h"))]
    for f in model_files:
        files[f"sources/{f}"] = (tree / name / f).read_bytes()
    files["sources/fmu_model.h"] = model_header(name, entry, start, p_start, guid, sample_time).encode()
    files["sources/CMakeLists.txt"] = cmake_project(name, library).encode()
    sources = ["fmu_runtime.c", *library]
    files["modelDescription.xml"] = model_description(name, entry, start, p_start, guid, generator,
                                                      sources, sample_time).encode()
    return files, guid


def fmu_c_sources(files: Mapping[str, bytes]) -> list[str]:
    """The C files of the archive's sources that make its binary (sources/... paths)."""
    return sorted(rel for rel in files if rel.startswith("sources/") and rel.endswith(".c"))


def write_fmu_archive(files: Mapping[str, bytes], out: Path) -> Path:
    """The FMU archive at ``out`` (deterministic: sorted entries, fixed dates), written under a
    temporary name and renamed into place."""
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            for rel in sorted(files):
                info = zipfile.ZipInfo(rel, date_time=(2020, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                archive.writestr(info, files[rel])
        partial.replace(out)
    finally:
        partial.unlink(missing_ok=True)
    return out
