"""The simulation core's C interface, written once: every public call of ``<model>_sim``, its return
type, parameters and comment. ``<model>_sim.h`` declares them from this table
(``templates/sim.h.j2``), the manifest carries it (``simulation.api``) for the runtime's ctypes
bindings (runtime/native/simulation_library.py), and the FMU layer's call list is the rows marked
``fmu``. The definitions are codegen/sim_core/sim_api.c's (``SD_API(name)``); a test compiles a
program against the header that calls each declared function.

In the table, ``SIM`` stands for the model's handle type ``<model>_sim`` (options and summary are
``SIM_options`` and ``SIM_summary``); in comments ``{sim}`` and ``{up}`` are the model's call prefix
and upper-case name.
"""

from __future__ import annotations

import re
from dataclasses import dataclass


@dataclass(frozen=True)
class CoreCall:
    """One public call: ``returns name(params)`` (its comment: :data:`DOCS`); ``breaks``: the
    parameters that start a continuation line; ``gap``: a blank line first."""

    name: str
    returns: str
    params: tuple[str, ...]
    breaks: tuple[int, ...] = ()
    fmu: bool = False  #: the FMU layer calls it (codegen/fmi/fmu_runtime.c FMU_SIM_<NAME>)
    gap: bool = False

    def declaration(self, sim: str, indent: int = 17) -> str:
        """The C declaration, with ``SIM`` made ``sim`` and the continuation lines indented."""
        head = f"{self.returns}{'' if self.returns.endswith('*') else ' '}{sim}_{self.name}("
        parts: list[str] = []
        for i, param in enumerate(self.params):
            text = param.replace("SIM", sim)
            if i in self.breaks:
                parts[-1] += ","
                parts.append("\n" + " " * indent + text)
            else:
                parts.append((", " if parts else "") + text)
        return head + "".join(parts) + ");"

    def param_types(self) -> list[str]:
        """Each parameter's C type, with ``SIM`` kept (the manifest's form): 'const double *'; none for
        ``(void)``."""
        if self.params == ("void",):
            return []
        return [re.fullmatch(r"(.*?)\s*(\w+)", p)[1] for p in self.params]


def _comment(*lines: str) -> tuple[str, ...]:
    """A C comment of ``lines``: '/* first', ' * next', ..., the last ending ' */'."""
    out = [("/* " if i == 0 else " * ") + line for i, line in enumerate(lines)]
    out[-1] += " */"
    return tuple(out)


#: each call's comment, line by line as the header prints it (in ``_comment``'s frame)
DOCS: dict[str, tuple[str, ...]] = {
    "options_default": (
        'the defaults (see the fields) into *options',
    ),
    "create": (
        'a new handle at t = 0 with parameters p ({up}_SIM_N_P, as {name}_parameters.h) and state',
        'x0 ({up}_SIM_N_X): *out is set on {up}_SIM_OK; msg (may be NULL) says why not otherwise',
    ),
    "advance": (
        'adaptive integration to t_end >= the current time (steps end on t_stop and sample instants',
        "only; the state at t_end comes from the last step's dense output, so the step sequence and",
        'the results do not depend on how the run is cut into calls)',
    ),
    "run": (
        'n_out calls of advance, to t_out[j] (non-decreasing), writing row j of x_out (n_out x N_X)',
        'and of out (n_out x N_OUTPUTS; either may be NULL); stops at the first status other',
        'than OK',
    ),
    "step_fixed": (
        'one fixed step of dt with the fixed-step method (RK4): bounded work (four right-hand sides,',
        'the outputs, no allocation), for real-time use; the step must suit the stiffness',
    ),
    "step_frame": (
        'one frame of dt with the frame method: one ROS34PW2 step (L-stable, linearly implicit, W from',
        'forward differences of the generated dynamics, reused over frames), split into '
        '{up}_SIM_FRAME_SUBSTEPS',
        'substeps where a latch crossing or a stop contact lies in the frame (the latch impacts), each',
        'split again at a located overload or engagement: bounded work, no allocation',
    ),
    "set_torque": (
        "an external torque on the bus (N m, bus axes; added to the control law's) from now on",
    ),
    "set_parameters": (
        'new parameters from now on (the integration restarts at the current time)',
    ),
    "evaluate": (
        'the state derivative (N_X) and the outputs (N_OUTPUTS; quadratures 0, held peaks = the',
        "loads) at the state x, the handle's run unchanged (Model Exchange); either may be NULL",
    ),
    "evaluate_with_quadratures": (
        "the same for y = [x; quadratures] (N_X + N_QUADRATURES): y_dot holds the quadratures' rates",
        'too and out their values (Model Exchange, whose importer integrates the quadratures)',
    ),
    "state": (
        'current time [s] and state x ({up}_SIM_N_X)',
    ),
    "outputs": (
        'the outputs at the current time ({up}_SIM_N_OUTPUTS, blocks {up}_SIM_OUT_*)',
    ),
    "get_summary": (
        'the quantities tracked over the run so far',
    ),
    "cancel": (
        'stop a running advance at its next step (any thread); the handle then reports',
        '{up}_SIM_CANCELLED',
    ),
    "events": (
        'the events so far in time order: up to n of them from index first into t (s), hinge and kind',
        '({up}_SIM_EVENT_*; any may be NULL); returns how many the handle holds (negative: a bad',
        'handle or argument)',
    ),
    "latch_indicators": (
        'Model Exchange: the N_EVENT_INDICATORS event indicators at the state x with its outputs out',
        "({sim}_evaluate's), 5 per hinge: theta - x2 (1 once a pawl engaged), restoring torque -",
        'hold torque (-1 while the pawl cannot fail), and the stop contacts, kinks of the right-hand',
        'side: theta - x3 (1 until the hinge engaged), x4 - theta, theta - stowed stop angle',
    ),
    "latch_update": (
        "Model Exchange: at the importer's event at time t and state x (outputs out), the latch states",
        'that changed (engagement, fall-back and re-latch under the paper law, overload; logged as',
        'events, with the stop contacts that began or ended); returns how many latch states changed',
        '(negative: a bad handle or argument)',
    ),
    "message": (
        "the message of the last failure or refusal ('' if none)",
    ),
    "progress": (
        'the time of the last accepted step: a live progress value for another thread',
    ),
    "size": (
        "bytes of a handle: {sim}_copy copies one handle's whole state into another of the same",
        "model (the FMU's get/set state); both must be valid handles",
    ),
    "series": (
        'the derived series of n states x (n x N_X): attitude error from quat_ref (n x 3),',
        'energies (n each), momenta (n x 3 each) and drive / cable-loop torques (n x N_HINGES',
        'each)',
    ),
}

CORE_API: tuple[CoreCall, ...] = (
    CoreCall("options_default", "void", ("SIM_options *options",), fmu=True),
    CoreCall("create", "int", ("const double *p", "const double *x0", "const SIM_options *options",
                               "SIM **out", "char *msg", "int msg_len"), breaks=(4,), fmu=True),
    CoreCall("advance", "int", ("SIM *sim", "double t_end"), fmu=True),
    CoreCall("run", "int", ("SIM *sim", "int n_out", "const double *t_out", "double *x_out", "double *out")),
    CoreCall("step_fixed", "int", ("SIM *sim", "double dt")),
    CoreCall("step_frame", "int", ("SIM *sim", "double dt")),
    CoreCall("set_torque", "int", ("SIM *sim", "const double *tau"), fmu=True),
    CoreCall("set_parameters", "int", ("SIM *sim", "const double *p"), fmu=True),
    CoreCall("evaluate", "int", ("SIM *sim", "const double *x", "double *x_dot", "double *out"), fmu=True),
    CoreCall("evaluate_with_quadratures", "int", ("SIM *sim", "const double *y", "double *y_dot",
                                                  "double *out"), fmu=True),
    CoreCall("state", "int", ("const SIM *sim", "double *t", "double *x"), fmu=True),
    CoreCall("outputs", "int", ("const SIM *sim", "double *out"), fmu=True),
    CoreCall("get_summary", "int", ("const SIM *sim", "SIM_summary *summary")),
    CoreCall("cancel", "void", ("SIM *sim",)),
    CoreCall("events", "int", ("const SIM *sim", "int first", "int n", "double *t", "int *hinge", "int *kind")),
    CoreCall("latch_indicators", "int", ("const SIM *sim", "const double *x", "const double *out", "double *g"),
             fmu=True),
    CoreCall("latch_update", "int", ("SIM *sim", "double t", "const double *x", "const double *out"), fmu=True),
    CoreCall("message", "const char *", ("const SIM *sim",), fmu=True),
    CoreCall("progress", "double", ("const SIM *sim",)),
    CoreCall("size", "unsigned long", ("void",), fmu=True),
    CoreCall("copy", "int", ("SIM *to", "const SIM *from"), fmu=True),
    CoreCall("free", "void", ("SIM *sim",), fmu=True),
    CoreCall("series", "int", ("int n", "const double *x", "const double *p", "const double *quat_ref",
                               "double *err", "double *kinetic", "double *potential", "double *linear",
                               "double *angular", "double *drive", "double *cable_loop", "char *msg",
                               "int msg_len"), breaks=(5, 9), gap=True),
)


def api_entry() -> list[dict[str, object]]:
    """The manifest's ``simulation.api``: each call's name, return type and parameter types (``SIM``
    for the handle type), what the runtime binds with ctypes."""
    return [{"name": c.name, "returns": c.returns, "params": c.param_types()} for c in CORE_API]


def header_calls(sim: str, up: str, name: str) -> list[dict[str, object]]:
    """What ``templates/sim.h.j2`` prints for each call: its comment lines and declaration."""
    def filled(line: str) -> str:
        return line.replace("{sim}", sim).replace("{up}", up).replace("{name}", name)
    return [{"doc": [filled(d) for d in _comment(*DOCS[c.name])] if c.name in DOCS else [],
             "declaration": c.declaration(sim), "gap": c.gap} for c in CORE_API]
