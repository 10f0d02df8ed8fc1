"""The examples shipped with the package (``examples/`` of the checkout: example arrays, tuning
files, the Basilisk script), and ``solardeploy examples --out DIR``, which writes them out for a
user who installed with pip."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from solardeploy.runtime.run_folder import check_output_folder

#: the example folders, and what each holds
EXAMPLE_FOLDERS = {
    "arrays": "configurations: simulate --config arrays/NAME.toml",
    "tuning": "tuning specifications: tune --tuning tuning/NAME.toml",
    "basilisk": "Basilisk scripts: python basilisk/NAME.py (pip install bsk)",
    "ground": "a measured-looking ground test: fit --data ground/measured_deployment.csv (and the script "
              "that made it)",
}


def shipped_examples() -> dict[str, bytes]:
    """Every shipped example by its path under examples/ ('arrays/reference.toml', ...), sorted."""
    root = resources.files("solardeploy").joinpath("examples")
    out: dict[str, bytes] = {}
    for folder in EXAMPLE_FOLDERS:
        base = root.joinpath(folder)
        if not base.is_dir():
            continue
        for entry in base.iterdir():
            if entry.is_file() and entry.name.endswith((".toml", ".py", ".csv")):
                out[f"{folder}/{entry.name}"] = entry.read_bytes()
    return dict(sorted(out.items()))


def write_examples(out: Path) -> list[Path]:
    """Write every shipped example under ``out`` (created if missing). A file already there with
    the same bytes is kept; one with other bytes is refused by name before anything is written (no
    file the command did not write is replaced). Returns the files written."""
    examples = shipped_examples()
    if not examples:
        raise RuntimeError("this installation holds no examples (solardeploy's package data is missing)")
    out = Path(out)
    check_output_folder(out)  # a file, a dangling link, a name too long: one line, nothing written
    clashes = [rel for rel, data in examples.items() if (out / rel).exists()
               and (not (out / rel).is_file() or (out / rel).read_bytes() != data)]
    if clashes:
        raise ValueError(f"--out {out}: {', '.join(clashes)} exist with other contents; choose another folder "
                         "or move them away (solardeploy replaces no file it did not write)")
    written = []
    for rel, data in examples.items():
        target = out / rel
        if target.is_file():
            continue  # the same bytes
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_name(f".{target.name}.partial")
        partial.write_bytes(data)
        partial.replace(target)
        written.append(target)
    return written
