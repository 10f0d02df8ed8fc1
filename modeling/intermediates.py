"""Named intermediate quantities that keep the derivation compact.

Recursive multibody formulations stay linear in the number of bodies because each body's
kinematic quantities (rotation, velocities, partial velocities, accelerations) are named
once and reused by the next body instead of being expanded. :class:`Definitions` records
such names in evaluation order; every later expression refers to earlier names only, so the
list is a straight-line program that codegen translates as is and tests evaluate in order.
"""

from __future__ import annotations

import sympy as sp


class Definitions:
    """An ordered list of ``symbol = expression`` assignments."""

    def __init__(self) -> None:
        self.items: list[tuple[sp.Symbol, sp.Expr]] = []
        self._names: set[str] = set()

    def name(self, expr: sp.Expr, label: str) -> sp.Expr:
        """Return a new symbol standing for ``expr``, or ``expr`` itself when it is trivial
        (a number, a symbol or minus a symbol), so that no needless name is recorded."""
        expr = sp.sympify(expr)
        if expr.is_Number or expr.is_Symbol or (-expr).is_Symbol:
            return expr
        if label in self._names:
            raise ValueError(f"intermediate name {label!r} defined twice")
        sym = sp.Symbol(label, real=True)
        self._names.add(label)
        self.items.append((sym, expr))
        return sym

    def name_matrix(self, m: sp.Matrix, label: str) -> sp.Matrix:
        """Name every entry of ``m`` as ``label_i_j`` (or ``label_i`` for a column)."""
        if m.shape[1] == 1:
            return sp.Matrix([self.name(m[i, 0], f"{label}_{i}") for i in range(m.shape[0])])
        return sp.Matrix(m.shape[0], m.shape[1],
                         lambda i, j: self.name(m[i, j], f"{label}_{i}_{j}"))

    def __len__(self) -> int:
        return len(self.items)

    def required(self, exprs: list[sp.Expr]) -> list[tuple[sp.Symbol, sp.Expr]]:
        """The definitions that ``exprs`` depend on, directly or not, in evaluation order."""
        index = {sym: i for i, (sym, _) in enumerate(self.items)}
        needed: set[int] = set()
        stack = [s for e in exprs for s in sp.sympify(e).free_symbols if s in index]
        while stack:
            i = index[stack.pop()]
            if i in needed:
                continue
            needed.add(i)
            stack.extend(s for s in self.items[i][1].free_symbols if s in index)
        return [self.items[i] for i in sorted(needed)]
