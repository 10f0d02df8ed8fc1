"""The physical checks of a parameter vector p: one table, from the schema's checks, that every
entry point taking p applies (the configuration, the Python API, the C core's ``create`` and
``set_parameters``, the FMU, tuning).

The table (plain JSON data, carried by the manifest as ``physical_checks`` and emitted into the
C core's tables) holds:

- ``bounds``: per entry of p, its lower bound where the schema's check has one: ``{"min": 0,
  "exclusive": true}`` for a mass, a length or a pin radius (> 0), ``{"min": 0, "exclusive":
  false}`` for a stiffness, a damping, a friction coefficient, a preload (>= 0); a cable loop's
  stiffness may also be ``"or"`` -1, the rule's; ``{"min": 0, "exclusive": false, "binary": true}``
  for an entry that is 0 or 1 (the latch's discrete states, a two-way choice such as
  ``latch.model``); null for none;
- ``inertias``: each inertia matrix (the bus's, the yoke's, every panel's): its name and the index
  of its 9 row-major entries; symmetric (to 1e-12 relative) and positive definite;
- ``ordered``: pairs (a, b, strict) with p[a] < p[b] (strict) or p[a] <= p[b]: the latch offsets
  x1 < x2 and x3 < x4, mu_dynamic <= mu_static;
- ``unit_vectors``: each hinge axis (3 entries), of length 1 to 1e-9.

The configuration's own checks (modeling/schema.py, modeling/config.py) are stricter where a
table cannot say it (the triangle inequality of principal moments, the travel of each hinge
between its stops); the C side checks what the table holds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from solardeploy.modeling.checks import (
    check_damping_ratio,
    check_factor,
    check_nonnegative,
    check_positive,
    check_zero_or_one,
)
from solardeploy.modeling.friction_laws import FRICTION_LAWS
from solardeploy.modeling.schema import FIELDS, RULE, parse_name

#: the lower bound each of the schema's number checks implies: (minimum, exclusive)
_BOUND_OF_CHECK = {check_positive: (0.0, True), check_nonnegative: (0.0, False), check_factor: (1.0, False),
                   check_damping_ratio: (0.0, False)}
#: (a, b, strict): p[a] < p[b] when strict, else p[a] <= p[b]
ORDERED = (("latch.x1_offset", "latch.x2_offset", True), ("latch.x3_offset", "latch.x4_offset", True),
           ("friction.mu_dynamic", "friction.mu_static", False))
#: the entries a friction law zeroes for the scenarios without friction (0 is physical there)
_ZERO_FRICTION = frozenset(name for law in FRICTION_LAWS.values() for name in law.zero_friction)
SYMMETRY_TOLERANCE = 1e-12  #: relative to the matrix's largest entry
UNIT_TOLERANCE = 1e-9


def _field_of(name: str) -> Any:
    parsed = parse_name(name)
    if parsed is None:
        return None
    section, key, _ = parsed
    return next((f for f in FIELDS if f.section == section and f.key == key), None)


def physical_checks(names: Sequence[str]) -> dict[str, Any]:
    """The table of checks of a p with these entry names (see the module docstring)."""
    position = {n: i for i, n in enumerate(names)}
    bounds: list[dict[str, Any] | None] = []
    for name in names:
        f = _field_of(name)
        bound = _BOUND_OF_CHECK.get(f.check) if f is not None else None
        if bound is not None and f.name in _ZERO_FRICTION:  # 0: the frictionless scenarios' p
            bound = (0.0, False)
        entry = None if bound is None else {"min": bound[0], "exclusive": bound[1]}
        if f is not None and (f.check is check_zero_or_one or (f.shape == "choice" and len(f.choices) == 2)):
            entry = {"min": 0.0, "exclusive": False, "binary": True}
        if entry is not None and f.shape == "per_loop":
            entry["or"] = RULE  # an empty list in the configuration: the rule's stiffness
        bounds.append(entry)
    inertias, unit_vectors = [], []
    for i, name in enumerate(names):
        f, parsed = _field_of(name), parse_name(name)
        if f is None or parsed is None:
            continue
        base, index = f"{parsed[0]}.{parsed[1]}", parsed[2]
        if f.shape in ("matrix3", "per_panel_or_matrix3") and index[-2:] == (0, 0):
            label = base if len(index) == 2 else f"{base}[{index[0]}]"  # the bus's, or panel k's
            inertias.append({"name": label, "start": i})
        if f.shape == "per_hinge_axis" and index[-1] == 0:
            unit_vectors.append({"name": f"{base}[{index[0]}]", "start": i})
    ordered = [{"a": position[a], "b": position[b], "strict": strict} for a, b, strict in ORDERED
               if a in position and b in position]
    return {"bounds": bounds, "inertias": inertias, "ordered": ordered, "unit_vectors": unit_vectors}


def _leading_minors(m: Sequence[Sequence[float]]) -> list[float]:
    """The leading principal minors of a symmetric 3x3 matrix (all > 0: positive definite,
    Sylvester's criterion, the test the C core makes too)."""
    d1 = m[0][0]
    d2 = m[0][0] * m[1][1] - m[0][1] * m[1][0]
    d3 = (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
          + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
    return [d1, d2, d3]


def parameter_problem(table: Mapping[str, Any], names: Sequence[str], p: Sequence[float]) -> str | None:
    """Why ``p`` is not physical (the first violation, naming the entry, its value and what is
    allowed), or None. Non-finite entries are named too."""
    for name, value in zip(names, p, strict=True):
        if not math.isfinite(value):
            return f"parameter {name} = {value!r}: must be finite"
    for name, value, bound in zip(names, p, table["bounds"], strict=True):
        if bound is None:
            continue
        low, exclusive = bound["min"], bound["exclusive"]
        if "or" in bound and value == bound["or"]:
            continue
        if bound.get("binary"):
            if value not in (0.0, 1.0):
                return f"parameter {name} = {float(value)!r}: must be 0 or 1"
            continue
        if (value <= low) if exclusive else (value < low):
            also = f" (or {bound['or']:g}: the rule)" if "or" in bound else ""
            return f"parameter {name} = {float(value)!r}: must be {'>' if exclusive else '>='} {low:g}{also}"
    for inertia in table["inertias"]:
        s = inertia["start"]
        m = [[float(p[s + 3 * r + c]) for c in range(3)] for r in range(3)]
        scale = max(max(abs(v) for row in m for v in row), 1e-300)
        for r in range(3):
            for c in range(r + 1, 3):
                if abs(m[r][c] - m[c][r]) > SYMMETRY_TOLERANCE * scale:
                    return (f"parameter {names[s + 3 * r + c]} = {m[r][c]!r}: must equal "
                            f"{names[s + 3 * c + r]} = {m[c][r]!r} ({inertia['name']} is symmetric)")
        if min(_leading_minors(m)) <= 0.0:
            return f"parameter {inertia['name']} = {m}: must be positive definite (an inertia)"
    for pair in table["ordered"]:
        a, b, strict = pair["a"], pair["b"], pair["strict"]
        if (p[a] >= p[b]) if strict else (p[a] > p[b]):
            return (f"parameter {names[a]} = {float(p[a])!r}: must be {'<' if strict else '<='} {names[b]} = "
                    f"{float(p[b])!r}")
    for axis in table["unit_vectors"]:
        s = axis["start"]
        norm = math.sqrt(sum(float(p[s + i]) ** 2 for i in range(3)))
        if abs(norm - 1.0) > UNIT_TOLERANCE:
            return f"parameter {axis['name']} has length {norm!r}: must be a unit vector"
    return None
