"""The series a run's summary and figures use, and the per-scenario summary (modeling/results.py
:class:`RunSummary`, each value computed here once)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solardeploy.modeling import results
from solardeploy.modeling.config import MarginsConfig
from solardeploy.modeling.results import RunSummary, SummaryValue, time_series
from solardeploy.modeling.structure import Structure
from solardeploy.runtime.integrate import Trajectory
from solardeploy.runtime.margins import (
    HingeMargin,
    hinge_margins,
    margin_summary,
    static_margin_summary,
    static_margins,
)
from solardeploy.runtime.model_store import GeneratedModel
from solardeploy.runtime.native.simulation_library import sample_series
from solardeploy.runtime.rotations import axis_rotation


@dataclass
class Series:
    """Time series derived from a trajectory's samples (SI units; attitude in rad)."""

    hinge_angle: np.ndarray  #: (n, n_hinges) theta, rad
    attitude_error: np.ndarray  #: (n, 3) rotation vector, bus axes
    kinetic: np.ndarray
    potential: np.ndarray
    linear_momentum: np.ndarray  #: (n, 3), N axes
    angular_momentum: np.ndarray  #: (n, 3), about the system CoM, N axes
    radial_load: np.ndarray  #: (n, n_hinges) |F_r|, N
    axial_load: np.ndarray  #: (n, n_hinges) |F_a|, N
    bending_moment: np.ndarray  #: (n, n_hinges) |M_b|, N m
    drive_torque: np.ndarray  #: (n, n_hinges) N m, drive spring on the child about its axis
    cable_loop_torque: np.ndarray  #: (n, n_hinges) N m, closed cable loops
    travel_end: np.ndarray  #: (n_hinges,) rad, where the latch starts to act (deployed + x1_offset)
    engage_angle: np.ndarray  #: (n_hinges,) rad, where the latch engages (deployed + x2_offset)
    wings: int = 1  #: chains on the bus, hinges numbered wing by wing


def parameter(model: GeneratedModel, p: np.ndarray, name: str) -> float:
    return float(p[model.parameter_position(name)])


def travel_end_drive(model: GeneratedModel, p: np.ndarray) -> np.ndarray:
    """Each hinge's drive spring torque at the end of its travel, deployed + latch.x1_offset, N m:
    the drive output of the model's generated hinge_torques (so any drive law the derivation holds),
    every hinge there at once (each drive depends on its own angle alone)."""
    angles = [parameter(model, p, f"hinges.deployed_angle[{k}]") + parameter(model, p, "latch.x1_offset")
              for k in range(model.n_hinges)]
    x = model.structure.start_state(model.block_ranges, angles)
    return np.asarray(model.function("hinge_torques")(x, p)[0], dtype=float).ravel()


def derived_series(model: GeneratedModel, p: np.ndarray, tr: Trajectory) -> Series:
    """The series a run's summary and figures use: the attitude error, energies, momenta and hinge
    loads are the core's output slots (its one evaluation of each: sim_observers.c); the drive and
    cable-loop torques come from the model's generated functions over the samples (compiled C, one
    loop, sample_series)."""
    quat = model.state_slice("quat")  # empty for a clamped bus (its attitude error is zero)
    c = sample_series(model, p, tr.x, tr.x[0, quat] if quat.stop > quat.start else np.array([1.0, 0, 0, 0]))
    return Series(tr["theta"], tr["e"], tr["kinetic_energy"][:, 0], tr["potential_energy"][:, 0],
                  tr["linear_momentum"], tr["angular_momentum"], tr["radial_load"], tr["axial_load"],
                  tr["bending_moment"], c.drive_torque, c.cable_loop_torque,
                  np.array([parameter(model, p, f"hinges.deployed_angle[{k}]") for k in range(model.n_hinges)])
                  + parameter(model, p, "latch.x1_offset"),
                  np.array([parameter(model, p, f"hinges.deployed_angle[{k}]") for k in range(model.n_hinges)])
                  + parameter(model, p, "latch.x2_offset"), model.wings)


#: the latch laws, in the schema's order (p holds the index)
LATCH_MODELS = ("pawl", "paper")
#: |theta_dot| below which a hinge that never engaged counts as stopped [rad/s]
STALL_RATE = 1e-4

#: attitude band of the settling time [deg] (the controllers' target in the reference scenarios)
SETTLING_BAND_DEG = 0.05


def settling_time(t: np.ndarray, attitude_error: np.ndarray,
                  band_deg: float = SETTLING_BAND_DEG) -> float | None:
    """First sample time from which |e| stays within ``band_deg`` to the end [s]; None if the last
    sample is outside (not settled within the run)."""
    outside = np.degrees(np.linalg.norm(attitude_error, axis=1)) > band_deg
    if not outside.any():
        return float(t[0])
    last = int(outside.nonzero()[0][-1])
    return None if last == len(t) - 1 else float(t[last + 1])


def hinge_margins_of(tr: Trajectory, series: Series, margins: MarginsConfig) -> list[HingeMargin]:
    """The motorization margin of every hinge over its travel in this run."""
    return hinge_margins(tr.t, series.hinge_angle, series.drive_torque, tr["tau_friction"],
                         series.cable_loop_torque, tr["tau_latch"], series.travel_end, margins)


def latch_model(model: GeneratedModel, p: np.ndarray) -> str:
    """The run's latch law (``latch.model``: p holds its index in the schema's choices)."""
    return LATCH_MODELS[int(p[model.parameter_position("latch.model")])]


def _stopped_moving(t: np.ndarray, theta_dot: np.ndarray) -> float:
    """When a hinge stopped moving for good [s]: from the last sample with |theta_dot| above
    STALL_RATE (the run's end if it still moves)."""
    moving = np.flatnonzero(np.abs(theta_dot) > STALL_RATE)
    return float(t[0]) if not moving.size else float(t[min(int(moving[-1]) + 1, len(t) - 1)])


def latch_outcomes(model: GeneratedModel, p: np.ndarray, tr: Trajectory) -> list[dict]:
    """Per hinge, what its latch did (docs/model.md "Latch model"): engaged at t and held to the end,
    overloaded at t, or never engaged (stalled at an angle, with the time it stopped moving); under
    latch.model paper also each fall back below x2 and re-latch. Times in s, angles in deg."""
    theta = tr.x[:, model.state_slice("theta")]
    theta_dot = tr.x[:, model.state_slice("theta_dot")]
    out = []
    for k in range(model.n_hinges):
        mine = [(t, kind) for t, hinge, kind in tr.events if hinge == k]
        engaged = next((t for t, kind in mine if kind == "engaged"), None)
        overloaded = next((t for t, kind in mine if kind == "overloaded"), None)
        fell = [t for t, kind in mine if kind == "fell_back"]
        relatched = [t for t, kind in mine if kind == "relatched"]
        entry: dict = {"hinge": k, "bodies": model.structure.joined_bodies(k), "engaged_s": engaged,
                       "overloaded_s": overloaded, "fell_back_s": fell, "relatched_s": relatched}
        if engaged is None:
            entry.update(outcome="never engaged", stalled_at_deg=float(np.degrees(theta[-1, k])),
                         stopped_moving_s=_stopped_moving(tr.t, theta_dot[:, k]))
        elif overloaded is not None:
            entry["outcome"] = "overloaded"
        elif fell and (not relatched or relatched[-1] < fell[-1]):
            entry["outcome"] = "fell back"
        else:
            entry["outcome"] = "held" if not fell else "re-latched"
        out.append(entry)
    return out


def latch_failures(model: GeneratedModel, p: np.ndarray, tr: Trajectory) -> list[dict]:
    """Each hinge whose latch failed, by the run's latch law: hinge index and the bodies it joins,
    what happened, when [s] and at what angle [deg].

    - pawl (the default): a hinge that never engaged (its angle at the end against the engagement
      angle), and a pawl that was overloaded (the time of the overload);
    - paper: a hinge that never latched, or fell back below its latch release angle after
      latching (the paper law's failure), and an overloaded one."""
    def value(name: str) -> float:
        return float(p[model.parameter_position(name)])

    theta = tr.x[:, model.state_slice("theta")]
    paper = latch_model(model, p) == "paper"
    out = []
    for k in range(model.n_hinges):
        deployed = value(f"hinges.deployed_angle[{k}]")
        engage, release = deployed + value("latch.x2_offset"), deployed + value("latch.x1_offset")
        base = {"hinge": k, "bodies": model.structure.joined_bodies(k)}
        if not np.isfinite(tr.latch_time[k]):
            out.append({**base, "what": "never latched", "t_s": float(tr.t[-1]),
                        "theta_deg": float(np.degrees(theta[-1, k])), "limit_deg": float(np.degrees(engage))})
        elif np.isfinite(tr.overload_time[k]):
            i = int(np.searchsorted(tr.t, tr.overload_time[k]))
            out.append({**base, "what": "latch overloaded", "t_s": float(tr.overload_time[k]),
                        "theta_deg": float(np.degrees(theta[min(i, len(tr.t) - 1), k])),
                        "limit_deg": float(np.degrees(deployed + value("latch.x3_offset")))})
        elif paper and tr.latch_min_margin[k] < 0.0:
            later = tr.t >= tr.latch_time[k]
            below = np.flatnonzero(later & (theta[:, k] < release))
            # between two samples when no sample shows it: the lowest sample after the latch
            i = int(below[0]) if below.size else int(np.flatnonzero(later)[np.argmin(theta[later, k])])
            out.append({**base, "what": "fell back below its latch release angle", "t_s": float(tr.t[i]),
                        "theta_deg": float(np.degrees(theta[i, k])), "limit_deg": float(np.degrees(release))})
    return out


def describe_latch_failures(failures: list[dict]) -> str | None:
    """One line a person reads: which hinge, what, when, at what angle (None when all is well)."""
    if not failures:
        return None
    parts = []
    for f in failures:
        if f["what"] == "never latched":
            parts.append(f"hinge {f['hinge']} ({f['bodies']}) never latched (theta = {f['theta_deg']:.1f} deg "
                         f"at t = {f['t_s']:.3f} s; its latch engages at {f['limit_deg']:.1f} deg)")
        elif f["what"] == "latch overloaded":
            parts.append(f"hinge {f['hinge']} ({f['bodies']}): latch overloaded at t = {f['t_s']:.4f} s "
                         f"(latch.hold_torque reached; theta = {f['theta_deg']:.2f} deg)")
        else:
            parts.append(f"hinge {f['hinge']} ({f['bodies']}) fell back below its latch release angle "
                         f"{f['limit_deg']:.2f} deg at t = {f['t_s']:.3f} s (theta = {f['theta_deg']:.2f} deg)")
    return "; ".join(parts)


#: the events that bound a window in which every hinge rate is smooth (a stop contact begins or ends)
_CONTACT_EVENT = "_stop_"
#: samples taken on each side of an engagement for the rate's interpolation
_RATE_SAMPLES = 2


def latch_up_rates(model: GeneratedModel, tr: Trajectory) -> list[float | None]:
    """Per hinge, its rate at its first latch engagement [deg/s] (None: never engaged): the samples'
    theta_dot interpolated at the located engagement time by the polynomial through up to
    :data:`_RATE_SAMPLES` samples on each side of it, taken only between the stop contacts (of any
    hinge) around it, where every rate is smooth. The engagement is the pawl dropping in at x2 (the
    rate is continuous there; the latch stop acts below x3 and the overtravel stop above x4), so the
    error is the interpolation's, O(output_step^4) with four samples (docs/model.md "Latch model")."""
    theta_dot = tr.x[:, model.state_slice("theta_dot")]
    contacts = np.array(sorted(t for t, _, kind in tr.events if _CONTACT_EVENT in kind))
    out: list[float | None] = []
    for k, t_e in enumerate(tr.latch_time):
        if not np.isfinite(t_e):
            out.append(None)
            continue
        before, after = contacts[contacts < t_e], contacts[contacts > t_e]
        start = before[-1] if len(before) else -np.inf
        end = after[0] if len(after) else np.inf
        inside = np.flatnonzero((tr.t > start) & (tr.t < end))
        left = inside[tr.t[inside] <= t_e][-_RATE_SAMPLES:]
        right = inside[tr.t[inside] > t_e][:_RATE_SAMPLES]
        chosen = np.concatenate([left, right])
        if len(chosen) == 0:  # no sample in the smooth window: the nearest one
            chosen = np.array([int(np.argmin(np.abs(tr.t - t_e)))])
        tc, rate = tr.t[chosen] - t_e, theta_dot[chosen, k]
        value = rate[0] if len(chosen) == 1 else np.polyval(np.polyfit(tc, rate, len(chosen) - 1), 0.0)
        out.append(float(np.degrees(value)))
    return out


def event_records(model: GeneratedModel, tr: Trajectory) -> list[dict]:
    """The run's events as summary.json and events.csv hold them: time [s], hinge, its bodies, event."""
    return [{"t_s": t, "hinge": k, "bodies": model.structure.joined_bodies(k), "event": kind}
            for t, k, kind in tr.events]


def wing_summary(latch_time: np.ndarray, wings: int) -> dict:
    """Per wing: its deployment time (its last hinge latched, s; None if one never latched) and the
    spread between the wings' deployment times and between corresponding hinges' latch times
    (RunSummary's fields of the section "wings")."""
    per_wing = np.asarray(latch_time).reshape(wings, -1)
    done = [float(t.max()) if np.all(np.isfinite(t)) else None for t in per_wing]
    both = all(d is not None for d in done)
    return {"wing_deployment_time": done,
            "wing_deployment_spread": float(max(done) - min(done)) if both else None,
            "wing_latch_spread": float(np.max(np.ptp(per_wing, axis=0))) if both else None}


def rig_load(tr: Trajectory, structure: Structure, model: GeneratedModel, p: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """(F, M), each (n, 3), bus axes: the whole force the clamped bus puts on the array through
    every wing root at each sample, and its moment about the bus origin (each root's moment and its
    force's at H_k); the rig carries minus these. Each root's wrench (at H_k, child axes) is turned
    into bus axes by Rot(a_k, theta_k - deployed_k)."""
    wrench, theta = tr["wrench"], tr["theta"]
    root_point = np.array([parameter(model, p, f"hinges.root_point[{i}]") for i in range(3)])
    total_f, total_m = np.zeros((len(tr.t), 3)), np.zeros((len(tr.t), 3))
    for w, k in enumerate(structure.root_hinges):
        axis = np.array([parameter(model, p, f"hinges.axes[{k},{i}]") for i in range(3)])
        rot = axis_rotation(axis, theta[:, k] - parameter(model, p, f"hinges.deployed_angle[{k}]"))
        force = np.einsum("nij,nj->ni", rot, wrench[:, :3, k])
        point = root_point * (np.array([1.0, -1.0, 1.0]) if w % 2 else 1.0)  # wing 2: the mirror image
        total_f += force
        total_m += np.einsum("nij,nj->ni", rot, wrench[:, 3:, k]) + np.cross(point, force)
    return total_f, total_m


def rig_reaction(tr: Trajectory, structure: Structure, model: GeneratedModel, p: np.ndarray) -> dict:
    """A clamped bus's load on the rig. Per wing root (hinge 0 of each wing, its wrench at its point
    H, N and N m): the peak |F|, the larger of the samples and the core's peak hold of |F_r|; the
    largest over the roots (rig_peak_force, rig_peak_moment); and the whole load: every root's
    force turned into bus axes by Rot(a_k, theta_k - deployed_k) and summed, and the moments about
    the bus origin (each root's own and its force's at H), their sampled peaks."""
    roots = structure.root_hinges
    wrench = tr["wrench"]
    per_root = [float(max(np.linalg.norm(wrench[:, :3, k], axis=1).max(), tr.step_peaks["radial_load"][k]))
                for k in roots]
    moment = max(np.linalg.norm(wrench[:, 3:, k], axis=1).max() for k in roots)
    total_f, total_m = rig_load(tr, structure, model, p)
    return {"rig_peak_force": max(per_root), "rig_peak_moment": float(moment), "rig_root_peak_force": per_root,
            "rig_total_peak_force": float(np.linalg.norm(total_f, axis=1).max()),
            "rig_total_peak_moment": float(np.linalg.norm(total_m, axis=1).max())}


def panel_summary(tr: Trajectory, flex_joints: int, quadratures: dict[str, float]) -> dict:
    """RunSummary's fields of the section "flex" (flexible panels): per panel, the peaks of its
    root's and its flexible joints' moments and of its tip's motion, from the core's held peaks
    (every accepted step end and every sample)."""
    sections = flex_joints + 1

    def per_section(name: str) -> np.ndarray:  # panels x sections
        return np.max(tr[f"{name}_peak"], axis=0).reshape(-1, sections)

    bending, torsion = per_section("panel_bending_moment"), per_section("panel_torsion_moment")
    return {"flex_joints": flex_joints, "structural_damping_work": quadratures.get("structural_damping_work"),
            "peak_panel_root_bending_moment": bending[:, 0].tolist(),
            "peak_panel_joint_bending_moment": bending[:, 1:].max(axis=1).tolist(),
            "peak_panel_root_torsion_moment": torsion[:, 0].tolist(),
            "peak_panel_joint_torsion_moment": torsion[:, 1:].max(axis=1).tolist(),
            "peak_panel_tip_deflection": np.max(tr["panel_tip_deflection_peak"], axis=0).tolist(),
            "peak_panel_tip_twist": np.degrees(np.max(tr["panel_tip_twist_peak"], axis=0)).tolist()}


def series_peak(tr: Trajectory, value: SummaryValue) -> list[float]:
    """A peak of the summary: the largest |value| of its time series per entry, over the samples
    and (where the core tracks one) every accepted step; in deg where the series is in rad."""
    peak = np.max(np.abs(tr[value.peak_of]), axis=0)
    if value.peak_of in tr.step_peaks:
        peak = np.maximum(tr.step_peaks[value.peak_of], peak)
    if time_series(value.peak_of).unit == "rad" and value.unit == "deg":
        peak = np.degrees(peak)
    return np.atleast_1d(peak).tolist()


def _margin_values(model: GeneratedModel, p: np.ndarray, tr: Trajectory, series: Series,
                   margins: MarginsConfig) -> dict:
    """RunSummary's fields of the section "margins": the simulated and the static ratios."""
    found = hinge_margins_of(tr, series, margins)
    static = static_margins(model.spec.friction_law, lambda name: parameter(model, p, name),
                            travel_end_drive(model, p), margins)
    return {**margin_summary(found, margins), **static_margin_summary(static, margins)}


def summary(model: GeneratedModel, p: np.ndarray, tr: Trajectory, series: Series,
            margins: MarginsConfig | None = None) -> RunSummary:
    """The summary of one run (the results table's :class:`RunSummary`); with ``margins``, the
    motorization margins too."""
    latched = np.isfinite(tr.latch_time)
    failures = latch_failures(model, p, tr)
    # pawl: every hinge engaged and none overloaded; paper: all latched and stay latched (as before)
    stays = bool(np.all(latched) and not failures)
    q = dict(zip(model.quadrature_names, tr.quadratures[-1].tolist(), strict=True))
    r = model.state_slice("r")
    drift = np.linalg.norm(tr.x[:, r] - tr.x[0, r], axis=1)
    cls = results.RunSummary  # the table as it stands (a test may extend it)
    peaks = {v.name: series_peak(tr, v) for v in results.summary_values(cls) if v.peak_of}
    return cls(
        **peaks,
        first_latch_time=[float(t) if ok else None for ok, t in zip(latched, tr.latch_time, strict=True)],
        all_latched_and_stay_latched=stays,
        latch_failures=failures,
        latch_failure=describe_latch_failures(failures),
        latch_model=latch_model(model, p),
        latch_outcomes=latch_outcomes(model, p, tr),
        events=event_records(model, tr),
        deployment_time=float(np.max(tr.latch_time)) if np.all(latched) else None,
        latch_up_rate=latch_up_rates(model, tr),
        final_attitude=np.degrees(series.attitude_error[-1]).tolist(),
        settling_time=settling_time(tr.t, series.attitude_error),
        final_bus_position_drift=float(drift[-1]),
        max_bus_position_drift=float(np.max(drift)),
        friction_work=q["friction_work"],
        latch_work=q["latch_work"],
        control_work=q["control_work"],
        control_abs_integral=q["control_abs_integral"],
        control_square_integral=q["control_square_integral"],
        control_abs_power_integral=q["control_abs_power_integral"],
        peak_friction_residual=tr.peak_friction_residual,
        hinges=model.n_hinges,
        bus_fixed=model.fixed_base,
        wings=model.wings,
        **(wing_summary(tr.latch_time, model.wings) if model.wings > 1 else {}),
        **(rig_reaction(tr, model.structure, model, p) if model.fixed_base else {}),
        **(panel_summary(tr, model.structure.flex_joints, q) if model.structure.flex_joints else {}),
        integrator_steps=tr.steps,
        rejected_steps=tr.rejected,
        function_evaluations=tr.evaluations,
        ros34pw2_steps=tr.steps_stiff,
        w_matrices=tr.jacobians,
        wall_time=tr.wall_time,
        **(_margin_values(model, p, tr, series, margins) if margins else {}),
    )
