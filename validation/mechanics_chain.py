"""The chain built with sympy.physics.mechanics objects (frames, points, rigid bodies).

This is the textbook construction, fully expanded: it is what :mod:`modeling.kanes_method`
and :mod:`modeling.lagrange` derive from, independently of the recursive production path of
:mod:`modeling.kane`. It swells with the number of bodies, so it serves small models and tests.
Coordinates are dynamicsymbols; :attr:`MechanicsChain.to_plain` maps them (and their first
derivatives) to the plain symbols of :class:`~modeling.states.StateSymbols`.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp
import sympy.physics.mechanics as me

from solardeploy.modeling.states import StateSymbols
from solardeploy.modeling.topology import Topology


@dataclass
class MechanicsChain:
    inertial: me.ReferenceFrame
    frames: list[me.ReferenceFrame]
    coms: list[me.Point]
    hinge_points: list[me.Point]  #: hinge point on the parent side
    bodies: list[me.RigidBody]
    theta: list[sp.Function]
    u: list[sp.Function]  #: [v0..2, w0..2, theta_dot...]
    auxiliary: list[sp.Function]  #: 6 per hinge (force then moment directions, child axes)
    to_plain: dict

    def axis_vector(self, k: int, axis: sp.Matrix) -> me.Vector:
        """Hinge k axis as a vector of the parent frame."""
        f = self.frames[k]
        return axis[0] * f.x + axis[1] * f.y + axis[2] * f.z


def _vec(frame: me.ReferenceFrame, m: sp.Matrix) -> me.Vector:
    return m[0] * frame.x + m[1] * frame.y + m[2] * frame.z


def mechanics_chain(topo: Topology, s: StateSymbols, auxiliary: bool = False) -> MechanicsChain:
    n = topo.n_hinges
    theta = list(me.dynamicsymbols(f"mc_theta0:{n}"))
    u = list(me.dynamicsymbols("mc_v0:3")) + list(me.dynamicsymbols("mc_w0:3")) + list(
        me.dynamicsymbols(f"mc_thetad0:{n}"))
    aux = list(me.dynamicsymbols(f"mc_aux0:{6 * n}")) if auxiliary else []
    inertial = me.ReferenceFrame("N")
    bus = me.ReferenceFrame("B0")
    bus.set_ang_vel(inertial, u[3] * bus.x + u[4] * bus.y + u[5] * bus.z)
    com0 = me.Point("C0")
    com0.set_vel(inertial, u[0] * bus.x + u[1] * bus.y + u[2] * bus.z)
    b0 = topo.bodies[0]
    frames, coms, hinge_pts = [bus], [com0], []
    bodies = [me.RigidBody("bus", com0, bus, b0.mass,
                           (me.inertia(bus, *_inertia_args(b0.inertia)), com0))]
    for hinge in topo.hinges:
        k = hinge.index
        parent, parent_com = frames[hinge.parent], coms[hinge.parent]
        child = me.ReferenceFrame(f"B{hinge.child}")
        axis = _vec(parent, hinge.axis)
        # explicit Rodrigues DCM (parent.dcm(child) = Rot(a, theta - deployed)); the angular
        # velocity is then set directly instead of differentiating the DCM
        child.orient_explicit(parent, hinge.rotation(theta[k]))
        w_rel = u[6 + k] * axis
        h_parent = parent_com.locatenew(f"H{k + 1}", _vec(parent, hinge.point_in_parent))
        h_parent.v2pt_theory(parent_com, inertial, parent)
        h_child = h_parent
        if auxiliary:
            a = aux[6 * k: 6 * k + 6]
            w_rel = w_rel + a[3] * child.x + a[4] * child.y + a[5] * child.z
            h_child = h_parent.locatenew(f"Hc{k + 1}", 0)
            h_child.set_vel(inertial, h_parent.vel(inertial)
                            + a[0] * child.x + a[1] * child.y + a[2] * child.z)
        child.set_ang_vel(parent, w_rel)
        com = h_child.locatenew(f"C{hinge.child}", _vec(child, hinge.com_in_child))
        com.v2pt_theory(h_child, inertial, child)
        body = topo.bodies[hinge.child]
        bodies.append(me.RigidBody(body.name, com, child, body.mass,
                                   (me.inertia(child, *_inertia_args(body.inertia)), com)))
        frames.append(child)
        coms.append(com)
        hinge_pts.append(h_parent)
    to_plain = {}
    t = me.dynamicsymbols._t
    for k in range(n):
        to_plain[theta[k].diff(t)] = s.theta_dot[k]
        to_plain[theta[k]] = s.theta[k]
    for i, ui in enumerate(u):
        to_plain[ui.diff(t)] = s.u_dot[i]
        to_plain[ui] = s.u[i]
    return MechanicsChain(inertial, frames, coms, hinge_pts, bodies, theta, u, aux, to_plain)


def _inertia_args(i: sp.Matrix) -> tuple:
    return (i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[1, 2], i[0, 2])
