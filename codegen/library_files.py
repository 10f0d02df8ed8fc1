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


def c_identifier(name: str) -> str:
    """A manifest name as the tail of a C macro: ``bus.inertia[0,1]`` -> ``BUS_INERTIA_0_1``."""
    out = "".join(ch.upper() if ch.isalnum() else "_" for ch in name)
    while "__" in out:
        out = out.replace("__", "_")
    return out.strip("_")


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
    upper = name.upper()
    guard = f"{upper}_PARAMETERS_H"
    params = model_entry["parameters"]
    state = model_entry["state"]
    identity = model_entry["identity"]
    spec = ModelSpec.from_entry(model_entry)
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
        f"#define {upper}_N_HINGES {spec.n_hinges}",
        *([f"#define {upper}_N_WINGS {spec.wings}  /* hinges numbered wing by wing */",
           f"#define {upper}_HINGES_PER_WING {spec.structure.hinges_per_wing}"]
          if spec.wings > 1 else []), "",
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
