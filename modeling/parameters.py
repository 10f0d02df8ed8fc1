"""The parameter vector p: every numeric value the equations use, as ordered SymPy symbols.

One entry per scalar of every schema key marked ``in_p`` (modeling/schema.py), named by its
dotted TOML path with an index suffix for arrays (``latch.cmax``, ``bus.inertia[0,1]``,
``hinges.root_point[2]``), with the key's unit; a ``[friction]`` key that a registered law claims
is in p only for that law. The order depends only
on the model (modeling/model_spec.py), never on numeric values, so that the
generated code takes p as an input and a parameter change needs no regeneration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from solardeploy.modeling.config import Config
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.modeling.schema import FIELDS, base_name, parameter_names, value_at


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
    """The ordered parameters of one model (``spec``), with lookup by dotted name."""

    def __init__(self, spec: ModelSpec) -> None:
        self.spec = spec
        units = {f.name: f.unit for f in FIELDS}
        entries = [Parameter(name, sp.Symbol(_symbol_name(name), real=True), units[base_name(name)])
                   for name in parameter_names(spec)]
        self.entries: tuple[Parameter, ...] = tuple(entries)
        self._by_name = {e.name: e.symbol for e in entries}

    @property
    def per_wing(self) -> int:
        """Hinges per wing."""
        return self.spec.structure.hinges_per_wing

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
        if config.model_spec != self.spec:
            raise ValueError(f"configuration is of model {config.model_name}; this parameter set is of "
                             f"model {self.spec.model_name}")
        data = config.to_dict()
        return np.array([value_at(data, e.name) for e in self.entries], dtype=float)
