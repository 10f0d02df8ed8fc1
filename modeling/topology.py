"""Bodies, hinges and frames of the bus + yoke + N panel chain (docs/model.md topology).

B0 is the bus, B1 the yoke, B2..B(N+1) the panels; hinge k (k = 0..N, numbered from 0 as
theta[k]) joins parent Bk to child B(k+1). Every body frame is parallel to the bus frame in the
deployed configuration, CoMs sit mid-length, and the array extends along +y. All geometry
is symbolic in the parameters of :class:`~modeling.parameters.ParameterSet`.

Flexible panels (docs/model.md "Flexible panels", ``ParameterSet.flex_joints`` = M >= 1): each
panel is M + 1 rigid pieces (half-length pieces at both ends) joined by M flexible joints, each a
bending rotation about the panel's hinge axis into a massless link, then a torsion rotation about
the span axis (+y of the deployed bus frame, both wings: the mirror image of an axial vector). The
tree's joints (:attr:`Topology.joints`) are then the hinges and the flexible rotations in tree
order, joint i's child being body i + 1; a joint's ``index`` is its place in the joint
coordinates [theta (the hinges); flex (the flexible rotations, panel by panel, joint by joint,
bend then twist)]. With M = 0 the joints are the hinges, in the same order.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from solardeploy.modeling.geometry import FIRST_MODE_BETA_L_DIGITS, MIRROR_DIAGONAL
from solardeploy.modeling.geometry import SPAN_AXIS as SPAN_AXIS_COMPONENTS
from solardeploy.modeling.panel_pieces import chain_span
from solardeploy.modeling.panel_pieces import panel_pieces as piece_rule
from solardeploy.modeling.parameters import ParameterSet


@dataclass(frozen=True)
class Support:
    """The rig's offload support under a body (docs/model.md "The rig"): it carries the body's
    weight, a constant force opposite to gravity at its point; its moving mass goes with the point;
    its friction acts against the point's horizontal velocity."""

    offset: sp.Matrix  #: m, the support point from the body's CoM, body axes
    mass: sp.Expr  #: kg, the moving mass at the point (pad, trolley)
    friction: sp.Expr  #: 1, Coulomb coefficient, times the supported weight
    viscous: sp.Expr  #: N s/m, against the point's horizontal velocity
    carried: sp.Expr  #: kg, the mass whose weight it carries (the body's; a flexible panel's whole mass)


@dataclass(frozen=True)
class AirSurface:
    """A panel (or a flexible panel's piece) the rig's air acts on: its normal and span axis (body
    axes), its span from ``start`` to ``end`` along the span axis measured from its CoM (m), and its
    width (m)."""

    normal: sp.Matrix
    span_axis: sp.Matrix
    start: sp.Expr
    end: sp.Expr
    width: sp.Expr


@dataclass(frozen=True)
class Body:
    """A rigid body: mass (kg) and inertia about its CoM in its own axes (kg m^2)."""

    name: str
    mass: sp.Expr
    inertia: sp.Matrix
    length: sp.Expr  #: m, hinge-to-hinge length (0 for the bus)
    #: m, the CoM's distance from the proximal joint along the span (None: mid-length; a flexible
    #: panel's root piece with a root fitting, docs/model.md)
    com: sp.Expr | None = None
    support: Support | None = None  #: the rig's support under it (a clamped bus's yoke and panels)
    air: AirSurface | None = None  #: the surface the rig's air acts on (a clamped bus's panels)

    @property
    def com_from_start(self) -> sp.Expr:
        """The CoM's distance from the proximal joint along the span, m."""
        return self.length / 2 if self.com is None else self.com

    @property
    def com_to_end(self) -> sp.Expr:
        """The distal joint's distance from the CoM along the span, m."""
        return self.length / 2 if self.com is None else self.length - self.com


@dataclass(frozen=True)
class Hinge:
    """Revolute hinge ``index`` (from 0, as theta[k] and docs/model.md) from ``parent`` to ``child``;
    also a flexible rotation (``kind`` "bend" or "twist"), whose ``index`` is its place in the joint
    coordinates [theta; flex] (n_hinges and up).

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
    #: "hinge" (a panel hinge, with its loads and friction), "bend" or "twist" (a flexible rotation)
    kind: str = "hinge"

    def rotation(self, theta: sp.Expr) -> sp.Matrix:
        """R_parent_child = Rot(axis, theta - deployed) (child components -> parent components).

        Rodrigues' formula: cos(phi) I + sin(phi) [a]x + (1 - cos(phi)) a a^T.
        """
        phi = theta - self.deployed
        a = self.axis
        ax = skew(a)
        return sp.cos(phi) * sp.eye(3) + sp.sin(phi) * ax + (1 - sp.cos(phi)) * (a * a.T)


@dataclass(frozen=True)
class FlexJoint:
    """Flexible joint j of the panel of hinge ``hinge``: its two coordinates (bend, twist), their
    spring rates (N m/rad) and damping coefficients (N m s/rad)."""

    hinge: int
    j: int
    bend: int  #: coordinate of the bending rotation
    twist: int  #: coordinate of the torsion rotation
    k_bend: sp.Expr
    k_twist: sp.Expr
    c_bend: sp.Expr
    c_twist: sp.Expr


@dataclass(frozen=True)
class Topology:
    """The tree: bodies[0] is the bus, joints[i] has child bodies[i + 1]; ``hinges`` are the panel
    hinges among them, by index (all of the joints for rigid panels)."""

    bodies: tuple[Body, ...]
    hinges: tuple[Hinge, ...]
    joints: tuple[Hinge, ...] = ()
    flex: tuple[FlexJoint, ...] = ()
    #: the rig (a clamped bus): gravity in bus axes (m/s^2) and the support friction's smoothing
    #: velocity (m/s); None for a free-floating model
    gravity: sp.Matrix | None = None
    support_velocity: sp.Expr | None = None
    #: the rig's air: (density kg/m^3, drag coefficient, smoothing velocity m/s, added-mass
    #: coefficient); None for a free bus
    air: tuple[sp.Expr, sp.Expr, sp.Expr, sp.Expr] | None = None

    def __post_init__(self) -> None:
        if not self.joints:
            object.__setattr__(self, "joints", self.hinges)

    @property
    def n_hinges(self) -> int:
        return len(self.hinges)

    @property
    def n_joints(self) -> int:
        """Hinges plus flexible rotations: the joint coordinates."""
        return len(self.joints)


def skew(a: sp.Matrix) -> sp.Matrix:
    """Cross-product matrix: skew(a) b = a x b."""
    return sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


MIRROR = sp.diag(*MIRROR_DIAGONAL)


def build_topology(params: ParameterSet) -> Topology:
    """Bodies and joints for ``params.n_hinges`` hinges: ``params.wings`` chains of N + 1 hinges on
    the bus (N = hinges per wing - 1 panels), numbered wing by wing. Wing 2 extends along -y: its
    root point is wing 1's mirrored (x, -y, z) and its yoke's inertia M I M; its panels, axes and
    angles are its own entries of p (a configuration mirrors them, modeling/schema.py). With
    ``params.flex_joints`` = M >= 1 each panel is M + 1 pieces (module docstring)."""
    h = params.spec.structure.hinges_per_wing
    n_flex_joints = params.spec.flex_joints
    #: (root_length, root_mass) symbols of a model with a rigid root fitting; (None, None) without
    root = ((params["panel.flex.root_length"], params["panel.flex.root_mass"]) if params.spec.root_fitting
            else (None, None))
    bodies = [Body("bus", params["bus.mass"], params.inertia("bus.inertia"), sp.Integer(0))]
    joints: list[Hinge] = []
    hinges: list[Hinge] = []
    flex: list[FlexJoint] = []
    for w in range(params.spec.wings):
        mirror = MIRROR if w else sp.eye(3)
        side = -1 if w else 1  # the array extends along +y (wing 1) or -y (wing 2)
        prefix = f"wing{w + 1}_" if params.spec.wings > 1 else ""
        yoke_inertia = params.inertia("yoke.inertia")
        if w:
            yoke_inertia = mirror * yoke_inertia * mirror
        parent = 0
        for j in range(h):
            k = w * h + j
            axis = sp.Matrix([params[f"hinges.axes[{k},{i}]"] for i in range(3)])
            if j == 0:
                body = Body(f"{prefix}yoke", params["yoke.mass"], yoke_inertia, params["yoke.length"])
                pieces = [body]
                point = mirror * params.vector("hinges.root_point", 3)
            else:  # panel j: its own entries of the per-panel keys (panel 1 next to the yoke)
                e = w * (h - 1) + j - 1
                body = Body(f"{prefix}panel{j}", params[f"panel.mass[{e}]"], params.inertia("panel.inertia", e),
                            params[f"panel.length[{e}]"])
                pieces = panel_pieces(body, n_flex_joints, *root)
                point = sp.Matrix([0, side * bodies[parent].com_to_end, 0])
            pieces = _supported(params, k, pieces)
            if j and params.spec.fixed_base:  # a panel on the rig: the air acts on each piece
                pieces = _in_air(params[f"panel.width[{e}]"], side, pieces)
            bodies.append(pieces[0])
            hinge = Hinge(
                index=k, parent=parent, child=len(bodies) - 1, point_in_parent=point,
                com_in_child=sp.Matrix([0, side * pieces[0].com_from_start, 0]), axis=axis,
                deployed=params[f"hinges.deployed_angle[{k}]"],
                stowed=params[f"hinges.stowed_angle[{k}]"])
            joints.append(hinge)
            hinges.append(hinge)
            parent = len(bodies) - 1
            if j == 0 or not n_flex_joints:
                continue
            rates = flex_rates(params, e, body, root[0])
            for i in range(n_flex_joints):
                bend = params.spec.n_hinges + 2 * (len(flex))
                flex.append(FlexJoint(k, i, bend, bend + 1, *rates))
                link = Body(f"{pieces[i].name}_link", sp.Integer(0), sp.zeros(3, 3), sp.Integer(0))
                bodies.append(link)
                joints.append(Hinge(
                    index=bend, parent=parent, child=len(bodies) - 1,
                    point_in_parent=sp.Matrix([0, side * pieces[i].com_to_end, 0]), com_in_child=sp.zeros(3, 1),
                    axis=axis, deployed=sp.Integer(0), stowed=sp.Integer(0), kind="bend"))
                bodies.append(pieces[i + 1])
                joints.append(Hinge(
                    index=bend + 1, parent=len(bodies) - 2, child=len(bodies) - 1,
                    point_in_parent=sp.zeros(3, 1),
                    com_in_child=sp.Matrix([0, side * pieces[i + 1].length / 2, 0]), axis=SPAN_AXIS,
                    deployed=sp.Integer(0), stowed=sp.Integer(0), kind="twist"))
                parent = len(bodies) - 1
    if not params.spec.fixed_base:
        return Topology(tuple(bodies), tuple(hinges), tuple(joints), tuple(flex))
    return Topology(tuple(bodies), tuple(hinges), tuple(joints), tuple(flex), params.vector("rig.gravity", 3),
                    params["rig.support.friction_velocity"],
                    (params["air.density"], params["air.drag_coefficient"], params["air.smoothing_velocity"],
                     params["air.added_mass_coefficient"]))


def _in_air(width: sp.Expr, side: int, pieces: list[Body]) -> list[Body]:
    """A panel's pieces with the surface the air acts on: normal x (the panel's thickness), span
    axis +-y (wing 1, wing 2), each piece from its proximal to its distal joint."""
    normal, span = sp.Matrix([1, 0, 0]), sp.Matrix([0, side, 0])
    return [Body(p.name, p.mass, p.inertia, p.length, p.com, p.support,
                 AirSurface(normal, span, -p.com_from_start, p.com_to_end, width)) for p in pieces]


def _supported(params: ParameterSet, k: int, pieces: list[Body]) -> list[Body]:
    """A clamped bus's rig: hinge k's child (the yoke or a panel) with its support; a flexible
    panel's support is on the piece that holds its point (the outboard one where the point is a
    piece boundary), carrying the whole panel's weight, its offset taken from that piece's CoM."""
    if not params.spec.fixed_base:
        return pieces
    offset = sp.Matrix([params[f"rig.support.offset[{k},{i}]"] for i in range(3)])
    values = [params[f"rig.support.{key}[{k}]"] for key in ("mass", "friction", "viscous")]
    total = sum((piece.mass for piece in pieces), sp.Integer(0))
    if len(pieces) == 1:
        return [_with_support(pieces[0], Support(offset, *values, total))]
    # the pieces along the span (the panel's axes: +y of wing 1, -y of wing 2 the mirror image, alike in
    # span distance): the point's distance from the hinge, L/2 + offset_y (wing 2: - offset_y)
    side = 1 if k < params.spec.structure.hinges_per_wing else -1
    start, length = sp.Integer(0), sum((piece.length for piece in pieces), sp.Integer(0))
    at = length / 2 + side * offset[1]
    out = []
    for i, piece in enumerate(pieces):
        end = start + piece.length
        inside = sp.And(sp.Ge(at, start), sp.Lt(at, end)) if 0 < i < len(pieces) - 1 else (
            sp.Lt(at, end) if i == 0 else sp.Ge(at, start))
        shift = sp.Matrix([0, side * (length / 2 - start - piece.com_from_start), 0])
        out.append(_with_support(piece, Support(offset + shift, *values, total), inside))
        start = end
    return out


def _with_support(body: Body, support: Support, holds: sp.Basic = sp.true) -> Body:
    """``body`` with ``support`` where it holds the point (``holds``, numbers: known when the
    parameters are; symbolic: the support rides on the piece whose span interval the point is in)."""
    if holds is sp.false:
        return body
    if holds is not sp.true:
        scale = sp.Piecewise((1, holds), (0, True))
        support = Support(support.offset, support.mass * scale, support.friction * scale,
                          support.viscous * scale, support.carried * scale)
    return Body(body.name, body.mass, body.inertia, body.length, body.com, support, body.air)


SPAN_AXIS = sp.Matrix(SPAN_AXIS_COMPONENTS)
#: the projector onto the two axes normal to the span (x and z of the panel)
NORMAL_TO_SPAN = sp.diag(1, 0, 1)
FIRST_MODE_BETA_L = sp.Float(FIRST_MODE_BETA_L_DIGITS)


def panel_pieces(panel: Body, joints: int, root_length: sp.Expr | None = None,
                 root_mass: sp.Expr | None = None) -> list[Body]:
    """The M + 1 rigid pieces of a panel with M flexible joints (modeling/panel_pieces.py: half-length
    pieces at both ends, M - 1 of length L/M between; with a root fitting of ``root_length`` the rule
    over the rest of the span, the fitting and ``root_mass`` in the root piece; the panel itself for
    M = 0): the straight assembly has the panel's mass, CoM and inertia, plus the fitting's mass
    (docs/model.md)."""
    if not joints:
        return [panel]
    pieces = piece_rule(panel.mass, panel.length, panel.inertia, joints, NORMAL_TO_SPAN, sp.Rational,
                        root_length, root_mass)
    return [Body(f"{panel.name}_piece{i}", piece.mass, piece.inertia, piece.length, piece.com)
            for i, piece in enumerate(pieces)]


def flex_rates(params: ParameterSet, panel: int, body: Body, root_length: sp.Expr | None = None
               ) -> tuple[sp.Expr, sp.Expr, sp.Expr, sp.Expr]:
    """(k_bend, k_twist, c_bend, c_twist) of each flexible joint of panel ``panel`` (0-based over
    every wing): k = EI / (L_r/M), GJ / (L_r/M) over the chain's span L_r (L, or L - root_length
    with a root fitting); c = (2 zeta / omega_1) k with omega_1 the first bending frequency of the
    span clamped at its root end, 1.8751^2 sqrt(EI / ((m/L) L_r^4)) (docs/model.md)."""
    joints = params.spec.flex_joints
    ei = params[f"panel.flex.bending_stiffness[{panel}]"]
    gj = params[f"panel.flex.torsion_stiffness[{panel}]"]
    zeta = params["panel.flex.damping_ratio"]
    m, big_l = body.mass, chain_span(body.length, root_length)
    per_length = m / body.length if root_length is not None else m / big_l
    omega_1 = FIRST_MODE_BETA_L**2 * sp.sqrt(ei / (per_length * big_l**4))
    k_bend, k_twist = ei * joints / big_l, gj * joints / big_l
    factor = 2 * zeta / omega_1
    return k_bend, k_twist, factor * k_bend, factor * k_twist


def substitute(topo: Topology, values: dict) -> Topology:
    """The same chain with parameter symbols replaced by ``values`` (e.g. numbers).

    The fully expanded reference derivations (:mod:`solardeploy.validation.kanes_method`,
    :mod:`solardeploy.validation.lagrange`) stay small with numeric parameters.
    """
    def sub(x):
        return sp.sympify(x).xreplace(values)

    bodies = tuple(Body(b.name, sub(b.mass), sub(b.inertia), sub(b.length),
                        None if b.com is None else sub(b.com),
                        None if b.support is None else Support(sub(b.support.offset), sub(b.support.mass),
                                                               sub(b.support.friction), sub(b.support.viscous),
                                                               sub(b.support.carried)),
                        None if b.air is None else AirSurface(b.air.normal, b.air.span_axis, sub(b.air.start),
                                                              sub(b.air.end), sub(b.air.width)))
                   for b in topo.bodies)
    joints = tuple(Hinge(h.index, h.parent, h.child, sub(h.point_in_parent), sub(h.com_in_child),
                         sub(h.axis), sub(h.deployed), sub(h.stowed), h.kind) for h in topo.joints)
    flex = tuple(FlexJoint(f.hinge, f.j, f.bend, f.twist, sub(f.k_bend), sub(f.k_twist), sub(f.c_bend),
                           sub(f.c_twist)) for f in topo.flex)
    return Topology(bodies, tuple(h for h in joints if h.kind == "hinge"), joints, flex,
                    None if topo.gravity is None else sub(topo.gravity),
                    None if topo.support_velocity is None else sub(topo.support_velocity),
                    None if topo.air is None else tuple(sub(a) for a in topo.air))
