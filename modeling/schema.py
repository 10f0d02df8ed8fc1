"""The configuration schema: every key once, with its shape, unit, check, default, whether it
enters the parameter vector p, and a one-line description.

Everything else derives from :data:`FIELDS`: the section dataclasses and the validation of
:mod:`.config`, the default configuration's TOML (:func:`default_toml`), the parameter vector's
entries and units (:mod:`.parameters`), the dotted names of p entries and dispersions
(:func:`parse_name`, :func:`format_name`), the per-hinge rules (length check, resizing with
``--panels``) and ``solardeploy config --describe`` (:func:`describe`). Adding a key is one
:class:`Field` here plus its physics.

Shapes: ``scalar``; ``vector3``; ``matrix3`` (an inertia: symmetric positive definite);
``per_hinge`` (one entry per hinge, panel.count + 1; resized by repeating the last entry);
``per_hinge_or_scalar`` (one number for every hinge, or a per-hinge list; in p always one entry
per hinge, a scalar broadcast);
``per_hinge_or_vector3`` (one vector for every hinge's child body, or a list of one per hinge;
in p one per hinge, wing 2 taking a single vector's mirror image (x, -y, z));
``per_hinge_axis`` (one unit vector per hinge; resized by flipping the last one: the accordion
fold); ``per_loop`` (empty, or one entry per cable loop, panel.count; in p one entry per loop,
:data:`RULE` where the list is empty); ``per_panel_or_scalar`` and ``per_panel_or_matrix3`` (one
value for every panel, or a list of one per panel; in p always one per panel); ``choice`` (one
of ``choices``); ``count`` (an integer); ``flag`` (true or false); ``scenarios`` (a list of
``[[scenario.extra]]`` tables, :mod:`.user_scenarios`); ``per_wing_or_scalar`` (one number for
every wing, or a list of one per wing); ``limit``, ``limit_per_hinge``, ``limit_per_panel`` (a
requirement: ``[]`` unset, a number, or a list of one per hinge or panel).
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from solardeploy.modeling.checks import (
    ConfigError,
    bad_value,
    check_choice,
    check_damping_ratio,
    check_duration,
    check_factor,
    check_flag,
    check_flex_joint_count,
    check_inertia,
    check_nonnegative,
    check_panel_count,
    check_positive,
    check_probability,
    check_real,
    check_unit_axis,
    check_vector,
    check_wing_count,
    check_zero_or_one,
)
from solardeploy.modeling.friction_laws import FRICTION_LAWS
from solardeploy.modeling.geometry import MIRROR_DIAGONAL
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.modeling.user_scenarios import check_user_scenarios

SHAPES = ("scalar", "vector3", "matrix3", "per_hinge", "per_hinge_or_scalar", "per_hinge_axis",
          "per_hinge_or_vector3",
          "per_loop", "per_panel_or_scalar", "per_panel_or_matrix3", "choice", "count", "flag",
          "scenarios", "per_wing_or_scalar", "limit", "limit_per_hinge", "limit_per_panel")
#: the shapes of a requirement: [] (unset: no requirement), a number (every hinge's or panel's), or
#: (limit_per_hinge, limit_per_panel) a list of one per hinge or per panel
LIMIT_SHAPES = ("limit", "limit_per_hinge", "limit_per_panel")
#: what p holds for a per_loop key the configuration leaves empty: "use the rule" (docs/model.md)
RULE = -1.0


@dataclass(frozen=True)
class Field:
    """One configuration key."""

    section: str
    key: str
    shape: str  #: one of SHAPES
    unit: str
    default: Any
    doc: str
    check: Callable[[str, Any], Any] = check_real  #: the check of one number (of each entry of a list)
    #: a numeric entry of the parameter vector p (False: structural or runtime only; "flex": in p of the
    #: models with flexible panels only, so that a rigid model's p is unchanged; "fitting": in p of the
    #: models with a rigid root fitting only, so that a flexible model without one is unchanged)
    in_p: bool | str = True
    choices: tuple[str, ...] = ()
    #: a gain of a control law the tuner adjusts: (the law, lower bound, upper bound of its default
    #: box, in the key's unit); runtime/tuning/spec.py takes its laws' parameters and bounds from here
    tuning: tuple[str, float, float] | None = None

    @property
    def name(self) -> str:
        return f"{self.section}.{self.key}"

    @property
    def per_panel(self) -> bool:
        return self.shape in ("per_panel_or_scalar", "per_panel_or_matrix3")

    @property
    def per_hinge(self) -> bool:
        """A list of one entry per hinge (a per_hinge_or_scalar key given as a list is one too)."""
        return self.shape in ("per_hinge", "per_hinge_axis", "per_hinge_or_scalar", "per_hinge_or_vector3")

    def single(self, value: Any) -> bool:
        """``value`` is one entry for every hinge or panel (a matrix, a vector), not a list of them."""
        if self.shape == "per_panel_or_matrix3":
            return is_matrix(value)
        if self.shape == "per_hinge_or_vector3":
            return is_vector(value)
        return False

    def validate(self, value: Any, n_hinges: int, wings: int = 1) -> Any:
        """The checked value (tuples for lists) or ConfigError naming the key; ``n_hinges`` counts
        the hinges of every wing (wings x (panel.count + 1))."""
        key = self.name
        each = f", for each of the {wings} wings" if wings > 1 else ""
        if self.shape == "scalar":
            return self.check(key, value)
        if self.shape in ("count", "flag"):
            return self.check(key, value)
        if self.shape == "scenarios":
            return check_user_scenarios(key, value, n_hinges)
        if self.shape == "per_wing_or_scalar":
            if not isinstance(value, list):
                return self.check(key, value)
            if len(value) != wings:
                raise bad_value(key, value, f"must be a number (every wing) or a list of {wings} (one per "
                                            f"wing: wings.count){_given(value)}")
            return tuple(self.check(f"{key}[{i}]", v) for i, v in enumerate(value))
        if self.shape in LIMIT_SHAPES:
            return self._limit(value, n_hinges, wings)
        if self.shape == "choice":
            return check_choice(key, value, self.choices)
        if self.shape == "vector3":
            return check_vector(key, value, 3, self.check)
        if self.shape == "matrix3":
            return check_inertia(key, value)
        if self.shape == "per_panel_or_scalar" and not isinstance(value, list):
            return self.check(key, value)
        if self.shape == "per_panel_or_matrix3" and is_matrix(value):
            return check_inertia(key, value)
        if self.per_panel:
            n_panels = n_hinges - wings
            if not isinstance(value, list) or len(value) != n_panels:
                one = "a 3x3 matrix" if self.shape == "per_panel_or_matrix3" else "a number"
                raise bad_value(key, value, f"must be {one} (every panel) or a list of {n_panels} (one per "
                                            f"panel: panel.count{each}){_given(value)}")
            element = check_inertia if self.shape == "per_panel_or_matrix3" else self.check
            return tuple(element(f"{key}[{i}]", v) for i, v in enumerate(value))
        if self.shape == "per_hinge_or_scalar" and not isinstance(value, list):
            return self.check(key, value)
        if self.shape == "per_hinge_or_vector3":
            if is_vector(value):
                return check_vector(key, value, 3, self.check)
            if not isinstance(value, list) or len(value) != n_hinges:
                raise bad_value(key, value, f"must be a vector [x, y, z] (every hinge's child body) or a list "
                                            f"of {n_hinges} vectors (one per hinge: panel.count + 1{each})"
                                            f"{_given(value)}")
            return tuple(check_vector(f"{key}[{i}]", v, 3, self.check) for i, v in enumerate(value))
        if self.shape == "per_loop":
            if not isinstance(value, list) or len(value) not in (0, n_hinges - wings):
                raise bad_value(key, value, f"must be [] (the rule) or a list of {n_hinges - wings} entries "
                                            f"(one per cable loop: panel.count{each}){_given(value)}")
            return tuple(self.check(f"{key}[{i}]", v) for i, v in enumerate(value))
        if not isinstance(value, list) or len(value) != n_hinges:
            one = "a number (every hinge) or " if self.shape == "per_hinge_or_scalar" else ""
            raise bad_value(key, value, f"must be {one}a list of {n_hinges} entries (one per hinge: "
                                    f"panel.count + 1{each}){_given(value)}")
        element = check_unit_axis if self.shape == "per_hinge_axis" else self.check
        return tuple(element(f"{key}[{i}]", v) for i, v in enumerate(value))

    def _limit(self, value: Any, n_hinges: int, wings: int) -> Any:
        """A requirement: () where unset ([]), a number, or a tuple of one per hinge or panel."""
        key = self.name
        if isinstance(value, list) and not value:
            return ()
        if not isinstance(value, list):
            return self.check(key, value)
        n, what = ((n_hinges, "hinge: panel.count + 1") if self.shape == "limit_per_hinge" else
                   (n_hinges - wings, "panel: panel.count"))
        if self.shape == "limit" or len(value) != n:
            each = f"or a list of {n} (one per {what}{', for each wing' if wings > 1 else ''}), " if (
                self.shape != "limit") else ""
            raise bad_value(key, value, f"must be a number, {each}or [] (no requirement){_given(value)}")
        return tuple(self.check(f"{key}[{i}]", v) for i, v in enumerate(value))

    def entries(self, n_hinges: int, wings: int = 1) -> int:
        """How many entries a list of this key has (hinges, cable loops or panels, of every wing)."""
        return n_hinges if self.per_hinge else n_hinges - wings

    def p_shape(self, n_hinges: int, wings: int = 1) -> tuple[int, ...]:
        """The shape of this key's entries in p (``n_hinges`` of every wing)."""
        panels = n_hinges - wings
        return {"scalar": (), "choice": (), "vector3": (3,), "matrix3": (3, 3), "per_hinge": (n_hinges,),
                "per_hinge_or_scalar": (n_hinges,), "per_hinge_axis": (n_hinges, 3),
                "per_hinge_or_vector3": (n_hinges, 3),
                "per_loop": (panels,), "per_panel_or_scalar": (panels,),
                "per_panel_or_matrix3": (panels, 3, 3)}[self.shape]

    def resized(self, value: Any, n_hinges: int, wings: int = 1) -> Any:
        """A per-hinge list made ``n_hinges`` long (``wings`` blocks, each resized alike):
        truncated, or extended by the last entry (an axis: the last one flipped, the accordion
        fold); a scalar stays (it is every hinge's)."""
        if not isinstance(value, list | tuple) or not value or self.single(value):
            return value if not isinstance(value, tuple) else list(value)
        length = (n_hinges - wings if self.shape == "per_loop" or self.per_panel else n_hinges) // wings
        blocks = [list(value)] if len(value) % wings else [
            list(value[w * len(value) // wings:(w + 1) * len(value) // wings]) for w in range(wings)]
        out = []
        for block in blocks:
            while len(block) < length:
                last = block[-1]
                block.append([-c for c in last] if self.shape == "per_hinge_axis" else last)
            out += block[:length]
        return out

    def mirrored(self, value: Any) -> Any:
        """The value of one wing made the value of two: wing 2 the mirror image of wing 1 through the
        bus x-z plane (an axis, an axial vector, (a_x, a_y, a_z) -> (-a_x, a_y, -a_z); an inertia
        M I M with M = diag(1, -1, 1); every other entry the same). A scalar, a single matrix (wing 2
        takes its mirror image, see :func:`value_at`) and an empty list stay."""
        if not isinstance(value, list | tuple) or not value or self.single(value):
            return value if not isinstance(value, tuple) else list(value)
        if self.shape == "per_hinge_or_vector3":  # a polar vector: (x, y, z) -> (x, -y, z)
            return [list(a) for a in value] + [[a[0], -a[1], a[2]] for a in value]
        if self.shape == "per_hinge_axis":
            return [list(a) for a in value] + [[-a[0], a[1], -a[2]] for a in value]
        if self.shape == "per_panel_or_matrix3":
            return [_rows(m) for m in value] + [mirrored_inertia(m) for m in value]
        return list(value) + list(value)


@dataclass(frozen=True)
class Section:
    name: str
    type_name: str  #: the dataclass of the section (config.BusConfig, ...)
    doc: str


SECTIONS: tuple[Section, ...] = (
    Section("bus", "BusConfig", "spacecraft main body, frame origin at its centre of mass"),
    Section("yoke", "YokeConfig", "the yoke between the bus and the first panel (hinge 0 -> hinge 1)"),
    Section("wings", "WingsConfig", "wings on the bus: wing 2 is the mirror image of wing 1 through the bus "
                                    "x-z plane unless per-hinge lists make them differ"),
    Section("panel", "PanelConfig", "the solar panels (identical)"),
    Section("panel.flex", "PanelFlexConfig", "flexible panels (docs/model.md): joints = 0 is the rigid "
                                             "reference; M >= 1 flexible joints per panel, each a bending "
                                             "and a torsion rotation with spring and damper"),
    Section("hinges", "HingesConfig", "hinge geometry, hinges from 0: hinge 0 joins the bus (parent) and "
                                      "the yoke (child), hinge k >= 1 panel k-1 (the yoke for k = 1) and "
                                      "panel k"),
    Section("springs", "SpringsConfig", "drive torsion springs, eq. (1): T = k_drive (deployed_angle - theta)"),
    Section("ccl", "CclConfig", "closed cable loops, eqs. (2)-(3), loop j coupling hinges j and j+1: "
                                "k_0 = cable_stiffness r1^2, k_j = k_0/4"),
    Section("latch", "LatchConfig", "latch, eqs. (4)-(5): STEP x BISTOP, offsets from each deployed angle"),
    Section("stowed_stop", "StowedStopConfig", "one-sided contact at each hinge's stowed angle (the stack "
                                               "is solid): BISTOP's lower half"),
    Section("friction", "FrictionConfig", "3-D revolute-joint friction, identical at every hinge"),
    Section("control", "ControlConfig", "fuzzy adaptive PD attitude controller and the plain PD law"),
    Section("scenario", "ScenarioConfig", "the simulated deployment"),
    Section("margins", "MarginsConfig", "motorization margin of the hinge drives (ECSS-E-ST-33-01C): the "
                                        "drive torque against the resistive torques, each times its "
                                        "uncertainty factor"),
    Section("requirements", "RequirementsConfig", "your pass/fail limits (a hinge specification, the "
                                                  "mission's): [] is unset, no requirement; the report judges "
                                                  "the limits you set, and the standard's motorization margin "
                                                  "([margins])"),
    Section("rig", "RigConfig", "the ground-test rig of a clamped bus (bus.fixed = true; a free-floating "
                                "model has none): gravity and an offload support under every body "
                                "(docs/model.md \"The rig\")"),
    Section("rig.support", "RigSupportConfig", "the offload supports, one under each body of a wing "
                                               "(docs/model.md \"The rig\")"),
    Section("air", "AirConfig", "the air around the panels on the rig of a clamped bus (docs/model.md \"The "
                                "rig\"); vacuum by default"),
)

_I = "kg*m^2"
_LAWS = tuple(FRICTION_LAWS)
_PLATE = [[2.641666666666667, 0.0, 0.0], [0.0, 1.009083333333333, 0.0], [0.0, 0.0, 1.634083333333333]]
_HALF_PI, _PI = 1.5707963267948966, 3.141592653589793


def _f(section: str, key: str, shape: str, unit: str, default: Any, doc: str, check=check_real,
       **kw: Any) -> Field:
    return Field(section, key, shape, unit, default, doc, check, **kw)


#: every key of the configuration, section by section, in the order of the default TOML
FIELDS: tuple[Field, ...] = (
    _f("bus", "mass", "scalar", "kg", 1000.0, "mass", check_positive),
    _f("bus", "inertia", "matrix3", _I, [[700.0, 12.0, -8.0], [12.0, 650.0, 15.0], [-8.0, 15.0, 720.0]],
       "inertia about the CoM, bus axes"),
    _f("bus", "size", "vector3", "m", [2.0, 2.0, 2.0], "box edge lengths (drawing only)", check_positive,
       in_p=False),
    _f("bus", "fixed", "flag", "-", False, "true: the bus is clamped to the inertial frame, as on a ground "
       "deployment rig (q = theta only; the hinge 0 wrench is the load the rig takes; no attitude control)",
       check_flag, in_p=False),
    _f("yoke", "mass", "scalar", "kg", 5.0, "mass", check_positive),
    _f("yoke", "length", "scalar", "m", 0.80, "hinge 0 -> hinge 1, along +y when deployed", check_positive),
    _f("yoke", "inertia", "matrix3", _I, [[0.30, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.30]],
       "inertia about its CoM (mid-length), yoke axes"),
    _f("wings", "count", "count", "1", 1, "number of wings (1 or 2); hinges are numbered wing by wing, every "
       "per-hinge list has wings x (panel.count + 1) entries", check_wing_count, in_p=False),
    _f("wings", "release_delay", "per_wing_or_scalar", "s", 0.0, "each wing's root hinge stuck (held by its "
       "friction, times 1e4) until then, in the scenarios with friction; one for every wing or one per wing",
       check_nonnegative, in_p=False),
    _f("panel", "count", "count", "1", 3, "number of panels N (1 to 31)", check_panel_count, in_p=False),
    _f("panel", "mass", "per_panel_or_scalar", "kg", 10.0,
       "mass, one for every panel or one per panel (panel 1 next to the yoke first)", check_positive),
    _f("panel", "length", "per_panel_or_scalar", "m", 1.40,
       "hinge to hinge, along +y when deployed; one for every panel or one per panel", check_positive),
    _f("panel", "width", "per_panel_or_scalar", "m", 1.10, "along the hinge line, z (the drawing; and on the "
       "rig, the width the air acts on)", check_positive, in_p="rig"),
    _f("panel", "thickness", "per_panel_or_scalar", "m", 0.03, "along x (drawing only)", check_positive,
       in_p=False),
    _f("panel", "inertia", "per_panel_or_matrix3", _I, _PLATE, "inertia about the CoM (panel centre), panel "
       "axes; one 3x3 matrix for every panel or a list of one per panel"),
    _f("panel.flex", "joints", "count", "1", 0, "M flexible joints per panel at (j + 1/2) L/M from its hinge "
       "(M + 1 rigid pieces, a Hencky bar chain); 0: rigid panels (the reference); at most 16",
       check_flex_joint_count, in_p=False),
    _f("panel.flex", "bending_stiffness", "per_panel_or_scalar", "N*m^2", 7200.0, "EI of the out-of-plane "
       "bending (about the axis parallel to the panel's hinge axis); one for every panel or one per panel",
       check_positive, in_p="flex"),
    _f("panel.flex", "torsion_stiffness", "per_panel_or_scalar", "N*m^2", 4000.0, "GJ of the torsion about "
       "the span axis; one for every panel or one per panel", check_positive, in_p="flex"),
    _f("panel.flex", "damping_ratio", "scalar", "1", 0.005, "zeta of the clamped panel's first bending mode "
       "(stiffness-proportional damping of every flexible joint)", check_damping_ratio, in_p="flex"),
    _f("panel.flex", "root_length", "scalar", "m", 0.0, "a rigid root fitting: the panel's first root_length "
       "(the hinge fitting, the pawl's bracket, the edge frame) is one rigid piece, the Hencky chain spans the "
       "rest (0: the chain over the whole span, the reference); every panel; < panel.length", check_nonnegative,
       in_p="fitting"),
    _f("panel.flex", "root_mass", "scalar", "kg", 0.0, "the fitting's own mass, added at its centre, beside "
       "the panel's mass over root_length (0: none); every panel", check_nonnegative, in_p="fitting"),
    _f("hinges", "root_point", "vector3", "m", [-0.40, 1.00, 0.30],
       "hinge 0 (bus -> yoke) point, bus axes relative to the bus CoM, deployed"),
    _f("hinges", "axes", "per_hinge_axis", "1", [[0, 0, 1], [0, 0, -1], [0, 0, 1], [0, 0, -1]],
       "unit hinge axes, constant in parent and child (the accordion fold alternates them)"),
    _f("hinges", "deployed_angle", "per_hinge", "rad", [_HALF_PI, _PI, _PI, _PI],
       "joint angle of the straight, deployed array"),
    _f("hinges", "stowed_angle", "per_hinge", "rad", [0.0, 0.0, 0.0, 0.0], "joint angle of the stowed stack"),
    _f("springs", "k_drive", "per_hinge_or_scalar", "N*m/rad", 0.30, "drive spring rate, one for every hinge "
       "or one per hinge", check_nonnegative),
    _f("springs", "residual_torque", "per_hinge_or_scalar", "N*m", 0.0,
       "drive torque left at the deployed angle (T = k_drive (deployed - theta) + residual_torque), one for "
       "every hinge or one per hinge"),
    _f("ccl", "cable_stiffness", "scalar", "N/m", 4500.0, "cable stiffness, so that k = 4500 r^2 in N*m/rad",
       check_nonnegative),
    _f("ccl", "r1", "scalar", "m", 0.06, "pulley radius at hinge 0 (the paper's r1 = 2 r2 = 2 r3, its hinges "
       "counted from 1)", check_positive),
    _f("ccl", "yoke_ratio", "scalar", "1", 2.0,
       "pulley ratio r1/r2 at the yoke: the 2 in (2 theta_0 - theta_1), hinges from 0", check_positive),
    _f("ccl", "loop_stiffness", "per_loop", "N*m/rad", [],
       "stiffness of each cable loop (loop 0 couples hinges 0 and 1); [] = the 4500 r^2 rule",
       check_nonnegative),
    _f("latch", "x1_offset", "scalar", "rad", -0.010, "step starts (the release angle)"),
    _f("latch", "x2_offset", "scalar", "rad", -0.005, "step complete (the latch engaged)"),
    _f("latch", "x3_offset", "scalar", "rad", -0.005, "lower stop of bistop"),
    _f("latch", "x4_offset", "scalar", "rad", 0.005, "upper stop of bistop"),
    _f("latch", "k", "scalar", "N*m/rad^e", 2.0e4, "stop stiffness", check_nonnegative),
    _f("latch", "e", "scalar", "1", 1.5, "stiffness exponent", check_positive),
    _f("latch", "cmax", "scalar", "N*m*s/rad", 2000.0,
       "maximum stop damping (published latch models: 1e3-2.5e3)",
       check_nonnegative),
    _f("latch", "d", "scalar", "rad", 1.0e-3, "penetration at which cmax is reached", check_positive),
    _f("latch", "model", "choice", "-", "pawl",
       "pawl: the latch engages the first time theta reaches x2 and stays engaged (the STEP factor held "
       "at 1); paper: eqs. (4)-(5) memoryless (a hinge back below x2 loses its latch torque). In p: its "
       "index in the choices (pawl 0, paper 1)", choices=("pawl", "paper")),
    _f("latch", "hold_torque", "per_hinge_or_scalar", "N*m", 1.0e6,
       "the largest restoring torque an engaged pawl carries (either model): past it the pawl fails (the "
       "latch overloaded: no restoring torque below x3 from then on; the stop above x4 stays); 1e6 is "
       "unbreakable for the reference; one for every hinge or one per hinge", check_positive),
    _f("latch", "engaged", "per_hinge_or_scalar", "1", 0.0,
       "1: the hinge's pawl is engaged at t = 0 (a run that starts deployed); 0: not yet. The core sets "
       "it at the located engagement (theta reaching x2) from then on; one for every hinge or one per hinge",
       check_zero_or_one),
    _f("latch", "overloaded", "per_hinge_or_scalar", "1", 0.0,
       "1: the hinge's pawl has failed at t = 0; 0: intact. The core sets it at the located overload "
       "(the restoring torque reaching hold_torque); one for every hinge or one per hinge", check_zero_or_one),
    _f("stowed_stop", "offset", "scalar", "rad", 0.0, "from the stowed angle"),
    _f("stowed_stop", "k", "scalar", "N*m/rad^e", 2.0e4, "stop stiffness", check_nonnegative),
    _f("stowed_stop", "e", "scalar", "1", 1.5, "stiffness exponent", check_positive),
    _f("stowed_stop", "cmax", "scalar", "N*m*s/rad", 2000.0, "maximum stop damping", check_nonnegative),
    _f("stowed_stop", "d", "scalar", "rad", 1.0e-3, "penetration at which cmax is reached", check_positive),
    _f("friction", "law", "choice", "-", "stribeck", "the friction law: " + ", ".join(
        f"{name} ({law.doc})" for name, law in FRICTION_LAWS.items()), in_p=False, choices=_LAWS),
    _f("friction", "mu_static", "scalar", "1", 0.15, "static friction coefficient", check_nonnegative),
    _f("friction", "mu_dynamic", "scalar", "1", 0.10, "dynamic (Coulomb) friction coefficient",
       check_nonnegative),
    _f("friction", "stribeck_velocity", "scalar", "m/s", 1.0e-4, "Stribeck sliding speed at the pin surface",
       check_positive),
    _f("friction", "tanh_velocity", "scalar", "m/s", 1.0e-5, "regularisation of sign(v) (stribeck law)",
       check_positive),
    _f("friction", "pin_radius", "scalar", "m", 0.010, "pin radius r_p", check_positive),
    _f("friction", "thrust_radius", "scalar", "m", 0.012, "radius r_a at which the axial load acts",
       check_nonnegative),
    _f("friction", "bearing_span", "scalar", "m", 0.80, "distance l_p between the two hinge brackets",
       check_positive),
    _f("friction", "preload", "scalar", "N", 100.0, "radial preload of the hinge bearings", check_nonnegative),
    _f("friction", "norm_epsilon", "scalar", "N", 1.0e-3, "smoothing of |.| in the load norms", check_positive),
    _f("friction", "sigma0", "scalar", "1/m", 1.0e5, "LuGre bristle stiffness (friction coefficient per metre "
       "of bristle deflection at the pin surface)", check_positive),
    _f("friction", "sigma1", "scalar", "s/m", 300.0, "LuGre bristle damping", check_nonnegative),
    _f("friction", "viscous", "per_hinge_or_scalar", "N*m*s/rad", 0.0,
       "viscous hinge damping (a rotary damper), one for every hinge or one per hinge", check_nonnegative),
    _f("friction", "factor", "per_hinge_or_scalar", "1", 1.0,
       "multiplies the hinge's friction torque (not its damper): a sensitivity case, e.g. one wing's friction "
       "x 3; one for every hinge or one per hinge", check_nonnegative),
    _f("friction", "static_torque", "per_hinge_or_scalar", "N*m", 0.0,
       "torque law: static friction torque Ts, one for every hinge or one per hinge", check_nonnegative),
    _f("friction", "dynamic_torque", "per_hinge_or_scalar", "N*m", 0.0,
       "torque law: dynamic friction torque Td, one for every hinge or one per hinge", check_nonnegative),
    _f("friction", "stribeck_rate", "scalar", "rad/s", 1.0e-2, "torque law: Stribeck rate w_s", check_positive),
    _f("friction", "tanh_rate", "scalar", "rad/s", 1.0e-3,
       "torque law: regularisation w_t of sign(theta_dot)", check_positive),
    _f("control", "kp", "vector3", "N*m/rad", [40.0, 40.0, 40.0], "base proportional gains per bus axis",
       check_nonnegative, tuning=("fuzzy_smooth", 0.0, 1000.0)),
    _f("control", "kd", "vector3", "N*m*s/rad", [400.0, 400.0, 400.0], "base derivative gains per bus axis",
       check_nonnegative, tuning=("fuzzy_smooth", 0.0, 10000.0)),
    _f("control", "torque_limit", "scalar", "N*m", 2.0, "torque limit per axis", check_positive),
    _f("control", "error_scale", "scalar", "rad", 0.05, "|e| mapped to the fuzzy universe edge 3",
       check_positive, tuning=("fuzzy_smooth", 1e-4, 1.0)),
    _f("control", "rate_scale", "scalar", "rad/s", 0.005, "|e_dot| mapped to the fuzzy universe edge 3",
       check_positive, tuning=("fuzzy_smooth", 1e-5, 0.1)),
    _f("control", "dkp_scale", "scalar", "N*m/rad", 20.0, "kp added per fuzzy output unit (outputs on [-3, 3])",
       check_nonnegative, tuning=("fuzzy_smooth", 0.0, 500.0)),
    _f("control", "dkd_scale", "scalar", "N*m*s/rad", 200.0, "kd added per fuzzy output unit",
       check_nonnegative, tuning=("fuzzy_smooth", 0.0, 5000.0)),
    _f("control", "sample_time", "scalar", "s", 0.0, "0: continuous control, > 0: zero-order hold",
       check_nonnegative, in_p=False),
    _f("control", "pd_kp", "vector3", "N*m/rad", [40.0, 40.0, 40.0],
       "gains of the plain PD law (its own: tuning one law never moves the other)", check_nonnegative,
       tuning=("pd", 0.0, 1000.0)),
    _f("control", "pd_kd", "vector3", "N*m*s/rad", [400.0, 400.0, 400.0],
       "derivative gains of the plain PD law", check_nonnegative, tuning=("pd", 0.0, 10000.0)),
    _f("scenario", "duration", "scalar", "s", 40.0, "simulated time", check_duration, in_p=False),
    _f("scenario", "initial_angles", "per_hinge", "rad", [0.0, 0.0, 0.0, 0.0], "joint angles at t = 0",
       in_p=False),
    _f("scenario", "lagging_friction_factor", "scalar", "1", 3.0, "two wings, the lagging_wing scenarios: the "
       "last wing's friction times this (3: the ECSS friction uncertainty factor)", check_factor, in_p=False),
    _f("scenario", "extra", "scenarios", "-", [], "your own scenarios, each a [[scenario.extra]] table: name, "
       "friction (true/false), control (none, pd, fuzzy, fuzzy_smooth), optional initial_angles [rad] and "
       "duration [s] (default: the two keys above)", in_p=False),
    _f("margins", "friction_factor", "scalar", "1", 3.0, "uncertainty factor on the hinge friction torque",
       check_factor, in_p=False),
    _f("margins", "spring_factor", "scalar", "1", 1.2, "on resistive springs (a cable loop that resists, the "
       "latch before lock)", check_factor, in_p=False),
    _f("margins", "harness_factor", "scalar", "1", 3.0, "on the harness torque", check_factor, in_p=False),
    _f("margins", "harness_torque", "scalar", "N*m", 0.0, "constant resistive harness torque at every hinge",
       check_nonnegative, in_p=False),
    _f("margins", "required_ratio", "scalar", "1", 2.0,
       "the motorization ratio ECSS-E-ST-33-01C requires: the report judges the static ratio (the drive at the "
       "travel's end against the factored resistances, docs/model.md \"Margins\") against it", check_factor,
       in_p=False),
    _f("requirements", "min_motorization_ratio", "limit", "1", [], "your required simulated motorization ratio "
       "along the travel (every load of the run; the standard's is the static one, margins.required_ratio)",
       check_positive, in_p=False),
    _f("requirements", "peak_radial_load", "limit_per_hinge", "N", [], "allowable radial load: one for every "
       "hinge, or one per hinge", check_positive, in_p=False),
    _f("requirements", "peak_axial_load", "limit_per_hinge", "N", [], "allowable axial load: one for every "
       "hinge, or one per hinge", check_positive, in_p=False),
    _f("requirements", "peak_bending_moment", "limit_per_hinge", "N*m", [], "allowable bending moment: one for "
       "every hinge, or one per hinge", check_positive, in_p=False),
    _f("requirements", "peak_panel_root_bending_moment", "limit_per_panel", "N*m", [], "allowable out-of-plane "
       "bending moment at a panel's root (about the axis parallel to its hinge axis; flexible panels): one for "
       "every panel, or one per panel", check_positive, in_p=False),
    _f("requirements", "deployment_time", "limit", "s", [], "every hinge latched by then", check_positive,
       in_p=False),
    _f("requirements", "peak_attitude", "limit", "deg", [], "largest bus attitude error (controlled "
       "scenarios)", check_positive, in_p=False),
    _f("requirements", "final_attitude", "limit", "deg", [], "bus attitude error at the end (controlled "
       "scenarios)", check_positive, in_p=False),
    _f("requirements", "latch_probability", "limit", "1", [], "Monte Carlo: the probability that every hinge "
       "latches and stays latched, judged by the lower end of its Clopper-Pearson interval", check_probability,
       in_p=False),
    # the rig (in p of clamped-bus models only: a flight model's p and numbers are unchanged)
    _f("rig", "gravity", "vector3", "m/s^2", [0.0, 0.0, 0.0], "gravity in bus axes: each body's weight m g at "
       "its centre of mass (0: flight); the vertical is its opposite, e.g. [0, 0, -9.80665] with the hinge "
       "axes along z", in_p="rig"),
    _f("rig.support", "offset", "per_hinge_or_vector3", "m", [0.0, 0.0, 0.0], "the offload support's point "
       "under each body of a wing (hinge k's child: the yoke for hinge 0, then each panel), from the body's "
       "centre of mass, body axes; a flexible panel's support is on the piece that holds the point; one "
       "vector for every body or one per hinge", in_p="rig"),
    _f("rig.support", "mass", "per_hinge_or_scalar", "kg", 0.0, "the support's moving mass (air-bearing pad, "
       "trolley), carried with its point: it adds to the inertia, not to the weight", check_nonnegative,
       in_p="rig"),
    _f("rig.support", "friction", "per_hinge_or_scalar", "1", 0.0, "Coulomb coefficient of the support, times "
       "the supported weight |m g|, against its point's velocity normal to g (smoothed: friction_velocity)",
       check_nonnegative, in_p="rig"),
    _f("rig.support", "viscous", "per_hinge_or_scalar", "N*s/m", 0.0, "viscous drag of the support against "
       "its point's velocity normal to g", check_nonnegative, in_p="rig"),
    _f("air", "density", "scalar", "kg/m^3", 0.0, "air density rho (0: vacuum; 1.225 at sea level, 15 C)",
       check_nonnegative, in_p="rig"),
    _f("air", "drag_coefficient", "scalar", "1", 1.2, "C_d of a flat plate normal to the flow: the pressure "
       "drag per unit area -1/2 rho C_d v_n |v_n| n on each panel", check_nonnegative, in_p="rig"),
    _f("air", "added_mass_coefficient", "scalar", "1", 1.0, "c_a: the added mass per unit span for motion "
       "along the panel's normal is c_a rho pi w^2 / 4 (strip theory: a flat plate's potential-flow added "
       "mass, J. N. Newman, Marine Hydrodynamics, MIT Press 1977)", check_nonnegative, in_p="rig"),
    _f("air", "smoothing_velocity", "scalar", "m/s", 1e-3, "|v_n| smoothed as sqrt(v_n^2 + v_s^2), as the "
       "friction's", check_positive, in_p="rig"),
    _f("rig.support", "friction_velocity", "scalar", "m/s", 1e-3, "the support friction's smoothing, as the "
       "hinge friction's tanh: F = -mu |m g| v_h / sqrt(|v_h|^2 + v_s^2)", check_positive, in_p="rig"),
)


def section_fields(section: str) -> tuple[Field, ...]:
    return tuple(f for f in FIELDS if f.section == section)


def field(name: str) -> Field:
    """The field of the dotted key ``section.key``; ConfigError naming what is allowed."""
    for f in FIELDS:
        if f.name == name:
            return f
    raise ConfigError(f"{name}: unknown configuration key (see solardeploy config --describe)")


PER_HINGE_FIELDS: tuple[Field, ...] = tuple(f for f in FIELDS if f.per_hinge)
#: the lists resized with the panel count (per hinge, per cable loop, per panel)
RESIZED_FIELDS: tuple[Field, ...] = tuple(f for f in FIELDS
                                         if f.per_hinge or f.per_panel or f.shape == "per_loop")


# ----------------------------------------------------------------------------- dotted names
_NAME = re.compile(  # a section may be a sub-table: panel.flex.joints
    r"^(?P<section>[a-z_]+(?:\.[a-z_]+)?)\.(?P<key>[a-z_0-9]+)(\[(?P<index>[0-9]+(,[0-9]+)*)\])?$")


def parse_name(name: str) -> tuple[str, str, tuple[int, ...]] | None:
    """``section.key[i,j]`` -> (section, key, (i, j)); None when it is not such a name. The one
    parser of dotted names (p entries, dispersions, --set)."""
    m = _NAME.match(name)
    if m is None:
        return None
    index = tuple(int(i) for i in m["index"].split(",")) if m["index"] else ()
    return m["section"], m["key"], index


def base_name(name: str) -> str:
    """``section.key`` of an entry name ``section.key[i,j]`` (the name itself when it has no index
    or is not a dotted name): the array an entry belongs to."""
    parsed = parse_name(name)
    return f"{parsed[0]}.{parsed[1]}" if parsed else name


def format_name(section: str, key: str, index: Sequence[int] = ()) -> str:
    """The dotted name of an entry: ``control.kp[0]``, ``bus.inertia[0,1]``, ``latch.k``."""
    return f"{section}.{key}" + (f"[{','.join(str(i) for i in index)}]" if index else "")


def indexed_names(section: str, key: str, shape: tuple[int, ...]) -> list[str]:
    """Every entry name of an array of ``shape`` in row-major order (p's order)."""
    import itertools

    return [format_name(section, key, index) for index in itertools.product(*(range(n) for n in shape))]


@functools.cache
def parameter_names(spec: ModelSpec) -> tuple[str, ...]:
    """The dotted names of p for model ``spec``, in p's order: the schema's keys that enter p (a
    friction key only of its own law, a flexible panel's key only with flexible joints, a root
    fitting's only with a root fitting), each expanded over its shape."""
    friction_law, flex_joints, root_fitting = spec.friction_law, spec.flex_joints, spec.root_fitting
    n_hinges, wings = spec.n_hinges, spec.wings
    claimed = {f"friction.{key}" for entry in FRICTION_LAWS.values() for key in entry.parameters}
    own = {f"friction.{key}" for key in FRICTION_LAWS[friction_law].parameters}
    names: list[str] = []
    for f in FIELDS:
        rigid_only = f.in_p == "flex" and not flex_joints  # a flexible panel's key, in a rigid model
        unfitted = f.in_p == "fitting" and not root_fitting  # a root fitting's key, in a model without one
        flying = f.in_p == "rig" and not spec.fixed_base  # the rig's keys, in a free-floating model
        if not f.in_p or (f.name in claimed and f.name not in own) or rigid_only or unfitted or flying:
            continue
        names += indexed_names(f.section, f.key, f.p_shape(n_hinges, wings))
    return tuple(names)


def value_at(data: Mapping[str, Any], name: str) -> float:
    """The number the entry ``name`` holds in TOML-layout ``data`` (a scalar of a
    per_hinge_or_scalar key is every hinge's entry)."""
    parsed = parse_name(name)
    if parsed is None:
        raise KeyError(name)
    section, key, index = parsed
    value: Any = data[section][key]
    if isinstance(value, str):  # a choice in p: its index in the field's choices
        return float(field(f"{section}.{key}").choices.index(value))
    if isinstance(value, list | tuple) and not value and index:
        return RULE  # an empty per-loop list: every loop takes the rule
    sign = 1.0
    if len(index) == 3 and is_matrix(value):  # one inertia for every panel (wing 2: its mirror image)
        panels = int(data["panel"]["count"])
        if index[0] >= panels:
            sign = MIRROR_DIAGONAL[index[1]] * MIRROR_DIAGONAL[index[2]]
        index = index[1:]
    elif len(index) == 2 and is_vector(value):  # one vector for every hinge (wing 2: its mirror image)
        if index[0] >= int(data["panel"]["count"]) + 1:
            sign = MIRROR_DIAGONAL[index[1]]
        index = index[1:]
    for i in index:
        if not isinstance(value, list | tuple):
            break  # a scalar given for every hinge
        value = value[i]
    return sign * float(value)


#: the mirror through the bus x-z plane, M = diag(1, -1, 1)


def _rows(m: Any) -> list[list[float]]:
    return [list(r) for r in m]


def _given(value: Any) -> str:
    """How many entries a list of the wrong length holds, for the message."""
    return f"; {len(value)} given" if isinstance(value, list | tuple) else ""


def mirrored_inertia(m: Any) -> list[list[float]]:
    """M I M for M = diag(1, -1, 1): the xy and yz products change sign."""
    return [[MIRROR_DIAGONAL[i] * MIRROR_DIAGONAL[j] * float(m[i][j]) for j in range(3)] for i in range(3)]


def is_vector(value: Any) -> bool:
    """A list of 3 numbers, not a list of vectors."""
    return (isinstance(value, list | tuple) and len(value) == 3
            and all(not isinstance(v, list | tuple) for v in value))


def is_matrix(value: Any) -> bool:
    """A 3x3 matrix (a list of 3 lists of numbers), not a list of matrices."""
    return (isinstance(value, list | tuple) and len(value) == 3
            and all(isinstance(r, list | tuple) and r and not isinstance(r[0], list | tuple) for r in value))


def per_panel(value: Any, n_panels: int) -> list:
    """A per_panel_or_* value as one entry per panel (a number or a 3x3 matrix each)."""
    if isinstance(value, list | tuple) and not is_matrix(value):
        return list(value)
    return [value] * n_panels


def per_hinge(value: Any, n_hinges: int) -> tuple[float, ...]:
    """A per_hinge_or_scalar value as one number per hinge."""
    return tuple(float(v) for v in value) if isinstance(value, list | tuple) else (float(value),) * n_hinges


# ----------------------------------------------------------------------------- defaults, describe
def default_data() -> dict[str, dict[str, Any]]:
    """The default configuration in TOML layout (copies: safe to change)."""
    import copy

    return {s.name: {f.key: copy.deepcopy(f.default) for f in section_fields(s.name)} for s in SECTIONS}


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else
                                                         ("inf" if value > 0 else "-inf"))
    if isinstance(value, str):
        import json

        return json.dumps(value)  # a TOML basic string for what a configuration holds
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):  # an inline table (a [[scenario.extra]] entry)
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


DEFAULT_HEADER = """\
# Default configuration of solardeploy: spacecraft bus + yoke + 3-panel solar array.
# SI units throughout (m, kg, s, rad, N, N*m). Frames and sign conventions: docs/model.md.
# A configuration file you pass with --config is read over this one: give only what you change.
# Printed by `solardeploy config --print-default`; every key with its unit: `solardeploy config --describe`.
"""


def default_toml() -> str:
    """The default configuration as commented TOML, written from :data:`FIELDS`."""
    lines = [DEFAULT_HEADER.rstrip("\n")]
    for s in SECTIONS:
        lines += ["", f"[{s.name}]  # {s.doc}"]
        for f in section_fields(s.name):
            unset = " (unset: no requirement)" if f.shape in LIMIT_SHAPES and f.default == [] else ""
            lines.append(f"{f.key} = {toml_value(f.default)}  # [{f.unit}]{unset} {f.doc}")
    return "\n".join(lines) + "\n"


def describe() -> str:
    """``solardeploy config --describe``: every key with its shape, unit, default, whether it is in
    p (a change needs no regeneration) and what it means."""
    out = []
    for s in SECTIONS:
        out += ["", f"[{s.name}]  {s.doc}"]
        for f in section_fields(s.name):
            where = ("p; from 0 to non-zero: a model with a root fitting" if f.in_p == "fitting" else
                     "p" if f.in_p else ("structure" if f.name in STRUCTURAL else "runtime"))
            default = ("[] (unset: no requirement)" if f.shape in LIMIT_SHAPES and f.default == []
                       else toml_value(f.default))
            out.append(f"  {f.key:<22s} {f.shape:<15s} [{f.unit}]  default {default}  ({where})")
            out.append(f"      {f.doc}")
    legend = ("(p): an entry of the parameter vector, changed without regeneration; (structure): a new model "
              "is generated; (runtime): read by the runtime only")
    return legend + "\n" + "\n".join(out).lstrip("\n") + "\n"


#: the keys that select a model's structure (a change generates a new model)
STRUCTURAL = ("panel.count", "friction.law", "bus.fixed", "wings.count", "panel.flex.joints")
