"""Linearize into a folder: the locked array's linear model about rest (runtime/linear_model.py) as
``linear.npz``, ``linear.mat`` (MATLAB's ``ss(A, B, C, D)`` reads its A, B, C, D), ``modes.json``
and the configuration, recorded as every output folder is (runtime/run_folder.py)."""

from __future__ import annotations

import io
import json
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solardeploy.modeling.config import Config, flight_configuration
from solardeploy.modeling.friction_laws import friction_law
from solardeploy.modeling.name_tables import COMMAND_OUTPUTS
from solardeploy.runtime.linear_model import LinearModel, linearize_locked
from solardeploy.runtime.model_store import GeneratedModel, find_model, parameter_vector
from solardeploy.runtime.request_fields import check_fields
from solardeploy.runtime.rig_modes import NOTHING_TO_LINEARISE, free_hinge_list, rig_modes

OUTPUT_FILES = COMMAND_OUTPUTS["linearize"]


@dataclass(frozen=True)
class LinearizeRequest:
    """Linearize the configuration's array locked at ``at``: "deployed" (every hinge at its
    deployed angle) or "angles=[a0, a1, ...]" (rad, one per hinge)."""

    config: Config
    out: Path
    at: str = "deployed"
    #: a clamped bus (the rig): the hinges left free with their springs, "1,2" (numbered from 0; the
    #: others locked at ``at``); its modes are the rig's (runtime/rig_modes.py)
    free: str = ""
    command_line: Sequence[str] = ()
    model_provider: Callable[[Config], GeneratedModel] = find_model

    def __post_init__(self) -> None:
        check_fields(self)  # TypeError / ValueError naming the field, as the standard library's types


@dataclass(frozen=True)
class LinearizeResult:
    folder: Path
    model: str
    linear: LinearModel
    written: tuple[Path, ...]



def locked_angles(at: str, config: Config) -> np.ndarray:
    """The hinge angles of ``--at`` (rad); ValueError naming the option and what it takes."""
    n_h = config.hinge_count
    if at == "deployed":
        return np.asarray(config.hinges.deployed_angle, dtype=float)
    if at.startswith("angles="):
        try:
            angles = tomllib.loads(f"a = {at[len('angles='):]}")["a"]
        except tomllib.TOMLDecodeError:
            angles = None
        numbers = isinstance(angles, list) and all(
            isinstance(a, int | float) and not isinstance(a, bool) and np.isfinite(a) for a in angles)
        if numbers and len(angles) == n_h:
            return np.asarray(angles, dtype=float)
    raise ValueError(f"--at = {at!r}: allowed 'deployed' or 'angles=[...]' with {n_h} finite hinge angles in "
                     "rad (hinges numbered from 0)")


def flexible_rates(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """Flexible panels: each flexible rotation's stiffness and damping (state order; empty for rigid
    panels), from docs/model.md's rule (modeling/array_tree.py)."""
    from solardeploy.modeling.array_tree import array_tree

    joints = sorted((j for j in array_tree(config) if j.kind != "hinge"), key=lambda j: j.coordinate)
    return np.array([j.stiffness for j in joints]), np.array([j.damping for j in joints])


def linearize_into_folder(request: LinearizeRequest) -> LinearizeResult:
    """Compute the linear model and write it into ``request.out`` (claimed first, recorded last)."""
    from solardeploy.runtime.provenance import provenance, write_config
    from solardeploy.runtime.run_folder import check_output_folder, claim, finish_run

    config = request.config
    theta = locked_angles(request.at, config)
    free = free_hinge_list(request.free, config.hinge_count)
    if free and not config.bus.fixed:
        raise ValueError(f"--free = {request.free!r}: free hinges are linearised on the rig, a clamped bus "
                         "(bus.fixed = true); the free-floating array is linearised locked")
    if config.bus.fixed and not free and config.model_spec.n_flex == 0:
        raise ValueError(NOTHING_TO_LINEARISE)
    check_output_folder(request.out)
    run = claim(request.out, "linearize")
    try:
        model = request.model_provider(config)
        p = parameter_vector(config, model)
        if config.bus.fixed:
            flight = flight_configuration(config)
            flight_model = request.model_provider(flight)
            zero_friction = friction_law(config.friction.law).zero_friction
            lin = rig_modes(model, p, theta, free, zero_friction, flight_model,
                            parameter_vector(flight, flight_model))
            document = _rig_document(lin, model.name, free)
        else:
            lin = linearize_locked(model, p, theta, flexible_rates(config))
            document = _modes_document(lin, model.name)
        run.start()
        origin = provenance(model, list(request.command_line))
        written = [_write_npz(run.files, lin), _write_mat(run.files, lin), run.files.write_text(
            "modes.json", json.dumps(document, indent=1, sort_keys=True, allow_nan=False) + "\n"),
            write_config(run.files, config, origin)]
        finish_run(run, written, {}, {"model": model.name, "provenance": origin, "at": request.at})
    finally:
        run.release()
    return LinearizeResult(request.out, model.name, lin, tuple(written))


def _arrays(lin: LinearModel) -> dict[str, np.ndarray]:
    return {"A": lin.A, "B": lin.B, "C": lin.C, "D": lin.D, "theta": lin.theta, "inertia": lin.inertia,
            "mass": np.array(lin.mass)}


def _write_npz(files, lin: LinearModel) -> Path:
    names = {"states": np.array(lin.states), "inputs": np.array(lin.inputs), "outputs": np.array(lin.outputs)}
    return files.write("linear.npz", lambda fh: np.savez(fh, **_arrays(lin), **names))


def _write_mat(files, lin: LinearModel) -> Path:
    import scipy.io

    buffer = io.BytesIO()
    cells = {name: np.array(list(values), dtype=object) for name, values in
             (("states", lin.states), ("inputs", lin.inputs), ("outputs", lin.outputs))}
    scipy.io.savemat(buffer, {**_arrays(lin), **cells}, do_compression=False, oned_as="column")
    return files.write_bytes("linear.mat", buffer.getvalue())


def _rig_document(lin: LinearModel, model: str, free: Sequence[int]) -> dict:
    return {"model": model, "bus": "clamped (bus.fixed = true): the modes of the array on its rig",
            "hinge_angles_rad": lin.theta.tolist(), "free_hinges": list(free), "coordinates": list(lin.outputs),
            "system_mass_kg": lin.mass, "mass_matrix": lin.inertia.tolist(),
            "effective_mass_note": "Gamma^2 per mode from L = M[v, omega; free coordinates] of the "
                                   "free-floating model: kg along the bus axes, kg m^2 about axes through the "
                                   "bus CoM (runtime/rig_modes.py)",
            "modes": [m.as_dict() for m in lin.modes]}


def _modes_document(lin: LinearModel, model: str) -> dict:
    return {"model": model, "locked_hinge_angles_rad": lin.theta.tolist(), "system_mass_kg": lin.mass,
            "inertia_about_system_com_kgm2": lin.inertia.tolist(), "states": list(lin.states),
            "modes": [m.as_dict() for m in lin.modes]}
