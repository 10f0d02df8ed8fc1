"""Bodies, hinges and frames of the bus + yoke + N panel chain (docs/model.md topology).

B0 is the bus, B1 the yoke, B2..B(N+1) the panels; hinge k (k = 1..N+1, index k-1 here)
joins parent B(k-1) to child Bk. Every body frame is parallel to the bus frame in the
deployed configuration, CoMs sit mid-length, and the array extends along +y. All geometry
is symbolic in the parameters of :class:`~modeling.parameters.ParameterSet`.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from solardeploy.modeling.parameters import ParameterSet


@dataclass(frozen=True)
class Body:
    """A rigid body: mass (kg) and inertia about its CoM in its own axes (kg m^2)."""

    name: str
    mass: sp.Expr
    inertia: sp.Matrix
    length: sp.Expr  #: m, hinge-to-hinge length (0 for the bus)


@dataclass(frozen=True)
class Hinge:
    """Revolute hinge ``index`` (0-based; hinge index+1 of docs/model.md) from ``parent`` to ``child``.

    ``point_in_parent`` is H relative to the parent CoM (parent axes, m); ``com_in_child`` is
    the child CoM relative to H (child axes, m); ``axis`` the unit axis, the same in both frames.
    """

    index: int
    parent: int
    child: int
    point_in_parent: sp.Matrix
    com_in_child: sp.Matrix
    axis: sp.Matrix
    deployed: sp.Expr  #: rad
    stowed: sp.Expr  #: rad

    def rotation(self, theta: sp.Expr) -> sp.Matrix:
        """R_parent_child = Rot(axis, theta - deployed) (child components -> parent components).

        Rodrigues' formula: cos(phi) I + sin(phi) [a]x + (1 - cos(phi)) a a^T.
        """
        phi = theta - self.deployed
        a = self.axis
        ax = skew(a)
        return sp.cos(phi) * sp.eye(3) + sp.sin(phi) * ax + (1 - sp.cos(phi)) * (a * a.T)


@dataclass(frozen=True)
class Topology:
    """The serial chain: bodies[0] is the bus, hinges[k] has child bodies[k+1]."""

    bodies: tuple[Body, ...]
    hinges: tuple[Hinge, ...]

    @property
    def n_hinges(self) -> int:
        return len(self.hinges)


def skew(a: sp.Matrix) -> sp.Matrix:
    """Cross-product matrix: skew(a) b = a x b."""
    return sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def build_topology(params: ParameterSet) -> Topology:
    """Bodies and hinges for ``params.n_hinges`` hinges (N = n_hinges - 1 panels)."""
    n = params.n_hinges
    bodies = [Body("bus", params["bus.mass"], params.inertia("bus.inertia"), sp.Integer(0)),
              Body("yoke", params["yoke.mass"], params.inertia("yoke.inertia"), params["yoke.length"])]
    for j in range(1, n):  # panel j: its own entries of the per-panel keys (panel 1 next to the yoke)
        bodies.append(Body(f"panel{j}", params[f"panel.mass[{j - 1}]"],
                           params.inertia("panel.inertia", j - 1), params[f"panel.length[{j - 1}]"]))
    hinges = []
    for k in range(n):
        parent, child = bodies[k], bodies[k + 1]
        if k == 0:
            point = params.vector("hinges.root_point", 3)
        else:
            point = sp.Matrix([0, parent.length / 2, 0])
        hinges.append(Hinge(
            index=k, parent=k, child=k + 1, point_in_parent=point,
            com_in_child=sp.Matrix([0, child.length / 2, 0]),
            axis=sp.Matrix([params[f"hinges.axes[{k},{i}]"] for i in range(3)]),
            deployed=params[f"hinges.deployed_angle[{k}]"],
            stowed=params[f"hinges.stowed_angle[{k}]"],
        ))
    return Topology(tuple(bodies), tuple(hinges))


def substitute(topo: Topology, values: dict) -> Topology:
    """The same chain with parameter symbols replaced by ``values`` (e.g. numbers).

    The fully expanded reference derivations (:mod:`solardeploy.validation.kanes_method`,
    :mod:`solardeploy.validation.lagrange`) stay small with numeric parameters.
    """
    def sub(x):
        return sp.sympify(x).xreplace(values)

    bodies = tuple(Body(b.name, sub(b.mass), sub(b.inertia), sub(b.length)) for b in topo.bodies)
    hinges = tuple(Hinge(h.index, h.parent, h.child, sub(h.point_in_parent), sub(h.com_in_child),
                         sub(h.axis), sub(h.deployed), sub(h.stowed)) for h in topo.hinges)
    return Topology(bodies, hinges)
