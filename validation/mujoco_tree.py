"""The array in MuJoCo, from the same configuration, for the frictionless trajectory comparison.

MJCF written here: a free joint for the bus (body frame at its CoM), one hinge joint per hinge at
H_k about a_k with the bodies' frames parallel to the bus's in the deployed configuration, so
that MuJoCo's joint angle is phi_k = theta_k - deployed_k. The drive springs are the joints'
stiffness (springref 0; their residual torques applied with the latch torques), the closed cable
loops fixed tendons with stiffness k_j over (rho phi_1 - phi_2) (its spring length shifted by
rho deployed_1 - deployed_2) and (phi_j - phi_j+1) (deployed_j = deployed_j+1), and the latch torques
(STEP * BISTOP, re-implemented here in numpy from docs/model.md) are applied through qfrc_applied at
the start of every step. No gravity, no contacts, RK4 at the given time step. With ``bus.fixed``
the bus is a body of the world without a joint (the ground-test rig): qpos is the hinge angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from solardeploy.modeling.array_tree import array_tree
from solardeploy.modeling.config import Config
from solardeploy.modeling.schema import per_hinge
from solardeploy.validation.hinge_torques import contact_torques, loop_stiffnesses


def _vec(v) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(v))


def mjcf(cfg: Config, timestep: float) -> str:
    """MJCF text of the array (deployed reference configuration): the bus, and each wing a chain of
    nested bodies under it (:func:`~solardeploy.modeling.array_tree.array_tree`)."""
    n = cfg.hinge_count
    k_drive = per_hinge(cfg.springs.k_drive, n)
    dep = cfg.hinges.deployed_angle

    def full(i: np.ndarray) -> str:
        return _vec([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])

    joint = "" if cfg.bus.fixed else '<freejoint name="bus"/>'
    body = (f'<body name="bus" pos="0 0 0">{joint}'
            f'<inertial pos="0 0 0" mass="{cfg.bus.mass!r}" fullinertia="{full(np.array(cfg.bus.inertia))}"/>')
    joints = array_tree(cfg)
    for w in range(cfg.wings.count):
        chain = [j for j in joints if j.wing == w]
        opened = 0
        for j in chain:
            k = j.index
            spring = (f'stiffness="{float(j.stiffness)!r}" springref="0" damping="{float(j.damping)!r}" '
                      'armature="0"')
            if j.kind == "bend":  # a flexible joint: one body, its piece, with both rotations (in order)
                body += (f'<body name="p{k}" pos="{_vec(j.offset)}">'
                         f'<joint name="f{k}" type="hinge" axis="{_vec(j.axis)}" pos="0 0 0" '
                         f'{spring}/>')
                opened += 1
                continue
            if j.kind == "twist":
                body += (f'<joint name="f{k}" type="hinge" axis="{_vec(j.axis)}" pos="0 0 0" '
                         f'{spring}/>')
            else:
                body += (f'<body name="b{k + 1}" pos="{_vec(j.offset)}">'
                         f'<joint name="h{k + 1}" type="hinge" axis="{_vec(j.axis)}" pos="0 0 0" '
                         f'stiffness="{k_drive[k]!r}" springref="0" damping="0" armature="0"/>')
                opened += 1
            body += f'<inertial pos="{_vec(j.com)}" mass="{j.mass!r}" fullinertia="{full(j.inertia)}"/>'
        body += "</body>" * opened
    loops = loop_stiffnesses(cfg)
    rho = cfg.ccl.yoke_ratio  # tendon length rho phi_0 - phi_1 = rho theta_0 - theta_1 - (rho d_0 - d_1)
    h = cfg.hinges_per_wing
    tendons = []
    for w in range(cfg.wings.count):
        a, loop = w * h, w * (h - 1)  # the wing's first hinge and first loop (hinge numbers from 1 below)
        tendons.append(f'<fixed name="ccl{loop + 1}" stiffness="{loops[loop]!r}" '
                       f'springlength="{-(rho * dep[a] - dep[a + 1])!r}">'
                       f'<joint joint="h{a + 1}" coef="{rho!r}"/><joint joint="h{a + 2}" coef="-1"/></fixed>')
        for j in range(1, h - 1):
            tendons.append(f'<fixed name="ccl{loop + j + 1}" stiffness="{loops[loop + j]!r}" springlength="0">'
                           f'<joint joint="h{a + j + 1}" coef="1"/>'
                           f'<joint joint="h{a + j + 2}" coef="-1"/></fixed>')
    return (f'<mujoco model="solardeploy"><option timestep="{timestep!r}" integrator="RK4" gravity="0 0 0">'
            '<flag contact="disable" constraint="disable"/></option>'
            f'<worldbody>{body}</body></worldbody>'
            f'<tendon>{"".join(tendons)}</tendon></mujoco>')


@dataclass
class MujocoRun:
    t: np.ndarray
    theta: np.ndarray  #: (n, hinges) rad, docs/model.md's theta
    quat: np.ndarray  #: (n, 4) bus attitude (w, x, y, z)
    position: np.ndarray  #: (n, 3) bus CoM, m
    wall_time: float


def mujoco_deployment(cfg: Config, duration: float, timestep: float = 1e-4,
                      output_step: float = 0.01) -> MujocoRun:
    """Step the frictionless deployment in MuJoCo from the scenario's initial angles."""
    import time

    model = mujoco.MjModel.from_xml_string(mjcf(cfg, timestep))
    data = mujoco.MjData(model)
    n = cfg.hinge_count
    dep = np.array(cfg.hinges.deployed_angle)
    residual = np.array(per_hinge(cfg.springs.residual_torque, n))  # the drive's constant part
    bus_q, bus_v = (0, 0) if cfg.bus.fixed else (7, 6)  # the free joint's coordinates, if any
    # MuJoCo's joints in tree order (with flexible panels their joints between the hinges)
    at = np.array([i for i, j in enumerate(array_tree(cfg)) if j.kind == "hinge"])
    hinges_q, hinges_v = bus_q + at, bus_v + at
    data.qpos[hinges_q] = np.array(cfg.scenario.initial_angles) - dep
    mujoco.mj_forward(model, data)
    every = round(output_step / timestep)
    steps = round(duration / timestep)
    out_t, out_th, out_q, out_r = [], [], [], []
    # the pawl (latch.model pawl): engaged from the first step end at or past x2, held by this loop
    pawl = cfg.latch.model == "pawl"
    x2 = dep + cfg.latch.x2_offset
    engaged = np.zeros(n, dtype=bool)
    t0 = time.perf_counter()
    for i in range(steps + 1):
        if i % every == 0:
            out_t.append(data.time)
            out_th.append(data.qpos[hinges_q] + dep)
            out_q.append(np.array([1.0, 0, 0, 0]) if cfg.bus.fixed else data.qpos[3:7].copy())
            out_r.append(np.zeros(3) if cfg.bus.fixed else data.qpos[0:3].copy())
        if i == steps:
            break
        theta = data.qpos[hinges_q] + dep
        if pawl:
            engaged |= theta >= x2
        data.qfrc_applied[hinges_v] = contact_torques(cfg, theta, data.qvel[hinges_v],
                                                      engaged if pawl else None) + residual
        mujoco.mj_step(model, data)
    return MujocoRun(np.array(out_t), np.array(out_th), np.array(out_q), np.array(out_r),
                     time.perf_counter() - t0)
