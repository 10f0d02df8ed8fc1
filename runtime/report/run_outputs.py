"""Writing a run: the summary table (text and JSON) and the trajectories (CSV with units, npz)."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solardeploy.modeling import results
from solardeploy.modeling.name_tables import EVENTS_FILE, SUMMARY_FILE
from solardeploy.modeling.results import RunSummary, summary_value
from solardeploy.modeling.structure import Structure
from solardeploy.runtime import strict_json
from solardeploy.runtime.folder_files import Folder
from solardeploy.runtime.integrate import Trajectory
from solardeploy.runtime.metrics import SETTLING_BAND_DEG
from solardeploy.runtime.model_store import GeneratedModel


def trajectory_columns(model: GeneratedModel, tr: Trajectory) -> tuple[list[str], np.ndarray]:
    """Column headers 'name [unit]' and the data matrix of one trajectory: the time, the state (the
    manifest's names and units), then every time series of the results table with ``csv`` set, in
    the table's order (modeling/results.py TIME_SERIES)."""
    n_h = model.n_hinges
    heads = ["t [s]"] + [f"{st['name']} [{st['unit']}]" for st in model.entry["state"]]
    cols = [tr.t[:, None], tr.x]
    structure = model.structure
    for series in results.TIME_SERIES:  # the table as it stands (a test may extend it)
        if series.csv and series.name in tr.outputs:
            heads += [f"{name} [{unit}]" for name, unit in series.columns(n_h)]
            cols.append(tr[series.name])
    for series in results.PANEL_SERIES:  # flexible panels: name[k,s] (panel of hinge k, section s), name[k]
        if series.name in tr.outputs:
            names = (structure.panel_section_names(series.name) if series.count == "panel_sections"
                     else [f"{series.name}[{k}]" for k in structure.panel_hinges])
            heads += [f"{name} [{series.unit}]" for name in names]
            cols.append(tr[series.name])
    return heads, np.hstack(cols)


def write_trajectory(folder: Folder, stem: str, model: GeneratedModel, tr: Trajectory) -> list[Path]:
    """``<stem>.csv`` (headers with units) and ``<stem>.npz`` of one trajectory in ``folder``."""
    heads, data = trajectory_columns(model, tr)

    def write_csv(fh) -> None:
        text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
        # RFC 4180 quoting: a flexible panel's names hold commas ("flex_bend[1,0] [rad]")
        csv.writer(text, lineterminator="\n").writerow(heads)
        np.savetxt(text, data, delimiter=",", comments="", fmt="%.10g")
        text.flush()
        text.detach()

    return [folder.write(f"{stem}.csv", write_csv),
            folder.write(f"{stem}.npz", lambda fh: np.savez(fh, data=data, columns=np.array(heads)))]


def _fmt(values, fmt: str) -> str:
    return " ".join("-" if v is None else format(v, fmt) for v in values)


@dataclass(frozen=True)
class Row:
    """A row of the summary table (console and report): its label, the summary fields it shows
    (their unit, the first's, is the label's), and how a run's value reads."""

    label: str
    fields: tuple[str, ...]
    show: Callable[[RunSummary], str]
    unit: bool = True  #: the label ends with the first field's unit

    def title(self) -> str:
        if not self.unit:
            return self.label
        unit = summary_value(self.fields[0]).unit.replace("*", " ")
        return self.label if unit == "1" else f"{self.label} [{unit}]"

    def applies(self, s: RunSummary) -> bool:
        """Whether the run has the row's fields (a clamped bus: no bus motion; one wing: no
        wing-to-wing spreads; no margins: no motorization ratios)."""
        have = s.sections()
        return all(summary_value(f).section in have for f in self.fields)


def _values(name: str, fmt: str) -> Callable[[RunSummary], str]:
    def show(s: RunSummary) -> str:
        v = getattr(s, name)
        return _fmt(v if isinstance(v, list) else [v], fmt)
    return show


def _pair(first: str, second: str, fmt: str) -> Callable[[RunSummary], str]:
    return lambda s: _fmt([getattr(s, first), getattr(s, second)], fmt)


def _ratio(ratio: str, ok: str | None) -> Callable[[RunSummary], str]:
    """A motorization ratio per hinge (3 significant digits; 'no resistance' where nothing resists),
    with the standard's verdict where ``ok`` names it."""
    def show(s: RunSummary) -> str:
        values = getattr(s, ratio)
        if values and all(v is not None and math.isinf(v) for v in values):
            return "no resistance at any hinge (nothing resists the drive)"
        text = " ".join("-" if v is None else "no-resistance" if math.isinf(v) else format(v, ".3g")
                        for v in values)
        if ok is None:
            return text
        required = s.required_motorization_ratio
        verdict = (f"  (meets the required {required:g})" if getattr(s, ok)
                   else f"  BELOW the required {required:g}")
        return text + verdict
    return show


def summary_rows() -> list[Row]:
    """The rows of the summary, in order (console and report)."""
    return [
        Row("first latch per hinge", ("first_latch_time",), _values("first_latch_time", ".3f")),
        Row("latch outcome per hinge", ("latch_outcomes",),
            lambda s: " ".join(o["outcome"].replace(" ", "-") for o in s.latch_outcomes or []) or "-",
            unit=False),
        Row("all latched, stay latched", ("all_latched_and_stay_latched",),
            lambda s: "yes" if s.all_latched_and_stay_latched
            else f"NO: {s.latch_failure or 'see the trajectory'}"),
        Row("deployment time", ("deployment_time",), _values("deployment_time", ".3f")),
        Row("latch-up rate per hinge", ("latch_up_rate",), _values("latch_up_rate", ".2f")),
        Row("peak attitude x y z", ("peak_attitude",), _values("peak_attitude", ".4f")),
        Row("final attitude x y z", ("final_attitude",), _values("final_attitude", ".4f")),
        Row(f"settled within {SETTLING_BAND_DEG:g} deg from", ("settling_time",),
            lambda s: "not by the end" if s.settling_time is None else f"{s.settling_time:.2f}"),
        Row("bus recoil (CoM displacement as the array moves) final/max",
            ("final_bus_position_drift", "max_bus_position_drift"),
            _pair("final_bus_position_drift", "max_bus_position_drift", ".4f")),
        Row("wing deployment time per wing", ("wing_deployment_time",), _values("wing_deployment_time", ".3f")),
        Row("wing-to-wing spread: deployment / hinge latch", ("wing_deployment_spread", "wing_latch_spread"),
            _pair("wing_deployment_spread", "wing_latch_spread", ".4f")),
        Row("rig reaction peak force / moment [N, N m]", ("rig_peak_force", "rig_peak_moment"),
            _pair("rig_peak_force", "rig_peak_moment", ".1f"), unit=False),
        Row("rig reaction per wing root, peak force", ("rig_root_peak_force",),
            _values("rig_root_peak_force", ".1f")),
        Row("rig reaction of all roots together, peak force / moment [N, N m]",
            ("rig_total_peak_force", "rig_total_peak_moment"),
            _pair("rig_total_peak_force", "rig_total_peak_moment", ".1f"), unit=False),
        Row("peak radial load per hinge", ("peak_radial_load",), _values("peak_radial_load", ".1f")),
        Row("peak axial load per hinge", ("peak_axial_load",), _values("peak_axial_load", ".1f")),
        Row("peak bending moment per hinge", ("peak_bending_moment",), _values("peak_bending_moment", ".1f")),
        Row("flexible panels: peak root bending moment per panel (about a_k)",
            ("peak_panel_root_bending_moment",), _values("peak_panel_root_bending_moment", ".1f")),
        Row("  peak bending moment at its flexible joints", ("peak_panel_joint_bending_moment",),
            _values("peak_panel_joint_bending_moment", ".1f")),
        Row("  peak root / joint torsion moment per panel [N m]",
            ("peak_panel_root_torsion_moment", "peak_panel_joint_torsion_moment"),
            lambda s: _fmt(s.peak_panel_root_torsion_moment or [None], ".2f") + " / "
            + _fmt(s.peak_panel_joint_torsion_moment or [None], ".2f"), unit=False),
        Row("  peak tip deflection per panel", ("peak_panel_tip_deflection",),
            lambda s: _fmt([1e3 * v for v in s.peak_panel_tip_deflection or []] or [None], ".2f") + " mm",
            unit=False),
        Row("  peak tip twist per panel", ("peak_panel_tip_twist",), _values("peak_panel_tip_twist", ".3f")),
        Row("  structural damping work", ("structural_damping_work",),
            _values("structural_damping_work", ".4f")),
        Row("motorization ratio, simulated (min)", ("min_motorization_ratio",),
            _ratio("min_motorization_ratio", None)),
        Row("  at hinge angle", ("min_motorization_at",), _values("min_motorization_at", ".1f")),
        Row("motorization ratio, static (ECSS-E-ST-33-01C)", ("static_motorization_ratio",),
            _ratio("static_motorization_ratio", "static_motorization_ok")),
        Row("friction work", ("friction_work",), _values("friction_work", ".4f")),
        Row("latch work", ("latch_work",), _values("latch_work", ".4f")),
        Row("int |tau| dt", ("control_abs_integral",), _values("control_abs_integral", ".4f")),
        Row("int tau^2 dt", ("control_square_integral",),
            _values("control_square_integral", ".4f")),
        Row("int |tau . omega| dt", ("control_abs_power_integral",),
            _values("control_abs_power_integral", ".3e")),
        Row("integrator steps (rejected)", ("integrator_steps", "rejected_steps"),
            lambda s: f"{s.integrator_steps} ({s.rejected_steps})"),
        Row("of them ROS34PW2 (W matrices)", ("ros34pw2_steps", "w_matrices"),
            lambda s: f"{s.ros34pw2_steps} ({s.w_matrices})"),
        Row("wall time", ("wall_time",), _values("wall_time", ".3f")),
    ]


def rows_for(s: RunSummary) -> list[tuple[str, Callable[[RunSummary], str]]]:
    """The summary rows that apply to the run ``s``: (label, how a run's value reads)."""
    return [(r.title(), r.show) for r in summary_rows() if r.applies(s)]


def summary_table(summaries: Mapping[str, RunSummary], titles: Mapping[str, str]) -> str:
    """A plain-text table, one column block per scenario."""
    width = max(len(r.title()) for r in summary_rows()) + 2
    first = next(iter(summaries.values()), None)
    structure = Structure.from_summary(first) if first else None
    lines = ["hinges, numbered from 0 as in theta[k] (per-hinge rows list them in this order): "
             + ", ".join(f"{k} {structure.joined_bodies(k)}" for k in range(structure.n_hinges))
             ] if structure else []
    for name, d in summaries.items():
        lines.append(f"== {titles.get(name, name)} [{name}]")
        lines += [f"  {label:<{width}}{fn(d)}" for label, fn in rows_for(d)]
    return "\n".join(lines)






def write_events(folder: Folder, summaries: Mapping[str, RunSummary]) -> Path:
    """``events.csv``: every located latch event of every scenario, in time order per scenario."""
    def fill(fh) -> None:
        text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
        writer = csv.writer(text)
        writer.writerow(["scenario", "t [s]", "hinge", "bodies", "event"])
        for name, s in summaries.items():
            for e in s.events or []:
                writer.writerow([name, repr(e["t_s"]), e["hinge"], e["bodies"], e["event"]])
        text.flush()
        text.detach()
    return folder.write(EVENTS_FILE, fill)


def write_summary(folder: Folder, summaries: Mapping[str, RunSummary], extra: Mapping[str, object]) -> Path:
    """``summary.json``: strict JSON (a non-finite value is null, listed under ``non_finite``)."""
    document = {"scenarios": {name: s.to_json() for name, s in summaries.items()}, **extra}
    return folder.write_text(SUMMARY_FILE, strict_json.dumps(document, indent=1, sort_keys=True) + "\n")
