"""The ground-test rig's loads on a body (docs/model.md "The rig"), in the body's axes.

A clamped bus (``bus.fixed``) stands on the rig; gravity g (``rig.gravity``, bus axes = N axes)
acts on every body at its CoM, m g_b with g_b = R^T g. An offload support under each body of a wing
(the yoke, each panel; on a flexible panel, the piece that holds the support point) pushes with the
supported weight, -W g_b (W the body's mass, a flexible panel's whole mass), at its point S = C + r
(r: ``rig.support.offset``, body axes). For a rigid body W = m, so the two leave no force and the
couple r x (-m g_b): zero for a support at the CoM, where an ideal offload is the gravity-free model
exactly (the terms cancel symbolically). The support's friction acts at S against the part of its
velocity normal to g, v_h = v_S - g_b (g_b . v_S) / |g|^2:

    F = -mu W |g| v_h / sqrt(|v_h|^2 + v_eps^2) - c v_h

(mu ``rig.support.friction``, c ``rig.support.viscous``, v_eps ``rig.support.friction_velocity``),
whose power F . v_S <= 0. Gravity and the supports' weight are conservative, with the potential
V = sum -m g . r_C + W g . r_S (positions in N). The support's moving mass rides with S
(:mod:`modeling.kane`, the mass matrix).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from solardeploy.modeling.topology import Body

#: added to |g|^2 in the projection normal to g: with no gravity (0 / 0) every direction is normal
#: to it; far below any gravity a rig has
GRAVITY_FLOOR = sp.Float(1e-300)


@dataclass(frozen=True)
class BodyLoad:
    """The rig's loads on one body, body axes."""

    at_com: sp.Matrix  #: gravity, N, at the CoM
    at_point: sp.Matrix  #: the support's weight and friction, N, at S (zero without a support)
    point_velocity: sp.Matrix  #: v_S, m/s
    power: sp.Expr  #: the support friction's power F . v_S, W (<= 0)


def body_load(body: Body, gravity: sp.Matrix, smoothing: sp.Expr, rotation_to_bus: sp.Matrix,
              velocity: sp.Matrix, omega: sp.Matrix) -> BodyLoad:
    """The loads on ``body`` (module docstring); ``velocity`` and ``omega`` are its CoM velocity and
    angular velocity in its axes, ``rotation_to_bus`` R_bus_body."""
    g_b = rotation_to_bus.T * gravity
    at_com = body.mass * g_b
    support = body.support
    if support is None:
        return BodyLoad(at_com, sp.zeros(3, 1), velocity, sp.Integer(0))
    g2 = (gravity.T * gravity)[0, 0]
    v_s = velocity + omega.cross(support.offset)
    v_h = v_s - g_b * ((g_b.T * v_s)[0, 0] / (g2 + GRAVITY_FLOOR))
    speed = sp.sqrt((v_h.T * v_h)[0, 0] + smoothing**2)
    friction = -support.friction * support.carried * sp.sqrt(g2) * v_h / speed - support.viscous * v_h
    return BodyLoad(at_com, -support.carried * g_b + friction, v_s, (friction.T * v_s)[0, 0])


def rig_potential(body: Body, gravity: sp.Matrix, com: sp.Matrix, rotation_to_bus: sp.Matrix) -> sp.Expr:
    """-m g . r_C + W g . r_S of one body, J (``com``: r_C in bus = N axes)."""
    out = -body.mass * (gravity.T * com)[0, 0]
    if body.support is not None:
        point = com + rotation_to_bus * body.support.offset
        out += body.support.carried * (gravity.T * point)[0, 0]
    return out
