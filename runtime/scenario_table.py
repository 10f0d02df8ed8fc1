"""The scenario registry's table (a light module: the command line builds its help from it without
loading the runtime). :mod:`.scenarios` makes each row a :class:`~.scenarios.Scenario` with its
``setup``; a new scenario is one row here."""

from __future__ import annotations

#: (name, title, friction on, control mode, lagging wing) of every scenario, in the order the CLI lists
#: them; a lagging wing (two wings only): the last wing's friction times scenario.lagging_friction_factor
SCENARIO_TABLE: tuple[tuple[str, str, bool, str, bool], ...] = (
    ("free", "(1) no friction, no control", False, "none", False),
    ("friction", "(2) friction, no control", True, "none", False),
    ("friction_pd", "(3) friction + PD", True, "pd", False),
    ("friction_fuzzy", "(4) friction + fuzzy adaptive PD", True, "fuzzy", False),
    ("friction_fuzzy_smooth", "(4s) friction + smooth fuzzy PD (the tuning variant)", True, "fuzzy_smooth",
     False),
    ("lagging_wing", "(5) two wings, wing 2's friction scaled, no control", True, "none", True),
    ("lagging_wing_fuzzy", "(5f) two wings, wing 2's friction scaled, fuzzy adaptive PD", True, "fuzzy", True),
)
#: what ``solardeploy simulate`` runs without --scenario (with two wings also the lagging wing's)
DEFAULT_SCENARIOS = ("free", "friction", "friction_pd", "friction_fuzzy")
TWO_WING_SCENARIOS = ("lagging_wing", "lagging_wing_fuzzy")
SCENARIO_NAMES = tuple(row[0] for row in SCENARIO_TABLE)
