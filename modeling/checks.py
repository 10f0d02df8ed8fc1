"""The value checks of the configuration: each takes the dotted key and the value and returns the
checked value, or raises :class:`ConfigError` naming the key, the value and what is allowed.

Light (numpy only): the schema (:mod:`.schema`) names these checks field by field.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

#: the largest array the runtime's C integrator takes (SD_MAXH hinges = MAX_PANELS + 1)
MAX_PANELS = 31

Matrix3 = tuple[tuple[float, float, float], ...]
Vector3 = tuple[float, float, float]


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or outside its allowed range."""


#: a value echoed in a message is cut to this many characters
ECHO_CHARS = 80
#: the largest configuration, dispersion or tuning file read, bytes (the default is 4 KiB)
MAX_FILE_BYTES = 1 << 20


def shown(value: Any) -> str:
    """``repr(value)``, cut to ECHO_CHARS characters (a message never echoes a whole long string)."""
    text = repr(value)
    return text if len(text) <= ECHO_CHARS else f"{text[:ECHO_CHARS - 20]}... ({len(text)} characters)"


def bad_value(key: str, value: Any, allowed: str) -> ConfigError:
    return ConfigError(f"{key} = {shown(value)}: {allowed}")


def check_real(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise bad_value(key, value, "must be a number")
    x = float(value)
    if not math.isfinite(x):
        raise bad_value(key, value, "must be finite")
    return x


def check_positive(key: str, value: Any) -> float:
    x = check_real(key, value)
    if x <= 0.0:
        raise bad_value(key, value, "must be > 0")
    return x


#: the shortest scenario.duration, s: a deployment lasts seconds; below a millisecond the integrator's
#: first steps would fall under its h_min
MIN_DURATION = 1e-3


def check_duration(key: str, value: Any) -> float:
    x = check_real(key, value)
    if not x >= MIN_DURATION:
        raise bad_value(key, value, f"must be >= {MIN_DURATION:g} s (a deployment lasts seconds)")
    return x


def check_zero_or_one(key: str, value: Any) -> float:
    x = check_real(key, value)
    if x not in (0.0, 1.0):
        raise bad_value(key, value, "must be 0 or 1")
    return x


def check_probability(key: str, value: Any) -> float:
    x = check_real(key, value)
    if not 0.0 < x < 1.0:
        raise bad_value(key, value, "must be a probability in (0, 1)")
    return x


def check_nonnegative(key: str, value: Any) -> float:
    x = check_real(key, value)
    if x < 0.0:
        raise bad_value(key, value, "must be >= 0")
    return x


def check_vector(key: str, value: Any, length: int, element: Callable[[str, Any], float] = check_real) -> tuple:
    if not isinstance(value, list) or len(value) != length:
        raise bad_value(key, value, f"must be a list of {length} numbers")
    return tuple(element(f"{key}[{i}]", v) for i, v in enumerate(value))


def check_inertia(key: str, value: Any) -> Matrix3:
    if not isinstance(value, list) or len(value) != 3:
        raise bad_value(key, value, "must be a 3x3 list of lists")
    rows = tuple(check_vector(f"{key}[{i}]", row, 3) for i, row in enumerate(value))
    a = np.array(rows)
    scale = max(float(np.max(np.abs(a))), 1e-300)
    for i in range(3):
        for j in range(i + 1, 3):
            if abs(a[i, j] - a[j, i]) > 1e-12 * scale:
                raise bad_value(f"{key}[{i},{j}]", float(a[i, j]),
                            f"must equal {key}[{j},{i}] = {float(a[j, i])!r} (symmetric)")
    eig = np.linalg.eigvalsh(a)
    if eig[0] <= 0.0:
        shown = [float(f"{e:.6g}") for e in eig]
        raise bad_value(key, value, f"must be positive definite (eigenvalues {shown})")
    # principal moments of a physical body satisfy the triangle inequality
    for i in range(3):
        others = eig.sum() - eig[i]
        if eig[i] > others * (1.0 + 1e-12):
            raise bad_value(key, value, f"principal moments {eig.tolist()} violate the triangle inequality")
    return rows


def check_unit_axis(key: str, value: Any) -> Vector3:
    axis = check_vector(key, value, 3)
    norm = math.sqrt(sum(c * c for c in axis))
    if abs(norm - 1.0) > 1e-9:
        raise bad_value(key, value, f"must be a unit vector (norm is {norm!r})")
    return axis


def check_count(key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise bad_value(key, value, "must be an integer >= 1")
    if value < 1:
        raise bad_value(key, value, "must be an integer >= 1")
    return value


def check_factor(key: str, value: Any) -> float:
    value = check_real(key, value)
    if not value >= 1.0:
        raise bad_value(key, value, "must be >= 1 (an uncertainty factor or required ratio)")
    return value


def check_panel_count(key: str, value: Any) -> int:
    count = check_count(key, value)
    if count > MAX_PANELS:
        raise bad_value(key, value, f"must be <= {MAX_PANELS} (the largest array the C integrator takes)")
    return count


#: the flexible joints a panel takes at most ([panel.flex] joints; docs/model.md "Flexible panels"): 16 joints
#: x 2 rotations per panel keep the generated code and the highest discrete mode (about 5 kHz at M = 16
#: on the reference panel) within what the implicit integrator takes in a deployment
MAX_FLEX_JOINTS = 16


def check_flex_joint_count(key: str, value: Any) -> int:
    """M >= 0 flexible joints per panel (0: rigid panels)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise bad_value(key, value, f"must be an integer from 0 (rigid panels) to {MAX_FLEX_JOINTS}")
    if not 0 <= value <= MAX_FLEX_JOINTS:
        raise bad_value(key, value, f"must be an integer from 0 (rigid panels) to {MAX_FLEX_JOINTS}")
    return value


def check_damping_ratio(key: str, value: Any) -> float:
    """A modal damping ratio, 0 <= zeta < 1."""
    x = check_real(key, value)
    if not 0.0 <= x < 1.0:
        raise bad_value(key, value, "must be >= 0 and < 1 (a damping ratio of an underdamped mode)")
    return x


#: the wings a bus carries at most (docs/model.md "Wings": one, or a mirror pair)
MAX_WINGS = 2


def check_wing_count(key: str, value: Any) -> int:
    count = check_count(key, value)
    if count > MAX_WINGS:
        raise bad_value(key, value, f"must be 1 or {MAX_WINGS} (one wing, or a pair on the bus)")
    return count


def check_flag(key: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise bad_value(key, value, "must be true or false")
    return value


def check_choice(key: str, value: Any, allowed: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise bad_value(key, value, f"must be one of {', '.join(allowed)}")
    return value
