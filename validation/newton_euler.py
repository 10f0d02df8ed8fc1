"""Brute-force reference dynamics: Newton-Euler body by body in numpy, with the hinge friction
iterated to convergence. It shares no code with the symbolic path (modeling/, codegen/).

Axes: the inertial frame aligned with the bus at the instant considered, origin at the bus CoM,
so bus components and inertial components coincide. Each body's CoM acceleration and angular
acceleration are built outward along the chain from (u, u_dot); its rate of change of momentum
is m a and I alpha + omega x I omega; the wrench W_k that the parent exerts on the child at H_k
is the momentum rate of the whole outboard subtree about H_k (nothing else acts on it). The
equations of motion are Kane's projection of those momentum rates on each generalized speed:
total force = 0, total moment about the bus CoM = tau_c, and for hinge k the axial component of
W_k = the hinge torque (drive + cable loops + latch + friction). Every quantity is affine in
u_dot, so one vectorised pass over u_dot = 0 and the unit vectors gives M, the bias, and W_k as
affine functions of u_dot; the friction loop T_f -> u_dot -> W -> N -> T_f is then iterated by
plain fixed-point substitution until the torque stops changing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from solardeploy.modeling.array_tree import array_tree
from solardeploy.modeling.config import Config
from solardeploy.modeling.schema import per_hinge
from solardeploy.validation.hinge_torques import hinge_torques, latch_torques

#: the friction fixed point stops when no hinge torque changes by more than this, relative to
#: the largest hinge torque acting (at least 1 N m): a few units of round-off
FRICTION_TOLERANCE = 1e-13
FRICTION_MAX_ITERATIONS = 100


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` [rad] about the unit vector ``axis``."""
    a = np.asarray(axis, float)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def _skew(a: np.ndarray) -> np.ndarray:
    """The matrix of a x ."""
    a0, a1, a2 = a.tolist()
    return np.array([[0.0, -a2, a1], [a2, 0.0, -a0], [-a1, a0, 0.0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis, broadcasting (np.cross's axis handling costs ~50 us a call)."""
    if a.ndim == 1:
        return b @ _skew(a).T
    if b.ndim == 1:
        return -(a @ _skew(b).T)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _col(x: np.ndarray) -> np.ndarray:
    """Scalar (or batch of scalars) as something that scales a 3-vector."""
    return np.asarray(x)[..., None]


class NewtonEuler:
    """The bus + wings (yoke + panels each) tree in numpy. ``u_dot`` may carry leading batch axes.
    Its bodies and joints are read from the configuration (:mod:`.array_tree`); body 0 is the bus,
    body k + 1 the child of joint k in tree order (the hinges, and with flexible panels their
    joints between); angles, speeds and wrenches here are in that order."""

    def __init__(self, config: Config) -> None:
        c = config
        joints = array_tree(c)
        self.n = len(joints)
        self.joints = joints
        self.parent = [j.parent + 1 for j in joints]  #: the parent body of hinge k (0: the bus)
        self.masses = [c.bus.mass] + [j.mass for j in joints]
        self.inertias = [np.array(c.bus.inertia)] + [j.inertia for j in joints]
        self.axes = [j.axis for j in joints]
        self.deployed = np.array([j.deployed for j in joints])  #: per joint (a flexible joint: 0)
        self.rig = _RigSupports(c, joints) if c.bus.fixed else None  #: the ground rig (docs/model.md)

    def poses(self, theta):
        """Body rotations R_bus_body, CoM positions and hinge points (bus axes, m)."""
        rots, coms, hinges = [np.eye(3)], [np.zeros(3)], []
        for k, joint in enumerate(self.joints):
            p = self.parent[k]
            origin = np.zeros(3) if p == 0 else hinges[p - 1]  # the parent's frame origin
            h = origin + rots[p] @ joint.offset
            r = rots[p] @ rodrigues(joint.axis, theta[k] - self.deployed[k])
            hinges.append(h)
            rots.append(r)
            coms.append(h + r @ joint.com)
        return rots, coms, hinges

    def motion(self, theta, u, u_dot):
        """Per body: angular velocity, angular acceleration, CoM velocity, CoM acceleration."""
        rots, coms, hinges = self.poses(theta)
        v, w = u[0:3], u[3:6]
        w_b, a_w = [w], [u_dot[..., 3:6]]
        v_b, a_v = [v], [u_dot[..., 0:3] + _cross(w, v)]
        for k in range(self.n):
            p = self.parent[k]
            z = rots[k + 1] @ self.axes[k]  # the axis is the same in parent and child axes
            td, tdd = u[6 + k], u_dot[..., 6 + k]
            wk = w_b[p] + z * td
            ak = a_w[p] + _col(tdd) * z + _cross(w_b[p], z * td)
            rh = hinges[k] - coms[p]
            vh = v_b[p] + _cross(w_b[p], rh)
            ah = a_v[p] + _cross(a_w[p], rh) + _cross(w_b[p], _cross(w_b[p], rh))
            rc = coms[k + 1] - hinges[k]
            w_b.append(wk)
            a_w.append(ak)
            v_b.append(vh + _cross(wk, rc))
            a_v.append(ah + _cross(ak, rc) + _cross(wk, _cross(wk, rc)))
        return rots, coms, hinges, w_b, a_w, v_b, a_v

    def kinetic_energy(self, theta, u) -> float:
        rots, _, _, w_b, _, v_b, _ = self.motion(theta, u, np.zeros_like(u))
        t = 0.0
        for j in range(self.n + 1):
            i_world = rots[j] @ self.inertias[j] @ rots[j].T
            t += 0.5 * self.masses[j] * v_b[j] @ v_b[j] + 0.5 * w_b[j] @ i_world @ w_b[j]
        return t

    def body_wrenches(self, theta, u, u_dot):
        """Rate of change of momentum of each body (force; moment about its CoM), inertial axes; on
        the rig, less the rig's loads and with the support's moving mass (so the balances below
        read "momentum rate minus external loads")."""
        rots, coms, hinges, w_b, a_w, v_b, a_v = self.motion(theta, u, u_dot)
        out = []
        for j in range(self.n + 1):
            i_world = rots[j] @ self.inertias[j] @ rots[j].T
            force, moment = self.masses[j] * a_v[j], a_w[j] @ i_world.T + _cross(w_b[j], i_world @ w_b[j])
            if self.rig is not None and j:
                force, moment = self.rig.less_loads(j, self.masses[j], rots[j], w_b[j], a_w[j], v_b[j], a_v[j],
                                                    force, moment)
            out.append((force, moment))
        return rots, coms, hinges, out

    def rig_power(self, theta, u) -> float:
        """The supports' friction and the air's drag power [W] (0 without a rig)."""
        if self.rig is None:
            return 0.0
        rots, _, _, w_b, _, v_b, _ = self.motion(theta, u, np.zeros_like(u))
        total = 0.0
        for j in range(1, self.n + 1):
            if self.rig.supports[j] is not None:
                force, v_s = self.rig.friction(j, rots[j], w_b[j], v_b[j])
                total += float(force @ v_s)
            for r, f in self.rig.drag(j, rots[j], w_b[j], v_b[j]):
                total += float(f @ (v_b[j] + _cross(w_b[j], r)))
        return total

    def _subtree_wrenches(self, coms, hinges, rates) -> list[tuple[np.ndarray, np.ndarray]]:
        """W_k in inertial axes: the outboard subtree's momentum rate about H_k, summed inward
        from the tips (W_k = body k+1's rate about H_k + each outboard W_c moved from H_c to H_k)."""
        out: list[tuple[np.ndarray, np.ndarray] | None] = [None] * self.n
        for k in reversed(range(self.n)):
            f, m = rates[k + 1]
            m = m + _cross(coms[k + 1] - hinges[k], f)
            for c in range(k + 1, self.n):
                if self.parent[c] == k + 1:
                    fc, mc = out[c]
                    m = m + mc + _cross(hinges[c] - hinges[k], fc)
                    f = f + fc
            out[k] = (f, m)
        return out

    def hinge_wrench_stack(self, theta, u, u_dot) -> np.ndarray:
        """W_k = [F; M] in child axes, shape (..., n_hinges, 6)."""
        return self.equations_and_wrenches(theta, u, u_dot)[1]

    def hinge_wrenches(self, theta, u, u_dot) -> np.ndarray:
        """6 x n_hinges, column k = W_k = [F; M] (child axes)."""
        return self.hinge_wrench_stack(theta, u, u_dot).T

    def equations_and_wrenches(self, theta, u, u_dot) -> tuple[np.ndarray, np.ndarray]:
        """Kane's projection of the momentum rates on each speed, [total force; total moment
        about the bus CoM; axial moment of W_k] (..., n_u), which equals M u_dot + bias; and
        W_k = [F; M] in child axes (..., n_hinges, 6)."""
        rots, coms, hinges, rates = self.body_wrenches(theta, u, u_dot)
        force = sum(f for f, _ in rates)
        moment = sum(m + _cross(c, f) for (f, m), c in zip(rates, coms, strict=True))
        subtree = self._subtree_wrenches(coms, hinges, rates)
        axial = [m @ (rots[k + 1] @ self.axes[k]) for k, (_, m) in enumerate(subtree)]
        equations = np.concatenate([force, moment, np.stack(axial, axis=-1)], axis=-1)
        wrenches = np.stack([np.concatenate([f @ rots[k + 1], m @ rots[k + 1]], axis=-1)
                             for k, (f, m) in enumerate(subtree)], axis=-2)
        return equations, wrenches

    def bus_residual(self, theta, u, u_dot, tau_c) -> np.ndarray:
        """Bus Newton-Euler: rate of momentum minus (control torque - every wing root's wrench),
        inertial axes."""
        rots, _coms, hinges, rates = self.body_wrenches(theta, u, u_dot)
        wrenches = self.hinge_wrenches(theta, u, u_dot)
        force, moment = np.zeros(3), np.zeros(3)
        for k in (k for k in range(self.n) if self.parent[k] == 0):
            f = rots[k + 1] @ wrenches[:3, k]
            force = force + f
            moment = moment + rots[k + 1] @ wrenches[3:, k] + _cross(hinges[k], f)
        f0, m0 = rates[0]
        return np.concatenate([f0 + force, m0 - (tau_c - moment)])

    def momentum_rates(self, theta, u, u_dot) -> tuple[np.ndarray, np.ndarray]:
        """d/dt of linear momentum and of angular momentum about the system CoM."""
        _rots, coms, _hinges, rates = self.body_wrenches(theta, u, u_dot)
        m = np.array(self.masses)
        cm = sum(mj * cj for mj, cj in zip(m, coms, strict=True)) / m.sum()
        lin = sum(f for f, _ in rates)
        ang = sum(mo + _cross(c - cm, f) for (f, mo), c in zip(rates, coms, strict=True))
        return lin, ang


class _RigSupports:
    """The rig of a clamped bus (docs/model.md "The rig"), in numbers: gravity at every body's CoM,
    and under each body of a wing its support: the offset from the CoM (body axes), the moving mass,
    the Coulomb coefficient and the viscous drag, on a flexible panel on the piece whose span interval
    holds the point (the outboard one at a boundary), carrying the whole panel's weight."""

    def __init__(self, c: Config, joints) -> None:
        support, n_h = c.rig_support, c.hinge_count
        offset = np.array(support.offset, float)
        offsets = np.tile(offset, (n_h, 1)) if offset.ndim == 1 else offset
        values = {key: per_hinge(getattr(support, key), n_h) for key in ("mass", "friction", "viscous")}
        self.gravity = np.array(c.rig.gravity, float)
        self.smoothing = float(support.friction_velocity)
        hinge_of = []  # the hinge each tree body hangs from (a piece: its panel's hinge)
        for joint in joints:
            hinge_of.append(joint.index if joint.kind == "hinge" else hinge_of[joint.parent])
        self.supports: list = [None] * (len(joints) + 1)
        per_wing = c.panel.count + 1
        # the air on the panels' pieces: (span axis, start, end from the CoM, width) per tree body
        self.air = (float(c.air.density), float(c.air.drag_coefficient), float(c.air.smoothing_velocity))
        self.added_coefficient = float(c.air.added_mass_coefficient)
        widths = per_hinge(c.panel.width, c.wings.count * c.panel.count)
        self.surfaces: list = [None] * (len(joints) + 1)
        for i, (joint, k) in enumerate(zip(joints, hinge_of, strict=True)):
            if k % per_wing and joint.mass > 0.0:
                side = 1.0 if k < per_wing else -1.0
                com = abs(joint.com[1])
                panel = (k // per_wing) * c.panel.count + k % per_wing - 1
                self.surfaces[i + 1] = (np.array([0.0, side, 0.0]), -com, joint.length - com,
                                        float(widths[panel]))
        for k in range(n_h):
            pieces = [i for i, (joint, h) in enumerate(zip(joints, hinge_of, strict=True))
                      if h == k and joint.mass > 0.0]
            carried = sum(joints[i].mass for i in pieces)
            side = 1.0 if k < per_wing else -1.0
            span = sum(joints[i].length for i in pieces)
            at, start = span / 2 + side * offsets[k][1], 0.0
            for n, i in enumerate(pieces):
                end = start + joints[i].length
                last = n == len(pieces) - 1
                if (at < end or last) and (at >= start or n == 0):
                    com_from_start = abs(joints[i].com[1])  # the CoM from its proximal joint, along the span
                    shift = np.array([0.0, side * (span / 2 - start - com_from_start), 0.0])
                    self.supports[i + 1] = (offsets[k] + shift, float(values["mass"][k]),
                                            float(values["friction"][k]), float(values["viscous"][k]), carried)
                    break
                start = end

    def point_velocity(self, j, rot, w, v):
        return v + _cross(w, rot @ self.supports[j][0])

    def friction(self, j, rot, w, v):
        """(the support's friction force at S, inertial axes; S's velocity)."""
        _, _, mu, c, carried = self.supports[j]
        g = self.gravity
        v_s = self.point_velocity(j, rot, w, v)
        g2 = float(g @ g)
        v_h = v_s - g * (g @ v_s) / (g2 + 1e-300)
        speed = np.sqrt(v_h @ v_h + self.smoothing**2)
        return -mu * carried * np.sqrt(g2) * v_h / speed - c * v_h, v_s

    def drag(self, j, rot, w, v):
        """The air's drag on tree body j at the 4 Gauss-Legendre points: [(point from the CoM, force)],
        inertial axes."""
        if self.surfaces[j] is None:
            return []
        density, coefficient, smoothing = self.air
        span, start, end, width = self.surfaces[j]
        half, middle = (end - start) / 2, (end + start) / 2
        normal = rot @ np.array([1.0, 0.0, 0.0])
        out = []
        for node, weight in zip(*np.polynomial.legendre.leggauss(4), strict=True):
            r = rot @ (span * (middle + half * node))
            v_n = normal @ (v + _cross(w, r))
            per_span = -density * coefficient * width / 2 * v_n * np.sqrt(v_n**2 + smoothing**2)
            out.append((r, normal * (per_span * half * weight)))
        return out

    def added_mass(self, j) -> np.ndarray | None:
        """Tree body j's added mass about its CoM, body axes ([v; omega] order): c_a rho pi w^2 / 4
        times the integral of e e^T, e = [n; r x n], along its span (n = x, r = s * span axis)."""
        if self.surfaces[j] is None or self.air[0] == 0.0:
            return None
        span, start, end, width = self.surfaces[j]
        n = np.array([1.0, 0.0, 0.0])
        per_span = self.added_coefficient * self.air[0] * np.pi * width**2 / 4
        e0, e1 = np.concatenate([n, np.zeros(3)]), np.concatenate([np.zeros(3), np.cross(span, n)])
        m0, m1, m2 = end - start, (end**2 - start**2) / 2, (end**3 - start**3) / 3
        return per_span * (m0 * np.outer(e0, e0) + m1 * (np.outer(e0, e1) + np.outer(e1, e0))
                           + m2 * np.outer(e1, e1))

    def less_loads(self, j, mass, rot, w, a_w, v, a_v, force, moment):
        """A body's (momentum rate - rig loads), its support particle's and added mass's rates included."""
        added = self.added_mass(j)
        if added is not None:  # Kirchhoff: A nu_dot + the velocity terms, body axes, then inertial
            vb, wb = v @ rot, w @ rot
            p = added @ np.concatenate([vb, wb])
            spin = np.cross(wb, vb)
            bias = np.concatenate([np.cross(wb, p[:3]) - added[:3, :3] @ spin,
                                   np.cross(wb, p[3:]) + np.cross(vb, p[:3]) - added[3:, :3] @ spin])
            rate = np.concatenate([a_v @ rot, a_w @ rot], axis=-1) @ added.T + bias
            force, moment = force + rate[..., :3] @ rot.T, moment + rate[..., 3:] @ rot.T
        force = force - mass * self.gravity  # its weight at the CoM
        for r, f in self.drag(j, rot, w, v):
            force, moment = force - f, moment - _cross(r, f)
        if self.supports[j] is None:
            return force, moment
        offset, m_s, _, _, carried = self.supports[j]
        r = rot @ offset
        a_s = a_v + _cross(a_w, r) + _cross(w, _cross(w, r))
        f_friction, _ = self.friction(j, rot, w, v)
        particle = m_s * a_s - (-carried * self.gravity + f_friction)
        return force + particle, moment + _cross(r, particle)


def _smooth_norm(x: np.ndarray, eps: float) -> np.ndarray:
    return np.sqrt(np.sum(x * x, axis=-1) + eps * eps) - eps


class ReferenceFriction:
    """The 3-D revolute-joint friction of docs/model.md from the hinge wrenches (numpy), with its
    own table of coefficient laws by name (an unknown law is an error)."""

    def __init__(self, config: Config) -> None:
        self.f = config.friction
        self.axes = np.array(config.hinges.axes, float)
        # the reference's own line per law: its coefficient (times -r_p N), or its torque directly
        laws = {"stribeck": self._stribeck, "lugre": self._lugre, "torque": None}
        if self.f.law not in laws:
            raise ValueError(f"friction.law = {self.f.law!r}: the Newton-Euler reference implements "
                             f"{', '.join(laws)}")
        self.coefficient = laws[self.f.law]
        n = config.hinge_count
        self.static_torque = np.array(per_hinge(self.f.static_torque, n))
        self.dynamic_torque = np.array(per_hinge(self.f.dynamic_torque, n))
        self.has_bristles = self.f.law == "lugre"
        self.viscous = np.array(per_hinge(self.f.viscous, config.hinge_count))  #: N m s/rad per hinge
        self.factor = np.array(per_hinge(self.f.factor, config.hinge_count))  #: on the friction, not the damper

    def radial_load(self, wrench: np.ndarray) -> np.ndarray:
        """Equivalent radial load N_k [N] from W_k (rows, child axes)."""
        f = self.f
        a = self.axes
        force, moment = wrench[:, :3], wrench[:, 3:]
        f_a = np.sum(force * a, axis=1)
        f_r = force - f_a[:, None] * a
        m_b = moment - np.sum(moment * a, axis=1)[:, None] * a
        eps = f.norm_epsilon
        return (f.preload + _smooth_norm(f_r, eps) + f.thrust_radius / f.pin_radius * _smooth_norm(
            f_a[:, None], eps) + 2.0 / f.bearing_span * _smooth_norm(m_b, eps))

    def _g(self, s: np.ndarray) -> np.ndarray:
        f = self.f
        return f.mu_dynamic + (f.mu_static - f.mu_dynamic) * np.exp(-(s / f.stribeck_velocity) ** 2)

    def bristle_rate(self, theta_dot: np.ndarray, z: np.ndarray) -> np.ndarray:
        """LuGre z_dot [m/s]."""
        s = self.f.pin_radius * theta_dot
        return s - self.f.sigma0 * np.abs(s) * z / self._g(s)

    def _stribeck(self, theta_dot: np.ndarray, z: np.ndarray | None) -> np.ndarray:
        s = self.f.pin_radius * theta_dot
        return self._g(s) * np.tanh(s / self.f.tanh_velocity)

    def _lugre(self, theta_dot: np.ndarray, z: np.ndarray | None) -> np.ndarray:
        return self.f.sigma0 * z + self.f.sigma1 * self.bristle_rate(theta_dot, z)

    def torque(self, wrench: np.ndarray, theta_dot: np.ndarray, z: np.ndarray | None) -> np.ndarray:
        """T_f_k on the child about a_k [N m]."""
        f = self.f
        if self.coefficient is None:  # the torque law: levels that do not depend on the wrench
            level = self.dynamic_torque + (self.static_torque - self.dynamic_torque) * np.exp(
                -(theta_dot / f.stribeck_rate) ** 2)
            return -self.factor * level * np.tanh(theta_dot / f.tanh_rate) - self.viscous * theta_dot
        mu = self.coefficient(theta_dot, z)
        return -self.factor * f.pin_radius * self.radial_load(wrench) * mu - self.viscous * theta_dot


class FrictionLoopError(RuntimeError):
    """The friction fixed point did not converge."""


@dataclass
class BruteForceDynamics:
    """Accelerations of the free-floating chain with the friction loop iterated to convergence; with
    ``bus.fixed`` the bus is held (its acceleration zero, its six equations the rig's reaction) and
    only the hinge rows are solved."""

    config: Config
    friction: bool = True
    #: the pawls' states (docs/model.md "Latch model"): set by the integration at located events
    engaged: np.ndarray | None = None
    overloaded: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.chain = NewtonEuler(self.config)
        self.law = ReferenceFriction(self.config)
        self.n = self.config.hinge_count
        tree = self.chain.joints
        self.n_q = len(tree)  #: joint coordinates [theta; flex] (the hinges alone for rigid panels)
        #: each tree joint's coordinate, and the tree positions of the hinges (by index)
        self.order = np.array([j.coordinate for j in tree])
        self.hinge_at = np.array([i for i, j in enumerate(tree) if j.kind == "hinge"])
        self.flex_at = np.array([i for i, j in enumerate(tree) if j.kind != "hinge"], dtype=int)
        self.flex_k = np.array([j.stiffness for j in tree if j.kind != "hinge"])
        self.flex_c = np.array([j.damping for j in tree if j.kind != "hinge"])
        self.fixed = self.config.bus.fixed
        self.n_u = (0 if self.fixed else 6) + self.n_q  #: speeds of the state (no bus ones when fixed)
        self._probe = np.vstack([np.zeros(6 + self.n_q), np.eye(6 + self.n_q)])
        self.iterations = 0
        self.rejected_stages = 0  #: trial stages whose friction loop did not converge

    def accelerations(self, theta, u, tau_c, z=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u_dot, W as (n, 6) child axes, T_f) at (theta, u) with control torque tau_c; theta holds
        the joint coordinates [theta; flex] (the hinge angles for rigid panels), u and u_dot the
        6 + n_q speeds of the free chain (a fixed bus: its six are zero), W the hinges'."""
        probe = self._probe
        n = self.n
        tree_theta = np.asarray(theta)[self.order]  # the tree's order
        tree_u = np.concatenate([u[:6], np.asarray(u[6:])[self.order]])
        g, w = self.chain.equations_and_wrenches(tree_theta, tree_u, probe)
        w = w[:, self.hinge_at]
        bias, mass = g[0], (g[1:] - g[0]).T
        w0, w_a = w[0], w[1:] - w[0]
        free = slice(6, None) if self.fixed else slice(None)  # the unknowns of u_dot
        inverse = np.linalg.inv(mass[free, free])
        joint = np.zeros(self.n_q)
        joint[self.hinge_at] = hinge_torques(self.config, theta[:n], u[6:6 + n], self.engaged, self.overloaded)
        if self.flex_at.size:  # the flexible joints' springs and dampers
            joint[self.flex_at] = (-self.flex_k * tree_theta[self.flex_at]
                                   - self.flex_c * tree_u[6 + self.flex_at])
        applied = np.concatenate([np.zeros(3), tau_c, joint])

        def motion_with(t_f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            rhs = applied.copy()
            rhs[6 + self.hinge_at] += t_f
            u_dot = np.zeros(6 + self.n_q)
            u_dot[free] = inverse @ (rhs - bias)[free]
            wrench = w0 + np.einsum("i,ikl->kl", u_dot, w_a)
            out = u_dot.copy()  # back in coordinate order
            out[6 + self.order] = u_dot[6:]
            return out, wrench

        t_f = np.zeros(self.n)
        u_dot, wrench = motion_with(t_f)
        if not self.friction:
            return u_dot, wrench, t_f
        for i in range(FRICTION_MAX_ITERATIONS):
            t_new = self.law.torque(wrench, u[6:6 + n], z)
            change = np.max(np.abs(t_new - t_f))
            t_f = t_new
            u_dot, wrench = motion_with(t_f)
            scale = max(1.0, float(np.max(np.abs(applied[6:]))), float(np.max(np.abs(t_f))))
            if change <= FRICTION_TOLERANCE * scale:
                self.iterations = max(self.iterations, i + 1)
                return u_dot, wrench, t_f
        raise FrictionLoopError(f"friction loop did not converge in {FRICTION_MAX_ITERATIONS} "
                                f"iterations at theta={theta}, u={u} (last change {change:.3e} N m)")

    def rate(self, y: np.ndarray) -> np.ndarray:
        """d/dt of y = [theta; u; z (lugre)] with no control torque. A trial stage far outside
        the physical range (a too-long step into a latch stop) gets inf, which the integrator's
        error control rejects; an accepted step never carries it (nor a stage whose friction loop
        does not converge)."""
        if not np.all(np.abs(y) < 1e6):
            return np.full_like(y, np.inf)
        n, n_q = self.n, self.n_q
        theta, u = y[:n_q], y[n_q:n_q + self.n_u]
        if self.fixed:
            u = np.concatenate([np.zeros(6), u])
        lugre = self.law.has_bristles
        z = y[n_q + self.n_u:] if lugre else None
        try:
            u_dot, _, _ = self.accelerations(theta, u, np.zeros(3), z)
        except FrictionLoopError:
            # the plain substitution diverges only where the loop gain exceeds 1: LuGre at the
            # hinge rates of a too-long trial step into a latch (sigma1 |s| large); the integrator
            # rejects the stage as for an out-of-range one, so no accepted step carries it
            self.rejected_stages += 1
            return np.full_like(y, np.inf)
        parts = [u[6:], u_dot[6:] if self.fixed else u_dot]
        if lugre:
            parts.append(self.law.bristle_rate(u[6:6 + n], z) if self.friction else np.zeros(n))
        return np.concatenate(parts)


@dataclass
class ReferenceRun:
    t: np.ndarray  #: (m,) s
    theta: np.ndarray  #: (m, n_hinges) rad
    u: np.ndarray  #: (m, 6 + n_hinges) docs/model.md's speeds
    evaluations: int
    friction_iterations: int  #: the most fixed-point iterations any evaluation needed
    wall_time: float  #: s


def reference_deployment(cfg: Config, duration: float, output_step: float = 0.01,
                         friction: bool = True, rtol: float = 1e-11, atol: float = 1e-13,
                         start: tuple[float, np.ndarray] | None = None) -> ReferenceRun:
    """Integrate the brute-force dynamics from rest at the scenario's initial angles (or from
    ``start`` = (t0, y0), y0 = [joint coordinates; speeds; z], no pawl engaged yet), no control,
    with scipy's DOP853 (an integrator independent of the project's DOPRI5). The pawl
    (latch.model pawl) is scipy's terminal events: each hinge's first crossing of x2 engages it, the
    restoring torque reaching latch.hold_torque overloads it, and the integration restarts there."""
    n = cfg.hinge_count
    pawl = cfg.latch.model == "pawl"
    dyn = BruteForceDynamics(cfg, friction=friction, engaged=np.zeros(n, dtype=bool),
                             overloaded=np.zeros(n, dtype=bool))
    y0 = np.zeros(dyn.n_q + dyn.n_u + (n if dyn.law.has_bristles else 0))
    y0[:n] = cfg.scenario.initial_angles  # the flexible joints (after the hinges) straight
    first = 0.0
    if start is not None:
        first, y0 = float(start[0]), np.array(start[1], dtype=float)
    t_out = first + np.arange(0.0, duration + 0.5 * output_step, output_step)
    dep = np.array(cfg.hinges.deployed_angle)
    x2 = dep + cfg.latch.x2_offset
    hold = np.array(per_hinge(cfg.latch.hold_torque, n), dtype=float)
    events = []
    for k in range(n):
        def engage(_t, y, k=k):
            return y[k] - x2[k] if not dyn.engaged[k] else 1.0
        engage.terminal, engage.direction = True, 1.0

        def overload(_t, y, k=k):
            if dyn.overloaded[k] or not (dyn.engaged[k] or not pawl):
                return -1.0
            torque = latch_torques(cfg, y[:n], _speeds(y, dyn)[6:6 + n], dyn.engaged, dyn.overloaded)
            return torque[k] - hold[k]
        overload.terminal, overload.direction = True, 1.0
        events += [engage] if pawl else []
        events.append(overload)
    clock = time.perf_counter()
    ts, ys, nfev, t0 = [], [], 0, first
    while True:
        # a trial stage of a too-long step can overflow (the stiff LuGre bristles): its inf makes
        # scipy's error norm nan and the step is rejected; an accepted state is checked finite below
        wanted = t_out[(t_out >= t0) & ((t_out > t0) | (t0 == first))]
        with np.errstate(invalid="ignore", over="ignore"):
            sol = solve_ivp(lambda _t, y: dyn.rate(y), (t0, float(t_out[-1])), y0, method="DOP853",
                            t_eval=wanted, rtol=rtol, atol=atol, events=events)
        nfev += sol.nfev
        if sol.status == -1:
            raise RuntimeError(f"reference integration failed after t = {t0:.6f} s: {sol.message}")
        seg_t = np.asarray(sol.t, dtype=float)  # scipy gives a list when no output time fell in it
        if seg_t.size:  # a segment between two events may hold no output time
            ts.append(seg_t)
            ys.append(np.reshape(np.asarray(sol.y, dtype=float), (len(y0), -1)))
        if sol.status == 0:
            break
        fired = [(te[0], j) for j, te in enumerate(sol.t_events) if te.size]
        t0, j = min(fired)
        y0 = sol.y_events[j][0]
        k, kind = (j // 2, j % 2) if pawl else (j, 1)
        if kind == 0:
            dyn.engaged[k] = True
        else:
            dyn.overloaded[k] = True
    t = np.concatenate(ts)
    y = np.concatenate(ys, axis=1)
    if not np.all(np.isfinite(y)):
        bad = int(np.argmax(~np.all(np.isfinite(y), axis=0)))
        raise RuntimeError(f"reference integration gave a non-finite state at t = {t[bad]:.6f} s")
    y = y.T
    return ReferenceRun(t, y[:, :n], y[:, dyn.n_q:dyn.n_q + dyn.n_u], nfev, dyn.iterations,
                        time.perf_counter() - clock)


def _speeds(y: np.ndarray, dyn: BruteForceDynamics) -> np.ndarray:
    """The 6 + n_q speeds of the state y (a fixed bus: zeros for its six)."""
    u = y[dyn.n_q:dyn.n_q + dyn.n_u]
    return np.concatenate([np.zeros(6), u]) if dyn.fixed else u
