"""The rigid pieces of a flexible panel (docs/model.md "Flexible panels"): one rule for the symbolic
derivation (:mod:`.topology`, SymPy) and the numeric references (:mod:`.array_tree`, numpy).

A panel of mass m, length L and inertia I (about its CoM, panel axes) with M flexible joints is
M + 1 rigid pieces along its span (+y of the deployed panel frame):

- without a root fitting, joints at (j + 1/2) L/M from the hinge: half-length pieces at both ends
  and M - 1 of length L/M between;
- with a rigid root fitting of length r (``panel.flex.root_length``) and added mass m_f
  (``panel.flex.root_mass``, at the fitting's centre r/2), the Hencky rule over the remaining span
  L_r = L - r: joints at r + (j + 1/2) L_r/M, so the root piece is the fitting and the chain's first
  half piece, of length r + L_r/(2M), rigid together.

A piece of length l carries the panel's mass per length, m l / L, and inertia
(I - (m L^2/12) P) l / L + (m l / L)(l^2/12) P about its own CoM (P = diag(1, 0, 1), the axes normal to
the span); the root piece with a fitting adds m_f at r/2 and takes the parallel-axis terms of both
parts about their common CoM. The straight assembly then has the panel's mass, CoM and inertia
plus the fitting's point mass (tested to 1e-12).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Piece:
    """One rigid piece: mass (kg), length along the span (m), its CoM's distance from its proximal
    end along the span (m; None: mid-length) and inertia about its CoM (kg m^2, panel axes)."""

    mass: Any
    length: Any
    inertia: Any
    com: Any = None


def panel_pieces(mass: Any, length: Any, inertia: Any, joints: int, normal: Any,
                 fraction: Callable[[int, int], Any], root_length: Any = None, root_mass: Any = None
                 ) -> list[Piece]:
    """The M + 1 pieces (module docstring) of a panel with ``joints`` = M flexible joints; the panel
    itself for M = 0. ``normal`` is P in the backend's matrix type, ``fraction(n, d)`` the number
    n/d in the backend's arithmetic (an exact rational for SymPy). ``root_length`` None: no fitting
    (the reference rule, expression for expression); otherwise the fitting of that length with
    ``root_mass`` added at its centre."""
    if not joints:
        return [Piece(mass, length, inertia)]
    plate = inertia - mass * length**2 / 12 * normal
    if root_length is None:
        end = fraction(1, 2 * joints)
        fractions = [end] + [fraction(1, joints)] * (joints - 1) + [end]
        out = []
        for f in fractions:
            piece_length = f * length
            out.append(Piece(mass * f, piece_length, plate * f + mass * f * piece_length**2 / 12 * normal))
        return out
    span = length - root_length  # the chain's span L_r
    per_length = mass / length
    lengths = ([root_length + span * fraction(1, 2 * joints)] + [span * fraction(1, joints)] * (joints - 1)
               + [span * fraction(1, 2 * joints)])
    out = []
    for i, piece_length in enumerate(lengths):
        uniform = per_length * piece_length
        own = plate * (piece_length / length) + uniform * piece_length**2 / 12 * normal
        if i:
            out.append(Piece(uniform, piece_length, own))
            continue
        total = uniform + root_mass
        com = (uniform * piece_length / 2 + root_mass * root_length / 2) / total
        own = (own + uniform * (piece_length / 2 - com) ** 2 * normal
               + root_mass * (root_length / 2 - com) ** 2 * normal)
        out.append(Piece(total, piece_length, own, com))
    return out


def chain_span(length: Any, root_length: Any = None) -> Any:
    """The span the Hencky chain covers: L, or L - root_length with a root fitting."""
    return length if root_length is None else length - root_length
