"""Hinge loads as small pure SymPy functions: drive springs, closed cable loops, the latch
(MSC ADAMS STEP and BISTOP), and the 3-D revolute-joint friction laws.

Every hinge torque acts about the hinge axis a_k on the child body, with the opposite
torque on the parent; its generalized force is therefore the torque itself on theta_k.
Angles in rad, torques in N m, speeds in rad/s (joint) or m/s (pin surface).
"""

from __future__ import annotations

from typing import Any

import sympy as sp

from solardeploy.modeling.parameters import ParameterSet
from solardeploy.modeling.wrench_split import split_wrench

_TWO = sp.Integer(2)  #: the seed paper's pulley ratio r1/r2 at the yoke


def ccl_stiffnesses(n_hinges: int, cable_stiffness: sp.Expr, r1: sp.Expr,
                    loop_stiffness: list[sp.Expr] | None = None) -> list[sp.Expr]:
    """Eqs. (2)-(3): k_1 = cable_stiffness r1^2 and k_j = k_1 / 4 (r_j = r1 / 2), N m/rad; where
    ``loop_stiffness`` gives loop j a value >= 0 it replaces the rule's (a negative value: the
    rule, which is what p holds for a configuration that gives no loop stiffness).

    There is one cable loop per panel (n_hinges - 1 loops).
    """
    k1 = cable_stiffness * r1**2
    rule = [k1] + [k1 / 4] * (n_hinges - 2)
    if loop_stiffness is None:
        return rule
    return [sp.Piecewise((r, given < 0), (given, True)) for r, given in zip(rule, loop_stiffness, strict=True)]


def ccl_potential(theta: list[sp.Expr], cable_stiffness: sp.Expr, r1: sp.Expr,
                  yoke_ratio: sp.Expr = _TWO, loop_stiffness: list[sp.Expr] | None = None) -> sp.Expr:
    """Closed-cable-loop potential, J (docs/model.md, conservative form).

    V = 1/2 k_0 (rho theta_0 - theta_1)^2 + sum_{j>=1} 1/2 k_j (theta_j - theta_{j+1})^2 (hinges and
    loops from 0, loop j coupling hinges j and j+1), with rho the pulley ratio r1/r2 at the yoke
    (``ccl.yoke_ratio``, 2 in the seed paper).
    """
    n = len(theta)
    ks = ccl_stiffnesses(n, cable_stiffness, r1, loop_stiffness)
    if n < 2:
        return sp.Integer(0)
    v = ks[0] * (yoke_ratio * theta[0] - theta[1]) ** 2 / 2
    for j in range(1, n - 1):
        v += ks[j] * (theta[j] - theta[j + 1]) ** 2 / 2
    return v


def ccl_torques(theta: list[sp.Expr], cable_stiffness: sp.Expr, r1: sp.Expr,
                yoke_ratio: sp.Expr = _TWO, loop_stiffness: list[sp.Expr] | None = None) -> list[sp.Expr]:
    """Generalized cable-loop torques Q_k = -dV_ccl/dtheta_k, N m."""
    v = ccl_potential(theta, cable_stiffness, r1, yoke_ratio, loop_stiffness)
    return [-sp.diff(v, th) for th in theta]


def step(x: sp.Expr, x0: sp.Expr, h0: sp.Expr, x1: sp.Expr, h1: sp.Expr) -> sp.Expr:
    """MSC ADAMS STEP: h0 below x0, h1 above x1, cubic blend h0 + (h1-h0) s^2 (3 - 2 s) between."""
    s = (x - x0) / (x1 - x0)
    return sp.Piecewise(
        (h0, x <= x0),
        (h0 + (h1 - h0) * s**2 * (3 - 2 * s), x < x1),
        (h1, True),
    )


def _max(a: sp.Expr, b: sp.Expr) -> sp.Expr:
    """max(a, b) as written: SymPy's evaluation of Max compares its arguments under assumptions,
    which can decide nothing for these unconstrained symbols and took 45 % of a 15-panel derivation."""
    return sp.Max(a, b, evaluate=False)


def bistop(x: sp.Expr, x_dot: sp.Expr, x3: sp.Expr, x4: sp.Expr, k: sp.Expr, e: sp.Expr,
           cmax: sp.Expr, d: sp.Expr, intact: sp.Basic = sp.true) -> sp.Expr:
    """MSC ADAMS BISTOP torque, N m: zero on [x3, x4], stiff damped stops outside.

    Below x3: max(0, k (x3-x)^e - STEP(x, x3-d, cmax, x3, 0) x_dot) where ``intact`` holds (a
    failed pawl restores nothing: 0).
    Above x4: min(0, -k (x-x4)^e - STEP(x, x4, 0, x4+d, cmax) x_dot).
    """
    # the penetrations are positive on the branch that uses them; Max(., 0) keeps the real
    # power defined when generated code evaluates both branches of the Piecewise
    lower = _max(0, k * _max(x3 - x, 0) ** e - step(x, x3 - d, cmax, x3, 0) * x_dot)
    upper = sp.Min(0, -k * _max(x - x4, 0) ** e - step(x, x4, 0, x4 + d, cmax) * x_dot, evaluate=False)
    return sp.Piecewise((lower, sp.And(x < x3, intact)), (upper, x > x4), (0, True))


def latch_torque(theta: sp.Expr, theta_dot: sp.Expr, deployed: sp.Expr,
                 params: ParameterSet, k: int) -> sp.Expr:
    """Eqs. (4)-(5) with the pawl's discrete state (docs/model.md "Latch model", "Latch strength"):

        T_lock = (E + (1 - E) STEP(theta, x1, 0, x2, 1)) BISTOP_O(theta, theta_dot, x3, x4, k, e, cmax, d)

    with E = ``latch.engaged[k]`` (1 once the pawl has dropped in: the STEP factor held at 1) and
    BISTOP_O the BISTOP whose lower stop (the restoring torque below x3) is multiplied by
    1 - ``latch.overloaded[k]`` (a failed pawl restores nothing; the stop above x4 stays). Both
    flags are 0 or 1, set by the simulation core at located events; with both 0 this is the
    paper's law exactly. x1..x4 are the hinge's deployed angle plus the offsets of ``[latch]``.
    """
    x1, x2, x3, x4 = (deployed + params[f"latch.x{i}_offset"] for i in range(1, 5))
    engaged, overloaded = params[f"latch.engaged[{k}]"], params[f"latch.overloaded[{k}]"]
    # max(E, STEP) = E + (1 - E) STEP for E in {0, 1}, and exactly STEP for E = 0 (no rounding)
    factor = _max(engaged, step(theta, x1, 0, x2, 1))
    return factor * bistop(theta, theta_dot, x3, x4, params["latch.k"], params["latch.e"],
                           params["latch.cmax"], params["latch.d"], intact=overloaded < sp.Rational(1, 2))


def stowed_stop_torque(theta: sp.Expr, theta_dot: sp.Expr, stowed: sp.Expr,
                       params: ParameterSet) -> sp.Expr:
    """The stowed-side stop (the stack is solid), N m: the lower half of BISTOP at
    x0 = stowed + ``stowed_stop.offset``: max(0, k (x0 - theta)^e - STEP(theta, x0 - d, cmax, x0, 0)
    theta_dot) for theta < x0, else 0."""
    x0 = stowed + params["stowed_stop.offset"]
    k, e = params["stowed_stop.k"], params["stowed_stop.e"]
    cmax, d = params["stowed_stop.cmax"], params["stowed_stop.d"]
    push = _max(0, k * _max(x0 - theta, 0) ** e - step(theta, x0 - d, cmax, x0, 0) * theta_dot)
    return sp.Piecewise((push, theta < x0), (0, True))


# ----------------------------------------------------------------------------- friction
def smooth_norm(v: sp.Matrix, eps: sp.Expr) -> sp.Expr:
    """sqrt(|v|^2 + eps^2) - eps: a smooth |v| that is 0 at v = 0."""
    return sp.sqrt((v.T * v)[0, 0] + eps**2) - eps


def equivalent_radial_load(wrench: sp.Matrix, axis: sp.Matrix, params: ParameterSet) -> sp.Expr:
    """N_k = preload + |F_r| + (r_a/r_p) |F_a| + (2/l_p) |M_b|, N (docs/model.md), each |.| the
    smooth norm; the wrench split is :func:`split_wrench`."""
    eps = params["friction.norm_epsilon"]
    radial, f_axial, bending = split_wrench(wrench, axis)
    f_radial, m_bending = sp.Matrix(radial), sp.Matrix(bending)
    return (params["friction.preload"] + smooth_norm(f_radial, eps)
            + params["friction.thrust_radius"] / params["friction.pin_radius"]
            * smooth_norm(sp.Matrix([f_axial]), eps)
            + 2 / params["friction.bearing_span"] * smooth_norm(m_bending, eps))


def stribeck_curve(s: sp.Expr, params: ParameterSet) -> sp.Expr:
    """g(s) = mu_d + (mu_s - mu_d) exp(-(s/v_s)^2), the Stribeck friction coefficient level."""
    mu_s, mu_d = params["friction.mu_static"], params["friction.mu_dynamic"]
    return mu_d + (mu_s - mu_d) * sp.exp(-((s / params["friction.stribeck_velocity"]) ** 2))


def stribeck_coefficient(s: sp.Expr, params: ParameterSet) -> sp.Expr:
    """Memoryless Stribeck law: mu = g(s) tanh(s / v_t)."""
    return stribeck_curve(s, params) * sp.tanh(s / params["friction.tanh_velocity"])


def lugre_bristle_rate(s: sp.Expr, z: sp.Expr, params: ParameterSet) -> sp.Expr:
    """LuGre bristle dynamics z_dot = s - sigma0 |s| z / g(s), m/s."""
    return s - params["friction.sigma0"] * sp.Abs(s) * z / stribeck_curve(s, params)


def lugre_coefficient(s: sp.Expr, z: sp.Expr, params: ParameterSet) -> sp.Expr:
    """LuGre friction coefficient mu = sigma0 z + sigma1 z_dot."""
    return params["friction.sigma0"] * z + params["friction.sigma1"] * lugre_bristle_rate(s, z, params)


def friction_torque(theta_dot: sp.Expr, radial_load: sp.Expr, mu: sp.Expr,
                    params: ParameterSet, hinge: int) -> sp.Expr:
    """T_f = -f_k r_p N mu - viscous_k theta_dot, N m, about the hinge axis on the child of hinge k
    (f_k = ``friction.factor[k]``, 1 by default)."""
    return (params[f"friction.factor[{hinge}]"] * (-params["friction.pin_radius"] * radial_load * mu)
            - params[f"friction.viscous[{hinge}]"] * theta_dot)


def loop_stiffness_symbols(params: ParameterSet, n_hinges: int, wing: int = 0) -> list[sp.Expr]:
    """``ccl.loop_stiffness[j]`` of the n_hinges - 1 cable loops of wing ``wing`` (``n_hinges`` its
    hinges; negative: the rule). Loops are numbered wing by wing."""
    first = wing * (n_hinges - 1)
    return [params[f"ccl.loop_stiffness[{first + j}]"] for j in range(n_hinges - 1)]


def wing_slices(params: ParameterSet) -> list[slice]:
    """The hinges of each wing (hinges are numbered wing by wing)."""
    h = params.per_wing
    return [slice(w * h, (w + 1) * h) for w in range(params.spec.wings)]


def all_ccl_potential(theta: list[sp.Expr], params: ParameterSet) -> sp.Expr:
    """Every wing's cable-loop potential (the loops couple the hinges of one wing only), J."""
    k, r1, rho = params["ccl.cable_stiffness"], params["ccl.r1"], params["ccl.yoke_ratio"]
    return sum((ccl_potential(theta[w], k, r1, rho, loop_stiffness_symbols(params, params.per_wing, i))
                for i, w in enumerate(wing_slices(params))), sp.Integer(0))


def all_ccl_torques(theta: list[sp.Expr], params: ParameterSet) -> list[sp.Expr]:
    """Every hinge's cable-loop torque -dV_ccl/dtheta_k, wing by wing, N m."""
    out: list[sp.Expr] = []
    for i, w in enumerate(wing_slices(params)):
        out += ccl_torques(theta[w], params["ccl.cable_stiffness"], params["ccl.r1"], params["ccl.yoke_ratio"],
                           loop_stiffness_symbols(params, params.per_wing, i))
    return out


def stribeck_law_torque(k: int, theta_dot: sp.Expr, wrench: sp.Matrix, axis: sp.Matrix, z: Any,
                        params: ParameterSet) -> tuple[sp.Expr, None]:
    """The Stribeck law (modeling/friction_laws.py): T = -r_p N(W) mu(s) - viscous_k theta_dot,
    s = r_p theta_dot (docs/model.md)."""
    radial = equivalent_radial_load(wrench, axis, params)
    mu = stribeck_coefficient(params["friction.pin_radius"] * theta_dot, params)
    return friction_torque(theta_dot, radial, mu, params, k), None


def lugre_law_torque(k: int, theta_dot: sp.Expr, wrench: sp.Matrix, axis: sp.Matrix, z: sp.Expr,
                     params: ParameterSet) -> tuple[sp.Expr, sp.Expr]:
    """The LuGre law: T = -r_p N(W) mu(s, z) - viscous_k theta_dot and the bristle rate z_dot (m/s)."""
    s = params["friction.pin_radius"] * theta_dot
    radial = equivalent_radial_load(wrench, axis, params)
    return (friction_torque(theta_dot, radial, lugre_coefficient(s, z, params), params, k),
            lugre_bristle_rate(s, z, params))


def level_law_torque(k: int, theta_dot: sp.Expr, wrench: sp.Matrix, axis: sp.Matrix, z: Any,
                     params: ParameterSet) -> tuple[sp.Expr, None]:
    """The torque law: the hinge's friction torque levels, whatever the wrench."""
    return torque_law_friction(k, theta_dot, params), None


def torque_law_friction(hinge: int, theta_dot: sp.Expr, params: ParameterSet) -> sp.Expr:
    """The torque law (load-independent, as hinge tests specify friction), N m:
    T_f = -f_k (Td + (Ts - Td) exp(-(theta_dot/w_s)^2)) tanh(theta_dot/w_t) - viscous_k theta_dot,
    with Ts, Td the hinge's static and dynamic friction torques, w_s the Stribeck rate, w_t the
    tanh rate (rad/s) and f_k = ``friction.factor[k]`` (1 by default)."""
    ts, td = params[f"friction.static_torque[{hinge}]"], params[f"friction.dynamic_torque[{hinge}]"]
    level = td + (ts - td) * sp.exp(-((theta_dot / params["friction.stribeck_rate"]) ** 2))
    return (params[f"friction.factor[{hinge}]"] * (-level * sp.tanh(theta_dot / params["friction.tanh_rate"]))
            - params[f"friction.viscous[{hinge}]"] * theta_dot)
