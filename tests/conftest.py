from __future__ import annotations

from pathlib import Path

import pytest

from modeling.config import Config, load_config_for
from modeling.model import SymbolicModel, derive_cached

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    return SHARED


def config_for(panels: int, law: str = "stribeck") -> Config:
    return load_config_for(panels=panels, friction_law=law)


def model_for(panels: int, law: str = "stribeck") -> SymbolicModel:
    return derive_cached(panels + 1, law, use_disk=False)
