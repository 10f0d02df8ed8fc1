"""Names and places of generated models (light: no SymPy, no CasADi)."""

from __future__ import annotations

from pathlib import Path

from modeling.config import Config

#: the committed tree
GENERATED_DIR = Path(__file__).resolve().parents[1] / "generated"


def model_name(config: Config) -> str:
    """Folder and C prefix of a model: ``array<panels>_<law>``."""
    return f"array{config.panel.count}_{config.friction.law}"
