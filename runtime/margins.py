"""Motorization margin of spring-driven hinges along their travel (ECSS-E-ST-33-01C).

At every sample of the travel (from the start until the hinge first reaches the angle where its
latch begins to act, deployed + latch.x1_offset) the ratio

    ratio = T_drive / (f_friction |T_friction| + f_spring max(0, -T_cable_loop)
                       + f_spring max(0, -T_latch) + f_harness T_harness)

compares the drive spring torque with the resistive torques, each multiplied by its uncertainty
factor (``[margins]`` of the configuration). Torques are on the child about its hinge axis,
positive in the deploying direction (theta increasing), so a cable-loop or latch torque resists
when negative; the friction torque always resists. The requirement is ratio >= required_ratio
everywhere on the travel. The defaults (friction, harness x3, springs x1.2, required 2) are the
factors commonly cited from ECSS-E-ST-33-01C (mechanisms) section 4.7.4 and its motorization
table; verify them against the edition you work to before relying on them. Inertia terms are not
included: the deployment's inertial torques are what the simulation resolves.

That ratio is the simulated one: it sees every load of the run, the latch shocks of the other
hinges and the cable loops' torques while the hinges are out of step included. The quasi-static
ratio of the standard (:func:`static_margins`) is reported beside it: the drive spring against the
friction at rest under the bearing preload alone (or the torque law's static level), the harness
torque and nothing else (a synchronised, quasi-static travel loads no cable loop; the latch acts
after the travel), each times its factor. The drive decreases along the travel, so its minimum is
at the travel's end, deployed + latch.x1_offset:

    static ratio_k = T_drive_k(deployed_k + x1_offset) / (f_friction T_breakaway_k + f_harness T_harness)

with the model's own drive law (its generated hinge_torques), which eq. (1) makes
k_drive_k (-x1_offset) + residual_torque_k there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from solardeploy.modeling.config import MarginsConfig
from solardeploy.modeling.friction_laws import friction_law
from solardeploy.modeling.motorization import motorization_resistance

#: a resistance below this fraction of the drive is rounding (a frictionless run's cable loops in step
#: give ~1e-15 of it), not a resistance: the ratio there is inf, "no resistance", not drive / noise
NO_RESISTANCE = 1e-12

#: points of the per-hinge curve on the travel fraction 0 (start) .. 1 (where the latch acts)
CURVE_POINTS = 21


def motorization_ratio(drive: np.ndarray, friction: np.ndarray, cable_loop: np.ndarray,
                       latch: np.ndarray, margins: MarginsConfig) -> np.ndarray:
    """The ratio at each sample (arrays of equal shape, N m); inf where nothing resists (a
    resistance below NO_RESISTANCE of the drive)."""
    resist = motorization_resistance(friction, cable_loop, latch, margins, magnitude=np.abs,
                                     positive=lambda v: np.maximum(0.0, v))
    resists = resist > NO_RESISTANCE * np.abs(drive)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(resists, drive / np.where(resists, resist, 1.0), np.inf)


@dataclass(frozen=True)
class HingeMargin:
    """One hinge's margin over its travel: the curve and where it is least."""

    theta: np.ndarray  #: rad, samples of the travel
    ratio: np.ndarray  #: the motorization ratio at those samples
    minimum: float
    at_theta: float  #: rad, where the minimum is
    at_fraction: float  #: 0..1, where on the travel (start to the latch)
    curve: np.ndarray  #: minimum ratio in each of CURVE_POINTS bins of the travel fraction


def hinge_margins(t: np.ndarray, theta: np.ndarray, drive: np.ndarray, friction: np.ndarray,
                  cable_loop: np.ndarray, latch: np.ndarray, travel_end: np.ndarray,
                  margins: MarginsConfig) -> list[HingeMargin]:
    """Per hinge (columns of the (n_samples, n_hinges) arrays): the margin from t = 0 until the
    hinge first reaches ``travel_end`` [rad] (the whole run if it never does)."""
    out = []
    for k in range(theta.shape[1]):
        reached = np.nonzero(theta[:, k] >= travel_end[k])[0]
        end = len(t) if reached.size == 0 else max(2, int(reached[0]))
        th = theta[:end, k]
        ratio = motorization_ratio(drive[:end, k], friction[:end, k], cable_loop[:end, k], latch[:end, k],
                                   margins)
        i = int(np.argmin(ratio))
        span = th[-1] - th[0]
        fraction = np.clip((th - th[0]) / span, 0.0, 1.0) if span > 0 else np.zeros_like(th)
        bins = np.minimum((fraction * (CURVE_POINTS - 1)).round().astype(int), CURVE_POINTS - 1)
        curve = np.full(CURVE_POINTS, np.inf)
        np.minimum.at(curve, bins, ratio)
        out.append(HingeMargin(th, ratio, float(ratio[i]), float(th[i]), float(fraction[i]), curve))
    return out


def margin_summary(found: list[HingeMargin], margins: MarginsConfig) -> dict:
    """RunSummary's margin fields: minimum per hinge, where, and whether the requirement holds."""
    return {
        "min_motorization_ratio": [m.minimum for m in found],
        "min_motorization_at": [float(np.degrees(m.at_theta)) for m in found],
        "min_motorization_at_travel_fraction": [m.at_fraction for m in found],
        "required_motorization_ratio": margins.required_ratio,
        "motorization_ok": bool(all(m.minimum >= margins.required_ratio for m in found)),
    }


@dataclass(frozen=True)
class StaticMargin:
    """One hinge's quasi-static (ECSS) motorization ratio at the end of its travel."""

    drive: float  #: N m, drive spring torque at deployed + x1_offset
    breakaway: float  #: N m, friction at rest under the preload (or the static torque level)
    ratio: float


def static_margins(law: str, value: Callable[[str], float], travel_end_drive: Sequence[float],
                   margins: MarginsConfig) -> list[StaticMargin]:
    """The quasi-static motorization ratio of every hinge (module docstring); ``value(name)`` gives
    a p entry by its dotted name, ``law`` is the model's friction law, ``travel_end_drive`` each
    hinge's drive spring torque at deployed + latch.x1_offset, N m (the model's own drive law:
    metrics.travel_end_drive evaluates its generated hinge_torques there)."""
    entry = friction_law(law)
    out = []
    for k, drive in enumerate(travel_end_drive):
        breakaway = entry.breakaway(k, value)
        # quasi-static: no cable-loop or latch torque, the friction at rest
        resist = motorization_resistance(breakaway, 0.0, 0.0, margins, magnitude=abs,
                                         positive=lambda v: max(0.0, v))
        out.append(StaticMargin(float(drive), breakaway, drive / resist if resist > 0.0 else float("inf")))
    return out


def static_margin_summary(found: list[StaticMargin], margins: MarginsConfig) -> dict:
    """RunSummary's fields of the quasi-static ratio."""
    return {
        "static_motorization_ratio": [m.ratio for m in found],
        "static_motorization_ok": bool(all(m.ratio >= margins.required_ratio for m in found)),
    }
