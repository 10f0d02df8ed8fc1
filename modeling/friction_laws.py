"""The friction-law registry: one entry per law of the hinge friction coefficient.

A law gives the friction coefficient mu at the pin surface from the sliding speed
s = r_p theta_dot (m/s) and, for laws with bristle states, the deflection z (m) and its rate.
The hinge friction torque is then -r_p mu N (docs/model.md), the same for every law.

Adding a law is one new :class:`FrictionLaw` in :data:`FRICTION_LAWS` (and its parameters in
``[friction]`` of the configuration); an unknown name is an error everywhere, never a fallback.
This module is light (no SymPy at import): the configuration reads the names from it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class FrictionLaw:
    """One friction law.

    ``coefficient(s, z, params)`` returns (mu, z_rate) as SymPy expressions (z and z_rate None
    for laws without bristles); ``params`` is the model's ParameterSet.
    """

    name: str
    doc: str
    has_bristles: bool  #: one bristle state z per hinge (in x after theta_dot)
    parameters: tuple[str, ...]  #: [friction] keys only this law uses
    zero_friction: tuple[str, ...]  #: parameters (or arrays: every entry) that, all 0, make the torque vanish
    coefficient: Callable[[Any, Any, Any], tuple[Any, Any]]
    #: how forward_dynamics closes the loop T = law(W(T)) (codegen/recursive_dynamics.py):
    #: "fixed_point" where mu does not exceed mu_static (the loop contracts by r_p mu dN/dW, 4e-3
    #: measured), "newton" where it can approach 1 (LuGre's sigma1 z_dot: contraction up to 0.1)
    friction_loop: str = "newton"

    def bristle_states(self, n_hinges: int) -> int:
        return n_hinges if self.has_bristles else 0


def _stribeck(s: Any, z: Any, params: Any) -> tuple[Any, Any]:
    from solardeploy.modeling import loads

    return loads.stribeck_coefficient(s, params), None


def _lugre(s: Any, z: Any, params: Any) -> tuple[Any, Any]:
    from solardeploy.modeling import loads

    return loads.lugre_coefficient(s, z, params), loads.lugre_bristle_rate(s, z, params)


FRICTION_LAWS: dict[str, FrictionLaw] = {law.name: law for law in (
    FrictionLaw("stribeck", "memoryless Stribeck curve times tanh(s / tanh_velocity)", False,
                ("tanh_velocity",), ("friction.mu_static", "friction.mu_dynamic", "friction.viscous"),
                _stribeck, friction_loop="fixed_point"),
    FrictionLaw("lugre", "LuGre bristle model (one bristle deflection per hinge)", True,
                ("sigma0", "sigma1"), ("friction.sigma0", "friction.sigma1", "friction.viscous"),
                _lugre),
)}


def friction_law(name: str, key: str = "friction.law") -> FrictionLaw:
    """The registered law ``name``; ValueError naming ``key``, the value and the allowed names."""
    try:
        return FRICTION_LAWS[name]
    except KeyError:
        raise ValueError(f"{key} = {name!r}: allowed {', '.join(FRICTION_LAWS)}") from None
