"""Scenarios a user declares in the configuration (``[[scenario.extra]]``), checked as the rest of
the configuration is: every entry names its key, its value and what is allowed.

Each entry: ``name`` (a new scenario name: lower case letters, digits, ``_``), ``friction``
(true/false: hinge friction on or off), ``control`` (an attitude control mode: none, pd, fuzzy,
fuzzy_smooth), and optionally ``initial_angles`` (rad, one per hinge; default
``scenario.initial_angles``) and ``duration`` (s; default ``scenario.duration``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from solardeploy.modeling.checks import bad_value, check_duration, check_flag, check_real
from solardeploy.modeling.name_tables import BUILT_IN_SCENARIOS, CONTROL_MODES

_NAME = re.compile(r"^[a-z][a-z0-9_]{0,39}$")
_KEYS = ("name", "friction", "control", "initial_angles", "duration")


@dataclass(frozen=True)
class UserScenario:
    """One declared scenario (angles in rad, duration in s; None: the configuration's own)."""

    name: str
    friction: bool
    control: str
    initial_angles: tuple[float, ...] | None = None
    duration: float | None = None

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "friction": self.friction, "control": self.control}
        if self.initial_angles is not None:
            out["initial_angles"] = list(self.initial_angles)
        if self.duration is not None:
            out["duration"] = self.duration
        return out


def check_user_scenarios(key: str, value: Any, n_hinges: int) -> tuple[UserScenario, ...]:
    """The checked list of ``[[scenario.extra]]`` tables; ConfigError naming the entry's key."""
    if not isinstance(value, list | tuple):
        raise bad_value(key, value, "must be a list of tables ([[scenario.extra]] entries)")
    out: list[UserScenario] = []
    for i, entry in enumerate(value):
        where = f"{key}[{i}]"
        if isinstance(entry, UserScenario):
            entry = entry.as_dict()
        if not isinstance(entry, Mapping):
            raise bad_value(where, entry, "must be a table with name, friction, control (and optionally "
                                      "initial_angles, duration)")
        unknown = sorted(set(entry) - set(_KEYS))
        if unknown:
            raise bad_value(f"{where}.{unknown[0]}", entry[unknown[0]],
                        f"unknown key (allowed: {', '.join(_KEYS)})")
        for required in ("name", "friction", "control"):
            if required not in entry:
                raise bad_value(f"{where}.{required}", "(missing)", "is required")
        name = entry["name"]
        if not isinstance(name, str) or not _NAME.match(name):
            raise bad_value(f"{where}.name", name, "must be 1 to 40 of a-z, 0-9, _ (starting with a letter)")
        if name in BUILT_IN_SCENARIOS or name in [s.name for s in out]:
            taken = "a built-in scenario" if name in BUILT_IN_SCENARIOS else "an earlier entry"
            raise bad_value(f"{where}.name", name, f"is {taken}'s name: choose another (built-in: "
                                               f"{', '.join(BUILT_IN_SCENARIOS.names)})")
        control = entry["control"]
        if not isinstance(control, str) or control not in CONTROL_MODES:
            raise bad_value(f"{where}.control", control, f"must be one of {', '.join(CONTROL_MODES.names)}")
        angles = entry.get("initial_angles")
        if angles is not None:
            if not isinstance(angles, list | tuple) or len(angles) != n_hinges:
                raise bad_value(f"{where}.initial_angles", angles,
                            f"must be a list of {n_hinges} entries (one per hinge: panel.count + 1)")
            angles = tuple(check_real(f"{where}.initial_angles[{k}]", a) for k, a in enumerate(angles))
        duration = entry.get("duration")
        if duration is not None:
            duration = check_duration(f"{where}.duration", duration)
        friction = check_flag(f"{where}.friction", entry["friction"])
        out.append(UserScenario(name, friction, control, angles, duration))
    return tuple(out)
