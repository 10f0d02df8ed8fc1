"""Configuration: TOML file -> validated, frozen :class:`Config`.

SI units throughout (m, kg, s, rad, N, N m). Frames and sign conventions are those of the
project's docs/model.md: body frames are parallel to the bus frame in the deployed configuration,
the array extends along +y of the bus, inertias are about each body's centre of mass in its
own axes.

Every key is defined once, in :data:`solardeploy.modeling.schema.FIELDS` (shape, unit, check,
default, description): the section dataclasses, the validation and the default TOML derive
from it. A user file is read over the default (equal to the reference configuration): every key
it gives replaces the default, keys it omits keep the default. Unknown sections or keys are
errors, so a typo never passes silently. Every error is a :class:`ConfigError` whose message
names the dotted key, the value and what is allowed.
"""

from __future__ import annotations

import json
import sys
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, make_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from solardeploy.modeling.checks import (  # noqa: F401  (re-exported: the configuration's API)
    ECHO_CHARS,
    MAX_FILE_BYTES,
    MAX_PANELS,
    MAX_WINGS,
    MIN_DURATION,
    ConfigError,
    Matrix3,
    Vector3,
    bad_value,
    check_choice,
    check_count,
    check_duration,
    check_factor,
    check_inertia,
    check_nonnegative,
    check_panel_count,
    check_positive,
    check_real,
    check_unit_axis,
    check_vector,
    check_wing_count,
    shown,
)
from solardeploy.modeling.friction_laws import FRICTION_LAWS
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.modeling.schema import (
    PER_HINGE_FIELDS,
    RESIZED_FIELDS,
    SECTIONS,
    Field,
    Section,
    default_toml,
    field,
    is_matrix,
    parse_name,
    per_panel,
    section_fields,
    toml_value,
)
from solardeploy.modeling.structure import Structure
from solardeploy.modeling.user_scenarios import UserScenario

#: the registered friction-law names (modeling/friction_laws.py is the registry)


# ----------------------------------------------------------------------------- dataclasses
def _section_class(section: Section) -> type:
    """The frozen dataclass of one section, its fields those of the schema (in its order)."""
    cls = make_dataclass(section.type_name, [(f.key, Any) for f in section_fields(section.name)], frozen=True)
    cls.__doc__ = f"[{section.name}]: {section.doc} (fields: modeling/schema.py)."
    cls.__module__ = __name__
    return cls


#: the section dataclasses by section name (BusConfig, ..., RequirementsConfig), from the schema
SECTION_CLASSES: dict[str, type] = {s.name: _section_class(s) for s in SECTIONS}
BusConfig = SECTION_CLASSES["bus"]
YokeConfig = SECTION_CLASSES["yoke"]
WingsConfig = SECTION_CLASSES["wings"]
PanelConfig = SECTION_CLASSES["panel"]
PanelFlexConfig = SECTION_CLASSES["panel.flex"]
HingesConfig = SECTION_CLASSES["hinges"]
SpringsConfig = SECTION_CLASSES["springs"]
CclConfig = SECTION_CLASSES["ccl"]
LatchConfig = SECTION_CLASSES["latch"]
StowedStopConfig = SECTION_CLASSES["stowed_stop"]
FrictionConfig = SECTION_CLASSES["friction"]
ControlConfig = SECTION_CLASSES["control"]
ScenarioConfig = SECTION_CLASSES["scenario"]
MarginsConfig = SECTION_CLASSES["margins"]
RequirementsConfig = SECTION_CLASSES["requirements"]
RigConfig = SECTION_CLASSES["rig"]
RigSupportConfig = SECTION_CLASSES["rig.support"]
AirConfig = SECTION_CLASSES["air"]


@dataclass(frozen=True)
class Config:
    """The whole validated configuration."""

    bus: BusConfig
    yoke: YokeConfig
    wings: WingsConfig
    panel: PanelConfig
    panel_flex: PanelFlexConfig  #: [panel.flex]
    hinges: HingesConfig
    springs: SpringsConfig
    ccl: CclConfig
    latch: LatchConfig
    stowed_stop: StowedStopConfig
    friction: FrictionConfig
    control: ControlConfig
    scenario: ScenarioConfig
    margins: MarginsConfig
    requirements: RequirementsConfig
    rig: RigConfig  #: the ground-test rig of a clamped bus
    rig_support: RigSupportConfig  #: [rig.support]
    air: AirConfig  #: the air on the rig

    @property
    def structure(self) -> Structure:
        """The array as built: wings, panels per wing, a free or clamped bus, flexible joints."""
        return Structure(int(self.wings.count), int(self.panel.count), bool(self.bus.fixed),
                         int(self.panel_flex.joints), self.root_fitting)

    @property
    def model_spec(self) -> ModelSpec:
        """The model of this configuration: its structure and friction law."""
        return ModelSpec(self.structure, self.friction.law)

    @property
    def model_name(self) -> str:
        """Name of the generated model of this configuration (:attr:`ModelSpec.model_name`)."""
        return self.model_spec.model_name

    @property
    def root_fitting(self) -> bool:
        """Flexible panels with a rigid root fitting (``panel.flex.root_length`` or ``root_mass`` > 0):
        a model of its own (``..._flex<M>_root``), whose p holds both keys."""
        flex = self.panel_flex
        return bool(flex.joints) and (flex.root_length > 0.0 or flex.root_mass > 0.0)

    @property
    def hinges_per_wing(self) -> int:
        """N + 1: the bus-yoke hinge plus one per panel."""
        return self.panel.count + 1

    @property
    def hinge_count(self) -> int:
        """Number of hinges of every wing, wings.count x (N + 1), numbered wing by wing."""
        return self.wings.count * (self.panel.count + 1)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (TOML layout) of every value."""
        out: dict[str, dict[str, Any]] = {}
        for section in SECTIONS:
            sec = getattr(self, attribute_name(section.name))
            out[section.name] = {f.name: _to_plain(getattr(sec, f.name)) for f in fields(sec)}
        return out

    def section(self, name: str) -> Any:
        """The section ``name`` as the schema names it (``panel.flex`` is the attribute ``panel_flex``)."""
        return getattr(self, attribute_name(name))


def attribute_name(section: str) -> str:
    """The :class:`Config` attribute of a schema section: ``panel.flex`` -> ``panel_flex``."""
    return section.replace(".", "_")


if tuple(f.name for f in fields(Config)) != tuple(attribute_name(s.name) for s in SECTIONS):
    raise AssertionError("Config's sections must be the schema's (modeling/schema.py SECTIONS)")


def flattened_sections(data: Mapping[str, Any]) -> dict[str, Any]:
    """TOML as parsed (``[panel.flex]`` nested in ``panel``) in the schema's flat layout (a section
    ``panel.flex`` beside ``panel``); a layout that is already flat stays."""
    nested = {sec.name.partition(".") for sec in SECTIONS if "." in sec.name}
    out: dict[str, Any] = {}
    for name, value in data.items():
        table = dict(value) if isinstance(value, Mapping) else value
        if isinstance(table, dict) and isinstance(out.get(name), dict):  # a flat sub-table given beside
            table = {**out[name], **table}
        out[name] = table
        for parent, _, child in sorted(nested):
            if parent == name and isinstance(table, dict) and isinstance(table.get(child), Mapping):
                sub = dict(table.pop(child))  # right after its parent, as the schema orders them
                flat = data.get(f"{parent}.{child}", {})
                if not isinstance(flat, Mapping):
                    raise ConfigError(f"{parent}.{child} = {shown(flat)}: must be the table [{parent}.{child}] "
                                      f"(its keys are set inside it, e.g. {parent}.{child}.joints = 2)")
                out[f"{parent}.{child}"] = {**sub, **flat}
    return out



def _to_plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_to_plain(v) for v in value]
    if isinstance(value, UserScenario):
        return value.as_dict()
    return value


# ----------------------------------------------------------------------------- files
def read_toml_file(path: str | Path, option: str) -> dict[str, Any]:
    """The TOML file given by ``option`` (``--config``, ``--dispersions``, ``--tuning``), parsed;
    ConfigError naming the option and the file when it is missing, a folder, not a regular file (a
    FIFO, a device: opened without blocking, never read), larger than MAX_FILE_BYTES, not UTF-8
    text or not TOML."""
    return parse_toml(read_text_file(path, option), str(Path(path)))


def read_text_file(path: str | Path, option: str, kind: str = "TOML", limit: int = MAX_FILE_BYTES,
                   role: str = "a configuration file") -> str:
    """The UTF-8 text of the file ``option`` names; ConfigError naming the option and the file when
    it is missing, a folder, not a regular file (a FIFO, a device: opened without blocking, never
    read), larger than ``limit`` bytes or not UTF-8 (``kind``: the format named in the messages,
    ``role``: what the file is, e.g. "a configuration file")."""
    import os
    import stat as stat_module

    p = Path(path)
    where = f"{option} = {shown(str(p))}"
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except IsADirectoryError:
        raise ConfigError(f"{where}: is a folder, not a {kind} file") from None
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read the file: {exc.strerror}") from None
    info = os.fstat(fd)
    if not stat_module.S_ISREG(info.st_mode):
        os.close(fd)
        if stat_module.S_ISDIR(info.st_mode):
            raise ConfigError(f"{where}: is a folder, not a {kind} file")
        raise ConfigError(f"{where}: is not a regular file (a FIFO, socket or device); give a {kind} file")
    with os.fdopen(fd, "rb") as fh:
        if info.st_size > limit:
            raise ConfigError(f"{where}: {info.st_size} bytes; {role} may hold at most {limit} bytes")
        try:
            data = fh.read(limit + 1)
        except OSError as exc:
            raise ConfigError(f"{where}: cannot read the file: {exc.strerror}") from None
    if len(data) > limit:
        raise ConfigError(f"{where}: more than {limit} bytes; {role} may hold at most {limit} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{where}: not a text file (byte {exc.start} is not UTF-8); give a {kind} "
                          "file") from None


# ----------------------------------------------------------------------------- building
def config_from_dict(data: Mapping[str, Any]) -> Config:
    """Validate a complete nested mapping (TOML layout) and build the :class:`Config`: every key
    of the schema (modeling/schema.py) checked by its field, unknown sections and keys refused,
    every per-hinge list of a wrong length named at once, then the checks across keys."""
    sections = [sec.name for sec in SECTIONS]
    data = flattened_sections(data)
    for name in data:
        if name not in sections:
            raise bad_value(name, "[section]", f"unknown section (allowed: {', '.join(sorted(sections))})")
        if not isinstance(data[name], Mapping):
            raise bad_value(name, data[name], "must be a TOML table")
    for name in sections:
        if name not in data:
            raise ConfigError(f"[{name}] is missing: it is required")
    _check_per_hinge_lengths(data)
    if "count" not in data["panel"]:
        raise ConfigError("panel.count is missing: it is required")
    if "count" not in data["wings"]:
        raise ConfigError("wings.count is missing: it is required")
    wings = field("wings.count").validate(data["wings"]["count"], 0)
    # the per-hinge lists' length: every wing's hinges
    n_hinges = wings * (field("panel.count").validate(data["panel"]["count"], 0) + 1)
    built = {}
    for sec in SECTIONS:
        table = data[sec.name]
        values = {}
        for f in section_fields(sec.name):
            if f.key not in table:
                raise ConfigError(f"{f.name} is missing: it is required")
            values[f.key] = f.validate(table[f.key], n_hinges, wings)
        unknown = sorted(set(table) - set(values))
        if unknown:
            raise bad_value(f"{sec.name}.{unknown[0]}", table[unknown[0]],
                        f"unknown key (allowed: {', '.join(sorted(values))})")
        built[attribute_name(sec.name)] = SECTION_CLASSES[sec.name](**values)
    config = Config(**built)
    _check_across_keys(config)
    return config


def _check_across_keys(config: Config) -> None:
    """The checks that involve more than one key."""
    latch, friction = config.latch, config.friction
    if not latch.x1_offset < latch.x2_offset:
        raise bad_value("latch.x1_offset", latch.x1_offset,
                    f"must be < latch.x2_offset = {latch.x2_offset!r} (x1 < x2)")
    if not latch.x3_offset < latch.x4_offset:
        raise bad_value("latch.x3_offset", latch.x3_offset,
                    f"must be < latch.x4_offset = {latch.x4_offset!r} (x3 < x4)")
    if friction.mu_static < friction.mu_dynamic:
        raise bad_value("friction.mu_static", friction.mu_static,
                    f"must be >= friction.mu_dynamic = {friction.mu_dynamic!r}")
    _check_travel(config.hinges, latch, config.scenario.initial_angles, "scenario.initial_angles")
    if config.panel_flex.joints:
        _check_splittable_inertia(config)
    _check_rig_on_the_ground(config)
    _check_root_fitting(config)
    for i, extra in enumerate(config.scenario.extra):
        if extra.initial_angles is not None:
            _check_travel(config.hinges, latch, extra.initial_angles, f"scenario.extra[{i}].initial_angles")


def _check_root_fitting(config: Config) -> None:
    """A root fitting needs flexible panels, and must be shorter than every panel."""
    flex = config.panel_flex
    if not flex.joints:
        for key in ("root_length", "root_mass"):
            if getattr(flex, key):
                raise bad_value(f"panel.flex.{key}", getattr(flex, key), "needs flexible panels: a rigid root "
                            "fitting splits a flexible panel (panel.flex.joints >= 1); a rigid panel is one "
                            "rigid piece already (add its mass to panel.mass)")
        return
    lengths = per_panel(config.panel.length, config.wings.count * config.panel.count)
    shortest = min(float(v) for v in lengths)
    if flex.root_length >= shortest:
        raise bad_value("panel.flex.root_length", flex.root_length,
                        f"must be < panel.length ({shortest!r} m, the shortest panel): the flexible span is "
                        "what the fitting leaves")


def flight_configuration(config: Config) -> Config:
    """The same array in flight: the bus free-floating (``bus.fixed = false``) and no rig ([rig],
    [rig.support] at their defaults: no gravity, no supports); everything else as given."""
    data = config.to_dict()
    data["bus"] = {**data["bus"], "fixed": False}
    for section in ("rig", "rig.support", "air"):
        data[section] = {f.key: json.loads(json.dumps(f.default)) for f in section_fields(section)}
    return config_from_dict(data)


def _check_rig_on_the_ground(config: Config) -> None:
    """[rig] acts on a clamped bus only (bus.fixed = true): a free-floating model has no rig, so a
    value other than the default there would be dropped; it is refused by name instead."""
    if config.bus.fixed:
        return
    data = config.to_dict()
    for f in (*section_fields("rig"), *section_fields("rig.support"), *section_fields("air")):
        value = data[f.section][f.key]
        listed = isinstance(value, list) and not f.single(value) and f.shape != "vector3"
        entries = value if listed else [value]
        if any(entry != f.default for entry in entries):
            raise bad_value(f.name, value, "applies to a ground test, a clamped bus (bus.fixed = true); "
                            "a free-floating model has no rig: set bus.fixed = true, or leave [rig] at its "
                            "defaults (simulate --flight does that for you)")


def _check_splittable_inertia(config: Config) -> None:
    """Flexible panels spread each panel's inertia along its span (docs/model.md): I - (m L^2/12) P
    (P = diag(1, 0, 1), the axes normal to the span) must be positive semidefinite."""
    n = config.wings.count * config.panel.count
    masses, lengths = per_panel(config.panel.mass, n), per_panel(config.panel.length, n)
    inertias = per_panel(config.panel.inertia, n)
    for i, (m, length, inertia) in enumerate(zip(masses, lengths, inertias, strict=True)):
        rod = float(m) * float(length) ** 2 / 12
        rest = np.array(inertia, float) - rod * np.diag([1.0, 0.0, 1.0])
        smallest = float(np.linalg.eigvalsh((rest + rest.T) / 2)[0])
        if smallest < -1e-12 * rod:
            key = "panel.inertia" if is_matrix(config.panel.inertia) else f"panel.inertia[{i}]"
            raise bad_value(key, inertia,
                        f"cannot be spread along the span of a flexible panel (panel.flex.joints = "
                        f"{config.panel_flex.joints}): I - (m L^2/12) diag(1, 0, 1) must be positive "
                        f"semidefinite, m L^2/12 = {rod:.6g} kg*m^2 for panel {i + 1}, smallest eigenvalue "
                        f"{smallest:.6g}")


def _check_travel(hinges: HingesConfig, latch: LatchConfig, initial_angles: Sequence[float], key: str) -> None:
    """Per hinge: stowed angle < latch release angle (deployed + x1_offset) < deployed angle, and
    the initial angle (of the list ``key``) within [stowed, release): the travel the drive springs
    deploy through."""
    for k, (stowed, deployed, start) in enumerate(zip(hinges.stowed_angle, hinges.deployed_angle,
                                                      initial_angles, strict=True)):
        release = deployed + latch.x1_offset
        if not release < deployed:
            raise bad_value("latch.x1_offset", latch.x1_offset, "must be < 0 (the latch engages before the "
                        "deployed angle)")
        if not stowed < release:
            raise bad_value(f"hinges.deployed_angle[{k}]", deployed,
                        f"must exceed hinges.stowed_angle[{k}] = {stowed!r} by more than -latch.x1_offset "
                        f"= {-latch.x1_offset!r} (stowed < latch release < deployed)")
        if not stowed <= start < release:
            raise bad_value(f"{key}[{k}]", start,
                        f"must be within the travel [{stowed!r}, {release!r}) rad: from the stowed angle "
                        "up to where the latch engages")


def _merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: dict(v) if isinstance(v, Mapping) else v for k, v in base.items()}
    for name, table in override.items():
        if isinstance(table, Mapping) and isinstance(out.get(name), dict):
            out[name].update(table)
        else:
            out[name] = table
    return out


def loads_toml(text: str, source: str) -> dict[str, Any]:
    """TOML text parsed, every number in the range of a double; ConfigError naming ``source`` for
    a syntax error, arrays or tables nested deeper than the parser can follow, an integer of more
    digits than Python converts, or one beyond the double range (named by its key)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {str(exc)[:200]}") from None
    except RecursionError:
        raise ConfigError(f"{source}: arrays or tables nested too deep to read (a configuration nests "
                          "a few levels)") from None
    except ValueError:  # an integer of more digits than int() converts (sys.int_info)
        raise ConfigError(f"{source}: a number of more than {sys.get_int_max_str_digits()} digits, more than a "
                          "number of the configuration ever holds") from None
    _check_number_range(data, "", source)
    return data


def _check_number_range(value: Any, where: str, source: str) -> None:
    """ConfigError naming the key of an integer beyond the double range (float() would overflow)."""
    if isinstance(value, Mapping):
        for k, v in value.items():
            _check_number_range(v, f"{where}.{k}" if where else str(k), source)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_number_range(v, f"{where}[{i}]", source)
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > 2**1023:
        digits = len(str(abs(value)))
        raise ConfigError(f"{source}: {where} = an integer of {digits} digits: beyond the range of a double "
                          "(about 1.8e308)")


def parse_toml(text: str, source: str = "<string>") -> dict[str, Any]:
    """Parse TOML text in the schema's flat layout, turning every problem into :class:`ConfigError`."""
    return flattened_sections(loads_toml(text, source))


def load_config(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> Config:
    """Load the default configuration, a user file read over it, then ``overrides``.

    ``overrides`` maps TOML sections to tables of keys, e.g. ``{"panel": {"count": 2}}``.
    """
    user = read_toml_file(path, "--config") if path is not None else None
    return _config_over_default(user, overrides)


def config_from_text(text: str, source: str) -> Config:
    """The configuration of the TOML text ``text`` read over the default (as :func:`load_config`
    reads a file); ``source`` names it in messages."""
    return _config_over_default(parse_toml(text, source))


def _config_over_default(user: Mapping[str, Any] | None, overrides: Mapping[str, Any] | None = None) -> Config:
    data = parse_toml(default_toml(), "default_config.toml")
    user = flattened_sections(user) if user is not None else None
    overrides = flattened_sections(overrides) if overrides is not None else None
    if user is not None:
        data = _resized_defaults(data, user)
        data = _merge(data, user)
    if overrides:
        data = _merge(data, overrides)
    return config_from_dict(data)


#: the per-hinge arrays: (section, key)
PER_HINGE_KEYS = tuple((f.section, f.key) for f in PER_HINGE_FIELDS)


def _resized_defaults(defaults: dict[str, Any], user: Mapping[str, Any]) -> dict[str, Any]:
    """When a user file changes panel.count or wings.count, the per-hinge arrays it does not give
    are the defaults resized (accordion fold, see :func:`with_panel_count`; wing 2 the mirror image
    of wing 1, :func:`with_wing_count`); those it gives must fit."""
    count = user.get("panel", {}).get("count") if isinstance(user.get("panel"), Mapping) else None
    wings = user.get("wings", {}).get("count") if isinstance(user.get("wings"), Mapping) else None
    resized = defaults
    if count is not None:
        check_panel_count("panel.count", count)  # the bound before anything is sized by it
    if isinstance(count, int) and not isinstance(count, bool) and count >= 1:
        resized = with_panel_count(resized, count)
    if isinstance(wings, int) and not isinstance(wings, bool) and 1 <= wings <= MAX_WINGS:
        resized = with_wing_count(resized, wings)
    if resized is defaults:
        return defaults
    out = _merge(defaults, {})
    for section, key in PER_HINGE_KEYS:
        given = isinstance(user.get(section), Mapping) and key in user[section]
        if not given:
            out[section] = {**out[section], key: resized[section][key]}
    return out


def _check_per_hinge_lengths(data: Mapping[str, Any]) -> None:
    """Every per-hinge array of a wrong length at once (not one per run)."""
    count = data.get("panel", {}).get("count")
    wings = data.get("wings", {}).get("count", 1) if isinstance(data.get("wings"), Mapping) else 1
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        return
    if not isinstance(wings, int) or isinstance(wings, bool) or not 1 <= wings <= MAX_WINGS:
        return
    n = wings * (count + 1)
    wrong = [f"{f.section}.{f.key} ({len(data[f.section][f.key])} entries)" for f in PER_HINGE_FIELDS
             if isinstance(data.get(f.section), Mapping) and isinstance(data[f.section].get(f.key), list)
             and not f.single(data[f.section][f.key]) and len(data[f.section][f.key]) != n]
    if len(wrong) > 1:
        where = f"panel.count = {count}" + (f" and wings.count = {wings}" if wings > 1 else "")
        raise ConfigError(f"{where} needs {n} entries (one per hinge) in every per-hinge "
                          f"array; wrong: {', '.join(wrong)}. Give them all, leave them out of the file "
                          "to have the defaults resized, or use --panels"
                          + (" and --wings" if wings > 1 else ""))


def with_panel_count(data: Mapping[str, Any], count: int) -> dict[str, Any]:
    """Return a copy of a TOML-layout dict resized to ``count`` panels: every per-hinge list of
    the schema extended by its rule (the last entry repeated; an axis flipped, the accordion
    fold), or truncated."""
    out = _merge(data, {})
    out["panel"]["count"] = count
    wings = int(out.get("wings", {}).get("count", 1))
    for f in RESIZED_FIELDS:
        out[f.section] = {**out[f.section], f.key: f.resized(out[f.section][f.key], wings * (count + 1), wings)}
    return out


def with_wing_count(data: Mapping[str, Any], wings: int) -> dict[str, Any]:
    """Return a copy of a TOML-layout dict with ``wings`` wings: from one wing to two, every
    per-hinge, per-panel and per-loop list extended by wing 1's mirror image (modeling/schema.py
    ``Field.mirrored``); from two to one, wing 1's entries. The same count: unchanged."""
    out = _merge(data, {})
    now = int(out.get("wings", {}).get("count", 1))
    if now == wings:
        return out
    out["wings"] = {**out.get("wings", {}), "count": wings}
    for f in RESIZED_FIELDS:
        value = out[f.section][f.key]
        if now == 1 and wings == 2:
            value = f.mirrored(value)
        elif isinstance(value, list | tuple) and value and not f.single(value):
            value = list(value[:len(value) // now])  # wing 1's entries
        out[f.section] = {**out[f.section], f.key: value}
    return out


def load_config_for(path: str | Path | None = None, panels: int | None = None,
                    friction_law: str | None = None, sets: Sequence[str] = (),
                    wings: int | None = None) -> Config:
    """Load a configuration, set its structure (``--wings``, ``--panels`` or ``--set
    panel.count`` / ``wings.count``: the defaults resized, wing 2 the mirror image of wing 1), then
    apply the ``--set KEY=VALUE`` items to that structure (:func:`apply_sets`), and optionally
    change the friction law. The options' order does not matter: the structure comes first. A
    list of the file longer than the structure is refused (:func:`check_not_cut`), never cut."""
    data = parse_toml(default_toml(), "default_config.toml")
    given: dict[str, str] = {}
    if path is not None:
        user = read_toml_file(path, "--config")
        data = _config_over_default(user).to_dict()
        given = {f"{s}.{k}": str(path) for s, k in RESIZED_KEYS
                 if isinstance(user.get(s), Mapping) and k in user[s]}
    parsed = [(item, parse_set(item)) for item in sets]
    structural = {(s, k): value for _, (s, k, index, value) in parsed if not index and (s, k) in STRUCTURE_KEYS}
    if wings is None and ("wings", "count") in structural:
        wings = check_wing_count("--set wings.count", structural["wings", "count"])
    if panels is None and ("panel", "count") in structural:
        check_count("--set panel.count", structural["panel", "count"])
        panels = check_panel_count("--set panel.count", structural["panel", "count"])
    if wings is not None:
        check_wing_count("--wings", wings)
        check_not_cut(data, given, data["panel"]["count"], wings, "--wings")
        data = with_wing_count(data, wings)
    if panels is not None:
        check_panel_count("--panels", panels)  # the bound before anything is sized by it
        check_not_cut(data, given, panels, data["wings"]["count"], "--panels")
        data = with_panel_count(data, panels)
    others = [item for item, (s, k, index, _) in parsed if index or (s, k) not in STRUCTURE_KEYS]
    if others:
        data = apply_sets(data, others)
    if friction_law is not None:
        check_choice("--friction", friction_law, tuple(FRICTION_LAWS))
        data = _merge(data, {"friction": {"law": friction_law}})
    return config_from_dict(data)


#: the keys that set the structure (applied before every other --set)
STRUCTURE_KEYS = (("panel", "count"), ("wings", "count"))
#: the lists resized with the structure: (section, key)
RESIZED_KEYS = tuple((f.section, f.key) for f in RESIZED_FIELDS)


def structure_length(field: Field, panels: int, wings: int) -> int:
    """How many entries a list of ``field`` holds for ``wings`` wings of ``panels`` panels."""
    per_wing = panels if field.shape == "per_loop" or field.per_panel else panels + 1
    return wings * per_wing


def check_not_cut(data: Mapping[str, Any], given: Mapping[str, str], panels: int, wings: int,
                  option: str) -> None:
    """The one structure-resizing rule: a list the user gave (``given``: dotted key -> where) is
    never cut to a smaller structure; ConfigError naming both lengths. (Shorter lists are extended
    by the schema's rule; the defaults are resized either way.)"""
    for f in RESIZED_FIELDS:
        dotted = f"{f.section}.{f.key}"
        value = data.get(f.section, {}).get(f.key)
        if dotted not in given or not isinstance(value, list | tuple) or not value or f.single(value):
            continue
        wanted = structure_length(f, panels, wings)
        if len(value) > wanted:
            raise ConfigError(f"{dotted} (given in {given[dotted]}) has {len(value)} entries, more than the "
                              f"{wanted} of the structure {option} asks for ({wings} wing(s) x {panels} "
                              f"panel(s)); a list is never cut: give {wanted} entries, or leave the key out to "
                              "have the default resized")


# ----------------------------------------------------------------------------- writing, --set
def config_toml(config: Config, header: str = "") -> str:
    """The whole configuration as TOML that :func:`load_config` reads back to the same Config
    (floats by their shortest round-trip repr)."""
    lines = [f"# {line}" for line in header.splitlines()]
    for section, table in config.to_dict().items():
        lines += ["", f"[{section}]"]
        lines += [f"{key} = {toml_value(value)}" for key, value in table.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


def parse_set(item: str) -> tuple[str, str, tuple[int, ...], Any]:
    """``--set section.key=VALUE`` (or ``section.key[i]=VALUE``): the parts, VALUE read as a TOML
    value (a number, true/false, a [list]; a bare word is a string)."""
    name, sep, text = item.partition("=")
    name = name.strip()
    parsed = parse_name(name)
    if not sep or parsed is None:
        raise ConfigError(f"--set {shown(item)}: must be KEY=VALUE with a dotted configuration key, e.g. "
                          "springs.k_drive=0.36 or control.kp[0]=50")
    try:
        value = loads_toml(f"v = {text.strip()}", f"--set {name}")["v"]
    except ConfigError as exc:
        if "not valid TOML" not in str(exc):
            raise ConfigError(str(exc).replace(f"--set {name}: v = ", f"--set {name} = ")) from None
        value = text.strip()
    section, key, index = parsed
    return section, key, index, value


def _expanded_scalar(data: Mapping[str, Any], section: str, key: str, value: Any) -> Any:
    """A scalar of a key that takes one value per hinge, panel or wing as that list (every entry
    the scalar), so that ``--set springs.k_drive[0]=0.5`` addresses hinge 0; other values as
    they are."""
    if isinstance(value, list | tuple) or isinstance(value, bool) or not isinstance(value, int | float):
        return value
    f = field(f"{section}.{key}")
    panels, wings = int(data["panel"]["count"]), int(data["wings"]["count"])
    if f.shape == "per_wing_or_scalar":
        return [value] * wings
    if f.shape in ("per_hinge_or_scalar", "per_panel_or_scalar"):
        return [value] * structure_length(f, panels, wings)
    return value


def apply_sets(data: Mapping[str, Any], items: Sequence[str]) -> dict[str, Any]:
    """``data`` (TOML layout) with every ``--set`` applied; ConfigError naming an unknown section,
    key or index (the values are validated by :func:`config_from_dict` afterwards)."""
    out = {name: dict(table) if isinstance(table, Mapping) else table for name, table in data.items()}
    for item in items:
        section, key, index, value = parse_set(item)
        if section not in out:
            raise ConfigError(f"--set {section}.{key}: unknown section {section!r} (allowed: "
                              f"{', '.join(sorted(out))})")
        table = out[section]
        if key not in table:
            raise ConfigError(f"--set {section}.{key}: unknown key of [{section}] (allowed: "
                              f"{', '.join(sorted(table))})")
        if not index:
            table[key] = value
            continue
        current = _expanded_scalar(out, section, key, table[key])
        target = table[key] = json.loads(json.dumps(current))  # a copy to change in place
        try:
            for i in index[:-1]:
                target = target[i]
            if not isinstance(target, list) or not 0 <= index[-1] < len(target):
                raise IndexError
            target[index[-1]] = value
        except (IndexError, TypeError):
            raise ConfigError(f"--set {section}.{key}[{','.join(map(str, index))}]: no such entry (the value "
                              f"is {shown(table[key])})") from None
    return out
