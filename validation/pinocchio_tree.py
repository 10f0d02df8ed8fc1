"""The array as a Pinocchio model: free flyer (the bus) + one revolute joint per hinge.

Pinocchio's free-flyer velocity is the bus body velocity (v, omega) in bus axes at the joint
origin, placed at the bus CoM, and its acceleration their time derivative: exactly u and u_dot.
Each revolute joint sits at H_k with identity placement rotation and joint angle
theta_k - deployed_k. rnea's data.f[k] is the spatial force that the parent transmits to the
subtree of joint k, at the joint origin, in joint axes: docs/model.md's W_k. Gravity is zero.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from solardeploy.modeling.config import Config
from solardeploy.modeling.schema import per_panel


def pinocchio_tree(cfg: Config) -> pin.Model:
    """Pinocchio model of the configuration (frictionless, no springs: those are applied torques)."""
    model = pin.Model()
    model.gravity = pin.Motion.Zero()
    n = cfg.hinge_count
    masses = [cfg.yoke.mass, *per_panel(cfg.panel.mass, cfg.panel.count)]
    inertias = [np.array(cfg.yoke.inertia)] + [np.array(i)
                                                for i in per_panel(cfg.panel.inertia, cfg.panel.count)]
    lengths = [cfg.yoke.length, *per_panel(cfg.panel.length, cfg.panel.count)]
    bus = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "bus")
    model.appendBodyToJoint(bus, pin.Inertia(cfg.bus.mass, np.zeros(3), np.array(cfg.bus.inertia)),
                            pin.SE3.Identity())
    parent = bus
    offset = np.array(cfg.hinges.root_point, float)
    for k in range(n):
        axis = np.array(cfg.hinges.axes[k], float)
        j = model.addJoint(parent, pin.JointModelRevoluteUnaligned(axis),
                           pin.SE3(np.eye(3), offset), f"hinge{k + 1}")
        model.appendBodyToJoint(j, pin.Inertia(masses[k], np.array([0, lengths[k] / 2, 0]), inertias[k]),
                                pin.SE3.Identity())
        parent = j
        offset = np.array([0, lengths[k], 0])
    return model
