"""Shared fixtures and helpers of the test suite (run against the installed package:
``python -m pytest --pyargs solardeploy.tests``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from solardeploy.modeling.config import Config, load_config_for
from solardeploy.modeling.model import SymbolicModel, derive_cached
from solardeploy.modeling.model_spec import ModelSpec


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


def config_for(panels: int, law: str = "stribeck", wings: int = 1) -> Config:
    """The default configuration with ``panels`` panels per wing and ``wings`` wings."""
    return load_config_for(panels=panels, friction_law=law, wings=wings)


def model_for(panels: int, law: str = "stribeck", wings: int = 1) -> SymbolicModel:
    """The symbolic model of :func:`config_for`'s structure (derived once per process)."""
    return derive_cached(ModelSpec.of(wings, panels, law))


@pytest.fixture(scope="session")
def generated_model():
    """The generated model of a configuration, generated into the cache on first use as every
    command does, once per model value (its ModelSpec) for the session: each test obtains the model
    it needs itself, never one an earlier test happened to leave."""
    from solardeploy.pipeline import ensure_model

    models: dict[ModelSpec, object] = {}

    def get(config: Config):
        if config.model_spec not in models:
            models[config.model_spec] = ensure_model(config)
        return models[config.model_spec]
    return get


def solardeploy_cli(*args: str, cwd: Path, env: dict | None = None, timeout: float = 600
                    ) -> subprocess.CompletedProcess:
    """``python -m solardeploy ARGS`` in ``cwd``: its exit code, stdout and stderr (text)."""
    return subprocess.run([sys.executable, "-m", "solardeploy", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


def folder_bytes(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative path -> bytes): what a user had, to compare after."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def unprivileged() -> list[str]:
    """A command prefix under which file permissions hold: for root, ``setpriv`` without the
    capabilities that override them (root passes every permission check otherwise); nothing for
    other users."""
    if os.geteuid() != 0:
        return []
    caps = "-dac_override,-dac_read_search,-fowner"
    return ["setpriv", f"--inh-caps={caps}", f"--bounding-set={caps}", "--"]
