"""The motorization law, once: what resists a hinge's drive (ECSS-E-ST-33-01C 4.7.4), as one
function of any array backend. The runtime's margins (numpy, exact) and the tuning graph (CasADi,
smoothed) both call it, with their own ``magnitude`` and ``positive``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol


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
