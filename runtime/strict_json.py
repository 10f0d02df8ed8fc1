"""Strict JSON: every file solardeploy writes parses with any JSON reader (JavaScript's
``JSON.parse``, jq), so no ``Infinity`` or ``NaN``.

A non-finite number is written as ``null``, and the file's top-level ``non_finite`` object says
what it was: a JSON Pointer (RFC 6901) to each such value -> ``"Infinity"``, ``"-Infinity"`` or
``"NaN"``. (The static motorization ratio of a frictionless hinge, say, is infinite: there is
nothing to overcome.) :func:`restore` puts the values back for solardeploy's own readers.
"""

from __future__ import annotations

import json
import math
from typing import Any

NON_FINITE = "non_finite"


def _pointer_part(key: object) -> str:
    return str(key).replace("~", "~0").replace("/", "~1")


def _finite(value: Any, pointer: str, found: dict[str, str]) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        found[pointer] = "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")
        return None
    if isinstance(value, dict):
        return {k: _finite(v, f"{pointer}/{_pointer_part(k)}", found) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v, f"{pointer}/{i}", found) for i, v in enumerate(value)]
    if hasattr(value, "dtype") and hasattr(value, "tolist"):  # a numpy scalar or array
        return _finite(value.tolist(), pointer, found)
    return value


def finite(document: dict[str, Any]) -> dict[str, Any]:
    """``document`` with every non-finite number null and listed under ``non_finite``."""
    found: dict[str, str] = {}
    clean = _finite({k: v for k, v in document.items() if k != NON_FINITE}, "", found)
    if found:
        clean[NON_FINITE] = found
    return clean


def dumps(document: dict[str, Any], **options: Any) -> str:
    """Strict JSON text of ``document`` (see the module docstring)."""
    return json.dumps(finite(document), allow_nan=False, **options)


def restore(document: dict[str, Any]) -> dict[str, Any]:
    """``document`` as solardeploy wrote it, the ``non_finite`` values back in place (pointers
    that do not lead to a null are left alone)."""
    notes = document.pop(NON_FINITE, None)
    if not isinstance(notes, dict):
        return document
    values = {"Infinity": math.inf, "-Infinity": -math.inf, "NaN": math.nan}
    for pointer, word in notes.items():
        if word not in values or not isinstance(pointer, str) or not pointer.startswith("/"):
            continue
        parts = [p.replace("~1", "/").replace("~0", "~") for p in pointer[1:].split("/")]
        node: Any = document
        try:
            for part in parts[:-1]:
                node = node[int(part)] if isinstance(node, list) else node[part]
            last: Any = int(parts[-1]) if isinstance(node, list) else parts[-1]
            if node[last] is None:
                node[last] = values[word]
        except (KeyError, IndexError, ValueError, TypeError):
            continue
    return document
