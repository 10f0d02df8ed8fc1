"""Time generated CasADi functions in C: one harness program, every function in the same run.

Each function is called ``calls`` times on the same inputs, with one input entry nudged by 1e-12
per call (so that the compiler cannot hoist the call out of the loop) and the first output
accumulated (so that it cannot drop it). Work arrays are sized from the function. The harness is
compiled with the flags given (the bench passes the same flags to every program it compares).
"""

from __future__ import annotations

import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from solardeploy.codegen.c_emission import emit_c_files
from solardeploy.runtime.native.compiler import c_compiler


@dataclass(frozen=True)
class TimedCall:
    """A function, its inputs (dense, in order) and which entry of input 0 to nudge."""

    function: ca.Function
    inputs: Sequence[np.ndarray]
    nudge: int = 0


def _array(name: str, values: np.ndarray) -> str:
    flat = np.asarray(values, dtype=float).ravel(order="F")
    body = ", ".join(repr(float(v)) for v in flat) or "0.0"
    return f"static const double {name}[{max(flat.size, 1)}] = {{{body}}};"


def _harness(calls: Mapping[str, TimedCall], prefix: str) -> str:
    lines = ["#define _POSIX_C_SOURCE 199309L", "#include <stdio.h>", "#include <stdlib.h>",
             "#include <string.h>", "#include <time.h>", f'#include "{prefix}.h"',
             "static double now(void) {", "    struct timespec ts;",
             "    clock_gettime(CLOCK_MONOTONIC, &ts);", "    return ts.tv_sec + 1e-9 * ts.tv_nsec;", "}"]
    for name, call in calls.items():
        f = call.function
        for i, value in enumerate(call.inputs):
            lines.append(_array(f"{name}_in{i}", value))
        n_in, n_out = f.n_in(), f.n_out()
        lines += [f"static double time_{name}(long n, double *acc) {{",
                  f"    static double in[{n_in}][{max(int(f.nnz_in(i)) for i in range(n_in))}];",
                  f"    static double out[{n_out}][{max(int(f.nnz_out(i)) for i in range(n_out)) or 1}];",
                  f"    static casadi_int iw[{max(int(f.sz_iw()), 1)}];",
                  f"    static casadi_real w[{max(int(f.sz_w()), 1)}];",
                  f"    const casadi_real *arg[{max(int(f.sz_arg()), 1)}];",
                  f"    casadi_real *res[{max(int(f.sz_res()), 1)}];",
                  "    long i; double t0;"]
        for i in range(n_in):
            lines += [f"    memcpy(in[{i}], {name}_in{i}, sizeof {name}_in{i});", f"    arg[{i}] = in[{i}];"]
        for i in range(n_out):
            lines.append(f"    res[{i}] = out[{i}];")
        lines += ["    t0 = now();",
                  f"    for (i = 0; i < n; ++i) {{ in[0][{call.nudge}] += 1e-12; "
                  f"{f.name()}(arg, res, iw, w, 0); *acc += out[0][0]; }}",
                  "    return 1e9 * (now() - t0) / n;", "}"]
    lines += ["int main(int argc, char **argv) {", "    long n = argc > 1 ? atol(argv[1]) : 100000L;",
              "    double acc = 0.0;"]
    for name in calls:
        lines.append(f'    printf("{name} %.4f\\n", time_{name}(n, &acc));')
    lines += ['    printf("checksum %g\\n", acc);', "    return 0;", "}"]
    return "\n".join(lines) + "\n"


def time_functions(calls: Mapping[str, TimedCall], n_calls: int, flags: Sequence[str],
                   repeats: int = 3) -> dict[str, float]:
    """Nanoseconds per call of each function (the best of ``repeats`` runs of the harness)."""
    functions = {c.function.name(): c.function for c in calls.values()}
    prefix = "timed"
    # the functions in one file
    c_files, h_text = emit_c_files(functions, prefix, file_of=lambda _: f"{prefix}.c")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for file_name, text in c_files.items():
            (d / file_name).write_text(text)
        (d / f"{prefix}.h").write_text(h_text)
        (d / "harness.c").write_text(_harness(calls, prefix))
        exe = d / "harness"
        cmd = [c_compiler(), "-std=c99", *flags, f"-I{d}", str(d / "harness.c"), *(str(d / f) for f in c_files),
               "-o", str(exe), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
        best: dict[str, float] = {}
        for _ in range(repeats):
            out = subprocess.run([str(exe), str(n_calls)], check=True, capture_output=True,
                                 text=True).stdout
            for line in out.splitlines():
                key, value = line.split()
                if key in calls:
                    best[key] = min(best.get(key, float("inf")), float(value))
    return best
