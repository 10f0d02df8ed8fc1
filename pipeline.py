"""What only the top of the package may wire across layers: generation (on demand and as the
``generate`` use-case), the check of a generated tree's C, and the FMU build.

The runtime finds models; it never derives or generates them (it raises ModelNotGeneratedError).
:func:`ensure_model` is the one place that answers that by running the generator into the
runtime's cache tree. :func:`generate_tree` (a :class:`GenerateRequest` in, a
:class:`GenerateResult` out) renders, checks or writes a tree and compiles it;
:func:`compile_and_check` compiles a rendered tree's C with the runtime's compiler and compares it
with the CasADi evaluation (codegen). :func:`build_fmu` (:class:`FmuRequest` ->
:class:`FmuResult`) builds an FMU. These are use-cases like those of runtime/studies, here because
they need codegen.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from importlib import resources
from itertools import pairwise
from pathlib import Path
from typing import TYPE_CHECKING

from solardeploy.modeling.cache import writable_cache_dir
from solardeploy.modeling.config import Config
from solardeploy.runtime.model_store import (
    COMMITTED_TREE,
    GeneratedModel,
    ModelFilesError,
    ModelNotGeneratedError,
    find_model,
)
from solardeploy.runtime.native.compiler import CompileError, compile_shared

#: the FMU binary's option for local binding of its functions in the shared library (the kernels
#: call casadi_sq and friends thousands of times: without it, through the PLT)
LOCAL_BINDING = ("-fno-semantic-interposition",)

if TYPE_CHECKING:
    from solardeploy.codegen.generate import RenderedModel

Progress = Callable[[str, float], None]


def ensure_model(config: Config) -> GeneratedModel:
    """The generated model of the configuration's structure, generating it into the cache first
    when neither the committed tree nor the cache holds it (SymPy is imported only then)."""
    try:
        return find_model(config)
    except ModelNotGeneratedError as missing:
        reason = "first use of this structure"
        tree = missing.cache_tree
    except ModelFilesError as damaged:
        if damaged.tree == COMMITTED_TREE:
            raise
        reason = f"the cached tree failed its check: {damaged.problem}"
        tree = damaged.tree
    from solardeploy.codegen.generate import render_tree, write_tree

    writable_cache_dir(f"model {config.model_name} must be generated into it ({reason})")
    estimate = generation_estimate(config.hinge_count)
    print(f"solardeploy: generating model {config.model_name} into {tree} ({reason}){estimate}",
          file=sys.stderr, flush=True)
    files, _ = render_tree([config])
    write_tree(files, tree, repair=True)
    return find_model(config)


def first_use_record() -> tuple[tuple[int, float, float], ...]:
    """(hinges, seconds, MB of cache) of each one-wing structure's first use, as the benchmark
    records it (benchmarks/results_first_use.json, installed with the package), by hinge count."""
    record = json.loads(resources.files("solardeploy.benchmarks").joinpath("results_first_use.json")
                        .read_text(encoding="utf-8"))
    return tuple(sorted((int(panels) + 1, float(r["total_s"]), float(r["cache_mb"]))
                        for panels, r in record["one_wing"].items()))


def generation_estimate(hinges: int) -> str:
    """', a ...-hinge model: expect about ... s and ... MB' for a large structure: its first use
    (generation into the cache, then the simulation library's -O2 build), interpolated in the
    hinge count between the benchmark's records (beyond them, along the last segment), else ''."""
    if hinges <= 8:
        return ""
    measured = first_use_record()
    (h0, s0, m0), (h1, s1, m1) = next(
        ((a, b) for a, b in pairwise(measured) if hinges <= b[0] and a[0] >= 8), measured[-2:])
    f = (hinges - h0) / (h1 - h0)
    seconds, megabytes = s0 + f * (s1 - s0), m0 + f * (m1 - m0)
    return f"; a {hinges}-hinge model: expect roughly {seconds:.0f} s and {megabytes:.0f} MB of cache"


class StagedCompiles:
    """Each rendered model's library compiled (C99, -O0, -Wall -Wextra -Werror) from a staging copy of
    its files, in threads, as soon as it is rendered: generate renders the next model while the
    compiler works (the staged files are the bytes the tree gets). :meth:`libraries` waits for all."""

    def __init__(self, workers: int | None = None) -> None:
        self._folder = tempfile.TemporaryDirectory(prefix="solardeploy-generate-")
        self.folder = Path(self._folder.name)
        self._pool = ThreadPoolExecutor(max_workers=max(1, workers or os.cpu_count() or 1))
        self._jobs: dict[str, Future] = {}
        self._started: float | None = None

    def submit(self, r: RenderedModel) -> None:
        """Stage ``r``'s files and start compiling its library."""
        stage = self.folder / "tree"
        for rel, content in r.files.items():
            path = stage / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(content)
        if self._started is None:
            self._started = time.perf_counter()
        sources = [stage / rel for rel in r.entry["c_sources"]]
        self._jobs[r.name] = self._pool.submit(compile_shared, sources, self.folder / f"lib{r.name}.so",
                                               optimisation="-O0", extra_flags=["-std=c99"])

    def libraries(self) -> tuple[dict[str, Path], float]:
        """Every model's library, and the compiles' wall time [s] from the first start to the last end."""
        libs = {name: job.result() for name, job in self._jobs.items()}
        return libs, (time.perf_counter() - self._started) if self._started is not None else 0.0

    def close(self) -> None:
        for job in self._jobs.values():
            job.cancel()
        self._pool.shutdown(wait=True)
        self._folder.cleanup()


def compile_and_check(rendered: Sequence[RenderedModel], tree: Path, progress: Progress | None = None,
                      tolerance: float = 1e-12, staged: StagedCompiles | None = None
                      ) -> dict[str, dict[str, float]]:
    """Compile each model's library C of ``tree`` (its functions and the simulation core, C99,
    -Wall -Wextra -Werror), or take ``staged``'s libraries, compiled from the same bytes while the
    models were rendered; load each back and compare every function with the CasADi evaluation;
    RuntimeError beyond ``tolerance`` (relative)."""
    from solardeploy.codegen.generate import compiled_mismatch

    own = staged is None
    if own:
        staged = StagedCompiles(min(len(rendered), os.cpu_count() or 1))
    try:
        if own:
            for r in rendered:
                staged.submit(r)
        libs, seconds = staged.libraries()
        if progress:
            progress(f"compile the C of {len(rendered)} model(s) with the simulation core (-O0, C99, "
                     "-Wall -Wextra -Werror)", seconds)
        results = {}
        for r in rendered:
            t0 = time.perf_counter()
            worst = compiled_mismatch(r, tree, libs[r.name])
            if progress:
                progress(f"{r.name}: check C and files against CasADi", time.perf_counter() - t0)
            bad = {k: v for k, v in worst.items() if not v <= tolerance}
            if bad:
                raise RuntimeError(f"{r.name}: compiled C differs from CasADi beyond {tolerance}: {bad}")
            results[r.name] = worst
        return results
    finally:
        if own:
            staged.close()


@dataclass(frozen=True)
class GenerateRequest:
    """Generate (or, with ``check``, compare) the models of ``configs`` in the tree ``out``; with
    ``compile``, compile the written C and compare it with CasADi."""

    configs: tuple[Config, ...]
    out: Path
    check: bool = False
    compile: bool = True


@dataclass(frozen=True)
class GenerateResult:
    models: tuple[str, ...]
    files: int  #: files of the tree (rendered, and the models kept from it)
    stale: tuple[str, ...] = ()  #: with check: how the tree differs (empty: up to date)
    kept: tuple[str, ...] = ()  #: files an earlier generation wrote, no longer produced, kept because edited
    compiled: dict[str, float] = field(default_factory=dict)  #: model -> largest relative C/CasADi difference
    wall_s: float = 0.0


def generate_tree(request: GenerateRequest, progress: Progress | None = None) -> GenerateResult:
    """Render every model of the request, merge with the tree's other models, then compare (check)
    or write and compile (a generation that writes refuses an output folder it must not touch)."""
    from solardeploy.codegen.generate import merged_with_tree, render_tree, tree_differences, write_tree
    from solardeploy.runtime.run_folder import check_output_folder

    out = request.out
    if not request.check:
        check_output_folder(out)
    estimate = generation_estimate(request.configs[0].hinge_count)
    if estimate:
        print(f"solardeploy: generating {len(request.configs)} model(s){estimate} each", file=sys.stderr,
              flush=True)
    t0 = time.perf_counter()
    # each model compiles while the next one renders (the staged bytes are the tree's)
    staged = StagedCompiles() if request.compile and not request.check else None
    try:
        files, rendered = render_tree(request.configs, progress, staged.submit if staged else None)
        files = merged_with_tree(files, out)  # the models of the tree that are not regenerated stay
        names = tuple(r.name for r in rendered)
        if request.check:
            return GenerateResult(names, len(files), stale=tuple(tree_differences(files, out)),
                                  wall_s=time.perf_counter() - t0)
        t_write = time.perf_counter()
        kept = write_tree(files, out)
        if progress:
            progress(f"write {len(files)} files to {out}", time.perf_counter() - t_write)
        compiled = {}
        if staged is not None:
            worst = compile_and_check(rendered, out, progress, staged=staged)
            compiled = {name: max(errs.values()) for name, errs in worst.items()}
    finally:
        if staged is not None:
            staged.close()
    return GenerateResult(names, len(files), kept=tuple(kept), compiled=compiled,
                          wall_s=time.perf_counter() - t0)


@dataclass(frozen=True)
class FmuRequest:
    """An FMU of ``config``'s model at ``out`` (a file name, str or PathLike); ``native``: the binary
    for this CPU (the runtime's flags); ``extra_flags``: more compiler flags (e.g. sanitizers)."""

    config: Config
    out: Path
    native: bool = False
    extra_flags: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.config, Config):
            raise TypeError(f"FmuRequest(config = {self.config!r}): must be a Config (load_config ...)")
        if not isinstance(self.out, str | os.PathLike):
            raise TypeError(f"FmuRequest(out = {self.out!r}): must be a file name (str or PathLike)")
        object.__setattr__(self, "out", Path(self.out))


@dataclass(frozen=True)
class FmuResult:
    path: Path
    model: str
    flags: tuple[str, ...]  #: the compiler flags beyond the portable ones
    wall_s: float


def build_fmu(request: FmuRequest, progress: Progress | None = None) -> FmuResult:
    """An FMI 2.0 FMU (Model Exchange and Co-Simulation) of the configuration's model:
    modelDescription.xml, the binary for this platform and the sources that rebuild it (codegen's
    :func:`~solardeploy.codegen.fmu.fmu_sources` and :func:`~solardeploy.codegen.fmu.write_fmu_archive`;
    the binary compiled here with the runtime's compiler). Start values: the stowed state and the
    configuration's parameters."""
    from solardeploy.runtime.native.compiler import host_flags
    from solardeploy.runtime.run_folder import RunFolderBusyError, check_path_names

    check_path_names(request.out)
    if request.out.is_dir():
        raise RunFolderBusyError(f"--out = {str(request.out)!r}: is a folder; give the FMU's file name (e.g. "
                                 f"{str(request.out / (request.config.model_name + '.fmu'))!r})")
    t_start = time.perf_counter()
    flags = (*(host_flags() if request.native else ()), *request.extra_flags)
    path = _build_fmu(request.config, request.out, progress, flags)
    return FmuResult(path, request.config.model_name, flags, time.perf_counter() - t_start)


def _build_fmu(config: Config, out: Path, progress: Progress | None, extra_flags: Sequence[str]) -> Path:
    import platform

    from solardeploy import __version__
    from solardeploy.codegen.fmu import fmu_c_sources, fmu_clone_declarations, fmu_sources, write_fmu_archive
    from solardeploy.runtime.model_store import parameter_vector

    model = ensure_model(config)
    start = model.structure.start_state(model.block_ranges, config.hinges.stowed_angle)
    p_start = [float(v) for v in parameter_vector(config, model)]
    files, _ = fmu_sources(model.name, model.folder.parent, model.entry, start, p_start,
                           f"solardeploy {__version__}", sample_time=float(config.control.sample_time))
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        raise RuntimeError(f"solardeploy fmu builds linux64 binaries; this is {platform.system()} "
                           f"{platform.machine()} (the archive's sources/CMakeLists.txt builds elsewhere)")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for rel, data in files.items():
            if rel.startswith("sources/"):
                (Path(tmp) / rel).parent.mkdir(parents=True, exist_ok=True)
                (Path(tmp) / rel).write_bytes(data)
        binary = Path(tmp) / f"{model.name}.so"
        sources = [Path(tmp) / rel for rel in fmu_c_sources(files)]
        clones = Path(tmp) / "fmu_clones.h"
        clones.write_text(fmu_clone_declarations(model.name), encoding="utf-8")
        # local calls to the kernels' small helpers (portable; docs/measured.md) and
        # the kernel's clones; a compiler without either builds the plain portable binary
        for options in ((*LOCAL_BINDING, "-include", str(clones)), LOCAL_BINDING, ()):
            try:
                compile_shared(sources, binary, include_dirs=[Path(tmp) / "sources"], optimisation="-O2",
                               extra_flags=["-std=c99", *options, *extra_flags])
                break
            except CompileError:
                if not options:
                    raise
        files[f"binaries/linux64/{model.name}.so"] = binary.read_bytes()
    if progress:
        progress(f"compile the FMU binary of {model.name} (-O2)", time.perf_counter() - t0)
    return write_fmu_archive(files, out)
