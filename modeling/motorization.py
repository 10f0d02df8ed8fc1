"""The drive law and the motorization law, once, as functions of any backend: the drive spring's
torque, eq. (1) (SymPy in the derivation and its cross-check; the runtime evaluates it through the
generated hinge_torques), and what resists it (ECSS-E-ST-33-01C 4.7.4). The runtime's margins (numpy,
exact) and the tuning graph (CasADi, smoothed) both call the resistance, with their own
``magnitude`` and ``positive``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol


def drive_spring_torque(theta: Any, deployed: Any, k_drive: Any, residual_torque: Any = 0) -> Any:
    """Eq. (1) with the residual torque of a real mechanism: T_drive = k_drive (deployed - theta)
    + residual_torque, N m (the torque left at the deployed angle; 0 in the seed paper), on the
    child about its hinge axis, positive deploying; angles in rad."""
    return k_drive * (deployed - theta) + residual_torque


def drive_spring_potential(theta: Any, deployed: Any, k_drive: Any, residual_torque: Any = 0) -> Any:
    """The drive spring's potential, J: 1/2 k (deployed - theta)^2 + r (deployed - theta), zero at the
    deployed angle, whose -d/dtheta is :func:`drive_spring_torque` (tests/modeling check it
    symbolically)."""
    travel = deployed - theta
    return k_drive * travel**2 / 2 + residual_torque * travel


class MotorizationFactors(Protocol):
    """The [margins] factors the law needs (modeling/config.py MarginsConfig)."""

    friction_factor: float
    spring_factor: float
    harness_factor: float
    harness_torque: float


def motorization_resistance(friction: Any, cable_loop: Any, latch: Any, factors: MotorizationFactors, *,
                            magnitude: Callable[[Any], Any], positive: Callable[[Any], Any]) -> Any:
    """The resistance the drive must overcome, N m: f_F |T_f| + f_S max(0, -T_ccl) +
    f_S max(0, -T_latch) + f_H T_harness (friction, the cable loop and the latch where they
    oppose, the harness); the motorization ratio is drive / resistance. ``magnitude`` is |.|,
    ``positive`` max(0, .) (or their smooth stand-ins)."""
    return (factors.friction_factor * magnitude(friction)
            + factors.spring_factor * positive(-cable_loop)
            + factors.spring_factor * positive(-latch)
            + factors.harness_factor * factors.harness_torque)
