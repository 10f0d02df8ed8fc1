"""The latch-up loads' convergence in the flexible joints per panel M, without and with a rigid root
fitting (issue 50): a scenario of the reference array (friction by default) at M = 1, 2, 4, 8 (and
16 with ``--max-joints 16``), each run recorded with the model's first use (generation and compile)
apart; a run that fails is recorded with its reason.

    python -m solardeploy.benchmarks.root_fitting [--fitting 0.07] [--root-mass 1.0] [--scenario free]
        [--max-joints 16] [--out FILE]

Writes a JSON record (machine, date, every row) and prints the table: hinge 0's peak radial load,
panel 1's peak root bending moment and tip deflection, hinge 0's first latch time, each with its
relative change from the previous M.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path


def _row(fitting: float, joints: int, root_mass: float, scenario: str) -> dict:
    from solardeploy.modeling.config import load_config_for
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario

    sets = [f"panel.flex.joints={joints}"]
    if fitting or root_mass:
        sets += [f"panel.flex.root_length={fitting!r}", f"panel.flex.root_mass={root_mass!r}"]
    cfg = load_config_for(sets=sets)
    t0 = time.perf_counter()
    ensure_model(cfg)
    from solardeploy.runtime.model_store import find_model
    from solardeploy.runtime.native.simulation_library import simulation_library

    simulation_library(find_model(cfg))
    first_use = time.perf_counter() - t0
    from solardeploy.runtime.integrate import IntegrationError

    t0 = time.perf_counter()
    base = {"root_length_m": fitting, "root_mass_kg": root_mass, "joints": joints, "model": cfg.model_name,
            "scenario": scenario, "first_use_s": first_use}
    try:
        s = evaluate_scenario(cfg, SCENARIOS[scenario]).summary
    except IntegrationError as exc:  # recorded, not hidden: e.g. the friction loop at large M
        return {**base, "failed": f"t = {exc.t:.6f} s: {exc.reason}", "run_s": time.perf_counter() - t0}
    return {**base, "run_s": time.perf_counter() - t0,
            "hinge0_peak_radial_load_N": s.peak_radial_load[0],
            "peak_radial_load_N": list(s.peak_radial_load),
            "panel1_peak_root_bending_moment_Nm": s.peak_panel_root_bending_moment[0],
            "panel_peak_tip_deflection_m": list(s.peak_panel_tip_deflection),
            "first_latch_time_s": list(s.first_latch_time)}


def _write(args: argparse.Namespace, rows: list[dict]) -> None:
    Path(args.out).write_text(json.dumps(
        {"machine": {"cpus": __import__("os").cpu_count(), "platform": platform.platform()},
         "date_utc": datetime.now(UTC).isoformat(timespec="seconds"), "scenario": args.scenario,
         "root_mass_kg": args.root_mass, "rows": rows}, indent=1) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fitting", type=float, action="append",
                        help="root_length [m] (repeat; default: 0 and 0.07, 5 %% of the 1.4 m span)")
    parser.add_argument("--root-mass", type=float, default=0.0, help="root_mass [kg] (default 0)")
    parser.add_argument("--max-joints", type=int, default=8)
    parser.add_argument("--scenario", default="friction", help="a built-in scenario (default: friction)")
    parser.add_argument("--out", default="root_fitting.json")
    args = parser.parse_args(argv)
    fittings = args.fitting or [0.0, 0.07]
    joints = [m for m in (1, 2, 4, 8, 16) if m <= args.max_joints]
    rows = []
    for fitting in fittings:
        previous = None
        for m in joints:
            row = _row(fitting, m, args.root_mass, args.scenario)
            rows.append(row)
            if "failed" in row:
                print(f"root {fitting:g} m, M = {m:2d}: FAILED {row['failed'][:160]}", flush=True)
                previous = None
                _write(args, rows)
                continue
            rows.pop()
            change = (abs(row["hinge0_peak_radial_load_N"] / previous - 1) if previous else None)
            row["hinge0_load_change_from_previous_M"] = change
            previous = row["hinge0_peak_radial_load_N"]
            rows.append(row)
            print(f"root {fitting:g} m, M = {m:2d}: hinge 0 {row['hinge0_peak_radial_load_N']:8.1f} N"
                  + (f" ({100 * change:5.1f} %)" if change is not None else "          ")
                  + f", panel 1 root {row['panel1_peak_root_bending_moment_Nm']:7.1f} N m, tip "
                  f"{1e3 * row['panel_peak_tip_deflection_m'][0]:5.2f} mm, hinge 0 latch "
                  f"{row['first_latch_time_s'][0]:.4f} s  (first use {row['first_use_s']:.1f} s, run "
                  f"{row['run_s']:.2f} s)", flush=True)
            _write(args, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
