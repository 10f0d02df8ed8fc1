"""The quadratures the C integrator accumulates beside the state: defined here once, read by the
Python side (trajectory columns, summaries, tuning) and emitted as C constants for simulate.c."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Quadrature:
    name: str
    unit: str
    doc: str


#: column order of Trajectory.quadratures and of the C integrator's extra states
QUADRATURES: tuple[Quadrature, ...] = (
    Quadrature("friction_work", "J", "integral of sum_k tau_friction_k theta_dot_k"),
    Quadrature("latch_work", "J", "integral of sum_k tau_latch_k theta_dot_k"),
    Quadrature("control_work", "J", "integral of tau_c . omega"),
    Quadrature("control_abs_integral", "N*m*s", "integral of |tau_c|_1"),
    Quadrature("control_square_integral", "N^2*m^2*s", "integral of |tau_c|^2"),
    Quadrature("control_abs_power_integral", "J", "integral of |tau_c . omega|"),
    Quadrature("error_square_integral", "rad^2*s", "integral of |e|^2 (attitude error)"),
    Quadrature("error_eighth_power_integral", "rad^8*s", "integral of |e|^8"),
)
QUADRATURE_NAMES: tuple[str, ...] = tuple(q.name for q in QUADRATURES)
N_QUADRATURES = len(QUADRATURES)


def quadrature_index(name: str) -> int:
    if name not in QUADRATURE_NAMES:
        raise KeyError(f"quadrature {name!r}: allowed {', '.join(QUADRATURE_NAMES)}")
    return QUADRATURE_NAMES.index(name)
