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


#: the mirror through the bus x-z plane, M = diag(1, -1, 1) (wing 2 of a pair, docs/model.md "Wings")
MIRROR = sp.diag(1, -1, 1)


def build_topology(params: ParameterSet) -> Topology:
    """Bodies and hinges for ``params.n_hinges`` hinges: ``params.wings`` chains of N + 1 hinges on
    the bus (N = hinges per wing - 1 panels), numbered wing by wing. Wing 2 extends along -y: its
    root point is wing 1's mirrored (x, -y, z) and its yoke's inertia M I M; its panels, axes and
    angles are its own entries of p (a configuration mirrors them, modeling/schema.py)."""
    h = params.hinges_per_wing
    bodies = [Body("bus", params["bus.mass"], params.inertia("bus.inertia"), sp.Integer(0))]
    hinges: list[Hinge] = []
    for w in range(params.wings):
        mirror = MIRROR if w else sp.eye(3)
        side = -1 if w else 1  # the array extends along +y (wing 1) or -y (wing 2)
        prefix = f"wing{w + 1}_" if params.wings > 1 else ""
        first = len(bodies)
        yoke_inertia = params.inertia("yoke.inertia")
        if w:
            yoke_inertia = mirror * yoke_inertia * mirror
        bodies.append(Body(f"{prefix}yoke", params["yoke.mass"], yoke_inertia, params["yoke.length"]))
        for j in range(1, h):  # panel j: its own entries of the per-panel keys (panel 1 next to the yoke)
            e = w * (h - 1) + j - 1
            bodies.append(Body(f"{prefix}panel{j}", params[f"panel.mass[{e}]"],
                               params.inertia("panel.inertia", e), params[f"panel.length[{e}]"]))
        for j in range(h):
            k = w * h + j
            child = first + j
            parent = 0 if j == 0 else child - 1
            if j == 0:
                point = mirror * params.vector("hinges.root_point", 3)
            else:
                point = sp.Matrix([0, side * bodies[parent].length / 2, 0])
            hinges.append(Hinge(
                index=k, parent=parent, child=child, point_in_parent=point,
                com_in_child=sp.Matrix([0, side * bodies[child].length / 2, 0]),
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
