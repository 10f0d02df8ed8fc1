"""``solardeploy generate``: derive, translate, render and write the generated tree; check it.

The tree (``generated/`` by default) holds ``manifest.json``, ``__init__.py`` and one folder per
model named ``array<N>_<law>``: every exported function as a CasADi file (``Function.save``
format), ``<model>.c``/``<model>.h``, a Makefile, a CMakeLists.txt and a README for C users.
Everything is rendered in memory first, so that ``--check`` compares byte for byte without
writing. The manifest lists every file the generator wrote with its SHA-256 (``files``; the
runtime verifies a model's files against it before loading them). A later write removes only
those files of the previous manifest it no longer produces and whose bytes are unchanged, never
a file it did not write, never a model it is not regenerating; it refuses a non-empty folder
that holds no solardeploy tree, and completes one whose generation was killed. The output depends
only on the configurations' structure and parameter values: no timestamps, no absolute paths, no
hash-seed dependence (sorted keys, fixed function order).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from solardeploy.codegen.c_emission import emit_c_files, with_name
from solardeploy.codegen.functions import build_functions
from solardeploy.codegen.library_files import (
    CORE_SOURCES,
    CORE_TEMPLATES,
    EXAMPLES,
    c_readme,
    cmakelists,
    identity_declarations,
    identity_source,
    largest_first,
    makefile,
    parameters_header,
    simulation_function_files,
)
from solardeploy.codegen.manifest import model_entry, solardeploy_version
from solardeploy.codegen.sim_tables import (
    core_functions,
    manifest_entry,
    public_header,
    tables_header,
    tables_source,
)
from solardeploy.modeling.config import Config, load_config_for
from solardeploy.modeling.friction_laws import FRICTION_LAWS
from solardeploy.modeling.model import SymbolicModel, derive_cached
from solardeploy.modeling.name_tables import MANIFEST_FORMAT

Progress = Callable[[str, float], None]
_INIT = '"""Generated models (written by `solardeploy generate`; see manifest.json)."""\n'


def reference_configs(config_path: str | None = None, panels: int | None = None,
                      sets: Sequence[str] = (), wings: int | None = None) -> list[Config]:
    """The committed set: the configuration for every registered friction law, its own law first
    (the manifest's default)."""
    base = load_config_for(config_path, panels, sets=sets, wings=wings)
    others = [law for law in FRICTION_LAWS if law != base.friction.law]
    return [base] + [load_config_for(config_path, panels, law, sets, wings) for law in others]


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


def core_template(file: str) -> bytes:
    """One of the simulation core's files (the same in every tree)."""
    return resources.files("solardeploy.codegen").joinpath("sim_core", file).read_bytes()


def example_source(file: str, name: str) -> bytes:
    """A generated example: the template with the model's name."""
    text = resources.files("solardeploy.codegen").joinpath("sim_core", "examples", file).read_text()
    return text.replace("@MODEL@", name).replace("@UPPER@", name.upper()).encode()


def render_model(config: Config, progress: Progress | None = None) -> RenderedModel:
    """Derive (cached), translate and render every file of one model, in memory."""
    name = config.model_name
    model = _timed(progress, f"{name}: derive (cached)",  # the generated code needs no Kane equations
                   lambda: derive_cached(config.model_spec, with_kane=False))
    functions = _timed(progress, f"{name}: translate to CasADi", lambda: build_functions(model))
    # C symbols carry the model's name, so that several models link into one program
    c_functions = {fname: with_name(f, f"{name}_{fname}") for fname, f in functions.items()}
    c_files, h_text = _timed(progress, f"{name}: emit C", lambda: emit_c_files(c_functions, name))
    entry = model_entry(name, model, config, functions)
    c_files[f"{name}.c"] += identity_source(name, entry["identity"])
    function_files = largest_first(c_files)
    needed = simulation_function_files(name, functions, core_functions(entry))
    entry["c_sources"] = [f"{name}/{f}" for f in [*function_files, *CORE_SOURCES]]
    entry["simulation_c_sources"] = [f"{name}/{f}" for f in [*(f for f in function_files if f in needed),
                                                              *CORE_SOURCES]]
    entry["simulation"] = manifest_entry(entry)
    sizes = {fn: {f"sz_{s}": int(getattr(functions[fn], f"sz_{s}")()) for s in ("arg", "res", "iw", "w")}
             for fn in core_functions(entry)}
    h_text += identity_declarations(name)
    library = [Path(rel).name for rel in entry["c_sources"]]
    layout = model.spec.layout
    stowed = model.spec.structure.start_state({b.name: (b.start, b.stop) for b in layout.blocks()},
                                              config.hinges.stowed_angle)
    files = {**{f"{name}/{f}": text.encode() for f, text in c_files.items()},
             f"{name}/{name}.h": h_text.encode(),
             f"{name}/{name}_parameters.h": parameters_header(
                 name, entry, list(config.scenario.initial_angles), list(stowed)).encode(),
             f"{name}/Makefile": makefile(name, library).encode(),
             f"{name}/CMakeLists.txt": cmakelists(name, solardeploy_version(), library).encode(),
             f"{name}/README.md": c_readme(name, entry).encode(),
             f"{name}/{name}_sim.h": public_header(name, entry).encode(),
             f"{name}/sim_tables.h": tables_header(name, entry, sizes).encode(),
             f"{name}/sim_tables.c": tables_source(name, entry).encode()}
    files.update({f"{name}/{f}": core_template(f) for f in CORE_TEMPLATES})
    files.update({f"{name}/examples/{f}": example_source(f, name) for f in EXAMPLES})

    def serialise() -> None:
        with tempfile.TemporaryDirectory() as tmp:
            for fname, function in functions.items():
                path = Path(tmp, f"{fname}.casadi")
                function.save(str(path))
                files[f"{name}/{fname}.casadi"] = path.read_bytes()
    _timed(progress, f"{name}: serialise CasADi functions", serialise)
    return RenderedModel(name, config, model, functions, files, entry)


def render_tree(configs: Sequence[Config], progress: Progress | None = None,
                on_rendered: Callable[[RenderedModel], None] | None = None
                ) -> tuple[dict[str, bytes], list[RenderedModel]]:
    """All files of a generated tree; the first configuration's model is the manifest's default.
    ``on_rendered(model)`` is called as each model is rendered, before the next one (generate
    compiles it meanwhile)."""
    rendered = []
    for c in configs:
        rendered.append(render_model(c, progress))
        if on_rendered is not None:
            on_rendered(rendered[-1])
    manifest = {
        "format": MANIFEST_FORMAT,
        "generator": "solardeploy generate",
        "casadi_version": ca.__version__,
        "default": rendered[0].name,
        "models": {r.name: r.entry for r in rendered},
    }
    files: dict[str, bytes] = {"__init__.py": _INIT.encode()}
    for r in rendered:
        files.update(r.files)
    manifest["files"] = {rel: hashlib.sha256(content).hexdigest() for rel, content in sorted(files.items())}
    files["manifest.json"] = (json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode()
    return dict(sorted(files.items())), rendered


#: written first into the folder and removed last: a folder holding it is a generation that was
#: interrupted (killed), which a rerun completes rather than refusing as foreign
IN_PROGRESS = ".solardeploy-generate-in-progress"


def _old_manifest(out_dir: Path) -> dict | None:
    try:
        manifest = json.loads((out_dir / "manifest.json").read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(manifest, dict) or manifest.get("generator") != "solardeploy generate":
        return None
    return manifest


def written_files(out_dir: Path) -> dict[str, str | None]:
    """The files a previous ``solardeploy generate`` wrote into ``out_dir`` (from its manifest:
    ``files`` and manifest.json itself), each with its recorded SHA-256 (None where an older
    manifest kept no hash); empty when the folder holds no generated tree."""
    manifest = _old_manifest(out_dir)
    if manifest is None:
        return {}
    listed = manifest.get("files", [])
    digests = listed if isinstance(listed, dict) else dict.fromkeys(listed)
    out: dict[str, str | None] = {"manifest.json": None}
    for rel, digest in digests.items():
        parts = Path(rel).parts if isinstance(rel, str) else ("..",)
        if rel and not Path(rel).is_absolute() and ".." not in parts:  # only paths inside the tree
            out[rel] = digest if isinstance(digest, str) else None
    return out


def merged_with_tree(files: dict[str, bytes], out_dir: Path) -> dict[str, bytes]:
    """``files`` with the models of the tree in ``out_dir`` that are not regenerated kept in its
    manifest (entries and recorded hashes unchanged, their files untouched): ``generate
    --friction lugre`` into a tree that also holds the stribeck model leaves that model there."""
    old = _old_manifest(out_dir)
    new = json.loads(files["manifest.json"])
    if old is None or not isinstance(old.get("models"), dict) or not isinstance(old.get("files"), dict):
        return files
    kept = sorted(set(old["models"]) - set(new["models"]))
    if not kept:
        return files
    for name in kept:
        new["models"][name] = old["models"][name]
        new["files"].update({rel: d for rel, d in old["files"].items() if rel.startswith(f"{name}/")})
    new["files"] = dict(sorted(new["files"].items()))
    if old.get("default") in new["models"]:
        new["default"] = old["default"]
    return {**files, "manifest.json": (json.dumps(new, indent=1, sort_keys=True) + "\n").encode()}


def _listed(files: dict[str, bytes]) -> set[str]:
    """Every file the tree's new manifest accounts for (its own and the kept models')."""
    return {"manifest.json", *files, *json.loads(files["manifest.json"]).get("files", {})}


class ForeignFolderError(ValueError):
    """The output folder holds files but no solardeploy tree: writing there is refused."""


def _sha256_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_tree(files: dict[str, bytes], out_dir: Path, repair: bool = False) -> list[str]:
    """Write the tree; of the files the previous generation wrote (its manifest's list), remove
    those no longer produced whose bytes still equal the recorded hash (an edited one is kept and
    returned). Nothing else in ``out_dir`` is touched, and a non-empty folder that holds no
    solardeploy tree is refused (:class:`ForeignFolderError`), unless it is a generation that was
    interrupted, or ``repair`` (a tree of the runtime's cache whose manifest is damaged: its files
    are rewritten in place). Each file is written under a temporary name and renamed, the
    manifest last."""
    marker = out_dir / IN_PROGRESS
    if (not repair and out_dir.is_dir() and any(out_dir.iterdir()) and not written_files(out_dir)
            and not marker.exists()):
        raise ForeignFolderError(
            f"--out = {str(out_dir)!r}: the folder is not empty and holds no solardeploy tree (no "
            "manifest.json written by `solardeploy generate`); choose an empty or new folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    marker.write_text(f"solardeploy generate, pid {os.getpid()}\n")
    kept, listed = [], _listed(files)
    for rel, digest in sorted(written_files(out_dir).items()):
        path = out_dir / rel
        if rel in listed or not path.is_file():
            continue
        if digest is not None and _sha256_of(path) == digest:
            path.unlink()
        else:
            kept.append(rel)
    for rel in sorted(files, key=lambda r: r == "manifest.json"):  # the manifest last
        content, path = files[rel], out_dir / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists() or path.read_bytes() != content:
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            tmp.write_bytes(content)
            tmp.replace(path)
    marker.unlink()
    return kept


def tree_differences(files: dict[str, bytes], out_dir: Path) -> list[str]:
    """'missing: f', 'differs: f' and 'extra: f' lines; empty when out_dir holds exactly the files
    of ``files`` among those the generator writes (other files, such as build products, are not
    the generator's and are not compared; the files of kept models are the manifest's)."""
    diffs = [f"missing: {rel}" for rel in files if not (out_dir / rel).is_file()]
    diffs += [f"differs: {rel}" for rel, content in files.items()
              if (out_dir / rel).is_file() and (out_dir / rel).read_bytes() != content]
    diffs += [f"extra: {rel}" for rel in sorted(set(written_files(out_dir)) - _listed(files))
              if (out_dir / rel).is_file()]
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
        external = ca.external(f"{rendered.name}_{fname}", str(library))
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
