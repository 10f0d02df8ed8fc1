"""Scenario (4) wall time of two checkouts of solardeploy, interleaved on this machine.

The speed goals of an issue are relative to the code as it was when the issue was filed; this
runs the 40 s friction + fuzzy-PD deployment of the default configuration with each checkout's
own defaults (integrator, tolerance, generated model), alternating fresh processes, and prints
the best wall time of each and their ratio:

    git worktree add /tmp/before <commit>
    python -m solardeploy.benchmarks.before_after_scenario4 /tmp/before [--rounds 3] [--runs 5]

The other checkout is imported through a folder holding a ``solardeploy`` link to it, put first
on PYTHONPATH; this checkout is the installed package. Each process builds or loads its own
simulation library (cached by source) before timing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

RUN = """
import json
from solardeploy.modeling.config import load_config
from solardeploy.runtime.scenarios import SCENARIOS, run_scenario
cfg = load_config()
run_scenario(cfg, SCENARIOS["free"])
walls, tr = [], None
for _ in range({runs}):
    tr = run_scenario(cfg, SCENARIOS["friction_fuzzy"])
    walls.append(tr.wall_time)
print(json.dumps({{"wall_s": min(walls), "steps": tr.steps, "rhs_evaluations": tr.evaluations,
                  "latch_time_s": [float(t) for t in tr.latch_time],
                  "peak_error_rad": [float(e) for e in tr.step_peaks["e"]]}}))
"""


def _measure(env: dict[str, str], runs: int) -> dict:
    out = subprocess.run([sys.executable, "-c", RUN.format(runs=runs)], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path, help="checkout (e.g. a git worktree) of the code before")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--runs", type=int, default=5, help="runs per process (the best counts)")
    args = parser.parse_args()
    before = args.before.resolve()
    if not (before / "runtime" / "integrate.py").is_file():
        raise SystemExit(f"before = {str(before)!r}: not a solardeploy checkout (no runtime/integrate.py)")
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "solardeploy").symlink_to(before)
        env_before = dict(os.environ, PYTHONPATH=tmp)
        env_after = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        results: dict[str, list[dict]] = {"before": [], "after": []}
        for _ in range(args.rounds):
            results["before"].append(_measure(env_before, args.runs))
            results["after"].append(_measure(env_after, args.runs))
    best = {k: min(v, key=lambda r: r["wall_s"]) for k, v in results.items()}
    best["ratio_after_over_before"] = best["after"]["wall_s"] / best["before"]["wall_s"]
    print(json.dumps(best, indent=2))


if __name__ == "__main__":
    main()
