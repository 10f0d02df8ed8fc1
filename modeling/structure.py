"""The array as built: wings, panels per wing, the hinges numbered from 0 wing by wing, each
hinge's wing and the bodies it joins. One value, built once from the configuration
(``Config.structure``) or read with its friction law from a model's manifest entry
(modeling/model_spec.py); the state layout, the figures, the FMU's variable names, the report
and the console take their hinge names and ranges from it.

Hinge k is numbered from 0, as its columns and variables are (``theta[k]``, ``radial_load[k]``):
in each wing, its hinge 0 joins the bus and the yoke, its hinge 1 the yoke and panel 1, its
hinge j >= 2 panel j-1 and panel j (panels numbered from 1, root to tip). Wing w's hinges are
``w * (panels + 1)`` to ``(w + 1) * (panels + 1) - 1``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

NUMBERING = ("hinges are numbered from 0 as in theta[k]: hinge 0 joins the bus and the yoke, "
             "hinge 1 the yoke and panel 1, hinge k the panels k-1 and k")


@dataclass(frozen=True)
class Structure:
    """``wings`` wings of ``panels`` panels each on a bus, free-floating or clamped
    (``fixed_base``)."""

    wings: int = 1
    panels: int = 3  #: per wing
    fixed_base: bool = False
    flex_joints: int = 0  #: M flexible joints per panel ([panel.flex] joints; 0: rigid panels)
    #: flexible panels with a rigid root fitting ([panel.flex] root_length or root_mass > 0)
    root_fitting: bool = False

    def __post_init__(self) -> None:
        if self.wings < 1 or self.panels < 1:
            raise ValueError(f"Structure(wings = {self.wings}, panels = {self.panels}): both must be >= 1")
        if self.flex_joints < 0:
            raise ValueError(f"Structure(flex_joints = {self.flex_joints}): must be >= 0")
        if self.root_fitting and not self.flex_joints:
            raise ValueError("Structure(root_fitting = True): a root fitting needs flexible panels")

    # -- built from ------------------------------------------------------------------------------
    @classmethod
    def from_hinges(cls, n_hinges: int, wings: int = 1, fixed_base: bool = False) -> Structure:
        """The structure of ``n_hinges`` hinges over ``wings`` wings (ValueError when they do not divide)."""
        if wings < 1 or n_hinges % wings or n_hinges // wings < 2:
            raise ValueError(f"n_hinges = {n_hinges}: must be wings = {wings} times (panels + 1), panels >= 1")
        return cls(wings, n_hinges // wings - 1, fixed_base)

    @classmethod
    def from_summary(cls, summary: Any) -> Structure:
        """The structure of a run's summary (modeling/results.py RunSummary, or its summary.json
        object): its ``hinges``, ``wings``, ``bus_fixed`` and ``flex_joints``."""
        if isinstance(summary, Mapping):
            base = cls.from_hinges(int(summary["hinges"]), int(summary.get("wings", 1)),
                                   bool(summary.get("bus_fixed", False)))
            joints = int(summary.get("flex_joints") or 0)
        else:
            base = cls.from_hinges(int(summary.hinges), int(summary.wings or 1), bool(summary.bus_fixed))
            joints = int(summary.flex_joints or 0)
        return cls(base.wings, base.panels, base.fixed_base, joints)

    # -- counts and ranges -----------------------------------------------------------------------
    @property
    def hinges_per_wing(self) -> int:
        """panels + 1: the bus-yoke hinge and one per panel."""
        return self.panels + 1

    @property
    def n_hinges(self) -> int:
        return self.wings * self.hinges_per_wing

    @property
    def n_panels(self) -> int:
        """Panels of every wing."""
        return self.wings * self.panels

    @property
    def n_flex(self) -> int:
        """Flexible rotations of every panel (a bend and a twist per flexible joint)."""
        return 2 * self.flex_joints * self.n_panels

    @property
    def panel_hinges(self) -> tuple[int, ...]:
        """The hinges that carry a panel (hinge k >= 1 of its wing carries panel k)."""
        return tuple(k for k in range(self.n_hinges) if self.in_wing(k) >= 1)

    def panel_section_names(self, series: str) -> list[str]:
        """``series[k,s]`` for each panel (the hinge k that carries it) and section s = 0 (its root)
        .. M (its flexible joints from the hinge outward), in the core's order."""
        return [f"{series}[{k},{s}]" for k in self.panel_hinges for s in range(self.flex_joints + 1)]

    def hinges(self, wing: int) -> range:
        """The hinge numbers of ``wing`` (0-based)."""
        if not 0 <= wing < self.wings:
            raise ValueError(f"wing {wing}: allowed 0 to {self.wings - 1}")
        return range(wing * self.hinges_per_wing, (wing + 1) * self.hinges_per_wing)

    @property
    def root_hinges(self) -> tuple[int, ...]:
        """Each wing's bus-yoke hinge."""
        return tuple(w * self.hinges_per_wing for w in range(self.wings))

    def wing_of(self, k: int) -> int:
        self._check(k)
        return k // self.hinges_per_wing

    def in_wing(self, k: int) -> int:
        """Hinge k's number within its wing."""
        self._check(k)
        return k % self.hinges_per_wing

    def _check(self, k: int) -> None:
        if not 0 <= k < self.n_hinges:
            raise ValueError(f"hinge index {k}: allowed 0 to {self.n_hinges - 1}")

    # -- names -----------------------------------------------------------------------------------
    def joined_bodies(self, k: int) -> str:
        """'bus-yoke', 'yoke-panel 1', 'panel 1-panel 2', ...; with two wings 'wing 2 bus-yoke', ..."""
        j = self.in_wing(k)
        prefix = f"wing {self.wing_of(k) + 1} " if self.wings > 1 else ""
        if j == 0:
            return prefix + "bus-yoke"
        if j == 1:
            return prefix + "yoke-panel 1"
        return prefix + f"panel {j - 1}-panel {j}"

    def panel_label(self, k: int) -> str:
        """'panel 2' (two wings: 'wing 2 panel 2'): the panel hinge k (>= 1 in its wing) carries."""
        j = self.in_wing(k)
        if j == 0:
            raise ValueError(f"hinge {k} carries the yoke, not a panel")
        return (f"wing {self.wing_of(k) + 1} " if self.wings > 1 else "") + f"panel {j}"

    def label(self, k: int) -> str:
        """'hinge 0 (bus-yoke)': the index of its columns and the bodies it joins."""
        return f"hinge {k} ({self.joined_bodies(k)})"

    @property
    def hinge_names(self) -> tuple[str, ...]:
        return tuple(self.label(k) for k in range(self.n_hinges))

    def hinge_list(self, indices: Sequence[int]) -> str:
        """'hinge 2 (yoke-panel 1)' or 'hinges 0 (bus-yoke), 2 (panel 1-panel 2)'."""
        if len(indices) == 1:
            return self.label(indices[0])
        return "hinges " + ", ".join(f"{k} ({self.joined_bodies(k)})" for k in indices)

    @property
    def description(self) -> str:
        """'a 3-panel solar array' or 'two 3-panel solar array wings'."""
        if self.wings == 1:
            return f"a {self.panels}-panel solar array"
        count = {2: "two"}.get(self.wings, str(self.wings))
        return f"{count} {self.panels}-panel solar array wings"

    # -- states ----------------------------------------------------------------------------------
    def start_state(self, blocks: Mapping[str, tuple[int, int]], angles: Sequence[float]) -> list[float]:
        """The state at rest with hinges at ``angles`` (rad), the bus at the origin with identity
        attitude (no bus states when clamped): ``blocks`` maps a state block's name to its
        (start, stop), as the manifest's ``state_blocks`` and codegen's StateLayout give them."""
        if len(angles) != self.n_hinges:
            raise ValueError(f"angles: {len(angles)} given for {self.n_hinges} hinges")
        n_x = max(stop for _, stop in blocks.values())
        x = [0.0] * n_x
        quat = blocks.get("quat")
        if quat is not None and quat[1] > quat[0]:
            x[quat[0]] = 1.0  # w: identity attitude
        start, stop = blocks["theta"]
        x[start:stop] = [float(a) for a in angles]
        return x
