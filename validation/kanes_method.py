"""Reference derivation with sympy.physics.mechanics.KanesMethod and auxiliary speeds.

The hinge wrenches are brought into evidence with six auxiliary generalized speeds per hinge
(``u_auxiliary``): a relative translation of the child at the hinge point and a relative
rotation, in child axes. The auxiliary rows of Kane's equations give F_aux + F*_aux = 0 for
each outboard subtree, so the total interaction wrench of the parent on the child is
W_k = -F*_aux (docs/model.md's [F; M] at H_k, child axes; the axial moment row is the transmitted
hinge torque). This expanded derivation is the independent check on :mod:`modeling.kane`;
it swells with N and is meant for small models.

Known trap (sympy issue 13635): the auxiliary speeds may leak into the returned equations.
They are zeroed explicitly here, and :func:`auxiliary_leaks` lets the tests check it.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp
import sympy.physics.mechanics as me

from solardeploy.modeling import loads
from solardeploy.modeling.motorization import drive_spring_torque
from solardeploy.modeling.parameters import ParameterSet
from solardeploy.modeling.states import StateSymbols
from solardeploy.modeling.topology import Topology
from solardeploy.validation.mechanics_chain import MechanicsChain, mechanics_chain


@dataclass(frozen=True)
class KanesMethodResult:
    mass_matrix: sp.Matrix  #: in plain state symbols
    forcing: sp.Matrix  #: with tau_c and tau_f symbols
    wrench: sp.Matrix  #: 6 n_hinges, linear in the u_dot symbols
    chain: MechanicsChain


def applied_loads(chain: MechanicsChain, topo: Topology, params: ParameterSet, s: StateSymbols
                ) -> list[tuple]:
    """(frame, torque) pairs: every hinge torque on the child and its reaction on the parent,
    and the control torque on the bus, in dynamicsymbols."""
    th = chain.theta
    thd = chain.u[6:]
    ccl = loads.all_ccl_torques(list(th), params)
    out = []
    for hinge in topo.hinges:
        k = hinge.index
        torque = (drive_spring_torque(th[k], hinge.deployed, params[f"springs.k_drive[{k}]"],
                                            params[f"springs.residual_torque[{k}]"])
                  + ccl[k] + loads.latch_torque(th[k], thd[k], hinge.deployed, params, k)
                  + loads.stowed_stop_torque(th[k], thd[k], hinge.stowed, params) + s.tau_f[k])
        axis = chain.axis_vector(hinge.parent, hinge.axis)
        out.append((chain.frames[hinge.child], torque * axis))
        out.append((chain.frames[hinge.parent], -torque * axis))
    bus = chain.frames[0]
    out.append((bus, s.tau_c[0] * bus.x + s.tau_c[1] * bus.y + s.tau_c[2] * bus.z))
    return out


def kanes_method(topo: Topology, params: ParameterSet, s: StateSymbols) -> KanesMethodResult:
    chain = mechanics_chain(topo, s, auxiliary=True)
    t = me.dynamicsymbols._t
    kd = [chain.theta[k].diff(t) - chain.u[6 + k] for k in range(topo.n_hinges)]
    km = me.KanesMethod(chain.inertial, q_ind=chain.theta, u_ind=chain.u, kd_eqs=kd,
                        u_auxiliary=chain.auxiliary)
    _fr, frstar = km.kanes_equations(chain.bodies, applied_loads(chain, topo, params, s))
    n_u = len(chain.u)
    zero_aux = {a: 0 for a in chain.auxiliary} | {a.diff(t): 0 for a in chain.auxiliary}
    wrench = (-frstar[n_u:, 0]).xreplace(zero_aux).xreplace(chain.to_plain)
    mass = km.mass_matrix.xreplace(zero_aux).xreplace(chain.to_plain)
    forcing = km.forcing.xreplace(zero_aux).xreplace(chain.to_plain)
    return KanesMethodResult(mass, forcing, wrench, chain)


def auxiliary_leaks(result: KanesMethodResult) -> set:
    """Auxiliary speeds (or their derivatives) left in M, forcing or the wrench."""
    aux = set(result.chain.auxiliary)
    found = set()
    for expr in (result.mass_matrix, result.forcing, result.wrench):
        found |= {f for f in expr.atoms(sp.Function) if f in aux}
        found |= {d for d in expr.atoms(sp.Derivative) if d.expr in aux}
    return found
