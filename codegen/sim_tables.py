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
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

from solardeploy.codegen.core_api import api_entry, header_calls
from solardeploy.codegen.templates import c_double, c_identifier, render
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.modeling.name_tables import CONTROL_MODES, FIXED_STEP_RANGE, INTEGRATOR_METHODS, method_list
from solardeploy.modeling.results import QUADRATURES, TimeSeries, core_outputs, quadrature_columns

#: bumped whenever the core's C API or the layout of its structs changes
CORE_VERSION = 6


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
class CField:
    """One field of a C struct: C type, name, count (an int or 'hinges'), unit, doc."""

    ctype: str
    name: str
    count: int | str
    unit: str
    doc: str

    def size(self, n_hinges: int) -> int:
        return n_hinges if self.count == "hinges" else int(self.count)


#: <model>_sim_options: what <model>_sim_options_default sets is in the doc
OPTION_FIELDS: tuple[CField, ...] = (
    CField("double", "rtol", 1, "1", "relative tolerance of the adaptive mode (default 1e-6)"),
    CField("double", "atol", 1, "SI", "absolute tolerance (default 1e-8)"),
    CField("double", "h_init", 1, "s", "first step (default 1e-4)"),
    CField("double", "h_max", 1, "s", "largest step (default 0.05)"),
    CField("double", "h_min", 1, "s", "smallest step: below it the run fails (default 1e-12)"),
    CField("double", "t_stop", 1, "s", "no step passes this time (default: none, HUGE_VAL)"),
    CField("double", "sample_time", 1, "s", "0: continuous control; > 0: the law is sampled and held"),
    CField("long", "max_steps", 1, "1", "accepted steps of the whole run at most (default 5e6)"),
    CField("long", "max_steps_per_call", 1, "1",
          "accepted steps of one advance call at most, then status budget (default 0: no limit)"),
    CField("int", "control_mode", 1, "1", "a <MODEL>_SIM_CONTROL_* number (default none)"),
    CField("int", "method", 1, "1", "a <MODEL>_SIM_METHOD_* number (default auto)"),
    CField("double", "fixed_step", 1, "s", "the step of the fixed methods rk4 and frame (advance takes them; "
          "default 0: unset)"),
    CField("int", "energy_outputs", 1, "1",
          "1: energies and momenta in the outputs (default); 0: left 0 (one evaluation less per output)"),
    CField("int", "error_control", 1, "1",
          "the adaptive methods' error norm: 0 every state and the scalar quadratures (default); 1 not "
          "the rates (positions, internal states, quadratures: as ADAMS' GSTIFF/I3; fewer steps, the "
          "loads less accurate)"),
)


def summary_fields() -> tuple[CField, ...]:
    """<model>_sim_summary: what the run tracked over every accepted step."""
    return (
        CField("long", "steps", 1, "1", "accepted steps"),
        CField("long", "rejected", 1, "1", "rejected step attempts"),
        CField("long", "evaluations", 1, "1", "right-hand sides (W differences included)"),
        CField("long", "steps_stiff", 1, "1", "accepted steps taken by ROS34PW2"),
        CField("long", "jacobians", 1, "1", "W matrices formed"),
        CField("long", "switches", 1, "1", "method changes of the auto mode"),
        CField("double", "latch_time", "hinges", "s",
               "first crossing of the latch engagement angle, -1: never"),
        CField("double", "min_margin", "hinges", "rad", "min of theta - release angle after latching"),
        CField("double", "overload_time", "hinges", "s",
              "when the hinge's pawl failed (latch.hold_torque), -1: never"),
        CField("long", "events", 1, "1", "events located so far (the handle keeps the first SD_MAX_EVENTS)"),
        CField("double", "peak_error", 3, "rad", "max |e_i| of the attitude error, per axis"),
        CField("double", "peak_radial", "hinges", "N", "max |F_r|, refined between steps on the dense output"),
        CField("double", "peak_axial", "hinges", "N", "max |F_a|"),
        CField("double", "peak_bending", "hinges", "N*m", "max |M_b|"),
        CField("double", "peak_friction_residual", 1, "1", "largest friction-loop residual of a step end"),
        CField("double", "fail_t", 1, "s", "time of the failure (status failed or cancelled)"),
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
        "api": api_entry(),
        "status": {k: v[0] for k, v in STATUS.items()},
        "fixed_step": FIXED_STEP_TABLEAU.as_floats(),
        "options": [[f.ctype, f.name, f.size(n_h)] for f in OPTION_FIELDS],
        "summary": [[f.ctype, f.name, f.size(n_h)] for f in summary_fields()],
        "outputs": [{"name": s.name, "offset": output_offsets(n_h, slots)[s.name][0], "size": s.size(n_h),
                     "unit": s.unit, "doc": s.doc} for s in slots],
        "n_outputs": n_outputs(n_h, slots),
    }


def _struct_fields(fields: tuple[CField, ...], n_h: int) -> list[dict[str, str]]:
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
        calls=header_calls(sim, c_identifier(name), name),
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

    # the step-size control's components, a leading run of y: x and the scalar quadratures (the
    # per-hinge ones, last, feed nothing back); on rigid panels not the structural damping work, the
    # last scalar, identically zero there
    scalars = [q.name for q in QUADRATURES if not q.per_hinge]
    if [q.name for q in QUADRATURES[:len(scalars)]] != scalars or scalars[-1] != "structural_damping_work":
        raise AssertionError("QUADRATURES: the scalars first, structural_damping_work the last of them")
    modes = sorted(m["number"] for m in entry["control_modes"].values())
    if modes != list(range(len(modes))):
        raise AssertionError("control modes must be numbered 0..n-1")
    spec = ModelSpec.from_entry(entry)
    flexible = bool(_flex_functions(entry))
    used = core_functions(entry)
    # the rates (error_control 1 leaves them out of the error norm): v, omega, theta_dot and the
    # flexible joints' rates, one run of x
    blocks = entry["state_blocks"]
    rates = [blocks[b] for b in ("v", "omega", "theta_dot", "flex_rate") if b in blocks]
    rates = [b for b in rates if b["stop"] > b["start"]]
    if any(a["stop"] != b["start"] for a, b in itertools.pairwise(rates)):
        raise AssertionError("the rate blocks of x must be one run (modeling/model_spec.py BLOCKS)")
    return render(
        "sim_tables.h", name=name, up=up, state_blocks=entry["state_blocks"], quadratures=quadrature_table(n_h),
        n_error=len(entry["state"]) + len(scalars) - (0 if flexible else 1),
        rates=(rates[0]["start"], rates[-1]["stop"]),
        outputs=[s.name for s in entry_outputs(entry)], status=list(STATUS), events=list(EVENTS),
        methods=INTEGRATOR_METHODS.entries, fixed_methods=[m for m in INTEGRATOR_METHODS if m.fixed_step],
        method_names=method_list(), fixed_step_range=FIXED_STEP_RANGE,
        p={"axes": contiguous("hinges.axes", n_h, 3), "deployed": contiguous("hinges.deployed_angle", n_h),
           "latch_on": names.index("latch.x2_offset"), "latch_off": names.index("latch.x1_offset"),
           "x3": names.index("latch.x3_offset"), "x4": names.index("latch.x4_offset"),
           "latch_model": names.index("latch.model"), "hold": contiguous("latch.hold_torque", n_h),
           "engaged": contiguous("latch.engaged", n_h), "overloaded": contiguous("latch.overloaded", n_h),
           "stowed": contiguous("hinges.stowed_angle", n_h),
           "stowed_offset": names.index("stowed_stop.offset")},
        max_events=MAX_EVENTS, indicators_per_hinge=EVENT_INDICATORS_PER_HINGE, frame_substeps=FRAME_SUBSTEPS,
        frame_w_age=FRAME_W_AGE,
        work_sizes={size: max(sizes[f][f"sz_{size}"] for f in used) + 1  # +1: no zero-length arrays
                    for size in ("arg", "res", "iw", "w")},
        called=[*CORE_FUNCTIONS, *_flex_functions(entry)],
        panels=spec.structure.n_panels if flexible else 0,  # the core's panel series (sim_observers.c)
        panel_sections=spec.structure.n_panels * (spec.flex_joints + 1),
        io=io_functions(entry), n_modes=len(modes), fixed_stages=FIXED_STEP_TABLEAU.stages,
        checks=entry["physical_checks"])


def io_functions(entry: Mapping[str, Any]) -> list[tuple[str, Mapping[str, Any]]]:
    """(tag, manifest function entry) of the functions the core calls, for ``SD_ARG_<TAG>_<INPUT>``
    and ``SD_RES_<TAG>_<OUTPUT>`` (positions in arg/res) and ``SD_N_RES_<TAG>``; the control laws
    share one signature (tag ``LAW``)."""
    functions = {f["name"]: f for f in entry["functions"]}
    # every exported law (a fixed-bus model exports them but offers no control mode)
    laws = [m.function for m in CONTROL_MODES if m.function and m.function in functions]
    signatures = {(tuple(i["name"] for i in functions[f]["inputs"]),
                   tuple(o["name"] for o in functions[f]["outputs"])) for f in laws}
    if len(signatures) != 1:
        raise AssertionError(f"the control laws must share one signature: {sorted(signatures)}")
    return [(tag, functions[fn]) for tag, fn in
            [*((f.upper(), f) for f in (*CORE_FUNCTIONS, *_flex_functions(entry))), ("LAW", laws[0])]]


def _c_double(v: Fraction) -> str:
    return repr(float(v)) if v.denominator == 1 else f"{v.numerator}.0 / {v.denominator}.0"


def tables_source(name: str, entry: Mapping[str, Any]) -> str:
    """``<model>_sim_tables.c``: the control-law table (from the control-mode registry), the
    fixed-step tableau, the parameters' checks and names, and the names of y = [x; quadratures]."""
    checks = entry["physical_checks"]
    kinds, minima = [], []
    for bound in checks["bounds"]:  # kind 0: none, 1: >= min, 2: > min, 3: >= min or the rule's -1, 4: 0 or 1
        if bound is None:
            kinds.append("0")
            minima.append("0.0")
            continue
        kind = "4" if bound.get("binary") else "3" if "or" in bound else "2" if bound["exclusive"] else "1"
        kinds.append(kind)
        minima.append(c_double(bound["min"]))
    tab = FIXED_STEP_TABLEAU
    return render(
        "sim_tables.c", name=name,
        control_modes=sorted(entry["control_modes"].items(), key=lambda kv: kv[1]["number"]),
        tableau=tab, tableau_b=[_c_double(v) for v in tab.b],
        tableau_a=[[_c_double(tab.a[i][j]) if j < len(tab.a[i]) else "0.0" for j in range(tab.stages)]
                   for i in range(tab.stages)],
        kinds=kinds, minima=minima, names=[q["name"] for q in entry["parameters"]], checks=checks,
        y_names=[s["name"] for s in entry["state"]] + [q["name"] for q in entry["simulation"]["quadratures"]])
