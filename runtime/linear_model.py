"""A linear model of the array for attitude-control design: the bus and the array with every hinge
locked, about rest.

A latched hinge sits in its latch's dead band, where the latch torque and its stiffness are zero,
so "locked" is the well-posed model of a latched array (and, at given angles, of an array held
part-way for design along the deployment). Locked, the system is one rigid body carried by the
bus: with the speeds u = [v (bus CoM velocity, bus axes); omega (bus rate, bus axes)] its kinetic
energy is 1/2 u^T M_b u, M_b the bus block of the generated ``mass_matrix`` at the hinge angles.
The bus translation is eliminated through zero linear momentum (the system CoM at rest: the
control torque is internal to nothing and external to the system, so it moves no CoM), which
leaves the rotational inertia about the system CoM, the Schur complement

    J = M_ww - M_wv M_vv^-1 M_vw   (kg m^2, bus axes),

and the linear model about rest (attitude error e as a rotation vector, rate omega):

    d/dt [e; omega] = [[0, I], [0, 0]] [e; omega] + [[0], [J^-1]] tau_c,   y = [e; omega].

Its modes are the three rigid-body rotations about the principal axes of J, at 0 Hz (damping
undefined: null). Flexible panels (issue 37) add their modes here when they land.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from solardeploy.runtime.model_store import GeneratedModel


@dataclass(frozen=True)
class Mode:
    """One mode of the linear model."""

    frequency_hz: float
    damping_ratio: float | None  #: None for a rigid-body mode
    kind: str  #: "rigid rotation" (flexible modes: "flexible")
    shape: list[float]  #: the mode shape in the model's coordinates (unit length)
    dominant: list[str]  #: the coordinates that carry most of it
    principal_moment: float | None = None  #: kg m^2, a rigid rotation's inertia about its axis

    def as_dict(self) -> dict:
        return {"frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio, "kind": self.kind,
                "shape": self.shape, "dominant": self.dominant, "principal_moment_kgm2": self.principal_moment}


@dataclass(frozen=True)
class LinearModel:
    """x_dot = A x + B u, y = C x + D u, with the names of x, u and y (SI units, bus axes)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    theta: np.ndarray  #: rad, the locked hinge angles
    inertia: np.ndarray  #: kg m^2, J about the system CoM, bus axes
    mass: float  #: kg, the whole system
    modes: tuple[Mode, ...] = field(default_factory=tuple)


ATTITUDE_STATES = ("e[0]", "e[1]", "e[2]", "omega[0]", "omega[1]", "omega[2]")
TORQUE_INPUTS = ("tau_c[0]", "tau_c[1]", "tau_c[2]")


def locked_inertia(model: GeneratedModel, p: np.ndarray, theta: np.ndarray) -> tuple[float, np.ndarray]:
    """The system's mass [kg] and its inertia about the system CoM [kg m^2, bus axes] with the
    hinges locked at ``theta`` (the Schur complement of the generated mass matrix's bus block)."""
    if model.fixed_base:
        raise ValueError("bus.fixed = true: the bus is clamped, so there is no attitude to linearise; "
                         "linearize a free-floating configuration")
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (model.n_hinges,) or not np.all(np.isfinite(theta)):
        raise ValueError(f"hinge angles {theta.tolist()}: need {model.n_hinges} finite angles (rad)")
    m = np.asarray(model.function("mass_matrix")(theta, p))
    m_vv, m_vw, m_ww = m[:3, :3], m[:3, 3:6], m[3:6, 3:6]
    inertia = m_ww - m_vw.T @ np.linalg.solve(m_vv, m_vw)
    return float(np.trace(m_vv) / 3.0), 0.5 * (inertia + inertia.T)


def linearize_locked(model: GeneratedModel, p: np.ndarray, theta: np.ndarray) -> LinearModel:
    """The linear model of the array locked at ``theta`` (module docstring)."""
    mass, inertia = locked_inertia(model, p, theta)
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    b = np.zeros((6, 3))
    b[3:, :] = np.linalg.inv(inertia)
    moments, axes = np.linalg.eigh(inertia)
    modes = []
    for j in range(3):
        shape = axes[:, j] / np.linalg.norm(axes[:, j])
        order = np.argsort(-np.abs(shape))
        dominant = [f"e[{i}]" for i in order if abs(shape[i]) >= 0.3]
        modes.append(Mode(0.0, None, "rigid rotation", [*shape.tolist(), 0.0, 0.0, 0.0], dominant,
                          float(moments[j])))
    return LinearModel(a, b, np.eye(6), np.zeros((6, 3)), ATTITUDE_STATES, TORQUE_INPUTS, ATTITUDE_STATES,
                       np.asarray(theta, dtype=float), inertia, mass, tuple(modes))


def modes_table(lin: LinearModel) -> str:
    """The modes as a person reads them."""
    lines = [f"{'mode':>4}  {'f [Hz]':>8}  {'zeta':>6}  {'kind':<15} {'I [kg m^2]':>10}  dominant"]
    for i, m in enumerate(lin.modes):
        zeta = "-" if m.damping_ratio is None else f"{m.damping_ratio:.4f}"
        moment = "-" if m.principal_moment is None else f"{m.principal_moment:.2f}"
        lines.append(f"{i:>4}  {m.frequency_hz:>8.4f}  {zeta:>6}  {m.kind:<15} {moment:>10}  "
                     f"{', '.join(m.dominant)}")
    return "\n".join(lines)
