"""Derivation time and peak memory of the symbolic stage, N = 1..7 panels.

Each measurement runs in a fresh subprocess (so peak RSS is its own and no cache is warm):

    python -m solardeploy.benchmarks.bench_derivation [--max-panels 7] [--baseline] [--json out.json]

``--baseline`` also times sympy's plain KanesMethod with auxiliary speeds (the expanded
reference derivation of modeling.kanes_method, symbolic parameters) for N = 1, 2, side by side.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time
n, law, mode = int(sys.argv[1]), sys.argv[2], sys.argv[3]
from solardeploy.modeling.model_spec import ModelSpec
t0 = time.perf_counter()
if mode == "kanesmethod":
    from solardeploy.validation.kanes_method import kanes_method
    from solardeploy.modeling.parameters import ParameterSet
    from solardeploy.modeling.states import state_symbols
    from solardeploy.modeling.topology import build_topology
    spec = ModelSpec.from_hinges(n, law)
    params = ParameterSet(spec)
    kanes_method(build_topology(params), params, state_symbols(spec))
else:
    from solardeploy.modeling.model import derive
    derive(ModelSpec.from_hinges(n, law), with_wrenches=(mode == "wrenches"))
elapsed = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
print(json.dumps({"seconds": elapsed, "peak_mb": peak}))
"""


def measure(n_hinges: int, law: str, mode: str) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(n_hinges), law, mode],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-panels", type=int, default=7)
    ap.add_argument("--law", default="stribeck")
    ap.add_argument("--baseline", action="store_true")
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = []
    print(f"{'N':>3} {'mode':<12} {'time [s]':>9} {'peak [MB]':>10}", flush=True)
    for panels in range(1, args.max_panels + 1):
        modes = ["no-wrenches", "wrenches"]
        if args.baseline and panels <= 2:
            modes.append("kanesmethod")
        for mode in modes:
            r = measure(panels + 1, args.law, mode)
            rows.append({"panels": panels, "mode": mode, **r})
            print(f"{panels:>3} {mode:<12} {r['seconds']:9.3f} {r['peak_mb']:10.1f}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
