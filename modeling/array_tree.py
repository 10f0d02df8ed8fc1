"""The array's bodies and joints as plain numbers, read from the configuration alone (not from
the model's topology), for the independent references (Pinocchio, MuJoCo, Newton-Euler) and the
drawings of the deployment (runtime/report/deployment_view.py).

One joint per hinge, numbered wing by wing. Every body frame is parallel to the bus frame in the
deployed configuration; joint k sits at H_k. Wing 1 extends along +y; wing 2 of a pair is wing
1's mirror image through the bus x-z plane (docs/model.md, "Wings"): its root point (x, -y, z),
its bodies along -y, its yoke's inertia and any inertia given once for every panel M I M
(M = diag(1, -1, 1)); hinge axes, angles and per-panel values come from the configuration's
lists, which hold every wing's entries.

Flexible panels ([panel.flex] joints = M >= 1, docs/model.md "Flexible panels"): each panel is
M + 1 rigid pieces (half-length at both ends) and each flexible joint two joints at one point, a
bending rotation about the panel's hinge axis into a massless link, then a torsion rotation about
+y; the list then holds the hinges and these joints in tree order, each with its ``coordinate`` in
the joint coordinates [theta; flex] and its ``parent`` the position of its parent in the list.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solardeploy.modeling.config import Config
from solardeploy.modeling.geometry import FIRST_MODE_BETA_L, MIRROR_DIAGONAL
from solardeploy.modeling.geometry import SPAN_AXIS as SPAN_AXIS_COMPONENTS
from solardeploy.modeling.panel_pieces import Piece, chain_span
from solardeploy.modeling.panel_pieces import panel_pieces as piece_rule
from solardeploy.modeling.schema import is_matrix

MIRROR = np.diag(np.array(MIRROR_DIAGONAL, dtype=float))
SPAN_AXIS = np.array(SPAN_AXIS_COMPONENTS, dtype=float)


@dataclass(frozen=True)
class TreeJoint:
    """Hinge ``index`` and the body it moves (its child)."""

    index: int
    wing: int  #: 0 or 1
    parent: int  #: the parent joint's position in the list, -1 for the bus
    offset: np.ndarray  #: H_k from the parent's frame origin (bus CoM or the parent's joint), parent axes, m
    axis: np.ndarray  #: unit axis (parent and child axes)
    mass: float  #: kg, the child body
    com: np.ndarray  #: child CoM from H_k, child axes, m
    inertia: np.ndarray  #: about the child CoM, child axes, kg m^2
    length: float  #: m, hinge to hinge (a panel piece: its own length)
    kind: str = "hinge"  #: "hinge", or "bend" / "twist" (a flexible panel's joint)
    coordinate: int = -1  #: its place in [theta; flex] (a hinge: its index)
    deployed: float = 0.0  #: rad, the joint angle of the straight array (a flexible joint: 0)
    stiffness: float = 0.0  #: N m/rad, a flexible joint's spring (a hinge's springs are the loads')
    damping: float = 0.0  #: N m s/rad, a flexible joint's damper


def panel_pieces(mass: float, length: float, inertia: np.ndarray, joints: int,
                 root_length: float | None = None, root_mass: float | None = None) -> list[Piece]:
    """The M + 1 pieces of a panel (modeling/panel_pieces.py, the derivation's rule in numbers): each
    with its mass, length, CoM from its proximal joint and inertia about its CoM."""
    return piece_rule(mass, length, np.asarray(inertia, float), joints, np.diag([1.0, 0.0, 1.0]),
                      lambda n, d: n / d, root_length, root_mass)


def _panel_values(value, n_panels: int, wings: int) -> list:
    """A per-panel value as one entry per panel of every wing (a matrix given once: wing 2 mirrored)."""
    if isinstance(value, list | tuple) and not is_matrix(value):
        return [np.array(v, float) if isinstance(v, list | tuple) else float(v) for v in value]
    if is_matrix(value):
        m = np.array(value, float)
        return [m] * n_panels + [MIRROR @ m @ MIRROR] * n_panels * (wings - 1)
    return [float(value)] * n_panels * wings


def array_tree(cfg: Config) -> list[TreeJoint]:
    """Every joint of the configuration's array, parents first."""
    wings, n_panels = cfg.wings.count, cfg.panel.count
    flex_joints = cfg.panel_flex.joints
    fitting = ((float(cfg.panel_flex.root_length), float(cfg.panel_flex.root_mass)) if cfg.root_fitting
               else (None, None))
    h = n_panels + 1
    masses = _panel_values(cfg.panel.mass, n_panels, wings)
    lengths = _panel_values(cfg.panel.length, n_panels, wings)
    inertias = _panel_values(cfg.panel.inertia, n_panels, wings)
    bending = _panel_values(cfg.panel_flex.bending_stiffness, n_panels, wings)
    torsion = _panel_values(cfg.panel_flex.torsion_stiffness, n_panels, wings)
    out: list[TreeJoint] = []
    flex_coordinate = cfg.hinge_count
    for w in range(wings):
        mirror = MIRROR if w else np.eye(3)
        side = -1.0 if w else 1.0
        yoke = np.array(cfg.yoke.inertia, float)
        bodies = [(cfg.yoke.mass, cfg.yoke.length, mirror @ yoke @ mirror)] + [
            (masses[w * n_panels + j], lengths[w * n_panels + j], inertias[w * n_panels + j])
            for j in range(n_panels)]
        parent, reach = -1, 0.0  # the previous joint's position and its body's length to the next joint
        for j in range(h):
            k = w * h + j
            mass, length, inertia = bodies[j]
            pieces = panel_pieces(float(mass), float(length), np.array(inertia, float), flex_joints if j else 0,
                                  *(fitting if j else (None, None)))
            if j == 0:
                offset = mirror @ np.array(cfg.hinges.root_point, float)
            else:
                offset = np.array([0.0, side * reach, 0.0])
            axis = np.array(cfg.hinges.axes[k], float)
            root = pieces[0]
            m0, l0, i0 = root.mass, root.length, root.inertia
            c0 = l0 / 2 if root.com is None else root.com
            out.append(TreeJoint(k, w, parent, offset, axis, m0, np.array([0.0, side * c0, 0.0]), i0, l0,
                                 coordinate=k, deployed=float(cfg.hinges.deployed_angle[k])))
            parent, reach = len(out) - 1, l0
            if j:
                rates = flexible_joint_rates(float(mass), float(length), bending[w * n_panels + j - 1],
                                             torsion[w * n_panels + j - 1], flex_joints,
                                             float(cfg.panel_flex.damping_ratio), fitting[0])
            for piece in pieces[1:]:
                mi, li, ii = piece.mass, piece.length, piece.inertia
                (k_b, c_b), (k_t, c_t) = rates
                out.append(TreeJoint(flex_coordinate, w, parent, np.array([0.0, side * reach, 0.0]), axis, 0.0,
                                     np.zeros(3), np.zeros((3, 3)), 0.0, "bend", flex_coordinate, 0.0, k_b,
                                     c_b))
                out.append(TreeJoint(flex_coordinate + 1, w, len(out) - 1, np.zeros(3), SPAN_AXIS, mi,
                                     np.array([0.0, side * li / 2, 0.0]), ii, li, "twist", flex_coordinate + 1,
                                     0.0, k_t, c_t))
                flex_coordinate += 2
                parent, reach = len(out) - 1, li
    return out


#: beta L of the clamped-free beam's first bending mode


def flexible_joint_rates(mass: float, length: float, ei: float, gj: float, joints: int,
                         zeta: float, root_length: float | None = None
                         ) -> tuple[tuple[float, float], tuple[float, float]]:
    """((k, c) of the bending rotation, (k, c) of the torsion) of each flexible joint of a panel
    (docs/model.md): k = EI / (L_r/M), GJ / (L_r/M) over the chain's span L_r (L, or L - root_length);
    c = (2 zeta / omega_1) k, omega_1 = 1.8751^2 sqrt(EI / ((m/L) L_r^4))."""
    span = chain_span(length, root_length)
    omega_1 = FIRST_MODE_BETA_L**2 * np.sqrt(ei / (mass / length * span**4))
    k_b, k_t = ei * joints / span, gj * joints / span
    factor = 2 * zeta / omega_1
    return (k_b, factor * k_b), (k_t, factor * k_t)
