"""Kane's equations of the chain in recursive (body-by-body) form, with the hinge wrenches.

Generalized speeds (docs/model.md): u = [v; omega; theta_dot], v and omega of the bus in bus
components. For each body k the partial velocities are the columns of its Jacobians

    v_k = Jv_k u,   omega_k = Jw_k u        (CoM velocity and angular velocity, body-k axes)

and its inertial accelerations are a_k = Jv_k u_dot + zv_k, alpha_k = Jw_k u_dot + zw_k.
Kane's equations F_r + F*_r = 0 with F*_r = -sum_k (m_k a_k . dv_k/du_r
+ (I_k alpha_k + omega_k x I_k omega_k) . domega_k/du_r) then read M u_dot = f with

    M = sum_k m_k Jv_k^T Jv_k + Jw_k^T I_k Jw_k,
    f = Q - sum_k Jv_k^T m_k zv_k + Jw_k^T (I_k zw_k + omega_k x I_k omega_k).

All of Jv_k, Jw_k, zv_k, zw_k, the rotations and the velocities are named intermediates
(:mod:`modeling.intermediates`) computed from the parent's, as recursive formulations do,
so the expressions grow linearly with the number of bodies instead of being re-expanded.

Hinge reaction wrenches (auxiliary generalized speeds)
------------------------------------------------------
Give hinge k six auxiliary speeds: a relative translational velocity of the child at H_k and
a relative angular velocity, in child axes. The partial velocities of every body outboard of
hinge k with respect to them are the rigid-body motion of that subtree about H_k, and zero for
every other body; the auxiliary Kane equations (with the auxiliary speeds then set to zero)
are therefore the Newton-Euler equations of the outboard subtree,

    W_k = sum_{j outboard of k} [ m_j a_j ; I_j alpha_j + omega_j x I_j omega_j + r_{H_k C_j} x m_j a_j ],

the wrench [F; M] that the parent exerts on the child at H_k, in child axes: no external load
acts on the subtree (the control torque acts on the bus only, hinge torques inside the subtree
cancel). The backward pass below evaluates exactly this sum recursively,
W_k = inertial wrench of body k about H_k + X_{k,k+1} W_{k+1}, as W = A(theta) u_dot + b(theta, u).
Five components are constraint reactions; the sixth (moment about a_k) is the transmitted
hinge torque (spring + cable + latch + friction). :mod:`modeling.kanes_method` derives the same
quantities with sympy's KanesMethod and ``u_auxiliary``; the tests compare the two.

Relation to the Lagrange multipliers of the Cartesian formulation
-----------------------------------------------------------------
The paper writes each body in Cartesian coordinates q_c with the five revolute-joint
constraints Phi_k(q_c) = 0 per hinge and multipliers lambda_k: M_c q_c'' + Phi_q^T lambda = Q_c.
The constraint force that the joint applies to the child is -Phi_{k,q_child}^T lambda_k;
written at H_k in child axes it is the five constraint components of W_k above (three forces,
the two moments normal to a_k): with Phi_k chosen as the relative position of H_k in child
axes and the two direction-cosine conditions a_k . e_i = 0 (e_i normal to a_k), Phi_{k,q_child}
is the identity on the child's virtual displacement [delta r_H; delta pi] restricted to those
five directions, so W_k(constraint) = -lambda_k component for component. The joint-coordinate
equations eliminate lambda; the auxiliary speeds recover it without going back to q_c.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from solardeploy.modeling.intermediates import Definitions
from solardeploy.modeling.rig import added_mass, added_mass_bias, body_load
from solardeploy.modeling.states import StateSymbols
from solardeploy.modeling.topology import Topology, skew


@dataclass(frozen=True)
class ChainKinematics:
    """Named per-body quantities (lists indexed by body; body 0 is the bus)."""

    rotation_to_parent: list[sp.Matrix]  #: R_parent_child (3x3), index by child body
    rotation_to_bus: list[sp.Matrix]  #: R_bus_body (3x3)
    com_in_bus: list[sp.Matrix]  #: CoM position relative to the bus CoM, bus axes, m
    hinge_in_bus: list[sp.Matrix]  #: joint point relative to bus CoM, bus axes (index by joint, tree order)
    omega: list[sp.Matrix]  #: angular velocity, body axes, rad/s
    velocity: list[sp.Matrix]  #: CoM velocity (inertial), body axes, m/s
    jac_v: list[sp.Matrix]  #: 3 x n_u partial velocities of the CoM
    jac_w: list[sp.Matrix]  #: 3 x n_u partial angular velocities
    bias_v: list[sp.Matrix]  #: velocity-product part of the CoM acceleration, m/s^2
    bias_w: list[sp.Matrix]  #: velocity-product part of the angular acceleration, rad/s^2


def chain_kinematics(topo: Topology, s: StateSymbols, defs: Definitions) -> ChainKinematics:
    """Forward recursion from the bus to the tip panel (a fixed bus: at rest, no partials)."""
    n_u, n_bus = s.n_u, s.n_bus
    zero3 = sp.zeros(3, 1)
    omega0 = zero3 if s.fixed_base else sp.Matrix(s.omega)
    v0 = zero3 if s.fixed_base else sp.Matrix(s.v)
    jv0 = sp.zeros(3, n_u)
    jw0 = sp.zeros(3, n_u)
    for i in range(n_bus // 2):
        jv0[i, i] = 1
        jw0[i, 3 + i] = 1
    kin = ChainKinematics(
        rotation_to_parent=[sp.eye(3)], rotation_to_bus=[sp.eye(3)], com_in_bus=[zero3],
        hinge_in_bus=[], omega=[omega0], velocity=[v0], jac_v=[jv0], jac_w=[jw0],
        bias_v=[defs.name_matrix(omega0.cross(v0), "zv0")], bias_w=[zero3],
    )
    angles, rates = s.joint_angles, s.joint_rates
    for hinge in topo.joints:  # the hinges and, with flexible panels, the flexible rotations
        k, p = hinge.child, hinge.parent
        a, h, c = hinge.axis, hinge.point_in_parent, hinge.com_in_child
        theta, theta_dot = angles[hinge.index], rates[hinge.index]
        phi = theta - hinge.deployed
        cos_phi = defs.name(sp.cos(phi), f"cos_phi{k}")
        sin_phi = defs.name(sp.sin(phi), f"sin_phi{k}")
        rot = defs.name_matrix(
            cos_phi * sp.eye(3) + sin_phi * skew(a) + (1 - cos_phi) * (a * a.T), f"R{k}")
        rt = rot.T
        w_p, jw_p, jv_p = kin.omega[p], kin.jac_w[p], kin.jac_v[p]
        # angular velocity and its partials
        w_p_in_child = defs.name_matrix(rt * w_p, f"wp{k}")
        w_k = defs.name_matrix(w_p_in_child + a * theta_dot, f"w{k}")
        e_k = sp.zeros(1, n_u)
        e_k[0, n_bus + hinge.index] = 1
        jw_k = defs.name_matrix(rt * jw_p + a * e_k, f"Jw{k}")
        # hinge point and CoM velocity and partials
        v_hinge = kin.velocity[p] + w_p.cross(h)
        v_k = defs.name_matrix(rt * v_hinge + w_k.cross(c), f"v{k}")
        jv_hinge = jv_p - skew(h) * jw_p
        jv_k = defs.name_matrix(rt * jv_hinge - skew(c) * jw_k, f"Jv{k}")
        # velocity-product accelerations
        zw_k = defs.name_matrix(rt * kin.bias_w[p] + w_p_in_child.cross(a * theta_dot), f"zw{k}")
        z_hinge = kin.bias_v[p] + kin.bias_w[p].cross(h) + w_p.cross(w_p.cross(h))
        zv_k = defs.name_matrix(rt * z_hinge + zw_k.cross(c) + w_k.cross(w_k.cross(c)), f"zv{k}")
        # positions in the bus frame
        r_bus = defs.name_matrix(kin.rotation_to_bus[p] * rot, f"Rb{k}")
        hinge_pos = defs.name_matrix(kin.com_in_bus[p] + kin.rotation_to_bus[p] * h, f"ph{k}")
        com_pos = defs.name_matrix(hinge_pos + r_bus * c, f"pc{k}")
        kin.rotation_to_parent.append(rot)
        kin.rotation_to_bus.append(r_bus)
        kin.hinge_in_bus.append(hinge_pos)
        kin.com_in_bus.append(com_pos)
        kin.omega.append(w_k)
        kin.velocity.append(v_k)
        kin.jac_v.append(jv_k)
        kin.jac_w.append(jw_k)
        kin.bias_v.append(zv_k)
        kin.bias_w.append(zw_k)
    return kin


@dataclass(frozen=True)
class KaneEquations:
    """M u_dot = inertial_forcing + Q, and the hinge wrenches W = A u_dot + b."""

    mass_matrix: sp.Matrix  #: n_u x n_u
    inertial_forcing: sp.Matrix  #: -sum J^T (velocity-product inertia forces), n_u
    wrench_a: sp.Matrix  #: 6 n_hinges x n_u; rows 6k..6k+5 are W_k
    wrench_b: sp.Matrix  #: 6 n_hinges
    #: the rig's generalized forces (a clamped bus: gravity, the supports' weight and friction), n_u
    rig_forcing: sp.Matrix | None = None


def kane_equations(topo: Topology, kin: ChainKinematics, defs: Definitions,
                   with_wrenches: bool = True) -> KaneEquations:
    """Assemble M and the velocity-product forcing, then (unless ``with_wrenches`` is False,
    for benchmarks) the backward wrench pass."""
    n_u = kin.jac_v[0].shape[1]
    mass = sp.zeros(n_u, n_u)
    forcing = sp.zeros(n_u, 1)
    rig = sp.zeros(n_u, 1) if topo.gravity is not None else None
    inertial_force: list[tuple[sp.Matrix, sp.Matrix, sp.Matrix, sp.Matrix]] = []
    #: per body on the rig: the support particle's (m_s Jv_S, m_s zv_S), gravity at the CoM, the support's
    #: force at S; None elsewhere
    supported: list[tuple[sp.Matrix, sp.Matrix, sp.Matrix, sp.Matrix] | None] = []
    air_loads: dict[int, tuple[tuple[sp.Matrix, sp.Matrix], ...]] = {}  #: the air's (point, force) per body
    added_forces: dict[int, tuple[sp.Matrix, sp.Matrix]] = {}  #: the air's added mass: (A J, A z + bias)
    for k, body in enumerate(topo.bodies):
        m, inertia = body.mass, body.inertia
        jv, jw = kin.jac_v[k], kin.jac_w[k]
        i_jw = defs.name_matrix(inertia * jw, f"IJw{k}")
        w = kin.omega[k]
        gyro = defs.name_matrix(inertia * kin.bias_w[k] + w.cross(inertia * w), f"gyro{k}")
        mass += m * (jv.T * jv) + jw.T * i_jw
        forcing -= m * (jv.T * kin.bias_v[k]) + jw.T * gyro
        inertial_force.append((m * jv, m * kin.bias_v[k], i_jw, gyro))
        supported.append(None)
        if rig is None or k == 0:  # the rig acts on a clamped bus's yoke and panels
            continue
        load = body_load(body, topo.gravity, topo.support_velocity, kin.rotation_to_bus[k], kin.velocity[k],
                         w, topo.air)
        at_com = defs.name_matrix(load.at_com, f"FG{k}")
        rig += jv.T * at_com
        drag = tuple((r, defs.name_matrix(f, f"FA{k}_{i}")) for i, (r, f) in enumerate(load.air))
        for r, f in drag:  # the air's drag at its quadrature points
            rig += (jv - skew(r) * jw).T * f
        air_loads[k] = drag
        added = added_mass(body, topo.air)
        if added is not None:  # the air's added mass about the CoM: inertia and Kirchhoff's terms
            jac = jv.col_join(jw)
            a_jac = defs.name_matrix(added * jac, f"AJ{k}")
            bias = defs.name_matrix(added * kin.bias_v[k].col_join(kin.bias_w[k])
                                    + added_mass_bias(added, kin.velocity[k], w), f"Ab{k}")
            mass += jac.T * a_jac
            forcing -= jac.T * bias
            added_forces[k] = (a_jac, bias)
        if body.support is None:
            supported[k] = (sp.zeros(3, n_u), sp.zeros(3, 1), at_com, sp.zeros(3, 1))
            continue
        # the support point S = C + r: its moving mass (a particle) and the support's force there
        r, m_s = body.support.offset, body.support.mass
        jv_s = defs.name_matrix(jv - skew(r) * jw, f"JvS{k}")
        zv_s = defs.name_matrix(kin.bias_v[k] + kin.bias_w[k].cross(r) + w.cross(w.cross(r)), f"zvS{k}")
        mass += m_s * (jv_s.T * jv_s)
        forcing -= m_s * (jv_s.T * zv_s)
        at_point = defs.name_matrix(load.at_point, f"FS{k}")
        rig += jv_s.T * at_point
        supported[k] = (m_s * jv_s, m_s * zv_s, at_com, at_point)
    mass = sp.Matrix(n_u, n_u, lambda i, j: mass[min(i, j), max(i, j)])

    if not with_wrenches:
        return KaneEquations(mass, forcing, sp.zeros(0, n_u), sp.zeros(0, 1), rig)
    rows_a: list[sp.Matrix] = [sp.zeros(0, n_u)] * topo.n_joints
    rows_b: list[sp.Matrix] = [sp.zeros(0, 1)] * topo.n_joints
    for hinge in reversed(topo.joints):  # tip to root: every outboard wrench is named before it is moved
        k = hinge.child
        c = hinge.com_in_child
        f_a, f_b, m_a, m_b = inertial_force[k]
        force_a, force_b = f_a, f_b
        moment_a = m_a + skew(c) * f_a
        moment_b = m_b + skew(c) * f_b
        if supported[k] is not None:  # the support particle's inertia force, less the rig's loads
            ps_a, ps_b, at_com, at_point = supported[k]
            support = topo.bodies[k].support
            arm_s = c + (support.offset if support is not None else sp.zeros(3, 1))  # S from H_k, body axes
            force_a, force_b = force_a + ps_a, force_b + ps_b - at_com - at_point
            moment_a = moment_a + skew(arm_s) * ps_a
            moment_b = moment_b + skew(arm_s) * (ps_b - at_point) - skew(c) * at_com
            for r, f in air_loads.get(k, ()):
                force_b = force_b - f
                moment_b = moment_b - skew(c + r) * f
            if k in added_forces:  # the added mass's inertia wrench about the CoM, moved to H_k
                a_jac, bias = added_forces[k]
                force_a, force_b = force_a + a_jac[:3, :], force_b + bias[:3, 0]
                moment_a = moment_a + a_jac[3:, :] + skew(c) * a_jac[:3, :]
                moment_b = moment_b + bias[3:, 0] + skew(c) * bias[:3, 0]
        for nxt in (h for h in topo.joints if h.parent == k):  # the joints outboard of body k
            rot = kin.rotation_to_parent[nxt.child]
            arm = c + nxt.point_in_parent  # H_next relative to H_k, body-k axes
            outboard_a, outboard_b = rows_a[nxt.index], rows_b[nxt.index]
            fa_out, fb_out = rot * outboard_a[:3, :], rot * outboard_b[:3, 0]
            force_a += fa_out
            force_b += fb_out
            moment_a += rot * outboard_a[3:, :] + skew(arm) * fa_out
            moment_b += rot * outboard_b[3:, 0] + skew(arm) * fb_out
        a_k = defs.name_matrix(force_a.col_join(moment_a), f"A{hinge.index}")
        b_k = defs.name_matrix(force_b.col_join(moment_b), f"b{hinge.index}")
        rows_a[hinge.index], rows_b[hinge.index] = a_k, b_k
    # the hinges' wrenches (a flexible joint's wrench is named, not exported)
    wrench_a = sp.Matrix.vstack(*rows_a[:topo.n_hinges])
    wrench_b = sp.Matrix.vstack(*rows_b[:topo.n_hinges])
    return KaneEquations(mass, forcing, wrench_a, wrench_b, rig)
