"""The compiled simulation library of a model: host C emitted from its CasADi files + simulate.c.

One CasADi call from Python costs 60-100 us whatever the function, so the time loop runs in C
(``csrc/simulate.c``) and Python hands over whole horizons. The library is built from the
model's saved functions (forward_dynamics, the controllers of its control modes, attitude_error,
energy, momentum) at -O2 for the host CPU and cached (:mod:`.library_cache`); the first use of a
model compiles it (seconds), later uses load it at once. simulate.c reads the state layout, the
quadrature table and the control-mode numbers from ``sd_model_tables.h``, written here from the
model's manifest and :mod:`solardeploy.runtime.quadratures`, never from numbers of its own.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np

from solardeploy.modeling.config import MAX_PANELS
from solardeploy.runtime.model_store import GeneratedModel
from solardeploy.runtime.native.c_source import host_c_sources
from solardeploy.runtime.native.library_cache import host_library
from solardeploy.runtime.quadratures import N_QUADRATURES, QUADRATURES

SIMULATE_C = Path(str(resources.files("solardeploy.runtime.native").joinpath("csrc", "simulate.c")))
#: functions every simulation library holds besides the control laws of the control modes
CORE_FUNCTIONS = ("forward_dynamics", "attitude_error", "energy", "momentum", "hinge_torques")
MAX_HINGES = MAX_PANELS + 1  #: SD_MAXH of simulate.c (sd_model_tables.h defines it from this)


class SdOptions(ctypes.Structure):
    _fields_ = [("t_end", ctypes.c_double), ("rtol", ctypes.c_double), ("atol", ctypes.c_double),
                ("h_init", ctypes.c_double), ("h_max", ctypes.c_double), ("h_min", ctypes.c_double),
                ("sample_time", ctypes.c_double), ("max_steps", ctypes.c_long),
                ("control_mode", ctypes.c_int), ("n_x", ctypes.c_int), ("n_h", ctypes.c_int),
                ("cancel", ctypes.POINTER(ctypes.c_int)), ("progress_t", ctypes.POINTER(ctypes.c_double)),
                ("method", ctypes.c_int)]


class SdSummary(ctypes.Structure):
    _fields_ = [("steps", ctypes.c_long), ("rejected", ctypes.c_long), ("evaluations", ctypes.c_long),
                ("latch_time", ctypes.c_double * MAX_HINGES), ("min_margin", ctypes.c_double * MAX_HINGES),
                ("peak_error", ctypes.c_double * 3), ("peak_radial", ctypes.c_double * MAX_HINGES),
                ("peak_axial", ctypes.c_double * MAX_HINGES),
                ("peak_bending", ctypes.c_double * MAX_HINGES),
                ("peak_friction_residual", ctypes.c_double), ("fail_t", ctypes.c_double),
                ("steps_stiff", ctypes.c_long), ("jacobians", ctypes.c_long), ("switches", ctypes.c_long)]


def runtime_functions(model: GeneratedModel) -> tuple[str, ...]:
    """The exported functions the simulation library of ``model`` holds."""
    controls = [m["function"] for m in model.control_modes.values() if m["function"]]
    return (*CORE_FUNCTIONS, *controls)


def model_tables_header(model: GeneratedModel) -> str:
    """``sd_model_tables.h``: the manifest's state offsets and control modes, the quadrature
    table and the work-array sizes of the library's functions, as the C constants simulate.c uses."""
    lines = [f"/* {model.name}: tables for simulate.c, written by solardeploy from the manifest */",
             "#ifndef SD_MODEL_TABLES_H", "#define SD_MODEL_TABLES_H"]
    functions = [model.function(fn) for fn in runtime_functions(model)]
    for size in ("arg", "res", "iw", "w"):  # +1: no zero-length arrays
        lines.append(f"#define SD_SZ_{size.upper()} {max(getattr(f, f'sz_{size}')() for f in functions) + 1}")
    for block, b in model.entry["state_blocks"].items():
        lines.append(f"#define SD_X_{block.upper()} {b['start']}")
    lines.append(f"#define SD_MAXH {MAX_HINGES}")
    lines.append(f"#define SD_NQUAD {N_QUADRATURES}")
    lines += [f"#define SD_Q_{q.name.upper()} {i}  /* {q.unit}: {q.doc} */" for i, q in enumerate(QUADRATURES)]
    for mode, m in model.control_modes.items():
        lines.append(f"#define SD_MODE_{mode.upper()} {m['number']}")
    lines += ["#endif", ""]
    return "\n".join(lines)


def simulation_library(model: GeneratedModel) -> ctypes.CDLL:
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
    """:class:`SampleSeries` at the states ``x`` (n x n_x) for parameters ``p``.

    One call into the simulation library (``sd_series`` of simulate.c): the 4001 samples of a
    reference run take 1.4 ms, where one CasADi map call per function took 130 ms."""
    x = np.ascontiguousarray(x, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    quat_ref = np.ascontiguousarray(quat_ref, dtype=float)
    n, n_h = x.shape[0], model.n_hinges
    if x.ndim != 2 or x.shape[1] != model.n_x:
        raise ValueError(f"x: shape {x.shape}, expected (samples, {model.n_x})")
    if p.shape != (len(model.parameter_names),) or quat_ref.shape != (4,):
        raise ValueError(f"p: shape {p.shape}, expected ({len(model.parameter_names)},); "
                         f"quat_ref: shape {quat_ref.shape}, expected (4,)")
    out = SampleSeries(np.empty((n, 3)), np.empty(n), np.empty(n), np.empty((n, 3)), np.empty((n, 3)),
                       np.empty((n, n_h)), np.empty((n, n_h)))
    msg = ctypes.create_string_buffer(256)
    ptr = double_pointer
    status = simulation_library(model).sd_series(
        n, model.n_x, n_h, ptr(x), ptr(p), ptr(quat_ref), ptr(out.attitude_error), ptr(out.kinetic),
        ptr(out.potential), ptr(out.linear_momentum), ptr(out.angular_momentum), ptr(out.drive_torque),
        ptr(out.cable_loop_torque), msg, len(msg))
    if status != 0:
        raise RuntimeError(f"{model.name}: derived series: {msg.value.decode()}")
    return out


@cache
def _library(model: GeneratedModel) -> ctypes.CDLL:
    stem = f"{model.name}_runtime"
    sources = host_c_sources([model.function(fn) for fn in runtime_functions(model)], stem)
    sources["sd_model_tables.h"] = model_tables_header(model)
    sources["simulate.c"] = (f'#define SD_MODEL_HEADER "{stem}.h"\n'
                             '#include "sd_model_tables.h"\n' + SIMULATE_C.read_text())
    lib = ctypes.CDLL(str(host_library(f"{model.name}_sim", sources)))
    dbl = ctypes.POINTER(ctypes.c_double)
    lib.sd_simulate.restype = ctypes.c_int
    lib.sd_simulate.argtypes = [ctypes.POINTER(SdOptions), dbl, dbl, dbl, dbl, dbl, dbl, ctypes.c_int,
                                dbl, dbl, dbl, dbl, dbl, dbl, dbl, dbl, ctypes.POINTER(SdSummary), dbl,
                                ctypes.c_char_p, ctypes.c_int]
    lib.sd_series.restype = ctypes.c_int
    lib.sd_series.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int, dbl, dbl, dbl, dbl, dbl, dbl, dbl,
                              dbl, dbl, dbl, ctypes.c_char_p, ctypes.c_int]
    return lib
