"""Configuration: TOML file -> validated, frozen :class:`Config`.

SI units throughout (m, kg, s, rad, N, N m). Frames and sign conventions are those of the
project's docs/model.md: body frames are parallel to the bus frame in the deployed configuration,
the array extends along +y of the bus, inertias are about each body's centre of mass in its
own axes.

A user file is read over the shipped default (``default_config.toml``, equal to the
reference configuration): every key it gives replaces the default, keys it omits keep the
default. Unknown sections or keys are errors, so a typo never passes silently. Every error
is a :class:`ConfigError` whose message names the dotted key, the value and what is allowed.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from solardeploy.modeling.friction_laws import FRICTION_LAWS as FRICTION_LAW_REGISTRY

#: the largest array the runtime's C integrator takes (SD_MAXH hinges = MAX_PANELS + 1)
MAX_PANELS = 31

#: the registered friction-law names (modeling/friction_laws.py is the registry)
FRICTION_LAWS = tuple(FRICTION_LAW_REGISTRY)

Matrix3 = tuple[tuple[float, float, float], ...]
Vector3 = tuple[float, float, float]


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or outside its allowed range."""


# ----------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class BusConfig:
    """Spacecraft main body. Frame origin at its centre of mass."""

    mass: float  #: kg
    inertia: Matrix3  #: kg m^2, about the CoM, bus axes
    size: Vector3  #: m, box edge lengths (drawing only)


@dataclass(frozen=True)
class YokeConfig:
    """Yoke between the bus and the first panel (hinge 1 -> hinge 2)."""

    mass: float  #: kg
    length: float  #: m, hinge 1 -> hinge 2 along +y when deployed
    inertia: Matrix3  #: kg m^2, about the CoM (mid-length), yoke axes


@dataclass(frozen=True)
class PanelConfig:
    """The identical solar panels."""

    count: int  #: number of panels N >= 1
    mass: float  #: kg
    length: float  #: m, hinge to hinge along +y when deployed
    width: float  #: m, along the hinge line (drawing only)
    thickness: float  #: m, along x (drawing only)
    inertia: Matrix3  #: kg m^2, about the CoM (panel centre), panel axes


@dataclass(frozen=True)
class HingesConfig:
    """Hinge geometry. Hinge k joins body k-1 (parent) to body k (child), k = 1..N+1."""

    root_point: Vector3  #: m, hinge 1 point in bus axes relative to the bus CoM
    axes: tuple[Vector3, ...]  #: unit hinge axes (constant in parent and child frames)
    deployed_angle: tuple[float, ...]  #: rad, joint angle of the straight, deployed array
    stowed_angle: tuple[float, ...]  #: rad, joint angle of the stowed stack


@dataclass(frozen=True)
class SpringsConfig:
    """Drive torsion springs, eq. (1): T = k_drive (deployed_angle - theta)."""

    k_drive: float  #: N m/rad


@dataclass(frozen=True)
class CclConfig:
    """Closed cable loops, eqs. (2)-(3): k_1 = cable_stiffness r1^2, k_j = k_1/4."""

    cable_stiffness: float  #: N/m
    r1: float  #: m, pulley radius at hinge 1


@dataclass(frozen=True)
class LatchConfig:
    """Latch, eqs. (4)-(5): STEP x BISTOP, offsets from each hinge's deployed angle."""

    x1_offset: float  #: rad, step starts
    x2_offset: float  #: rad, step complete
    x3_offset: float  #: rad, lower stop
    x4_offset: float  #: rad, upper stop
    k: float  #: N m/rad^e, stop stiffness
    e: float  #: stiffness exponent
    cmax: float  #: N m s/rad, maximum stop damping
    d: float  #: rad, penetration at which cmax is reached


@dataclass(frozen=True)
class StowedStopConfig:
    """One-sided contact at each hinge's stowed angle (the stack is solid): BISTOP's lower half."""

    offset: float  #: rad, from the stowed angle
    k: float  #: N m / rad^e
    e: float
    cmax: float  #: N m s / rad
    d: float  #: rad, penetration at which cmax is reached


@dataclass(frozen=True)
class FrictionConfig:
    """3-D revolute-joint friction, identical at every hinge (docs/model.md)."""

    law: str  #: "stribeck" or "lugre"
    mu_static: float  #: static friction coefficient
    mu_dynamic: float  #: dynamic (Coulomb) friction coefficient
    stribeck_velocity: float  #: m/s, Stribeck sliding speed at the pin surface
    tanh_velocity: float  #: m/s, regularisation of sign(v) (stribeck law)
    pin_radius: float  #: m, r_p
    thrust_radius: float  #: m, r_a, where the axial load acts
    bearing_span: float  #: m, l_p, distance between the two hinge brackets
    preload: float  #: N, radial preload of the hinge bearings
    norm_epsilon: float  #: N or N m, smoothing of |.| in the load norms
    sigma0: float  #: 1/m, LuGre bristle stiffness (friction coefficient per metre)
    sigma1: float  #: s/m, LuGre bristle damping
    viscous: float  #: N m s/rad, viscous hinge damping


@dataclass(frozen=True)
class ControlConfig:
    """Fuzzy adaptive PD attitude controller (docs/model.md)."""

    kp: Vector3  #: N m/rad, base proportional gains per bus axis
    kd: Vector3  #: N m s/rad, base derivative gains per bus axis
    torque_limit: float  #: N m per axis
    error_scale: float  #: rad, |e| mapped to the fuzzy universe edge 3
    rate_scale: float  #: rad/s, |e_dot| mapped to the fuzzy universe edge 3
    dkp_scale: float  #: N m/rad per fuzzy output unit
    dkd_scale: float  #: N m s/rad per fuzzy output unit
    sample_time: float  #: s, 0 = continuous, > 0 = zero-order hold
    pd_kp: Vector3  #: N m/rad, gains of the plain PD law (its own: tuning one law never moves the other)
    pd_kd: Vector3  #: N m s/rad, likewise


@dataclass(frozen=True)
class ScenarioConfig:
    """Simulation scenario."""

    duration: float  #: s
    initial_angles: tuple[float, ...]  #: rad, joint angles at t = 0


@dataclass(frozen=True)
class MarginsConfig:
    """Motorization margin of the hinge drives (ECSS-E-ST-33-01C, docs/model.md "Margins"): the
    drive torque against the resistive torques, each times its uncertainty factor."""

    friction_factor: float  #: on the hinge friction torque
    spring_factor: float  #: on resistive spring torques (a cable loop that resists, the latch before lock)
    harness_factor: float  #: on the harness torque
    harness_torque: float  #: N m, constant resistive harness torque at every hinge
    required_ratio: float  #: the motorization ratio the drive must reach everywhere on the travel


@dataclass(frozen=True)
class RequirementsConfig:
    """The limits a deployment is judged against in the report's requirements table (docs/model.md
    "Requirements"). The defaults are placeholders of this project, not from a standard: set the
    allowables of your hinges and the limits of your mission. The motorization requirement is
    ``margins.required_ratio``."""

    peak_radial_load: float  #: N, allowable radial load of every hinge
    peak_axial_load: float  #: N, allowable axial load of every hinge
    peak_bending_moment: float  #: N m, allowable bending moment of every hinge
    deployment_time: float  #: s, every hinge latched by then
    peak_attitude: float  #: deg, largest bus attitude error (controlled scenarios)
    final_attitude: float  #: deg, bus attitude error at the end (controlled scenarios)


@dataclass(frozen=True)
class Config:
    """The whole validated configuration."""

    bus: BusConfig
    yoke: YokeConfig
    panel: PanelConfig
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

    @property
    def model_name(self) -> str:
        """Name of the generated model of this structure (folder and C prefix):
        ``array<panels>_<friction law>``."""
        return f"array{self.panel.count}_{self.friction.law}"

    @property
    def hinge_count(self) -> int:
        """Number of hinges N + 1 (bus-yoke plus one per panel)."""
        return self.panel.count + 1

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (TOML layout) of every value."""
        out: dict[str, dict[str, Any]] = {}
        for section in fields(self):
            sec = getattr(self, section.name)
            out[section.name] = {f.name: _to_plain(getattr(sec, f.name)) for f in fields(sec)}
        return out


def _to_plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_to_plain(v) for v in value]
    return value


# ----------------------------------------------------------------------------- checks
#: a value echoed in a message is cut to this many characters
ECHO_CHARS = 80
#: the largest configuration, dispersion or tuning file read, bytes (the default is 4 KiB)
MAX_FILE_BYTES = 1 << 20


def shown(value: Any) -> str:
    """``repr(value)``, cut to ECHO_CHARS characters (a message never echoes a whole long string)."""
    text = repr(value)
    return text if len(text) <= ECHO_CHARS else f"{text[:ECHO_CHARS - 20]}... ({len(text)} characters)"


def _fail(key: str, value: Any, allowed: str) -> ConfigError:
    return ConfigError(f"{key} = {shown(value)}: {allowed}")


def read_toml_file(path: str | Path, option: str) -> dict[str, Any]:
    """The TOML file given by ``option`` (``--config``, ``--dispersions``, ``--tuning``), parsed;
    ConfigError naming the option and the file when it is missing, a folder, larger than
    MAX_FILE_BYTES, not UTF-8 text or not TOML."""
    p = Path(path)
    where = f"{option} = {shown(str(p))}"
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read the file: {exc.strerror}") from None
    if p.is_dir():
        raise ConfigError(f"{where}: is a folder, not a TOML file")
    if size > MAX_FILE_BYTES:
        raise ConfigError(f"{where}: {size} bytes; a configuration file may hold at most "
                          f"{MAX_FILE_BYTES} bytes")
    try:
        text = p.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read the file: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{where}: not a text file (byte {exc.start} is not UTF-8); give a TOML "
                          "file") from None
    return parse_toml(text, str(p))


def _real(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(key, value, "must be a number")
    x = float(value)
    if not math.isfinite(x):
        raise _fail(key, value, "must be finite")
    return x


def _positive(key: str, value: Any) -> float:
    x = _real(key, value)
    if x <= 0.0:
        raise _fail(key, value, "must be > 0")
    return x


#: the shortest scenario.duration, s: a deployment lasts seconds; below a millisecond the integrator's
#: first steps would fall under its h_min
MIN_DURATION = 1e-3


def _duration(key: str, value: Any) -> float:
    x = _real(key, value)
    if not x >= MIN_DURATION:
        raise _fail(key, value, f"must be >= {MIN_DURATION:g} s (a deployment lasts seconds)")
    return x


def _nonnegative(key: str, value: Any) -> float:
    x = _real(key, value)
    if x < 0.0:
        raise _fail(key, value, "must be >= 0")
    return x


def _vector(key: str, value: Any, length: int, element: Callable[[str, Any], float] = _real) -> tuple:
    if not isinstance(value, list) or len(value) != length:
        raise _fail(key, value, f"must be a list of {length} numbers")
    return tuple(element(f"{key}[{i}]", v) for i, v in enumerate(value))


def _inertia(key: str, value: Any) -> Matrix3:
    if not isinstance(value, list) or len(value) != 3:
        raise _fail(key, value, "must be a 3x3 list of lists")
    rows = tuple(_vector(f"{key}[{i}]", row, 3) for i, row in enumerate(value))
    a = np.array(rows)
    scale = max(float(np.max(np.abs(a))), 1e-300)
    for i in range(3):
        for j in range(i + 1, 3):
            if abs(a[i, j] - a[j, i]) > 1e-12 * scale:
                raise _fail(f"{key}[{i},{j}]", a[i, j], f"must equal {key}[{j},{i}] = {a[j, i]!r} (symmetric)")
    eig = np.linalg.eigvalsh(a)
    if eig[0] <= 0.0:
        raise _fail(key, value, f"must be positive definite (eigenvalues {eig.tolist()})")
    # principal moments of a physical body satisfy the triangle inequality
    for i in range(3):
        others = eig.sum() - eig[i]
        if eig[i] > others * (1.0 + 1e-12):
            raise _fail(key, value, f"principal moments {eig.tolist()} violate the triangle inequality")
    return rows


def _unit_axis(key: str, value: Any) -> Vector3:
    axis = _vector(key, value, 3)
    norm = math.sqrt(sum(c * c for c in axis))
    if abs(norm - 1.0) > 1e-9:
        raise _fail(key, value, f"must be a unit vector (norm is {norm!r})")
    return axis


def _count(key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(key, value, "must be an integer >= 1")
    if value < 1:
        raise _fail(key, value, "must be an integer >= 1")
    return value


def _factor(key: str, value: Any) -> float:
    value = _real(key, value)
    if not value >= 1.0:
        raise _fail(key, value, "must be >= 1 (an uncertainty factor or required ratio)")
    return value


def _panel_count(key: str, value: Any) -> int:
    count = _count(key, value)
    if count > MAX_PANELS:
        raise _fail(key, value, f"must be <= {MAX_PANELS} (the largest array the C integrator takes)")
    return count


def _choice(key: str, value: Any, allowed: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise _fail(key, value, f"must be one of {', '.join(allowed)}")
    return value


# ----------------------------------------------------------------------------- building
class _Section:
    """Reads the keys of one TOML section, remembering which were used."""

    def __init__(self, name: str, data: Mapping[str, Any]) -> None:
        self.name = name
        self.data = data
        self.used: set[str] = set()

    def get(self, key: str, check: Callable[[str, Any], Any], *args: Any) -> Any:
        self.used.add(key)
        if key not in self.data:
            raise ConfigError(f"{self.name}.{key} is missing: it is required")
        return check(f"{self.name}.{key}", self.data[key], *args)

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            key = unknown[0]
            raise _fail(f"{self.name}.{key}", self.data[key],
                        f"unknown key (allowed: {', '.join(sorted(self.used))})")


def _per_hinge(key: str, value: Any, n: int, element: Callable[[str, Any], Any]) -> tuple:
    if not isinstance(value, list) or len(value) != n:
        raise _fail(key, value, f"must be a list of {n} entries (one per hinge: panel.count + 1)")
    return tuple(element(f"{key}[{i}]", v) for i, v in enumerate(value))


def config_from_dict(data: Mapping[str, Any]) -> Config:
    """Validate a complete nested mapping (TOML layout) and build the :class:`Config`."""
    sections = {f.name for f in fields(Config)}
    for name in data:
        if name not in sections:
            raise _fail(name, "[section]", f"unknown section (allowed: {', '.join(sorted(sections))})")
        if not isinstance(data[name], Mapping):
            raise _fail(name, data[name], "must be a TOML table")
    for name in sections:
        if name not in data:
            raise ConfigError(f"[{name}] is missing: it is required")
    _check_per_hinge_lengths(data)
    s = {name: _Section(name, data[name]) for name in sections}

    bus = BusConfig(
        mass=s["bus"].get("mass", _positive),
        inertia=s["bus"].get("inertia", _inertia),
        size=s["bus"].get("size", _vector, 3, _positive),
    )
    yoke = YokeConfig(
        mass=s["yoke"].get("mass", _positive),
        length=s["yoke"].get("length", _positive),
        inertia=s["yoke"].get("inertia", _inertia),
    )
    panel = PanelConfig(
        count=s["panel"].get("count", _panel_count),
        mass=s["panel"].get("mass", _positive),
        length=s["panel"].get("length", _positive),
        width=s["panel"].get("width", _positive),
        thickness=s["panel"].get("thickness", _positive),
        inertia=s["panel"].get("inertia", _inertia),
    )
    n_hinges = panel.count + 1
    h = s["hinges"]
    hinges = HingesConfig(
        root_point=h.get("root_point", _vector, 3),
        axes=h.get("axes", _per_hinge, n_hinges, _unit_axis),
        deployed_angle=h.get("deployed_angle", _per_hinge, n_hinges, _real),
        stowed_angle=h.get("stowed_angle", _per_hinge, n_hinges, _real),
    )
    springs = SpringsConfig(k_drive=s["springs"].get("k_drive", _nonnegative))
    ccl = CclConfig(
        cable_stiffness=s["ccl"].get("cable_stiffness", _nonnegative),
        r1=s["ccl"].get("r1", _positive),
    )
    la = s["latch"]
    latch = LatchConfig(
        x1_offset=la.get("x1_offset", _real),
        x2_offset=la.get("x2_offset", _real),
        x3_offset=la.get("x3_offset", _real),
        x4_offset=la.get("x4_offset", _real),
        k=la.get("k", _nonnegative),
        e=la.get("e", _positive),
        cmax=la.get("cmax", _nonnegative),
        d=la.get("d", _positive),
    )
    if not latch.x1_offset < latch.x2_offset:
        raise _fail("latch.x1_offset", latch.x1_offset,
                    f"must be < latch.x2_offset = {latch.x2_offset!r} (x1 < x2)")
    if not latch.x3_offset < latch.x4_offset:
        raise _fail("latch.x3_offset", latch.x3_offset,
                    f"must be < latch.x4_offset = {latch.x4_offset!r} (x3 < x4)")
    ss = s["stowed_stop"]
    stowed_stop = StowedStopConfig(
        offset=ss.get("offset", _real),
        k=ss.get("k", _nonnegative),
        e=ss.get("e", _positive),
        cmax=ss.get("cmax", _nonnegative),
        d=ss.get("d", _positive),
    )
    fr = s["friction"]
    friction = FrictionConfig(
        law=fr.get("law", _choice, FRICTION_LAWS),
        mu_static=fr.get("mu_static", _nonnegative),
        mu_dynamic=fr.get("mu_dynamic", _nonnegative),
        stribeck_velocity=fr.get("stribeck_velocity", _positive),
        tanh_velocity=fr.get("tanh_velocity", _positive),
        pin_radius=fr.get("pin_radius", _positive),
        thrust_radius=fr.get("thrust_radius", _nonnegative),
        bearing_span=fr.get("bearing_span", _positive),
        preload=fr.get("preload", _nonnegative),
        norm_epsilon=fr.get("norm_epsilon", _positive),
        sigma0=fr.get("sigma0", _positive),
        sigma1=fr.get("sigma1", _nonnegative),
        viscous=fr.get("viscous", _nonnegative),
    )
    if friction.mu_static < friction.mu_dynamic:
        raise _fail("friction.mu_static", friction.mu_static,
                    f"must be >= friction.mu_dynamic = {friction.mu_dynamic!r}")
    co = s["control"]
    control = ControlConfig(
        kp=co.get("kp", _vector, 3, _nonnegative),
        kd=co.get("kd", _vector, 3, _nonnegative),
        torque_limit=co.get("torque_limit", _positive),
        error_scale=co.get("error_scale", _positive),
        rate_scale=co.get("rate_scale", _positive),
        dkp_scale=co.get("dkp_scale", _nonnegative),
        dkd_scale=co.get("dkd_scale", _nonnegative),
        sample_time=co.get("sample_time", _nonnegative),
        pd_kp=co.get("pd_kp", _vector, 3, _nonnegative),
        pd_kd=co.get("pd_kd", _vector, 3, _nonnegative),
    )
    sc = s["scenario"]
    scenario = ScenarioConfig(
        duration=sc.get("duration", _duration),
        initial_angles=sc.get("initial_angles", _per_hinge, n_hinges, _real),
    )
    ma = s["margins"]
    margins = MarginsConfig(
        friction_factor=ma.get("friction_factor", _factor),
        spring_factor=ma.get("spring_factor", _factor),
        harness_factor=ma.get("harness_factor", _factor),
        harness_torque=ma.get("harness_torque", _nonnegative),
        required_ratio=ma.get("required_ratio", _factor),
    )
    rq = s["requirements"]
    requirements = RequirementsConfig(**{f.name: rq.get(f.name, _positive) for f in fields(RequirementsConfig)})
    for sec in s.values():
        sec.finish()
    _check_travel(hinges, latch, scenario)
    return Config(bus, yoke, panel, hinges, springs, ccl, latch, stowed_stop, friction, control, scenario,
                  margins, requirements)


def _check_travel(hinges: HingesConfig, latch: LatchConfig, scenario: ScenarioConfig) -> None:
    """Per hinge: stowed angle < latch release angle (deployed + x1_offset) < deployed angle, and
    the initial angle within [stowed, release): the travel the drive springs deploy through."""
    for k, (stowed, deployed, start) in enumerate(zip(hinges.stowed_angle, hinges.deployed_angle,
                                                      scenario.initial_angles, strict=True)):
        release = deployed + latch.x1_offset
        if not release < deployed:
            raise _fail("latch.x1_offset", latch.x1_offset, "must be < 0 (the latch engages before the "
                        "deployed angle)")
        if not stowed < release:
            raise _fail(f"hinges.deployed_angle[{k}]", deployed,
                        f"must exceed hinges.stowed_angle[{k}] = {stowed!r} by more than -latch.x1_offset "
                        f"= {-latch.x1_offset!r} (stowed < latch release < deployed)")
        if not stowed <= start < release:
            raise _fail(f"scenario.initial_angles[{k}]", start,
                        f"must be within the travel [{stowed!r}, {release!r}) rad: from the stowed angle "
                        "up to where the latch engages")


def default_config_text() -> str:
    """The shipped default configuration (equal to the reference configuration) as TOML."""
    return resources.files("solardeploy.modeling").joinpath("default_config.toml").read_text(encoding="utf-8")


def _merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: dict(v) if isinstance(v, Mapping) else v for k, v in base.items()}
    for name, table in override.items():
        if isinstance(table, Mapping) and isinstance(out.get(name), dict):
            out[name].update(table)
        else:
            out[name] = table
    return out


def parse_toml(text: str, source: str = "<string>") -> dict[str, Any]:
    """Parse TOML text, turning syntax errors into :class:`ConfigError`."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {str(exc)[:200]}") from None


def load_config(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> Config:
    """Load the default configuration, a user file read over it, then ``overrides``.

    ``overrides`` maps TOML sections to tables of keys, e.g. ``{"panel": {"count": 2}}``.
    """
    data = parse_toml(default_config_text(), "default_config.toml")
    if path is not None:
        user = read_toml_file(path, "--config")
        data = _resized_defaults(data, user)
        data = _merge(data, user)
    if overrides:
        data = _merge(data, overrides)
    return config_from_dict(data)


#: the per-hinge arrays: (section, key)
PER_HINGE_KEYS = (("hinges", "axes"), ("hinges", "deployed_angle"), ("hinges", "stowed_angle"),
                  ("scenario", "initial_angles"))


def _resized_defaults(defaults: dict[str, Any], user: Mapping[str, Any]) -> dict[str, Any]:
    """When a user file changes panel.count, the per-hinge arrays it does not give are the
    defaults resized (accordion fold, see :func:`with_panel_count`); those it gives must fit."""
    count = user.get("panel", {}).get("count") if isinstance(user.get("panel"), Mapping) else None
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        return defaults
    resized = with_panel_count(defaults, count)
    out = _merge(defaults, {})
    for section, key in PER_HINGE_KEYS:
        given = isinstance(user.get(section), Mapping) and key in user[section]
        if not given:
            out[section] = {**out[section], key: resized[section][key]}
    return out


def _check_per_hinge_lengths(data: Mapping[str, Any]) -> None:
    """Every per-hinge array of a wrong length at once (not one per run)."""
    count = data.get("panel", {}).get("count")
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        return
    wrong = [f"{section}.{key} ({len(data[section][key])} entries)" for section, key in PER_HINGE_KEYS
             if isinstance(data.get(section), Mapping) and isinstance(data[section].get(key), list)
             and len(data[section][key]) != count + 1]
    if len(wrong) > 1:
        raise ConfigError(f"panel.count = {count} needs {count + 1} entries (one per hinge) in every per-hinge "
                          f"array; wrong: {', '.join(wrong)}. Give them all, leave them out of the file "
                          "to have the defaults resized, or use --panels")


def with_panel_count(data: Mapping[str, Any], count: int) -> dict[str, Any]:
    """Return a copy of a TOML-layout dict resized to ``count`` panels.

    Per-hinge arrays are extended by repeating the last panel hinge's entry with the axis
    sign alternating (the accordion fold), or truncated.
    """
    out = _merge(data, {})
    out["panel"]["count"] = count
    n = count + 1
    h = dict(out["hinges"])
    for key in ("axes", "deployed_angle", "stowed_angle"):
        values = list(h[key])
        while len(values) < n:
            prev = values[-1]
            values.append([-c for c in prev] if key == "axes" else prev)
        h[key] = values[:n]
    out["hinges"] = h
    sc = dict(out["scenario"])
    angles = list(sc["initial_angles"])
    while len(angles) < n:
        angles.append(angles[-1])
    sc["initial_angles"] = angles[:n]
    out["scenario"] = sc
    return out


def load_config_for(path: str | Path | None = None, panels: int | None = None,
                    friction_law: str | None = None, sets: Sequence[str] = ()) -> Config:
    """Load a configuration, apply ``--set KEY=VALUE`` items (:func:`apply_sets`), and optionally
    change its structure (panel count, friction law)."""
    data = parse_toml(default_config_text(), "default_config.toml")
    if path is not None:
        cfg = load_config(path)
        data = cfg.to_dict()
    if sets:
        count = data["panel"]["count"]
        data = apply_sets(data, sets)
        new_count = data["panel"]["count"]
        if new_count != count and panels is None:
            _count("--set panel.count", new_count)
            _panel_count("--set panel.count", new_count)
            data = with_panel_count(data, new_count)
    if panels is not None:
        _count("--panels", panels)
        data = with_panel_count(data, panels)
    if friction_law is not None:
        _choice("--friction", friction_law, FRICTION_LAWS)
        data = _merge(data, {"friction": {"law": friction_law}})
    return config_from_dict(data)


def parameter_value(data: Mapping[str, Any], name: str) -> float:
    """The number a parameter-vector entry names (dotted TOML path, index suffix for arrays:
    ``control.kp[0]``, ``hinges.axes[1,2]``) in ``Config.to_dict()`` data."""
    base, _, index = name.partition("[")
    section, key = base.split(".")
    value: Any = data[section][key]
    if index:
        for i in index.rstrip("]").split(","):
            value = value[int(i)]
    return float(value)


# ----------------------------------------------------------------------------- writing, --set
def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else
                                                         ("inf" if value > 0 else "-inf"))
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string for what a configuration holds
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def config_toml(config: Config, header: str = "") -> str:
    """The whole configuration as TOML that :func:`load_config` reads back to the same Config
    (floats by their shortest round-trip repr)."""
    lines = [f"# {line}" for line in header.splitlines()]
    for section, table in config.to_dict().items():
        lines += ["", f"[{section}]"]
        lines += [f"{key} = {_toml_value(value)}" for key, value in table.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


_SET_KEY = re.compile(r"^(?P<section>[a-z_]+)\.(?P<key>[a-z_0-9]+)(\[(?P<index>[0-9]+(,[0-9]+)*)\])?$")


def parse_set(item: str) -> tuple[str, str, tuple[int, ...], Any]:
    """``--set section.key=VALUE`` (or ``section.key[i]=VALUE``): the parts, VALUE read as a TOML
    value (a number, true/false, a [list]; a bare word is a string)."""
    name, sep, text = item.partition("=")
    name = name.strip()
    m = _SET_KEY.match(name)
    if not sep or m is None:
        raise ConfigError(f"--set {shown(item)}: must be KEY=VALUE with a dotted configuration key, e.g. "
                          "springs.k_drive=0.36 or control.kp[0]=50")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    index = tuple(int(i) for i in m["index"].split(",")) if m["index"] else ()
    return m["section"], m["key"], index, value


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
        target = table[key] = json.loads(json.dumps(table[key]))  # a copy to change in place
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
