"""The results table: every result solardeploy reports, once, with its unit, its shape and where
it comes from. Everything that names a result derives from here:

- :data:`TIME_SERIES`: what a run gives at every output time. Those of ``source = "core"`` are the
  simulation core's output slots, in order (``<model>_sim_outputs``, the C header's
  ``<MODEL>_SIM_OUT_*`` constants, the FMU's output variables, codegen/sim_tables.py); the
  runtime's :class:`~solardeploy.runtime.integrate.Trajectory` names its variables after them, and
  those with ``csv`` set are the trajectory CSV/npz columns after the state.
- :class:`RunSummary`: one run's summary (``summary.json``, the console table, the report): a
  typed dataclass whose fields carry their unit, shape and serialised name (today's keys, units
  in the suffix, so user scripts keep working); :data:`SUMMARY_VALUES` is its table.
- :data:`OUTCOMES`: the Monte Carlo outcomes of a run (``runs.csv``, ``runs.jsonl``,
  ``statistics.json``), each a function of the run's summary.

Plain tables: nothing here imports SymPy or CasADi.
"""

# ruff: noqa: RUF009  (RunSummary's defaults are dataclasses.field calls, made by _value)
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from solardeploy.modeling.checks import MAX_WINGS


@dataclass(frozen=True)
class Quadrature:
    """An integral the core accumulates beside the state (one of its extra states, or one per hinge
    with ``per_hinge``)."""

    name: str
    unit: str
    doc: str
    per_hinge: bool = False  #: one integral per hinge, named ``name[k]``

    def columns(self, n_hinges: int) -> list[str]:
        """Its entries' names: ``name``, or ``name[k]`` per hinge."""
        return [f"{self.name}[{k}]" for k in range(n_hinges)] if self.per_hinge else [self.name]


#: column order of the core's quadratures (the time series ``quadratures``, the trajectory's
#: columns after the outputs)
QUADRATURES: tuple[Quadrature, ...] = (
    Quadrature("friction_work", "J", "integral of sum_k tau_friction_k theta_dot_k (on the rig, plus the "
                                     "offload supports' friction power)"),
    Quadrature("latch_work", "J", "integral of sum_k tau_latch_k theta_dot_k"),
    Quadrature("control_work", "J", "integral of tau_c . omega"),
    Quadrature("control_abs_integral", "N*m*s", "integral of |tau_c|_1"),
    Quadrature("control_square_integral", "N^2*m^2*s", "integral of |tau_c|^2"),
    Quadrature("control_abs_power_integral", "J", "integral of |tau_c . omega|"),
    Quadrature("error_square_integral", "rad^2*s", "integral of |e|^2 (attitude error)"),
    Quadrature("error_eighth_power_integral", "rad^8*s", "integral of |e|^8"),
    Quadrature("structural_damping_work", "J",
               "integral of the flexible panels' damper power, -sum c q_dot^2 (0 for rigid panels)"),
    # per hinge, after the scalars; the core's step-size control leaves them out (they feed nothing back)
    Quadrature("latch_impulse", "N*m*s",
               "integral of tau_latch_k: the latch's angular impulse on the child since the start (it "
               "grows only in a stop contact, so its change over a contact is that impact's impulse)",
               per_hinge=True),
)


def quadrature_columns(n_hinges: int) -> list[tuple[str, str]]:
    """The core's quadratures' entries (name, unit) in column order, for ``n_hinges`` hinges."""
    return [(name, q.unit) for q in QUADRATURES for name in q.columns(n_hinges)]


@dataclass(frozen=True)
class TimeSeries:
    """A result at every output time: ``count`` entries per sample (1, 3 axes, one per hinge
    ("hinges"), six per hinge ("wrench": [F; M] hinge by hinge) or one per quadrature)."""

    name: str
    count: int | str
    unit: str
    doc: str
    source: str = "core"  #: "core": an output slot of the simulation core
    csv: bool = True  #: a column block of the trajectory CSV/npz
    #: the field of the core's run summary (<model>_sim_summary) that holds its largest |value| over
    #: every accepted step (refined between steps where the core does), if it tracks one
    step_peak: str | None = None

    def size(self, n_hinges: int) -> int:
        if self.count == "hinges":
            return n_hinges
        if self.count == "wrench":
            return 6 * n_hinges
        if self.count == "quadratures":
            return len(quadrature_columns(n_hinges))
        return int(self.count)

    def columns(self, n_hinges: int) -> list[tuple[str, str]]:
        """Its entries' (name, unit): ``name`` for one, ``name[i]`` for several; the quadratures by
        their own names and units."""
        if self.count == "quadratures":
            return quadrature_columns(n_hinges)
        if self.count == 1:
            return [(self.name, self.unit)]
        return [(f"{self.name}[{i}]", self.unit) for i in range(self.size(n_hinges))]


#: the outputs at the current time, in the core's order (adding one here adds it to the C core's
#: output vector, the header, the FMU, the trajectory and, with csv, the CSV)
TIME_SERIES: tuple[TimeSeries, ...] = (
    TimeSeries("e", 3, "rad", "attitude error rotation vector from the start attitude, bus axes",
               step_peak="peak_error"),
    TimeSeries("tau_c", 3, "N*m", "control torque on the bus (law + external input), bus axes"),
    TimeSeries("tau_friction", "hinges", "N*m", "hinge friction torque on the child"),
    TimeSeries("tau_latch", "hinges", "N*m", "latch torque on the child"),
    TimeSeries("radial_load", "hinges", "N", "|F_r|, hinge radial load", step_peak="peak_radial"),
    TimeSeries("axial_load", "hinges", "N", "|F_a|, hinge axial load", step_peak="peak_axial"),
    TimeSeries("bending_moment", "hinges", "N*m", "|M_b|, hinge bending moment", step_peak="peak_bending"),
    TimeSeries("radial_load_peak", "hinges", "N",
               "largest |F_r| since the previous output time (every step and refined peak between)"),
    TimeSeries("axial_load_peak", "hinges", "N", "largest |F_a| since the previous output time"),
    TimeSeries("bending_moment_peak", "hinges", "N*m", "largest |M_b| since the previous output time"),
    TimeSeries("kinetic_energy", 1, "J", "kinetic energy"),
    TimeSeries("potential_energy", 1, "J", "potential energy (drive springs, cable loops)"),
    TimeSeries("linear_momentum", 3, "kg*m/s", "linear momentum, N axes"),
    TimeSeries("angular_momentum", 3, "kg*m^2/s", "angular momentum about the system CoM, N axes"),
    TimeSeries("friction_residual", 1, "1", "relative residual of the friction loop", csv=False),
    TimeSeries("latch_time", "hinges", "s", "first latch engagement of the hinge, -1 until it latched",
               csv=False),
    TimeSeries("latch_engaged", "hinges", "1",
               "1 while the hinge's latch holds: latch.model pawl, from its engagement until an overload; "
               "paper, while theta is at or above x2 after an engagement"),
    TimeSeries("quadratures", "quadratures", "see quadratures", "the quadratures, in QUADRATURES order"),
    TimeSeries("wrench", "wrench", "N, N*m", "[F; M] parent on child at hinge k, child axes (6 per hinge)",
               csv=False),
)


#: the outputs of a model with flexible panels, after TIME_SERIES' (counts per panel, or per panel
#: section: its root, then each of its M flexible joints; panel by panel over every wing)
PANEL_SERIES: tuple[TimeSeries, ...] = (
    TimeSeries("panel_bending_moment", "panel_sections", "N*m",
               "out-of-plane bending moment the inboard part exerts on the outboard one, about the axis "
               "parallel to a_k: at the panel root (the hinge), then at each flexible joint (not the hinge's "
               "bending_moment |M_b|, which is normal to a_k)"),
    TimeSeries("panel_torsion_moment", "panel_sections", "N*m",
               "torsion moment about the span axis, same sections"),
    TimeSeries("panel_tip_deflection", "panels", "m", "the panel tip's out-of-plane displacement from the "
               "straight panel (along a_k x span), root piece axes"),
    TimeSeries("panel_tip_twist", "panels", "rad", "the tip's rotation about the span relative to the root"),
    TimeSeries("panel_bending_moment_peak", "panel_sections", "N*m",
               "largest |panel_bending_moment| since the previous output time (every step end)"),
    TimeSeries("panel_torsion_moment_peak", "panel_sections", "N*m",
               "largest |panel_torsion_moment| since then"),
    TimeSeries("panel_tip_deflection_peak", "panels", "m", "largest |panel_tip_deflection| since then"),
    TimeSeries("panel_tip_twist_peak", "panels", "rad", "largest |panel_tip_twist| since then"),
)


def core_outputs(panels: int = 0, flex_joints: int = 0) -> tuple[TimeSeries, ...]:
    """The core's output slots, in order, for a model with ``panels`` panels (every wing) of
    ``flex_joints`` flexible joints each (0: rigid, no panel series). The table is read at call
    time, here and below, so that a table extended by a test reaches the generator and the runtime."""
    rigid = tuple(s for s in TIME_SERIES if s.source == "core")
    if not flex_joints:
        return rigid
    counts = {"panels": panels, "panel_sections": panels * (flex_joints + 1)}
    return rigid + tuple(dataclasses.replace(s, count=counts[str(s.count)]) for s in PANEL_SERIES)


def time_series(name: str) -> TimeSeries:
    """The table row of ``name`` (KeyError naming the known ones)."""
    for s in TIME_SERIES + PANEL_SERIES:
        if s.name == name:
            return s
    raise KeyError(f"no time series {name!r}: known {', '.join(s.name for s in TIME_SERIES + PANEL_SERIES)}")


# -- one run's summary --------------------------------------------------------------------------

#: where a summary value applies: every run, a free bus's (its motion and control; summary.json
#: holds them for a clamped bus too, as zeros), a clamped bus's (the rig), two or more wings', a
#: run with motorization margins
SECTIONS = ("run", "bus", "rig", "wings", "margins", "flex")
#: the JSON kinds of a summary value
KINDS = ("number_or_null", "numbers", "integer", "count", "boolean", "string_or_null", "objects")


def _value(unit: str, doc: str, kind: str, *, key: str | None = None, per: str | None = None,
           section: str = "run", required: bool = True, peak_of: str | None = None) -> Any:
    """A field of :class:`RunSummary` with its table entry in the metadata: unit, doc, JSON kind,
    serialised key (default: the field's name), per ("hinges", "axes", "wings" for a list),
    section, whether summary.json must hold it, and for a peak the time series it is the largest
    |value| of (over the samples and the core's step peak; rad shown in deg)."""
    meta = {"unit": unit, "doc": doc, "kind": kind, "key": key, "per": per, "section": section,
            "peak_of": peak_of, "required": required and section in ("run", "bus")}
    always = section in ("run", "bus") and required
    return field(metadata=meta) if always else field(default=None, metadata=meta)


@dataclass(frozen=True)
class SummaryValue:
    """One row of :data:`SUMMARY_VALUES` (a field of :class:`RunSummary`)."""

    name: str  #: the field's name (the quantity, no unit)
    key: str  #: its name in summary.json
    unit: str
    doc: str
    kind: str
    per: str | None
    section: str
    required: bool
    peak_of: str | None  #: the time series it is the peak of (computed from the table alone)


@dataclass(frozen=True, kw_only=True)
class RunSummary:
    """One run's summary: latch, attitude, bus, loads, works, integrator counts and (with the
    margins configuration) the motorization ratios. Units and serialised names are the fields'
    metadata (:data:`SUMMARY_VALUES`); :meth:`to_json` and :meth:`from_json` are its one mapping to
    summary.json."""

    first_latch_time: list = _value("s", "first latch engagement per hinge (null: never)", "numbers",
                                    key="first_latch_time_s", per="hinges")
    all_latched_and_stay_latched: bool = _value("1", "every hinge latched and stayed latched", "boolean")
    latch_failures: list = _value("1", "each hinge that never latched or fell back: what, when, where",
                                  "objects", required=False)
    latch_failure: str | None = _value("1", "the latch failures in a sentence (null: none)", "string_or_null",
                                       required=False)
    latch_model: str | None = _value("1", "the latch law of the run (latch.model: pawl or paper)",
                                     "string_or_null", required=False)
    latch_outcomes: list | None = _value("1", "per hinge: engaged at, held / overloaded at / never engaged "
                                         "(stalled at, stopped moving at) / fell back and re-latched at",
                                         "objects", required=False)
    events: list | None = _value("1", "the located latch events: time, hinge, event (events.csv)", "objects",
                                 required=False)
    deployment_time: float | None = _value("s", "the last hinge's first latch (null: one never latched)",
                                           "number_or_null", key="deployment_time_s")
    latch_up_rate: list | None = _value("deg/s", "per hinge: its rate at its first latch engagement (null: "
                                        "never engaged), interpolated from the samples beside it", "numbers",
                                        key="latch_up_rate_deg_s", per="hinges", required=False)
    peak_attitude: list = _value("deg", "largest |e_i| per bus axis over every accepted step", "numbers",
                                 key="peak_attitude_deg", per="axes", section="bus",
                                 peak_of="e")
    final_attitude: list = _value("deg", "attitude error at the end, per bus axis", "numbers",
                                  key="final_attitude_deg", per="axes", section="bus")
    settling_time: float | None = _value("s", "from when |e| stays within the settling band (null: not by "
                                         "the end)", "number_or_null", key="settling_time_s", section="bus")
    final_bus_position_drift: float = _value("m", "bus CoM's distance from its start at the end: its recoil as "
                                             "the array's mass moves", "number_or_null",
                                             key="final_bus_position_drift_m", section="bus")
    max_bus_position_drift: float = _value("m", "largest distance of the bus CoM from its start (recoil)",
                                           "number_or_null", key="max_bus_position_drift_m", section="bus")
    peak_radial_load: list = _value("N", "largest |F_r| per hinge (samples and the core's peak hold)",
                                    "numbers", key="peak_radial_load_N", per="hinges", peak_of="radial_load")
    peak_axial_load: list = _value("N", "largest |F_a| per hinge", "numbers", key="peak_axial_load_N",
                                   per="hinges", peak_of="axial_load")
    peak_bending_moment: list = _value("N*m", "largest |M_b| per hinge", "numbers",
                                       key="peak_bending_moment_Nm", per="hinges", peak_of="bending_moment")
    friction_work: float = _value("J", "integral of sum_k tau_friction_k theta_dot_k", "number_or_null",
                                  key="friction_work_J")
    latch_work: float = _value("J", "integral of sum_k tau_latch_k theta_dot_k", "number_or_null",
                               key="latch_work_J")
    control_work: float | None = _value("J", "integral of tau_c . omega", "number_or_null",
                                        key="control_work_J", section="bus", required=False)
    control_abs_integral: float = _value("N*m*s", "integral of |tau_c|_1", "number_or_null",
                                         key="control_abs_integral_Nms", section="bus")
    control_square_integral: float = _value("N^2*m^2*s", "integral of |tau_c|^2", "number_or_null",
                                            key="control_square_integral_N2m2s", section="bus")
    control_abs_power_integral: float = _value("J", "integral of |tau_c . omega|", "number_or_null",
                                               key="control_abs_power_integral_J", section="bus")
    peak_friction_residual: float | None = _value("1", "largest friction-loop residual of a step end",
                                                  "number_or_null", required=False)
    hinges: int = _value("1", "hinges of the array", "count")
    bus_fixed: bool | None = _value("1", "the bus is clamped (a ground test)", "boolean", required=False)
    wings: int | None = _value("1", "wings on the bus", "count", required=False)
    wing_deployment_time: list | None = _value("s", "per wing: its last hinge's first latch (null: never)",
                                               "numbers", key="wing_deployment_time_s", per="wings",
                                               section="wings")
    wing_deployment_spread: float | None = _value("s", "spread of the wings' deployment times",
                                                  "number_or_null", key="wing_deployment_spread_s",
                                                  section="wings")
    wing_latch_spread: float | None = _value("s", "largest spread of corresponding hinges' latch times",
                                             "number_or_null", key="wing_latch_spread_s", section="wings")
    rig_peak_force: float | None = _value("N", "largest |F| a wing root puts on the rig", "number_or_null",
                                          key="rig_peak_force_N", section="rig")
    rig_peak_moment: float | None = _value("N*m", "largest |M| a wing root puts on the rig", "number_or_null",
                                           key="rig_peak_moment_Nm", section="rig")
    rig_root_peak_force: list | None = _value("N", "per wing root: the largest |F| it puts on the rig",
                                              "numbers", key="rig_root_peak_force_N", per="wings",
                                              section="rig", required=False)
    rig_total_peak_force: float | None = _value("N", "largest |F| of the whole load on the rig (every wing "
                                                "root's force, in bus axes, summed; sampled)", "number_or_null",
                                                key="rig_total_peak_force_N", section="rig", required=False)
    rig_total_peak_moment: float | None = _value("N*m", "largest |M| of the whole load on the rig about "
                                                 "the bus origin (the roots' moments and their forces' "
                                                 "moments; sampled)", "number_or_null",
                                                 key="rig_total_peak_moment_Nm", section="rig", required=False)
    integrator_steps: int = _value("1", "accepted steps", "integer")
    rejected_steps: int = _value("1", "rejected step attempts", "integer")
    function_evaluations: int | None = _value("1", "right-hand sides", "integer", required=False)
    ros34pw2_steps: int = _value("1", "accepted steps taken by ROS34PW2", "integer")
    w_matrices: int = _value("1", "W matrices formed", "integer")
    wall_time: float = _value("s", "wall time of the integration", "number_or_null", key="wall_time_s")
    peak_panel_root_bending_moment: list | None = _value(
        "N*m", "per panel: largest |out-of-plane bending moment| at its root (about the axis parallel to a_k)",
        "numbers", key="peak_panel_root_bending_moment_Nm", per="panels", section="flex")
    peak_panel_root_torsion_moment: list | None = _value(
        "N*m", "per panel: largest |torsion moment| at its root", "numbers",
        key="peak_panel_root_torsion_moment_Nm", per="panels", section="flex")
    peak_panel_joint_bending_moment: list | None = _value(
        "N*m", "per panel: largest |out-of-plane bending moment| at its flexible joints", "numbers",
        key="peak_panel_joint_bending_moment_Nm", per="panels", section="flex")
    peak_panel_joint_torsion_moment: list | None = _value(
        "N*m", "per panel: largest |torsion moment| at its flexible joints", "numbers",
        key="peak_panel_joint_torsion_moment_Nm", per="panels", section="flex")
    peak_panel_tip_deflection: list | None = _value("m", "per panel: largest |out-of-plane tip deflection|",
                                                    "numbers", key="peak_panel_tip_deflection_m", per="panels",
                                                    section="flex")
    peak_panel_tip_twist: list | None = _value("deg", "per panel: largest |tip twist|", "numbers",
                                               key="peak_panel_tip_twist_deg", per="panels", section="flex")
    flex_joints: int | None = _value("1", "flexible joints per panel (panel.flex.joints)", "count",
                                     section="flex")
    structural_damping_work: float | None = _value("J", "integral of the flexible panels' damper power "
                                                   "(-sum c q_dot^2)", "number_or_null",
                                                   key="structural_damping_work_J", section="flex")
    min_motorization_ratio: list | None = _value("1", "smallest simulated motorization ratio per hinge",
                                                 "numbers", per="hinges", section="margins")
    min_motorization_at: list | None = _value("deg", "hinge angle of that minimum", "numbers",
                                              key="min_motorization_at_deg", per="hinges", section="margins")
    min_motorization_at_travel_fraction: list | None = _value("1", "travel fraction of that minimum",
                                                              "numbers", per="hinges", section="margins")
    required_motorization_ratio: float | None = _value("1", "the required ratio (margins.required_ratio)",
                                                       "number_or_null", section="margins")
    motorization_ok: bool | None = _value("1", "every simulated ratio meets the requirement", "boolean",
                                          section="margins")
    static_motorization_ratio: list | None = _value("1", "quasi-static (ECSS) motorization ratio per hinge",
                                                    "numbers", per="hinges", section="margins")
    static_motorization_ok: bool | None = _value("1", "every static ratio meets the requirement", "boolean",
                                                 section="margins")

    def sections(self) -> set[str]:
        """The sections this run has (a clamped bus: the rig, no bus motion; two wings: wings)."""
        out = {"run", "rig" if self.bus_fixed else "bus"}
        if (self.wings or 1) > 1:
            out.add("wings")
        if self.min_motorization_ratio is not None:
            out.add("margins")
        if self.flex_joints:
            out.add("flex")
        return out

    def to_json(self) -> dict[str, Any]:
        """Its summary.json object: every value of its sections, under its serialised key."""
        have = self.sections() | {"bus"}
        return {v.key: getattr(self, v.name) for v in summary_values(type(self)) if v.section in have}

    def __getitem__(self, key: str) -> Any:
        """A value by its summary.json key (``s["peak_radial_load_N"]``, as scripts that read the
        file do); KeyError for a key the run does not have."""
        return self.to_json()[key]

    def get(self, key: str, default: Any = None) -> Any:
        return self.to_json().get(key, default)

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> RunSummary:
        """The summary a summary.json object holds (KeyError naming a required key it lacks)."""
        values = {}
        for v in summary_values(cls):
            if v.key in data:
                values[v.name] = data[v.key]
            elif v.required:
                raise KeyError(f"summary: no {v.key!r}")
        return cls(**values)

    def replace(self, **changes: Any) -> RunSummary:
        return dataclasses.replace(self, **changes)


def summary_values(cls: type | None = None) -> tuple[SummaryValue, ...]:
    """The table of a summary class (default :class:`RunSummary`, as this module holds it at call
    time), field by field."""
    out = []
    for f in dataclasses.fields(cls or RunSummary):
        m = f.metadata
        out.append(SummaryValue(f.name, m["key"] or f.name, m["unit"], m["doc"], m["kind"], m["per"],
                                m["section"], m["required"], m["peak_of"]))
    return tuple(out)


#: the table of :class:`RunSummary`, field by field
SUMMARY_VALUES: tuple[SummaryValue, ...] = summary_values()


def summary_value(name: str) -> SummaryValue:
    """The table row of a summary field (its name, not its serialised key)."""
    for v in SUMMARY_VALUES:
        if v.name == name:
            return v
    raise KeyError(f"no summary value {name!r}")


# -- Monte Carlo outcomes ----------------------------------------------------------------------



@dataclass(frozen=True)
class Outcome:
    """A Monte Carlo outcome of one run: a number (or one per hinge) from its summary."""

    name: str
    unit: str
    of: Callable[[RunSummary], Any]
    per_hinge: bool = False
    doc: str = ""


def _nan(v: float | None) -> float:
    return float("nan") if v is None else float(v)


def _wing_time(s: RunSummary, wing: int) -> float:
    """Wing ``wing``'s (0-based) deployment time (one wing: the deployment time); nan if the run has
    no such wing or the wing did not deploy."""
    times = s.wing_deployment_time or [s.deployment_time]
    return _nan(times[wing]) if wing < len(times) else float("nan")


def check_count(s: RunSummary, outcome: str) -> float:
    """Hinges of the run with this latch outcome (a summary without outcomes: nan)."""
    if s.latch_outcomes is None:
        return float("nan")
    return sum(1 for o in s.latch_outcomes if o.get("outcome") == outcome)


def _unit(name: str) -> str:
    return summary_value(name).unit


#: the outcomes, in runs.csv's column order (scalars first, then the per-hinge ones)
OUTCOMES: tuple[Outcome, ...] = (
    Outcome("all_latched", "1", lambda s: 1.0 if s.all_latched_and_stay_latched else 0.0,
            doc="1: every hinge latched and stayed latched"),
    Outcome("deployment_time", _unit("deployment_time"), lambda s: _nan(s.deployment_time)),
    Outcome("peak_attitude", _unit("peak_attitude"), lambda s: float(max(s.peak_attitude)),
            doc="largest per-axis peak attitude error"),
    Outcome("final_attitude", _unit("final_attitude"),
            lambda s: float(np.linalg.norm(s.final_attitude)), doc="|e| at the end"),
    Outcome("friction_work", _unit("friction_work"), lambda s: float(s.friction_work)),
    Outcome("latch_work", _unit("latch_work"), lambda s: float(s.latch_work)),
    # the residual disturbance a mirror pair of wings leaves: about the bus x and z axes
    Outcome("peak_attitude_xz", _unit("peak_attitude"),
            lambda s: float(max(s.peak_attitude[0], s.peak_attitude[2]))),
    Outcome("final_attitude_xz", _unit("final_attitude"), lambda s: float(np.hypot(s.final_attitude[0],
                                                                                   s.final_attitude[2]))),
    Outcome("latches_never_engaged", "1", lambda s: float(check_count(s, "never engaged")),
            doc="hinges whose latch never engaged"),
    Outcome("latches_overloaded", "1", lambda s: float(check_count(s, "overloaded")), doc="pawls that failed"),
    Outcome("latches_fell_back", "1", lambda s: float(check_count(s, "fell back")),
            doc="latch.model paper: hinges that fell back below x2 and did not re-latch"),
    Outcome("latches_relatched", "1", lambda s: float(check_count(s, "re-latched")),
            doc="latch.model paper: hinges that fell back below x2 and re-latched"),
    Outcome("peak_panel_root_bending_moment", _unit("peak_panel_root_bending_moment"),
            lambda s: float(max(s.peak_panel_root_bending_moment)) if s.peak_panel_root_bending_moment
            else float("nan"), doc="flexible panels: the largest panel root bending moment (nan: rigid)"),
    Outcome("peak_panel_tip_deflection", _unit("peak_panel_tip_deflection"),
            lambda s: float(max(s.peak_panel_tip_deflection)) if s.peak_panel_tip_deflection else float("nan"),
            doc="flexible panels: the largest tip deflection (nan: rigid panels)"),
    Outcome("wing_deployment_spread", _unit("wing_deployment_spread"),
            lambda s: _nan(s.wing_deployment_spread)),
    *(Outcome(f"deployment_time_wing{w + 1}", _unit("deployment_time"), lambda s, w=w: _wing_time(s, w))
      for w in range(MAX_WINGS)),
    Outcome("first_latch_time", _unit("first_latch_time"), lambda s: [_nan(v) for v in s.first_latch_time],
            per_hinge=True),
    Outcome("peak_radial_load", _unit("peak_radial_load"), lambda s: list(s.peak_radial_load), per_hinge=True),
    Outcome("peak_axial_load", _unit("peak_axial_load"), lambda s: list(s.peak_axial_load), per_hinge=True),
    Outcome("peak_bending_moment", _unit("peak_bending_moment"), lambda s: list(s.peak_bending_moment),
            per_hinge=True),
    Outcome("min_motorization_ratio", _unit("min_motorization_ratio"), lambda s: list(s.min_motorization_ratio),
            per_hinge=True),
    Outcome("min_motorization_at", _unit("min_motorization_at"), lambda s: list(s.min_motorization_at),
            per_hinge=True),
)


def outcomes_of(s: RunSummary) -> dict[str, Any]:
    """Every outcome of a run, by name."""
    return {o.name: o.of(s) for o in OUTCOMES}
