"""The exported CasADi functions of a :class:`~modeling.model.SymbolicModel` (MODEL.md names).

- ``mass_matrix(theta, p) -> M``
- ``forward_dynamics(x, tau_c, p) -> (x_dot, wrench, tau_friction, friction_residual)``
- ``energy(x, p) -> (kinetic, potential)``
- ``momentum(x, p) -> (linear, angular)`` (about the system CoM, N components)

The friction loop of ``forward_dynamics``
-----------------------------------------
The wrench depends on the accelerations, the friction on the wrench and the accelerations on
the friction. The rigid-body equations are linear in the friction torques T_f:
u_dot = u_dot0 + G T_f with u_dot0 = M^-1 f(T_f = 0), G = M^-1 E; the wrench then is
W = W0 + (A G) T_f. The loop is the n_hinges equation T_f = law(W0 + A G T_f, theta_dot, z),
solved by a fixed number of Newton steps written into the SX graph (so CasADi differentiates
and code-generates it) from the start T_f = law(W0). The friction coefficient times the pin
radius makes the loop strongly contractive (|d law/d T_f| ~ r_p mu ~ 1e-3), so Newton reaches
machine precision in two steps; ``friction_residual`` returns the relative residual
max|T_f - law(W)| / (max|T_f| + r_p preload mu_static) of the returned solution so that a
caller can see convergence. The friction is never lagged by a step.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from codegen.sympy_to_casadi import SxTranslator
from modeling.model import SymbolicModel

NEWTON_STEPS = 3


@dataclass(frozen=True)
class StateLayout:
    """Index ranges of x = [r(3); quat(4); theta(n); v(3); omega(3); theta_dot(n); z(n_z)]."""

    n_hinges: int
    n_z: int

    @property
    def n_q(self) -> int:
        return 7 + self.n_hinges

    @property
    def n_u(self) -> int:
        return 6 + self.n_hinges

    @property
    def n_x(self) -> int:
        return self.n_q + self.n_u + self.n_z

    def names(self) -> list[str]:
        n = self.n_hinges
        return ([f"r[{i}]" for i in range(3)] + [f"quat_{c}" for c in "wxyz"]
                + [f"theta[{k}]" for k in range(n)] + [f"v[{i}]" for i in range(3)]
                + [f"omega[{i}]" for i in range(3)] + [f"theta_dot[{k}]" for k in range(n)]
                + [f"z[{k}]" for k in range(self.n_z)])


class _Builder:
    def __init__(self, model: SymbolicModel) -> None:
        self.model = model
        s = model.states
        self.layout = StateLayout(model.n_hinges, model.n_z)
        self.x = ca.SX.sym("x", self.layout.n_x)
        self.tau_c = ca.SX.sym("tau_c", 3)
        self.p = ca.SX.sym("p", len(model.params))
        self.tau_f = ca.SX.sym("tau_f", model.n_hinges)
        self.wrench_in = ca.SX.sym("W", 6 * model.n_hinges)
        state_syms = list(s.q) + list(s.u) + list(s.z[: model.n_z])
        env = {sym: self.x[i] for i, sym in enumerate(state_syms)}
        env.update({sym: self.p[i] for i, sym in enumerate(model.params.symbols)})
        env.update({sym: self.tau_c[i] for i, sym in enumerate(s.tau_c)})
        env.update({sym: self.tau_f[i] for i, sym in enumerate(s.tau_f)})
        ws = model.wrench_symbols
        for k in range(model.n_hinges):
            for i in range(6):
                env[ws[i, k]] = self.wrench_in[6 * k + i]
        self.tr = SxTranslator(env)
        self.tr.define(model.definitions)

    def theta(self) -> ca.SX:
        n_h = self.model.n_hinges
        return self.x[7:7 + n_h]


def build_functions(model: SymbolicModel) -> dict[str, ca.Function]:
    """All exported functions, keyed by name."""
    b = _Builder(model)
    tr, x, p, lay = b.tr, b.x, b.p, b.layout
    n_h = model.n_hinges

    mass = tr.matrix(model.mass_matrix)
    theta_in = ca.SX.sym("theta", n_h)
    mass_matrix = ca.Function(
        "mass_matrix", [theta_in, p],
        [ca.substitute(mass, b.theta(), theta_in)], ["theta", "p"], ["M"])
    if ca.depends_on(mass_matrix.call([theta_in, p])[0], x):
        raise AssertionError("mass matrix depends on more than theta")

    forcing = tr.matrix(model.forcing)
    forcing0 = ca.substitute(forcing, b.tau_f, ca.DM.zeros(n_h))
    select = ca.jacobian(forcing, b.tau_f)
    sol = ca.solve(mass, ca.horzcat(forcing0, select))
    u_dot0, gain = sol[:, 0], sol[:, 1:]
    wa, wb = tr.matrix(model.wrench_a), tr.matrix(model.wrench_b)
    w0 = ca.mtimes(wa, u_dot0) + wb
    w_gain = ca.mtimes(wa, gain)

    law_expr = tr.matrix(list(model.friction_torque))
    law = ca.Function("friction_law", [b.wrench_in, x, p], [law_expr])
    law_jac = ca.Function("friction_law_jac", [b.wrench_in, x, p],
                          [ca.jacobian(law_expr, b.wrench_in)])
    tf = law(w0, x, p)
    for _ in range(NEWTON_STEPS):
        w = w0 + ca.mtimes(w_gain, tf)
        r = tf - law(w, x, p)
        jac = ca.DM.eye(n_h) - ca.mtimes(law_jac(w, x, p), w_gain)
        tf = tf - ca.solve(jac, r)
    w = w0 + ca.mtimes(w_gain, tf)
    scale = (p[model.params.names.index("friction.pin_radius")]
             * p[model.params.names.index("friction.preload")]
             * p[model.params.names.index("friction.mu_static")])
    residual = ca.norm_inf(tf - law(w, x, p)) / (ca.norm_inf(tf) + scale + 1e-300)
    u_dot = u_dot0 + ca.mtimes(gain, tf)

    x_dot = ca.vertcat(
        tr.matrix(model.position_rate), tr.matrix(model.quaternion_rate),
        x[lay.n_q + 6: lay.n_q + 6 + n_h], u_dot, tr.matrix(model.bristle_rate))
    forward_dynamics = ca.Function(
        "forward_dynamics", [x, b.tau_c, p],
        [x_dot, ca.reshape(w, 6, n_h), tf, residual],
        ["x", "tau_c", "p"], ["x_dot", "wrench", "tau_friction", "friction_residual"])

    energy = ca.Function("energy", [x, p],
                         [tr(model.kinetic_energy), tr(model.potential_energy)],
                         ["x", "p"], ["kinetic", "potential"])
    momentum = ca.Function("momentum", [x, p],
                           [tr.matrix(model.linear_momentum), tr.matrix(model.angular_momentum)],
                           ["x", "p"], ["linear", "angular"])
    return {"mass_matrix": mass_matrix, "forward_dynamics": forward_dynamics,
            "energy": energy, "momentum": momentum}
