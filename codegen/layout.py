"""The state layout and the control modes of a generated model: defined here once, emitted to the
manifest (Python and JSON readers) and to ``<model>_parameters.h`` (C readers).

State x = [r(3); quat(4); theta(n); v(3); omega(3); theta_dot(n); z(n_z)], SI units:
r (m, bus CoM in N), quat (w, x, y, z; bus to N), theta (rad, hinge angles), v (m/s, bus CoM
velocity in bus axes), omega (rad/s, bus angular velocity in bus axes), theta_dot (rad/s) and z
(m, LuGre bristle deflections at the pin surface; none for memoryless laws). With a fixed bus
(ground test) the r, quat, v and omega blocks are empty: x = [theta; theta_dot; z]. With
flexible panels (M flexible joints per panel) a block ``flex`` of the flexible rotations (rad)
follows theta and a block ``flex_rate`` (rad/s) follows theta_dot: per panel (hinge k >= 1 of its
wing), per joint j = 0..M-1 from its hinge, the bending then the torsion rotation, named
``flex_bend[k,j]``, ``flex_twist[k,j]`` (rates ``flex_bend_rate[k,j]``, ...); rigid models have
no such blocks.
"""

from __future__ import annotations

from dataclasses import dataclass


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


@dataclass(frozen=True)
class StateLayout:
    """Index ranges of x for ``n_hinges`` hinges and ``n_z`` bristle states (``fixed_base``: the
    bus blocks are empty)."""

    n_hinges: int
    n_z: int
    fixed_base: bool = False
    flex_joints: int = 0  #: M flexible joints per panel
    wings: int = 1

    @property
    def n_flex(self) -> int:
        """Flexible rotations: 2 per flexible joint of every panel."""
        return 2 * self.flex_joints * (self.n_hinges - self.wings)

    def flex_coordinates(self) -> list[tuple[str, int, int]]:
        """("bend" or "twist", hinge k of the panel, joint j) of each flexible rotation, in state order."""
        per_wing = self.n_hinges // self.wings
        return [(kind, w * per_wing + p, j) for w in range(self.wings) for p in range(1, per_wing)
                for j in range(self.flex_joints) for kind in ("bend", "twist")]

    def blocks(self) -> tuple[StateBlock, ...]:
        n, out, start = self.n_hinges, [], 0
        bus = 0 if self.fixed_base else 1
        flex = (("flex", self.n_flex, "rad", "flexible panel joints' rotations (bend, twist)", 0.01),)
        flex_rate = (("flex_rate", self.n_flex, "rad/s", "their rates", 0.1),)
        if not self.n_flex:
            flex = flex_rate = ()
        # nominals: the reference deployment's magnitudes, rounded to a power of ten (the bus drifts by
        # centimetres at centimetres per second and turns at milliradians per second, hinges turn
        # by radians at radians per second; a bristle deflects by a tenth of a millimetre)
        for name, size, unit, doc, nominal in (
                ("r", 3 * bus, "m", "bus CoM position, N axes", 0.1),
                ("quat", 4 * bus, "1", "bus attitude quaternion (w, x, y, z), bus to N", 1.0),
                ("theta", n, "rad", "hinge angles", 1.0), *flex,
                ("v", 3 * bus, "m/s", "bus CoM velocity, bus axes", 0.01),
                ("omega", 3 * bus, "rad/s", "bus angular velocity, bus axes", 0.01),
                ("theta_dot", n, "rad/s", "hinge rates", 1.0), *flex_rate,
                ("z", self.n_z, "m", "LuGre bristle deflections at the pin surface", 1e-4)):
            out.append(StateBlock(name, start, start + size, unit, doc, nominal))
            start += size
        return tuple(out)

    def wing_blocks(self, wings: int) -> dict[str, dict[str, StateBlock]]:
        """Each wing's part of the per-hinge blocks (theta, theta_dot and, where there is one
        bristle state per hinge, z), keyed ``wing1``, ``wing2``, ...: hinges are numbered wing by
        wing, so wing w's part of a block is its w-th run of n_hinges / wings entries."""
        if wings < 1 or self.n_hinges % wings:
            raise ValueError(f"wings = {wings}: must divide the hinge count {self.n_hinges}")
        per_wing = self.n_hinges // wings
        per_hinge = [b for b in self.blocks()
                     if b.size == self.n_hinges and b.name in ("theta", "theta_dot", "z")]

        def part(b: StateBlock, w: int) -> StateBlock:
            start = b.start + w * per_wing
            return StateBlock(b.name, start, start + per_wing, b.unit, f"{b.doc} of wing {w + 1}", b.nominal)

        return {f"wing{w + 1}": {b.name: part(b, w) for b in per_hinge} for w in range(wings)}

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


@dataclass(frozen=True)
class ControlMode:
    """An attitude control mode: its number (as the C integrator takes it) and the exported
    function it evaluates (None: no control torque)."""

    name: str
    number: int
    function: str | None
    doc: str


#: every control mode, by name; a new controller is one new entry (and its exported function)
CONTROL_MODES: tuple[ControlMode, ...] = (
    ControlMode("none", 0, None, "no control torque"),
    ControlMode("pd", 1, "pd_controller", "plain PD with the base gains"),
    ControlMode("fuzzy", 2, "controller", "fuzzy adaptive PD (exact Mamdani law)"),
    ControlMode("fuzzy_smooth", 3, "controller_smooth", "smooth fuzzy adaptive PD (for tuning)"),
)
