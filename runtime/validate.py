"""``solardeploy validate``: the dynamics against independent multibody codes (the paper's ADAMS
comparison), as a table of comparisons with tolerances, JSON and figures.

- Pinocchio at random states: the mass matrix (crba), bias forces (nle, with the hinge spring,
  cable-loop and latch torques moved to the right-hand side) and the hinge wrenches (rnea's
  transmitted joint forces data.f) against the generated functions.
- MuJoCo: the frictionless 40 s deployment with springs, cable loops and latches, RK4 at 1e-4 s,
  against solardeploy's DOPRI5 at rtol 1e-11: hinge angles, bus attitude and position.

Each comparison is skipped with the reason when its package is missing.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from modeling.config import Config
from runtime.integrate import IntegratorOptions
from runtime.models import generated_model
from runtime.scenarios import SCENARIOS, run_scenario, scenario_parameters

PINOCCHIO_TOLERANCE = 1e-9
#: MuJoCo applies the latch torque held over each 1e-4 s step (first order at contact), so the
#: difference is set by the impacts: measured 5.6e-4 rad; before the first contact 1e-11 rad.
MUJOCO_ANGLE_TOLERANCE = 1e-3
MUJOCO_PRE_CONTACT_TOLERANCE = 1e-8


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def pinocchio_comparison(cfg: Config, samples: int = 20, seed: int = 0) -> list[dict]:
    import pinocchio as pin

    from runtime.crosscheck.pinocchio_tree import pinocchio_tree

    model = generated_model(cfg)
    p = scenario_parameters(cfg, model, SCENARIOS["free"])
    n = model.n_hinges
    mass_fn, fd = model.function("mass_matrix"), model.function("forward_dynamics")
    pm = pinocchio_tree(cfg)
    data = pm.createData()
    dep = np.array(cfg.hinges.deployed_angle)
    rng = np.random.default_rng(seed)
    worst = {"mass matrix (crba)": 0.0, "accelerations vs aba (springs, CCL, latch, control)": 0.0,
             "hinge wrenches (rnea data.f)": 0.0}
    for _ in range(samples):
        theta = dep + rng.uniform(-2.5, 0.02, n)
        u = rng.normal(scale=0.3, size=6 + n)
        tau_c = rng.normal(size=3)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        x = np.concatenate([rng.normal(size=3), quat, theta, u])
        q_pin = np.concatenate([np.zeros(3), [0, 0, 0, 1], theta - dep])
        m = np.asarray(mass_fn(theta, p))
        m_pin = pin.crba(pm, data, q_pin)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        worst["mass matrix (crba)"] = max(worst["mass matrix (crba)"], _rel(m, m_pin))
        x_dot, wrench, _, _, tau_latch = (np.asarray(v) for v in fd(x, tau_c, p))
        u_dot = x_dot[7 + n:13 + 2 * n].ravel()
        # generalized forces: control on the bus, hinge torques = drive + CCL + latch (friction zero)
        hinge = (cfg.springs.k_drive * (dep - theta) + _ccl_torques(cfg, theta) + tau_latch.ravel())
        tau_pin = np.concatenate([np.zeros(3), tau_c, hinge])
        u_dot_pin = pin.aba(pm, data, q_pin, u, tau_pin)
        worst["accelerations vs aba (springs, CCL, latch, control)"] = max(
            worst["accelerations vs aba (springs, CCL, latch, control)"], _rel(u_dot, u_dot_pin))
        pin.rnea(pm, data, q_pin, u, u_dot)
        w_pin = np.column_stack([data.f[2 + k].vector for k in range(n)])
        worst["hinge wrenches (rnea data.f)"] = max(worst["hinge wrenches (rnea data.f)"], _rel(wrench, w_pin))
    return [{"comparison": f"Pinocchio: {k}", "max_relative_difference": v, "tolerance": PINOCCHIO_TOLERANCE,
             "pass": v <= PINOCCHIO_TOLERANCE, "samples": samples} for k, v in worst.items()]


def _ccl_torques(cfg: Config, theta: np.ndarray) -> np.ndarray:
    k1 = cfg.ccl.cable_stiffness * cfg.ccl.r1**2
    q = np.zeros_like(theta)
    if theta.size >= 2:
        s = 2 * theta[0] - theta[1]
        q[0] -= 2 * k1 * s
        q[1] += k1 * s
    for j in range(1, theta.size - 1):
        s = theta[j] - theta[j + 1]
        q[j] -= k1 / 4 * s
        q[j + 1] += k1 / 4 * s
    return q


def mujoco_comparison(cfg: Config, out_dir: Path | None, duration: float = 40.0,
                      timestep: float = 1e-4) -> list[dict]:
    from runtime.crosscheck.mujoco_tree import mujoco_deployment

    mj = mujoco_deployment(cfg, duration, timestep)
    tr = run_scenario(cfg, SCENARIOS["free"], IntegratorOptions(rtol=1e-11, atol=1e-13))
    n = min(len(mj.t), len(tr.t))
    if np.max(np.abs(mj.t[:n] - tr.t[:n])) > 1e-6:
        raise RuntimeError("MuJoCo and solardeploy sample times differ")
    model = generated_model(cfg)
    n_h = model.n_hinges
    d_theta = np.abs(mj.theta[:n] - tr.x[:n, 7:7 + n_h])
    dep = np.array(cfg.hinges.deployed_angle)
    contact = np.any(tr.x[:n, 7:7 + n_h] >= dep + cfg.latch.x1_offset, axis=1)
    first = int(np.argmax(contact)) if contact.any() else n
    att = model.function("attitude_error")
    e_sd = np.asarray(att.map(n)(tr.x[:n, 3:7].T, np.repeat(tr.x[0, 3:7][:, None], n, 1))).T
    e_mj = np.asarray(att.map(n)(mj.quat[:n].T, np.repeat(mj.quat[0][:, None], n, 1))).T
    rows = [
        {"comparison": f"MuJoCo: hinge angles, 0-{duration:g} s [rad]", "max_difference": float(d_theta.max()),
         "tolerance": MUJOCO_ANGLE_TOLERANCE, "pass": float(d_theta.max()) <= MUJOCO_ANGLE_TOLERANCE},
        {"comparison": f"MuJoCo: hinge angles before first latch contact ({tr.t[first]:.2f} s) [rad]",
         "max_difference": float(d_theta[:first].max()), "tolerance": MUJOCO_PRE_CONTACT_TOLERANCE,
         "pass": float(d_theta[:first].max()) <= MUJOCO_PRE_CONTACT_TOLERANCE},
        {"comparison": "MuJoCo: bus attitude (rotation vector) [rad]",
         "max_difference": float(np.abs(e_sd - e_mj).max()), "tolerance": MUJOCO_ANGLE_TOLERANCE,
         "pass": float(np.abs(e_sd - e_mj).max()) <= MUJOCO_ANGLE_TOLERANCE},
        {"comparison": "MuJoCo: bus position [m]",
         "max_difference": float(np.abs(mj.position[:n] - tr.x[:n, 0:3]).max()), "tolerance": 1e-3,
         "pass": float(np.abs(mj.position[:n] - tr.x[:n, 0:3]).max()) <= 1e-3},
    ]
    if out_dir is not None:
        _plot_mujoco(out_dir, tr.t[:n], tr.x[:n, 7:7 + n_h], mj.theta[:n], e_sd, e_mj,
                     tr.x[:n, 0:3], mj.position[:n])
    return rows


def _plot_mujoco(out_dir: Path, t, th_sd, th_mj, e_sd, e_mj, r_sd, r_mj) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    axes[0, 0].plot(t, np.degrees(th_sd), lw=1)
    axes[0, 0].plot(t, np.degrees(th_mj), "--", lw=1)
    axes[0, 0].set_ylabel("theta [deg] (solid: solardeploy, dashed: MuJoCo)")
    axes[0, 1].semilogy(t, np.abs(th_sd - th_mj) + 1e-16, lw=1)
    axes[0, 1].set_ylabel("|difference| [rad]")
    axes[1, 0].plot(t, np.degrees(e_sd), lw=1)
    axes[1, 0].plot(t, np.degrees(e_mj), "--", lw=1)
    axes[1, 0].set_ylabel("bus attitude [deg]")
    axes[1, 1].semilogy(t, np.abs(e_sd - e_mj) + 1e-16, lw=1)
    axes[1, 1].set_ylabel("|difference| [rad]")
    axes[2, 0].plot(t, r_sd, lw=1)
    axes[2, 0].plot(t, r_mj, "--", lw=1)
    axes[2, 0].set_ylabel("bus position [m]")
    axes[2, 1].semilogy(t, np.abs(r_sd - r_mj) + 1e-16, lw=1)
    axes[2, 1].set_ylabel("|difference| [m]")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    fig.suptitle("Frictionless deployment: solardeploy vs MuJoCo")
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_dir / "validate_mujoco.png", dpi=110)
    plt.close(fig)


def validate(cfg: Config, out_dir: Path) -> list[dict]:
    rows: list[dict] = []
    for name, fn in (("pinocchio", lambda: pinocchio_comparison(cfg)),
                     ("mujoco", lambda: mujoco_comparison(cfg, out_dir))):
        try:
            rows += fn()
        except ImportError as exc:
            rows.append({"comparison": name, "skipped": f"{exc}", "pass": None})
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "validate.json").write_text(json.dumps(rows, indent=1) + "\n")
    return rows
