"""The largest fixed step the tuning graph's RK4 stays stable with in the stiffest stop contact.

In a latch or stowed-stop contact at full damping a hinge's fast mode decays at about cmax over
the hinge's effective inertia (1/(M^-1)_kk), and the hinge friction adds to it. A rigid panel is
heavy about its hinge (the reference: about 2500 1/s, RK4 stable up to 1.1 ms); a flexible
panel's light root piece is not (M = 1: about 1.3e4 1/s), and a fixed step above the limit lets
the tuning horizon diverge in the first stop contact, so that its cost and gradient mean nothing.

The limit is taken from the linearization itself: for each hinge in each stop (its latch's
overtravel and lower stop, pawl engaged, the other hinges deployed; its stowed stop, the others
stowed), 2 d into the contact (the stop's damping fully ramped in) and at rest, the eigenvalues of
d x_dot / d x (forward_dynamics, friction included, no control torque); the step is the largest h
with |R(h lambda)| <= 1 for each eigenvalue lambda, R the RK4 stability polynomial (modes that
grow, Re lambda > 0, bound no step: their growth is the physics').
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from solardeploy.runtime.model_store import GeneratedModel

#: (name, offset of the contact angle from the hinge's deployed (latch) or stowed angle, in p)
STOPS = (("latch overtravel stop", "latch.x4_offset", 1.0),
         ("latch lower stop", "latch.x3_offset", -1.0),
         ("stowed stop", "stowed_stop.offset", -1.0))


@dataclass(frozen=True)
class ContactStepLimit:
    """The stop contact whose linearization bounds RK4's step the most, and that bound."""

    step: float  #: s, the largest stable RK4 step
    eigenvalue: complex  #: 1/s, the eigenvalue that sets it
    hinge: int  #: numbered from 0
    stop: str  #: one of STOPS' names

    def rounded_down(self) -> float:
        """The step to two significant digits, rounded down (a step to suggest: never above it)."""
        unit = 10.0 ** (math.floor(math.log10(self.step)) - 1)
        return math.floor(self.step / unit) * unit


def rk4_stable_step(eigenvalue: complex) -> float:
    """The largest h with |R(h lambda)| <= 1 along the ray from 0 (R(z) = 1 + z + z^2/2 + z^3/6 +
    z^4/24, RK4's stability polynomial); inf for lambda = 0 and for a growing mode (Re lambda > 0
    beyond rounding: physical growth, which no step makes stable)."""
    if eigenvalue == 0 or eigenvalue.real > 1e-9 * abs(eigenvalue):
        return math.inf
    direction = eigenvalue / abs(eigenvalue)
    s = np.linspace(1e-4, 3.0, 30000)  # |h lambda|: RK4's region lies within |z| < 2.8
    z = s * direction
    growth = np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)
    beyond = np.nonzero(growth > 1.0 + 1e-12)[0]
    if not beyond.size:
        return float(s[-1] / abs(eigenvalue))
    return float(s[beyond[0] - 1] / abs(eigenvalue)) if beyond[0] > 0 else 0.0


def contact_step_limit(model: GeneratedModel, p: np.ndarray) -> ContactStepLimit:
    """The limit for the parameters ``p`` (module docstring)."""
    dynamics = model.function("forward_dynamics")
    x = ca.SX.sym("x", model.n_x)
    n_h = model.n_hinges
    engaged = np.array(p, dtype=float)
    for k in range(n_h):
        engaged[model.parameter_position(f"latch.engaged[{k}]")] = 1.0

    def jacobian(of_p: np.ndarray) -> ca.Function:
        return ca.Function("jacobian", [x], [ca.jacobian(dynamics(x, ca.DM.zeros(3), of_p)[0], x)])

    jacobians = {"latch": jacobian(engaged), "stowed": jacobian(np.asarray(p, dtype=float))}

    def value(name: str) -> float:
        return float(p[model.parameter_position(name)])

    found = []
    for stop, offset, side in STOPS:
        kind = "latch" if stop.startswith("latch") else "stowed"
        angles = "hinges.deployed_angle" if kind == "latch" else "hinges.stowed_angle"
        depth = 2.0 * value("latch.d" if kind == "latch" else "stowed_stop.d")
        held = [value(f"{angles}[{j}]") for j in range(n_h)]
        for k in range(n_h):
            into_stop = list(held)
            into_stop[k] += value(offset) + side * depth
            state = model.structure.start_state(model.block_ranges, into_stop)  # at rest, bus at identity
            for ev in np.linalg.eigvals(np.array(jacobians[kind](state))):
                found.append(ContactStepLimit(rk4_stable_step(complex(ev)), complex(ev), k, stop))
    return min(found, key=lambda limit: limit.step)
