"""The build files and the C user's README written beside each model's C (``<model>.h`` and the
manifest's ``c_sources``), and which file holds which function (:func:`function_source`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from solardeploy.codegen.templates import render
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.modeling.name_tables import C_STANDARD_FLAG, WARNING_FLAGS

C_FLAGS = "-O2"


#: the simulation core's files, the same in every tree (codegen/sim_core/)
CORE_TEMPLATES = ("sim_core.h", "sim_steppers.c", "sim_observers.c", "sim_events.c", "sim_api.c")
#: the examples generated into every tree (examples/<file>)
EXAMPLES = ("deploy.c", "realtime.c")


#: the recursions, each emitted as a C file of its own (``<model>_<function>.c``); the other
#: functions share ``<model>.c``. The recursions are most of the
#: C (forward_dynamics alone about 45 %), so the files compile in parallel, and the simulation
#: core, which calls only forward_dynamics of them, is built without the others
OWN_FILE_FUNCTIONS = ("forward_dynamics", "mass_matrix", "implicit_dynamics", "implicit_dynamics_jvp")
#: the simulation core's C files beside the model's functions (sim_tables.c is model-specific)
CORE_SOURCES = ("sim_tables.c", *(f for f in CORE_TEMPLATES if f.endswith(".c")))


def function_source(name: str, function: str) -> str:
    """The C file (relative to the model's folder) that defines the exported ``function``."""
    return f"{name}_{function}.c" if function in OWN_FILE_FUNCTIONS else f"{name}.c"


def largest_first(files: Mapping[str, str]) -> list[str]:
    """The file names of ``files`` (name -> C text), the largest first, so that a parallel build
    starts the longest compile first (ties by name: deterministic)."""
    return sorted(files, key=lambda f: (-len(files[f]), f))


def simulation_function_files(name: str, functions: Mapping[str, Any], core: Sequence[str]) -> set[str]:
    """The C files that hold the functions ``core`` of ``functions`` (name -> casadi.Function)."""
    return {function_source(name, f) for f in core if f in functions}


def public_headers(name: str) -> list[str]:
    return [f"{name}.h", f"{name}_parameters.h", f"{name}_sim.h"]


def makefile(name: str, sources: Sequence[str]) -> str:
    """A Makefile building ``lib<name>.a`` and ``lib<name>.so`` into ``$(BUILD)`` (default
    ``build/``) from the C files ``sources`` (the model's and the simulation core's), C99 whatever
    CFLAGS holds, and the examples (``make examples``): ``templates/Makefile.j2``."""
    return render("Makefile", name=name, sources=list(sources), examples=EXAMPLES, c_flags=C_FLAGS,
                  warning_flags=" ".join(WARNING_FLAGS), c_standard=C_STANDARD_FLAG,
                  headers=[*public_headers(name), "sim_core.h", "sim_tables.h"])


def cmakelists(name: str, version: str, c_files: Sequence[str]) -> str:
    """A CMake project: one library target (static, or shared with BUILD_SHARED_LIBS) of the C
    files ``c_files``, alias ``solardeploy::<name>``, install rules, an exported package with a
    version file, and a pkg-config file: ``templates/CMakeLists.txt.j2``."""
    return render("CMakeLists.txt", name=name, upper=name.upper(), version=version, sources=list(c_files),
                  warning_flags=" ".join(WARNING_FLAGS),
                  headers=public_headers(name), examples=[e[:-2] for e in EXAMPLES])


def c_readme(name: str, model_entry: Mapping[str, Any]) -> str:
    """How to build and call each function from C: argument order, units, work arrays, threads
    (``templates/README.md.j2``, from the manifest entry)."""
    return render("README.md", name=name, upper=name.upper(), entry=model_entry, fd=f"{name}_forward_dynamics",
                  warning_flags=" ".join(WARNING_FLAGS),
                  description=ModelSpec.from_entry(model_entry).structure.description,
                  own_files=[function_source(name, f) for f in OWN_FILE_FUNCTIONS],
                  simulation_files=[Path(f).name for f in model_entry["simulation_c_sources"]])


def parameters_header(name: str, model_entry: Mapping[str, Any], initial_angles: list[float],
                      stowed_state: list[float]) -> str:
    """``<name>_parameters.h``: sizes, index constants for every state entry and parameter, the
    default p (the configuration it was generated from), the stowed initial state, and the model's
    identity (generator, CasADi version, structure and parameter-order hashes), so that a C
    program needs nothing but the generated files and can check what it was built against."""
    return render("parameters.h", name=name, up=name.upper(), guard=f"{name.upper()}_PARAMETERS_H",
                  identity=model_entry["identity"], params=model_entry["parameters"],
                  state=model_entry["state"],
                  spec=ModelSpec.from_entry(model_entry), state_blocks=model_entry["state_blocks"],
                  wing_blocks=model_entry.get("wing_blocks", {}), control_modes=model_entry["control_modes"],
                  stowed=stowed_state, initial_angles=initial_angles)


def identity_source(name: str, identity: Mapping[str, str]) -> str:
    """C appended to ``<name>.c``: the model's identity as functions of the linked library."""
    return render("identity.c", name=name, identity=identity)


def identity_declarations(name: str) -> str:
    """Declarations appended to ``<name>.h`` for :func:`identity_source`."""
    return render("identity.h", name=name, up=name.upper())
