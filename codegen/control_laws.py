"""Bus attitude controllers as CasADi SX functions: the fuzzy adaptive PD of docs/model.md and a plain PD.

Both are pure functions of (e, e_dot, p) so that they are exported to C with the model and can be
differentiated for tuning. e is the attitude error of the bus (small-angle rotation vector of the
bus relative to its initial attitude, bus axes, rad), e_dot = omega (bus axes, rad/s); the output
tau_c is the control torque on the bus (bus axes, N m).

The fuzzy part (per axis)
-------------------------
Inputs E = 3 (-e) / error_scale and R = 3 (-e_dot) / rate_scale, clipped to [-3, 3] (the rule
tables assume error = reference - measurement, docs/model.md). Seven triangular sets NB..PB peak at
-3..3 and reach zero at the neighbouring peaks; rule strength is the min of the two memberships;
each output set's activation is the max over the rules that name it (Mamdani, max aggregation of
min-clipped output triangles); the crisp value is the exact centroid of the aggregated
membership over the output universe [-3, 3], computed in closed form segment by segment (no
sampling grid). dKp = dkp_scale * centroid_p, dKd = dkd_scale * centroid_d, the effective gains
max(kp + dKp, 0) and max(kd + dKd, 0), and tau = -(kp_eff e + kd_eff e_dot), saturated at
+-torque_limit.

The rule tables are the standard fuzzy self-tuning PID tables of Liu Jinkun, "Advanced PID
Control and MATLAB Simulation" (Publishing House of Electronics Industry), section on fuzzy
self-tuning PID: rows E, columns R (both NB..PB).

``smooth=True`` gives the variant for gradient-based tuning (docs/model.md): product rule strength and
the centre-of-sets average sum(w_ij c_ij) / sum(w_ij) instead of min/max/centroid, the input
clip and the saturation replaced by smooth tanh-type limits, and the gain floor by a softplus.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

SETS = ("NB", "NM", "NS", "ZO", "PS", "PM", "PB")
_IDX = {name: i - 3 for i, name in enumerate(SETS)}  # peak position of each set on [-3, 3]


def _table(rows: str) -> tuple[tuple[int, ...], ...]:
    return tuple(tuple(_IDX[c] for c in row.split()) for row in rows.strip().splitlines())


#: Liu Jinkun's dKp table: rows E = NB..PB, columns R = NB..PB, entries the output set's peak.
DKP_RULES = _table("""
PB PB PM PM PS ZO ZO
PB PB PM PS PS ZO NS
PM PM PM PS ZO NS NS
PM PM PS ZO NS NM NM
PS PS ZO NS NS NM NM
PS ZO NS NM NM NM NB
ZO ZO NM NM NM NB NB
""")

#: Liu Jinkun's dKd table, same layout.
DKD_RULES = _table("""
PS NS NB NB NB NM PS
PS NS NB NM NM NS ZO
ZO NS NM NM NS NS ZO
ZO NS NS NS NS NS ZO
ZO ZO ZO ZO ZO ZO ZO
PB NS PS PS PS PS PB
PB PM PM PM PS PS PB
""")

#: Names of the controller's entries of p, in the order the builder reads them.
CONTROL_PARAMETERS = ("control.kp[0]", "control.kp[1]", "control.kp[2]", "control.kd[0]",
                      "control.kd[1]", "control.kd[2]", "control.torque_limit", "control.error_scale",
                      "control.rate_scale", "control.dkp_scale", "control.dkd_scale",
                      "control.pd_kp[0]", "control.pd_kp[1]", "control.pd_kp[2]",
                      "control.pd_kd[0]", "control.pd_kd[1]", "control.pd_kd[2]")


def membership(x: ca.SX, peak: float) -> ca.SX:
    """Triangle of unit half-width peaking at ``peak``: max(0, 1 - |x - peak|)."""
    return ca.fmax(0.0, 1.0 - ca.fabs(x - peak))


def _segment_integrals(a: ca.SX, b: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Area and first moment (about the segment's left end) of max(min(a, 1-s), min(b, s)), s in [0, 1].

    min(a, 1-s) is non-increasing and min(b, s) non-decreasing, so the max follows the first up to
    the crossing s* and the second after it: s* = a if a <= min(b, 1/2), 1 - b if b <= min(a, 1/2),
    else 1/2.
    """
    s_star = ca.if_else(ca.logic_and(a <= b, a <= 0.5), a,
                        ca.if_else(ca.logic_and(b <= a, b <= 0.5), 1.0 - b, 0.5))

    half, third = 0.5, 1.0 / 3.0  # multiplications: a division costs several times more in C

    def left(t: ca.SX) -> tuple[ca.SX, ca.SX]:  # integrals over [0, t] of min(a, 1-s) and s*min(a, 1-s)
        m = ca.fmin(t, 1.0 - a)
        t2, m2 = t * t, m * m
        area = a * m + (t - half * t2) - (m - half * m2)
        moment = half * a * m2 + (half * t2 - third * t2 * t) - (half * m2 - third * m2 * m)
        return area, moment

    def right(t: ca.SX) -> tuple[ca.SX, ca.SX]:  # integrals over [0, t] of min(b, s) and s*min(b, s)
        m = ca.fmin(t, b)
        m2 = m * m
        return half * m2 + b * (t - m), third * m2 * m + half * b * (t * t - m2)

    la, lm = left(s_star)
    ra1, rm1 = right(ca.SX(1.0))
    ra0, rm0 = right(s_star)
    return la + ra1 - ra0, lm + rm1 - rm0


def mamdani_centroid(strengths: Sequence[Sequence[ca.SX]], rules: tuple[tuple[int, ...], ...]) -> ca.SX:
    """Centroid of the max-aggregated, min-clipped output triangles over [-3, 3]."""
    activation: dict[int, ca.SX] = {}
    for i, row in enumerate(rules):
        for j, out in enumerate(row):
            w = strengths[i][j]
            activation[out] = w if out not in activation else ca.fmax(activation[out], w)
    act = [activation.get(c, ca.SX(0.0)) for c in range(-3, 4)]
    area = ca.SX(0.0)
    moment = ca.SX(0.0)
    for k in range(6):  # segment [c_k, c_k + 1], c_k = k - 3
        seg_area, seg_moment = _segment_integrals(act[k], act[k + 1])
        area += seg_area
        moment += seg_moment + (k - 3) * seg_area
    return moment / area


def centre_of_sets(strengths: Sequence[Sequence[ca.SX]], rules: tuple[tuple[int, ...], ...]) -> ca.SX:
    """sum(w_ij c_ij) / sum(w_ij), the smooth defuzzification."""
    num = ca.SX(0.0)
    den = ca.SX(0.0)
    for i, row in enumerate(rules):
        for j, out in enumerate(row):
            num += strengths[i][j] * out
            den += strengths[i][j]
    return num / den


def fuzzy_gain_changes(big_e: ca.SX, big_r: ca.SX, smooth: bool = False) -> tuple[ca.SX, ca.SX]:
    """(centroid_p, centroid_d) on [-3, 3] for universe inputs E, R already limited to [-3, 3]."""
    mu_e = [membership(big_e, c) for c in range(-3, 4)]
    mu_r = [membership(big_r, c) for c in range(-3, 4)]
    if smooth:
        w = [[mu_e[i] * mu_r[j] for j in range(7)] for i in range(7)]
        return centre_of_sets(w, DKP_RULES), centre_of_sets(w, DKD_RULES)
    w = [[ca.fmin(mu_e[i], mu_r[j]) for j in range(7)] for i in range(7)]
    return mamdani_centroid(w, DKP_RULES), mamdani_centroid(w, DKD_RULES)


def _limit(x: ca.SX, bound: ca.SX | float, smooth: bool) -> ca.SX:
    return bound * ca.tanh(x / bound) if smooth else ca.fmin(ca.fmax(x, -bound), bound)


def _control_values(p: ca.SX, names: Sequence[str]) -> dict[str, ca.SX]:
    missing = [n for n in CONTROL_PARAMETERS if n not in names]
    if missing:
        raise KeyError(f"parameter vector lacks controller entries {missing}")
    position = {n: i for i, n in enumerate(names)}
    return {n: p[position[n]] for n in CONTROL_PARAMETERS}


def build_controller(p: ca.SX, names: Sequence[str], smooth: bool = False,
                     name: str = "controller") -> ca.Function:
    """``controller(e, e_dot, p) -> tau_c``: the fuzzy adaptive PD law (3 axes)."""
    c = _control_values(p, names)
    e = ca.SX.sym("e", 3)
    e_dot = ca.SX.sym("e_dot", 3)
    taus = []
    for axis in range(3):
        big_e = _limit(-3.0 * e[axis] / c["control.error_scale"], 3.0, smooth)
        big_r = _limit(-3.0 * e_dot[axis] / c["control.rate_scale"], 3.0, smooth)
        dkp, dkd = fuzzy_gain_changes(big_e, big_r, smooth)
        kp = c[f"control.kp[{axis}]"] + c["control.dkp_scale"] * dkp
        kd = c[f"control.kd[{axis}]"] + c["control.dkd_scale"] * dkd
        if smooth:
            kp_eff = _softplus(kp, c[f"control.kp[{axis}]"])
            kd_eff = _softplus(kd, c[f"control.kd[{axis}]"])
        else:
            kp_eff, kd_eff = ca.fmax(kp, 0.0), ca.fmax(kd, 0.0)
        raw = -(kp_eff * e[axis] + kd_eff * e_dot[axis])
        taus.append(_limit(raw, c["control.torque_limit"], smooth))
    return ca.Function(name, [e, e_dot, p], [ca.vertcat(*taus)], ["e", "e_dot", "p"], ["tau_c"])


#: the smallest transition width of the smooth gain floor, N m/rad or N m s/rad: a base gain of 0
#: (a bound of the tuning) would otherwise give a width of 0 and 0/0 in the controller
SOFTPLUS_MIN_WIDTH = 1e-6


def _softplus(x: ca.SX, scale: ca.SX) -> ca.SX:
    """A smooth max(x, 0) with transition width 1e-2 * scale (scale: the base gain), at least
    SOFTPLUS_MIN_WIDTH; written as max(x, 0) + w log1p(exp(-|x|/w)), which neither overflows for
    large x nor divides by zero, so its value and gradient are finite for every gain."""
    width = ca.fmax(1e-2 * scale, SOFTPLUS_MIN_WIDTH)
    return ca.fmax(x, 0.0) + width * ca.log1p(ca.exp(-ca.fabs(x) / width))


def build_pd_controller(p: ca.SX, names: Sequence[str], name: str = "pd_controller") -> ca.Function:
    """``pd_controller(e, e_dot, p) -> tau_c``: tau = sat(-(pd_kp e + pd_kd e_dot)) with the plain PD
    law's own gains (``control.pd_kp``, ``control.pd_kd``; the fuzzy law's base gains are others)."""
    c = _control_values(p, names)
    e = ca.SX.sym("e", 3)
    e_dot = ca.SX.sym("e_dot", 3)
    kp = ca.vertcat(*(c[f"control.pd_kp[{i}]"] for i in range(3)))
    kd = ca.vertcat(*(c[f"control.pd_kd[{i}]"] for i in range(3)))
    raw = -(kp * e + kd * e_dot)
    return ca.Function(name, [e, e_dot, p], [_limit(raw, c["control.torque_limit"], False)],
                       ["e", "e_dot", "p"], ["tau_c"])


def build_attitude_error() -> ca.Function:
    """``attitude_error(quat, quat_ref) -> e``: rotation vector (bus axes, rad) of the bus relative to
    the reference attitude, e = 2 atan2(|v|, w) v/|v| of q_rel = conj(quat_ref) (x) quat, taken with
    w >= 0 (shortest rotation). Both quaternions (w, x, y, z) rotate bus components into N."""
    q = ca.SX.sym("quat", 4)
    q0 = ca.SX.sym("quat_ref", 4)
    w0, v0 = q0[0], q0[1:4]
    w1, v1 = q[0], q[1:4]
    w = w0 * w1 + ca.dot(v0, v1)
    v = w0 * v1 - w1 * v0 - ca.cross(v0, v1)
    sgn = ca.if_else(w < 0, -1.0, 1.0)
    w, v = sgn * w, sgn * v
    norm_v = ca.sqrt(ca.dot(v, v) + 1e-300)
    # 2 atan2(|v|, w)/|v| -> 2/w as |v| -> 0; the series keeps it smooth and exact near zero
    factor = ca.if_else(norm_v < 1e-8, 2.0 / w, 2.0 * ca.atan2(norm_v, w) / norm_v)
    return ca.Function("attitude_error", [q, q0], [factor * v], ["quat", "quat_ref"], ["e"])
