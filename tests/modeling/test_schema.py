"""The one configuration schema: every key once, and what derives from it agrees with it."""

from __future__ import annotations

import tomllib

import pytest

from solardeploy.modeling.config import (
    PER_HINGE_KEYS,
    ConfigError,
    config_from_dict,
    flattened_sections,
    load_config,
    with_panel_count,
)
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.modeling.parameters import ParameterSet
from solardeploy.modeling.schema import (
    FIELDS,
    SECTIONS,
    default_data,
    default_toml,
    describe,
    field,
    format_name,
    parse_name,
)


def test_every_key_of_the_default_is_a_field_and_every_field_a_key():
    text = flattened_sections(tomllib.loads(default_toml()))  # [panel.flex] nests in [panel]
    assert [s.name for s in SECTIONS] == list(text)
    assert {f.name for f in FIELDS} == {f"{s}.{k}" for s, table in text.items() for k in table}
    assert text == default_data()
    built = load_config().to_dict()  # every default passes its own field's check
    assert built == default_data()


def test_the_parameter_vector_is_the_fields_marked_in_p():
    """p's entries are the in_p fields' scalars (with their units), the law's own keys only."""
    params = ParameterSet(ModelSpec.of())
    names = {n.split("[")[0] for n in params.names}
    in_p = {f.name for f in FIELDS if f.in_p is True}  # "flex": a flexible model's only
    flexible = {n.split("[")[0] for n in ParameterSet(ModelSpec.of(flex_joints=2)).names}
    assert flexible - names == {f.name for f in FIELDS if f.in_p == "flex"}
    others = {"friction.sigma0", "friction.sigma1", "friction.static_torque", "friction.dynamic_torque",
              "friction.stribeck_rate", "friction.tanh_rate"}  # the LuGre and torque laws' keys
    assert names == in_p - others
    assert "friction.tanh_velocity" not in {n for n in ParameterSet(ModelSpec.of(law="lugre")).names}
    units = {e.name.split("[")[0]: e.unit for e in params.entries}
    assert all(units[f.name] == f.unit for f in FIELDS if f.name in units)
    assert [n for n in params.names if n.startswith("hinges.axes")][:4] == [
        "hinges.axes[0,0]", "hinges.axes[0,1]", "hinges.axes[0,2]", "hinges.axes[1,0]"]


def test_dotted_names_parse_and_format_back():
    for name, parts in (("latch.k", ("latch", "k", ())), ("control.kp[2]", ("control", "kp", (2,))),
                        ("hinges.axes[3,1]", ("hinges", "axes", (3, 1)))):
        assert parse_name(name) == parts
        assert format_name(*parts) == name
    for bad in ("latch", "latch.k[", "Latch.k", "latch.k[1,]", "latch.k extra"):
        assert parse_name(bad) is None


def test_describe_lists_every_key_with_unit_and_default():
    text = describe()
    for f in FIELDS:
        assert f"  {f.key} " in text
        assert f"[{f.unit}]" in text
    assert "(structure)" in text and "(p)" in text and "(runtime)" in text


def test_unknown_key_names_the_allowed_ones():
    with pytest.raises(ConfigError, match=r"unknown configuration key"):
        field("springs.preload")
    data = default_data()
    data["springs"]["preload"] = 0.5
    allowed = r"springs\.preload = 0\.5: unknown key \(allowed: k_drive, residual_torque\)"
    with pytest.raises(ConfigError, match=allowed):
        config_from_dict(data)


def test_per_hinge_rules_come_from_the_schema():
    assert PER_HINGE_KEYS == tuple((f.section, f.key) for f in FIELDS if f.per_hinge)
    data = with_panel_count(default_data(), 5)
    assert data["hinges"]["axes"][-2:] == [[0, 0, 1], [0, 0, -1]]  # the accordion fold continues
    assert data["hinges"]["deployed_angle"][-1] == data["hinges"]["deployed_angle"][3]
    cfg = config_from_dict(data)
    assert cfg.hinge_count == 6 and len(cfg.scenario.initial_angles) == 6
    bad = default_data()
    bad["hinges"]["stowed_angle"] = [0.0] * 3
    bad["scenario"]["initial_angles"] = [0.0] * 5
    wrong = r"wrong: hinges\.stowed_angle \(3 entries\), scenario\.initial_angles"
    with pytest.raises(ConfigError, match=wrong):
        config_from_dict(bad)  # every wrong length at once
