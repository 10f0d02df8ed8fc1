"""The exported CasADi functions of a :class:`~modeling.model.SymbolicModel` (names as in docs/model.md).

- ``mass_matrix(theta, p) -> M``
- ``forward_dynamics(x, tau_c, p) -> (x_dot, wrench, tau_friction, friction_residual, tau_latch)``
- ``implicit_dynamics(x, x_dot, tau_c, p) -> residual`` and its directional derivative
  ``implicit_dynamics_jvp(x, x_dot, tau_c, p, dx, dx_dot) -> d_residual``
- ``energy(x, p) -> (kinetic, potential)``
- ``momentum(x, p) -> (linear, angular)`` (about the system CoM, N components)
- ``hinge_torques(x, p) -> (drive, cable_loop, latch)`` (the applied hinge torques apart)
- ``hinge_loads(wrench, p) -> (radial, axial, bending)`` (|F_r|, |F_a|, |M_b| of each hinge: the
  split of modeling/loads.py, which the C core calls and the tuning graph uses)
- ``controller(e, e_dot, p) -> tau_c`` (fuzzy adaptive PD), ``pd_controller`` (plain PD),
  ``attitude_error(quat, quat_ref) -> e`` (codegen/control_laws.py)

How they are computed
---------------------
``forward_dynamics`` and ``implicit_dynamics`` are the O(n) recursions of
:mod:`codegen.recursive_dynamics` (articulated-body forward dynamics with the friction loop closed
by Newton articulated sweeps, or by substitution for laws whose registry entry says so,
and for small arrays by Newton on the explicit n_h x n_h system; recursive Newton-Euler for the
residual), so their generated
code grows linearly with the panel count; ``mass_matrix`` is the composite-rigid-body algorithm
(O(n) composite inertias, then the n_u^2 entries). ``energy`` and ``momentum`` are the SymPy
expressions of the model. The dense Kane forward dynamics (``build_kane_forward_dynamics``) is not
exported: it is the reference the tests hold the recursion to.

The implicit form
-----------------
``implicit_dynamics`` is zero exactly when x_dot is the motion: its rows are
r_dot - R(quat) v, quat_dot - 0.5 quat (x) (0, omega), theta_dot - u_theta, the Kane rows
M u_dot - f(T_f) with T_f = law(W(u_dot)) (by recursive Newton-Euler: the bus wrench balance and
the hinge torque balances), and z_dot - z_rate(W(u_dot)). The friction loop is then part of the
system an implicit integrator solves; no inner iteration is needed. ``implicit_dynamics_jvp`` is
the forward directional derivative (d res/d x) dx + (d res/d x_dot) dx_dot, O(n) per call: a
Newton-Krylov solver uses it as is, and n_x calls give the dense Jacobian blocks. (A dense
Jacobian function would have n_x^2 outputs and code that grows with the square of the panel count.)
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca

from solardeploy.codegen.control_laws import build_attitude_error, build_controller, build_pd_controller
from solardeploy.codegen.recursive_dynamics import (
    FIXED_POINT_PASSES,
    RESPONSE_MATRIX_MAX_HINGES,
    RESPONSE_NEWTON_STEPS,
    ArticulatedChain,
    FrictionLoopSolution,
    HingeFrictionLaw,
    bus_rates,
    closed_friction_loop,
    composite_mass_matrix,
    factor_spd,
    fixed_point_friction_loop,
    inverse_dynamics,
    response_matrix_friction_loop,
    solve_factored,
)
from solardeploy.codegen.recursive_dynamics import NEWTON_STEPS as LOOP_NEWTON_STEPS
from solardeploy.codegen.sympy_to_casadi import SxTranslator
from solardeploy.modeling.friction_laws import friction_law
from solardeploy.modeling.model import SymbolicModel
from solardeploy.modeling.topology import build_topology
from solardeploy.modeling.wrench_split import hinge_load_magnitudes

NEWTON_STEPS = 2


def recursive_forward_dynamics(b: _Builder, law: HingeFrictionLaw, scale: ca.SX
                               ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """(u_dot, wrench, tau_friction, friction_residual) by the O(n) articulated-body recursion
    with the friction loop closed inside (:mod:`codegen.recursive_dynamics`)."""
    model = b.model
    chain = b.chain()
    applied = b.applied_torques()
    if friction_law(model.friction_law).friction_loop == "none":  # the torque does not depend on W
        tf = law.torque(ca.SX.zeros(6 * model.n_hinges, 1))
        motion = chain.solve(applied + b.with_flex(tf), (ca.SX.zeros(3, 1), b.tau_c), with_velocity_terms=True)
        return b.u_rates(motion.u_dot), motion.wrench, tf, ca.SX(0.0)  # no loop: the residual is exactly 0
    rigid = chain.solve(applied, (ca.SX.zeros(3, 1), b.tau_c), with_velocity_terms=True)
    loop = friction_loop_of(model)(chain, rigid, law, scale)
    return b.u_rates(loop.u_dot), loop.wrench, loop.tau_friction, loop.residual


def friction_loop_of(model: SymbolicModel) -> Callable[..., FrictionLoopSolution]:
    """How forward_dynamics closes the friction loop for this structure (chosen by measurement,
    :mod:`codegen.recursive_dynamics`): Newton on the explicit n_h x n_h system up to
    RESPONSE_MATRIX_MAX_HINGES hinges, else the O(n) loop the law's registry entry names
    (substitution, or Newton articulated sweeps)."""
    loop_class = friction_law(model.friction_law).friction_loop
    if model.n_hinges <= RESPONSE_MATRIX_MAX_HINGES:
        return lambda chain, rigid, law, scale: response_matrix_friction_loop(
            chain, rigid, law, scale, RESPONSE_NEWTON_STEPS[loop_class])
    if loop_class == "fixed_point":
        return lambda chain, rigid, law, scale: fixed_point_friction_loop(
            chain, rigid, law, scale, FIXED_POINT_PASSES)
    return lambda chain, rigid, law, scale: closed_friction_loop(
        chain, rigid, law, scale, LOOP_NEWTON_STEPS)


def cholesky_solve(a: ca.SX, b: ca.SX) -> ca.SX:
    """Solve a x = b for symmetric positive definite a by an unrolled Cholesky factorisation
    (2.5 times fewer SX instructions than ``ca.solve``, a symbolic QR), column by column."""
    factor = factor_spd(a)
    return ca.horzcat(*[solve_factored(*factor, b[:, c]) for c in range(b.shape[1])])


def _require_kane(model: SymbolicModel) -> None:
    if not model.has_kane:
        raise ValueError("this model was derived without Kane's equations (derive(..., with_kane=True) "
                         "for the dense reference forms)")


class _Builder:
    def __init__(self, model: SymbolicModel) -> None:
        self.model = model
        s = model.states
        self.layout = model.spec.layout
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
        return self.x[self.layout.slice("theta")]

    def joint_angles(self) -> ca.SX:
        """[theta; flex]: the joint coordinates (the hinge angles alone for rigid panels)."""
        if not self.layout.n_flex:
            return self.theta()
        return ca.vertcat(self.theta(), self.x[self.layout.slice("flex")])

    def joint_rates(self) -> ca.SX:
        """[theta_dot; flex_rate]."""
        rates = self.x[self.layout.slice("theta_dot")]
        return rates if not self.layout.n_flex else ca.vertcat(rates, self.x[self.layout.slice("flex_rate")])

    def with_flex(self, hinge: ca.SX) -> ca.SX:
        """Per-hinge torques as joint torques (zeros at the flexible rotations)."""
        return hinge if not self.layout.n_flex else ca.vertcat(hinge, ca.SX.zeros(self.layout.n_flex, 1))

    def applied_torques(self) -> ca.SX:
        """The applied joint torques without friction: the hinges' (drive + cable + latch + stowed
        stop) and the flexible rotations' springs and dampers (N m)."""
        hinge = self.tr.matrix(self.model.hinge_torque)
        return hinge if not self.layout.n_flex else ca.vertcat(hinge, self.tr.matrix(self.model.flex_torque))

    def bus_velocity(self) -> tuple[ca.SX, ca.SX]:
        """(v, omega) of the bus, bus axes (zero for a fixed bus)."""
        if self.model.fixed_base:
            return ca.SX.zeros(3, 1), ca.SX.zeros(3, 1)
        lay = self.layout
        return self.x[lay.slice("v")], self.x[lay.slice("omega")]

    def chain(self, theta_dot: ca.SX | None = None) -> ArticulatedChain:
        """The articulated-body recursion at the state x (hinge rates ``theta_dot`` if given)."""
        v, omega = self.bus_velocity()
        rates = self.joint_rates() if theta_dot is None else theta_dot
        return ArticulatedChain(build_topology(self.model.params), self.tr, self.joint_angles(), rates, v,
                                omega, fixed_base=self.model.fixed_base)

    def u_rates(self, u_dot: ca.SX) -> ca.SX:
        """du/dt from a recursion's u_dot (bus part the classical acceleration; none for a fixed bus)."""
        if self.model.fixed_base:
            return u_dot[6:]
        v, omega = self.bus_velocity()
        return ca.vertcat(bus_rates(u_dot, v, omega), u_dot[6:])


def build_functions(model: SymbolicModel) -> dict[str, ca.Function]:
    """All exported functions, keyed by name."""
    b = _Builder(model)
    tr, x, p, lay = b.tr, b.x, b.p, b.layout
    n_h = model.n_hinges

    n_flex = lay.n_flex  # with flexible panels M is a function of the joint coordinates [theta; flex]
    angles_name = "joint_angles" if n_flex else "theta"
    theta_in = ca.SX.sym(angles_name, n_h + n_flex)
    mass = composite_mass_matrix(build_topology(model.params), tr, theta_in)
    mass_matrix = ca.Function(  # a fixed bus: the joint block only (u = theta_dot)
        "mass_matrix", [theta_in, p], [mass[6:, 6:] if model.fixed_base else mass], [angles_name, "p"], ["M"])

    law_expr = tr.matrix(list(model.friction_torque))
    at = model.params.index
    scale = p[at["friction.pin_radius"]] * p[at["friction.preload"]] * p[at["friction.mu_static"]]
    hinge_law = HingeFrictionLaw(law_expr, b.wrench_in, ca.vertcat(x, p))

    kinematics = ca.vertcat(tr.matrix(model.position_rate), tr.matrix(model.quaternion_rate),
                            b.joint_rates())
    bristle_rate = tr.matrix(model.bristle_rate)
    potential = tr(model.potential_energy)
    tau_latch = tr.matrix(model.hinge_torque) + ca.jacobian(potential, b.theta()).T

    # flexible panels: the dampers' power, for the core's energy balance (rigid models: no such output)
    damping = [tr(model.structural_damping_power)] if lay.n_flex else []
    # a clamped bus on its rig: the supports' friction power, booked with the hinge friction's work
    rig = [tr(model.rig_power)] if model.fixed_base else []

    def fd_outputs(u_dot: ca.SX, w: ca.SX, tf: ca.SX, residual: ca.SX) -> list[ca.SX]:
        x_dot = ca.vertcat(kinematics, u_dot, ca.substitute(bristle_rate, b.wrench_in, w))
        return [x_dot, ca.reshape(w, 6, n_h), tf, residual, tau_latch, *damping, *rig]

    fd_names = (["x", "tau_c", "p"], ["x_dot", "wrench", "tau_friction", "friction_residual", "tau_latch"]
                + ["damping_power"] * len(damping) + ["rig_power"] * len(rig))
    forward_dynamics = ca.Function("forward_dynamics", [x, b.tau_c, p],
                                   fd_outputs(*recursive_forward_dynamics(b, hinge_law, scale)), *fd_names)

    x_dot_in = ca.SX.sym("x_dot", lay.n_x)
    implicit_dynamics = ca.Function(
        "implicit_dynamics", [x, x_dot_in, b.tau_c, p],
        [implicit_residual(b, x_dot_in, kinematics, bristle_rate, hinge_law.torque)],
        ["x", "x_dot", "tau_c", "p"], ["residual"])
    dx, dx_dot = ca.SX.sym("dx", lay.n_x), ca.SX.sym("dx_dot", lay.n_x)
    residual_sym = implicit_dynamics(x, x_dot_in, b.tau_c, p)
    implicit_jvp = ca.Function(
        "implicit_dynamics_jvp", [x, x_dot_in, b.tau_c, p, dx, dx_dot],
        [ca.jtimes(residual_sym, ca.vertcat(x, x_dot_in), ca.vertcat(dx, dx_dot))],
        ["x", "x_dot", "tau_c", "p", "dx", "dx_dot"], ["d_residual"])

    energy = ca.Function("energy", [x, p],  # on the rig the potential holds its part (modeling/rig.py)
                         [tr(model.kinetic_energy), tr(model.potential_energy + model.rig_potential)],
                         ["x", "p"], ["kinetic", "potential"])
    momentum = ca.Function("momentum", [x, p],
                           [tr.matrix(model.linear_momentum), tr.matrix(model.angular_momentum)],
                           ["x", "p"], ["linear", "angular"])
    # the applied hinge torques apart (motorization margins): V holds the drive springs and cable
    # loops, so -dV/dtheta = drive + cable loop and hinge_torque + dV/dtheta = latch
    potential_gradient = ca.jacobian(potential, b.theta()).T
    drive = tr.matrix(model.drive_torque)  # the drive law of modeling/loads.py, translated
    hinge_torques = ca.Function(
        "hinge_torques", [x, p], [drive, -potential_gradient - drive, tau_latch],
        ["x", "p"], ["drive", "cable_loop", "latch"])
    wrench_in = ca.SX.sym("wrench", 6, n_h)
    loads = [hinge_load_magnitudes(wrench_in[:, k], [p[at[f"hinges.axes[{k},{i}]"]] for i in range(3)],
                                   ca.sqrt, ca.fabs) for k in range(n_h)]
    hinge_loads = ca.Function("hinge_loads", [wrench_in, p],
                              [ca.vertcat(*(lk[j] for lk in loads)) for j in range(3)],
                              ["wrench", "p"], ["radial", "axial", "bending"])
    names = model.params.names
    flexible = {"panel_loads": build_panel_loads(b)} if n_flex else {}
    return {**flexible, "mass_matrix": mass_matrix, "hinge_loads": hinge_loads,
            "forward_dynamics": forward_dynamics,
            "implicit_dynamics": implicit_dynamics, "implicit_dynamics_jvp": implicit_jvp,
            "energy": energy, "momentum": momentum, "hinge_torques": hinge_torques,
            "controller": build_controller(p, names), "pd_controller": build_pd_controller(p, names),
            "controller_smooth": build_controller(p, names, smooth=True, name="controller_smooth"),
            "attitude_error": build_attitude_error()}


def build_panel_loads(b: _Builder) -> ca.Function:
    """``panel_loads(x, wrench, p) -> (bending_moment, torsion_moment, tip_deflection, tip_twist)``
    of a model with flexible panels (docs/model.md "Flexible panels"). Per panel, sections 0..M:
    the root (the hinge: the moments of its wrench W_k about a_k and about the span axis, child
    axes) and each flexible joint (the joint's transmitted torques, its spring + damper); the tip
    from the joint rotations by the pieces' kinematics, in the root piece's axes."""
    topo = build_topology(b.model.params)
    tr, n_h = b.tr, b.model.n_hinges
    wrench = ca.SX.sym("wrench", 6, n_h)
    angles = b.joint_angles()
    flex_torque = tr.matrix(b.model.flex_torque)
    span = ca.DM([0.0, 1.0, 0.0])
    twist_joint = {j.index: j for j in topo.joints if j.kind == "twist"}
    bending, torsion, deflection, twist = [], [], [], []
    for hinge in topo.hinges:
        joints = [f for f in topo.flex if f.hinge == hinge.index]
        if not joints:  # the yoke
            continue
        a = tr.matrix(hinge.axis)
        bending.append(ca.dot(a, wrench[3:, hinge.index]))
        torsion.append(ca.dot(span, wrench[3:, hinge.index]))
        rot = ca.SX.eye(3)
        root_piece = topo.bodies[hinge.child]
        if root_piece.com is None:  # the root piece's far end (its CoM at mid-length)
            tip = 2 * tr.matrix(hinge.com_in_child)
        else:  # a root fitting: its CoM off mid-length, the far end at the first flexible joint
            first_bend = next(j for j in topo.joints if j.index == joints[0].bend)
            tip = tr.matrix(hinge.com_in_child) + tr.matrix(first_bend.point_in_parent)
        for f in joints:
            bending.append(flex_torque[f.bend - n_h])
            torsion.append(flex_torque[f.twist - n_h])
            joint = ca.mtimes(_axis_rotation(a, angles[f.bend]), _axis_rotation(span, angles[f.twist]))
            rot = ca.mtimes(rot, joint)
            tip = tip + 2 * ca.mtimes(rot, tr.matrix(twist_joint[f.twist].com_in_child))
        normal = ca.cross(a, span)  # a positive bending rotation moves the tip along +normal
        deflection.append(ca.dot(normal / ca.norm_2(normal), tip))
        twist.append(ca.atan2(rot[0, 2] - rot[2, 0], rot[0, 0] + rot[2, 2]))
    outputs = [ca.vertcat(*bending), ca.vertcat(*torsion), ca.vertcat(*deflection), ca.vertcat(*twist)]
    return ca.Function("panel_loads", [b.x, wrench, b.p], outputs, ["x", "wrench", "p"],
                       ["bending_moment", "torsion_moment", "tip_deflection", "tip_twist"])


def _axis_rotation(a: ca.SX, angle: ca.SX) -> ca.SX:
    """Rot(a, angle) by Rodrigues' formula (a a unit vector)."""
    c, s = ca.cos(angle), ca.sin(angle)
    skew = ca.vertcat(ca.horzcat(0, -a[2], a[1]), ca.horzcat(a[2], 0, -a[0]), ca.horzcat(-a[1], a[0], 0))
    return c * ca.SX.eye(3) + s * skew + (1 - c) * ca.mtimes(a, a.T)


def build_rigid_dynamics(model: SymbolicModel) -> ca.Function:
    """``rigid_dynamics(x, tau_hinge, tau_c, p) -> u_dot``: the articulated-body recursion alone,
    for given hinge torques (no loads, no friction loop): what Pinocchio's ``aba`` computes, the
    frictionless baseline of the speed benchmark."""
    b = _Builder(model)
    tau_hinge = ca.SX.sym("tau_hinge", model.n_hinges + b.layout.n_flex)  # joint torques [hinges; flex]
    rigid = b.chain().solve(tau_hinge, (ca.SX.zeros(3, 1), b.tau_c), with_velocity_terms=True)
    u_dot = b.u_rates(rigid.u_dot)
    return ca.Function("rigid_dynamics", [b.x, tau_hinge, b.tau_c, b.p], [u_dot],
                       ["x", "tau_hinge", "tau_c", "p"], ["u_dot"])


def build_kane_frictionless_dynamics(model: SymbolicModel) -> ca.Function:
    """``forward_dynamics_kane_frictionless(x, tau_c, p) -> u_dot``: M^-1 f with T_f = 0 by the
    dense Kane form (the speed benchmark's before)."""
    _require_kane(model)
    b = _Builder(model)
    mass = b.tr.matrix(model.mass_matrix)
    forcing0 = ca.substitute(b.tr.matrix(model.forcing), b.tau_f, ca.DM.zeros(model.n_hinges))
    return ca.Function("forward_dynamics_kane_frictionless", [b.x, b.tau_c, b.p],
                       [cholesky_solve(mass, forcing0)], ["x", "tau_c", "p"], ["u_dot"])


def implicit_residual(b: _Builder, x_dot: ca.SX, kinematics: ca.SX, bristle_rate: ca.SX,
                      law: Callable[[ca.SX], ca.SX]) -> ca.SX:
    """The implicit form's residual (module docstring) by recursive Newton-Euler, O(n): the
    u rows are the Kane rows M u_dot - f, with T_f = law(W(u_dot))."""
    model, lay = b.model, b.layout
    v, omega = b.bus_velocity()
    u_dot = x_dot[lay.n_q: lay.n_q + lay.n_u]
    n_bus = lay.n_u - model.n_hinges - lay.n_flex
    chain = b.chain()
    acc0 = ca.SX.zeros(6, 1) if model.fixed_base else ca.vertcat(u_dot[:3] + ca.cross(omega, v), u_dot[3:6])
    bus_wrench, wrench, transmitted = inverse_dynamics(chain, acc0, u_dot[n_bus:])
    applied = b.applied_torques() + b.with_flex(law(wrench))
    # a fixed bus has no bus rows: the rig takes the bus wrench
    bus_rows = ca.SX(0, 1) if model.fixed_base else bus_wrench - ca.vertcat(ca.SX.zeros(3, 1), b.tau_c)
    return ca.vertcat(x_dot[:lay.n_q] - kinematics, bus_rows,
                      transmitted - applied,
                      x_dot[lay.n_q + lay.n_u:] - ca.substitute(bristle_rate, b.wrench_in, wrench))


def build_kane_forward_dynamics(model: SymbolicModel) -> ca.Function:
    """``forward_dynamics_kane(x, tau_c, p) -> (u_dot, wrench, tau_friction, friction_residual)``:
    the dense Kane form (M u_dot = f, W = A u_dot + b, the friction loop by Newton steps on the
    n_h x n_h system), the reference the O(n) recursion is tested against."""
    _require_kane(model)
    b = _Builder(model)
    tr, x, p, n_h = b.tr, b.x, b.p, model.n_hinges
    mass, forcing = tr.matrix(model.mass_matrix), tr.matrix(model.forcing)
    forcing0 = ca.substitute(forcing, b.tau_f, ca.DM.zeros(n_h))
    select = ca.jacobian(forcing, b.tau_f)
    sol = cholesky_solve(mass, ca.horzcat(forcing0, select))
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
    at = model.params.index
    scale = p[at["friction.pin_radius"]] * p[at["friction.preload"]] * p[at["friction.mu_static"]]
    residual = ca.norm_inf(tf - law(w, x, p)) / (ca.norm_inf(tf) + scale + 1e-300)
    return ca.Function("forward_dynamics_kane", [x, b.tau_c, p],
                       [u_dot0 + ca.mtimes(gain, tf), ca.reshape(w, 6, n_h), tf, residual],
                       ["x", "tau_c", "p"], ["u_dot", "wrench", "tau_friction", "friction_residual"])
