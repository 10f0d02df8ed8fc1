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
undefined: null).

Flexible panels (docs/model.md "Flexible panels"): the hinges stay locked and the flexible
rotations q_f (bend and twist of every flexible joint) are free, about the straight panels. The
coordinates are then [omega; q_f] with the bus translation eliminated the same way (the Schur
complement of the v rows of the mass matrix at [theta; 0]: M_r), and with the joints' stiffness K
and damping C (diagonal, on q_f)

    d/dt [e; q_f; omega; q_f_dot] = [[0, I], [-M_r^-1 K~, -M_r^-1 C~]] [...] + [[0], [M_r^-1 [I; 0]]] tau_c

(K~, C~: K and C padded with zeros on the omega rows), y = [e; omega]. The modes are then the
three rigid rotations (0 Hz) and the flexible modes of the free-floating, locked array, each with
its frequency (|lambda| / 2 pi of its eigenvalue pair) and damping ratio (-Re lambda / |lambda|).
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
    #: the rig's modes (runtime/rig_modes.py): modal effective masses along the bus axes [kg] and
    #: inertias about axes through the bus CoM [kg m^2], six values (None: not computed)
    effective_mass: list[float] | None = None

    def as_dict(self) -> dict:
        out = {"frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio, "kind": self.kind,
               "shape": self.shape, "dominant": self.dominant, "principal_moment_kgm2": self.principal_moment}
        if self.effective_mass is not None:
            out["effective_mass_kg"] = self.effective_mass[:3]
            out["effective_inertia_kgm2"] = self.effective_mass[3:]
        return out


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
    blocks = model.entry["state_blocks"]
    n_flex = blocks["flex"]["stop"] - blocks["flex"]["start"] if "flex" in blocks else 0
    m = np.asarray(model.function("mass_matrix")(np.concatenate([theta, np.zeros(n_flex)]), p))  # straight
    m_vv, m_vw, m_ww = m[:3, :3], m[:3, 3:6], m[3:6, 3:6]
    inertia = m_ww - m_vw.T @ np.linalg.solve(m_vv, m_vw)
    return float(np.trace(m_vv) / 3.0), 0.5 * (inertia + inertia.T)


def linearize_locked(model: GeneratedModel, p: np.ndarray, theta: np.ndarray,
                     flexible: tuple[np.ndarray, np.ndarray] | None = None) -> LinearModel:
    """The linear model of the array locked at ``theta`` (module docstring); ``flexible``: the
    flexible rotations' stiffness [N m/rad] and damping [N m s/rad] in state order, for a model with
    flexible panels (their modes then join the rigid rotations)."""
    if flexible is not None and len(flexible[0]):
        return _linearize_flexible(model, p, np.asarray(theta, dtype=float), *flexible)
    mass, inertia = locked_inertia(model, p, theta)
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    b = np.zeros((6, 3))
    b[3:, :] = np.linalg.inv(inertia)
    return LinearModel(a, b, np.eye(6), np.zeros((6, 3)), ATTITUDE_STATES, TORQUE_INPUTS, ATTITUDE_STATES,
                       np.asarray(theta, dtype=float), inertia, mass, tuple(_rigid_modes(inertia, 6)))


def _linearize_flexible(model: GeneratedModel, p: np.ndarray, theta: np.ndarray, stiffness: np.ndarray,
                        damping: np.ndarray) -> LinearModel:
    """The locked array with its flexible rotations free (module docstring)."""
    mass, inertia = locked_inertia(model, p, theta)
    n_f = len(stiffness)
    m = np.asarray(model.function("mass_matrix")(np.concatenate([theta, np.zeros(n_f)]), p))
    keep = np.r_[3:6, 6 + model.n_hinges:6 + model.n_hinges + n_f]  # omega, q_f (hinges locked)
    m_vv, m_vk, m_kk = m[:3, :3], m[:3, keep], m[np.ix_(keep, keep)]
    reduced = m_kk - m_vk.T @ np.linalg.solve(m_vv, m_vk)
    reduced = 0.5 * (reduced + reduced.T)
    n = 3 + n_f
    k_full, c_full = np.zeros((n, n)), np.zeros((n, n))
    k_full[3:, 3:], c_full[3:, 3:] = np.diag(stiffness), np.diag(damping)
    inv = np.linalg.inv(reduced)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n], a[n:, n:] = -inv @ k_full, -inv @ c_full
    b = np.zeros((2 * n, 3))
    b[n:, :] = inv[:, :3]
    names = [f"e[{i}]" for i in range(3)] + model.state_names[model.state_slice("flex")]
    states = (*names, *(f"omega[{i}]" for i in range(3)), *model.state_names[model.state_slice("flex_rate")])
    c = np.zeros((6, 2 * n))
    c[:3, :3], c[3:, n:n + 3] = np.eye(3), np.eye(3)
    modes = list(_rigid_modes(inertia, 2 * n))
    eigenvalues, vectors = np.linalg.eig(a)
    for i in np.argsort(np.abs(eigenvalues)):
        lam = eigenvalues[i]
        if abs(lam) < 1e-9 * max(1.0, float(np.max(np.abs(eigenvalues)))) or lam.imag < 0:
            continue  # the rigid rotations (double zeros), and each complex pair once
        shape = np.real(vectors[:n, i] * np.exp(-1j * np.angle(vectors[np.argmax(np.abs(vectors[:n, i])), i])))
        shape = shape / np.linalg.norm(shape)
        dominant = [names[j] for j in np.argsort(-np.abs(shape)) if abs(shape[j]) >= 0.3]
        modes.append(Mode(float(abs(lam) / (2 * np.pi)), float(-lam.real / abs(lam)), "flexible",
                          [*shape.tolist(), *([0.0] * n)], dominant))
    return LinearModel(a, b, c, np.zeros((6, 3)), states, TORQUE_INPUTS, ATTITUDE_STATES, theta, inertia, mass,
                       tuple(modes))


def _rigid_modes(inertia: np.ndarray, n_states: int) -> list[Mode]:
    """The three rigid rotations about J's principal axes (shapes over the first three states)."""
    moments, axes = np.linalg.eigh(inertia)
    out = []
    for j in range(3):
        shape = axes[:, j] / np.linalg.norm(axes[:, j])
        dominant = [f"e[{i}]" for i in np.argsort(-np.abs(shape)) if abs(shape[i]) >= 0.3]
        out.append(Mode(0.0, None, "rigid rotation", [*shape.tolist(), *([0.0] * (n_states - 3))], dominant,
                        float(moments[j])))
    return out


def modes_table(lin: LinearModel) -> str:
    """The modes as a person reads them."""
    if any(m.effective_mass is not None for m in lin.modes):
        lines = [f"{'mode':>4}  {'f [Hz]':>9}  {'zeta':>7}  {'kind':<10} {'m_eff x, y, z [kg]':>26}  "
                 f"{'I_eff x, y, z [kg m^2]':>26}  dominant"]
        for i, m in enumerate(lin.modes):
            zeta = "-" if m.damping_ratio is None else f"{m.damping_ratio:.4f}"
            eff = m.effective_mass or [float("nan")] * 6
            masses, inertias = (" ".join(f"{v:8.3f}" for v in part) for part in (eff[:3], eff[3:]))
            lines.append(f"{i:>4}  {m.frequency_hz:>9.4f}  {zeta:>7}  {m.kind:<10} {masses:>26}  "
                         f"{inertias:>26}  {', '.join(m.dominant)}")
        return "\n".join(lines)
    lines = [f"{'mode':>4}  {'f [Hz]':>8}  {'zeta':>6}  {'kind':<15} {'I [kg m^2]':>10}  dominant"]
    for i, m in enumerate(lin.modes):
        zeta = "-" if m.damping_ratio is None else f"{m.damping_ratio:.4f}"
        moment = "-" if m.principal_moment is None else f"{m.principal_moment:.2f}"
        lines.append(f"{i:>4}  {m.frequency_hz:>8.4f}  {zeta:>6}  {m.kind:<15} {moment:>10}  "
                     f"{', '.join(m.dominant)}")
    return "\n".join(lines)
