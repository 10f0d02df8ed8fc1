"""What a model is: :class:`ModelSpec`, the one immutable value every layer takes.

A model is its :class:`~solardeploy.modeling.structure.Structure` (wings, panels per wing, a free
or clamped bus, flexible joints per panel, a root fitting) and its friction law. Everything else
that names or sizes a model follows from that value alone: its name (the folder and C prefix),
its hinge numbering, the flexible rotations' count, the bristle states and the state layout
(:class:`StateLayout`). ``derive`` and its cache key, the parameter vector, the state layout, the
manifest (which records it once, as ``structure``), the runtime's loaders and their errors all
take a ModelSpec, as every algorithm of Pinocchio takes one constant Model.

State x = [r(3); quat(4); theta(n); v(3); omega(3); theta_dot(n); z(n_z)], SI units:
r (m, bus CoM in N), quat (w, x, y, z; bus to N), theta (rad, hinge angles), v (m/s, bus CoM
velocity in bus axes), omega (rad/s, bus angular velocity in bus axes), theta_dot (rad/s) and z
(the friction law's internal states: LuGre's bristle deflections at the pin surface, m; none for
memoryless laws). With a fixed bus
(ground test) the r, quat, v and omega blocks are empty: x = [theta; theta_dot; z]. With
flexible panels (M flexible joints per panel) a block ``flex`` of the flexible rotations (rad)
follows theta and a block ``flex_rate`` (rad/s) follows theta_dot: per panel (hinge k >= 1 of its
wing), per joint j = 0..M-1 from its hinge, the bending then the torsion rotation, named
``flex_bend[k,j]``, ``flex_twist[k,j]`` (rates ``flex_bend_rate[k,j]``, ...); rigid models have
no such blocks.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

from solardeploy.modeling.friction_laws import FrictionLaw, friction_law
from solardeploy.modeling.structure import NUMBERING, Structure


class ManifestDisagreementError(ValueError):
    """A manifest entry whose recorded structure disagrees with itself or with its model's name."""


@dataclass(frozen=True)
class ModelSpec:
    """One model: its structure and its friction law (refused by name when not registered)."""

    structure: Structure
    friction_law: str

    def __post_init__(self) -> None:
        friction_law(self.friction_law, "friction_law")  # ValueError naming the allowed laws

    # -- built from ------------------------------------------------------------------------------
    @classmethod
    def of(cls, wings: int = 1, panels: int = 3, law: str = "stribeck", fixed_base: bool = False,
           flex_joints: int = 0, root_fitting: bool = False) -> ModelSpec:
        """The model of ``wings`` wings of ``panels`` panels with friction law ``law``."""
        return cls(Structure(wings, panels, fixed_base, flex_joints, root_fitting), law)

    @classmethod
    def from_hinges(cls, n_hinges: int, law: str = "stribeck", wings: int = 1, fixed_base: bool = False,
                    flex_joints: int = 0, root_fitting: bool = False) -> ModelSpec:
        """The model of ``n_hinges`` hinges over ``wings`` wings (ValueError when they do not divide)."""
        s = Structure.from_hinges(n_hinges, wings, fixed_base)
        return cls(Structure(s.wings, s.panels, fixed_base, flex_joints, root_fitting), law)

    @classmethod
    def from_entry(cls, entry: Mapping[str, Any], name: str | None = None) -> ModelSpec:
        """The model a manifest entry records (its ``structure``), checked against everything else the
        entry says about it: its hinge count, numbering and names, its state layout, and ``name``
        (the model's key in the manifest). ManifestDisagreementError when any of them differs."""
        s = entry.get("structure")
        if not isinstance(s, Mapping):
            raise ManifestDisagreementError(f"manifest entry {name or ''}: no 'structure' recorded")
        try:
            spec = cls.of(int(s["wings"]), int(s["panels_per_wing"]), str(s["friction_law"]),
                          bool(s["fixed_base"]), int(s["flex_joints"]), bool(s["root_fitting"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ManifestDisagreementError(f"manifest entry {name or ''}: structure {dict(s)!r} is not a "
                                            f"model ({exc})") from None
        recorded = spec.to_entry()
        differs = sorted(k for k in recorded if s.get(k) != recorded[k])
        if name is not None and name != spec.model_name:
            differs.append(f"name {name!r} (the structure's is {spec.model_name!r})")
        if "state" in entry and [e.get("name") for e in entry["state"]] != spec.layout.names():
            differs.append("state")
        if "state_blocks" in entry:
            blocks = {b.name: [b.start, b.stop] for b in spec.layout.blocks()}
            if {k: [v.get("start"), v.get("stop")] for k, v in entry["state_blocks"].items()} != blocks:
                differs.append("state_blocks")
        if differs:
            raise ManifestDisagreementError(f"manifest entry {name or spec.model_name}: its structure "
                                            f"disagrees with its {', '.join(differs)}")
        return spec

    def to_entry(self) -> dict[str, Any]:
        """What a manifest entry records as ``structure`` (:meth:`from_entry` reads it back)."""
        s = self.structure
        return {"name": self.model_name, "friction_law": self.friction_law, "wings": s.wings,
                "panels_per_wing": s.panels, "hinges": s.n_hinges, "fixed_base": s.fixed_base,
                "flex_joints": s.flex_joints, "root_fitting": s.root_fitting,
                "root_hinges": list(s.root_hinges),
                "wing_hinges": [[r.start, r.stop] for r in map(s.hinges, range(s.wings))],
                "hinge_names": list(s.hinge_names), "numbering": NUMBERING}

    # -- what follows from it --------------------------------------------------------------------
    @property
    def model_name(self) -> str:
        """Name of the generated model (folder and C prefix): ``array<panels>_<friction law>``,
        ``array<panels>x2_...`` for two wings, ``_flex<M>`` for flexible panels (``_root`` with a
        root fitting), ``_fixed`` for a clamped bus."""
        s = self.structure
        wings = f"x{s.wings}" if s.wings > 1 else ""
        flex = f"_flex{s.flex_joints}" if s.flex_joints else ""
        root = "_root" if s.root_fitting else ""
        return f"array{s.panels}{wings}_{self.friction_law}{flex}{root}" + ("_fixed" if s.fixed_base else "")

    @property
    def law(self) -> FrictionLaw:
        return friction_law(self.friction_law)

    @property
    def wings(self) -> int:
        return self.structure.wings

    @property
    def panels(self) -> int:
        """Panels per wing."""
        return self.structure.panels

    @property
    def fixed_base(self) -> bool:
        return self.structure.fixed_base

    @property
    def flex_joints(self) -> int:
        return self.structure.flex_joints

    @property
    def root_fitting(self) -> bool:
        return self.structure.root_fitting

    @property
    def n_hinges(self) -> int:
        return self.structure.n_hinges

    @property
    def n_flex(self) -> int:
        return self.structure.n_flex

    @property
    def n_z(self) -> int:
        """Bristle states (one per hinge for a law with bristles)."""
        return self.law.bristle_states(self.n_hinges)

    @cached_property
    def layout(self) -> StateLayout:
        return StateLayout(self)


@dataclass(frozen=True)
class StateBlock:
    """One named block of the state vector: x[start:stop], each entry in ``unit``."""

    name: str
    start: int
    stop: int
    unit: str
    doc: str
    #: the magnitude the block's entries take in a deployment (the FMU's nominal values, which an
    #: importer scales its absolute tolerances by)
    nominal: float = 1.0

    @property
    def size(self) -> int:
        return self.stop - self.start


#: (name, unit, doc, nominal) of each block, in x's order; the nominals are the reference
#: deployment's magnitudes rounded to a power of ten (the bus drifts by centimetres at centimetres
#: per second and turns at milliradians per second, hinges turn by radians at radians per second,
#: a bristle deflects by a tenth of a millimetre)
BLOCKS: tuple[tuple[str, str, str, float], ...] = (
    ("r", "m", "bus CoM position, N axes", 0.1),
    ("quat", "1", "bus attitude quaternion (w, x, y, z), bus to N", 1.0),
    ("theta", "rad", "hinge angles", 1.0),
    ("flex", "rad", "flexible panel joints' rotations (bend, twist)", 0.01),
    ("v", "m/s", "bus CoM velocity, bus axes", 0.01),
    ("omega", "rad/s", "bus angular velocity, bus axes", 0.01),
    ("theta_dot", "rad/s", "hinge rates", 1.0),
    ("flex_rate", "rad/s", "their rates", 0.1),
    ("z", "", "", 1.0),  # the friction law's internal states: its registry entry says what they are
)


@dataclass(frozen=True)
class StateLayout:
    """Index ranges of x for one model (a clamped bus: the bus blocks are empty; rigid panels: no
    flex blocks)."""

    spec: ModelSpec

    @property
    def n_hinges(self) -> int:
        return self.spec.n_hinges

    @property
    def n_z(self) -> int:
        return self.spec.n_z

    @property
    def fixed_base(self) -> bool:
        return self.spec.fixed_base

    @property
    def wings(self) -> int:
        return self.spec.wings

    @property
    def n_flex(self) -> int:
        return self.spec.n_flex

    def flex_coordinates(self) -> list[tuple[str, int, int]]:
        """("bend" or "twist", hinge k of the panel, joint j) of each flexible rotation, in state order."""
        return [(kind, k, j) for k in self.spec.structure.panel_hinges
                for j in range(self.spec.flex_joints) for kind in ("bend", "twist")]

    @cached_property
    def _blocks(self) -> tuple[StateBlock, ...]:
        bus = 0 if self.fixed_base else 1
        sizes = {"r": 3 * bus, "quat": 4 * bus, "theta": self.n_hinges, "flex": self.n_flex,
                 "v": 3 * bus, "omega": 3 * bus, "theta_dot": self.n_hinges, "flex_rate": self.n_flex,
                 "z": self.n_z}
        out, start = [], 0
        for name, unit, doc, nominal in BLOCKS:
            if name in ("flex", "flex_rate") and not self.n_flex:
                continue  # rigid models have no such blocks
            if name == "z":
                unit, doc, nominal = self.spec.law.internal_state
            out.append(StateBlock(name, start, start + sizes[name], unit, doc, nominal))
            start += sizes[name]
        return tuple(out)

    def blocks(self) -> tuple[StateBlock, ...]:
        return self._blocks

    def wing_blocks(self) -> dict[str, dict[str, StateBlock]]:
        """Each wing's part of the per-hinge blocks (theta, theta_dot and, where there is one
        bristle state per hinge, z), keyed ``wing1``, ``wing2``, ...: hinges are numbered wing by
        wing, so wing w's part of a block is its w-th run of n_hinges / wings entries."""
        per_wing = self.spec.structure.hinges_per_wing
        per_hinge = [b for b in self.blocks()
                     if b.size == self.n_hinges and b.name in ("theta", "theta_dot", "z")]

        def part(b: StateBlock, w: int) -> StateBlock:
            start = b.start + w * per_wing
            return StateBlock(b.name, start, start + per_wing, b.unit, f"{b.doc} of wing {w + 1}", b.nominal)

        return {f"wing{w + 1}": {b.name: part(b, w) for b in per_hinge} for w in range(self.wings)}

    def block(self, name: str) -> StateBlock:
        for b in self.blocks():
            if b.name == name:
                return b
        raise KeyError(f"state block {name!r}: allowed {', '.join(b.name for b in self.blocks())}")

    def slice(self, name: str) -> slice:
        b = self.block(name)
        return slice(b.start, b.stop)

    @property
    def n_q(self) -> int:
        return self.block("v").start

    @property
    def n_u(self) -> int:
        return self.block("z").start - self.n_q

    @property
    def n_x(self) -> int:
        return self.blocks()[-1].stop

    def names(self) -> list[str]:
        out = []
        for b in self.blocks():
            if b.name == "quat":
                out += [f"quat_{c}" for c in "wxyz"[:b.size]]
            elif b.name in ("flex", "flex_rate"):
                rate = "_rate" if b.name == "flex_rate" else ""
                out += [f"flex_{kind}{rate}[{k},{j}]" for kind, k, j in self.flex_coordinates()]
            else:
                out += [f"{b.name}[{i}]" for i in range(b.size)]
        return out

    def units(self) -> list[str]:
        return [b.unit for b in self.blocks() for _ in range(b.size)]

    def nominals(self) -> list[float]:
        return [b.nominal for b in self.blocks() for _ in range(b.size)]
