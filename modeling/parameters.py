"""The parameter vector p: every numeric value the equations use, as ordered SymPy symbols.

One entry per scalar, named by its dotted TOML path with an index suffix for arrays
(``latch.cmax``, ``bus.inertia[0,1]``, ``hinges.root_point[2]``). The order depends only
on the structure (hinge count, friction law), never on numeric values, so that the
generated code takes p as an input and a parameter change needs no regeneration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from modeling.config import Config, parameter_value


@dataclass(frozen=True)
class Parameter:
    """One scalar entry of p."""

    name: str  #: dotted TOML path with index suffix
    symbol: sp.Symbol
    unit: str


def _symbol_name(name: str) -> str:
    for ch in ".[],":
        name = name.replace(ch, "_")
    return "p_" + name.strip("_").replace("__", "_")


_INERTIA = "kg*m^2"

# (section.key, shape, unit, laws it belongs to or None for all)
_SCALARS: tuple[tuple[str, tuple[int, ...] | str, str, tuple[str, ...] | None], ...] = (
    ("bus.mass", (), "kg", None),
    ("bus.inertia", (3, 3), _INERTIA, None),
    ("yoke.mass", (), "kg", None),
    ("yoke.length", (), "m", None),
    ("yoke.inertia", (3, 3), _INERTIA, None),
    ("panel.mass", (), "kg", None),
    ("panel.length", (), "m", None),
    ("panel.inertia", (3, 3), _INERTIA, None),
    ("hinges.root_point", (3,), "m", None),
    ("hinges.axes", "hinge3", "1", None),
    ("hinges.deployed_angle", "hinge", "rad", None),
    ("springs.k_drive", (), "N*m/rad", None),
    ("ccl.cable_stiffness", (), "N/m", None),
    ("ccl.r1", (), "m", None),
    ("latch.x1_offset", (), "rad", None),
    ("latch.x2_offset", (), "rad", None),
    ("latch.x3_offset", (), "rad", None),
    ("latch.x4_offset", (), "rad", None),
    ("latch.k", (), "N*m/rad^e", None),
    ("latch.e", (), "1", None),
    ("latch.cmax", (), "N*m*s/rad", None),
    ("latch.d", (), "rad", None),
    ("friction.mu_static", (), "1", None),
    ("friction.mu_dynamic", (), "1", None),
    ("friction.stribeck_velocity", (), "m/s", None),
    ("friction.tanh_velocity", (), "m/s", ("stribeck",)),
    ("friction.pin_radius", (), "m", None),
    ("friction.thrust_radius", (), "m", None),
    ("friction.bearing_span", (), "m", None),
    ("friction.preload", (), "N", None),
    ("friction.norm_epsilon", (), "N", None),
    ("friction.sigma0", (), "1/m", ("lugre",)),
    ("friction.sigma1", (), "s/m", ("lugre",)),
    ("friction.viscous", (), "N*m*s/rad", None),
    ("control.kp", (3,), "N*m/rad", None),
    ("control.kd", (3,), "N*m*s/rad", None),
    ("control.torque_limit", (), "N*m", None),
    ("control.error_scale", (), "rad", None),
    ("control.rate_scale", (), "rad/s", None),
    ("control.dkp_scale", (), "N*m/rad", None),
    ("control.dkd_scale", (), "N*m*s/rad", None),
)


def _indexed_names(path: str, shape: tuple[int, ...]) -> list[str]:
    if shape == ():
        return [path]
    if len(shape) == 1:
        return [f"{path}[{i}]" for i in range(shape[0])]
    return [f"{path}[{i},{j}]" for i in range(shape[0]) for j in range(shape[1])]


class ParameterSet:
    """The ordered parameters of one model structure, with lookup by dotted name."""

    def __init__(self, n_hinges: int, friction_law: str) -> None:
        self.n_hinges = n_hinges
        self.friction_law = friction_law
        entries: list[Parameter] = []
        for path, shape, unit, laws in _SCALARS:
            if laws is not None and friction_law not in laws:
                continue
            if shape == "hinge":
                dims: tuple[int, ...] = (n_hinges,)
            elif shape == "hinge3":
                dims = (n_hinges, 3)
            else:
                dims = shape  # type: ignore[assignment]
            for name in _indexed_names(path, dims):
                entries.append(Parameter(name, sp.Symbol(_symbol_name(name), real=True), unit))
        self.entries: tuple[Parameter, ...] = tuple(entries)
        self._by_name = {e.name: e.symbol for e in entries}

    def __getitem__(self, name: str) -> sp.Symbol:
        return self._by_name[name]

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def symbols(self) -> tuple[sp.Symbol, ...]:
        return tuple(e.symbol for e in self.entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.entries)

    def vector(self, path: str, n: int) -> sp.Matrix:
        """Column of symbols ``path[0..n-1]``."""
        return sp.Matrix([self[f"{path}[{i}]"] for i in range(n)])

    def matrix(self, path: str, rows: int, cols: int) -> sp.Matrix:
        """Matrix of symbols ``path[i,j]``."""
        return sp.Matrix(rows, cols, lambda i, j: self[f"{path}[{i},{j}]"])

    def inertia(self, path: str) -> sp.Matrix:
        """Symmetric inertia matrix from ``path[i,j]``: off-diagonals as (I_ij + I_ji)/2.

        Both off-diagonal entries of p therefore act (none is silently ignored); a valid
        configuration has them equal.
        """
        raw = self.matrix(path, 3, 3)
        return sp.Matrix(3, 3, lambda i, j: raw[i, j] if i == j else (raw[i, j] + raw[j, i]) / 2)

    def values(self, config: Config) -> np.ndarray:
        """Numeric p for ``config`` (which must have this structure)."""
        if config.hinge_count != self.n_hinges or config.friction.law != self.friction_law:
            raise ValueError(
                f"configuration has {config.hinge_count} hinges and friction law "
                f"{config.friction.law!r}; this parameter set is for {self.n_hinges} hinges and "
                f"{self.friction_law!r}")
        data = config.to_dict()
        return np.array([parameter_value(data, e.name) for e in self.entries], dtype=float)
