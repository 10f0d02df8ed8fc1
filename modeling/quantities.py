"""Energy, momentum and body poses from the named chain kinematics.

Units: J, kg m/s, kg m^2/s, m. Momentum and poses are in inertial (N) components, obtained
from bus components with R(quat).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from solardeploy.modeling.kane import ChainKinematics
from solardeploy.modeling.loads import all_ccl_potential
from solardeploy.modeling.motorization import drive_spring_potential
from solardeploy.modeling.parameters import ParameterSet
from solardeploy.modeling.rig import added_mass, body_load
from solardeploy.modeling.rig import rig_potential as potential_of
from solardeploy.modeling.states import StateSymbols, quaternion_matrix
from solardeploy.modeling.topology import Topology


@dataclass(frozen=True)
class Quantities:
    kinetic: sp.Expr  #: J, sum over bodies of 1/2 m v.v + 1/2 w.I.w
    potential: sp.Expr  #: J, drive springs + cable loops (+ the flexible joints' strain energy)
    linear_momentum: sp.Matrix  #: kg m/s, N components
    angular_momentum: sp.Matrix  #: kg m^2/s, about the system CoM, N components
    com_positions: sp.Matrix  #: 3 x n_bodies, body CoMs in N, m
    rotations: list[sp.Matrix]  #: R_N_body (body components -> N), per body
    hinge_positions: sp.Matrix  #: 3 x n_hinges, hinge points in N, m
    rig_potential: sp.Expr = sp.S.Zero  #: J, modeling/rig.py (a clamped bus's rig)
    rig_power: sp.Expr = sp.S.Zero  #: W, the supports' friction power


def spring_potential(params: ParameterSet, s: StateSymbols) -> sp.Expr:
    """Drive-spring potential sum_k 1/2 k_k (deployed_k - theta_k)^2 + r_k (deployed_k - theta_k), J
    (r_k the residual torque: -dV/dtheta_k = k_k (deployed_k - theta_k) + r_k, zero at deployed)."""
    out = sp.Integer(0)
    for i, th in enumerate(s.theta):
        deployed, k_drive = params[f"hinges.deployed_angle[{i}]"], params[f"springs.k_drive[{i}]"]
        out += drive_spring_potential(th, deployed, k_drive, params[f"springs.residual_torque[{i}]"])
    return out


def potential_energy(params: ParameterSet, s: StateSymbols, topo: Topology | None = None) -> sp.Expr:
    """Drive springs + closed cable loops + the flexible joints' strain energy, J (the latch is
    not conservative)."""
    strain = sp.Integer(0)
    for f in topo.flex if topo is not None else ():
        bend, twist = s.flex[f.bend - s.n_hinges], s.flex[f.twist - s.n_hinges]
        strain += f.k_bend * bend**2 / 2 + f.k_twist * twist**2 / 2
    return spring_potential(params, s) + all_ccl_potential(list(s.theta), params) + strain


def flex_torques(topo: Topology, s: StateSymbols) -> sp.Matrix:
    """The flexible joints' spring and damper torques on their children, -k q - c q_dot per flexible
    rotation (N m), in the order of s.flex."""
    out = [sp.Integer(0)] * s.n_flex
    for f in topo.flex:
        for coordinate, k, c in ((f.bend, f.k_bend, f.c_bend), (f.twist, f.k_twist, f.c_twist)):
            i = coordinate - s.n_hinges
            out[i] = -k * s.flex[i] - c * s.flex_rate[i]
    return sp.Matrix(out) if out else sp.zeros(0, 1)


def quantities(topo: Topology, kin: ChainKinematics, params: ParameterSet,
               s: StateSymbols) -> Quantities:
    kinetic = sp.Integer(0)
    lin_bus = sp.zeros(3, 1)
    ang_bus = sp.zeros(3, 1)
    mass_total = sp.Integer(0)
    first_moment = sp.zeros(3, 1)
    rig_potential, rig_power = sp.Integer(0), sp.Integer(0)
    for k, body in enumerate(topo.bodies):
        v, w = kin.velocity[k], kin.omega[k]
        kinetic += body.mass * (v.T * v)[0, 0] / 2 + (w.T * body.inertia * w)[0, 0] / 2
        v_bus = kin.rotation_to_bus[k] * v  # absolute CoM velocity, bus axes
        pos = kin.com_in_bus[k]
        lin_bus += body.mass * v_bus
        ang_bus += body.mass * pos.cross(v_bus) + kin.rotation_to_bus[k] * (body.inertia * w)
        mass_total += body.mass
        first_moment += body.mass * pos
        if topo.gravity is None or k == 0:
            continue
        # the rig (a clamped bus): the support's moving mass at S, the loads' potential and power
        rotation = kin.rotation_to_bus[k]
        rig_potential += potential_of(body, topo.gravity, pos, rotation)
        load = body_load(body, topo.gravity, topo.support_velocity, rotation, v, w, topo.air)
        added = added_mass(body, topo.air)
        if added is not None:  # the air's added mass: its kinetic energy (not the body's momentum)
            nu = v.col_join(w)
            kinetic += (nu.T * added * nu)[0, 0] / 2
        if body.support is None:
            rig_power += load.power  # the air's alone
            continue
        m_s, vs_bus = body.support.mass, rotation * load.point_velocity
        pos_s = pos + rotation * body.support.offset
        kinetic += m_s * (load.point_velocity.T * load.point_velocity)[0, 0] / 2
        lin_bus += m_s * vs_bus
        ang_bus += m_s * pos_s.cross(vs_bus)
        mass_total += m_s
        first_moment += m_s * pos_s
        rig_power += load.power
    # about the system CoM: H_c = H_O - r_c x L
    ang_bus -= (first_moment / mass_total).cross(lin_bus)
    rq = sp.eye(3) if s.fixed_base else quaternion_matrix(s.quat)  # a fixed bus: its axes are N
    r = sp.zeros(3, 1) if s.fixed_base else sp.Matrix(s.r)
    com_positions = sp.Matrix.hstack(*[r + rq * pos for pos in kin.com_in_bus])
    hinge_positions = sp.Matrix.hstack(*[r + rq * pos for pos, joint in zip(kin.hinge_in_bus, topo.joints,
                                                                              strict=True)
                                         if joint.kind == "hinge"])
    return Quantities(
        kinetic=kinetic,
        potential=potential_energy(params, s, topo),
        linear_momentum=rq * lin_bus,
        angular_momentum=rq * ang_bus,
        com_positions=com_positions,
        rotations=[rq * rb for rb in kin.rotation_to_bus],
        hinge_positions=hinge_positions, rig_potential=rig_potential, rig_power=rig_power,
    )
