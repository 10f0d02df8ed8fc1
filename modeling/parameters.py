"""The parameter vector p: every numeric value the equations use, as ordered SymPy symbols.

One entry per scalar of every schema key marked ``in_p`` (modeling/schema.py), named by its
dotted TOML path with an index suffix for arrays (``latch.cmax``, ``bus.inertia[0,1]``,
``hinges.root_point[2]``), with the key's unit; a ``[friction]`` key that a registered law claims
is in p only for that law. The order depends only
on the structure (hinge count, friction law), never on numeric values, so that the
generated code takes p as an input and a parameter change needs no regeneration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import sympy as sp

from solardeploy.modeling.friction_laws import friction_law as friction_law_entry
from solardeploy.modeling.schema import FIELDS, base_name, parameter_names, value_at

if TYPE_CHECKING:  # annotations only (config imports the friction registry, which reaches here lazily)
    from solardeploy.modeling.config import Config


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


class ParameterSet:
    """The ordered parameters of one model structure, with lookup by dotted name."""

    def __init__(self, n_hinges: int, friction_law: str, wings: int = 1, flex_joints: int = 0,
                 root_fitting: bool = False) -> None:
        if n_hinges % wings:
            raise ValueError(f"n_hinges = {n_hinges}: must be a multiple of wings = {wings}")
        self.n_hinges = n_hinges  #: of every wing
        self.wings = wings
        self.friction_law = friction_law
        self.flex_joints = flex_joints  #: M flexible joints per panel (0: rigid panels)
        if root_fitting and not flex_joints:
            raise ValueError("root_fitting: a rigid root fitting needs flexible panels (flex_joints >= 1)")
        self.root_fitting = root_fitting  #: flexible panels with a rigid root fitting
        friction_law_entry(friction_law, "friction_law")  # refused by name when unknown
        units = {f.name: f.unit for f in FIELDS}
        entries = [Parameter(name, sp.Symbol(_symbol_name(name), real=True), units[base_name(name)])
                   for name in parameter_names(n_hinges, friction_law, wings, flex_joints, root_fitting)]
        self.entries: tuple[Parameter, ...] = tuple(entries)
        self._by_name = {e.name: e.symbol for e in entries}

    def __getitem__(self, name: str) -> sp.Symbol:
        return self._by_name[name]

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def hinges_per_wing(self) -> int:
        return self.n_hinges // self.wings

    @property
    def symbols(self) -> tuple[sp.Symbol, ...]:
        return tuple(e.symbol for e in self.entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.entries)

    @property
    def index(self) -> dict[str, int]:
        """Position in p of each parameter, by dotted name."""
        return {e.name: i for i, e in enumerate(self.entries)}

    def vector(self, path: str, n: int) -> sp.Matrix:
        """Column of symbols ``path[0..n-1]``."""
        return sp.Matrix([self[f"{path}[{i}]"] for i in range(n)])

    def matrix(self, path: str, rows: int, cols: int) -> sp.Matrix:
        """Matrix of symbols ``path[i,j]``."""
        return sp.Matrix(rows, cols, lambda i, j: self[f"{path}[{i},{j}]"])

    def inertia(self, path: str, body: int | None = None) -> sp.Matrix:
        """Symmetric inertia matrix from ``path[i,j]`` (or ``path[body,i,j]`` for one of a list of
        inertias): off-diagonals as (I_ij + I_ji)/2.

        Both off-diagonal entries of p therefore act (none is silently ignored); a valid
        configuration has them equal.
        """
        if body is None:
            raw = self.matrix(path, 3, 3)
        else:
            raw = sp.Matrix(3, 3, lambda i, j: self[f"{path}[{body},{i},{j}]"])
        return sp.Matrix(3, 3, lambda i, j: raw[i, j] if i == j else (raw[i, j] + raw[j, i]) / 2)

    def values(self, config: Config) -> np.ndarray:
        """Numeric p for ``config`` (which must have this structure)."""
        if (config.hinge_count != self.n_hinges or config.friction.law != self.friction_law
                or config.wings.count != self.wings or config.panel_flex.joints != self.flex_joints
                or config.root_fitting != self.root_fitting):
            raise ValueError(
                f"configuration has {config.hinge_count} hinges and friction law "
                f"{config.friction.law!r} ({config.panel_flex.joints} flexible joints per panel); this "
                f"parameter set is for {self.n_hinges} hinges and {self.friction_law!r} "
                f"({self.flex_joints} flexible joints per panel)")
        data = config.to_dict()
        return np.array([value_at(data, e.name) for e in self.entries], dtype=float)
