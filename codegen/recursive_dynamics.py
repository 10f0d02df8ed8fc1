"""O(n) forward dynamics of the chain: the articulated-body algorithm in the SX graph, with the
hinge-friction loop closed inside it.

Why
---
The Kane model (:mod:`modeling.kane`) writes M(theta) u_dot = f with dense partial-velocity
Jacobians, and the hinge wrenches as W = A u_dot + b with a dense 6 n_h x n_u matrix: the
expressions, the mass-matrix factorisation and the generated C grow with the square (and cube) of
the hinge count. The same equations solved by the articulated-body recursion (Featherstone's ABA)
cost O(n): two sweeps along the chain. The Kane model stays the reference the tests compare to.

Frames and conventions (docs/model.md)
--------------------------------------
Spatial vectors are pairs (linear, angular) of 3-vectors. Body 0 (the bus) has its frame at its
CoM in bus axes; body k >= 1 (child of hinge k-1) has its frame at the hinge point H in its own
axes, so that the force its parent transmits through the hinge, W = [F; M] at H in child axes, is
the docs' hinge wrench. Motion of a frame is (velocity of its origin, angular velocity) and its
classical acceleration (inertial acceleration of the origin, angular acceleration), in its axes.
Hinge j: child axes = R_j^T parent axes with R_j = Rot(a_j, theta_j - deployed_j) (R_parent_child),
H_j at h_j from the parent's origin (parent axes). The motion subspace of the hinge is S = (0, a_j).

Spatial inertia of a body about its origin, blocks [A B; B^T C] (force = A a_lin + B a_ang,
moment = B^T a_lin + C a_ang): A = m 1, B = -m [c]x, C = I_c + m (|c|^2 1 - c c^T), c the CoM from
the origin. The articulated inertias keep this symmetric block form.

The friction loop
-----------------
All of the recursion is linear in the hinge torques: with the rigid-body solution (friction
torques T_f = 0) u_dot0, W0, the motion for friction torques T is u_dot0 + du(T), W0 + dW(T),
where (du, dW) = L(T) is the same recursion with the velocity terms, the applied torques and the
control torque set to zero; the articulated inertias are computed once. The loop
F(T) = T - law(W0 + L(T)) = 0 starts from T_0 = law(W0) and takes Newton steps. The Newton
matrix I - G L (G = d law / d W, block diagonal) is never formed: a Newton step is itself an
articulated-body recursion in which hinge j's joint equation S^T W_j = T_j becomes
(S - G_j^T)^T dW_j = -r_j (:class:`NewtonSweep`), so every step costs O(n) and no n_h x n_h
matrix or dense mass-matrix factorisation appears. Measured contraction of plain fixed-point
substitution: 4e-3 (Stribeck) and up to 0.1 (LuGre transients, where sigma1 z_dot makes mu ~ 1).
Away from the bristles' steady state (an integrator's trial states, where z is several times
mu_static / sigma0) the LuGre loop is far stronger and T_0 far from T: a chord step (the Newton
matrix kept from T_0) then converges slowly, so every step takes the matrix at its own W
(``NEWTON_STEPS`` of them; measured in ``NEWTON_STEPS``' comment), and ``friction_residual``
reports what is left per call.
For a law whose coefficient cannot exceed mu_static (Stribeck) the contraction is small enough
that plain substitution (:func:`fixed_point_friction_loop`, ``FIXED_POINT_PASSES`` passes of L,
no Newton matrix) reaches the same accuracy with 10 % fewer instructions; the law registry says
which loop a law takes (``FrictionLaw.friction_loop``). Small arrays (up to
``RESPONSE_MATRIX_MAX_HINGES`` hinges) take neither: their loop is exact Newton on the explicit
n_h x n_h system (:func:`response_matrix_friction_loop`), which is O(n^2) but, with its n_h
independent passes, faster there than the chain of dependent passes of the O(n) loops.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from solardeploy.codegen.sympy_to_casadi import SxTranslator
from solardeploy.modeling.topology import Topology

#: Newton steps of the O(n) loop (laws with friction_loop = "newton", past
#: RESPONSE_MATRIX_MAX_HINGES) after T_0 = law(W0), each with the Newton matrix at its own W.
#: Measured at 5 panels, LuGre, 300 random states with hinge rates N(0, 1 rad/s) and bristle
#: deflections N(0, s): the share below 1e-10 relative for s = 1e-6 / 2e-6 / 5e-6 / 1e-5 m
#: (mu_static / sigma0 = 1.5e-6 m) is 300 / 300 / 297 / 251 of 300 with 4 full steps, against
#: 258 / 207 / 64 / 18 for the 3 chord steps taken before (the matrix kept from T_0), 293 / 264 /
#: 153 / 47 for 4 and 299 / 287 / 213 / 90 for 5; 3 full steps reach 300 / 297 / 280 / 196. The
#: rest have no fixed point Newton reaches (20 steps find no more). 4 full steps cost 1.83 times
#: the 3 chord steps' SX instructions (30046 against 16442), LuGre past 5 hinges only
NEWTON_STEPS = 4
#: passes of L after T_0 = law(W0) in the fixed-point loop (laws with friction_loop = "fixed_point"):
#: the error falls by the contraction c per pass, about c^(passes + 1) relative; measured against
#: the Kane form at 1, 3 and 5 panels: 4 passes reach 3e-11 (1.6e-10 with mu five times the
#: reference's), 5 passes 2e-13 (2e-12 with mu x 5); each pass costs about a tenth of the whole
#: forward_dynamics, a Newton matrix (NewtonSweep) about a fifth
FIXED_POINT_PASSES = 5
#: up to this many hinges the friction loop is closed on the explicit n_h x n_h system instead
#: (:func:`response_matrix_friction_loop`): n_h independent torque-only passes give the response
#: of every wrench to every hinge torque, and the Newton steps are then small dense algebra with a
#: short dependency chain. Measured at -O3 (one harness, both laws): 0.77 vs 1.31 us at 2 hinges,
#: 1.77 vs 2.34 us at 4, 3.36 vs 3.14 us at 6, where the O(n) loops win and the O(n^2) matrix
#: grows past them
RESPONSE_MATRIX_MAX_HINGES = 5
#: Newton steps on the explicit system after T_0 = law(W0), by the law's loop class
#: (``FrictionLaw.friction_loop``): 2 reach 1e-12 relative at random, near-stick and latch-impact
#: states for both laws (1, 3 and 5 panels), and stay the Stribeck law's (its numbers unchanged).
#: LuGre takes 4: at an integrator's trial state (CVode's, of the FMU in Model Exchange, t = 11.16 s
#: of the default deployment, z = -1.6e-5 m) 2 steps leave 6.4e-5, 3 leave 8.6e-10 and 4 1.2e-16;
#: of 300 random states at 3 panels with bristle deflections N(0, s), s = 2e-6 / 5e-6 / 1e-5 m,
#: 239 / 127 / 49 reach 1e-10 with 2 steps, 299 / 277 / 215 with 3, 300 / 294 / 261 with 4 and
#: 300 / 295 / 267 with 6 or 20 (the rest have no fixed point Newton reaches)
RESPONSE_NEWTON_STEPS: dict[str, int] = {"fixed_point": 2, "newton": 4}

Vec = ca.SX  # 3 x 1
Mat = ca.SX  # 3 x 3


def _skew(v: Vec) -> Mat:
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]),
                      ca.horzcat(-v[1], v[0], 0))


def _symmetric(entries: dict[tuple[int, int], ca.SX]) -> Mat:
    """A symmetric 3 x 3 from its upper triangle, each entry one node."""
    out = ca.SX(3, 3)
    for (i, j), v in entries.items():
        out[i, j] = v
        out[j, i] = v
    return out


def _rotate_symmetric(r: Mat, s: Mat) -> Mat:
    """R S R^T for symmetric S, computing the upper triangle only."""
    rs = ca.mtimes(r, s)
    return _symmetric({(i, j): ca.dot(rs[i, :].T, r[j, :].T) for i in range(3) for j in range(i, 3)})


@dataclass
class SpatialInertia:
    """Symmetric 6 x 6 spatial inertia [A B; B^T C] about a frame origin (kg, kg m, kg m^2)."""

    a: Mat
    b: Mat
    c: Mat

    def apply(self, lin: Vec, ang: Vec) -> tuple[Vec, Vec]:
        """The spatial force of the motion (lin, ang): (A lin + B ang, B^T lin + C ang)."""
        return (ca.mtimes(self.a, lin) + ca.mtimes(self.b, ang),
                ca.mtimes(self.b.T, lin) + ca.mtimes(self.c, ang))

    def __add__(self, other: SpatialInertia) -> SpatialInertia:
        return SpatialInertia(self.a + other.a, self.b + other.b, self.c + other.c)

    def minus_outer(self, u_lin: Vec, u_ang: Vec, inv_d: ca.SX) -> SpatialInertia:
        """I - U U^T / D, U = (u_lin, u_ang)."""
        sl, sa = u_lin * inv_d, u_ang * inv_d
        a = _symmetric({(i, j): self.a[i, j] - u_lin[i] * sl[j] for i in range(3) for j in range(i, 3)})
        c = _symmetric({(i, j): self.c[i, j] - u_ang[i] * sa[j] for i in range(3) for j in range(i, 3)})
        return SpatialInertia(a, self.b - ca.mtimes(u_lin, sa.T), c)

    def to_parent(self, r: Mat, h: Vec) -> SpatialInertia:
        """X^T I X: the inertia about the child origin H in child axes, seen at the parent
        origin in parent axes (R = R_parent_child, h = H from the parent origin, parent axes)."""
        a = _rotate_symmetric(r, self.a)
        b = ca.mtimes(ca.mtimes(r, self.b), r.T)
        c = _rotate_symmetric(r, self.c)
        sk = _skew(h)
        sb = ca.mtimes(sk, b)  # S B'
        sa = ca.mtimes(sk, a)  # S A'
        sas = ca.mtimes(sa, sk)  # S A' S
        c_o = _symmetric({(i, j): c[i, j] + sb[i, j] + sb[j, i] - sas[i, j]
                          for i in range(3) for j in range(i, 3)})
        return SpatialInertia(a, b + sa.T, c_o)  # B' - A' S = B' + (S A')^T

    def matrix(self) -> ca.SX:
        return ca.vertcat(ca.horzcat(self.a, self.b), ca.horzcat(self.b.T, self.c))


@dataclass
class GeneralInertia:
    """A general 6 x 6 map from motion to force, blocks [A B; C D] (the articulated inertias of
    the Newton step of the friction loop lose their symmetry)."""

    a: Mat
    b: Mat
    c: Mat
    d: Mat

    @staticmethod
    def of(sym: SpatialInertia) -> GeneralInertia:
        return GeneralInertia(sym.a, sym.b, sym.b.T, sym.c)

    def apply(self, lin: Vec, ang: Vec) -> tuple[Vec, Vec]:
        return (ca.mtimes(self.a, lin) + ca.mtimes(self.b, ang),
                ca.mtimes(self.c, lin) + ca.mtimes(self.d, ang))

    def apply_transposed(self, lin: Vec, ang: Vec) -> tuple[Vec, Vec]:
        return (ca.mtimes(self.a.T, lin) + ca.mtimes(self.c.T, ang),
                ca.mtimes(self.b.T, lin) + ca.mtimes(self.d.T, ang))

    def __add__(self, other: GeneralInertia) -> GeneralInertia:
        return GeneralInertia(self.a + other.a, self.b + other.b, self.c + other.c, self.d + other.d)

    def minus_outer(self, u: tuple[Vec, Vec], w: tuple[Vec, Vec], inv_d: ca.SX) -> GeneralInertia:
        """I - U W^T / D."""
        wl, wa = w[0].T * inv_d, w[1].T * inv_d
        return GeneralInertia(self.a - ca.mtimes(u[0], wl), self.b - ca.mtimes(u[0], wa),
                              self.c - ca.mtimes(u[1], wl), self.d - ca.mtimes(u[1], wa))

    def to_parent(self, r: Mat, h: Vec) -> GeneralInertia:
        """X^T I X (as :meth:`SpatialInertia.to_parent`, without symmetry)."""
        a, b = ca.mtimes(ca.mtimes(r, self.a), r.T), ca.mtimes(ca.mtimes(r, self.b), r.T)
        c, d = ca.mtimes(ca.mtimes(r, self.c), r.T), ca.mtimes(ca.mtimes(r, self.d), r.T)
        sk = _skew(h)
        b_o = b - ca.mtimes(a, sk)
        return GeneralInertia(a, b_o, ca.mtimes(sk, a) + c, ca.mtimes(sk, b_o) + d - ca.mtimes(c, sk))

    def matrix(self) -> ca.SX:
        return ca.vertcat(ca.horzcat(self.a, self.b), ca.horzcat(self.c, self.d))


def force_to_parent(r: Mat, h: Vec, f_lin: Vec, f_ang: Vec) -> tuple[Vec, Vec]:
    """X^T f: a force (at H, child axes) at the parent origin in parent axes."""
    fl = ca.mtimes(r, f_lin)
    return fl, ca.mtimes(r, f_ang) + ca.cross(h, fl)


def motion_to_child(r: Mat, h: Vec, lin: Vec, ang: Vec) -> tuple[Vec, Vec]:
    """X m: an acceleration of the parent frame as the (rigidly attached) motion at H, child axes."""
    rt = r.T
    return ca.mtimes(rt, lin - ca.cross(h, ang)), ca.mtimes(rt, ang)


def factor_spd(a: ca.SX) -> tuple[list[list[ca.SX]], list[ca.SX]]:
    """Unrolled Cholesky a = L L^T of a small SPD matrix: (L, 1 / diag(L))."""
    n = a.shape[0]
    low: list[list[ca.SX]] = [[ca.SX(0.0)] * n for _ in range(n)]
    inv_diag: list[ca.SX] = []
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s = s - low[j][k] * low[j][k]
        low[j][j] = ca.sqrt(s)
        inv = 1 / low[j][j]
        inv_diag.append(inv)
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s = s - low[i][k] * low[j][k]
            low[i][j] = s * inv
    return low, inv_diag


def _forward_substitution(low: list[list[ca.SX]], b: ca.SX, inv_diag: list[ca.SX] | None) -> list[ca.SX]:
    """y of L y = b, unrolled (``inv_diag`` None: unit diagonal)."""
    y: list[ca.SX] = []
    for i in range(b.shape[0]):
        s = b[i]
        for k in range(i):
            s = s - low[i][k] * y[k]
        y.append(s if inv_diag is None else s * inv_diag[i])
    return y


def _back_substitution(upper: Callable[[int, int], ca.SX], y: list[ca.SX], inv_diag: list[ca.SX]) -> ca.SX:
    """x of U x = y, unrolled, with U's entry (i, k) from ``upper`` and 1 / diag(U)."""
    n = len(inv_diag)
    sol: list[ca.SX] = [ca.SX(0.0)] * n
    for i in reversed(range(n)):
        s = y[i]
        for k in range(i + 1, n):
            s = s - upper(i, k) * sol[k]
        sol[i] = s * inv_diag[i]
    return ca.vertcat(*sol)


def solve_factored(low: list[list[ca.SX]], inv_diag: list[ca.SX], b: ca.SX) -> ca.SX:
    """x of L L^T x = b for the factors of :func:`factor_spd`."""
    return _back_substitution(lambda i, k: low[k][i], _forward_substitution(low, b, inv_diag), inv_diag)


def _factor_lu(a: ca.SX) -> tuple[list[list[ca.SX]], list[list[ca.SX]], list[ca.SX]]:
    """Unrolled LU (no pivoting) of a small matrix close to an SPD one: (L, U, 1 / diag(U))."""
    n = a.shape[0]
    m = [[a[i, j] for j in range(n)] for i in range(n)]
    low = [[ca.SX(0.0)] * n for _ in range(n)]
    inv_diag: list[ca.SX] = []
    for k in range(n):
        inv = 1 / m[k][k]
        inv_diag.append(inv)
        for i in range(k + 1, n):
            low[i][k] = m[i][k] * inv
            for j in range(k + 1, n):
                m[i][j] = m[i][j] - low[i][k] * m[k][j]
    return low, m, inv_diag


def _solve_lu(low: list[list[ca.SX]], up: list[list[ca.SX]], inv_diag: list[ca.SX], b: ca.SX) -> ca.SX:
    """x of L U x = b for the factors of :func:`_factor_lu` (L with unit diagonal)."""
    return _back_substitution(lambda i, k: up[i][k], _forward_substitution(low, b, None), inv_diag)


def joint_frames(topo: Topology, tr: SxTranslator, theta: ca.SX) -> tuple[list[Vec], list[Mat], list[Vec]]:
    """Per joint j (tree order; the hinges, and the flexible rotations of flexible panels): the axis
    a_j, R_j = Rot(a_j, q_j - deployed_j) (R_parent_child) and the arm h_j (the joint point from the
    parent's frame origin, parent axes); ``theta`` holds the joint coordinates [theta; flex]."""
    joints = topo.joints
    axis = [tr.matrix(h.axis) for h in joints]
    rot, arm = [], []
    for j, hinge in enumerate(joints):
        a = axis[j]
        phi = theta[hinge.index] - tr(hinge.deployed)
        cp, sp_ = ca.cos(phi), ca.sin(phi)
        rot.append(cp * ca.SX.eye(3) + sp_ * _skew(a) + (1 - cp) * ca.mtimes(a, a.T))
        point = tr.matrix(hinge.point_in_parent)
        # the parent's frame origin: the bus CoM, or the parent's own joint point (parent body p is
        # the child of joint p - 1)
        arm.append(point if hinge.parent == 0 else tr.matrix(joints[hinge.parent - 1].com_in_child) + point)
    return axis, rot, arm


def parent_bodies(topo: Topology) -> list[int]:
    """The parent body of each joint (joint j's child is body j + 1): j in a chain, the bus (0) at
    every wing root of a tree. Joints are ordered parents first."""
    parents = [h.parent for h in topo.joints]
    if any(h.child != j + 1 or not 0 <= h.parent <= j for j, h in enumerate(topo.joints)):
        raise AssertionError("joint j must join an earlier body (its parent) to body j + 1")
    return parents


def body_inertias(topo: Topology, tr: SxTranslator, with_air: bool = True) -> list[SpatialInertia]:
    """Each body's spatial inertia about its frame origin (bus: CoM; others: their hinge point); on
    the rig (a clamped bus) with its support's moving mass, a particle at the support point, and
    (``with_air``) the air's added mass (modeling/rig.py)."""
    out = []
    for k, body in enumerate(topo.bodies):
        m = tr(body.mass)
        i_c = tr.matrix(body.inertia)
        c = ca.SX.zeros(3, 1) if k == 0 else tr.matrix(topo.joints[k - 1].com_in_child)
        inertia = _point_inertia(m, c, i_c)
        if body.support is not None and topo.gravity is not None:
            inertia = inertia + _point_inertia(tr(body.support.mass), c + tr.matrix(body.support.offset),
                                               ca.SX.zeros(3, 3))
        added = _added_mass_at_origin(topo, tr, k) if with_air else None
        if added is not None:
            inertia = inertia + added
        out.append(inertia)
    return out


def _added_mass_at_origin(topo: Topology, tr: SxTranslator, k: int) -> SpatialInertia | None:
    """Body k's added mass (modeling/rig.py, about its CoM) about its frame origin: X^T A X with
    [v_C; omega] = X [v_O; omega], X = [[I, -[c]x], [0, I]]."""
    from solardeploy.modeling.rig import added_mass

    added = added_mass(topo.bodies[k], topo.air) if k else None
    if added is None:
        return None
    a = tr.matrix(added)
    x = ca.SX.eye(6)
    x[:3, 3:] = -_skew(tr.matrix(topo.joints[k - 1].com_in_child))
    a_o = ca.mtimes(ca.mtimes(x.T, a), x)
    return SpatialInertia(a_o[:3, :3], a_o[:3, 3:], a_o[3:, 3:])


def _added_mass_bias(inertia: SpatialInertia, v: Vec, w: Vec) -> tuple[Vec, Vec]:
    """Kirchhoff's velocity terms of an added mass about a point of velocity ``v`` (modeling/rig.py
    added_mass_bias, in the recursion's classical form)."""
    p_v, p_w = inertia.apply(v, w)
    spin = ca.cross(w, v)
    return (ca.cross(w, p_v) - ca.mtimes(inertia.a, spin),
            ca.cross(w, p_w) + ca.cross(v, p_v) - ca.mtimes(inertia.b.T, spin))


def _point_inertia(m: ca.SX, c: Vec, i_c: Mat) -> SpatialInertia:
    """The spatial inertia about an origin of mass ``m`` with its CoM at ``c`` and central inertia
    ``i_c`` (the parallel-axis theorem)."""
    cc = ca.dot(c, c)
    i_o = _symmetric({(i, jj): i_c[i, jj] + m * ((cc if i == jj else 0) - c[i] * c[jj])
                      for i in range(3) for jj in range(i, 3)})
    return SpatialInertia(m * ca.SX.eye(3), -m * _skew(c), i_o)


def rig_loads(topo: Topology, tr: SxTranslator, rot: list[Mat], arm: list[Vec], parents: list[int],
              omegas: list[Vec]) -> tuple[list[tuple[Vec, Vec] | None], ca.SX]:
    """On the rig (a clamped bus), each body's load from gravity and its support about its frame
    origin, body axes (modeling/rig.py, the one formula: translated, not rewritten), and the
    supports' friction power [W]; (None per body, 0) without a rig."""
    n_b = len(topo.bodies)
    if topo.gravity is None:
        return [None] * n_b, ca.SX(0)
    import sympy as sp

    from solardeploy.modeling.rig import body_load

    to_bus = [ca.SX.eye(3)]
    origin_velocity = [ca.SX.zeros(3, 1)]  # each body's frame origin, its axes; the bus is clamped
    for j in range(n_b - 1):
        p = parents[j]
        to_bus.append(ca.mtimes(to_bus[p], rot[j]))
        origin_velocity.append(ca.mtimes(rot[j].T, origin_velocity[p] + ca.cross(omegas[p], arm[j])))
    loads: list[tuple[Vec, Vec] | None] = [None] * n_b
    power = ca.SX(0)
    for k in range(1, n_b):  # the air's added mass: Kirchhoff's terms, with the origin's velocity
        added = _added_mass_at_origin(topo, tr, k)
        if added is not None:
            bias = _added_mass_bias(added, origin_velocity[k], omegas[k])
            loads[k] = (-bias[0], -bias[1])  # a load of minus the bias: subtracted from the bias below
    r_sym = sp.Matrix(3, 3, lambda i, jj: sp.Symbol(f"rig_R{i}{jj}", real=True))
    v_sym = sp.Matrix([sp.Symbol(f"rig_v{i}", real=True) for i in range(3)])
    w_sym = sp.Matrix([sp.Symbol(f"rig_w{i}", real=True) for i in range(3)])
    for k in range(1, n_b):
        body = topo.bodies[k]
        c = tr.matrix(topo.joints[k - 1].com_in_child)
        v_com = origin_velocity[k] + ca.cross(omegas[k], c)
        load = body_load(body, topo.gravity, topo.support_velocity, r_sym, v_sym, w_sym, topo.air)
        state = {**{r_sym[i, jj]: to_bus[k][i, jj] for i in range(3) for jj in range(3)},
                 **{v_sym[i]: v_com[i] for i in range(3)}, **{w_sym[i]: omegas[k][i] for i in range(3)}}
        local = SxTranslator({**tr.env, **state})
        at_com, at_point = local.matrix(load.at_com), local.matrix(load.at_point)
        point = c if body.support is None else c + tr.matrix(body.support.offset)
        force, moment = at_com + at_point, ca.cross(c, at_com) + ca.cross(point, at_point)
        for r, f in load.air:  # the air's drag at its quadrature points
            f_air = local.matrix(f)
            force, moment = force + f_air, moment + ca.cross(c + local.matrix(r), f_air)
        if loads[k] is not None:
            force, moment = force + loads[k][0], moment + loads[k][1]
        loads[k] = (force, moment)
        power = power + local(load.power)
    return loads, power


def composite_mass_matrix(topo: Topology, tr: SxTranslator, theta: ca.SX) -> ca.SX:
    """M(theta) of T = 0.5 u^T M u by the composite-rigid-body algorithm: O(n) composite
    inertias, then one inward force sweep per joint (the n_u^2 entries themselves); ``theta``:
    the joint coordinates, rows and columns in their order after the bus's six."""
    n_j = topo.n_joints
    parents = parent_bodies(topo)
    coord = [h.index for h in topo.joints]
    axis, rot, arm = joint_frames(topo, tr, theta)
    composite = body_inertias(topo, tr)
    for j in reversed(range(n_j)):
        composite[parents[j]] = composite[parents[j]] + composite[j + 1].to_parent(rot[j], arm[j])
    n_u = 6 + n_j
    mass = ca.SX(n_u, n_u)
    mass[:6, :6] = composite[0].matrix()
    for j in range(n_j):
        cj = 6 + coord[j]
        f_lin, f_ang = composite[j + 1].apply(ca.SX.zeros(3, 1), axis[j])
        mass[cj, cj] = ca.dot(axis[j], f_ang)
        below = j  # the force moves inward joint by joint; off its path the entries are zero
        while parents[below] != 0:
            i = parents[below] - 1
            f_lin, f_ang = force_to_parent(rot[below], arm[below], f_lin, f_ang)
            mass[6 + coord[i], cj] = mass[cj, 6 + coord[i]] = ca.dot(axis[i], f_ang)
            below = i
        f_lin, f_ang = force_to_parent(rot[below], arm[below], f_lin, f_ang)
        column = ca.vertcat(f_lin, f_ang)
        mass[:6, cj] = column
        mass[cj, :6] = column.T
    return mass


@dataclass
class RecursionResult:
    """Accelerations and hinge wrenches of one articulated-body solve."""

    u_dot: ca.SX  #: n_u: classical acceleration of the bus CoM and omega_dot (bus axes), theta_ddot
    wrench: ca.SX  #: 6 n_h: W_j = [F; M] at H_j, child axes, stacked


class ArticulatedChain:
    """The articulated-body recursion of the chain at one state (all SX).

    ``theta``, ``theta_dot``: the joint coordinates and rates (n_j: the hinges, then the flexible
    rotations of flexible panels); ``v``, ``omega`` (3): the bus. The topology's parameter
    expressions are translated with ``tr``. Building it computes the kinematics, the velocity
    terms and the articulated inertias once; :meth:`solve` then runs the torque-dependent sweeps.
    Internally every list is by joint in tree order (joint j's child is body j + 1); the torques in
    and the accelerations out are by coordinate, the wrenches out those of the n_h hinges.
    ``fixed_base``: the bus is clamped to the inertial frame (give v = omega = 0); its acceleration
    is then zero instead of the root solve, and the bus rows of u_dot are zeros.
    """

    def __init__(self, topo: Topology, tr: SxTranslator, theta: ca.SX, theta_dot: ca.SX,
                 v: ca.SX, omega: ca.SX, fixed_base: bool = False) -> None:
        n_j = topo.n_joints
        self.n_h = topo.n_hinges  #: the hinges: the friction loop's torques and wrenches
        self.n_j = n_j
        self.coord = [h.index for h in topo.joints]  #: each joint's coordinate
        #: the tree position of each hinge, by hinge index
        self.hinge_joint = [j for j, h in enumerate(topo.joints) if h.kind == "hinge"]
        self.fixed_base = fixed_base
        self.parents = parents = parent_bodies(topo)
        self.axis, rot, arm = joint_frames(topo, tr, theta)
        self.rot, self.arm = rot, arm
        # angular velocities and the velocity-product accelerations and forces, body by body
        # outward (classical accelerations need no linear velocities beyond the bus's, see bus_rates)
        omegas = [omega]
        bias_acc: list[tuple[Vec, Vec]] = []  # c_j of joint j's child
        for j in range(n_j):
            r, h, a = rot[j], arm[j], self.axis[j]
            w_p = omegas[parents[j]]
            w_p_child = ca.mtimes(r.T, w_p)
            spin = a * theta_dot[self.coord[j]]
            omegas.append(w_p_child + spin)
            bias_acc.append((ca.mtimes(r.T, ca.cross(w_p, ca.cross(w_p, h))), ca.cross(w_p_child, spin)))
        self.bias_acc = bias_acc
        inertia = body_inertias(topo, tr)
        # (m w x (w x c), w x I_o w): B w = -m [c]x w = m w x c, so the force is w x (B w); the
        # rigid bodies' (an added mass's velocity terms are Kirchhoff's, with the rig's loads below)
        rigid = body_inertias(topo, tr, with_air=False) if topo.air is not None else inertia
        bias_force = [(ca.cross(w, ca.mtimes(body.b, w)), ca.cross(w, ca.mtimes(body.c, w)))
                      for w, body in zip(omegas, rigid, strict=True)]
        # the rig (a clamped bus): gravity and the supports act as external forces, less in the bias
        external, self.rig_power = rig_loads(topo, tr, rot, arm, parents, omegas)
        for k, load in enumerate(external):
            if load is not None:
                bias_force[k] = (bias_force[k][0] - load[0], bias_force[k][1] - load[1])
        self.bias_force = bias_force
        self.body_inertia = inertia
        # articulated inertias, tip to root
        art: list[SpatialInertia] = list(inertia)
        self.u_vec: list[tuple[Vec, Vec]] = [(ca.SX(), ca.SX())] * n_j
        self.inv_d: list[ca.SX] = [ca.SX()] * n_j
        self.projected: list[SpatialInertia] = [inertia[0]] * n_j
        for j in reversed(range(n_j)):
            k = j + 1
            a = self.axis[j]
            u_lin, u_ang = ca.mtimes(art[k].b, a), ca.mtimes(art[k].c, a)
            inv_d = 1 / ca.dot(a, u_ang)
            self.u_vec[j], self.inv_d[j] = (u_lin, u_ang), inv_d
            self.projected[j] = art[k].minus_outer(u_lin, u_ang, inv_d)
            art[parents[j]] = art[parents[j]] + self.projected[j].to_parent(rot[j], arm[j])
        self.articulated = art
        self.root_factor = None if fixed_base else factor_spd(art[0].matrix())

    def by_coordinate(self, per_joint: list[ca.SX]) -> list[ca.SX]:
        """A per-joint list (tree order) in coordinate order."""
        out: list[ca.SX] = [ca.SX()] * self.n_j
        for j, value in enumerate(per_joint):
            out[self.coord[j]] = value
        return out

    def hinge_wrenches(self, per_joint: list[ca.SX]) -> list[ca.SX]:
        """The hinges' entries, by hinge index, of a per-joint list of (F, M) pairs flattened."""
        return [part for j in self.hinge_joint for part in per_joint[2 * j: 2 * j + 2]]

    def respond(self, hinge_torque: ca.SX) -> RecursionResult:
        """L(T): the torque-only pass (:meth:`solve` without velocity terms or root force) for the
        n_h hinge torques T (the flexible rotations' torques zero)."""
        if self.n_j > self.n_h:
            hinge_torque = ca.vertcat(hinge_torque, ca.SX.zeros(self.n_j - self.n_h, 1))
        return self.solve(hinge_torque, None, with_velocity_terms=False)

    def solve(self, hinge_torque: ca.SX, root_force: tuple[Vec, Vec] | None,
              with_velocity_terms: bool) -> RecursionResult:
        """u_dot and the hinge wrenches for applied joint torques ``hinge_torque`` (n_j by coordinate,
        N m, on the child about a_j) and an external force on the bus (at its CoM, bus axes).

        ``with_velocity_terms=False`` drops every velocity-product term: the response L(T) of
        the friction loop (then ``root_force`` is None)."""
        n_j, coord = self.n_j, self.coord
        zero = ca.SX.zeros(3, 1)
        if with_velocity_terms:
            p_lin = [f[0] for f in self.bias_force]
            p_ang = [f[1] for f in self.bias_force]
        else:
            p_lin, p_ang = [zero] * (n_j + 1), [zero] * (n_j + 1)
        u_scalar: list[ca.SX] = [ca.SX()] * n_j
        for j in reversed(range(n_j)):
            k = j + 1
            a = self.axis[j]
            u_lin, u_ang = self.u_vec[j]
            u_j = hinge_torque[coord[j]] - ca.dot(a, p_ang[k])
            u_scalar[j] = u_j
            gain = u_j * self.inv_d[j]
            pa_lin, pa_ang = p_lin[k] + u_lin * gain, p_ang[k] + u_ang * gain
            if with_velocity_terms:
                c_lin, c_ang = self.bias_acc[j]
                f_lin, f_ang = self.projected[j].apply(c_lin, c_ang)
                pa_lin, pa_ang = pa_lin + f_lin, pa_ang + f_ang
            t_lin, t_ang = force_to_parent(self.rot[j], self.arm[j], pa_lin, pa_ang)
            parent = self.parents[j]
            p_lin[parent], p_ang[parent] = p_lin[parent] + t_lin, p_ang[parent] + t_ang
        rhs = ca.vertcat(-p_lin[0], -p_ang[0])
        if root_force is not None:
            rhs = rhs + ca.vertcat(*root_force)
        acc0 = ca.SX.zeros(6, 1) if self.root_factor is None else solve_factored(*self.root_factor, rhs)
        acc = [(acc0[:3], acc0[3:])]  # each body's frame acceleration, its own axes
        theta_ddot, wrench = [], []
        for j in range(n_j):
            k = j + 1
            a = self.axis[j]
            acc_lin, acc_ang = motion_to_child(self.rot[j], self.arm[j], *acc[self.parents[j]])
            if with_velocity_terms:
                acc_lin, acc_ang = acc_lin + self.bias_acc[j][0], acc_ang + self.bias_acc[j][1]
            u_lin, u_ang = self.u_vec[j]
            qdd = (u_scalar[j] - ca.dot(u_lin, acc_lin) - ca.dot(u_ang, acc_ang)) * self.inv_d[j]
            acc_ang = acc_ang + a * qdd
            acc.append((acc_lin, acc_ang))
            theta_ddot.append(qdd)
            if self.n_j == self.n_h or j in self.hinge_joint:
                f_lin, f_ang = self.articulated[k].apply(acc_lin, acc_ang)
                wrench += [f_lin + p_lin[k], f_ang + p_ang[k]]
            else:
                wrench += [None, None]
        if self.n_j > self.n_h:
            wrench = self.hinge_wrenches(wrench)
        return RecursionResult(ca.vertcat(acc0, *self.by_coordinate(theta_ddot)), ca.vertcat(*wrench))


def inverse_dynamics(chain: ArticulatedChain, acc0: ca.SX, theta_ddot: ca.SX
                     ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Recursive Newton-Euler: for the bus's classical acceleration ``acc0`` (6, CoM, bus axes)
    and the joint accelerations (by coordinate), (the wrench the bus needs from outside, at its CoM
    in bus axes (6); the hinge wrenches W (6 n_h) at H_j, child axes; the torque each joint
    transmits about its axis, by coordinate (n_j)). The hinge torques the motion needs are the W_j
    moments about a_j. O(n); the rows of M u_dot - f of the Kane form, recursively."""
    n_j, parents = chain.n_j, chain.parents
    acc = [(acc0[:3], acc0[3:6])]
    for j in range(n_j):
        lin, ang = motion_to_child(chain.rot[j], chain.arm[j], *acc[parents[j]])
        c_lin, c_ang = chain.bias_acc[j]
        acc.append((lin + c_lin, ang + c_ang + chain.axis[j] * theta_ddot[chain.coord[j]]))
    force = []
    for k in range(n_j + 1):
        f_lin, f_ang = chain.body_inertia[k].apply(*acc[k])
        force.append((f_lin + chain.bias_force[k][0], f_ang + chain.bias_force[k][1]))
    # each body's own force plus what its outboard joints transmit, tip to root
    total = list(force)
    wrench: list[ca.SX] = [ca.SX()] * n_j
    for j in reversed(range(n_j)):
        f_lin, f_ang = total[j + 1]
        wrench[j] = ca.vertcat(f_lin, f_ang)
        t_lin, t_ang = force_to_parent(chain.rot[j], chain.arm[j], f_lin, f_ang)
        total[parents[j]] = (total[parents[j]][0] + t_lin, total[parents[j]][1] + t_ang)
    b_lin, b_ang = total[0]
    transmitted = chain.by_coordinate([ca.dot(chain.axis[j], wrench[j][3:6]) for j in range(n_j)])
    hinges = [wrench[j] for j in chain.hinge_joint]
    return ca.vertcat(b_lin, b_ang), ca.vertcat(*hinges), ca.vertcat(*transmitted)


class NewtonSweep:
    """The articulated-body recursion of the linearised friction loop (one Newton matrix).

    Linearising the law at wrenches W^a, T_j ~ law_j(W^a) + G_j (W_j - W^a_j) with the 6-vector
    G_j = d law_j / d W_j, the Newton step delta of F(T) = T - law(W(T)) = 0 solves
    delta - G L(delta) = -r. The hinge-j row reads (S - G_j^T)^T dW_j = -r_j: the joint equation
    of the articulated-body recursion with the force projection S~ = S - G_j^T in place of S (the
    motion subspace stays S). The articulated inertias then lose their symmetry, and the sweep
    below is the recursion for that joint equation: O(n), with no n_h x n_h matrix anywhere.
    A flexible rotation carries no friction: its row keeps S and a zero residual.
    """

    def __init__(self, chain: ArticulatedChain, gain: list[ca.SX]) -> None:
        self.chain = chain
        n_j = chain.n_j
        art: list[GeneralInertia] = [GeneralInertia.of(chain.body_inertia[k]) for k in range(n_j + 1)]
        self.u_vec: list[tuple[Vec, Vec]] = [(ca.SX(), ca.SX())] * n_j
        self.w_vec: list[tuple[Vec, Vec]] = [(ca.SX(), ca.SX())] * n_j
        self.inv_d: list[ca.SX] = [ca.SX()] * n_j
        #: each joint's hinge index (None: a flexible rotation)
        self.hinge_of: list[int | None] = [None] * n_j
        for k, j in enumerate(chain.hinge_joint):
            self.hinge_of[j] = k
        self.proj = [(-gain[h][:3], chain.axis[j] - gain[h][3:]) if h is not None
                     else (ca.SX.zeros(3, 1), chain.axis[j]) for j, h in enumerate(self.hinge_of)]
        for j in reversed(range(n_j)):
            k = j + 1
            a = chain.axis[j]
            u = (ca.mtimes(art[k].b, a), ca.mtimes(art[k].d, a))
            w = art[k].apply_transposed(*self.proj[j])
            inv_d = 1 / (ca.dot(self.proj[j][0], u[0]) + ca.dot(self.proj[j][1], u[1]))
            self.u_vec[j], self.w_vec[j], self.inv_d[j] = u, w, inv_d
            parent = chain.parents[j]
            art[parent] = art[parent] + art[k].minus_outer(u, w, inv_d).to_parent(chain.rot[j], chain.arm[j])
        self.articulated = art
        self.root_factor = None if chain.fixed_base else _factor_lu(art[0].matrix())

    def step(self, residual: ca.SX) -> tuple[ca.SX, RecursionResult]:
        """The Newton step: (delta (n_h), its motion du_dot and wrench change dW)."""
        chain, n_j = self.chain, self.chain.n_j
        zero = ca.SX.zeros(3, 1)
        p_lin, p_ang = [zero] * (n_j + 1), [zero] * (n_j + 1)
        u_scalar: list[ca.SX] = [ca.SX()] * n_j
        for j in reversed(range(n_j)):
            k = j + 1
            sl, sa = self.proj[j]
            h = self.hinge_of[j]
            r_j = residual[h] if h is not None else 0
            u_j = -r_j - ca.dot(sl, p_lin[k]) - ca.dot(sa, p_ang[k])
            u_scalar[j] = u_j
            gain = u_j * self.inv_d[j]
            pa_lin, pa_ang = p_lin[k] + self.u_vec[j][0] * gain, p_ang[k] + self.u_vec[j][1] * gain
            t_lin, t_ang = force_to_parent(chain.rot[j], chain.arm[j], pa_lin, pa_ang)
            parent = chain.parents[j]
            p_lin[parent], p_ang[parent] = p_lin[parent] + t_lin, p_ang[parent] + t_ang
        acc0 = (ca.SX.zeros(6, 1) if self.root_factor is None
                else _solve_lu(*self.root_factor, ca.vertcat(-p_lin[0], -p_ang[0])))
        acc = [(acc0[:3], acc0[3:])]
        theta_ddot, wrench, delta = [], [], []
        for j in range(n_j):
            k = j + 1
            a = chain.axis[j]
            acc_lin, acc_ang = motion_to_child(chain.rot[j], chain.arm[j], *acc[chain.parents[j]])
            wl, wa = self.w_vec[j]
            qdd = (u_scalar[j] - ca.dot(wl, acc_lin) - ca.dot(wa, acc_ang)) * self.inv_d[j]
            acc_ang = acc_ang + a * qdd
            acc.append((acc_lin, acc_ang))
            theta_ddot.append(qdd)
            if self.hinge_of[j] is not None:
                f_lin, f_ang = self.articulated[k].apply(acc_lin, acc_ang)
                f_lin, f_ang = f_lin + p_lin[k], f_ang + p_ang[k]
                wrench += [f_lin, f_ang]
                delta.append(ca.dot(a, f_ang))
        return ca.vertcat(*delta), RecursionResult(ca.vertcat(acc0, *chain.by_coordinate(theta_ddot)),
                                                   ca.vertcat(*wrench))


class HingeFrictionLaw:
    """The hinge friction torques T = law(W) (n_h, N m) of the stacked hinge wrenches W (6 n_h,
    [F; M] at H_j, child axes) at one state, with d law_j / d W_j, for the friction loops.

    :meth:`torque_and_gradient` evaluates T and its gradient as one function, so that the norms
    of W and their derivatives are computed once (300 of forward_dynamics' 9300 SX instructions
    at the reference array). The W-independent parts (the coefficient of the sliding speed, the
    tanh of the speed) need no such care: CasADi shares identical SX nodes between calls.
    """

    def __init__(self, law: ca.SX, wrench: ca.SX, state: ca.SX) -> None:
        """``law``: the n_h torques in the symbols ``wrench`` (6 n_h) and ``state`` (the state and
        parameter symbols)."""
        self.n_h = law.shape[0]
        self._state = state
        self._torque = ca.Function("friction_law", [wrench, state], [law])
        self._torque_and_jacobian = ca.Function("friction_law_jac", [wrench, state],
                                                [law, ca.jacobian(law, wrench)])

    def torque(self, wrench: ca.SX) -> ca.SX:
        """T = law(W)."""
        return self._torque(wrench, self._state)

    def torque_and_gradient(self, wrench: ca.SX) -> tuple[ca.SX, list[ca.SX]]:
        """(law(W), the per-hinge 6-vectors G_j = d law_j / d W_j) from one evaluation."""
        torque, jac = self._torque_and_jacobian(wrench, self._state)
        return torque, [jac[j, 6 * j: 6 * j + 6].T for j in range(self.n_h)]


@dataclass
class FrictionLoopSolution:
    """The motion with the friction loop closed (all SX)."""

    u_dot: ca.SX  #: n_u (bus part as the classical acceleration, see :func:`bus_rates`)
    wrench: ca.SX  #: 6 n_h, W_j stacked ([F; M] at H_j, child axes)
    tau_friction: ca.SX  #: n_h, N m
    residual: ca.SX  #: max|T - law(W(T))| / (max|T| + scale), 1


def bus_rates(acc0: ca.SX, v: ca.SX, omega: ca.SX) -> ca.SX:
    """(v_dot, omega_dot) from the classical acceleration of the bus CoM (bus axes):
    a = v_dot + omega x v, since v is the CoM velocity in the rotating bus axes."""
    return ca.vertcat(acc0[:3] - ca.cross(omega, v), acc0[3:6])


def _loop_solution(u_dot: ca.SX, wrench: ca.SX, tf: ca.SX, law: HingeFrictionLaw,
                   scale: ca.SX) -> FrictionLoopSolution:
    """The loop's result for torques ``tf`` whose exact motion is (u_dot, wrench), with the relative
    residual max|T - law(W)| / (max|T| + scale)."""
    residual = ca.norm_inf(tf - law.torque(wrench)) / (ca.norm_inf(tf) + scale + 1e-300)
    return FrictionLoopSolution(u_dot, wrench, tf, residual)


def closed_friction_loop(chain: ArticulatedChain, rigid: RecursionResult, law: HingeFrictionLaw,
                         scale: ca.SX, newton_steps: int) -> FrictionLoopSolution:
    """Solve T = law(W0 + L(T)).

    T_0 = law(W0), its motion by one pass of L; then ``newton_steps`` Newton steps, each with the
    Newton matrix (:class:`NewtonSweep`) at the step's own W. Every returned quantity is the
    exact rigid-body motion for the returned T (superposition), so only T - law(W) is left, and
    it is returned as the relative ``residual``.
    """
    tf = law.torque(rigid.wrench)
    response = chain.respond(tf)
    u_dot, wrench = rigid.u_dot + response.u_dot, rigid.wrench + response.wrench
    for _ in range(newton_steps):
        at_wrench, gain = law.torque_and_gradient(wrench)
        delta, change = NewtonSweep(chain, gain).step(tf - at_wrench)
        tf, u_dot, wrench = tf + delta, u_dot + change.u_dot, wrench + change.wrench
    return _loop_solution(u_dot, wrench, tf, law, scale)


def fixed_point_friction_loop(chain: ArticulatedChain, rigid: RecursionResult, law: HingeFrictionLaw,
                              scale: ca.SX, passes: int) -> FrictionLoopSolution:
    """Solve T = law(W0 + L(T)) by substitution: T_0 = law(W0), then ``passes`` times
    T_k+1 = law(W0 + L(T_k)); the returned motion and wrenches are the exact rigid-body motion for
    the returned T (one more pass of L), and T - law(W) the relative ``residual``."""
    tf = law.torque(rigid.wrench)
    for _ in range(passes):
        tf = law.torque(rigid.wrench + chain.respond(tf).wrench)
    response = chain.respond(tf)
    return _loop_solution(rigid.u_dot + response.u_dot, rigid.wrench + response.wrench, tf, law, scale)


def response_matrix_friction_loop(chain: ArticulatedChain, rigid: RecursionResult, law: HingeFrictionLaw,
                                  scale: ca.SX, newton_steps: int) -> FrictionLoopSolution:
    """Solve T = law(W0 + L T) with L explicit: the n_h torque-only passes of unit hinge torques
    give the wrench response Lw (6 n_h x n_h) and the motion response Lu (n_u x n_h); from
    T_0 = law(W0), ``newton_steps`` Newton steps on F(T) = T - law(W0 + Lw T) with the exact
    matrix I - G Lw (G_j = d law_j / d W_j), factorised unrolled (it is close to the identity).
    O(n^2): for small arrays only (``RESPONSE_MATRIX_MAX_HINGES``)."""
    n_h = chain.n_h
    unit = ca.DM.eye(n_h)
    columns = [chain.respond(ca.SX(unit[:, j])) for j in range(n_h)]
    wrench_response = ca.horzcat(*[c.wrench for c in columns])
    motion_response = ca.horzcat(*[c.u_dot for c in columns])
    tf = law.torque(rigid.wrench)
    for _ in range(newton_steps):
        wrench = rigid.wrench + ca.mtimes(wrench_response, tf)
        at_wrench, gain = law.torque_and_gradient(wrench)
        newton_matrix = ca.SX.eye(n_h) - ca.vertcat(
            *[ca.mtimes(gain[j].T, wrench_response[6 * j:6 * j + 6, :]) for j in range(n_h)])
        tf = tf - _solve_lu(*_factor_lu(newton_matrix), tf - at_wrench)
    return _loop_solution(rigid.u_dot + ca.mtimes(motion_response, tf),
                          rigid.wrench + ca.mtimes(wrench_response, tf), tf, law, scale)
