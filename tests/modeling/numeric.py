"""Numeric wrappers of the symbolic model and an independent numpy Newton-Euler.

The Newton-Euler here works in inertial axes aligned with the bus at the instant considered,
body by body, with explicit sums over each outboard subtree: it shares no code with the
recursive body-axis formulation of modeling.kane.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from modeling.config import Config
from modeling.model import SymbolicModel


class NumericModel:
    """Float evaluation of a SymbolicModel at parameter vector p."""

    def __init__(self, model: SymbolicModel, p: np.ndarray) -> None:
        self.model = model
        self.p = np.asarray(p, dtype=float)
        s = model.states
        self.n = model.n_hinges
        self.n_u = model.n_u
        self._args = list(model.params.symbols) + list(s.theta) + list(s.u) + list(s.tau_c) + list(
            s.tau_f)

    @cached_property
    def _mass(self):
        return self.model.lambdify(self._args, list(self.model.mass_matrix))

    @cached_property
    def _forcing(self):
        return self.model.lambdify(self._args, list(self.model.forcing))

    @cached_property
    def _wrench(self):
        return self.model.lambdify(self._args, list(self.model.wrench_a) + list(self.model.wrench_b))

    @cached_property
    def _energy(self):
        return self.model.lambdify(self._args, [self.model.kinetic_energy, self.model.potential_energy])

    def _call(self, fn, theta, u=None, tau_c=None, tau_f=None):
        u = np.zeros(self.n_u) if u is None else u
        tau_c = np.zeros(3) if tau_c is None else tau_c
        tau_f = np.zeros(self.n) if tau_f is None else tau_f
        return fn(*self.p, *theta, *u, *tau_c, *tau_f)

    def mass_matrix(self, theta) -> np.ndarray:
        return self._call(self._mass, theta).reshape(self.n_u, self.n_u)

    def forcing(self, theta, u, tau_c, tau_f) -> np.ndarray:
        return self._call(self._forcing, theta, u, tau_c, tau_f)

    def accelerations(self, theta, u, tau_c, tau_f) -> np.ndarray:
        return np.linalg.solve(self.mass_matrix(theta), self.forcing(theta, u, tau_c, tau_f))

    def wrench(self, theta, u, u_dot) -> np.ndarray:
        """6 x n_hinges, column k = W_k = [F; M] (child axes)."""
        ab = self._call(self._wrench, theta, u)
        na = 6 * self.n * self.n_u
        a = ab[:na].reshape(6 * self.n, self.n_u)
        return (a @ u_dot + ab[na:]).reshape(self.n, 6).T

    def energy(self, theta, u) -> tuple[float, float]:
        t, v = self._call(self._energy, theta, u)
        return float(t), float(v)


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, float)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


class NewtonEuler:
    """Independent numeric chain in inertial axes (bus frame = inertial at this instant)."""

    def __init__(self, config: Config) -> None:
        c = config
        self.n = c.hinge_count
        self.masses = [c.bus.mass, c.yoke.mass] + [c.panel.mass] * c.panel.count
        self.inertias = [np.array(c.bus.inertia), np.array(c.yoke.inertia)] + [
            np.array(c.panel.inertia)] * c.panel.count
        self.lengths = [0.0, c.yoke.length] + [c.panel.length] * c.panel.count
        self.axes = [np.array(a, float) for a in c.hinges.axes]
        self.deployed = np.array(c.hinges.deployed_angle)
        self.root = np.array(c.hinges.root_point, float)

    def poses(self, theta):
        """Body rotations R_bus_body, CoM positions and hinge points (bus axes, m)."""
        rots, coms, hinges = [np.eye(3)], [np.zeros(3)], []
        for k in range(self.n):
            rp = rots[k]
            h = self.root if k == 0 else coms[k] + rp @ np.array([0, self.lengths[k] / 2, 0])
            r = rp @ rodrigues(self.axes[k], theta[k] - self.deployed[k])
            hinges.append(h)
            rots.append(r)
            coms.append(h + r @ np.array([0, self.lengths[k + 1] / 2, 0]))
        return rots, coms, hinges

    def motion(self, theta, u, u_dot):
        """Per body: angular velocity, angular acceleration, CoM velocity, CoM acceleration."""
        rots, coms, hinges = self.poses(theta)
        v, w = u[0:3], u[3:6]
        w_b, a_w = [w], [u_dot[3:6]]
        v_b, a_v = [v], [u_dot[0:3] + np.cross(w, v)]
        for k in range(self.n):
            z = rots[k] @ self.axes[k]
            td, tdd = u[6 + k], u_dot[6 + k]
            wk = w_b[k] + z * td
            ak = a_w[k] + z * tdd + np.cross(w_b[k], z * td)
            rh = hinges[k] - coms[k]
            vh = v_b[k] + np.cross(w_b[k], rh)
            ah = a_v[k] + np.cross(a_w[k], rh) + np.cross(w_b[k], np.cross(w_b[k], rh))
            rc = coms[k + 1] - hinges[k]
            w_b.append(wk)
            a_w.append(ak)
            v_b.append(vh + np.cross(wk, rc))
            a_v.append(ah + np.cross(ak, rc) + np.cross(wk, np.cross(wk, rc)))
        return rots, coms, hinges, w_b, a_w, v_b, a_v

    def kinetic_energy(self, theta, u) -> float:
        rots, _, _, w_b, _, v_b, _ = self.motion(theta, u, np.zeros_like(u))
        t = 0.0
        for j in range(self.n + 1):
            i_world = rots[j] @ self.inertias[j] @ rots[j].T
            t += 0.5 * self.masses[j] * v_b[j] @ v_b[j] + 0.5 * w_b[j] @ i_world @ w_b[j]
        return t

    def body_wrenches(self, theta, u, u_dot):
        """Rate of change of momentum of each body (force; moment about its CoM), inertial axes."""
        rots, coms, hinges, w_b, a_w, _v_b, a_v = self.motion(theta, u, u_dot)
        out = []
        for j in range(self.n + 1):
            i_world = rots[j] @ self.inertias[j] @ rots[j].T
            out.append((self.masses[j] * a_v[j], i_world @ a_w[j] + np.cross(w_b[j], i_world @ w_b[j])))
        return rots, coms, hinges, out

    def hinge_wrenches(self, theta, u, u_dot) -> np.ndarray:
        """W_k = sum over the outboard subtree of its momentum rate about H_k, child axes."""
        rots, coms, hinges, rates = self.body_wrenches(theta, u, u_dot)
        w = np.zeros((6, self.n))
        for k in range(self.n):
            force = np.zeros(3)
            moment = np.zeros(3)
            for j in range(k + 1, self.n + 1):
                f, m = rates[j]
                force += f
                moment += m + np.cross(coms[j] - hinges[k], f)
            rc = rots[k + 1]
            w[:3, k] = rc.T @ force
            w[3:, k] = rc.T @ moment
        return w

    def bus_residual(self, theta, u, u_dot, tau_c) -> np.ndarray:
        """Bus Newton-Euler: rate of momentum minus (control torque - hinge-1 wrench), inertial axes."""
        rots, _coms, hinges, rates = self.body_wrenches(theta, u, u_dot)
        w1 = self.hinge_wrenches(theta, u, u_dot)[:, 0]
        f1 = rots[1] @ w1[:3]
        m1 = rots[1] @ w1[3:]
        f0, m0 = rates[0]
        return np.concatenate([f0 + f1, m0 - (tau_c - m1 - np.cross(hinges[0], f1))])

    def momentum_rates(self, theta, u, u_dot) -> tuple[np.ndarray, np.ndarray]:
        """d/dt of linear momentum and of angular momentum about the system CoM."""
        _rots, coms, _hinges, rates = self.body_wrenches(theta, u, u_dot)
        m = np.array(self.masses)
        cm = sum(mj * cj for mj, cj in zip(m, coms, strict=True)) / m.sum()
        lin = sum(f for f, _ in rates)
        ang = sum(mo + np.cross(c - cm, f) for (f, mo), c in zip(rates, coms, strict=True))
        return lin, ang


def random_state(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """theta anywhere in the deployment range, moderate speeds and loads."""
    theta = rng.uniform(-0.5, 3.5, n)
    u = np.concatenate([rng.normal(0, 0.1, 3), rng.normal(0, 0.05, 3), rng.normal(0, 0.3, n)])
    tau_c = rng.normal(0, 1.0, 3)
    tau_f = rng.normal(0, 0.1, n)
    return theta, u, tau_c, tau_f


def _step(x, x0, h0, x1, h1):
    if x <= x0:
        return h0
    if x >= x1:
        return h1
    s = (x - x0) / (x1 - x0)
    return h0 + (h1 - h0) * s * s * (3 - 2 * s)


def hinge_torques(config: Config, theta, theta_dot) -> np.ndarray:
    """Drive + cable-loop + latch torques (numpy, from the paper's formulas)."""
    c = config
    n = c.hinge_count
    dep = np.array(c.hinges.deployed_angle)
    t = c.springs.k_drive * (dep - theta)
    k1 = c.ccl.cable_stiffness * c.ccl.r1**2
    ks = [k1] + [k1 / 4] * (n - 2)
    # V = k1/2 (2 t0 - t1)^2 + sum_j kj/2 (tj - tj+1)^2
    q = np.zeros(n)
    q[0] -= ks[0] * (2 * theta[0] - theta[1]) * 2
    q[1] += ks[0] * (2 * theta[0] - theta[1])
    for j in range(1, n - 1):
        q[j] -= ks[j] * (theta[j] - theta[j + 1])
        q[j + 1] += ks[j] * (theta[j] - theta[j + 1])
    la = c.latch
    lock = np.zeros(n)
    for k in range(n):
        x1, x2, x3, x4 = (dep[k] + o for o in (la.x1_offset, la.x2_offset, la.x3_offset, la.x4_offset))
        x, xd = theta[k], theta_dot[k]
        if x < x3:
            b = max(0.0, la.k * (x3 - x) ** la.e - _step(x, x3 - la.d, la.cmax, x3, 0.0) * xd)
        elif x > x4:
            b = min(0.0, -la.k * (x - x4) ** la.e - _step(x, x4, 0.0, x4 + la.d, la.cmax) * xd)
        else:
            b = 0.0
        lock[k] = _step(x, x1, 0.0, x2, 1.0) * b
    return t + q + lock
