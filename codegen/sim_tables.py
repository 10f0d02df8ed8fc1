"""The tables of the simulation core: defined here once, emitted to C (``<model>_sim.h``,
``<model>_sim_tables.h``, ``<model>_sim_tables.c``) and to the manifest (``models.<name>.simulation``),
from which the runtime builds its ctypes structures and reads its output columns.

Nothing here imports SymPy: these are plain tables and their renderers.

- the quadratures (the integrals the core accumulates beside the state) and the output slots are
  the results table's (modeling/results.py QUADRATURES, TIME_SERIES of source "core").
- the integration methods (modeling/name_tables.py INTEGRATOR_METHODS) by number.
- :data:`STATUS`: the return codes of every core call.
- :data:`FIXED_STEP_TABLEAU`: the explicit Runge-Kutta method of the fixed-step (real-time) mode;
  the tuning graph (runtime/tuning/graph.py) is built from the same table, so what is tuned is what the
  fixed-step mode simulates.
- :data:`OPTION_FIELDS`, :func:`summary_fields`: the C structs ``<model>_sim_options`` and
  ``<model>_sim_summary``, field by field.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

from solardeploy.codegen.library_files import c_identifier
from solardeploy.codegen.templates import render
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.modeling.name_tables import CONTROL_MODES, INTEGRATOR_METHODS, method_list
from solardeploy.modeling.results import QUADRATURES, TimeSeries, core_outputs, quadrature_columns

#: bumped whenever the core's C API or the layout of its structs changes
CORE_VERSION = 5


#: the substeps of a frame (method frame) that holds a latch crossing or a stop contact: its work is
#: bounded by this many ROS34PW2 steps (4 right-hand sides and one output evaluation each) and one W
FRAME_SUBSTEPS = 16
#: frames a W matrix serves at most in the frame method (it is formed anew for a substepped frame)
FRAME_W_AGE = 20

#: the events the core locates and logs (<model>_sim_events): name -> (number, doc). Engagement,
#: fall-back, re-latch and overload change the dynamics or the outcome (a step ends on them);
#: the contacts are logged where the dense output crosses the stop angle
EVENTS: dict[str, tuple[int, str]] = {
    "engaged": (0, "theta reached x2 (the pawl dropped in; under latch.model paper: the first time)"),
    "fell_back": (1, "latch.model paper: theta went back below x2 after an engagement (the latch lets go)"),
    "relatched": (2, "latch.model paper: theta reached x2 again after falling back"),
    "overloaded": (3, "the restoring torque below x3 reached latch.hold_torque: the pawl failed"),
    "latch_stop_begins": (4, "theta went below x3 (the latch's restoring stop acts)"),
    "latch_stop_ends": (5, "theta came back above x3"),
    "overtravel_stop_begins": (6, "theta went above x4 (the over-travel stop acts)"),
    "overtravel_stop_ends": (7, "theta came back below x4"),
    "stowed_stop_begins": (8, "theta went below the stowed stop angle"),
    "stowed_stop_ends": (9, "theta came back above the stowed stop angle"),
}
#: the events a handle keeps (later ones are counted: summary.events_dropped)
MAX_EVENTS = 512
#: Model Exchange's event indicators per hinge (<model>_sim_latch_indicators): the x2 crossing, the
#: hold torque, and the three stop contacts (x3, x4, the stowed stop: kinks of the right-hand side)
EVENT_INDICATORS_PER_HINGE = 5

#: return codes of the core's calls: name -> (number, doc)
STATUS: dict[str, tuple[int, str]] = {
    "ok": (0, "done"),
    "failed": (1, "the integration failed (message, time and state kept; the handle only reports now)"),
    "bad_argument": (2, "an argument was refused (message says which); nothing changed"),
    "cancelled": (3, "stopped by <model>_sim_cancel (time and state kept; the handle only reports now)"),
    "budget": (4, "the call's step budget (options.max_steps_per_call) was reached: the time is where "
                  "it stopped, and a further call goes on from there"),
    "bad_handle": (5, "not a handle of this model and core version (or already freed)"),
    "no_memory": (6, "out of memory (create only)"),
}


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge-Kutta method: stage times c, stage weights a (lower triangular), weights b."""

    name: str
    c: tuple[Fraction, ...]
    a: tuple[tuple[Fraction, ...], ...]
    b: tuple[Fraction, ...]
    doc: str

    @property
    def stages(self) -> int:
        return len(self.b)

    def as_floats(self) -> dict[str, Any]:
        return {"name": self.name, "c": [float(v) for v in self.c],
                "a": [[float(v) for v in row] for row in self.a], "b": [float(v) for v in self.b]}


_F = Fraction
#: the fixed-step mode's method: classical RK4 (four right-hand sides a step, the last shared with
#: the step's outputs; explicit, so its step must stay inside the stability limit h |lambda| < 2.78
#: of the stiffest phase: 1 ms holds the reference array's latched phase, -340 to -480 1/s, but not
#: the few milliseconds of a latch impact, -2000 to -4000 1/s, where it is inaccurate)
FIXED_STEP_TABLEAU = ButcherTableau(
    "rk4",
    c=(_F(0), _F(1, 2), _F(1, 2), _F(1)),
    a=((), (_F(1, 2),), (_F(0), _F(1, 2)), (_F(0), _F(0), _F(1))),
    b=(_F(1, 6), _F(1, 3), _F(1, 3), _F(1, 6)),
    doc="classical Runge-Kutta of order 4",
)


@dataclass(frozen=True)
class Field:
    """One field of a C struct: C type, name, count (an int or 'hinges'), unit, doc."""

    ctype: str
    name: str
    count: int | str
    unit: str
    doc: str

    def size(self, n_hinges: int) -> int:
        return n_hinges if self.count == "hinges" else int(self.count)


#: <model>_sim_options: what <model>_sim_options_default sets is in the doc
OPTION_FIELDS: tuple[Field, ...] = (
    Field("double", "rtol", 1, "1", "relative tolerance of the adaptive mode (default 1e-6)"),
    Field("double", "atol", 1, "SI", "absolute tolerance (default 1e-8)"),
    Field("double", "h_init", 1, "s", "first step (default 1e-4)"),
    Field("double", "h_max", 1, "s", "largest step (default 0.05)"),
    Field("double", "h_min", 1, "s", "smallest step: below it the run fails (default 1e-12)"),
    Field("double", "t_stop", 1, "s", "no step passes this time (default: none, HUGE_VAL)"),
    Field("double", "sample_time", 1, "s", "0: continuous control; > 0: the law is sampled and held"),
    Field("long", "max_steps", 1, "1", "accepted steps of the whole run at most (default 5e6)"),
    Field("long", "max_steps_per_call", 1, "1",
          "accepted steps of one advance call at most, then status budget (default 0: no limit)"),
    Field("int", "control_mode", 1, "1", "a <MODEL>_SIM_CONTROL_* number (default none)"),
    Field("int", "method", 1, "1", "a <MODEL>_SIM_METHOD_* number (default auto)"),
    Field("double", "fixed_step", 1, "s", "the step of the fixed methods rk4 and frame (advance takes them; "
          "default 0: unset)"),
    Field("int", "energy_outputs", 1, "1",
          "1: energies and momenta in the outputs (default); 0: left 0 (one evaluation less per output)"),
)


def summary_fields() -> tuple[Field, ...]:
    """<model>_sim_summary: what the run tracked over every accepted step."""
    return (
        Field("long", "steps", 1, "1", "accepted steps"),
        Field("long", "rejected", 1, "1", "rejected step attempts"),
        Field("long", "evaluations", 1, "1", "right-hand sides (W differences included)"),
        Field("long", "steps_stiff", 1, "1", "accepted steps taken by ROS34PW2"),
        Field("long", "jacobians", 1, "1", "W matrices formed"),
        Field("long", "switches", 1, "1", "method changes of the auto mode"),
        Field("double", "latch_time", "hinges", "s", "first crossing of the latch engagement angle, -1: never"),
        Field("double", "min_margin", "hinges", "rad", "min of theta - release angle after latching"),
        Field("double", "overload_time", "hinges", "s",
              "when the hinge's pawl failed (latch.hold_torque), -1: never"),
        Field("long", "events", 1, "1", "events located so far (the handle keeps the first SD_MAX_EVENTS)"),
        Field("double", "peak_error", 3, "rad", "max |e_i| of the attitude error, per axis"),
        Field("double", "peak_radial", "hinges", "N", "max |F_r|, refined between steps on the dense output"),
        Field("double", "peak_axial", "hinges", "N", "max |F_a|"),
        Field("double", "peak_bending", "hinges", "N*m", "max |M_b|"),
        Field("double", "peak_friction_residual", 1, "1", "largest friction-loop residual of a step end"),
        Field("double", "fail_t", 1, "s", "time of the failure (status failed or cancelled)"),
    )


def entry_outputs(entry: Mapping[str, Any]) -> tuple[TimeSeries, ...]:
    """The core's output slots of a model (its manifest entry): with flexible panels, the panel
    series after the rigid ones."""
    spec = ModelSpec.from_entry(entry)
    return core_outputs(spec.structure.n_panels, spec.flex_joints)


def output_offsets(n_hinges: int, slots: Sequence[TimeSeries] | None = None) -> dict[str, tuple[int, int]]:
    """slot name -> (offset, size) in the output vector (``slots``: a model's, default the rigid ones)."""
    out, at = {}, 0
    for slot in slots or core_outputs():
        out[slot.name] = (at, slot.size(n_hinges))
        at += slot.size(n_hinges)
    return out


def quadrature_table(n_hinges: int) -> list[dict[str, Any]]:
    """Each quadrature's C identifier, offset in the quadrature block, size, unit and doc."""
    table, at = [], 0
    for q in QUADRATURES:
        size = n_hinges if q.per_hinge else 1
        table.append({"id": c_identifier(q.name), "offset": at, "size": size, "unit": q.unit, "doc": q.doc})
        at += size
    return table


def n_outputs(n_hinges: int, slots: Sequence[TimeSeries] | None = None) -> int:
    return sum(s.size(n_hinges) for s in slots or core_outputs())


def core_structure_hash(model_structure_hash: str, n_hinges: int,
                        slots: Sequence[TimeSeries] | None = None) -> str:
    """The hash every handle carries: the model's structure and the core's tables."""
    record = {"model": model_structure_hash, "core": CORE_VERSION, "options": [f.name for f in OPTION_FIELDS],
              "summary": [(f.name, f.size(n_hinges)) for f in summary_fields()],
              "outputs": list(output_offsets(n_hinges, slots).items()),
              "quadratures": [name for name, _ in quadrature_columns(n_hinges)],
              "fixed": FIXED_STEP_TABLEAU.as_floats()}
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()[:16]


def manifest_entry(entry: Mapping[str, Any]) -> dict[str, Any]:
    """``models.<name>.simulation`` of the manifest: every table above, for the runtime."""
    n_h = ModelSpec.from_entry(entry).n_hinges
    slots = entry_outputs(entry)
    return {
        "core_version": CORE_VERSION,
        "structure_hash": core_structure_hash(entry["identity"]["structure_hash"], n_h, slots),
        "quadratures": [{"name": name, "unit": q.unit, "doc": q.doc} for q in QUADRATURES
                        for name in q.columns(n_h)],
        "events": {k: v[0] for k, v in EVENTS.items()},
        "methods": {m.name: m.number for m in INTEGRATOR_METHODS},
        "status": {k: v[0] for k, v in STATUS.items()},
        "fixed_step": FIXED_STEP_TABLEAU.as_floats(),
        "options": [[f.ctype, f.name, f.size(n_h)] for f in OPTION_FIELDS],
        "summary": [[f.ctype, f.name, f.size(n_h)] for f in summary_fields()],
        "outputs": [{"name": s.name, "offset": output_offsets(n_h, slots)[s.name][0], "size": s.size(n_h),
                     "unit": s.unit, "doc": s.doc} for s in slots],
        "n_outputs": n_outputs(n_h, slots),
    }


def _struct_fields(fields: tuple[Field, ...], n_h: int) -> list[dict[str, str]]:
    """A C struct's fields as the header declares them: type, declarator, unit, doc."""
    return [{"ctype": f.ctype, "decl": f"{f.name}[{f.size(n_h)}]" if f.count != 1 else f.name, "unit": f.unit,
             "doc": f.doc} for f in fields]


def public_header(name: str, entry: Mapping[str, Any]) -> str:
    """``<model>_sim.h``: the simulation core's API, its constants and structs (the tables above,
    rendered by ``templates/sim.h.j2``)."""
    n_h = ModelSpec.from_entry(entry).n_hinges
    slots = entry_outputs(entry)
    offsets = output_offsets(n_h, slots)
    sim = f"{name}_sim"

    def constants(table: Mapping[str, tuple[int, str]]) -> list[dict[str, Any]]:
        return [{"id": c_identifier(k), "number": v, "doc": doc} for k, (v, doc) in table.items()]

    return render(
        "sim.h", name=name, up=c_identifier(name), sim=sim, core_version=CORE_VERSION,
        structure_hash=core_structure_hash(entry["identity"]["structure_hash"], n_h, slots),
        n_x=len(entry["state"]),
        n_p=len(entry["parameters"]), n_h=n_h, fixed_base=int(ModelSpec.from_entry(entry).fixed_base),
        n_outputs=n_outputs(n_h, slots), status=constants(STATUS),
        methods=[{"id": c_identifier(m.name), "number": m.number, "doc": m.doc} for m in INTEGRATOR_METHODS],
        events=constants(EVENTS), max_events=MAX_EVENTS, n_indicators=EVENT_INDICATORS_PER_HINGE * n_h,
        frame_substeps=FRAME_SUBSTEPS,
        control_modes=[{"id": c_identifier(m.name), "number": m.number, "doc": m.doc} for m in CONTROL_MODES],
        quadratures=quadrature_table(n_h), n_quadratures=len(quadrature_columns(n_h)),
        outputs=[{"id": c_identifier(s.name), "offset": offsets[s.name][0], "size": offsets[s.name][1],
                  "unit": s.unit, "doc": s.doc} for s in slots],
        structs=[(f"{sim}_options", _struct_fields(OPTION_FIELDS, n_h)),
                 (f"{sim}_summary", _struct_fields(summary_fields(), n_h))])


#: the exported functions the core calls (besides the control laws)
CORE_FUNCTIONS = ("forward_dynamics", "attitude_error", "energy", "momentum", "hinge_torques", "hinge_loads")


#: what the core calls besides, for a model with flexible panels
FLEX_FUNCTIONS = ("panel_loads",)


def core_functions(entry: Mapping[str, Any]) -> list[str]:
    """The exported functions the simulation core calls: CORE_FUNCTIONS (and FLEX_FUNCTIONS of a
    model with flexible panels) and the control laws."""
    laws = [m["function"] for m in entry["control_modes"].values() if m["function"]]
    return [*CORE_FUNCTIONS, *_flex_functions(entry), *laws]


def _flex_functions(entry: Mapping[str, Any]) -> tuple[str, ...]:
    return FLEX_FUNCTIONS if (entry.get("structure") or {}).get("flex_joints") else ()


def tables_header(name: str, entry: Mapping[str, Any], sizes: Mapping[str, Mapping[str, int]]) -> str:
    """``<model>_sim_tables.h``: the model's constants for the core's C (internal)."""
    up = c_identifier(name)
    n_h = ModelSpec.from_entry(entry).n_hinges
    names = [q["name"] for q in entry["parameters"]]

    def contiguous(base: str, count: int, width: int = 1) -> int:
        first = names.index(f"{base}[0,0]" if width > 1 else f"{base}[0]")
        want = [f"{base}[{k},{i}]" if width > 1 else f"{base}[{k}]" for k in range(count) for i in range(width)]
        if names[first:first + len(want)] != want:
            raise AssertionError(f"{base} must be contiguous in p")
        return first

    lines = [f"/* {name}: tables of the simulation core. Generated by solardeploy; do not edit. */",
             "#ifndef SD_SIM_TABLES_H", "#define SD_SIM_TABLES_H",
             f'#include "{name}.h"', f'#include "{name}_sim.h"',
             f"#define SD_NX {up}_SIM_N_X", f"#define SD_NH {up}_SIM_N_HINGES",
             f"#define SD_FIXED_BASE {up}_SIM_FIXED_BASE",
             f"#define SD_NP {up}_SIM_N_P", f"#define SD_NQ {up}_SIM_N_QUADRATURES",
             "#define SD_NY (SD_NX + SD_NQ)", f"#define SD_NOUT {up}_SIM_N_OUTPUTS",
             f"#define SD_STRUCTURE {up}_SIM_STRUCTURE_HASH", f"#define SD_CORE_VERSION {up}_SIM_CORE_VERSION"]
    for block, b in entry["state_blocks"].items():
        lines.append(f"#define SD_X_{block.upper()} {b['start']}")
    lines += [f"#define SD_Q_{q['id']} {up}_SIM_Q_{q['id']}" for q in quadrature_table(n_h)]
    # the step-size control's components, a leading run of y: x and the scalar quadratures (the
    # per-hinge ones, last, feed nothing back); on rigid panels not the structural damping work, the
    # last scalar, identically zero there
    scalars = [q.name for q in QUADRATURES if not q.per_hinge]
    if [q.name for q in QUADRATURES[:len(scalars)]] != scalars or scalars[-1] != "structural_damping_work":
        raise AssertionError("QUADRATURES: the scalars first, structural_damping_work the last of them")
    n_error = len(entry["state"]) + len(scalars) - (0 if _flex_functions(entry) else 1)
    lines.append(f"#define SD_NY_ERROR {n_error}  /* the components the error norm averages over */")
    lines += [f"#define SD_OUT_{c_identifier(s.name)} {up}_SIM_OUT_{c_identifier(s.name)}"
              for s in entry_outputs(entry)]
    lines += [f"#define SD_ST_{c_identifier(k)} {up}_SIM_{c_identifier(k)}" for k in STATUS]
    lines += [f"#define SD_METHOD_{c_identifier(m.name)} {up}_SIM_METHOD_{c_identifier(m.name)}"
              for m in INTEGRATOR_METHODS]
    fixed = [m for m in INTEGRATOR_METHODS if m.fixed_step]
    lines += [f"#define SD_N_METHODS {len(INTEGRATOR_METHODS)}",
              f'#define SD_METHOD_NAMES "{method_list()}"',
              "#define SD_METHOD_IS_FIXED(m) (" + " || ".join(f"(m) == SD_METHOD_{c_identifier(f.name)}"
                                                          for f in fixed) + ")",
              f'#define SD_FIXED_METHOD_NAMES "{", ".join(f.name for f in fixed)}"']
    lines += [f"#define SD_P_AXES {contiguous('hinges.axes', n_h, 3)}  /* hinges.axes[k,i] at + 3 k + i */",
              f"#define SD_P_DEPLOYED {contiguous('hinges.deployed_angle', n_h)}",
              f"#define SD_P_LATCH_ON {names.index('latch.x2_offset')}  /* engagement: deployed + x2_offset */",
              f"#define SD_P_LATCH_OFF {names.index('latch.x1_offset')}  /* release: deployed + x1_offset */",
              f"#define SD_P_X3 {names.index('latch.x3_offset')}  /* latch stop: deployed + x3_offset */",
              f"#define SD_P_X4 {names.index('latch.x4_offset')}  /* over-travel stop: deployed + x4_offset */",
              f"#define SD_P_LATCH_MODEL {names.index('latch.model')}  /* 0 pawl, 1 paper */",
              f"#define SD_P_HOLD {contiguous('latch.hold_torque', n_h)}  /* N m, per hinge */",
              f"#define SD_P_ENGAGED {contiguous('latch.engaged', n_h)}  /* the pawls' discrete states */",
              f"#define SD_P_OVERLOADED {contiguous('latch.overloaded', n_h)}",
              f"#define SD_P_STOWED {contiguous('hinges.stowed_angle', n_h)}",
              f"#define SD_P_STOWED_OFFSET {names.index('stowed_stop.offset')}",
              f"#define SD_MAX_EVENTS {MAX_EVENTS}",
              f"#define SD_INDICATORS_PER_HINGE {EVENT_INDICATORS_PER_HINGE}",
              f"#define SD_FRAME_SUBSTEPS {FRAME_SUBSTEPS}", f"#define SD_FRAME_W_AGE {FRAME_W_AGE}"]
    lines += [f"#define SD_EV_{c_identifier(k)} {up}_SIM_EVENT_{c_identifier(k)}" for k in EVENTS]
    used = core_functions(entry)
    for size in ("arg", "res", "iw", "w"):  # +1: no zero-length arrays
        lines.append(f"#define SD_SZ_{size.upper()} {max(sizes[f][f'sz_{size}'] for f in used) + 1}")
    for fn in (*CORE_FUNCTIONS, *_flex_functions(entry)):
        lines.append(f"#define SD_{fn.upper()} {name}_{fn}")
    if _flex_functions(entry):  # the core's panel series (sim_observers.c), flexible panels only
        spec = ModelSpec.from_entry(entry)
        panels = spec.structure.n_panels
        lines += [f"#define SD_N_PANELS {panels}",
                  f"#define SD_N_PANEL_SECTIONS {panels * (spec.flex_joints + 1)}"]
    lines += io_positions(entry)
    modes = sorted(m["number"] for m in entry["control_modes"].values())
    if modes != list(range(len(modes))):
        raise AssertionError("control modes must be numbered 0..n-1")
    lines += [f"#define SD_N_MODES {len(modes)}", f"#define SD_FIXED_STAGES {FIXED_STEP_TABLEAU.stages}",
              f"#define SD_PREFIX(x) {name}_sd_##x  /* internal functions shared by the core's files */",
              f"#define SD_API(x) {name}_sim_##x  /* the public API ({name}_sim.h) */",
              f"#define SD_SIM {name}_sim", f"#define SD_OPTIONS {name}_sim_options",
              f"#define SD_SUMMARY {name}_sim_summary",
              "typedef int (*sd_casadi_function)(const casadi_real **arg, casadi_real **res, casadi_int *iw,",
              "                                  casadi_real *w, int mem);",
              "/* the control law of each mode, by number (NULL: no control torque) */",
              "extern const sd_casadi_function SD_PREFIX(control_laws)[SD_N_MODES];",
              "/* the fixed-step method (FIXED_STEP_TABLEAU of codegen/sim_tables.py) */",
              "extern const double SD_PREFIX(fixed_a)[SD_FIXED_STAGES][SD_FIXED_STAGES];",
              "extern const double SD_PREFIX(fixed_b)[SD_FIXED_STAGES];",
              *physical_check_declarations(entry),
              "#endif", ""]
    return "\n".join(lines)


def _checks_of(entry: Mapping[str, Any]) -> dict[str, Any]:
    return entry["physical_checks"]


def physical_check_declarations(entry: Mapping[str, Any]) -> list[str]:
    """The sizes and declarations of the physical-check tables (the manifest's ``physical_checks``,
    modeling/physical_checks.py) that ``set_parameters`` and ``create`` apply."""
    checks = _checks_of(entry)
    return [
        "/* the physical checks of p (modeling/physical_checks.py, the manifest's physical_checks): per entry",
        "   its lower bound (kind 0: none, 1: >= min, 2: > min, 3: >= min or the rule's -1, 4: 0 or 1),",
        "   each inertia (the index of its 9 row-major entries), ordered pairs p[a] < p[b] (strict) or <=,",
        "   unit axes */",
        f"#define SD_N_INERTIAS {len(checks['inertias'])}",
        f"#define SD_N_ORDERED {len(checks['ordered'])}",
        f"#define SD_N_AXES {len(checks['unit_vectors'])}",
        "extern const double SD_PREFIX(p_min)[SD_NP];",
        "extern const signed char SD_PREFIX(p_min_kind)[SD_NP];",
        "extern const char *const SD_PREFIX(p_names)[SD_NP];",
        "extern const int SD_PREFIX(p_inertias)[SD_N_INERTIAS + 1];",
        "extern const char *const SD_PREFIX(p_inertia_names)[SD_N_INERTIAS + 1];",
        "extern const int SD_PREFIX(p_ordered)[SD_N_ORDERED + 1][3];",
        "extern const int SD_PREFIX(p_axes)[SD_N_AXES + 1];",
    ]


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def physical_check_tables(entry: Mapping[str, Any]) -> list[str]:
    """The physical-check tables (see :func:`physical_check_declarations`); each list ends in a
    sentinel entry (C99 has no empty arrays)."""
    checks = _checks_of(entry)
    names = [q["name"] for q in entry["parameters"]]
    kinds, minima = [], []
    for bound in checks["bounds"]:
        if bound is None:
            kinds.append("0")
            minima.append("0.0")
            continue
        kind = "4" if bound.get("binary") else "3" if "or" in bound else "2" if bound["exclusive"] else "1"
        kinds.append(kind)
        minima.append(repr(float(bound["min"])))
    return [
        "/* the physical checks of p (modeling/physical_checks.py) */",
        "const double SD_PREFIX(p_min)[SD_NP] = {" + ", ".join(minima) + "};",
        "const signed char SD_PREFIX(p_min_kind)[SD_NP] = {" + ", ".join(kinds) + "};",
        "const char *const SD_PREFIX(p_names)[SD_NP] = {", *(f"    {_c_string(n)}," for n in names), "};",
        "const int SD_PREFIX(p_inertias)[SD_N_INERTIAS + 1] = {"
        + ", ".join([*(str(i["start"]) for i in checks["inertias"]), "-1"]) + "};",
        "const char *const SD_PREFIX(p_inertia_names)[SD_N_INERTIAS + 1] = {"
        + ", ".join([*(_c_string(i["name"]) for i in checks["inertias"]), "0"]) + "};",
        "const int SD_PREFIX(p_ordered)[SD_N_ORDERED + 1][3] = {"
        + ", ".join([*(f"{{{o['a']}, {o['b']}, {int(o['strict'])}}}" for o in checks["ordered"]),
                     "{-1, -1, 0}"]) + "};",
        "const int SD_PREFIX(p_axes)[SD_N_AXES + 1] = {"
        + ", ".join([*(str(a["start"]) for a in checks["unit_vectors"]), "-1"]) + "};",
        ""]


def io_positions(entry: Mapping[str, Any]) -> list[str]:
    """``SD_ARG_<FUNCTION>_<INPUT>`` and ``SD_RES_<FUNCTION>_<OUTPUT>`` (positions in arg/res) and
    ``SD_N_RES_<FUNCTION>`` of the functions the core calls, from the manifest's function entries;
    the control laws share one signature (``SD_ARG_LAW_*``, ``SD_RES_LAW_*``)."""
    functions = {f["name"]: f for f in entry["functions"]}
    # every exported law (a fixed-bus model exports them but offers no control mode)
    laws = [m.function for m in CONTROL_MODES if m.function and m.function in functions]
    signatures = {(tuple(i["name"] for i in functions[f]["inputs"]),
                   tuple(o["name"] for o in functions[f]["outputs"])) for f in laws}
    if len(signatures) != 1:
        raise AssertionError(f"the control laws must share one signature: {sorted(signatures)}")
    lines = []
    for tag, fn in [*((f.upper(), f) for f in (*CORE_FUNCTIONS, *_flex_functions(entry))), ("LAW", laws[0])]:
        f = functions[fn]
        lines += [f"#define SD_ARG_{tag}_{c_identifier(i['name'])} {k}" for k, i in enumerate(f["inputs"])]
        lines += [f"#define SD_RES_{tag}_{c_identifier(o['name'])} {k}" for k, o in enumerate(f["outputs"])]
        lines.append(f"#define SD_N_RES_{tag} {len(f['outputs'])}")
    return lines


def _c_double(v: Fraction) -> str:
    return repr(float(v)) if v.denominator == 1 else f"{v.numerator}.0 / {v.denominator}.0"


def tables_source(name: str, entry: Mapping[str, Any]) -> str:
    """``<model>_sim_tables.c``: the control-law table (from the control-mode registry) and the
    fixed-step tableau."""
    by_number = sorted(entry["control_modes"].items(), key=lambda kv: kv[1]["number"])
    laws = [f"    {name}_{m['function']},  /* {mode} */" if m["function"] else f"    0,  /* {mode} */"
            for mode, m in by_number]
    tab = FIXED_STEP_TABLEAU
    rows = []
    for i in range(tab.stages):
        row = [_c_double(tab.a[i][j]) if j < len(tab.a[i]) else "0.0" for j in range(tab.stages)]
        rows.append("    {" + ", ".join(row) + "},")
    return "\n".join([
        f"/* {name}: tables of the simulation core. Generated by solardeploy; do not edit. */",
        '#include "sim_tables.h"', "",
        "const sd_casadi_function SD_PREFIX(control_laws)[SD_N_MODES] = {", *laws, "};", "",
        f"/* {tab.name}: {tab.doc} */",
        "const double SD_PREFIX(fixed_a)[SD_FIXED_STAGES][SD_FIXED_STAGES] = {", *rows, "};",
        "const double SD_PREFIX(fixed_b)[SD_FIXED_STAGES] = {" + ", ".join(_c_double(v) for v in tab.b) + "};",
        "", *physical_check_tables(entry)])
