"""Hinges named by the bodies they join, with the one numbering convention of every output.

Hinge k is numbered from 0, as its columns and variables are (``theta[k]``, ``radial_load[k]``,
the FMU's ``theta[k]``): hinge 0 joins the bus and the yoke, hinge 1 the yoke and panel 1, hinge
k >= 2 panel k-1 and panel k (panels are numbered from 1, root to tip).
"""

from __future__ import annotations

NUMBERING = ("hinges are numbered from 0 as in theta[k]: hinge 0 joins the bus and the yoke, "
             "hinge 1 the yoke and panel 1, hinge k the panels k-1 and k")


def joined_bodies(k: int, wings: int = 1, n_hinges: int | None = None) -> str:
    """'bus-yoke', 'yoke-panel 1', 'panel 1-panel 2', ... for hinge k (0-based); with two wings
    (``n_hinges`` of both, numbered wing by wing) 'wing 2 bus-yoke', ..."""
    if k < 0:
        raise ValueError(f"hinge index {k}: must be >= 0")
    prefix = ""
    if wings > 1 and n_hinges:
        per_wing = n_hinges // wings
        prefix, k = f"wing {k // per_wing + 1} ", k % per_wing
    if k == 0:
        return prefix + "bus-yoke"
    if k == 1:
        return prefix + "yoke-panel 1"
    return prefix + f"panel {k - 1}-panel {k}"


def hinge_label(k: int, wings: int = 1, n_hinges: int | None = None) -> str:
    """'hinge 0 (bus-yoke)': the index of its columns and the bodies it joins."""
    return f"hinge {k} ({joined_bodies(k, wings, n_hinges)})"


def hinge_list(indices: list[int]) -> str:
    """'hinge 2 (yoke-panel 1)' or 'hinges 0 (bus-yoke), 2 (panel 1-panel 2)'."""
    if len(indices) == 1:
        return hinge_label(indices[0])
    return "hinges " + ", ".join(f"{k} ({joined_bodies(k)})" for k in indices)


def array_description(panels: int, wings: int = 1) -> str:
    """'a 3-panel solar array' or 'two 3-panel solar array wings' (``panels`` per wing)."""
    if wings == 1:
        return f"a {panels}-panel solar array"
    count = {2: "two"}.get(wings, str(wings))
    return f"{count} {panels}-panel solar array wings"
