"""Independent derivation of M and the forcing from Lagrange's equations (friction-free loads).

The bus speeds v, omega are quasi-velocities (body-axis components), not derivatives of
coordinates, so Lagrange's equations take their quasi-coordinate (Boltzmann-Hamel) form, which
for a free-floating base whose kinetic energy does not depend on the base pose are Kirchhoff's
equations. With T = T(theta, v, omega, theta_dot) built from the body velocities of
:mod:`modeling.mechanics_chain` and L = T - V:

    d/dt dT/dv     + omega x dT/dv                = F_bus   (bus axes; no external force here)
    d/dt dT/domega + omega x dT/domega + v x dT/dv = tau_c
    d/dt dT/dtheta_dot - dL/dtheta                = Q_theta  (latch torques; friction excluded)

The generalized inertia and forcing are read off the coefficients of u_dot. Nothing here
uses partial velocities or the recursive kinematics of :mod:`modeling.kane`.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from solardeploy.modeling import loads
from solardeploy.modeling.parameters import ParameterSet
from solardeploy.modeling.quantities import potential_energy
from solardeploy.modeling.states import StateSymbols
from solardeploy.modeling.topology import Topology
from solardeploy.validation.mechanics_chain import mechanics_chain


@dataclass(frozen=True)
class LagrangeResult:
    mass_matrix: sp.Matrix  #: plain state symbols
    forcing: sp.Matrix  #: with tau_c; friction-free
    kinetic_energy: sp.Expr


def lagrange(topo: Topology, params: ParameterSet, s: StateSymbols) -> LagrangeResult:
    chain = mechanics_chain(topo, s, auxiliary=False)
    kinetic = sum((b.kinetic_energy(chain.inertial) for b in chain.bodies), sp.Integer(0))
    kinetic = kinetic.xreplace(chain.to_plain)
    th, thd = list(s.theta), list(s.theta_dot)
    u, udot = list(s.u), list(s.u_dot)

    def time_derivative(g: sp.Expr) -> sp.Expr:
        """d/dt of g(theta, u) by the chain rule (theta_dot = u[6:])."""
        return (sum((g.diff(x) * xd for x, xd in zip(th, thd, strict=True)), sp.Integer(0))
                + sum((g.diff(x) * xd for x, xd in zip(u, udot, strict=True)), sp.Integer(0)))

    grad = sp.Matrix([kinetic.diff(x) for x in u])
    grad_v, grad_w = grad[0:3, 0], grad[3:6, 0]
    v, w = sp.Matrix(u[0:3]), sp.Matrix(u[3:6])
    potential = potential_energy(params, s)
    eq_v = sp.Matrix([time_derivative(g) for g in grad_v]) + w.cross(grad_v)
    eq_w = (sp.Matrix([time_derivative(g) for g in grad_w]) + w.cross(grad_w)
            + v.cross(grad_v) - sp.Matrix(s.tau_c))
    eq_t = []
    for k, hinge in enumerate(topo.hinges):
        latch = (loads.latch_torque(th[k], thd[k], hinge.deployed, params, k)
                 + loads.stowed_stop_torque(th[k], thd[k], hinge.stowed, params))
        eq_t.append(time_derivative(grad[6 + k]) - kinetic.diff(th[k])
                    + potential.diff(th[k]) - latch)
    residual = sp.Matrix(list(eq_v) + list(eq_w) + eq_t)
    mass = residual.jacobian(sp.Matrix(udot))
    forcing = -residual.xreplace({x: 0 for x in udot})
    return LagrangeResult(mass, forcing, kinetic)
