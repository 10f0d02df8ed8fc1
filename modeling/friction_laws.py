"""The friction-law registry: one entry per law of the hinge friction coefficient.

A law gives each hinge's friction torque: the coefficient laws (stribeck, lugre) a friction
coefficient mu at the pin surface from the sliding speed s = r_p theta_dot (m/s) and, with
bristle states, the deflection z (m) and its rate, times the equivalent radial load of the hinge
wrench (-r_p mu N, docs/model.md); the torque law friction torque levels that do not depend on
the wrenches (so forward_dynamics needs no friction loop for it).

Adding a law is one new :class:`FrictionLaw` in :data:`FRICTION_LAWS` (its keys are fields of
``[friction]`` in modeling/schema.py), its torque function in modeling/loads.py and its line in
the Newton-Euler reference's table
(validation/newton_euler.py); an unknown name is an error everywhere, never a fallback.
This module is light (no SymPy at import): the configuration reads the names from it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class FrictionLaw:
    """One friction law.

    ``torque`` names the law's function in modeling/loads.py: ``loads.<torque>(k, theta_dot,
    wrench, axis, z, params)`` returns (T_f, z_rate) of hinge k as SymPy expressions: the friction
    torque on the child about its axis [N m] (the damper's -viscous_k theta_dot included) from the
    hinge rate theta_dot [rad/s], the hinge wrench W_k (6, child axes), the unit axis, the bristle
    deflection z (None without bristles) and the model's ParameterSet; z_rate is None for laws
    without bristles. (A name, not the function: this registry stays free of SymPy, and the
    symbolic laws import nothing of it.)
    """

    name: str
    doc: str
    has_bristles: bool  #: one bristle state z per hinge (in x after theta_dot)
    parameters: tuple[str, ...]  #: [friction] keys only this law uses (in p only for it)
    zero_friction: tuple[str, ...]  #: parameters (or arrays: every entry) that, all 0, make the torque vanish
    torque: str  #: its torque function's name in modeling/loads.py
    #: ``breakaway(k, value)``: hinge k's friction torque at rest under no load but the bearing
    #: preload [N m], the resistive friction of the quasi-static (ECSS) motorization ratio;
    #: ``value(name)`` gives a p entry by its dotted name
    breakaway: Callable[[int, Callable[[str], float]], float]
    #: how forward_dynamics closes the loop T = law(W(T)) (codegen/recursive_dynamics.py):
    #: "fixed_point" where mu does not exceed mu_static (the loop contracts by r_p mu dN/dW, 4e-3
    #: measured), "newton" where it can approach 1 (LuGre's sigma1 z_dot: contraction up to 0.1),
    #: "none" for a torque that does not depend on the wrenches (no loop is emitted)
    friction_loop: str = "newton"
    #: (unit, doc, nominal) of its internal states, the state block ``z`` (one per hinge with bristles)
    internal_state: tuple[str, str, float] = ("1", "none: the law has no internal states", 1.0)

    def bristle_states(self, n_hinges: int) -> int:
        return n_hinges if self.has_bristles else 0


def _pin_breakaway(k: int, value: Callable[[str], float]) -> float:
    """A coefficient law at rest: mu_static at the pin under the radial preload alone (no gravity)."""
    return (value(f"friction.factor[{k}]") * value("friction.mu_static") * value("friction.pin_radius")
            * value("friction.preload"))


def _level_breakaway(k: int, value: Callable[[str], float]) -> float:
    """The torque law at rest: the hinge's static (breakaway) torque level."""
    return value(f"friction.factor[{k}]") * value(f"friction.static_torque[{k}]")


FRICTION_LAWS: dict[str, FrictionLaw] = {law.name: law for law in (
    FrictionLaw("stribeck", "memoryless Stribeck curve times tanh(s / tanh_velocity)", False,
                ("tanh_velocity",), ("friction.mu_static", "friction.mu_dynamic", "friction.viscous"),
                "stribeck_law_torque", _pin_breakaway, friction_loop="fixed_point"),
    FrictionLaw("lugre", "LuGre bristle model (one bristle deflection per hinge)", True,
                ("sigma0", "sigma1"), ("friction.sigma0", "friction.sigma1", "friction.viscous"),
                "lugre_law_torque", _pin_breakaway,
                internal_state=("m", "LuGre bristle deflections at the pin surface", 1e-4)),
    FrictionLaw("torque", "load-independent friction torque levels per hinge, as hinge tests specify them",
                False, ("static_torque", "dynamic_torque", "stribeck_rate", "tanh_rate"),
                ("friction.static_torque", "friction.dynamic_torque", "friction.viscous"), "level_law_torque",
                _level_breakaway, friction_loop="none"),
)}


def friction_law(name: str, key: str = "friction.law") -> FrictionLaw:
    """The registered law ``name``; ValueError naming ``key``, the value and the allowed names."""
    try:
        return FRICTION_LAWS[name]
    except KeyError:
        raise ValueError(f"{key} = {name!r}: allowed {', '.join(FRICTION_LAWS)}") from None
