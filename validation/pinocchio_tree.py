"""The array as a Pinocchio model: free flyer (the bus) + one revolute joint per hinge.

Pinocchio's free-flyer velocity is the bus body velocity (v, omega) in bus axes at the joint
origin, placed at the bus CoM, and its acceleration their time derivative: exactly u and u_dot.
Each revolute joint sits at H_k with identity placement rotation and joint angle
theta_k - deployed_k. rnea's data.f[k] is the spatial force that the parent transmits to the
subtree of joint k, at the joint origin, in joint axes: docs/model.md's W_k. Gravity is zero.
With ``bus.fixed`` (the ground-test rig) there is no free flyer: hinge 0 hangs from the universe
at the root point, so q = theta - deployed and v = theta_dot.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from solardeploy.modeling.array_tree import array_tree
from solardeploy.modeling.config import Config


def pinocchio_tree(cfg: Config) -> pin.Model:
    """Pinocchio model of the configuration (frictionless, no springs: those are applied torques):
    the bus and one revolute joint per hinge, every wing a branch of the tree
    (:func:`~solardeploy.modeling.array_tree.array_tree`)."""
    model = pin.Model()
    model.gravity = pin.Motion.Zero()
    bus = 0  # the universe: a fixed bus is the inertial frame
    if not cfg.bus.fixed:
        bus = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "bus")
        model.appendBodyToJoint(bus, pin.Inertia(cfg.bus.mass, np.zeros(3), np.array(cfg.bus.inertia)),
                                pin.SE3.Identity())
    ids: list[int] = []
    for joint in array_tree(cfg):
        parent = bus if joint.parent < 0 else ids[joint.parent]
        name = f"hinge{joint.index + 1}" if joint.kind == "hinge" else f"flex{joint.coordinate}"
        j = model.addJoint(parent, pin.JointModelRevoluteUnaligned(joint.axis),
                           pin.SE3(np.eye(3), joint.offset), name)
        model.appendBodyToJoint(j, pin.Inertia(joint.mass, joint.com, joint.inertia), pin.SE3.Identity())
        ids.append(j)
    return model


def hinge_joint_offset(cfg: Config) -> int:
    """Index of hinge 0's joint in the Pinocchio model (data.f[offset + k] is W_k): 2 with the
    free flyer, 1 for a fixed bus."""
    return 1 if cfg.bus.fixed else 2


def pinocchio_configuration(cfg: Config, theta: np.ndarray) -> np.ndarray:
    """Pinocchio's q for hinge angles ``theta`` (the bus at the origin, identity attitude)."""
    joints = np.asarray(theta) - np.array(cfg.hinges.deployed_angle)
    return joints if cfg.bus.fixed else np.concatenate([np.zeros(3), [0, 0, 0, 1], joints])


def tree_order(cfg: Config) -> list[int]:
    """The joint coordinate ([theta; flex], docs/model.md) of each of Pinocchio's revolute joints in
    its order (the hinges' indices alone for rigid panels)."""
    return [joint.coordinate for joint in array_tree(cfg)]


def pinocchio_joint_configuration(cfg: Config, joint_angles: np.ndarray) -> np.ndarray:
    """Pinocchio's q for the joint coordinates [theta; flex] (the bus at the origin, identity
    attitude): each joint's angle less its deployed angle (a flexible joint's is 0), in tree order."""
    tree = array_tree(cfg)
    angles = np.asarray(joint_angles, float)
    joints = np.array([angles[j.coordinate] - j.deployed for j in tree])
    return joints if cfg.bus.fixed else np.concatenate([np.zeros(3), [0, 0, 0, 1], joints])
