"""Finding a configuration's generated model and reading what the runtime needs from its manifest.

A model is looked up by its structure's name (``array<N>_<law>``, :attr:`Config.model_name`):
first in the committed tree shipped with the package (:mod:`solardeploy.generated`), then in the
cache tree for this version of the generator (``$SOLARDEPLOY_CACHE/models/<name>-<digest>``).
The runtime never derives or generates: a structure found in neither raises
:class:`ModelNotGeneratedError`, which names the folder to generate into and the command that does it.
(The ``solardeploy`` command does that on first use of a structure.)

Before a model is returned, every CasADi file of it is checked against the SHA-256 its manifest
records (a flipped bit in a cached ``.casadi`` file would otherwise load and give other numbers,
or crash); a tree that fails raises :class:`ModelFilesError`, which the CLI answers by
regenerating a cache tree (the committed tree is part of the installation: reinstall).

Everything the runtime knows about a model comes from its manifest entry: the state layout
(``state_blocks``), the parameter index (name -> position in p), the control modes and the
exported functions. Numbers never need regeneration: they enter through p.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache, cached_property
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from solardeploy.modeling.cache import cache_dir, source_files_digest
from solardeploy.modeling.config import Config
from solardeploy.modeling.model_spec import ManifestDisagreementError, ModelSpec
from solardeploy.modeling.name_tables import MANIFEST_FORMAT
from solardeploy.modeling.schema import parameter_names, value_at
from solardeploy.modeling.structure import Structure

#: the committed tree installed with the package
COMMITTED_TREE = Path(str(resources.files("solardeploy.generated")))


class ModelNotGeneratedError(LookupError):
    """No generated tree holds the model; ``cache_tree`` is where the CLI generates it."""

    def __init__(self, spec: ModelSpec, cache_tree: Path,
                 root_fitting: tuple[float, float] | None = None) -> None:
        """``root_fitting``: the configuration's (root_length, root_mass), m and kg, for the command."""
        options = ((" --set bus.fixed=true" if spec.fixed_base else "")
                   + (f" --wings {spec.wings}" if spec.wings > 1 else "")
                   + (f" --set panel.flex.joints={spec.flex_joints}" if spec.flex_joints else "")
                   + (f" --set panel.flex.root_length={root_fitting[0]!r} --set panel.flex.root_mass="
                      f"{root_fitting[1]!r}" if root_fitting else ""))
        super().__init__(
            f"model {spec.model_name} is not generated: it is neither in {COMMITTED_TREE} nor in {cache_tree}; "
            f"generate it with `solardeploy generate --panels {spec.panels} --friction {spec.friction_law}"
            f"{options} --out {cache_tree}` (any solardeploy command generates it there on first use)")
        self.name, self.spec, self.cache_tree = spec.model_name, spec, cache_tree


class ModelFilesError(RuntimeError):
    """A generated tree's manifest is unreadable or a model file does not match its recorded hash."""

    def __init__(self, tree: Path, problem: str) -> None:
        fix = ("reinstall solardeploy (the installed package is damaged)" if tree == COMMITTED_TREE
               else "it is regenerated on the next solardeploy command")
        super().__init__(f"generated tree {tree}: {problem}; {fix}")
        self.tree, self.problem = tree, problem


class StaleModelError(ModelFilesError):
    """A generated model whose parameter vector is not the schema's for its structure: the tree was
    generated before modeling/ changed (a developer's checkout, not a package or cache entry)."""

    def __init__(self, tree: Path, problem: str) -> None:
        RuntimeError.__init__(self, f"generated tree {tree}: {problem}; the tree is older than solardeploy's "
                              "modeling/: regenerate it with `solardeploy generate`")
        self.tree, self.problem = tree, problem


@dataclass(frozen=True, eq=False)
class GeneratedModel:
    """One model of a generated tree: its folder, its manifest entry and its CasADi functions."""

    name: str
    folder: Path
    entry: dict
    tree_files: dict = field(default_factory=dict)  #: the tree manifest's files: path -> SHA-256

    @cached_property
    def spec(self) -> ModelSpec:
        """The model (the manifest's ``structure``, checked against the rest of the entry)."""
        return ModelSpec.from_entry(self.entry, self.name)

    @property
    def n_hinges(self) -> int:
        return self.spec.n_hinges

    @property
    def n_x(self) -> int:
        return len(self.entry["state"])

    @property
    def wings(self) -> int:
        """Chains on the bus (hinges numbered wing by wing)."""
        return self.spec.wings

    @property
    def structure(self) -> Structure:
        """Wings, panels per wing, hinge names."""
        return self.spec.structure

    @property
    def fixed_base(self) -> bool:
        """Whether the bus is clamped (``bus.fixed``, a ground test): no bus states, no control."""
        return self.spec.fixed_base

    @property
    def state_names(self) -> list[str]:
        return [s["name"] for s in self.entry["state"]]

    @property
    def block_ranges(self) -> dict[str, tuple[int, int]]:
        """Each state block's (start, stop) in x."""
        return {name: (int(b["start"]), int(b["stop"])) for name, b in self.entry["state_blocks"].items()}

    def state_slice(self, block: str) -> slice:
        """x[...] of one state block (r, quat, theta, v, omega, theta_dot, z)."""
        blocks = self.entry["state_blocks"]
        if block not in blocks:
            raise KeyError(f"state block {block!r}: model {self.name} has {', '.join(blocks)}")
        return slice(blocks[block]["start"], blocks[block]["stop"])

    @property
    def parameter_names(self) -> list[str]:
        return [p["name"] for p in self.entry["parameters"]]

    @cached_property
    def parameter_index(self) -> dict[str, int]:
        """Position in p of each parameter, by dotted name."""
        return {name: i for i, name in enumerate(self.parameter_names)}

    def parameter_problem(self, p: Sequence[float]) -> str | None:
        """Why ``p`` is not physical for this model (the manifest's ``physical_checks``, the table
        the C core checks too: modeling/physical_checks.py), or None."""
        from solardeploy.modeling.physical_checks import parameter_problem, physical_checks

        table = self.entry.get("physical_checks") or physical_checks(self.parameter_names)
        return parameter_problem(table, self.parameter_names, p)

    def parameter_position(self, name: str) -> int:
        try:
            return self.parameter_index[name]
        except KeyError:
            raise KeyError(f"parameter {name!r}: model {self.name} has no such entry in p") from None

    @property
    def control_modes(self) -> dict[str, dict]:
        """Control mode name -> {number, function, doc}."""
        return self.entry["control_modes"]

    def function(self, name: str) -> ca.Function:
        return _load_function(self.folder / f"{name}.casadi")

    @property
    def simulation(self) -> dict:
        """The simulation core's tables (codegen/sim_tables.py, via the manifest)."""
        return self.entry["simulation"]

    @property
    def quadrature_names(self) -> list[str]:
        """The quadratures the simulation core accumulates, in column order."""
        return [q["name"] for q in self.simulation["quadratures"]]

    @property
    def output_names(self) -> list[str]:
        """The core's output slots of this model, in order (its manifest's: the results table's
        time series of source "core" when it was generated)."""
        return [o["name"] for o in self.simulation["outputs"]]

    @property
    def state_blocks(self) -> dict[str, slice]:
        """Each state block's columns of x, by name."""
        return {name: slice(a, b) for name, (a, b) in self.block_ranges.items()}

    def output_slice(self, slot: str) -> slice:
        """The block ``slot`` of the core's outputs (e, tau_c, tau_friction, ..., wrench)."""
        for o in self.simulation["outputs"]:
            if o["name"] == slot:
                return slice(o["offset"], o["offset"] + o["size"])
        raise KeyError(f"output {slot!r}: allowed {', '.join(o['name'] for o in self.simulation['outputs'])}")


@cache
def _load_function(path: Path) -> ca.Function:
    return ca.Function.load(str(path))


_FOUND: dict[tuple[Path, str, bytes], GeneratedModel] = {}


def _verified_files(tree: Path, name: str, manifest: dict) -> None:
    files = manifest.get("files")
    if not isinstance(files, dict):
        raise ModelFilesError(tree, "manifest.json records no file hashes (an older solardeploy wrote it)")
    if manifest.get("format") != MANIFEST_FORMAT or "simulation" not in manifest["models"][name]:
        raise ModelFilesError(tree, f"manifest.json has format {manifest.get('format')!r}, this solardeploy "
                                    f"reads format {MANIFEST_FORMAT} (with the simulation core)")
    listed = {rel: digest for rel, digest in files.items() if rel.startswith(f"{name}/") and
              rel.endswith((".casadi", ".c", ".h"))}
    if not any(rel.endswith(".casadi") for rel in listed):
        raise ModelFilesError(tree, f"manifest.json lists no CasADi files of {name}")
    for rel, digest in sorted(listed.items()):
        try:
            data = (tree / rel).read_bytes()
        except OSError as exc:
            raise ModelFilesError(tree, f"{rel} cannot be read ({exc.strerror})") from None
        if hashlib.sha256(data).hexdigest() != digest:
            raise ModelFilesError(tree, f"{rel} does not match the hash its manifest records")


def read_tree(tree: Path, name: str) -> GeneratedModel | None:
    """The model ``name`` of the tree at ``tree`` with its files verified, or None when the tree
    does not hold it; :class:`ModelFilesError` when it does but is damaged. The same manifest
    gives the same object (so its compiled library is loaded once)."""
    try:
        text = (tree / "manifest.json").read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ModelFilesError(tree, f"manifest.json cannot be read ({exc.strerror})") from None
    try:
        manifest = json.loads(text)
        entry = manifest["models"].get(name)
    except (ValueError, KeyError, TypeError, AttributeError):
        raise ModelFilesError(tree, "manifest.json is not a readable solardeploy manifest") from None
    if entry is None:
        return None
    _verified_files(tree, name, manifest)  # every lookup: a few ms, and nothing stale is trusted
    key = (tree, name, text)
    if key not in _FOUND:
        found = GeneratedModel(name, tree / name, entry, dict(manifest["files"]))
        try:
            found.spec  # noqa: B018  (read now: a manifest that disagrees with itself is refused here)
        except ManifestDisagreementError as exc:
            raise ModelFilesError(tree, str(exc)) from None
        _FOUND[key] = found
    return _FOUND[key]


def cache_tree(config: Config) -> Path:
    """Where a structure that is not committed is generated: keyed by the generator's source."""
    return cache_dir() / "models" / f"{config.model_name}-{source_files_digest(['modeling', 'codegen'])}"


def find_model(config: Config) -> GeneratedModel:
    """The generated model of the configuration's structure (committed tree, then cache)."""
    name = config.model_name
    found = read_tree(COMMITTED_TREE, name)
    if found is not None:  # the cache key (a digest of the generator's source) only when needed
        return found
    tree = cache_tree(config)
    found = read_tree(tree, name)
    if found is not None:
        return found
    fitting = ((config.panel_flex.root_length, config.panel_flex.root_mass) if config.root_fitting else None)
    raise ModelNotGeneratedError(config.model_spec, tree, fitting)


def parameter_vector(config: Config, model: GeneratedModel) -> np.ndarray:
    """p for the configuration, in the order of the model's manifest (each entry looked up by its
    dotted name; ``solardeploy generate --check`` guards the manifest against modeling/)."""
    if config.model_spec != model.spec:
        raise ValueError(f"configuration is of model {config.model_name}; this is model {model.name}")
    wanted = parameter_names(model.spec)
    if tuple(model.parameter_names) != wanted:
        missing = sorted(set(wanted) - set(model.parameter_names))
        extra = sorted(set(model.parameter_names) - set(wanted))
        what = (f"lacks {', '.join(missing[:3])}{' ...' if len(missing) > 3 else ''}" if missing else
                f"has {', '.join(extra[:3])}{' ...' if len(extra) > 3 else ''}, which the schema has not"
                if extra else "orders p otherwise than the schema")
        raise StaleModelError(model.folder.parent, f"model {model.name}'s parameter vector {what}")
    data = config.to_dict()
    try:
        return np.array([value_at(data, n) for n in model.parameter_names], dtype=float)
    except (KeyError, IndexError) as exc:
        raise RuntimeError(f"model {model.name}: its manifest names parameter {exc} that this "
                           "configuration lacks; regenerate it with `solardeploy generate`") from exc
