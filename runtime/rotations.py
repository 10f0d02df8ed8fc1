"""Rotation matrices of the state as numbers (docs/model.md frames): a hinge's Rot(a, phi) and the
bus attitude's R_NB, for the runtime's derived quantities, drawings and couplings."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def axis_rotation(axis: Sequence[float], angle: float | np.ndarray) -> np.ndarray:
    """Rot(axis, angle) by Rodrigues' formula, child components to parent components: (3, 3) for a
    scalar angle, (n, 3, 3) for n angles [rad]."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    phi = np.asarray(angle, float)
    c, s = np.cos(phi)[..., None, None], np.sin(phi)[..., None, None]
    return c * np.eye(3) + s * k + (1.0 - c) * np.outer(a, a)


def quaternion_rotation(quat: Sequence[float]) -> np.ndarray:
    """R_NB (bus components to N components) of the bus quaternion (w, x, y, z), normalised first."""
    w, x, y, z = np.asarray(quat, float) / np.linalg.norm(quat)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
