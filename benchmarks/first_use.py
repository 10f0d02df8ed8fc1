"""First use of an array structure, as a user meets it: the model generated into the cache, then
its simulation library built (what ``solardeploy simulate --panels N`` does before it simulates),
timed separately, with the cache folder's growth:

    SOLARDEPLOY_CACHE=$(mktemp -d) python -m solardeploy.benchmarks.first_use 7 15 30
    SOLARDEPLOY_CACHE=$(mktemp -d) python -m solardeploy.benchmarks.first_use --wings 2 7

Run it with an empty cache folder, or the models already there are loaded, not generated (the
bench's scale section runs it once per panel count, each in a fresh cache folder).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from solardeploy.modeling.cache import cache_dir
from solardeploy.modeling.config import load_config_for
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.native.simulation_library import simulation_library


def _megabytes(folder: Path) -> float:
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()) / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("panels", type=int, nargs="+")
    parser.add_argument("--wings", type=int, default=1, help="wings of every model (1 or 2)")
    args = parser.parse_args()
    if "SOLARDEPLOY_CACHE" not in os.environ:
        parser.error("set SOLARDEPLOY_CACHE to an empty folder (a first use needs an empty cache)")
    out = {n: first_use(n, args.wings) for n in args.panels}
    print(json.dumps(out, indent=2))


def first_use(panels: int, wings: int = 1) -> dict[str, float]:
    """Generate the Stribeck model of ``wings`` wings of ``panels`` panels into the cache and
    build its simulation library: seconds of each, and the cache's growth in MB."""
    before = _megabytes(cache_dir())
    cfg = load_config_for(None, panels, "stribeck", wings=wings)
    t0 = time.perf_counter()
    model = ensure_model(cfg)
    t1 = time.perf_counter()
    simulation_library(model)
    t2 = time.perf_counter()
    return {"generate_s": t1 - t0, "simulation_library_s": t2 - t1, "total_s": t2 - t0,
            "cache_mb": _megabytes(cache_dir()) - before}


if __name__ == "__main__":
    main()
