"""The array's bodies and joints as plain numbers, read from the configuration alone (not from
the model's topology), for the independent references (Pinocchio, MuJoCo, Newton-Euler) and the
drawings of the deployment (runtime/deployment_view.py).

One joint per hinge, numbered wing by wing. Every body frame is parallel to the bus frame in the
deployed configuration; joint k sits at H_k. Wing 1 extends along +y; wing 2 of a pair is wing
1's mirror image through the bus x-z plane (docs/model.md, "Wings"): its root point (x, -y, z),
its bodies along -y, its yoke's inertia and any inertia given once for every panel M I M
(M = diag(1, -1, 1)); hinge axes, angles and per-panel values come from the configuration's
lists, which hold every wing's entries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solardeploy.modeling.config import Config
from solardeploy.modeling.schema import is_matrix

MIRROR = np.diag([1.0, -1.0, 1.0])


@dataclass(frozen=True)
class TreeJoint:
    """Hinge ``index`` and the body it moves (its child)."""

    index: int
    wing: int  #: 0 or 1
    parent: int  #: the parent joint's index, -1 for the bus
    offset: np.ndarray  #: H_k from the parent's frame origin (bus CoM or the parent's joint), parent axes, m
    axis: np.ndarray  #: unit axis (parent and child axes)
    mass: float  #: kg, the child body
    com: np.ndarray  #: child CoM from H_k, child axes, m
    inertia: np.ndarray  #: about the child CoM, child axes, kg m^2
    length: float  #: m, hinge to hinge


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
    h = n_panels + 1
    masses = _panel_values(cfg.panel.mass, n_panels, wings)
    lengths = _panel_values(cfg.panel.length, n_panels, wings)
    inertias = _panel_values(cfg.panel.inertia, n_panels, wings)
    out: list[TreeJoint] = []
    for w in range(wings):
        mirror = MIRROR if w else np.eye(3)
        side = -1.0 if w else 1.0
        yoke = np.array(cfg.yoke.inertia, float)
        bodies = [(cfg.yoke.mass, cfg.yoke.length, mirror @ yoke @ mirror)] + [
            (masses[w * n_panels + j], lengths[w * n_panels + j], inertias[w * n_panels + j])
            for j in range(n_panels)]
        for j in range(h):
            k = w * h + j
            mass, length, inertia = bodies[j]
            if j == 0:
                parent, offset = -1, mirror @ np.array(cfg.hinges.root_point, float)
            else:
                parent, offset = k - 1, np.array([0.0, side * bodies[j - 1][1], 0.0])
            com = np.array([0.0, side * length / 2, 0.0])
            out.append(TreeJoint(k, w, parent, offset, np.array(cfg.hinges.axes[k], float), float(mass), com,
                                 np.array(inertia, float), float(length)))
    return out
