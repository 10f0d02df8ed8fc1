"""The modes of the array on its rig (a clamped bus, ``bus.fixed``): the numbers a modal survey
reports, frequencies, damping, dominant coordinates and modal effective masses.

Coordinates: the hinges named free (each with its springs: the drive spring, the cable loops, the
latch as at the given angles) and, with flexible panels, every flexible rotation; the other hinges
locked at their angles. About rest at the given angles (all rates zero), the generated
``forward_dynamics`` of the clamped-bus model is differentiated exactly (CasADi's algorithmic
derivative, not differences): with M(q) its ``mass_matrix`` and A = d x_dot / d x,

    dQ/dq = M A_uq,  dQ/du = M A_uu   (Q: the generalized forces, u = q_dot),

so the stiffness K = -dQ/dq and damping C = -dQ/du restricted to the free coordinates, with M's
block there, give M_r q'' + C_r q' + K_r q = 0. The hinge friction is left out: its smoothed
Coulomb law has at rest a slope set by its regularisation (friction.tanh_velocity), not a physical
damping, and a modal survey is of the linear structure; rotary dampers (friction.viscous) stay in.
So for the rig's supports (docs/model.md "The rig"): their Coulomb friction is left out, their viscous
drag stays; gravity and the supports' weight enter K (a support off the CoM makes a pendulum).

Modes: the undamped problem K_r phi = w^2 M_r phi (K_r symmetrised; it is symmetric to rounding for
springs with a potential), each mode mass-normalised (phi^T M_r phi = 1), its frequency w / 2 pi
and its modal damping ratio phi^T C_r phi / (2 w) (exact for proportional damping). A negative
w^2 is a divergent direction (the given angles are not a stable rest): kind "divergent", its
frequency the divergence rate |w| / 2 pi.

Modal effective masses (base excitation): with the free-floating model of the same array, whose
mass matrix couples the bus speeds [v (bus CoM velocity); omega] (bus axes) to the coordinates by
L = M_[v omega], q (6 x n_r), mode i's participation is Gamma_i = L phi_i and its effective masses
Gamma_i^2: kg along the bus axes, kg m^2 about axes through the bus CoM. Over all modes they sum
to diag(L M_r^-1 L^T), the part of the array the free coordinates carry. They are the array's own:
the free-floating model has no pads and no air, so the pads' masses and the air's added mass (in
M_r, so in the frequencies) are not in L.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from solardeploy.runtime.linear_model import LinearModel, Mode
from solardeploy.runtime.model_store import GeneratedModel

NOTHING_TO_LINEARISE = ("nothing to linearise: on a clamped bus (bus.fixed = true) with rigid panels and "
                        "every hinge locked the array has no degrees of freedom; leave hinges free "
                        "(--free 1,2) or use flexible panels (panel.flex.joints)")
#: a component of a mass-normalised mode shape (divided by its largest) at or above this names its
#: coordinate as dominant
DOMINANT = 0.3


def free_hinge_list(text: str, n_hinges: int) -> list[int]:
    """``--free 1,2``: the hinges left free (numbered from 0); ValueError naming the option."""
    if not text.strip():
        return []
    try:
        hinges = [int(item) for item in text.split(",")]
    except ValueError:
        hinges = None
    if hinges is None or any(not 0 <= k < n_hinges for k in hinges) or len(set(hinges)) != len(hinges):
        raise ValueError(f"--free = {text!r}: allowed a comma-separated list of distinct hinges from 0 to "
                         f"{n_hinges - 1} (hinges numbered from 0), e.g. --free 1,2")
    return sorted(hinges)


def linear_parameters(model: GeneratedModel, p: np.ndarray, zero_friction: Sequence[str]) -> np.ndarray:
    """p with the friction law's coefficients zeroed (the rotary dampers kept), and the rig supports'
    Coulomb friction (their viscous drag kept): module docstring."""
    out = np.array(p, dtype=float)
    for name in (*zero_friction, "rig.support.friction"):
        if name == "friction.viscous":
            continue
        for entry in model.parameter_names:
            if entry == name or entry.startswith(f"{name}["):
                out[model.parameter_position(entry)] = 0.0
    return out


def stiffness_damping(model: GeneratedModel, p: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, ...]:
    """(M, K, C) over all the clamped model's coordinates q = [theta; flex] at rest at ``q0``."""
    import casadi as ca

    if not model.fixed_base:
        raise ValueError("the rig's modes need the clamped-bus model (bus.fixed = true)")
    n_x = model.n_x
    q_index = _indices(model, ("theta", "flex"))
    u_index = _indices(model, ("theta_dot", "flex_rate"))
    x0 = np.zeros(n_x)
    x0[q_index] = q0
    x = ca.SX.sym("x", n_x)
    x_dot = model.function("forward_dynamics")(x, ca.DM.zeros(3), ca.DM(p))[0]
    jac = np.asarray(ca.Function("A", [x], [ca.jacobian(x_dot, x)])(x0))
    mass = np.asarray(model.function("mass_matrix")(q0, p))
    a_uq, a_uu = jac[np.ix_(u_index, q_index)], jac[np.ix_(u_index, u_index)]
    return mass, -mass @ a_uq, -mass @ a_uu


def _indices(model: GeneratedModel, blocks: Sequence[str]) -> list[int]:
    out: list[int] = []
    for block in blocks:
        if block in model.block_ranges:
            start, stop = model.block_ranges[block]
            out.extend(range(start, stop))
    return out


def rig_modes(model: GeneratedModel, p: np.ndarray, theta: np.ndarray, free: Sequence[int],
              zero_friction: Sequence[str], free_model: GeneratedModel | None = None,
              p_free: np.ndarray | None = None) -> LinearModel:
    """The linear model and modes of the clamped array (module docstring): hinges ``free`` free, the
    others locked at ``theta``; ``free_model``/``p_free``: the free-floating model of the same array,
    for the modal effective masses (None: not computed)."""
    theta = np.asarray(theta, dtype=float)
    n_h = model.n_hinges
    q_names = model.state_names[model.state_slice("theta")]
    n_flex = 0
    if "flex" in model.block_ranges:
        q_names = q_names + model.state_names[model.state_slice("flex")]
        n_flex = model.block_ranges["flex"][1] - model.block_ranges["flex"][0]
    q0 = np.concatenate([theta, np.zeros(n_flex)])
    kept = [*free, *range(n_h, n_h + n_flex)]
    if not kept:
        raise ValueError(NOTHING_TO_LINEARISE)
    mass, stiffness, damping = stiffness_damping(model, linear_parameters(model, p, zero_friction), q0)
    m_r, k_r, c_r = (a[np.ix_(kept, kept)] for a in (mass, stiffness, damping))
    m_r, k_r = 0.5 * (m_r + m_r.T), 0.5 * (k_r + k_r.T)
    names = [q_names[i] for i in kept]
    n = len(kept)
    inv = np.linalg.inv(m_r)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n], a[n:, n:] = -inv @ k_r, -inv @ c_r
    coupling = None
    if free_model is not None:
        m_free = np.asarray(free_model.function("mass_matrix")(q0, p_free))
        coupling = m_free[np.ix_(range(6), [6 + i for i in kept])]  # [v; omega] rows, the kept coordinates
    import scipy.linalg

    w2, shapes = scipy.linalg.eigh(k_r, m_r)  # mass-normalised: shapes.T m_r shapes = I
    modes = []
    for j in np.argsort(np.abs(w2)):
        phi = shapes[:, j]
        omega = float(np.sqrt(abs(w2[j])))
        zeta = float(phi @ c_r @ phi / (2.0 * omega)) if omega > 0 else None
        scaled = phi / np.max(np.abs(phi))
        dominant = [names[i] for i in np.argsort(-np.abs(scaled)) if abs(scaled[i]) >= DOMINANT]
        effective = None if coupling is None else (coupling @ phi) ** 2
        modes.append(Mode(omega / (2 * np.pi), zeta, "divergent" if w2[j] < 0 else "elastic",
                          [*(phi / np.linalg.norm(phi)).tolist(), *([0.0] * n)], dominant, None,
                          None if effective is None else [float(e) for e in effective]))
    states = (*names, *(f"{name}_dot" if name.startswith("flex") else name.replace("theta", "theta_dot")
                        for name in names))
    c = np.hstack([np.eye(n), np.zeros((n, n))])
    system_mass = float(np.trace(m_free[:3, :3]) / 3.0) if free_model is not None else float("nan")
    return LinearModel(a, np.zeros((2 * n, 0)), c, np.zeros((n, 0)), states, (), tuple(names), theta, m_r,
                       system_mass, tuple(modes))
