"""The compiled simulation library of a model: exactly the C files its manifest lists, loaded with ctypes.

One CasADi call from Python costs 60-100 us whatever the function, so the time loop runs in C:
the simulation core that ``solardeploy generate`` writes into every tree (``<model>_sim.h``,
``sim_api.c``, ``sim_steppers.c``, ``sim_observers.c``, ``sim_tables.c``) with the model's
functions it calls (``<model>_forward_dynamics.c``, ``<model>.c``). The runtime compiles the files
of ``models.<name>.simulation_c_sources`` byte for byte as the tree holds them (verified against
the manifest's hashes), in parallel, at -O2 for the host CPU,
cached (:mod:`.library_cache`): nothing is regenerated or patched here. The ctypes structures and
the output columns are built from the manifest's ``simulation`` tables, never written by hand.
"""

from __future__ import annotations

import ctypes
import hashlib
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from solardeploy.runtime.model_store import GeneratedModel, ModelFilesError
from solardeploy.runtime.native.library_cache import host_library

_CTYPES = {"double": ctypes.c_double, "long": ctypes.c_long, "int": ctypes.c_int}


def _structure(name: str, fields: list) -> type[ctypes.Structure]:
    members = [(field, _CTYPES[ctype] * size if size != 1 else _CTYPES[ctype]) for ctype, field, size in fields]
    return type(name, (ctypes.Structure,), {"_fields_": members})


def library_files(model: GeneratedModel) -> dict[str, bytes]:
    """The C files of the simulation library and the model's headers as its tree holds them (each
    checked against the manifest's SHA-256): file name -> bytes."""
    digests = model.tree_files
    sources = set(model.entry["simulation_c_sources"])
    wanted = [rel for rel in sorted(digests) if rel.startswith(f"{model.name}/") and "/" not in
              rel[len(model.name) + 1:] and (rel.endswith(".h") or rel in sources)]
    out = {}
    for rel in wanted:
        data = (model.folder.parent / rel).read_bytes()
        if hashlib.sha256(data).hexdigest() != digests[rel]:
            raise ModelFilesError(model.folder.parent, f"{rel} does not match the hash its manifest records")
        out[Path(rel).name] = data
    missing = [rel for rel in model.entry["simulation_c_sources"] if Path(rel).name not in out]
    if missing:
        raise ModelFilesError(model.folder.parent, f"the manifest lists {', '.join(missing)} but not its hash")
    return out


@dataclass(frozen=True)
class SimulationLibrary:
    """The loaded library of one model with its ctypes structures and the core's tables."""

    model: GeneratedModel
    lib: ctypes.CDLL
    options_type: type[ctypes.Structure]
    summary_type: type[ctypes.Structure]

    @property
    def tables(self) -> dict:
        return self.model.entry["simulation"]

    def symbol(self, call: str):
        return getattr(self.lib, f"{self.model.name}_sim_{call}")

    def status_name(self, status: int) -> str:
        return {v: k for k, v in self.tables["status"].items()}.get(status, f"status {status}")


def simulation_library(model: GeneratedModel) -> SimulationLibrary:
    """Load (building on first use) the simulation library of ``model``."""
    return _library(model)


def double_pointer(a: np.ndarray) -> ctypes._Pointer:
    """``double *`` to the data of a C-contiguous float64 array (for the library's calls)."""
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


@dataclass(frozen=True)
class SampleSeries:
    """What the model's attitude_error, energy, momentum and hinge_torques give at each of n
    samples (compiled C, one loop over the samples)."""

    attitude_error: np.ndarray  #: (n, 3) rotation vector from quat_ref, bus axes
    kinetic: np.ndarray  #: (n,) J
    potential: np.ndarray  #: (n,) J
    linear_momentum: np.ndarray  #: (n, 3) N s, N axes
    angular_momentum: np.ndarray  #: (n, 3) N m s, about the system CoM, N axes
    drive_torque: np.ndarray  #: (n, n_h) N m, drive springs
    cable_loop_torque: np.ndarray  #: (n, n_h) N m, closed cable loops


def sample_series(model: GeneratedModel, p: np.ndarray, x: np.ndarray, quat_ref: np.ndarray) -> SampleSeries:
    """:class:`SampleSeries` at the states ``x`` (n x n_x) for parameters ``p``: one call of
    ``<model>_sim_series`` (the 4001 samples of a reference run take about 1.4 ms)."""
    x = np.ascontiguousarray(x, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    quat_ref = np.ascontiguousarray(quat_ref, dtype=float)
    if x.ndim != 2 or x.shape[1] != model.n_x:
        raise ValueError(f"x: shape {x.shape}, expected (samples, {model.n_x})")
    if p.shape != (len(model.parameter_names),) or quat_ref.shape != (4,):
        raise ValueError(f"p: shape {p.shape}, expected ({len(model.parameter_names)},); "
                         f"quat_ref: shape {quat_ref.shape}, expected (4,)")
    n, n_h = x.shape[0], model.n_hinges
    out = SampleSeries(np.empty((n, 3)), np.empty(n), np.empty(n), np.empty((n, 3)), np.empty((n, 3)),
                       np.empty((n, n_h)), np.empty((n, n_h)))
    msg = ctypes.create_string_buffer(256)
    ptr = double_pointer
    status = simulation_library(model).symbol("series")(
        n, ptr(x), ptr(p), ptr(quat_ref), ptr(out.attitude_error), ptr(out.kinetic), ptr(out.potential),
        ptr(out.linear_momentum), ptr(out.angular_momentum), ptr(out.drive_torque), ptr(out.cable_loop_torque),
        msg, len(msg))
    if status != 0:
        raise RuntimeError(f"{model.name}: derived series: {msg.value.decode()}")
    return out


def _c_types(options_type: type, summary_type: type) -> dict[str, Any]:
    """The ctypes type of each C type the core's interface uses (``SIM``: the opaque handle)."""
    dbl, handle = ctypes.POINTER(ctypes.c_double), ctypes.c_void_p
    return {"void": None, "int": ctypes.c_int, "double": ctypes.c_double, "unsigned long": ctypes.c_ulong,
            "const char *": ctypes.c_char_p, "char *": ctypes.c_char_p, "double *": dbl, "const double *": dbl,
            "int *": ctypes.POINTER(ctypes.c_int), "SIM *": handle, "const SIM *": handle,
            "SIM **": ctypes.POINTER(handle), "SIM_options *": ctypes.POINTER(options_type),
            "const SIM_options *": ctypes.POINTER(options_type), "SIM_summary *": ctypes.POINTER(summary_type)}


@cache
def _library(model: GeneratedModel) -> SimulationLibrary:
    files = library_files(model)
    compiled = [Path(rel).name for rel in model.entry["simulation_c_sources"]]
    lib = ctypes.CDLL(str(host_library(f"{model.name}_sim", {k: v.decode() for k, v in files.items()},
                                       compiled=compiled)))
    tables = model.entry["simulation"]
    options_type = _structure(f"{model.name}_sim_options", tables["options"])
    summary_type = _structure(f"{model.name}_sim_summary", tables["summary"])
    types = _c_types(options_type, summary_type)
    prefix = f"{model.name}_sim_"
    for call in tables["api"]:  # the core's interface, as the manifest records it (codegen/core_api.py)
        fn = getattr(lib, prefix + call["name"])
        fn.restype = types[call["returns"]]
        fn.argtypes = [types[t] for t in call["params"]]
    return SimulationLibrary(model, lib, options_type, summary_type)
