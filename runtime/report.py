"""Writing a run: the summary table (text and JSON) and the trajectories (CSV with units, npz)."""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from solardeploy.modeling.structure import Structure
from solardeploy.runtime import strict_json
from solardeploy.runtime.folder_files import Folder
from solardeploy.runtime.integrate import Trajectory
from solardeploy.runtime.metrics import SETTLING_BAND_DEG, Series
from solardeploy.runtime.model_store import GeneratedModel


def trajectory_columns(model: GeneratedModel, tr: Trajectory, s: Series) -> tuple[list[str], np.ndarray]:
    """Column headers 'name [unit]' and the data matrix of one trajectory."""
    n_h = model.n_hinges
    heads = ["t [s]"] + [f"{st['name']} [{st['unit']}]" for st in model.entry["state"]]
    cols = [tr.t[:, None], tr.x]
    heads += [f"e[{i}] [rad]" for i in range(3)] + [f"tau_c[{i}] [N*m]" for i in range(3)]
    cols += [s.attitude_error, tr.tau_c]
    heads += [f"tau_friction[{k}] [N*m]" for k in range(n_h)] + [f"tau_latch[{k}] [N*m]" for k in range(n_h)]
    cols += [tr.tau_friction, tr.tau_latch]
    heads += [f"radial_load[{k}] [N]" for k in range(n_h)] + [f"axial_load[{k}] [N]" for k in range(n_h)]
    heads += [f"bending_moment[{k}] [N*m]" for k in range(n_h)]
    cols += [s.radial_load, s.axial_load, s.bending_moment]
    # the peaks between samples: the latch impacts last milliseconds, far less than the spacing
    heads += [f"radial_load_peak[{k}] [N]" for k in range(n_h)]
    heads += [f"axial_load_peak[{k}] [N]" for k in range(n_h)]
    heads += [f"bending_moment_peak[{k}] [N*m]" for k in range(n_h)]
    cols += [tr.radial_load_held, tr.axial_load_held, tr.bending_moment_held]
    heads += ["kinetic_energy [J]", "potential_energy [J]"]
    cols += [s.kinetic[:, None], s.potential[:, None]]
    heads += [f"linear_momentum[{i}] [kg*m/s]" for i in range(3)]
    heads += [f"angular_momentum[{i}] [kg*m^2/s]" for i in range(3)]
    cols += [s.linear_momentum, s.angular_momentum]
    heads += [f"{q['name']} [{q['unit']}]" for q in model.simulation["quadratures"]]
    cols += [tr.quadratures]
    return heads, np.hstack(cols)


def write_trajectory(folder: Folder, stem: str, model: GeneratedModel, tr: Trajectory, s: Series) -> list[Path]:
    """``<stem>.csv`` (headers with units) and ``<stem>.npz`` of one trajectory in ``folder``."""
    heads, data = trajectory_columns(model, tr, s)

    def csv(fh) -> None:
        text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
        np.savetxt(text, data, delimiter=",", header=",".join(heads), comments="", fmt="%.10g")
        text.flush()
        text.detach()

    return [folder.write(f"{stem}.csv", csv),
            folder.write(f"{stem}.npz", lambda fh: np.savez(fh, data=data, columns=np.array(heads)))]


def _fmt(values, fmt: str) -> str:
    return " ".join("-" if v is None else format(v, fmt) for v in values)


#: the rows about the bus's motion and control: not shown for a clamped bus (bus.fixed, a ground test)
BUS_ROWS = ("peak attitude", "final attitude", "settled within", "bus position drift", "int |tau|", "int tau^2",
            "int |tau . omega|")
#: the rows of a ground test only: what the rig takes (hinge 1's wrench)
RIG_ROWS = ("rig reaction",)
#: the rows of two wings only
WING_ROWS = ("wing deployment", "wing-to-wing")


def rows_for(d: dict) -> list[tuple[str, Callable[[dict], str]]]:
    """The summary rows that apply to the run ``d`` (a clamped bus: no bus motion, the rig's load;
    one wing: no wing-to-wing rows)."""
    skip = (BUS_ROWS if d.get("bus_fixed") else RIG_ROWS) + (() if int(d.get("wings", 1)) > 1 else WING_ROWS)
    return [r for r in summary_rows() if not r[0].startswith(skip)]


def summary_rows() -> list[tuple[str, Callable[[dict], str]]]:
    """The rows of the summary: label and how to show a scenario's value (console and report)."""
    return [
        ("first latch per hinge [s]", lambda d: _fmt(d["first_latch_time_s"], ".3f")),
        ("all latched, stay latched", lambda d: "yes" if d["all_latched_and_stay_latched"]
         else f"NO: {d.get('latch_failure') or 'see the trajectory'}"),
        ("deployment time [s]", lambda d: _fmt([d["deployment_time_s"]], ".3f")),
        ("peak attitude x y z [deg]", lambda d: _fmt(d["peak_attitude_deg"], ".4f")),
        ("final attitude x y z [deg]", lambda d: _fmt(d["final_attitude_deg"], ".4f")),
        (f"settled within {SETTLING_BAND_DEG:g} deg from [s]",
         lambda d: "not by the end" if d["settling_time_s"] is None else f"{d['settling_time_s']:.2f}"),
        ("bus position drift final/max [m]",
         lambda d: _fmt([d["final_bus_position_drift_m"], d["max_bus_position_drift_m"]], ".4f")),
        ("wing deployment time per wing [s]", lambda d: _fmt(d.get("wing_deployment_time_s", []), ".3f")),
        ("wing-to-wing spread: deployment / hinge latch [s]",
         lambda d: _fmt([d.get("wing_deployment_spread_s"), d.get("wing_latch_spread_s")], ".4f")),
        ("rig reaction peak force / moment [N, N m]",
         lambda d: _fmt([d.get("rig_peak_force_N", 0.0), d.get("rig_peak_moment_Nm", 0.0)], ".1f")),
        ("peak radial load per hinge [N]", lambda d: _fmt(d["peak_radial_load_N"], ".1f")),
        ("peak axial load per hinge [N]", lambda d: _fmt(d["peak_axial_load_N"], ".1f")),
        ("peak bending moment per hinge [N m]", lambda d: _fmt(d["peak_bending_moment_Nm"], ".1f")),
        # 3 significant digits: a frictionless run's ratio is the drive over rounding noise (1e15)
        ("motorization ratio, simulated (min)", lambda d: _fmt(d.get("min_motorization_ratio", []), ".3g")
         + ("" if "motorization_ok" not in d else "  (ok)" if d["motorization_ok"]
            else f"  BELOW the required {d['required_motorization_ratio']:g}")),
        ("  at hinge angle [deg]", lambda d: _fmt(d.get("min_motorization_at_deg", []), ".1f")),
        ("motorization ratio, ECSS static", lambda d: _fmt(d.get("static_motorization_ratio", []), ".3g")
         + ("" if "static_motorization_ok" not in d else "  (ok)" if d["static_motorization_ok"]
            else f"  BELOW the required {d['required_motorization_ratio']:g}")),
        ("friction work [J]", lambda d: _fmt([d["friction_work_J"]], ".4f")),
        ("latch work [J]", lambda d: _fmt([d["latch_work_J"]], ".4f")),
        ("int |tau| dt [N m s]", lambda d: _fmt([d["control_abs_integral_Nms"]], ".4f")),
        ("int tau^2 dt [N^2 m^2 s]", lambda d: _fmt([d["control_square_integral_N2m2s"]], ".4f")),
        ("int |tau . omega| dt [J]", lambda d: _fmt([d["control_abs_power_integral_J"]], ".3e")),
        ("integrator steps (rejected)", lambda d: f"{d['integrator_steps']} ({d['rejected_steps']})"),
        ("of them ROS34PW2 (W matrices)", lambda d: f"{d['ros34pw2_steps']} ({d['w_matrices']})"),
        ("wall time [s]", lambda d: _fmt([d["wall_time_s"]], ".3f")),
    ]


def summary_table(summaries: Mapping[str, dict], titles: Mapping[str, str]) -> str:
    """A plain-text table, one column block per scenario."""
    width = max(len(r[0]) for r in summary_rows()) + 2
    first = next(iter(summaries.values()), None)
    structure = Structure.from_summary(first) if first else None
    lines = ["hinges, numbered from 0 as in theta[k] (per-hinge rows list them in this order): "
             + ", ".join(f"{k} {structure.joined_bodies(k)}" for k in range(structure.n_hinges))
             ] if structure else []
    for name, d in summaries.items():
        lines.append(f"== {titles.get(name, name)} [{name}]")
        lines += [f"  {label:<{width}}{fn(d)}" for label, fn in rows_for(d)]
    return "\n".join(lines)


SUMMARY_FILE = "summary.json"


def write_summary(folder: Folder, summaries: Mapping[str, dict], extra: Mapping[str, object]) -> Path:
    """``summary.json``: strict JSON (a non-finite value is null, listed under ``non_finite``)."""
    document = {"scenarios": summaries, **extra}
    return folder.write_text(SUMMARY_FILE, strict_json.dumps(document, indent=1, sort_keys=True) + "\n")
