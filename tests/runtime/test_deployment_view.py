"""The 3-D view's geometry: every drawn box corner where Pinocchio's forward kinematics of the same
state puts it, for one wing and two, free-floating and clamped."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from solardeploy.modeling.config import load_config_for
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.runtime.report.deployment_view import body_poses, box_corners, drawn_bodies, scene
from solardeploy.tests.numeric import blocks_of, random_x

pin = pytest.importorskip("pinocchio", reason="pinocchio (test extra) is not installed")
from solardeploy.validation.pinocchio_tree import pinocchio_tree  # noqa: E402


def _random_state(cfg, rng):
    """The bus pose and hinge angles of a random free-floating state (a clamped bus ignores the pose)."""
    layout = ModelSpec(dataclasses.replace(cfg.structure, fixed_base=False), cfg.friction.law).layout
    x = random_x(blocks_of(layout), rng, cfg.hinges.deployed_angle, angles=(-2.0, 2.0))
    return x[layout.slice("r")], x[layout.slice("quat")], x[layout.slice("theta")]


@pytest.mark.parametrize("sets", [(), ("wings.count=2",), ("bus.fixed=true",)], ids=["one_wing", "two_wings",
                                                                                     "fixed_bus"])
def test_every_box_corner_is_where_pinocchio_puts_it(sets):
    cfg = load_config_for(sets=list(sets))
    model = pinocchio_tree(cfg)
    data = model.createData()
    bodies = drawn_bodies(cfg)
    assert len(bodies) == 1 + cfg.hinge_count
    rng = np.random.default_rng(3)
    for _ in range(5):
        r, quat, theta = _random_state(cfg, rng)
        joints = theta - np.array(cfg.hinges.deployed_angle)
        if cfg.bus.fixed:
            r, quat, q = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), joints
        else:
            q = np.concatenate([r, quat[1:], quat[:1], joints])  # Pinocchio's quaternion is (x, y, z, w)
        pin.forwardKinematics(model, data, q)
        poses = body_poses(bodies, r, quat, theta)
        first_hinge_joint = 1 if cfg.bus.fixed else 2
        for b, body in enumerate(bodies):
            corners = box_corners(body, poses[b])
            if body.hinge < 0:
                placement = pin.SE3(np.eye(3), np.zeros(3)) if cfg.bus.fixed else data.oMi[1]
            else:
                placement = data.oMi[first_hinge_joint + body.hinge]
            signs = np.array([[1 if i & 1 else -1, 1 if i & 2 else -1, 1 if i & 4 else -1] for i in range(8)])
            local = np.array(body.center) + signs * np.array(body.half)
            expected = np.array([placement.act(c) for c in local])
            assert np.max(np.abs(corners - expected)) < 1e-9, (body.name, corners - expected)


def test_the_scene_keeps_the_last_sample_and_the_engagements():
    cfg = load_config_for()
    n = 1001
    t = np.linspace(0.0, 10.0, n)
    run = {"t": t, "r": np.zeros((n, 3)), "quat": np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
           "theta": np.tile(cfg.hinges.deployed_angle, (n, 1))}
    events = {"s": [(1.5, 0, "engaged"), (1.6, 0, "overtravel_stop_begins"), (2.0, 1, "engaged")]}
    data = scene(cfg, {"s": run}, events, {"s": "title"}, limit=100)
    frames = data["scenarios"]["s"]
    assert len(frames["t"]) <= 101 and frames["t"][0] == 0.0 and frames["t"][-1] == 10.0
    assert [e["kind"] for e in frames["events"]] == ["engaged", "engaged"]
    assert [b["name"] for b in data["bodies"]] == ["bus", "yoke", "panel 1", "panel 2", "panel 3"]
