"""The hinge wrench split into the loads a hinge specification limits: the radial force, the axial
force and the bending moment (docs/model.md). Plain arithmetic on indexable entries, so that the one
formula serves SymPy (the friction law, modeling/loads.py), CasADi (the exported ``hinge_loads``
the C core calls, the tuning graph) and floats alike; this module imports neither.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any


def split_wrench(wrench: Any, axis: Any) -> tuple[list, Any, list]:
    """The hinge wrench apart: (F_r, F_a, M_b), the force normal to the axis (3 components), the
    force along it, the moment normal to it (3), in the wrench's components (docs/model.md).

    ``wrench`` = [F; M] (6 entries) is the interaction wrench of the parent on the child at the
    hinge point, child components; ``axis`` the unit hinge axis (3) in the same components. Plain
    arithmetic on indexable entries, so that the one formula serves SymPy (the friction law),
    CasADi (the exported ``hinge_loads`` the C core calls, the tuning graph) and floats alike.
    """
    f = [wrench[i] for i in range(3)]
    m = [wrench[3 + i] for i in range(3)]
    a = [axis[i] for i in range(3)]
    f_axial = f[0] * a[0] + f[1] * a[1] + f[2] * a[2]
    m_axial = m[0] * a[0] + m[1] * a[1] + m[2] * a[2]
    return ([f[i] - f_axial * a[i] for i in range(3)], f_axial, [m[i] - m_axial * a[i] for i in range(3)])


def squared_norm(v: Sequence[Any]) -> Any:
    """|v|^2 of a few entries, summed in order."""
    return v[0] * v[0] + v[1] * v[1] + v[2] * v[2]


def hinge_load_magnitudes(wrench: Any, axis: Any, sqrt: Callable[[Any], Any],
                          absolute: Callable[[Any], Any]) -> tuple[Any, Any, Any]:
    """(|F_r|, |F_a|, |M_b|) of a hinge wrench, N, N, N m: :func:`split_wrench`'s parts measured
    with the backend's ``sqrt`` and ``absolute``."""
    f_radial, f_axial, m_bending = split_wrench(wrench, axis)
    return sqrt(squared_norm(f_radial)), absolute(f_axial), sqrt(squared_norm(m_bending))
