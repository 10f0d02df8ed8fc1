"""The scenario registry's table (a light module: the command line builds its help from it without
loading the runtime). :mod:`.scenarios` makes each row a :class:`~.scenarios.Scenario` with its
``setup``; a new scenario is one row here."""

from __future__ import annotations

#: (name, title, friction on, control mode) of every scenario, in the order the CLI lists them
SCENARIO_TABLE: tuple[tuple[str, str, bool, str], ...] = (
    ("free", "(1) no friction, no control", False, "none"),
    ("friction", "(2) friction, no control", True, "none"),
    ("friction_pd", "(3) friction + PD", True, "pd"),
    ("friction_fuzzy", "(4) friction + fuzzy adaptive PD", True, "fuzzy"),
    ("friction_fuzzy_smooth", "(4s) friction + smooth fuzzy PD (the tuning variant)", True, "fuzzy_smooth"),
)
#: what ``solardeploy simulate`` runs without --scenario
DEFAULT_SCENARIOS = ("free", "friction", "friction_pd", "friction_fuzzy")
SCENARIO_NAMES = tuple(row[0] for row in SCENARIO_TABLE)
