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

from codegen.naming import GENERATED_DIR, model_name
from modeling.cache import cache_dir
from modeling.config import Config, parameter_value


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
    # any other structure: generated into the cache (needs SymPy, so imported only here)
    from codegen.generate import render_tree, write_tree
    from modeling.model import source_digest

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
    """p for the configuration, in the order of the model's manifest (each entry looked up by its
    dotted name; ``solardeploy generate --check`` guards the manifest against modeling/)."""
    if config.hinge_count != model.n_hinges:
        raise ValueError(f"configuration has {config.hinge_count} hinges; model {model.name} has "
                         f"{model.n_hinges}")
    data = config.to_dict()
    try:
        return np.array([parameter_value(data, n) for n in model.parameter_names], dtype=float)
    except (KeyError, IndexError) as exc:
        raise RuntimeError(f"model {model.name}: its manifest names parameter {exc} that this "
                           "configuration lacks; run `solardeploy generate`") from exc
