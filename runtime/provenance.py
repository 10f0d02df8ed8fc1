"""What a result folder records about how it was made: solardeploy's version, the command line, the
model's structure hash and the digest of the generated tree it came from, the date and the machine;
and the configuration as run, as a TOML file beside the results."""

from __future__ import annotations

import hashlib
import platform
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from solardeploy.modeling.config import Config, config_toml
from solardeploy.modeling.name_tables import CONFIG_COPY_FILE
from solardeploy.runtime.folder_files import Folder
from solardeploy.runtime.model_store import GeneratedModel


def provenance(model: GeneratedModel, command_line: Sequence[str] | None = None) -> dict[str, object]:
    """The record (plain JSON data) of this run's origin."""
    from solardeploy import __version__

    manifest = model.folder.parent / "manifest.json"
    words = list(command_line) if command_line is not None else ["solardeploy", *sys.argv[1:]]
    return {
        "solardeploy_version": __version__,
        "command_line": shlex.join(words),
        "model": model.name,
        "structure_hash": model.entry["identity"]["structure_hash"],
        "generated_tree": str(model.folder.parent),
        "generated_tree_manifest_sha256": hashlib.sha256(manifest.read_bytes()).hexdigest(),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": {"host": platform.node(), "system": f"{platform.system()} {platform.release()}",
                    "processor": platform.machine(), "python": platform.python_version()},
        "configuration_file": CONFIG_COPY_FILE,
    }


def write_config(folder: Folder, config: Config, origin: dict[str, object]) -> Path:
    """``config.toml`` in ``folder``: the whole configuration as run (``--config`` reads it back)."""
    return folder.write_text(CONFIG_COPY_FILE, config_toml(config, f"the configuration of this run, as run by "
                                                              f"solardeploy {origin['solardeploy_version']}:\n"
                                                              f"{origin['command_line']}"))
