"""Shared fixtures and helpers of the test suite (run against the installed package:
``python -m pytest --pyargs solardeploy.tests``)."""

from __future__ import annotations

import json
import os
from importlib import metadata
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from solardeploy.modeling.config import Config, load_config_for
from solardeploy.modeling.model import SymbolicModel, derive_cached


def source_checkout() -> Path | None:
    """The source tree the installed package was built from: $SOLARDEPLOY_SOURCE, else the local
    folder pip recorded (direct_url.json); None when neither is a solardeploy checkout."""
    candidates = [os.environ.get("SOLARDEPLOY_SOURCE")]
    try:
        direct = json.loads(metadata.distribution("solardeploy").read_text("direct_url.json") or "{}")
        url = urlparse(direct.get("url", ""))
        if url.scheme == "file":
            candidates.append(unquote(url.path))
    except metadata.PackageNotFoundError:
        pass
    for c in candidates:
        if c and (Path(c) / "pyproject.toml").is_file() and (Path(c) / "generated").is_dir():
            return Path(c)
    return None


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: long-running tests (run with -m slow)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Slow tests run only when asked for by a marker expression (-m slow, -m 'slow or not slow')."""
    if config.getoption("markexpr"):
        return
    skip = pytest.mark.skip(reason="slow: run with -m slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """../shared beside the source checkout (developers' and CI's reference material), if any."""
    checkout = source_checkout()
    return (checkout.parent / "shared") if checkout else Path("/nonexistent/shared")


def config_for(panels: int, law: str = "stribeck") -> Config:
    return load_config_for(panels=panels, friction_law=law)


def model_for(panels: int, law: str = "stribeck") -> SymbolicModel:
    return derive_cached(panels + 1, law)
