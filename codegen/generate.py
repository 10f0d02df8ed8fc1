"""``solardeploy generate``: derive, translate, write the generated tree, compile and check it.

The tree (``generated/`` by default) holds ``manifest.json``, ``__init__.py`` and one folder per
model named ``array<N>_<law>``: every exported function as a CasADi file (``Function.save``
format), ``<model>.c``/``<model>.h``, a Makefile, a CMakeLists.txt and a README for C users.
Everything is rendered in memory first, so that ``--check`` compares byte for byte without
writing. The output depends only on the configurations' structure and parameter values: no
timestamps, no absolute paths, no hash-seed dependence (sorted keys, fixed function order).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from codegen.c_emission import emit_c
from codegen.compile import compile_shared
from codegen.functions import build_functions
from codegen.library_files import c_readme, cmakelists, makefile, parameters_header
from codegen.manifest import model_entry
from codegen.naming import model_name
from modeling.config import Config, load_config_for
from modeling.model import SymbolicModel, derive_cached

Progress = Callable[[str, float], None]
_INIT = '"""Generated models (written by `solardeploy generate`; see manifest.json)."""\n'


def reference_configs(config_path: str | None = None) -> list[Config]:
    """The committed set: the configuration for both friction laws, the first being the default."""
    base = load_config_for(config_path)
    other = "lugre" if base.friction.law == "stribeck" else "stribeck"
    return [base, load_config_for(config_path, friction_law=other)]


@dataclass
class RenderedModel:
    name: str
    config: Config
    model: SymbolicModel
    functions: dict[str, ca.Function]
    files: dict[str, bytes]  #: path relative to the tree -> content
    entry: dict


def _timed(progress: Progress | None, stage: str, fn: Callable[[], object]) -> object:
    t0 = time.perf_counter()
    out = fn()
    if progress:
        progress(stage, time.perf_counter() - t0)
    return out


def render_model(config: Config, progress: Progress | None = None) -> RenderedModel:
    """Derive (cached), translate and render every file of one model, in memory."""
    name = model_name(config)
    model = _timed(progress, f"{name}: derive (cached)",
                   lambda: derive_cached(config.hinge_count, config.friction.law))
    functions = _timed(progress, f"{name}: translate to CasADi", lambda: build_functions(model))
    c_text, h_text = _timed(progress, f"{name}: emit C", lambda: emit_c(functions, name))
    entry = model_entry(name, model, config, functions)
    files = {f"{name}/{name}.c": c_text.encode(), f"{name}/{name}.h": h_text.encode(),
             f"{name}/{name}_parameters.h": parameters_header(
                 name, entry, list(config.scenario.initial_angles)).encode(),
             f"{name}/Makefile": makefile(name).encode(),
             f"{name}/CMakeLists.txt": cmakelists(name).encode(),
             f"{name}/README.md": c_readme(name, entry).encode()}

    def serialise() -> None:
        with tempfile.TemporaryDirectory() as tmp:
            for fname, function in functions.items():
                path = Path(tmp, f"{fname}.casadi")
                function.save(str(path))
                files[f"{name}/{fname}.casadi"] = path.read_bytes()
    _timed(progress, f"{name}: serialise CasADi functions", serialise)
    return RenderedModel(name, config, model, functions, files, entry)


def render_tree(configs: Sequence[Config], progress: Progress | None = None
                ) -> tuple[dict[str, bytes], list[RenderedModel]]:
    """All files of a generated tree; the first configuration's model is the manifest's default."""
    rendered = [render_model(c, progress) for c in configs]
    manifest = {
        "format": 1,
        "generator": "solardeploy generate",
        "casadi_version": ca.__version__,
        "default": rendered[0].name,
        "models": {r.name: r.entry for r in rendered},
    }
    files: dict[str, bytes] = {"__init__.py": _INIT.encode(),
                               "manifest.json": (json.dumps(manifest, indent=1, sort_keys=True)
                                                 + "\n").encode()}
    for r in rendered:
        files.update(r.files)
    return dict(sorted(files.items())), rendered


def write_tree(files: dict[str, bytes], out_dir: Path) -> None:
    """Write the tree, removing stale model folders' files the generator no longer produces."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in tree_differences(files, out_dir):
        if stale.startswith("extra: "):
            (out_dir / stale.removeprefix("extra: ")).unlink()
    for rel, content in files.items():
        path = out_dir / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists() or path.read_bytes() != content:
            path.write_bytes(content)


def _tree_listing(out_dir: Path) -> set[str]:
    if not out_dir.exists():
        return set()
    return {p.relative_to(out_dir).as_posix() for p in out_dir.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


def tree_differences(files: dict[str, bytes], out_dir: Path) -> list[str]:
    """'missing: f', 'differs: f' and 'extra: f' lines; empty when out_dir matches exactly."""
    present = _tree_listing(out_dir)
    diffs = [f"missing: {rel}" for rel in files if rel not in present]
    diffs += [f"differs: {rel}" for rel, content in files.items()
              if rel in present and (out_dir / rel).read_bytes() != content]
    diffs += [f"extra: {rel}" for rel in sorted(present - set(files))]
    return sorted(diffs)


def _random_inputs(function: ca.Function, rng: np.random.Generator, p: np.ndarray) -> list[np.ndarray]:
    args = []
    for i in range(function.n_in()):
        if function.name_in(i) == "p":
            args.append(p)
        else:
            shape = function.size_in(i)
            args.append(rng.normal(scale=0.3, size=shape))
    return args


def compiled_mismatch(rendered: RenderedModel, tree: Path, library: Path,
                      samples: int = 5, seed: int = 0) -> dict[str, float]:
    """Max relative difference, per function, between the compiled C and the CasADi evaluation."""
    rng = np.random.default_rng(seed)
    p = np.asarray(rendered.model.params.values(rendered.config), dtype=float)
    worst: dict[str, float] = {}
    for fname, function in rendered.functions.items():
        external = ca.external(fname, str(library))
        loaded = ca.Function.load(str(tree / rendered.name / f"{fname}.casadi"))
        err = 0.0
        for _ in range(samples):
            args = _random_inputs(function, rng, p)
            ref = function.call(args)
            for out_c, out_file, out_ref in zip(external.call(args), loaded.call(args), ref,
                                                strict=True):
                r = np.asarray(out_ref)
                scale = max(float(np.max(np.abs(r))), 1e-300)
                err = max(err, float(np.max(np.abs(np.asarray(out_c) - r))) / scale,
                          float(np.max(np.abs(np.asarray(out_file) - r))) / scale)
        worst[fname] = err
    return worst


def compile_and_check(rendered: Sequence[RenderedModel], tree: Path, progress: Progress | None = None,
                      tolerance: float = 1e-12) -> dict[str, dict[str, float]]:
    """Compile each model's C (-Wall -Wextra -Werror), load it back and compare with CasADi."""
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        libs = {r.name: Path(tmp) / f"lib{r.name}.so" for r in rendered}

        def compile_all() -> None:  # one compiler process per model, side by side
            with ThreadPoolExecutor(max_workers=max(1, min(len(rendered), os.cpu_count() or 1))) as pool:
                jobs = [pool.submit(compile_shared, [tree / r.name / f"{r.name}.c"], libs[r.name],
                                    optimisation="-O0") for r in rendered]
                for job in jobs:
                    job.result()
        _timed(progress, f"compile C of {len(rendered)} model(s) (-O0, -Wall -Wextra -Werror)",
               compile_all)
        for r in rendered:
            lib = libs[r.name]
            worst = _timed(progress, f"{r.name}: check C and files against CasADi",
                           lambda r=r, lib=lib: compiled_mismatch(r, tree, lib))
            bad = {k: v for k, v in worst.items() if not v <= tolerance}
            if bad:
                raise RuntimeError(f"{r.name}: compiled C differs from CasADi beyond {tolerance}: {bad}")
            results[r.name] = worst
    return results
