"""The array's geometric constants, once: the mirror that makes wing 2 of wing 1, the span axis of a
flexible panel and the clamped-free beam's first bending mode. Plain numbers (no SymPy, no numpy):
the derivation (modeling/topology.py) makes them symbols' coefficients, the numeric references and
drawings (modeling/array_tree.py) and the configuration (modeling/schema.py) use them as floats.
"""

from __future__ import annotations

#: the mirror through the bus x-z plane, M = diag(1, -1, 1): wing 2 of a pair is wing 1's mirror image
#: (its root point (x, -y, z), its inertias M I M; docs/model.md "Wings")
MIRROR_DIAGONAL: tuple[int, int, int] = (1, -1, 1)
#: the torsion axis of a flexible joint: the span, +y of the deployed bus frame (both wings)
SPAN_AXIS: tuple[int, int, int] = (0, 1, 0)
#: beta L of the clamped-free beam's first bending mode (the root of cos(x) cosh(x) = -1), as the
#: digits the derivation reads (a SymPy Float of this text) and as a float
FIRST_MODE_BETA_L_DIGITS = "1.8751040687119611"
FIRST_MODE_BETA_L = float(FIRST_MODE_BETA_L_DIGITS)
