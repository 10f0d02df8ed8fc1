"""The array in MuJoCo, from the same configuration, for the frictionless trajectory comparison.

MJCF written here: a free joint for the bus (body frame at its CoM), one hinge joint per hinge at
H_k about a_k with the bodies' frames parallel to the bus's in the deployed configuration, so
that MuJoCo's joint angle is phi_k = theta_k - deployed_k. The drive springs are the joints'
stiffness (springref 0; their residual torques applied with the latch torques), the closed cable
loops fixed tendons with stiffness k_j over (rho phi_1 - phi_2) (its spring length shifted by
rho deployed_1 - deployed_2) and (phi_j - phi_j+1) (deployed_j = deployed_j+1), and the latch torques
(STEP * BISTOP, re-implemented here in numpy from docs/model.md) are applied through qfrc_applied at
the start of every step. No contacts, RK4 at the given time step. With ``bus.fixed`` the bus is a
body of the world without a joint (the ground-test rig): qpos is the hinge angles.

The rig (docs/model.md "The rig"; rigid panels): MuJoCo's own gravity (``rig.gravity``, the bus
clamped in the world's axes) on every body, and under each body its support, a body of its own
welded at the support point S: its mass the pad's (a point there; :data:`MASSLESS_PAD` where there
is none), its gravity compensation (MuJoCo's ``gravcomp``, a fraction of its own weight at its CoM,
opposite gravity) set so that it pushes -(W + m_s) g at S: the supported weight W and the pad's own,
MuJoCo's force at MuJoCo's point. The supports' friction and the air's pressure drag, which MuJoCo
has no element for, are applied in a passive-force callback at every RK4 stage through
``mj_applyFT``, at the points and velocities MuJoCo computes (its kinematics and Jacobians), by
docs/model.md's laws written here; the points' places on each body, the carried weights and the
coefficients are the Newton-Euler reference's tables (validation/newton_euler.py ``_RigSupports``).
The air's strip-theory added mass MuJoCo cannot hold (its fluid model is another one): a
configuration with it is refused.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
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
    rig = rig_of(cfg)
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
            if rig is not None and j.kind == "hinge":
                body += _rig_sites(rig, joints.index(j), j)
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
    gravity = _vec(cfg.rig.gravity) if rig is not None else "0 0 0"
    return (f'<mujoco model="solardeploy"><option timestep="{timestep!r}" integrator="RK4" gravity="{gravity}">'
            '<flag contact="disable" constraint="disable"/></option>'
            f'<worldbody>{body}</body></worldbody>'
            f'<tendon>{"".join(tendons)}</tendon></mujoco>')


#: kg m^2, the support bodies' rotational inertia (a point mass: MuJoCo wants a positive inertia)
PAD_INERTIA = 1e-12
#: kg, a support body's mass where the support has no pad (its gravcomp carries the weight; 1e-12 of
#: a panel's mass changes nothing at the comparisons' tolerances)
MASSLESS_PAD = 1e-12


def rig_of(cfg: Config):
    """The Newton-Euler reference's rig of a clamped bus (None: no rig, flight or a plain clamp);
    ValueError where MuJoCo cannot hold it (flexible panels, the air's added mass)."""
    from solardeploy.validation.newton_euler import _RigSupports

    if not cfg.bus.fixed:
        return None
    rig = _RigSupports(cfg, array_tree(cfg))
    active = (np.any(rig.gravity != 0.0) or rig.air[0] > 0.0
              or any(s is not None and (s[1] > 0 or s[2] > 0 or s[3] > 0) for s in rig.supports))
    if not active:
        return None
    if cfg.panel_flex.joints:
        raise ValueError("the MuJoCo comparison on the rig is of rigid panels (panel.flex.joints = 0)")
    if rig.air[0] > 0.0 and rig.added_coefficient > 0.0:
        raise ValueError(f"air.added_mass_coefficient = {rig.added_coefficient!r}: MuJoCo has no strip-theory "
                         "added mass; its comparison on the rig runs with air.added_mass_coefficient = 0")
    return rig


def _rig_sites(rig, i: int, j) -> str:
    """Tree body i's site at its CoM and its support body at S (body frame: the joint at its origin,
    the CoM at j.com), whose gravcomp pushes -(W + m_s) g there (module docstring)."""
    out = f'<site name="com{i + 1}" pos="{_vec(j.com)}"/>'
    support = rig.supports[i + 1]
    if support is not None:
        _, pad, _, _, carried = support
        at = np.asarray(j.com) + support[0]
        mass = pad if pad > 0.0 else MASSLESS_PAD
        compensation = (carried + pad) / mass if np.any(rig.gravity != 0.0) else 0.0
        out += (f'<body name="sup{i + 1}" pos="{_vec(at)}" gravcomp="{compensation!r}">'
                f'<site name="sup{i + 1}" pos="0 0 0"/><inertial pos="0 0 0" mass="{mass!r}" '
                f'diaginertia="{PAD_INERTIA!r} {PAD_INERTIA!r} {PAD_INERTIA!r}"/></body>')
    return out


def _cross(a, b) -> tuple[float, float, float]:
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


class _RigForces:
    """The passive-force callback of the rig (module docstring): qfrc_passive += J^T [F; M] per body
    for its support's friction and the drag at its Gauss points, summed into one force at its CoM
    and its moment there (world axes; ``mj_applyFT``). In Python floats: it runs at every RK4 stage."""

    def __init__(self, model, rig, n_bodies: int) -> None:
        self.gravity = tuple(float(x) for x in rig.gravity)
        g2 = sum(x * x for x in self.gravity)
        self.g2, self.g_norm = g2, g2**0.5
        density, coefficient, self.air_smoothing = rig.air
        self.smoothing = float(rig.smoothing)
        nodes, weights = np.polynomial.legendre.leggauss(4)
        self.items = []
        for i in range(1, n_bodies + 1):
            com = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"com{i}")
            if com < 0:
                continue
            support = rig.supports[i]
            friction = None
            if support is not None and (support[2] > 0.0 or support[3] > 0.0):
                offset, _, mu, viscous, carried = support
                friction = (tuple(float(x) for x in offset), mu * carried * self.g_norm, float(viscous))
            drag = None
            if density > 0.0 and rig.surfaces[i] is not None:
                span, start, stop, width = rig.surfaces[i]
                half, middle = (stop - start) / 2, (stop + start) / 2
                scale = -density * coefficient * width / 2
                drag = [(tuple(float(x) for x in span * (middle + half * node)), float(scale * half * weight))
                        for node, weight in zip(nodes, weights, strict=True)]
            if friction or drag:
                self.items.append((int(model.site_bodyid[com]), com, friction, drag))
        self._velocity = np.zeros(6)
        self._force, self._moment = np.zeros(3), np.zeros(3)

    def __call__(self, model, data) -> None:
        for body, com, friction, drag in self.items:
            m = data.xmat[body].tolist()  # row-major R (body to world)
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, com, self._velocity, 0)
            w0, w1, w2, v0, v1, v2 = self._velocity.tolist()
            w = (w0, w1, w2)
            f = [0.0, 0.0, 0.0]
            moment = [0.0, 0.0, 0.0]
            loads = []
            if friction is not None:
                (o0, o1, o2), coulomb, viscous = friction
                r = (m[0] * o0 + m[1] * o1 + m[2] * o2, m[3] * o0 + m[4] * o1 + m[5] * o2,
                     m[6] * o0 + m[7] * o1 + m[8] * o2)
                c = _cross(w, r)
                vs = (v0 + c[0], v1 + c[1], v2 + c[2])
                g = self.gravity
                along = (g[0] * vs[0] + g[1] * vs[1] + g[2] * vs[2]) / self.g2 if self.g2 > 0.0 else 0.0
                vh = (vs[0] - g[0] * along, vs[1] - g[1] * along, vs[2] - g[2] * along)
                factor = -coulomb / (vh[0] ** 2 + vh[1] ** 2 + vh[2] ** 2 + self.smoothing**2) ** 0.5 - viscous
                loads.append((r, (factor * vh[0], factor * vh[1], factor * vh[2])))
            if drag is not None:
                n = (m[0], m[3], m[6])  # the panel's normal, its x axis, in world axes
                for (p0, p1, p2), weight in drag:
                    r = (m[0] * p0 + m[1] * p1 + m[2] * p2, m[3] * p0 + m[4] * p1 + m[5] * p2,
                         m[6] * p0 + m[7] * p1 + m[8] * p2)
                    c = _cross(w, r)
                    v_n = n[0] * (v0 + c[0]) + n[1] * (v1 + c[1]) + n[2] * (v2 + c[2])
                    size = weight * v_n * (v_n * v_n + self.air_smoothing**2) ** 0.5
                    loads.append((r, (size * n[0], size * n[1], size * n[2])))
            for r, load in loads:
                t = _cross(r, load)
                for a in range(3):
                    f[a] += load[a]
                    moment[a] += t[a]
            self._force[:] = f
            self._moment[:] = moment
            mujoco.mj_applyFT(model, data, self._force, self._moment, data.site_xpos[com], body,
                              data.qfrc_passive)


@contextmanager
def rig_forces(cfg: Config, model) -> Iterator[None]:
    """The rig's passive-force callback installed while the block runs (none where the configuration
    has no support friction or drag); MuJoCo's callbacks are process-wide, so it is removed after."""
    rig = rig_of(cfg)
    forces = _RigForces(model, rig, len(array_tree(cfg))) if rig is not None else None
    if forces is None or not forces.items:
        yield
        return
    mujoco.set_mjcb_passive(forces)
    try:
        yield
    finally:
        mujoco.set_mjcb_passive(None)


def mujoco_hinge_accelerations(cfg: Config, theta: np.ndarray, theta_dot: np.ndarray,
                               engaged: np.ndarray | None = None) -> np.ndarray:
    """MuJoCo's hinge accelerations [rad/s^2] of the frictionless array (on the rig, with its forces)
    at the state (theta, theta_dot) of a clamped bus, with the latch torques of ``engaged`` pawls:
    one ``mj_forward``, the quantity the generated ``forward_dynamics`` gives."""
    if not cfg.bus.fixed or cfg.panel_flex.joints:
        raise ValueError("MuJoCo's hinge accelerations are compared on a clamped bus with rigid panels")
    model = mujoco.MjModel.from_xml_string(mjcf(cfg, 1e-4))
    data = mujoco.MjData(model)
    dep = np.array(cfg.hinges.deployed_angle)
    n = cfg.hinge_count
    data.qpos[:n] = np.asarray(theta, float) - dep
    data.qvel[:n] = np.asarray(theta_dot, float)
    data.qfrc_applied[:n] = contact_torques(cfg, np.asarray(theta, float), np.asarray(theta_dot, float),
                                            engaged) + np.array(per_hinge(cfg.springs.residual_torque, n))
    with rig_forces(cfg, model):
        mujoco.mj_forward(model, data)
    return data.qacc[:n].copy()


@dataclass
class MujocoRun:
    t: np.ndarray
    theta: np.ndarray  #: (n, hinges) rad, docs/model.md's theta
    quat: np.ndarray  #: (n, 4) bus attitude (w, x, y, z)
    position: np.ndarray  #: (n, 3) bus CoM, m
    wall_time: float


def mujoco_deployment(cfg: Config, duration: float, timestep: float = 1e-4,
                      output_step: float = 0.01) -> MujocoRun:
    """Step the frictionless deployment in MuJoCo from the scenario's initial angles (on the rig with
    its forces: module docstring)."""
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
    with rig_forces(cfg, model):
        return _stepped(cfg, model, data, steps, every, hinges_q, hinges_v, dep, residual)


def _stepped(cfg: Config, model, data, steps: int, every: int, hinges_q, hinges_v, dep, residual) -> MujocoRun:
    import time

    n = cfg.hinge_count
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
