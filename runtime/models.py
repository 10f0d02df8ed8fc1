"""Finding a configuration's generated model: the committed ``generated/`` tree, or a cached one.

The committed tree holds the reference structure (3 panels) for both friction laws. Any other
structure (panel count, law) is generated on first use into the cache directory
(``$SOLARDEPLOY_CACHE`` or ``~/.cache/solardeploy``), keyed by the structure and the modeling
source, exactly as ``solardeploy generate --out`` would write it. Numbers never need
regeneration: they enter through p.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import casadi as ca
import numpy as np

from codegen.generate import GENERATED_DIR, model_name, render_tree, write_tree
from modeling.config import Config
from modeling.model import cache_dir, source_digest
from modeling.parameters import ParameterSet


@dataclass(frozen=True, eq=False)
class GeneratedModel:
    """One model of a generated tree: its folder, manifest entry and CasADi functions."""

    name: str
    folder: Path
    entry: dict

    @property
    def n_hinges(self) -> int:
        return int(self.entry["hinges"])

    @property
    def n_x(self) -> int:
        return len(self.entry["state"])

    @property
    def parameter_names(self) -> list[str]:
        return [p["name"] for p in self.entry["parameters"]]

    def function(self, name: str) -> ca.Function:
        return _load_function(self.folder / f"{name}.casadi")

    @property
    def c_source(self) -> Path:
        return self.folder / f"{self.name}.c"


@cache
def _load_function(path: Path) -> ca.Function:
    return ca.Function.load(str(path))


def _from_tree(tree: Path, name: str) -> GeneratedModel | None:
    manifest = tree / "manifest.json"
    if not manifest.exists():
        return None
    models = json.loads(manifest.read_text())["models"]
    if name not in models:
        return None
    return GeneratedModel(name, tree / name, models[name])


def generated_model(config: Config) -> GeneratedModel:
    """The generated model for the configuration's structure, generating it if needed."""
    name = model_name(config)
    found = _from_tree(GENERATED_DIR, name)
    if found is not None:
        return found
    tree = cache_dir() / "models" / f"{name}-{source_digest()[:16]}"
    found = _from_tree(tree, name)
    if found is None:
        print(f"solardeploy: generating model {name} into {tree} (first use of this structure)",
              file=sys.stderr)
        files, _ = render_tree([config])
        write_tree(files, tree)
        found = _from_tree(tree, name)
    assert found is not None
    return found


def parameter_vector(config: Config, model: GeneratedModel) -> np.ndarray:
    """p for the configuration, checked against the model's manifest order."""
    params = ParameterSet(config.hinge_count, config.friction.law)
    if list(params.names) != model.parameter_names:
        raise RuntimeError(f"model {model.name}: the manifest's parameter order differs from this "
                           "version of modeling/parameters.py; run `solardeploy generate`")
    return np.asarray(params.values(config), dtype=float)
