"""``solardeploy validate``: the dynamics against independent multibody codes (the paper's ADAMS
comparison), as a table of comparisons with tolerances, JSON and figures.

- Pinocchio at random states: the mass matrix (crba), bias forces (nle, with the hinge spring,
  cable-loop and latch torques moved to the right-hand side) and the hinge wrenches (rnea's
  transmitted joint forces data.f) against the generated functions.
- MuJoCo: the frictionless 40 s deployment with springs, cable loops and latches, RK4 at 1e-4 s,
  against solardeploy's DOPRI5 at rtol 1e-11: hinge angles, bus attitude and position.

- Newton-Euler brute force (solardeploy.validation.newton_euler): the friction deployment, which
  neither code can express with load-dependent friction, against numpy Newton-Euler per body with
  the friction loop iterated to convergence, integrated by scipy's DOP853: hinge angles over
  15 s (through the latch impacts); and forward dynamics at random states, both friction laws.

A comparison whose package is missing is reported as skipped, with the reason, and fails the run.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from solardeploy.modeling.config import Config
from solardeploy.modeling.friction_laws import friction_law
from solardeploy.runtime.integrate import IntegratorOptions, simulate
from solardeploy.runtime.model_store import find_model
from solardeploy.runtime.scenarios import SCENARIOS, initial_state, run_scenario, scenario_parameters
from solardeploy.validation.hinge_torques import cable_loop_torques, drive_torques
from solardeploy.validation.newton_euler import BruteForceDynamics, reference_deployment

PINOCCHIO_TOLERANCE = 1e-9
#: MuJoCo applies the latch torque held over each 1e-4 s step (first order at contact), so the
#: difference is set by the impacts: measured 5.6e-4 rad; before the first contact 1e-11 rad.
MUJOCO_ANGLE_TOLERANCE = 1e-3
#: before the latches the hinges touch only their stowed stops, whose torque MuJoCo also holds over
#: each step: measured 2.1e-6 rad (1e-11 rad without the stop)
MUJOCO_PRE_CONTACT_TOLERANCE = 1e-5
#: flexible panels: the stops meet the panels' light root pieces, whose contacts last a fraction of
#: a millisecond, so MuJoCo's held latch torque needs a shorter step; over 0-40 s at M = 2 the hinge
#: angles differ by 1.5e-2 rad at 1e-4 s, 1.7e-3 at 2.5e-5 s and 1.0e-3 at 1e-5 s (MuJoCo converging
#: on solardeploy; 2.5 minutes at 2.5e-5 s), before the first contact by 9e-7 rad, the bus attitude
#: by 9e-5 rad and its position by 1.3e-5 m at 2.5e-5 s
MUJOCO_FLEX_TIMESTEP = 2.5e-5
MUJOCO_FLEX_ANGLE_TOLERANCE = 5e-3
#: both integrators at rtol 1e-11 (measured difference in the note / validate.json)
BRUTE_FORCE_ANGLE_TOLERANCE = 1e-6
BRUTE_FORCE_DURATION = 15.0
BRUTE_FORCE_STATE_TOLERANCE = 1e-9


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def _joint_blocks(model) -> tuple[slice, slice | None, slice]:
    """x's hinge angles, flexible rotations (None for rigid panels) and speeds (the bus's, the
    hinges', the flexible ones')."""
    blocks = model.entry["state_blocks"]
    flex = model.state_slice("flex") if "flex" in blocks else None
    last = "flex_rate" if flex is not None else "theta_dot"
    return (model.state_slice("theta"), flex,
            slice(model.state_slice("v").start, model.state_slice(last).stop))


def pinocchio_comparison(cfg: Config, samples: int = 20, seed: int = 0) -> list[dict]:
    """M, u_dot and the hinge wrenches against Pinocchio's crba, aba and rnea on the same tree (with
    flexible panels the segmented one: Pinocchio's joints in tree order, ours in [theta; flex])."""
    import pinocchio as pin

    from solardeploy.modeling.array_tree import array_tree
    from solardeploy.validation.pinocchio_tree import (
        hinge_joint_offset,
        pinocchio_joint_configuration,
        pinocchio_tree,
        tree_order,
    )

    model = find_model(cfg)
    p = scenario_parameters(cfg, model, SCENARIOS["free"])
    n = model.n_hinges
    mass_fn, fd = model.function("mass_matrix"), model.function("forward_dynamics")
    theta_at, flex_at, speeds = _joint_blocks(model)
    n_flex = 0 if flex_at is None else flex_at.stop - flex_at.start
    n_bus = speeds.stop - speeds.start - n - n_flex  # 6, or 0 for a fixed bus
    tree = array_tree(cfg)
    order = np.array(tree_order(cfg))  # Pinocchio's joints' coordinates
    hinge_at = [i for i, j in enumerate(tree) if j.kind == "hinge"]
    stiffness = np.zeros(n + n_flex)
    damping = np.zeros(n + n_flex)
    for j in tree:
        stiffness[j.coordinate], damping[j.coordinate] = j.stiffness, j.damping
    perm = np.concatenate([np.arange(n_bus), n_bus + order])  # our speeds in Pinocchio's order
    joint0 = hinge_joint_offset(cfg)
    pm = pinocchio_tree(cfg)
    data = pm.createData()
    dep = np.array(cfg.hinges.deployed_angle)
    rng = np.random.default_rng(seed)
    worst = {"mass matrix (crba)": 0.0, "accelerations vs aba (springs, CCL, latch, control)": 0.0,
             "hinge wrenches (rnea data.f)": 0.0}
    for _ in range(samples):
        theta = dep + rng.uniform(-2.5, 0.02, n)
        angles = np.concatenate([theta, rng.normal(scale=0.05, size=n_flex)])
        u = rng.normal(scale=0.3, size=n_bus + n + n_flex)
        tau_c = rng.normal(size=3) if n_bus else np.zeros(3)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        x = np.zeros(model.n_x)  # bristle states (LuGre) stay zero: frictionless scenario
        if n_bus:
            x[model.state_slice("r")], x[model.state_slice("quat")] = rng.normal(size=3), quat
        x[theta_at], x[speeds] = theta, u
        if n_flex:
            x[flex_at] = angles[n:]
        q_pin = pinocchio_joint_configuration(cfg, angles)
        u_pin = u[perm]
        m = np.asarray(mass_fn(angles, p))[np.ix_(perm, perm)]
        m_pin = pin.crba(pm, data, q_pin)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        worst["mass matrix (crba)"] = max(worst["mass matrix (crba)"], _rel(m, m_pin))
        x_dot, wrench, _, _, tau_latch = (np.asarray(v) for v in fd(x, tau_c, p)[:5])
        u_dot = x_dot[speeds].ravel()[perm]
        # generalized forces: control on the bus, hinge torques = drive + CCL + latch (friction zero),
        # a flexible joint's its spring and damper
        joint = -stiffness * angles - damping * u[n_bus:]
        joint[:n] = drive_torques(cfg, theta) + cable_loop_torques(cfg, theta) + tau_latch.ravel()
        tau_pin = np.concatenate([np.zeros(3), tau_c, joint[order]]) if n_bus else joint[order]
        u_dot_pin = pin.aba(pm, data, q_pin, u_pin, tau_pin)
        worst["accelerations vs aba (springs, CCL, latch, control)"] = max(
            worst["accelerations vs aba (springs, CCL, latch, control)"], _rel(u_dot, u_dot_pin))
        pin.rnea(pm, data, q_pin, u_pin, u_dot)
        w_pin = np.column_stack([data.f[joint0 + hinge_at[k]].vector for k in range(n)])
        worst["hinge wrenches (rnea data.f)"] = max(worst["hinge wrenches (rnea data.f)"], _rel(wrench, w_pin))
    return [{"comparison": f"Pinocchio: {k}", "max_relative_difference": v, "tolerance": PINOCCHIO_TOLERANCE,
             "pass": v <= PINOCCHIO_TOLERANCE, "samples": samples} for k, v in worst.items()]


def mujoco_comparison(cfg: Config, out_dir: Path | None, duration: float = 40.0,
                      timestep: float | None = None) -> list[dict]:
    """The frictionless deployment against MuJoCo's RK4 at ``timestep`` (default 1e-4 s, with
    flexible panels :data:`MUJOCO_FLEX_TIMESTEP`): hinge angles over the run and before the first
    latch contact, bus attitude and position."""
    from solardeploy.validation.mujoco_tree import mujoco_deployment

    cfg, note = _without_added_mass(cfg)
    flexible = cfg.panel_flex.joints > 0
    if timestep is None:
        timestep = MUJOCO_FLEX_TIMESTEP if flexible else 1e-4
    angle_tolerance = MUJOCO_FLEX_ANGLE_TOLERANCE if flexible else MUJOCO_ANGLE_TOLERANCE

    mj = mujoco_deployment(cfg, duration, timestep)
    tr = run_scenario(cfg, SCENARIOS["free"], IntegratorOptions(rtol=1e-11, atol=1e-13))
    n = min(len(mj.t), len(tr.t))
    if np.max(np.abs(mj.t[:n] - tr.t[:n])) > 1e-6:
        raise RuntimeError("MuJoCo and solardeploy sample times differ")
    model = find_model(cfg)
    theta, quat, r = (model.state_slice(b) for b in ("theta", "quat", "r"))  # quat, r: empty when fixed
    d_theta = np.abs(mj.theta[:n] - tr.x[:n, theta])
    dep = np.array(cfg.hinges.deployed_angle)
    contact = np.any(tr.x[:n, theta] >= dep + cfg.latch.x1_offset, axis=1)
    first = int(np.argmax(contact)) if contact.any() else n
    if cfg.bus.fixed:  # a clamped bus: the hinge angles are the whole motion
        e_sd = e_mj = np.zeros((n, 3))
        r_sd = r_mj = np.zeros((n, 3))
    else:
        att = model.function("attitude_error")
        e_sd = np.asarray(att.map(n)(tr.x[:n, quat].T, np.repeat(tr.x[0, quat][:, None], n, 1))).T
        e_mj = np.asarray(att.map(n)(mj.quat[:n].T, np.repeat(mj.quat[0][:, None], n, 1))).T
        r_sd, r_mj = tr.x[:n, r], mj.position[:n]
    rows = [
        {"comparison": f"MuJoCo{note}: hinge angles, 0-{duration:g} s [rad]",
         "max_difference": float(d_theta.max()),
         "tolerance": angle_tolerance, "pass": float(d_theta.max()) <= angle_tolerance},
        {"comparison": f"MuJoCo{note}: hinge angles before the first latch contact ({tr.t[first]:.2f} s) [rad]",
         "max_difference": float(d_theta[:first].max()), "tolerance": MUJOCO_PRE_CONTACT_TOLERANCE,
         "pass": float(d_theta[:first].max()) <= MUJOCO_PRE_CONTACT_TOLERANCE},
    ]
    if not cfg.bus.fixed:
        rows += [
            {"comparison": "MuJoCo: bus attitude (rotation vector) [rad]",
             "max_difference": float(np.abs(e_sd - e_mj).max()), "tolerance": MUJOCO_ANGLE_TOLERANCE,
             "pass": float(np.abs(e_sd - e_mj).max()) <= MUJOCO_ANGLE_TOLERANCE},
            {"comparison": "MuJoCo: bus position [m]",
             "max_difference": float(np.abs(r_mj - r_sd).max()), "tolerance": 1e-3,
             "pass": float(np.abs(r_mj - r_sd).max()) <= 1e-3},
        ]
    if out_dir is not None:
        _plot_mujoco(out_dir, tr.t[:n], tr.x[:n, theta], mj.theta[:n], e_sd, e_mj, r_sd, r_mj)
    return rows


def _without_added_mass(cfg: Config) -> tuple[Config, str]:
    """The configuration MuJoCo can hold and what the comparison's name says of it: on the rig in air
    the air's strip-theory added mass left out of both sides (MuJoCo has none: mujoco_tree.py)."""
    from solardeploy.modeling.config import apply_sets, config_from_dict

    if not (cfg.bus.fixed and cfg.air.density > 0.0 and cfg.air.added_mass_coefficient > 0.0):
        return cfg, " on the rig" if cfg.bus.fixed and any(g != 0.0 for g in cfg.rig.gravity) else ""
    stripped = config_from_dict(apply_sets(cfg.to_dict(), ["air.added_mass_coefficient=0.0"]))
    return stripped, " on the rig (the air's added mass left out of both)"


def _plot_mujoco(out_dir: Path, t, th_sd, th_mj, e_sd, e_mj, r_sd, r_mj) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    mujoco_figure(t, th_sd, th_mj, e_sd, e_mj, r_sd, r_mj).savefig(out_dir / "validate_mujoco.png", dpi=110)


def _compared(ax, t, ours, theirs, what: str, other: str, names: str) -> None:
    """Each component in its colour: solardeploy solid, the other code dashed, one legend."""
    ours, theirs = np.atleast_2d(ours.T).T, np.atleast_2d(theirs.T).T
    for j in range(ours.shape[1]):
        line = ax.plot(t, ours[:, j], lw=1, label=f"{names[j] if j < len(names) else j} solardeploy")[0]
        ax.plot(t, theirs[:, j], "--", lw=1, color=line.get_color(), label=f"{other}")
    handles, labels = ax.get_legend_handles_labels()
    keep = {lab: h for h, lab in zip(handles, labels, strict=True)}
    ax.legend(keep.values(), keep.keys(), fontsize=6, ncol=2)
    ax.set_ylabel(what)


def mujoco_figure(t, th_sd, th_mj, e_sd, e_mj, r_sd, r_mj):
    """The frictionless deployment of solardeploy against MuJoCo: values and differences."""
    from solardeploy.runtime.report.figures import new_figure

    fig, axes = new_figure(3, 2, (12, 8.5), sharex=True)
    hinges = [f"theta[{k}]" for k in range(th_sd.shape[1])]
    _compared(axes[0, 0], t, np.degrees(th_sd), np.degrees(th_mj), "theta [deg]", "MuJoCo (dashed)", hinges)
    axes[0, 1].semilogy(t, np.abs(th_sd - th_mj) + 1e-16, lw=1, label=hinges)
    axes[0, 1].legend(fontsize=6)
    axes[0, 1].set_ylabel("|difference| [rad]")
    _compared(axes[1, 0], t, np.degrees(e_sd), np.degrees(e_mj), "bus attitude [deg]", "MuJoCo (dashed)", "xyz")
    axes[1, 1].semilogy(t, np.abs(e_sd - e_mj) + 1e-16, lw=1, label=list("xyz"))
    axes[1, 1].legend(fontsize=6)
    axes[1, 1].set_ylabel("|difference| [rad]")
    _compared(axes[2, 0], t, r_sd, r_mj, "bus position [m]", "MuJoCo (dashed)", "xyz")
    axes[2, 1].semilogy(t, np.abs(r_sd - r_mj) + 1e-16, lw=1, label=list("xyz"))
    axes[2, 1].legend(fontsize=6)
    axes[2, 1].set_ylabel("|difference| [m]")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    fig.suptitle("Frictionless deployment: solardeploy (solid) vs MuJoCo (dashed)")
    return fig


def brute_force_state_comparison(cfg: Config, samples: int = 20, seed: int = 0) -> list[dict]:
    """forward_dynamics (u_dot, W, T_f, and for LuGre z_dot) against the brute-force Newton-Euler at
    random states with friction on, as max relative differences."""
    model = find_model(cfg)
    p = scenario_parameters(cfg, model, SCENARIOS["friction"])
    fd = model.function("forward_dynamics")
    ref = BruteForceDynamics(cfg)
    n = model.n_hinges
    theta_at, flex_at, speeds = _joint_blocks(model)
    n_flex = 0 if flex_at is None else flex_at.stop - flex_at.start
    n_bus = speeds.stop - speeds.start - n - n_flex  # 6, or 0 for a fixed bus
    lugre = friction_law(cfg.friction.law).has_bristles  # the law's bristle states z
    rng = np.random.default_rng(seed)
    dep = np.array(cfg.hinges.deployed_angle)
    worst = {"accelerations": 0.0, "hinge wrenches": 0.0, "friction torques": 0.0}
    for _ in range(samples):
        theta = dep + rng.uniform(-2.5, 0.008, n)
        flex = rng.normal(scale=0.02, size=n_flex)
        # hinge rates from stick (|s| << v_t) to slip, so both branches of the law are exercised
        u = np.concatenate([rng.normal(scale=0.05, size=6) * (n_bus > 0),
                            rng.normal(size=n) * 10.0 ** rng.uniform(-4, 0, n),
                            rng.normal(scale=0.3, size=n_flex)])
        tau_c = rng.normal(size=3) * (n_bus > 0)
        z = rng.normal(scale=1e-6, size=n) if lugre else None
        quat = rng.normal(size=4)
        x = np.zeros(model.n_x)
        if n_bus:
            x[model.state_slice("r")] = rng.normal(size=3)
            x[model.state_slice("quat")] = quat / np.linalg.norm(quat)
        x[theta_at], x[speeds] = theta, u[6 - n_bus:]
        if n_flex:
            x[flex_at] = flex
        if lugre:
            x[model.state_slice("z")] = z
        x_dot, wrench, t_f, _, _ = (np.asarray(v) for v in fd(x, tau_c, p)[:5])
        u_dot_ref, w_ref, t_f_ref = ref.accelerations(np.concatenate([theta, flex]), u, tau_c, z)
        worst["accelerations"] = max(worst["accelerations"], _rel(x_dot[speeds].ravel(), u_dot_ref[6 - n_bus:]))
        worst["hinge wrenches"] = max(worst["hinge wrenches"], _rel(wrench, w_ref.T))
        worst["friction torques"] = max(worst["friction torques"], _rel(t_f.ravel(), t_f_ref))
    return [{"comparison": f"Newton-Euler brute force ({cfg.friction.law}): {k} at random states",
             "max_relative_difference": v, "tolerance": BRUTE_FORCE_STATE_TOLERANCE,
             "pass": v <= BRUTE_FORCE_STATE_TOLERANCE, "samples": samples} for k, v in worst.items()]


#: flexible panels: the brute force (numpy, explicit) over this window through the latch impacts,
#: from solardeploy's state FLEX_WINDOW_BEFORE s before the first engagement (the whole 15 s would
#: take it hours: its modes ring at tens of hertz after the latch)
FLEX_WINDOW, FLEX_WINDOW_BEFORE = 1.0, 0.3


def brute_force_comparison(cfg: Config, out_dir: Path | None, duration: float = BRUTE_FORCE_DURATION,
                           rtol: float = 1e-11) -> list[dict]:
    """The friction deployment (no control) against the brute-force Newton-Euler reference; with
    flexible panels over a window through the latch impacts, the reference started from
    solardeploy's state there (FLEX_WINDOW)."""
    model = find_model(cfg)
    p = scenario_parameters(cfg, model, SCENARIOS["friction"])
    tr = simulate(model, p, initial_state(cfg, model), duration, "none", 0.0,
                  IntegratorOptions(rtol=rtol, atol=rtol * 1e-2))
    theta_at, flex_at, speeds = _joint_blocks(model)
    begin = 0
    if flex_at is None:
        print(f"validate: brute-force Newton-Euler friction deployment, {duration:g} s (about a minute) ...",
              flush=True)
        ref = reference_deployment(cfg, duration, rtol=rtol, atol=rtol * 1e-2)
    else:
        first = float(np.nanmin(tr.latch_time))
        begin = int(np.floor((first - FLEX_WINDOW_BEFORE) / (tr.t[1] - tr.t[0])))
        x = tr.x[begin]
        z = [x[model.state_slice("z")]] if "z" in model.entry["state_blocks"] else []
        y0 = np.concatenate([x[theta_at], x[flex_at], x[speeds], *z])
        print(f"validate: brute-force Newton-Euler friction deployment, {FLEX_WINDOW:g} s from "
              f"{tr.t[begin]:.2f} s (the flexible panels' latch window; a few minutes) ...", flush=True)
        ref = reference_deployment(cfg, FLEX_WINDOW, rtol=rtol, atol=rtol * 1e-2,
                                   start=(float(tr.t[begin]), y0))
    m = min(len(ref.t), len(tr.t) - begin)
    if np.max(np.abs(ref.t[:m] - tr.t[begin:begin + m])) > 1e-9:
        raise RuntimeError("brute-force reference and solardeploy sample times differ")
    th_sd = tr.x[begin:begin + m, theta_at]
    diff = np.abs(th_sd - ref.theta[:m])
    worst = float(diff.max())
    span = f"{tr.t[begin]:g}-{tr.t[begin + m - 1]:g} s"
    rows = [{"comparison": f"Newton-Euler brute force ({cfg.friction.law}): hinge angles with friction, "
                           f"{span} [rad]",
             "max_difference": worst, "tolerance": BRUTE_FORCE_ANGLE_TOLERANCE,
             "pass": worst <= BRUTE_FORCE_ANGLE_TOLERANCE,
             "at_time": float(tr.t[begin + int(np.argmax(diff.max(axis=1)))]),
             "reference_evaluations": ref.evaluations, "reference_wall_time": ref.wall_time,
             "friction_iterations_max": ref.friction_iterations}]
    if out_dir is not None:
        _plot_brute_force(out_dir, tr.t[begin:begin + m], th_sd, ref.theta[:m])
    return rows


def _plot_brute_force(out_dir: Path, t, th_sd, th_ref) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    brute_force_figure(t, th_sd, th_ref).savefig(out_dir / "validate_friction.png", dpi=110)


def brute_force_figure(t, th_sd, th_ref):
    """The friction deployment of solardeploy against the Newton-Euler brute force."""
    from solardeploy.runtime.report.figures import new_figure

    fig, axes = new_figure(2, 1, (9, 6.5), sharex=True)
    axes = axes[:, 0]
    hinges = [f"theta[{k}]" for k in range(th_sd.shape[1])]
    _compared(axes[0], t, np.degrees(th_sd), np.degrees(th_ref), "theta [deg]", "Newton-Euler (dashed)",
              hinges)
    axes[1].semilogy(t, np.abs(th_sd - th_ref) + 1e-16, lw=1, label=hinges)
    axes[1].legend(fontsize=6)
    axes[1].set_ylabel("|difference| [rad]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle("Stick-slip friction deployment: solardeploy (solid) vs Newton-Euler brute force (dashed)")
    return fig


#: the figures validate writes beside validate.json (where their comparison ran)
FIGURES = ("validate_mujoco.png", "validate_friction.png")


def validate(cfg: Config, out_dir: Path) -> list[dict]:
    """Every comparison's row; writes validate.json and the FIGURES of the comparisons that ran."""
    rows: list[dict] = []
    for name, fn in (("pinocchio", lambda: pinocchio_comparison(cfg)),
                     ("mujoco", lambda: mujoco_comparison(cfg, out_dir)),
                     ("brute force, states", lambda: brute_force_state_comparison(cfg)),
                     ("brute force, deployment", lambda: brute_force_comparison(cfg, out_dir))):
        try:
            rows += fn()
        except ImportError as exc:
            rows.append({"comparison": name, "skipped": f"{exc}", "pass": None})
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "validate.json").write_text(json.dumps(rows, indent=1) + "\n")
    return rows
