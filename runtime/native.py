"""The compiled simulation library of a model: runtime C emitted from its CasADi files + simulate.c.

One CasADi call from Python costs 60-100 us whatever the function, so the time loop runs in C
(``runtime/csrc/simulate.c``) and Python hands over whole horizons. The library is built from the
model's saved functions (forward_dynamics, the controllers, attitude_error, energy, momentum) at
-O2 for the host CPU, with CasADi's fmin/fmax as comparisons (codegen.c_emission), and cached by
the hash of its sources, flags and the host; the first use of a model compiles it (seconds), later
uses load it at once.
"""

from __future__ import annotations

import ctypes
import hashlib
import sys
import time
from functools import cache
from pathlib import Path

import casadi as ca

from codegen.c_emission import comparison_min_max, emit_c
from codegen.compile import HOST_FLAGS, WARNING_FLAGS, compile_host_library, host_signature
from modeling.cache import cache_dir
from runtime.models import GeneratedModel

SIMULATE_C = Path(__file__).resolve().parent / "csrc" / "simulate.c"
RUNTIME_FUNCTIONS = ("forward_dynamics", "controller", "pd_controller", "controller_smooth",
                     "attitude_error", "energy", "momentum")
MAX_HINGES = 32  # SD_MAXH in simulate.c
N_QUADRATURES = 8


class SdOptions(ctypes.Structure):
    _fields_ = [("t_end", ctypes.c_double), ("rtol", ctypes.c_double), ("atol", ctypes.c_double),
                ("h_init", ctypes.c_double), ("h_max", ctypes.c_double), ("h_min", ctypes.c_double),
                ("sample_time", ctypes.c_double), ("max_steps", ctypes.c_long),
                ("control_mode", ctypes.c_int), ("n_x", ctypes.c_int), ("n_h", ctypes.c_int)]


class SdSummary(ctypes.Structure):
    _fields_ = [("steps", ctypes.c_long), ("rejected", ctypes.c_long), ("evaluations", ctypes.c_long),
                ("latch_time", ctypes.c_double * MAX_HINGES), ("min_margin", ctypes.c_double * MAX_HINGES),
                ("peak_error", ctypes.c_double * 3), ("peak_radial", ctypes.c_double * MAX_HINGES),
                ("peak_axial", ctypes.c_double * MAX_HINGES),
                ("peak_bending", ctypes.c_double * MAX_HINGES),
                ("peak_friction_residual", ctypes.c_double), ("fail_t", ctypes.c_double)]


def simulation_library(model: GeneratedModel) -> ctypes.CDLL:
    """Load (building on first use) the simulation library of ``model``."""
    return _library(model.folder, model.name)


def compiled_function(model: GeneratedModel, name: str) -> ca.Function:
    """One of RUNTIME_FUNCTIONS from the compiled library, as a CasADi Function (casadi.external):
    same inputs and outputs as the saved one, evaluated in C (``.map(n)`` loops in C too)."""
    if name not in RUNTIME_FUNCTIONS:
        raise ValueError(f"function = {name!r}: the simulation library has {', '.join(RUNTIME_FUNCTIONS)}")
    return _external(simulation_library(model)._name, name)


@cache
def _external(path: str, name: str) -> ca.Function:
    return ca.external(name, path)


@cache
def _library(folder: Path, name: str) -> ctypes.CDLL:
    model = GeneratedModel(name, folder, {})
    c_text, h_text = emit_c({fn: model.function(fn) for fn in RUNTIME_FUNCTIONS}, f"{name}_runtime")
    c_text = comparison_min_max(c_text)
    digest = hashlib.sha256()
    for part in (c_text, h_text, SIMULATE_C.read_text(), " ".join(WARNING_FLAGS + HOST_FLAGS), "-O2",
                 host_signature()):
        digest.update(part.encode())
    key = digest.hexdigest()[:20]
    folder = cache_dir() / "lib" / f"{name}-{key}"
    lib_path = folder / f"lib{model.name}_sim.so"
    if not lib_path.exists():
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"{model.name}_runtime.c").write_text(c_text)
        (folder / f"{model.name}_runtime.h").write_text(h_text)
        print(f"solardeploy: compiling the simulation library of {model.name} (first use, -O2) ...",
              file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        sim_c = folder / "simulate.c"
        sim_c.write_text(f'#define SD_MODEL_HEADER "{model.name}_runtime.h"\n' + SIMULATE_C.read_text())
        compile_host_library([sim_c, folder / f"{model.name}_runtime.c"], lib_path, include_dirs=[folder])
        print(f"solardeploy: compiled in {time.perf_counter() - t0:.1f} s -> {lib_path}",
              file=sys.stderr, flush=True)
    lib = ctypes.CDLL(str(lib_path))
    dbl = ctypes.POINTER(ctypes.c_double)
    lib.sd_simulate.restype = ctypes.c_int
    lib.sd_simulate.argtypes = [ctypes.POINTER(SdOptions), dbl, dbl, dbl, dbl, dbl, dbl, ctypes.c_int,
                                dbl, dbl, dbl, dbl, dbl, dbl, dbl, ctypes.POINTER(SdSummary), dbl,
                                ctypes.c_char_p, ctypes.c_int]
    return lib
