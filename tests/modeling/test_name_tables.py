"""The name tables: each C enum, Python check and command-line choice list is made from its one
registry (modeling/name_tables.py). The emitted headers are read back, not regenerated."""

from __future__ import annotations

import re

import pytest

from solardeploy.cli import build_parser
from solardeploy.modeling.config import ConfigError, load_config_for
from solardeploy.modeling.name_tables import (
    BENCH_SECTIONS,
    BUILT_IN_SCENARIOS,
    CONTROL_MODES,
    INTEGRATOR_METHODS,
    STRICT_FLAGS,
    Registry,
    ScenarioRow,
)
from solardeploy.runtime.integrator_options import IntegratorOptions
from solardeploy.runtime.model_store import COMMITTED_TREE


def _defines(path, prefix: str) -> dict[str, int]:
    """``#define <prefix>NAME <int>`` of a generated header, by NAME."""
    text = path.read_text(encoding="utf-8")
    return {m[1]: int(m[2]) for m in re.finditer(rf"^#define {prefix}(\w+) (-?\d+)\b", text, re.M)}


def _choices(parser, *command: str, option: str) -> tuple[str, ...]:
    sub = next(a for a in parser._actions if a.dest == "command").choices[command[0]]
    return tuple(next(a for a in sub._actions if option in a.option_strings).choices)


@pytest.mark.parametrize("model", ["array3_stribeck", "array3_lugre"])
def test_the_c_enums_are_the_registries(model):
    header = COMMITTED_TREE / model / f"{model}_sim.h"
    up = model.upper()
    assert _defines(header, f"{up}_SIM_METHOD_") == {m.name.upper(): m.number for m in INTEGRATOR_METHODS}
    assert _defines(header, f"{up}_SIM_CONTROL_") == {m.name.upper(): m.number for m in CONTROL_MODES}
    tables = (COMMITTED_TREE / model / "sim_tables.h").read_text(encoding="utf-8")
    assert f"#define SD_N_METHODS {len(INTEGRATOR_METHODS)}\n" in tables
    fixed = " || ".join(f"(m) == SD_METHOD_{m.name.upper()}" for m in INTEGRATOR_METHODS if m.fixed_step)
    assert f"#define SD_METHOD_IS_FIXED(m) ({fixed})\n" in tables
    # the core's own check of a method number has no list of its own any more
    api = (COMMITTED_TREE / model / "sim_api.c").read_text(encoding="utf-8")
    assert "o->method >= SD_N_METHODS" in api and "SD_METHOD_RK4 ||" not in api


def test_the_command_line_choices_are_the_registries():
    parser = build_parser()
    assert _choices(parser, "simulate", option="--method") == INTEGRATOR_METHODS.names
    assert _choices(parser, "bench", option="--section") == BENCH_SECTIONS.names
    scenario_help = next(a for a in next(a for a in parser._actions if a.dest == "command")
                         .choices["simulate"]._actions if "--scenario" in a.option_strings).help
    assert all(name in scenario_help for name in BUILT_IN_SCENARIOS.names)


def test_the_python_checks_name_the_registries_entries():
    allowed = ", ".join(INTEGRATOR_METHODS.names)
    with pytest.raises(ValueError, match=rf"integrator\.method = 'euler': allowed {allowed}"):
        IntegratorOptions(method="euler").check()
    with pytest.raises(ConfigError, match=r"control.*must be one of none, pd, fuzzy, fuzzy_smooth"):
        load_config_for(None, sets=['scenario.extra=[{name = "mine", friction = true, control = "lqr"}]'])
    with pytest.raises(ConfigError, match=r"is a built-in scenario's name"):
        load_config_for(None, sets=['scenario.extra=[{name = "friction", friction = true, control = "pd"}]'])


def test_a_registry_refuses_a_repeated_name_and_names_what_is_allowed():
    with pytest.raises(ValueError, match=r"a name appears twice"):
        Registry("x", (ScenarioRow("a", "", False, "none"), ScenarioRow("a", "", False, "none")))
    with pytest.raises(ValueError, match=r"scenario b: control = 'lqr': allowed none, pd"):
        ScenarioRow("b", "", False, "lqr")
    assert CONTROL_MODES["pd"].function == "pd_controller"


def test_the_runtime_compiles_with_the_strict_flags_the_packages_use():
    """One list: the packages' Makefile and CMake add the warnings, the runtime also the C standard."""
    makefile = (COMMITTED_TREE / "array3_stribeck" / "Makefile").read_text(encoding="utf-8")
    cmake = (COMMITTED_TREE / "array3_stribeck" / "CMakeLists.txt").read_text(encoding="utf-8")
    warnings = " ".join(STRICT_FLAGS[1:])
    assert STRICT_FLAGS[0] == "-std=c99" and f"$(if $(WERROR),{warnings})" in makefile
    assert f"PRIVATE {warnings})" in cmake and "override CFLAGS += -std=c99 -fPIC" in makefile
