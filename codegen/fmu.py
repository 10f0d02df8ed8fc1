"""FMI 2.0 FMU sources of a generated model: modelDescription.xml, ``fmu_model.h`` and a CMake project.

The FMU wraps the model's generated C (``<model>.c``, its headers) with the generic FMI layer of
``codegen/fmi/fmu_runtime.c``. Everything model-specific (sizes, value references, function
names and work-array sizes, start state, default p) is written here from one table,
:class:`FmuLayout`, into both the XML and the C header, so the two cannot disagree. One archive
holds Model Exchange and Co-Simulation; building the binary is the caller's (the CLI's) job.

Variables (structured naming): the states by their manifest names (``theta[0]``, ``quat_w``, ...),
``theta[k]`` and ``theta_dot[k]`` also outputs; their derivatives ``der(...)``; inputs
``tau_c[0..2]`` (N m, bus axes); outputs named as the trajectory CSV columns (``e[i]``,
``tau_friction[k]``, ``tau_latch[k]``, ``radial_load[k]``, ``axial_load[k]``,
``bending_moment[k]``, ``kinetic_energy``, ``potential_energy``, ``linear_momentum[i]``,
``angular_momentum[i]``, ``friction_residual``); every entry of p as a tunable parameter under its
manifest name, with its unit and default.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from solardeploy.modeling.hinge_names import hinge_label

#: the generic FMI layer and the FMI 2.0 headers, shipped in every source FMU
FMI_SOURCES = ("fmu_runtime.c", "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
#: the Co-Simulation integrator's settings (as solardeploy simulate's defaults)
#: FMU_DOSTEP_MAX_STEPS bounds the work of one fmi2DoStep (a few seconds at 10-20 us a step): past it the
#: call returns fmi2Discard at the time it reached instead of running for hours
CS_SETTINGS = {"FMU_RTOL": 1e-8, "FMU_ATOL": 1e-10, "FMU_H_INIT": 1e-4, "FMU_H_MAX": 0.05,
               "FMU_H_MIN": 1e-12, "FMU_MAX_STEPS": 50_000_000, "FMU_DOSTEP_MAX_STEPS": 200_000}
_RUNTIME_FUNCTIONS = ("forward_dynamics", "attitude_error", "energy", "momentum")


@dataclass(frozen=True)
class Output:
    name: str
    unit: str
    doc: str


@dataclass(frozen=True)
class FmuLayout:
    """Value references of one model's FMU, in the order the C layer stores them."""

    entry: Mapping[str, Any]

    @property
    def n_x(self) -> int:
        return len(self.entry["state"])

    @property
    def n_h(self) -> int:
        return int(self.entry["hinges"])

    @property
    def n_p(self) -> int:
        return len(self.entry["parameters"])

    def outputs(self) -> list[Output]:
        n = self.n_h
        out = [Output(f"e[{i}]", "rad", "attitude error rotation vector, bus axes") for i in range(3)]
        for base, unit, doc in (("tau_friction", "N*m", "hinge friction torque on the child"),
                                ("tau_latch", "N*m", "latch torque on the child"),
                                ("radial_load", "N", "|F_r|, hinge radial load"),
                                ("axial_load", "N", "|F_a|, hinge axial load"),
                                ("bending_moment", "N*m", "|M_b|, hinge bending moment")):
            out += [Output(f"{base}[{k}]", unit, f"{doc}, {hinge_label(k)}") for k in range(n)]
        out += [Output("kinetic_energy", "J", "kinetic energy"),
                Output("potential_energy", "J", "potential energy (drive springs, cable loops)")]
        out += [Output(f"linear_momentum[{i}]", "kg*m/s", "linear momentum, N axes") for i in range(3)]
        out += [Output(f"angular_momentum[{i}]", "kg*m^2/s", "angular momentum about the system CoM, N axes")
                for i in range(3)]
        out.append(Output("friction_residual", "1", "relative residual of the friction loop"))
        if len(out) != 12 + 5 * n:
            raise AssertionError("fmu_runtime.c stores 12 + 5 n_hinges outputs")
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

    def state_is_output(self, name: str) -> bool:
        return name.startswith(("theta[", "theta_dot["))


def state_description(name: str) -> str:
    """'state: angle of hinge 0 (bus-yoke)' for a hinge's state, 'state' otherwise."""
    for base, what in (("theta[", "angle"), ("theta_dot[", "rate")):
        if name.startswith(base) and name.endswith("]") and name[len(base):-1].isdigit():
            return f"state: {what} of {hinge_label(int(name[len(base):-1]))} (hinges numbered from 0)"
    return "state"


def fmu_guid(entry: Mapping[str, Any], start: list[float], p_start: list[float]) -> str:
    """A GUID (8-4-4-4-12 hex) from the model's structure, parameter values and start state."""
    record = json.dumps([entry["identity"], p_start, start], sort_keys=True)
    digest = hashlib.sha256(record.encode()).hexdigest()
    return "{" + "-".join((digest[:8], digest[8:12], digest[12:16], digest[16:20], digest[20:32])) + "}"


def _c_list(values: list[float]) -> str:
    return "{" + ", ".join(repr(float(v)) for v in values) + "}"


def model_header(name: str, entry: Mapping[str, Any], functions: Mapping[str, Mapping[str, int]],
                 start: list[float], p_start: list[float], guid: str) -> str:
    """``fmu_model.h``: what fmu_runtime.c needs of the model. ``functions`` holds each runtime
    function's work sizes (``sz_arg``, ``sz_res``, ``sz_iw``, ``sz_w``)."""
    lay = FmuLayout(entry)
    names = [q["name"] for q in entry["parameters"]]
    lines = [f"/* {name}: the model part of its FMU. Generated by solardeploy; do not edit. */",
             "#ifndef FMU_MODEL_H", "#define FMU_MODEL_H",
             f'#include "{name}.h"', f'#include "{name}_parameters.h"',
             f'#define FMU_GUID "{guid}"',
             f'#define FMU_STRUCTURE_HASH "{entry["identity"]["structure_hash"]}"',
             f"#define FMU_N_X {lay.n_x}", f"#define FMU_N_H {lay.n_h}",
             f"#define FMU_N_P {lay.n_p}",
             f"#define FMU_X_QUAT {entry['state_blocks']['quat']['start']}",
             f"#define FMU_P_AXES {names.index('hinges.axes[0,0]')}  /* hinges.axes[k,i] at + 3 k + i */",
             f"#define FMU_VR_X {lay.vr_x}", f"#define FMU_VR_DX {lay.vr_dx}",
             f"#define FMU_VR_TAU {lay.vr_tau}",
             f"#define FMU_VR_OUT {lay.vr_out}", f"#define FMU_VR_P {lay.vr_p}",
             f"#define FMU_X_START {_c_list(start)}", f"#define FMU_P_START {_c_list(p_start)}"]
    if [names.index(f"hinges.axes[{k},{i}]") for k in range(lay.n_h) for i in range(3)] != list(
            range(names.index("hinges.axes[0,0]"), names.index("hinges.axes[0,0]") + 3 * lay.n_h)):
        raise AssertionError("hinges.axes must be contiguous in p, hinge by hinge")
    for fn in _RUNTIME_FUNCTIONS:
        lines.append(f"#define FMU_{fn.upper()} {name}_{fn}")
    for size in ("arg", "res", "iw", "w"):
        largest = max(functions[fn][f"sz_{size}"] for fn in _RUNTIME_FUNCTIONS)
        lines.append(f"#define FMU_SZ_{size.upper()} {largest + 1}")
    lines += [f"#define {key} {value!r}" for key, value in CS_SETTINGS.items()]
    lines += ["#endif", ""]
    return "\n".join(lines)


def _real(name: str, vr: int, causality: str, variability: str, unit: str, doc: str, *,
          initial: str | None = None, start: float | None = None, derivative: int | None = None) -> str:
    attrs = [f"name={quoteattr(name)}", f'valueReference="{vr}"', f"description={quoteattr(doc)}",
             f'causality="{causality}"', f'variability="{variability}"']
    if initial:
        attrs.append(f'initial="{initial}"')
    real = [f"unit={quoteattr(unit)}"]
    if start is not None:
        real.append(f'start="{start!r}"')
    if derivative is not None:
        real.append(f'derivative="{derivative}"')
    return f"    <ScalarVariable {' '.join(attrs)}>\n      <Real {' '.join(real)}/>\n    </ScalarVariable>"


def model_description(name: str, entry: Mapping[str, Any], start: list[float], p_start: list[float],
                      guid: str, generator: str, sources: list[str]) -> str:
    """modelDescription.xml (FMI 2.0, Model Exchange and Co-Simulation)."""
    lay = FmuLayout(entry)
    variables: list[str] = []
    index_of: dict[int, int] = {}  # value reference -> 1-based index in ModelVariables

    def add(vr: int, text: str) -> None:
        variables.append(text)
        index_of[vr] = len(variables)

    for i, s in enumerate(entry["state"]):
        causality = "output" if lay.state_is_output(s["name"]) else "local"
        add(lay.vr_x + i, _real(s["name"], lay.vr_x + i, causality, "continuous", s["unit"],
                                state_description(s["name"]), initial="exact", start=float(start[i])))
    for i, s in enumerate(entry["state"]):
        unit = f"{s['unit']}/s" if s["unit"] != "1" else "1/s"
        add(lay.vr_dx + i, _real(f"der({s['name']})", lay.vr_dx + i, "local", "continuous", unit,
                                 f"time derivative of {s['name']}", initial="calculated",
                                 derivative=index_of[lay.vr_x + i]))
    for i in range(3):
        add(lay.vr_tau + i, _real(f"tau_c[{i}]", lay.vr_tau + i, "input", "continuous", "N*m",
                                  "control torque on the bus, bus axes", start=0.0))
    for j, o in enumerate(lay.outputs()):
        add(lay.vr_out + j, _real(o.name, lay.vr_out + j, "output", "continuous", o.unit, o.doc,
                                  initial="calculated"))
    for j, q in enumerate(entry["parameters"]):
        add(lay.vr_p + j, _real(q["name"], lay.vr_p + j, "parameter", "tunable", q["unit"], "model parameter",
                                initial="exact", start=float(p_start[j])))
    units = sorted({u for u in ([s["unit"] for s in entry["state"]] + [q["unit"] for q in entry["parameters"]]
                               + [o.unit for o in lay.outputs()] + ["N*m", "1/s"]
                               + [f"{s['unit']}/s" for s in entry["state"] if s["unit"] != "1"])})
    outputs = [index_of[lay.vr_x + i] for i, s in enumerate(entry["state"]) if lay.state_is_output(s["name"])]
    outputs += [index_of[lay.vr_out + j] for j in range(len(lay.outputs()))]
    derivatives = [index_of[lay.vr_dx + i] for i in range(lay.n_x)]
    unknowns = sorted(set([index_of[lay.vr_out + j] for j in range(len(lay.outputs()))] + derivatives))
    files = "".join(f'      <File name="{f}"/>\n' for f in sources if f.endswith(".c"))
    common = f'modelIdentifier="{name}" canGetAndSetFMUstate="true"'
    description = (f"solardeploy {name}: spacecraft bus + yoke + {entry['panels']}-panel solar array, "
                   f"{entry['friction_law']} hinge friction")
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{guid}"',
        f"  description={quoteattr(description)}",
        f"  generationTool={quoteattr(generator)} variableNamingConvention=\"structured\"",
        '  numberOfEventIndicators="0">',
        f"  <ModelExchange {common}>",
        f"    <SourceFiles>\n{files}    </SourceFiles>",
        "  </ModelExchange>",
        f'  <CoSimulation {common} canHandleVariableCommunicationStepSize="true">',
        f"    <SourceFiles>\n{files}    </SourceFiles>",
        "  </CoSimulation>",
        "  <UnitDefinitions>",
        *(f"    <Unit name={quoteattr(u)}/>" for u in units),
        "  </UnitDefinitions>",
        '  <DefaultExperiment startTime="0.0" stopTime="40.0" tolerance="1e-08"/>',
        "  <ModelVariables>",
        *variables,
        "  </ModelVariables>",
        "  <ModelStructure>",
        "    <Outputs>", *(f'      <Unknown index="{i}"/>' for i in outputs), "    </Outputs>",
        "    <Derivatives>", *(f'      <Unknown index="{i}"/>' for i in derivatives), "    </Derivatives>",
        "    <InitialUnknowns>", *(f'      <Unknown index="{i}"/>' for i in unknowns), "    </InitialUnknowns>",
        "  </ModelStructure>",
        "</fmiModelDescription>", ""])


def cmake_project(name: str) -> str:
    """sources/CMakeLists.txt: rebuilds the FMU's binary from its sources elsewhere."""
    return f"""cmake_minimum_required(VERSION 3.14)
project({name}_fmu C)
# Builds binaries/<platform>/{name}.<so|dll|dylib> of the FMU from sources/ (FMI 2.0).
add_library({name} SHARED fmu_runtime.c {name}.c)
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


def fmu_sources(name: str, tree: Path, entry: Mapping[str, Any], functions: Mapping[str, Mapping[str, int]],
                start: list[float], p_start: list[float], generator: str) -> tuple[dict[str, bytes], str]:
    """(``sources/...`` and ``modelDescription.xml`` of the archive, the GUID). ``start`` is the
    start state, ``p_start`` the parameter values (the configuration's)."""
    guid = fmu_guid(entry, start, p_start)
    files = {f"sources/{f}": fmi_source(f) for f in FMI_SOURCES}
    for f in (f"{name}.c", f"{name}.h", f"{name}_parameters.h"):
        files[f"sources/{f}"] = (tree / name / f).read_bytes()
    files["sources/fmu_model.h"] = model_header(name, entry, functions, start, p_start, guid).encode()
    files["sources/CMakeLists.txt"] = cmake_project(name).encode()
    sources = ["fmu_runtime.c", f"{name}.c"]
    files["modelDescription.xml"] = model_description(name, entry, start, p_start, guid, generator,
                                                      sources).encode()
    return files, guid
