"""The machine-readable description of a generated model (``generated/manifest.json`` entries)."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import Any

import casadi as ca

from solardeploy import __version__ as _package_version
from solardeploy.codegen.library_files import function_source
from solardeploy.modeling.config import Config
from solardeploy.modeling.model import SymbolicModel
from solardeploy.modeling.model_spec import StateBlock, StateLayout
from solardeploy.modeling.name_tables import CONTROL_MODES
from solardeploy.modeling.physical_checks import physical_checks

#: (doc, {io name: (unit, doc)}) per exported function
FUNCTION_DOCS: dict[str, tuple[str, dict[str, tuple[str, str]]]] = {
    "mass_matrix": ("mass matrix M(theta) of T = 0.5 u^T M u", {
        "theta": ("rad", "hinge angles"),
        "joint_angles": ("rad", "the joint coordinates [theta; flex]: hinge angles, then the flexible panels' "
                                "rotations in state order"),
        "M": ("SI (kg, kg*m, kg*m^2)", "symmetric positive definite mass matrix, u order"),
    }),
    "forward_dynamics": (
        "state derivative by the O(n) articulated-body recursion, the hinge friction loop closed "
        "by Newton steps in the code", {
            "x": ("SI, see state layout", "state [q; u; z]"),
            "tau_c": ("N*m", "control torque on the bus, bus axes"),
            "x_dot": ("SI per second", "time derivative of x"),
            "wrench": ("N (rows 0-2), N*m (rows 3-5)",
                       "column k: [F; M] parent on child at hinge k, child axes"),
            "tau_friction": ("N*m", "friction torque on each child about its hinge axis"),
            "friction_residual": ("1", "relative residual of the friction loop (convergence check)"),
            "tau_latch": ("N*m", "latch (STEP*BISTOP) torque on each child about its hinge axis"),
            "damping_power": ("W", "flexible panels: the power the flexible joints' dampers dissipate, "
                                   "sum c q_dot^2"),
            "rig_power": ("W", "a clamped bus on its rig: the offload supports' friction power (<= 0)"),
        }),
    "implicit_dynamics": ("residual that is zero when x_dot is the motion (friction loop included)", {
        "x": ("SI, see state layout", "state"),
        "x_dot": ("SI per second", "candidate time derivative of x"),
        "tau_c": ("N*m", "control torque on the bus, bus axes"),
        "residual": ("mixed", "kinematic rows, M u_dot - f(T_f(W(u_dot))), bristle rows"),
    }),
    "implicit_dynamics_jvp": ("directional derivative of implicit_dynamics (O(n) per call)", {
        "x": ("SI, see state layout", "state"),
        "x_dot": ("SI per second", "candidate time derivative of x"),
        "tau_c": ("N*m", "control torque on the bus, bus axes"),
        "dx": ("SI, see state layout", "direction in x"),
        "dx_dot": ("SI per second", "direction in x_dot"),
        "d_residual": ("mixed", "(d residual/d x) dx + (d residual/d x_dot) dx_dot"),
    }),
    "energy": ("kinetic and potential energy (drive springs + cable loops)", {
        "x": ("SI, see state layout", "state"),
        "kinetic": ("J", "kinetic energy T"),
        "potential": ("J", "potential energy V"),
    }),
    "momentum": ("system linear momentum and angular momentum about the system CoM, N axes", {
        "x": ("SI, see state layout", "state"),
        "linear": ("kg*m/s", "linear momentum"),
        "angular": ("kg*m^2/s", "angular momentum about the system CoM"),
    }),
    "hinge_torques": ("the applied hinge torques apart, each on the child about its hinge axis", {
        "x": ("SI, see state layout", "state"),
        "drive": ("N*m", "drive spring torque k_drive (deployed - theta) + residual_torque"),
        "cable_loop": ("N*m", "closed-cable-loop torque -dV_ccl/dtheta"),
        "latch": ("N*m", "latch (STEP*BISTOP) torque"),
    }),
    "hinge_loads": ("|F_r|, |F_a|, |M_b| of each hinge wrench (the load split of modeling/loads.py)", {
        "wrench": ("N (rows 0-2), N*m (rows 3-5)", "column k: [F; M] parent on child at hinge k, child axes"),
        "radial": ("N", "|F_r|, the force normal to the hinge axis"),
        "axial": ("N", "|F_a|, the force along the hinge axis"),
        "bending": ("N*m", "|M_b|, the moment normal to the hinge axis"),
    }),
    "panel_loads": ("flexible panels: section moments and tip motion of each panel (docs/model.md)", {
        "x": ("SI, see state layout", "state [q; u; z]"),
        "wrench": ("N (rows 0-2), N*m (rows 3-5)", "column k: [F; M] parent on child at hinge k, child axes"),
        "bending_moment": ("N*m", "per panel, its root (section 0) then each flexible joint: the out-of-plane "
                                  "bending moment (about the axis parallel to a_k) the inboard part exerts on "
                                  "the outboard one"),
        "torsion_moment": ("N*m", "the same sections: the torsion moment about the span axis"),
        "tip_deflection": ("m", "per panel: its tip's out-of-plane displacement from the straight panel along "
                                "a_k x span (a positive bending rotation's way), in the root piece's axes"),
        "tip_twist": ("rad", "per panel: its tip piece's rotation about the span relative to its root piece"),
    }),
    "controller": ("fuzzy adaptive PD attitude law (docs/model.md), saturated", {
        "e": ("rad", "attitude error rotation vector, bus axes"),
        "e_dot": ("rad/s", "attitude error rate (omega), bus axes"),
        "tau_c": ("N*m", "control torque on the bus, bus axes"),
    }),
    "controller_smooth": ("smooth variant of the fuzzy adaptive PD for gradient-based tuning", {
        "e": ("rad", "attitude error rotation vector, bus axes"),
        "e_dot": ("rad/s", "attitude error rate (omega), bus axes"),
        "tau_c": ("N*m", "control torque on the bus, bus axes"),
    }),
    "pd_controller": ("plain PD attitude law with the base gains, saturated", {
        "e": ("rad", "attitude error rotation vector, bus axes"),
        "e_dot": ("rad/s", "attitude error rate (omega), bus axes"),
        "tau_c": ("N*m", "control torque on the bus, bus axes"),
    }),
    "attitude_error": ("rotation vector of the bus relative to a reference attitude", {
        "quat": ("1", "bus attitude (w, x, y, z), bus to N"),
        "quat_ref": ("1", "reference attitude (w, x, y, z), bus to N"),
        "e": ("rad", "rotation vector, bus axes"),
    }),
}
_P_DOC = ("SI, see parameters", "parameter vector p (manifest order)")


def solardeploy_version() -> str:
    """The generator's version, as recorded in every generated tree."""
    return _package_version


def _state_entries(layout: StateLayout) -> list[dict[str, Any]]:
    return [{"name": n, "unit": u, "nominal": v}
            for n, u, v in zip(layout.names(), layout.units(), layout.nominals(), strict=True)]


def _block_entry(b: StateBlock) -> dict[str, Any]:
    return {"start": b.start, "stop": b.stop, "unit": b.unit, "doc": b.doc, "nominal": b.nominal}


def _state_blocks(layout: StateLayout) -> dict[str, dict[str, Any]]:
    return {b.name: _block_entry(b) for b in layout.blocks()}


def _wing_blocks(layout: StateLayout) -> dict[str, dict[str, dict[str, Any]]]:
    """Each wing's part of the per-hinge state blocks (two or more wings only)."""
    return {wing: {name: _block_entry(b) for name, b in blocks.items()}
            for wing, blocks in layout.wing_blocks().items()}


def _io(function: ca.Function, index: int, is_input: bool, docs: Mapping[str, tuple[str, str]]
        ) -> dict[str, Any]:
    name = function.name_in(index) if is_input else function.name_out(index)
    shape = function.size_in(index) if is_input else function.size_out(index)
    unit, doc = _P_DOC if name == "p" else docs[name]
    return {"name": name, "shape": [int(shape[0]), int(shape[1])], "unit": unit, "doc": doc}


def model_entry(name: str, model: SymbolicModel, config: Config,
                functions: Mapping[str, ca.Function]) -> dict[str, Any]:
    """The manifest entry of one model; paths are relative to ``generated/``."""
    entries = []
    for fname, function in functions.items():
        doc, io_docs = FUNCTION_DOCS[fname]
        entries.append({
            "name": fname, "doc": doc, "file": f"{name}/{fname}.casadi", "c_symbol": f"{name}_{fname}",
            "c_source": f"{name}/{function_source(name, fname)}",
            "inputs": [_io(function, i, True, io_docs) for i in range(function.n_in())],
            "outputs": [_io(function, i, False, io_docs) for i in range(function.n_out())],
        })
    values = model.params.values(config)
    layout = model.spec.layout
    parameter_names = list(model.params.names)
    structure = {"name": name, "state": layout.names(), "parameters": parameter_names,
                 "functions": [(e["name"], [i["shape"] for i in e["inputs"]],
                                [o["shape"] for o in e["outputs"]]) for e in entries]}
    identity = {
        "generator": f"solardeploy {solardeploy_version()}",
        "casadi_version": ca.__version__,
        "structure_hash": hashlib.sha256(json.dumps(structure, sort_keys=True).encode()).hexdigest()[:16],
        "parameter_order_hash": hashlib.sha256("\n".join(parameter_names).encode()).hexdigest()[:16],
    }
    return {
        "identity": identity,
        "structure": model.spec.to_entry(),  # the model, recorded once
        "c_header": f"{name}/{name}.h",
        "state": _state_entries(layout),
        "state_blocks": _state_blocks(layout),
        **({"wing_blocks": _wing_blocks(layout)} if model.wings > 1 else {}),
        "control_modes": {m.name: {"number": m.number, "function": m.function, "doc": m.doc}
                          for m in CONTROL_MODES if m.function is None or not model.fixed_base},
        "parameters": [{"name": e.name, "default": float(v), "unit": e.unit}
                       for e, v in zip(model.params.entries, values, strict=True)],
        "physical_checks": physical_checks(parameter_names),
        "functions": entries,
    }
