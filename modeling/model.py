"""The :class:`SymbolicModel`: everything codegen needs, derived for one model structure.

The model is a :class:`~solardeploy.modeling.model_spec.ModelSpec`; every number is a parameter
symbol (:mod:`modeling.parameters`). Derivations are cached in memory by model, never by numeric
values; a parameter change needs no derivation at all (numbers enter the generated code as p).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from solardeploy.modeling import loads
from solardeploy.modeling.friction_laws import FrictionLaw
from solardeploy.modeling.intermediates import Definitions
from solardeploy.modeling.kane import KaneEquations, chain_kinematics, kane_equations
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.modeling.motorization import drive_spring_torque
from solardeploy.modeling.parameters import ParameterSet
from solardeploy.modeling.quantities import flex_torques, quantities
from solardeploy.modeling.states import StateSymbols, quaternion_matrix, quaternion_rate, state_symbols
from solardeploy.modeling.topology import Topology, build_topology

Progress = Callable[[str, float], None]


@dataclass(frozen=True)
class SymbolicModel:
    """Exact equations of one model (``spec``), in terms of:
    states (:class:`StateSymbols`), parameters ``params`` and the named ``definitions``.

    Rigid-body part (Kane's equations, present when ``has_kane``): ``mass_matrix`` u_dot =
    ``forcing`` (forcing contains the control torque symbols ``states.tau_c`` and the friction
    torque symbols ``states.tau_f``). Wrench map: W = ``wrench_a`` u_dot + ``wrench_b``;
    W_k = rows 6k..6k+5 = [F; M] at H_k, child axes (N, N m). The generated functions do not need
    them (codegen's recursions work from the topology), so ``generate`` derives without them; they
    are the reference the tests and ``validate`` hold the recursions to. Friction law, separate
    so that codegen closes the loop:
    ``friction_torque`` (T_f, N m) and ``bristle_rate`` (z_dot, m/s; LuGre only) as functions
    of ``wrench_symbols`` (6 x n_hinges), theta_dot, z and params (p).
    """

    spec: ModelSpec  #: the model derived
    params: ParameterSet
    states: StateSymbols
    definitions: tuple[tuple[sp.Symbol, sp.Expr], ...]
    mass_matrix: sp.Matrix
    forcing: sp.Matrix
    hinge_torque: sp.Matrix  #: applied hinge torques without friction (drive + cable + latch + stowed stop)
    drive_torque: sp.Matrix  #: the drive springs' part of it, eq. (1) with the residual torque (N m)
    wrench_a: sp.Matrix
    wrench_b: sp.Matrix
    wrench_symbols: sp.Matrix
    friction_torque: sp.Matrix
    bristle_rate: sp.Matrix
    position_rate: sp.Matrix  #: r_dot = R(quat) v, N axes
    quaternion_rate: sp.Matrix
    kinetic_energy: sp.Expr
    potential_energy: sp.Expr
    linear_momentum: sp.Matrix
    angular_momentum: sp.Matrix
    com_positions: sp.Matrix  #: 3 x (n_hinges + 1), N axes
    hinge_positions: sp.Matrix  #: 3 x n_hinges, N axes
    rotations: tuple[sp.Matrix, ...]  #: R_N_body per body
    has_kane: bool = True  #: whether mass_matrix, forcing, wrench_a, wrench_b were derived
    #: the flexible rotations' spring + damper torques, -k q - c q_dot (N m; empty for rigid panels)
    flex_torque: sp.Matrix = field(default_factory=lambda: sp.zeros(0, 1))
    #: W, sum c q_dot^2: the power the flexible joints' dampers dissipate (0 for rigid panels)
    structural_damping_power: sp.Expr = field(default_factory=lambda: sp.Integer(0))
    #: J, the rig's potential (gravity and the supports' weight, modeling/rig.py; 0 without a rig),
    #: apart from ``potential_energy`` (whose gradient the latch torque's output subtracts)
    rig_potential: sp.Expr = field(default_factory=lambda: sp.Integer(0))
    #: W, the supports' friction power (<= 0; 0 without a rig)
    rig_power: sp.Expr = field(default_factory=lambda: sp.Integer(0))

    @property
    def n_u(self) -> int:
        return self.states.n_u

    # the model value's parts, read from ``spec`` (never stored twice)
    @property
    def n_hinges(self) -> int:
        return self.spec.n_hinges

    @property
    def friction_law(self) -> str:
        return self.spec.friction_law

    @property
    def fixed_base(self) -> bool:
        """The bus clamped to N (ground test): q = theta, u = theta_dot."""
        return self.spec.fixed_base

    @property
    def wings(self) -> int:
        return self.spec.wings

    @property
    def flex_joints(self) -> int:
        return self.spec.flex_joints

    @property
    def n_z(self) -> int:
        return self.spec.n_z

    def required_definitions(self, exprs: Sequence[sp.Expr]) -> list[tuple[sp.Symbol, sp.Expr]]:
        defs = Definitions()
        defs.items = list(self.definitions)
        return defs.required(list(exprs))

    def lambdify(self, inputs: Sequence[sp.Symbol], outputs: Sequence[sp.Expr]
                 ) -> Callable[..., np.ndarray]:
        """A numeric function of ``inputs`` (scalars) returning the flat ``outputs`` as a
        float array, evaluating the needed named definitions in order (math module)."""
        outputs = [sp.sympify(o) for o in outputs]
        needed = self.required_definitions(outputs)
        fn = sp.lambdify(list(inputs), outputs, modules="math",
                         cse=lambda exprs: (needed, exprs))
        return lambda *args: np.array(fn(*args), dtype=float)


# ----------------------------------------------------------------------------- derivation
def _friction_law(law: FrictionLaw, params: ParameterSet, s: StateSymbols, topo_axes: list[sp.Matrix],
                  wrench: sp.Matrix) -> tuple[sp.Matrix, sp.Matrix]:
    torques, rates = [], []
    for k in range(s.n_hinges):
        torque, z_rate = getattr(loads, law.torque)(k, s.theta_dot[k], wrench[:, k], topo_axes[k],
                                    s.z[k] if law.has_bristles else None, params)
        if law.has_bristles:
            rates.append(z_rate)
        torques.append(torque)
    return sp.Matrix(torques), sp.Matrix(rates) if rates else sp.zeros(0, 1)


def derive(spec: ModelSpec, progress: Progress | None = None, with_wrenches: bool = True,
           with_kane: bool = True) -> SymbolicModel:
    """Derive model ``spec`` from scratch (a clamped bus: docs/model.md, ground-test configuration).

    ``with_wrenches=False`` skips the hinge-wrench pass (benchmarks only: such a model cannot
    close the friction loop). ``with_kane=False`` skips Kane's equations altogether (mass matrix,
    forcing, wrench map: empty matrices, ``has_kane`` False), the O(n^2) part of the derivation
    that the generated functions do not use.
    """
    n_hinges = spec.n_hinges
    law = spec.law
    report = progress or (lambda stage, seconds: None)
    t0 = time.perf_counter()
    params = ParameterSet(spec)
    topo = build_topology(params)
    s = state_symbols(spec)
    defs = Definitions()
    kin = chain_kinematics(topo, s, defs)
    report("kinematics", time.perf_counter() - t0)

    t0 = time.perf_counter()
    eqs = (kane_equations(topo, kin, defs, with_wrenches) if with_kane else
           KaneEquations(sp.zeros(0, s.n_u), sp.zeros(0, 1), sp.zeros(0, s.n_u), sp.zeros(0, 1)))
    hinge_torque = []
    ccl = loads.all_ccl_torques(list(s.theta), params)
    drive = [drive_spring_torque(s.theta[k], hinge.deployed, params[f"springs.k_drive[{k}]"],
                                       params[f"springs.residual_torque[{k}]"])
             for k, hinge in enumerate(topo.hinges)]
    for k, hinge in enumerate(topo.hinges):
        hinge_torque.append(
            drive[k] + ccl[k] + loads.latch_torque(s.theta[k], s.theta_dot[k], hinge.deployed, params, k)
            + loads.stowed_stop_torque(s.theta[k], s.theta_dot[k], hinge.stowed, params))
    generalized = sp.zeros(s.n_u, 1)
    for i in range(s.n_bus // 2):  # the control torque acts on a free bus only
        generalized[3 + i] = s.tau_c[i]
    for k in range(n_hinges):
        generalized[s.n_bus + k] = hinge_torque[k] + s.tau_f[k]
    flex = flex_torques(topo, s)
    for i in range(s.n_flex):
        generalized[s.n_bus + n_hinges + i] = flex[i]
    forcing = eqs.inertial_forcing + generalized if with_kane else sp.zeros(0, 1)
    if with_kane and eqs.rig_forcing is not None:
        forcing += eqs.rig_forcing
    report("kane equations and wrenches", time.perf_counter() - t0)

    t0 = time.perf_counter()
    wrench_symbols = sp.Matrix(6, n_hinges, lambda i, k: sp.Symbol(f"W{k}_{i}", real=True))
    friction, rates = _friction_law(law, params, s, [h.axis for h in topo.hinges],
                                    wrench_symbols)
    q = quantities(topo, kin, params, s)
    report("friction law, energy, momentum, poses", time.perf_counter() - t0)
    return SymbolicModel(
        spec=spec, params=params, states=s,
        definitions=tuple(defs.items), mass_matrix=eqs.mass_matrix, forcing=forcing,
        hinge_torque=sp.Matrix(hinge_torque), drive_torque=sp.Matrix(drive),
        wrench_a=eqs.wrench_a, wrench_b=eqs.wrench_b,
        wrench_symbols=wrench_symbols, friction_torque=friction, bristle_rate=rates,
        position_rate=sp.zeros(0, 1) if spec.fixed_base else quaternion_matrix(s.quat) * sp.Matrix(s.v),
        quaternion_rate=sp.zeros(0, 1) if spec.fixed_base else quaternion_rate(s.quat, s.omega),
        kinetic_energy=q.kinetic, potential_energy=q.potential,
        linear_momentum=q.linear_momentum, angular_momentum=q.angular_momentum,
        com_positions=q.com_positions, hinge_positions=q.hinge_positions,
        rotations=tuple(q.rotations), has_kane=with_kane, flex_torque=flex,
        structural_damping_power=damping_power(topo, s), rig_potential=q.rig_potential,
        rig_power=q.rig_power,
    )


def damping_power(topo: Topology, s: StateSymbols) -> sp.Expr:
    """sum c q_dot^2 over the flexible rotations (W)."""
    out = sp.Integer(0)
    for f in topo.flex:
        for coordinate, c in ((f.bend, f.c_bend), (f.twist, f.c_twist)):
            out += c * s.flex_rate[coordinate - s.n_hinges] ** 2
    return out


# ----------------------------------------------------------------------------- caching
_MEMORY: dict[tuple[ModelSpec, bool], SymbolicModel] = {}


def derive_cached(spec: ModelSpec, progress: Progress | None = None, with_kane: bool = True) -> SymbolicModel:
    """:func:`derive`, once per process and model (the cache key is the model value and whether
    Kane's equations are derived).

    Derivations are not cached on disk: a SymbolicModel holds SymPy objects, whose only complete
    serialisations (pickle, srepr) execute code when read, and whoever can write a cache folder
    must not be able to run code as the user. The runtime never needs a derivation (it reads the
    generated tree, which is verified by hash), so only ``generate`` pays for one.
    """
    key = (spec, with_kane)
    if key not in _MEMORY:
        _MEMORY[key] = derive(spec, progress, with_kane=with_kane)
    return _MEMORY[key]
