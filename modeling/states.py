"""Symbols of the state, its derivative and the inputs (docs/model.md "Generalized coordinates").

q = [r (3, m, N frame); quat (4, w x y z, bus -> N); theta (n_hinges, rad)]
u = [v (3, m/s, bus axes); omega (3, rad/s, bus axes); theta_dot (n_hinges, rad/s)]
z = bristle deflections (n_hinges, m), LuGre law only.
With flexible panels q ends with flex (the flexible joints' rotations, rad) and u with their rates
(rad/s), docs/model.md "Flexible panels".

With a fixed bus (``bus.fixed``, the ground-test rig) the bus blocks are empty: q = theta,
u = theta_dot, and the bus frame is the inertial frame N.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from solardeploy.modeling.model_spec import ModelSpec


def _symbols(prefix: str, n: int) -> tuple[sp.Symbol, ...]:
    return tuple(sp.Symbol(f"{prefix}{i}", real=True) for i in range(n))


@dataclass(frozen=True)
class StateSymbols:
    """All state and input symbols of a model with ``n_hinges`` hinges (``fixed_base``: no bus
    coordinates, r, quat, v, omega empty)."""

    n_hinges: int
    fixed_base: bool
    r: tuple[sp.Symbol, ...]
    quat: tuple[sp.Symbol, ...]
    theta: tuple[sp.Symbol, ...]
    v: tuple[sp.Symbol, ...]
    omega: tuple[sp.Symbol, ...]
    theta_dot: tuple[sp.Symbol, ...]
    z: tuple[sp.Symbol, ...]
    u_dot: tuple[sp.Symbol, ...]
    tau_c: tuple[sp.Symbol, ...]
    tau_f: tuple[sp.Symbol, ...]
    flex: tuple[sp.Symbol, ...] = ()  #: flexible rotations, rad (after the hinge angles)
    flex_rate: tuple[sp.Symbol, ...] = ()  #: their rates, rad/s

    @property
    def q(self) -> tuple[sp.Symbol, ...]:
        return self.r + self.quat + self.theta + self.flex

    @property
    def u(self) -> tuple[sp.Symbol, ...]:
        return self.v + self.omega + self.theta_dot + self.flex_rate

    @property
    def joint_angles(self) -> tuple[sp.Symbol, ...]:
        """The joint coordinates [theta; flex] (a joint's ``index`` in modeling/topology.py)."""
        return self.theta + self.flex

    @property
    def joint_rates(self) -> tuple[sp.Symbol, ...]:
        return self.theta_dot + self.flex_rate

    @property
    def n_flex(self) -> int:
        return len(self.flex)

    @property
    def n_bus(self) -> int:
        """Generalized speeds of the bus: 6 (free-floating) or 0 (fixed)."""
        return 0 if self.fixed_base else 6

    @property
    def n_u(self) -> int:
        return self.n_bus + self.n_hinges + self.n_flex


def state_symbols(spec: ModelSpec) -> StateSymbols:
    """Create the symbols of model ``spec`` (names are stable: they appear in generated code),
    with its flexible rotations (2 per flexible joint, none for rigid panels)."""
    n_hinges, fixed_base, n_flex = spec.n_hinges, spec.fixed_base, spec.n_flex
    n_bus = 0 if fixed_base else 6
    return StateSymbols(
        n_hinges=n_hinges,
        fixed_base=fixed_base,
        r=_symbols("r", 3 * (n_bus // 6)),
        quat=() if fixed_base else tuple(sp.Symbol(f"quat_{c}", real=True) for c in "wxyz"),
        theta=_symbols("theta", n_hinges),
        v=_symbols("v", n_bus // 2),
        omega=() if fixed_base else _symbols("omega", 3),
        theta_dot=_symbols("theta_dot", n_hinges),
        z=_symbols("z", n_hinges),
        u_dot=_symbols("u_dot", n_bus + n_hinges + n_flex),
        tau_c=_symbols("tau_c", 3),
        tau_f=_symbols("tau_f", n_hinges),
        flex=_symbols("flex", n_flex),
        flex_rate=_symbols("flex_rate", n_flex),
    )


def quaternion_matrix(quat: tuple[sp.Expr, ...]) -> sp.Matrix:
    """R(quat): bus components -> N components, for the unit quaternion (w, x, y, z)."""
    w, x, y, z = quat
    return sp.Matrix([
        [1 - 2 * (y**2 + z**2), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x**2 + z**2), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x**2 + y**2)],
    ])


def quaternion_rate(quat: tuple[sp.Expr, ...], omega: tuple[sp.Expr, ...]) -> sp.Matrix:
    """quat_dot = 0.5 quat (x) (0, omega), omega in bus components."""
    w, x, y, z = quat
    p, q, r = omega
    return sp.Matrix([
        -x * p - y * q - z * r,
        w * p + y * r - z * q,
        w * q + z * p - x * r,
        w * r + x * q - y * p,
    ]) / 2
