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

The air (``[air]``, on a clamped bus's panels; a flexible panel's pieces each): the pressure drag
per unit area -1/2 rho C_d v_n |v_n| n, n the panel's normal (its x axis, the thickness), v_n the
surface point's velocity along n, uniform across the width w, integrated along the span by
:data:`AIR_POINTS`-point Gauss-Legendre, |v_n| smoothed as sqrt(v_n^2 + v_eps^2); its power is
booked with the supports' friction. The air's added mass (strip theory): c_a rho pi w^2 / 4 per
unit span for motion along n, so the piece's kinetic energy gains 1/2 nu^T A nu, nu = [v_C; omega]
(body axes) and A = c_a rho pi w^2/4 integral [n; r x n][n; r x n]^T ds over the span (exact:
:func:`added_mass`); it enters the mass matrix, and Kirchhoff's velocity terms (:func:`added_mass_bias`)
keep the energy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from solardeploy.modeling.topology import Body

#: added to |g|^2 in the projection normal to g: with no gravity (0 / 0) every direction is normal
#: to it; far below any gravity a rig has
GRAVITY_FLOOR = sp.Float(1e-300)


#: the air's quadrature along a panel's (a piece's) span: Gauss-Legendre, 4 points (exact for a
#: polynomial of degree 7 in the span coordinate; the smoothed v_n |v_n| is not one, its error at the
#: deployment's rates is below 1e-4 of the drag: docs/model.md)
AIR_POINTS = 4
_NODES, _WEIGHTS = (tuple(float(v) for v in a) for a in np.polynomial.legendre.leggauss(AIR_POINTS))


@dataclass(frozen=True)
class BodyLoad:
    """The rig's loads on one body, body axes."""

    at_com: sp.Matrix  #: gravity, N, at the CoM
    at_point: sp.Matrix  #: the support's weight and friction, N, at S (zero without a support)
    point_velocity: sp.Matrix  #: v_S, m/s
    power: sp.Expr  #: the support friction's and the air's power, W (<= 0)
    #: the air's drag at its quadrature points: (the point from the CoM, the force there), body axes
    air: tuple[tuple[sp.Matrix, sp.Matrix], ...] = ()


def body_load(body: Body, gravity: sp.Matrix, smoothing: sp.Expr, rotation_to_bus: sp.Matrix,
              velocity: sp.Matrix, omega: sp.Matrix,
              air: tuple[sp.Expr, ...] | None = None) -> BodyLoad:
    """The loads on ``body`` (module docstring); ``velocity`` and ``omega`` are its CoM velocity and
    angular velocity in its axes, ``rotation_to_bus`` R_bus_body, ``air`` (density, drag
    coefficient, smoothing velocity) the rig's air."""
    g_b = rotation_to_bus.T * gravity
    at_com = body.mass * g_b
    drag, air_power = air_drag(body, air, velocity, omega)
    support = body.support
    if support is None:
        return BodyLoad(at_com, sp.zeros(3, 1), velocity, air_power, drag)
    g2 = (gravity.T * gravity)[0, 0]
    v_s = velocity + omega.cross(support.offset)
    v_h = v_s - g_b * ((g_b.T * v_s)[0, 0] / (g2 + GRAVITY_FLOOR))
    speed = sp.sqrt((v_h.T * v_h)[0, 0] + smoothing**2)
    friction = -support.friction * support.carried * sp.sqrt(g2) * v_h / speed - support.viscous * v_h
    return BodyLoad(at_com, -support.carried * g_b + friction, v_s, (friction.T * v_s)[0, 0] + air_power, drag)


def added_mass(body: Body, air: tuple[sp.Expr, ...] | None) -> sp.Matrix | None:
    """The air's added mass A of ``body`` about its CoM, body axes (6 x 6, [v_C; omega] order), or
    None: c_a rho pi w^2 / 4 integral [n; r x n][n; r x n]^T ds along the span, integrated exactly."""
    surface = body.air
    if surface is None or air is None:
        return None
    density, added = air[0], air[3]
    per_span = added * density * sp.pi * surface.width**2 / 4
    a, b = surface.start, surface.end
    moments = (b - a, (b**2 - a**2) / 2, (b**3 - a**3) / 3)  # integral of 1, s, s^2 ds
    n = surface.normal
    arm = surface.span_axis.cross(n)  # r x n = s (span x n)
    e0, e1 = n.col_join(sp.zeros(3, 1)), sp.zeros(3, 1).col_join(arm)  # [n; r x n] = e0 + s e1
    return per_span * (moments[0] * e0 * e0.T + moments[1] * (e0 * e1.T + e1 * e0.T) + moments[2] * e1 * e1.T)


def added_mass_bias(mass: sp.Matrix, velocity: sp.Matrix, omega: sp.Matrix) -> sp.Matrix:
    """Kirchhoff's velocity terms of an added mass ``mass`` (6 x 6 about the point whose velocity is
    ``velocity``, body axes) in the classical form: with P = A [v; omega], the inertia wrench is
    A [a; omega_dot] + [omega x P_v - A_vv (omega x v); omega x P_w + v x P_v - A_wv (omega x v)]
    (a the point's classical acceleration); this returns the bracket. It keeps 1/2 nu^T A nu."""
    p = mass * velocity.col_join(omega)
    p_v, p_w = p[:3, 0], p[3:, 0]
    spin = omega.cross(velocity)
    return (omega.cross(p_v) - mass[:3, :3] * spin).col_join(omega.cross(p_w) + velocity.cross(p_v)
                                                             - mass[3:, :3] * spin)


def air_drag(body: Body, air: tuple[sp.Expr, ...] | None, velocity: sp.Matrix, omega: sp.Matrix
             ) -> tuple[tuple[tuple[sp.Matrix, sp.Matrix], ...], sp.Expr]:
    """The pressure drag on ``body``'s surface at the quadrature points, and its power: per unit
    span -1/2 rho C_d w v_n sqrt(v_n^2 + v_eps^2) n, v_n = n . (v + omega x r) at the point r."""
    surface = body.air
    if surface is None or air is None:
        return (), sp.Integer(0)
    density, coefficient, smoothing = air[:3]
    half, middle = (surface.end - surface.start) / 2, (surface.end + surface.start) / 2
    out, power = [], sp.Integer(0)
    for node, weight in zip(_NODES, _WEIGHTS, strict=True):
        r = surface.span_axis * (middle + half * sp.Float(node, 17))
        v_n = (surface.normal.T * (velocity + omega.cross(r)))[0, 0]
        per_span = -density * coefficient * surface.width / 2 * v_n * sp.sqrt(v_n**2 + smoothing**2)
        force = surface.normal * (per_span * half * sp.Float(weight, 17))
        out.append((r, force))
        power += (force.T * surface.normal)[0, 0] * v_n
    return tuple(out), power


def rig_potential(body: Body, gravity: sp.Matrix, com: sp.Matrix, rotation_to_bus: sp.Matrix) -> sp.Expr:
    """-m g . r_C + W g . r_S of one body, J (``com``: r_C in bus = N axes)."""
    out = -body.mass * (gravity.T * com)[0, 0]
    if body.support is not None:
        point = com + rotation_to_bus * body.support.offset
        out += body.support.carried * (gravity.T * point)[0, 0]
    return out
