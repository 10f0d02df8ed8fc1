"""Running the C compiler (gcc or $CC) with the project's warning flags: shared libraries and
programs. The runtime's own libraries (built for this host, never shipped) go through
:mod:`solardeploy.runtime.native.library_cache`."""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from functools import cache
from pathlib import Path
from typing import IO

from solardeploy.modeling.name_tables import RUNTIME_WARNING_FLAGS, STRICT_FLAGS


class CompileError(RuntimeError):
    """The C compiler failed; the message holds its command line and output."""


def c_compiler() -> str:
    """The compiler to use: $CC if set, else gcc, else cc."""
    for candidate in (os.environ.get("CC"), "gcc", "cc"):
        if candidate and shutil.which(candidate):
            return candidate
    raise CompileError("no C compiler found: set CC or install gcc")


#: flags of the runtime's own libraries (cached per machine, never shipped): calls between the
#: functions of one library bind locally (so CasADi's small helpers inline), the host's
#: instruction set is used, and a * b + c may become one fused multiply-add (-std=c99 alone turns
#: contraction off, GNU C and C++ have it on): scenario (4) measured 12 % faster, its latch times
#: changed by 1e-8 s (rounding, far inside the tolerance-independence bounds)
HOST_FLAGS = ("-fno-semantic-interposition", "-march=native", "-ffp-contract=fast")


def host_signature() -> str:
    """What a library built with HOST_FLAGS depends on: compiler and CPU (for cache keys)."""
    parts = [c_compiler(), platform.machine()]
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            parts += sorted({line for line in fh if line.startswith(("model name", "flags"))})
    except OSError:
        parts.append(platform.processor())
    return "\n".join(parts)


_PROBE_C = "double sd_flag_probe(double a, double b, double c);\n" \
           "double sd_flag_probe(double a, double b, double c) { return a * b + c; }\n"


@cache
def host_flags() -> tuple[str, ...]:
    """HOST_FLAGS where the compiler takes them, else () (said on stderr): decided by compiling a
    one-line probe with and without them, never by the failure of a real build (a build that
    fails for another reason, a full disk or a killed compiler, is reported as that). The
    choice is part of every runtime library's cache key."""
    with tempfile.TemporaryDirectory(prefix=f"flag-probe.{os.getpid()}.") as tmp:
        src = Path(tmp, "probe.c")
        src.write_text(_PROBE_C)
        try:
            compile_shared([src], Path(tmp, "with.so"), (), "-O2", HOST_FLAGS, RUNTIME_WARNING_FLAGS)
            return HOST_FLAGS
        except CompileError as with_flags:
            try:
                compile_shared([src], Path(tmp, "without.so"), (), "-O2", (), RUNTIME_WARNING_FLAGS)
            except CompileError as plain:
                raise CompileError(f"the C compiler {c_compiler()} cannot build even a one-line library, so "
                                   f"no runtime library can be built: {plain}") from None
            print(f"solardeploy: {c_compiler()} rejects {' '.join(HOST_FLAGS)} ({str(with_flags)[-300:]}); "
                  "the runtime's libraries are built without them (slower)", file=sys.stderr, flush=True)
            return ()


def compile_host_library(sources: Sequence[Path], output: Path, include_dirs: Sequence[Path] = (),
                         optimisation: str = "-O2") -> Path:
    """:func:`compile_shared` with the :func:`host_flags` the compiler takes."""
    return compile_shared(sources, output, include_dirs, optimisation, host_flags(),
                          warning_flags=RUNTIME_WARNING_FLAGS)


def compile_jobs() -> int:
    """How many compilers run at once: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _run_compilers(commands: Sequence[list[str]], jobs: int) -> None:
    """Run the compiler commands, ``jobs`` at a time, each started as soon as a slot is free (in
    the order given: the longest first keeps the slots busy); the first failure raises
    CompileError with its command and output. Interrupted (Ctrl-C) or failed, the compilers still running are
    killed before the exception leaves."""
    pending = list(commands)
    running: list[tuple[list[str], subprocess.Popen, IO[str]]] = []
    try:
        while pending or running:
            while pending and len(running) < jobs:
                cmd = pending.pop(0)
                log = tempfile.TemporaryFile(mode="w+")  # a file, not a pipe: no output can block
                running.append((cmd, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, text=True),
                                log))
            finished = next((r for r in running if r[1].poll() is not None), None)
            if finished is None:  # the next free slot goes to whichever compiler ends first
                time.sleep(0.02)  # still in running while waiting: an interrupt here kills them too
                continue
            running.remove(finished)
            cmd, proc, log = finished
            log.seek(0)
            text = log.read()
            log.close()
            if proc.returncode < 0:
                raise CompileError(f"{' '.join(cmd)} was killed by signal {-proc.returncode} (out of memory, "
                                   f"or stopped from outside):\n{text[-4000:]}")
            if proc.returncode != 0:
                raise CompileError(f"{' '.join(cmd)} failed:\n{text[-4000:]}")
    finally:
        for _, proc, log in running:
            proc.kill()
            proc.wait()
            log.close()


def compile_shared(sources: Sequence[Path], output: Path, include_dirs: Sequence[Path] = (),
                   optimisation: str = "-O2", extra_flags: Sequence[str] = (),
                   warning_flags: Sequence[str] = STRICT_FLAGS) -> Path:
    """Compile ``sources`` into the shared library ``output`` with -Wall -Wextra -Werror.

    Several sources compile to objects in parallel (:func:`compile_jobs` at a time) and are then
    linked: a model's runtime library holds forward_dynamics in a file of its own, so the other
    functions compile beside it rather than after it."""
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = output.with_name(output.name + f".{os.getpid()}.tmp")
    cc, includes = c_compiler(), [f"-I{d}" for d in include_dirs]
    try:
        if len(sources) == 1:
            _run_compilers([[cc, *warning_flags, optimisation, *extra_flags, "-fPIC", "-shared", *includes,
                             str(sources[0]), "-o", str(tmp), "-lm"]], 1)
        else:
            prefix = f"{output.name}.{os.getpid()}."
            with tempfile.TemporaryDirectory(prefix=prefix, dir=output.parent) as build:
                objects = [Path(build, f"{i}_{Path(src).stem}.o") for i, src in enumerate(sources)]
                _run_compilers([[cc, *warning_flags, optimisation, *extra_flags, "-fPIC", "-c", *includes,
                                 str(src), "-o", str(obj)] for src, obj in zip(sources, objects, strict=True)],
                               compile_jobs())
                _run_compilers([[cc, optimisation, *extra_flags, "-shared", *map(str, objects), "-o",
                                 str(tmp), "-lm"]], 1)
        tmp.replace(output)  # atomic, so concurrent users never load a half-written library
    finally:
        tmp.unlink(missing_ok=True)  # a failed or interrupted build leaves nothing behind
    return output


def compile_executable(sources: Sequence[Path], output: Path, include_dirs: Sequence[Path] = (),
                       optimisation: str = "-O2", extra_flags: Sequence[str] = ()) -> Path:
    """Compile and link a C99 program with -Wall -Wextra -Werror (``extra_flags`` after the
    sources: libraries such as -ldl)."""
    output.parent.mkdir(parents=True, exist_ok=True)
    cmd = [c_compiler(), *STRICT_FLAGS, optimisation, *(f"-I{d}" for d in include_dirs),
           *map(str, sources), "-o", str(output), *extra_flags, "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise CompileError(f"{' '.join(cmd)} failed:\n{proc.stderr[-4000:]}")
    return output
