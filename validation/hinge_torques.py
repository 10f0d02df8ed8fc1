"""Hinge torques of docs/model.md in plain numpy, written from the paper's formulas (drive springs,
closed cable loops, latches, the stowed stop), for the independent references: no symbolic code is shared.

All torques act about a_k on the child of hinge k, N m; angles in rad, rates in rad/s.
"""

from __future__ import annotations

import numpy as np

from solardeploy.modeling.config import Config
from solardeploy.modeling.schema import per_hinge


def adams_step(x: np.ndarray, x0: float | np.ndarray, h0: float, x1: float | np.ndarray,
               h1: float) -> np.ndarray:
    """MSC ADAMS STEP: h0 below x0, h1 above x1, the cubic 3s^2 - 2s^3 blend between."""
    s = np.clip((x - x0) / (x1 - x0), 0.0, 1.0)
    return h0 + (h1 - h0) * s * s * (3.0 - 2.0 * s)


def drive_torques(cfg: Config, theta: np.ndarray) -> np.ndarray:
    """Eq. (1) with the residual torque: k_drive_k (deployed_k - theta_k) + residual_torque_k."""
    n = cfg.hinge_count
    k = np.array(per_hinge(cfg.springs.k_drive, n))
    residual = np.array(per_hinge(cfg.springs.residual_torque, n))
    return k * (np.array(cfg.hinges.deployed_angle) - theta) + residual


def cable_loop_torques(cfg: Config, theta: np.ndarray) -> np.ndarray:
    """-dV_ccl/dtheta with, per wing, V_ccl = k_1/2 (rho t1 - t2)^2 + sum_j k_j/2 (t_j - t_j+1)^2
    (rho: the yoke's pulley ratio ccl.yoke_ratio; k_j: :func:`loop_stiffnesses`); the loops couple
    the hinges of one wing only."""
    k_all = loop_stiffnesses(cfg)
    rho = cfg.ccl.yoke_ratio
    h = cfg.hinges_per_wing
    q = np.zeros_like(theta)
    for w in range(cfg.wings.count):
        t, k = theta[w * h:(w + 1) * h], k_all[w * (h - 1):(w + 1) * (h - 1)]
        qw = q[w * h:(w + 1) * h]  # a view: written in place
        if t.size >= 2:
            s = rho * t[0] - t[1]
            qw[0] -= rho * k[0] * s
            qw[1] += k[0] * s
        for j in range(1, t.size - 1):
            s = t[j] - t[j + 1]
            qw[j] -= k[j] * s
            qw[j + 1] += k[j] * s
    return q


def loop_stiffnesses(cfg: Config) -> list[float]:
    """Each cable loop's stiffness [N m/rad], wing by wing: ccl.loop_stiffness where given, else
    the rule k_1 = cable_stiffness r1^2, k_j = k_1 / 4."""
    k1 = cfg.ccl.cable_stiffness * cfg.ccl.r1**2
    rule = ([k1] + [k1 / 4] * (cfg.hinges_per_wing - 2)) * cfg.wings.count
    return list(cfg.ccl.loop_stiffness) if cfg.ccl.loop_stiffness else rule


def latch_torques(cfg: Config, theta: np.ndarray, theta_dot: np.ndarray, engaged: np.ndarray | None = None,
                  overloaded: np.ndarray | None = None) -> np.ndarray:
    """Eqs. (4)-(5): STEP(theta, x1, 0, x2, 1) * BISTOP(theta, theta_dot, x3, x4, k, e, cmax, d), with
    the pawl (docs/model.md "Latch model"): where ``engaged`` the STEP factor is 1; where
    ``overloaded`` BISTOP's lower half is 0 (both default: none, the paper's law)."""
    lt = cfg.latch
    dep = np.array(cfg.hinges.deployed_angle)
    x1, x2, x3, x4 = dep + lt.x1_offset, dep + lt.x2_offset, dep + lt.x3_offset, dep + lt.x4_offset
    below = np.maximum(0.0, lt.k * np.maximum(x3 - theta, 0.0) ** lt.e
                       - adams_step(theta, x3 - lt.d, lt.cmax, x3, 0.0) * theta_dot)
    above = np.minimum(0.0, -lt.k * np.maximum(theta - x4, 0.0) ** lt.e
                       - adams_step(theta, x4, 0.0, x4 + lt.d, lt.cmax) * theta_dot)
    if overloaded is not None:
        below = np.where(overloaded, 0.0, below)
    bistop = np.where(theta < x3, below, np.where(theta > x4, above, 0.0))
    factor = adams_step(theta, x1, 0.0, x2, 1.0)
    if engaged is not None:
        factor = np.where(engaged, 1.0, factor)
    return factor * bistop


def stowed_stop_torques(cfg: Config, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """The stowed-side stop: the lower half of BISTOP at x0 = stowed angle + offset."""
    st = cfg.stowed_stop
    x0 = np.array(cfg.hinges.stowed_angle) + st.offset
    push = np.maximum(0.0, st.k * np.maximum(x0 - theta, 0.0) ** st.e
                      - adams_step(theta, x0 - st.d, st.cmax, x0, 0.0) * theta_dot)
    return np.where(theta < x0, push, 0.0)


def contact_torques(cfg: Config, theta: np.ndarray, theta_dot: np.ndarray, engaged: np.ndarray | None = None,
                    overloaded: np.ndarray | None = None) -> np.ndarray:
    """Latch + stowed stop (the contact torques), N m; ``engaged``, ``overloaded``: the pawls' states."""
    return (latch_torques(cfg, theta, theta_dot, engaged, overloaded)
            + stowed_stop_torques(cfg, theta, theta_dot))


def hinge_torques(cfg: Config, theta: np.ndarray, theta_dot: np.ndarray, engaged: np.ndarray | None = None,
                  overloaded: np.ndarray | None = None) -> np.ndarray:
    """Drive + cable-loop + latch + stowed-stop torque per hinge (friction excluded), N m."""
    theta = np.asarray(theta, float)
    return drive_torques(cfg, theta) + cable_loop_torques(cfg, theta) + contact_torques(
        cfg, theta, np.asarray(theta_dot, float), engaged, overloaded)
