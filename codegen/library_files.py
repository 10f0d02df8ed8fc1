"""The build files and the C user's README written beside each model's C (``<model>.h`` and the
manifest's ``c_sources``), and which file holds which function (:func:`function_source`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from solardeploy.modeling.hinge_names import array_description

C_FLAGS = "-O2"
WARNING_FLAGS = "-Wall -Wextra -Werror"


def c_identifier(name: str) -> str:
    """A manifest name as the tail of a C macro: ``bus.inertia[0,1]`` -> ``BUS_INERTIA_0_1``."""
    out = "".join(ch.upper() if ch.isalnum() else "_" for ch in name)
    while "__" in out:
        out = out.replace("__", "_")
    return out.strip("_")


#: the simulation core's files, the same in every tree (codegen/sim_core/)
CORE_TEMPLATES = ("sim_core.h", "sim_steppers.c", "sim_observers.c", "sim_api.c")
#: the examples generated into every tree (examples/<file>)
EXAMPLES = ("deploy.c", "realtime.c")


#: the recursions, each emitted as a C file of its own (``<model>_<function>.c``); the other
#: functions share ``<model>.c``, and the stages of a staged forward_dynamics
#: (codegen/functions.py, STAGED_MIN_HINGES) are a file each too. The recursions are most of the
#: C (forward_dynamics alone about 45 %), so the files compile in parallel, and the simulation
#: core, which calls only forward_dynamics of them, is built without the others
OWN_FILE_FUNCTIONS = ("forward_dynamics", "mass_matrix", "implicit_dynamics", "implicit_dynamics_jvp")
#: the simulation core's C files beside the model's functions (sim_tables.c is model-specific)
CORE_SOURCES = ("sim_tables.c", *(f for f in CORE_TEMPLATES if f.endswith(".c")))


def function_source(name: str, function: str) -> str:
    """The C file (relative to the model's folder) that defines the exported ``function``."""
    return f"{name}_{function}.c" if function in OWN_FILE_FUNCTIONS else f"{name}.c"


def callee_source(name: str, callee: str) -> str:
    """The C file of a function that an exported one calls (a stage of a staged forward_dynamics),
    exported from it as ``<name>_<callee>``."""
    return f"{name}_{callee}.c"


def largest_first(files: Mapping[str, str]) -> list[str]:
    """The file names of ``files`` (name -> C text), the largest first, so that a parallel build
    starts the longest compile first (ties by name: deterministic)."""
    return sorted(files, key=lambda f: (-len(files[f]), f))


def simulation_function_files(name: str, functions: Mapping[str, Any], core: Sequence[str]) -> set[str]:
    """The C files that hold the functions ``core`` of ``functions`` (name -> casadi.Function) and
    the functions they call (a staged forward_dynamics' stages)."""
    out = {function_source(name, f) for f in core}
    for f in core:
        if functions[f].is_a("MXFunction"):
            out |= {callee_source(name, callee.name()) for callee in functions[f].find_functions()}
    return out


def public_headers(name: str) -> list[str]:
    return [f"{name}.h", f"{name}_parameters.h", f"{name}_sim.h"]


def makefile(name: str, sources: Sequence[str]) -> str:
    """A Makefile building ``lib<name>.a`` and ``lib<name>.so`` into ``$(BUILD)`` (default
    ``build/``) from the C files ``sources`` (the model's and the simulation core's), C99 whatever
    CFLAGS holds, and the examples (``make examples``)."""
    objects = " ".join(f"$(BUILD)/{s[:-2]}.o" for s in sources)
    headers = " ".join(f"$(SRC){h}" for h in [*public_headers(name), "sim_core.h", "sim_tables.h"])
    rules = "".join(f"$(BUILD)/{s[:-2]}.o: $(SRC){s} $(HEADERS)\n\t@mkdir -p $(BUILD)\n"
                    f"\t$(CC) $(CFLAGS) -c $(SRC){s} -o $@\n\n" for s in sources)
    examples = " ".join(f"$(BUILD)/{name}_{e[:-2]}" for e in EXAMPLES)
    example_rules = "".join(f"$(BUILD)/{name}_{e[:-2]}: $(SRC)examples/{e} $(BUILD)/lib{name}.a\n"
                            f"\t$(CC) $(CFLAGS) -I$(SRC) $(SRC)examples/{e} $(BUILD)/lib{name}.a -o $@ -lm\n\n"
                            for e in EXAMPLES)
    return f"""# Builds the {name} model (its functions and the simulation core) as a static and a shared
# library into $(BUILD), and with `make examples` the examples. Needs only a C99 compiler. CFLAGS
# may be set freely (default {C_FLAGS}); -std=c99 and -fPIC are always added.
# `make WERROR=1` adds {WARNING_FLAGS}.
CC ?= cc
CFLAGS ?= {C_FLAGS}
BUILD ?= build
SRC := $(dir $(lastword $(MAKEFILE_LIST)))
override CFLAGS += -std=c99 -fPIC $(if $(WERROR),{WARNING_FLAGS})
HEADERS := {headers}
OBJECTS := {objects}

all: $(BUILD)/lib{name}.a $(BUILD)/lib{name}.so

{rules}$(BUILD)/lib{name}.a: $(OBJECTS)
\t$(AR) rcs $@ $^

$(BUILD)/lib{name}.so: $(OBJECTS)
\t$(CC) -shared -o $@ $^ -lm

examples: {examples}

{example_rules}clean:
\trm -f $(OBJECTS) $(BUILD)/lib{name}.a $(BUILD)/lib{name}.so {examples}

.PHONY: all examples clean
"""


def cmakelists(name: str, version: str, c_files: Sequence[str]) -> str:
    """A CMake project: one library target (static, or shared with BUILD_SHARED_LIBS) of the C
    files ``c_files``, alias ``solardeploy::<name>``, install rules, an exported package with a
    version file, and a pkg-config file."""
    upper = name.upper()
    sources = " ".join(c_files)
    headers = ";".join(public_headers(name))
    examples = " ".join(e[:-2] for e in EXAMPLES)
    return f"""cmake_minimum_required(VERSION 3.14)
project({name} VERSION {version} LANGUAGES C)
# Generated by solardeploy; do not edit. Static by default; -DBUILD_SHARED_LIBS=ON for shared.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
option({upper}_WERROR "compile with -Wall -Wextra -Werror (GCC, Clang)" OFF)

add_library({name} {sources})
add_library(solardeploy::{name} ALIAS {name})
set_target_properties({name} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF
                      POSITION_INDEPENDENT_CODE ON VERSION ${{PROJECT_VERSION}}
                      PUBLIC_HEADER "{headers}")
target_include_directories({name} PUBLIC $<BUILD_INTERFACE:${{CMAKE_CURRENT_SOURCE_DIR}}>
                           $<INSTALL_INTERFACE:${{CMAKE_INSTALL_INCLUDEDIR}}>)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES AND CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options({name} PRIVATE -O2)
endif()
if({upper}_WERROR AND CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options({name} PRIVATE -Wall -Wextra -Werror)
endif()
if(UNIX)
  target_link_libraries({name} PUBLIC m)  # libm, by name: the installed package stays relocatable
endif()
option({upper}_EXAMPLES "build the examples (examples/deploy.c, examples/realtime.c)" OFF)
if({upper}_EXAMPLES)
  foreach(example {examples})
    add_executable({name}_${{example}} examples/${{example}}.c)
    target_link_libraries({name}_${{example}} PRIVATE {name})
    set_target_properties({name}_${{example}} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
  endforeach()
endif()

install(TARGETS {name} EXPORT {name}Targets
        ARCHIVE DESTINATION ${{CMAKE_INSTALL_LIBDIR}} LIBRARY DESTINATION ${{CMAKE_INSTALL_LIBDIR}}
        RUNTIME DESTINATION ${{CMAKE_INSTALL_BINDIR}} PUBLIC_HEADER DESTINATION ${{CMAKE_INSTALL_INCLUDEDIR}})
install(EXPORT {name}Targets NAMESPACE solardeploy:: DESTINATION ${{CMAKE_INSTALL_LIBDIR}}/cmake/{name})
file(WRITE ${{CMAKE_CURRENT_BINARY_DIR}}/{name}Config.cmake
     "include(\\"\\${{CMAKE_CURRENT_LIST_DIR}}/{name}Targets.cmake\\")\\n")
write_basic_package_version_file(${{CMAKE_CURRENT_BINARY_DIR}}/{name}ConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${{CMAKE_CURRENT_BINARY_DIR}}/{name}Config.cmake
              ${{CMAKE_CURRENT_BINARY_DIR}}/{name}ConfigVersion.cmake
        DESTINATION ${{CMAKE_INSTALL_LIBDIR}}/cmake/{name})
file(WRITE ${{CMAKE_CURRENT_BINARY_DIR}}/{name}.pc.in
"prefix=@CMAKE_INSTALL_PREFIX@
libdir=@CMAKE_INSTALL_FULL_LIBDIR@
includedir=@CMAKE_INSTALL_FULL_INCLUDEDIR@

Name: {name}
Description: solardeploy generated model {name} (C99)
Version: @PROJECT_VERSION@
Cflags: -I\\${{includedir}}
Libs: -L\\${{libdir}} -l{name}
Libs.private: -lm
")
configure_file(${{CMAKE_CURRENT_BINARY_DIR}}/{name}.pc.in ${{CMAKE_CURRENT_BINARY_DIR}}/{name}.pc @ONLY)
install(FILES ${{CMAKE_CURRENT_BINARY_DIR}}/{name}.pc DESTINATION ${{CMAKE_INSTALL_LIBDIR}}/pkgconfig)
"""


def _signature(entry: Mapping[str, Any]) -> str:
    def fmt(items: list[Mapping[str, Any]]) -> str:
        return ", ".join(f"{io['name']}[{io['shape'][0]}x{io['shape'][1]}]" for io in items)
    return f"{entry['name']}({fmt(entry['inputs'])}) -> ({fmt(entry['outputs'])})"


def c_readme(name: str, model_entry: Mapping[str, Any]) -> str:
    """How to build and call each function from C: argument order, units, work arrays, threads."""
    upper = name.upper()
    fd = f"{name}_forward_dynamics"
    stages = [Path(f).name for f in model_entry["c_sources"] if Path(f).name.startswith(f"{fd}_")]
    staged_note = [] if not stages else [
        f"- `{fd}` is two functions in sequence, compiled in files of their own "
        f"({', '.join(f'`{s}`' for s in stages)}; its own file calls them): link them with it."]
    lines = [
        f"# {name}: generated C for {array_description(model_entry['panels'], model_entry['wings'])} "
        f"({model_entry['hinges']} hinges), "
        f"friction law `{model_entry['friction_law']}`",
        "",
        "Generated by `solardeploy generate`; do not edit (regenerate instead). Plain C99, no CasADi",
        "headers, only `<math.h>`. Every exported symbol starts with the model's name, so several",
        "models link into one program.",
        "",
        "## Files",
        f"- `{name}.h` declares every exported function; `{name}_parameters.h` holds the sizes, state offsets",
        f"  and default parameters; `{name}_sim.h` is the simulation core's API.",
        "- The recursions are a C file each "
        f"({', '.join(f'`{function_source(name, f)}`' for f in OWN_FILE_FUNCTIONS)}),",
        f"  the other functions share `{name}.c`: compile the ones you call (the `c_source` of each function",
        "  in `manifest.json`), or all of them in parallel (`make -j`). The simulation core needs",
        f"  {', '.join(f'`{Path(f).name}`' for f in model_entry['simulation_c_sources'])}.",
        *staged_note,
        "",
        "## Building",
        "- CMake (a library target `solardeploy::" + name + "`, static unless `-DBUILD_SHARED_LIBS=ON`;",
        f"  `-D{upper}_WERROR=ON` adds -Wall -Wextra -Werror):",
        "  ```sh",
        f"  cmake -S {name} -B build/{name} -DCMAKE_BUILD_TYPE=Release",
        f"  cmake --build build/{name} && cmake --install build/{name} --prefix $HOME/.local",
        "  ```",
        "  then in your project `find_package(" + name + " CONFIG REQUIRED)` and",
        f"  `target_link_libraries(app PRIVATE solardeploy::{name})`, or `add_subdirectory()` this folder.",
        f"- pkg-config (installed with the library): `cc app.c $(pkg-config --cflags --libs {name}) -lm`.",
        f"- make: `make -f {name}/Makefile BUILD=build` writes `build/lib{name}.a` and `.so` (C99 is",
        "  always on whatever CFLAGS holds; `WERROR=1` adds the warning flags). Nothing is written",
        "  into this folder unless you point BUILD here; `solardeploy generate --check` ignores build",
        "  products either way.",
        "",
        "## Calling convention (every function)",
        "```c",
        f'#include "{name}.h"',
        f'#include "{name}_parameters.h"',
        f"const casadi_real *arg[{fd}_SZ_ARG] = {{x, tau_c, {name}_p_default}};",
        f"casadi_real *res[{fd}_SZ_RES] = {{x_dot, wrench, tau_friction, &friction_residual, tau_latch}};",
        f"casadi_int iw[{fd}_SZ_IW + 1];",
        f"casadi_real w[{fd}_SZ_W + 1];",
        f"int status = {fd}(arg, res, iw, w, 0);   /* 0 on success */",
        "```",
        "- `arg` holds the inputs and `res` the outputs in the order listed below; a NULL output",
        "  pointer skips that output. Matrices are dense and column-major (`wrench[6*k + i]` is",
        "  component i of hinge k's wrench).",
        "- `<f>_SZ_ARG`, `<f>_SZ_RES`, `<f>_SZ_IW`, `<f>_SZ_W` (also `<f>_work()`) size the work",
        "  arrays; the caller owns them. The kernels keep no global or static mutable state, so the",
        "  functions are reentrant and thread-safe when each thread passes its own work arrays.",
        "- `casadi_real` is `double` and `casadi_int` is `long long int` unless defined before the",
        "  include.",
        f"- `{name}_parameters.h`: index constants for every state entry (`{upper}_XI_THETA_0`, ...),",
        f"  state block (`{upper}_X_THETA`, `{upper}_N_THETA`, ...) and parameter (`{upper}_P_LATCH_CMAX`,",
        f"  ...); the default p (`{name}_p_default`), the stowed state (`{name}_x_stowed`) and the",
        "  scenario's initial angles; and the model's identity: check at start-up that",
        f"  `strcmp({name}_structure_hash(), {upper}_STRUCTURE_HASH) == 0` (the linked library and the",
        "  header you compiled against are the same model). `../manifest.json` lists the same",
        "  layout with units; p needs no regeneration when a value changes.",
        *([f"- Two wings: hinges are numbered wing by wing ({', '.join(model_entry['hinge_names'])}).",
           f"  Each wing's part of the per-hinge blocks starts at `{upper}_X_THETA_WING1`, "
           f"`{upper}_X_THETA_DOT_WING2`, ...",
           f"  and holds `{upper}_HINGES_PER_WING` entries (`wing_blocks` in `manifest.json`)."]
          if "wing_blocks" in model_entry else []),
        "",
        "## Speed",
        "- The kernels call the small helpers `casadi_sq`, `casadi_fmin` and `casadi_fmax` thousands",
        "  of times. In a shared library built with -fPIC, GCC calls them through the PLT unless",
        "  `-fno-semantic-interposition` is given, which lets them inline (static builds inline them",
        "  anyway). `casadi_fmin`/`casadi_fmax` call C99 `fmin`/`fmax`, which compilers keep out of",
        "  line for their NaN rules. solardeploy's own simulation library replaces them with",
        "  comparisons and adds `-march=native`: with local binding, about 1.9x faster over a whole",
        "  deployment (measured side by side, step by step: 0.87 x 0.74 x 0.82 of the time).",
        "  Comparisons return the same values for finite operands but propagate a NaN operand;",
        "  decide whether your flight code may do that before copying the change.",
        "- `friction_residual` is computed with `fmax`, which drops NaN: check `x_dot` for finite",
        "  values (solardeploy's integrator rejects a step with any non-finite value).",
        "",
        "## Functions (C symbol: the name below with the prefix " + f"`{name}_`)",
    ]
    for entry in model_entry["functions"]:
        lines.append(f"- `{_signature(entry)}`: {entry['doc']}")
        for io in entry["inputs"] + entry["outputs"]:
            lines.append(f"  - `{io['name']}` [{io['unit']}]: {io['doc']}")
    lines += [
        "",
        "## State layout x (units)",
        ", ".join(f"`{s['name']}` [{s['unit']}]" for s in model_entry["state"]),
        "",
    ]
    return "\n".join(lines)


def parameters_header(name: str, model_entry: Mapping[str, Any], initial_angles: list[float],
                      stowed_state: list[float]) -> str:
    """``<name>_parameters.h``: sizes, index constants for every state entry and parameter, the
    default p (the configuration it was generated from), the stowed initial state, and the model's
    identity (generator, CasADi version, structure and parameter-order hashes), so that a C
    program needs nothing but the generated files and can check what it was built against."""
    upper = name.upper()
    guard = f"{upper}_PARAMETERS_H"
    params = model_entry["parameters"]
    state = model_entry["state"]
    identity = model_entry["identity"]
    lines = [
        f"/* {name}: parameter vector p and state layout. Generated by solardeploy; do not edit. */",
        f"#ifndef {guard}", f"#define {guard}", "",
        "/* identity: compare with the linked library's <name>_structure_hash() at start-up */",
        f'#define {upper}_GENERATOR "{identity["generator"]}"',
        f'#define {upper}_CASADI_VERSION "{identity["casadi_version"]}"',
        f'#define {upper}_STRUCTURE_HASH "{identity["structure_hash"]}"  /* name, state, functions, p order */',
        f'#define {upper}_PARAMETER_ORDER_HASH "{identity["parameter_order_hash"]}"',
        "",
        f"#define {upper}_N_P {len(params)}",
        f"#define {upper}_N_X {len(state)}",
        f"#define {upper}_N_HINGES {model_entry['hinges']}",
        *([f"#define {upper}_N_WINGS {model_entry['wings']}  /* hinges numbered wing by wing */",
           f"#define {upper}_HINGES_PER_WING {model_entry['hinges'] // model_entry['wings']}"]
          if model_entry.get("wings", 1) > 1 else []), "",
        "/* state blocks: x[NAME_X_<BLOCK> .. NAME_X_<BLOCK> + NAME_N_<BLOCK> - 1] */",
    ]
    for block, b in model_entry["state_blocks"].items():
        lines += [f"#define {upper}_X_{block.upper()} {b['start']}  /* {b['doc']} [{b['unit']}] */",
                  f"#define {upper}_N_{block.upper()} {b['stop'] - b['start']}"]
    for wing, blocks in model_entry.get("wing_blocks", {}).items():  # each part: HINGES_PER_WING entries
        lines += [f"#define {upper}_X_{block.upper()}_{wing.upper()} {b['start']}  /* {b['doc']} */"
                  for block, b in blocks.items()]
    lines += ["", "/* every state entry: x[NAME_X_<ENTRY>] */"]
    lines += [f"#define {upper}_XI_{c_identifier(s['name'])} {i}  /* {s['name']} [{s['unit']}] */"
              for i, s in enumerate(state)]
    lines += ["", "/* every parameter: p[NAME_P_<DOTTED NAME>] */"]
    lines += [f"#define {upper}_P_{c_identifier(q['name'])} {i}  /* {q['name']} [{q['unit']}] */"
              for i, q in enumerate(params)]
    lines += ["", "/* control modes of the attitude controller */"]
    lines += [f"#define {upper}_CONTROL_{mode.upper()} {m['number']}  /* {m['doc']} */"
              for mode, m in model_entry["control_modes"].items()]
    lines += ["", "/* default p, in manifest order (SI units) */",
              f"static const double {name}_p_default[{len(params)}] = {{"]
    lines += [f"    {q['default']!r},  /* {i:2d} {q['name']} [{q['unit']}] */" for i, q in enumerate(params)]
    lines += ["};", "",
              "/* the stowed state: bus at rest at the origin, identity attitude, hinges at their stowed",
              "   angles, no bristle deflection */",
              f"static const double {name}_x_stowed[{len(state)}] = {{"
              + ", ".join(repr(float(v)) for v in stowed_state) + "};",
              "", "/* names of the state entries, as in the manifest and the trajectory CSV */",
              f"static const char *const {name}_state_names[{len(state)}] = {{"
              + ", ".join(f'"{s["name"]}"' for s in state) + "};",
              "", "/* initial hinge angles of the configuration's scenario (rad) */",
              f"static const double {name}_initial_angles[{len(initial_angles)}] = {{"
              + ", ".join(repr(float(a)) for a in initial_angles) + "};", "", f"#endif /* {guard} */", ""]
    return "\n".join(lines)


def identity_source(name: str, identity: Mapping[str, str]) -> str:
    """C appended to ``<name>.c``: the model's identity as functions of the linked library."""
    structure, order = identity["structure_hash"], identity["parameter_order_hash"]
    return (f"\n/* model identity (solardeploy) */\n"
            f'const char *{name}_structure_hash(void) {{ return "{structure}"; }}\n'
            f'const char *{name}_parameter_order_hash(void) {{ return "{order}"; }}\n')


def identity_declarations(name: str) -> str:
    """Declarations appended to ``<name>.h`` for :func:`identity_source`."""
    return (f"\n/* model identity (solardeploy): equal to {name.upper()}_STRUCTURE_HASH of the header the\n"
            f"   caller was built with when library and header belong together */\n"
            f"#ifdef __cplusplus\nextern \"C\" {{\n#endif\n"
            f"const char *{name}_structure_hash(void);\nconst char *{name}_parameter_order_hash(void);\n"
            f"#ifdef __cplusplus\n}}\n#endif\n")
