"""Numeric wrappers of the symbolic model, the independent numpy Newton-Euler and hinge torques
(solardeploy.validation, which share no code with modeling/) re-exported for the tests, and the
random states every test draws (:func:`random_state`'s parts, :func:`random_x`'s whole states).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cached_property

import numpy as np

from solardeploy.modeling.model import SymbolicModel
from solardeploy.validation.hinge_torques import hinge_torques
from solardeploy.validation.newton_euler import NewtonEuler

__all__ = ["NewtonEuler", "NumericModel", "hinge_torques", "random_state", "random_x"]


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


def random_x(blocks: Mapping[str, tuple[int, int]], rng: np.random.Generator, deployed: Sequence[float], *,
             angles: tuple[float, float] = (-1.0, 0.2), position: float = 1.0, velocity: float = 0.1,
             rate: float = 0.05, hinge_rates: float = 0.5, flex: float = 0.05, flex_rates: float = 0.5,
             bristles: float = 1e-6) -> np.ndarray:
    """A random state x of a model whose state ``blocks`` map a name to (start, stop) (a
    StateLayout's or a generated model's ``block_ranges``), drawn block by block in x's order: the
    bus position normal with ``position`` m (not drawn when 0), a uniformly random attitude, the
    hinges at ``deployed`` plus a uniform offset in ``angles`` rad, then normal speeds of the given
    scales (m/s, rad/s) and bristle deflections (m)."""
    stop = max(b for _, b in blocks.values())
    x = np.zeros(stop)
    scales = {"r": position, "v": velocity, "omega": rate, "theta_dot": hinge_rates, "flex": flex,
              "flex_rate": flex_rates, "z": bristles}
    for name, (a, b) in sorted(blocks.items(), key=lambda kv: kv[1]):
        if b == a:
            continue
        if name == "quat":
            quat = rng.normal(size=4)
            x[a:b] = quat / np.linalg.norm(quat)
        elif name == "theta":
            x[a:b] = np.asarray(deployed, dtype=float) + rng.uniform(angles[0], angles[1], b - a)
        elif scales[name]:
            x[a:b] = rng.normal(size=b - a) * scales[name]
    return x


def blocks_of(layout) -> dict[str, tuple[int, int]]:
    """(start, stop) of each block of a StateLayout."""
    return {b.name: (b.start, b.stop) for b in layout.blocks()}


def random_state(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """theta anywhere in the deployment range, moderate speeds and loads."""
    theta = rng.uniform(-0.5, 3.5, n)
    u = np.concatenate([rng.normal(0, 0.1, 3), rng.normal(0, 0.05, 3), rng.normal(0, 0.3, n)])
    tau_c = rng.normal(0, 1.0, 3)
    tau_f = rng.normal(0, 0.1, n)
    return theta, u, tau_c, tau_f
