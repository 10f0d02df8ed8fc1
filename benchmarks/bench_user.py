"""The README's commands as a user runs them (``solardeploy bench --section user``): each wall
time, cold (a fresh cache: the simulation library compiled, a new structure generated) and warm,
in one run on one machine. The record (``benchmarks/user_timings.json``: the machine, the date,
the version, every timing) is what the README and docs quote; ``tests/test_timings_record.py``
checks that the quoted numbers equal it, so a stale claim fails a test while no test is timed.

Ratios are measured side by side: the warm ``simulate`` with its figures and report against the
warm ``simulate --no-plots``, each the best of ``WARM_RUNS``.
"""

from __future__ import annotations

import datetime
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: the README's own array (step 2 of "Your own array in ten minutes")
MY_ARRAY = """[panel]
count = 4
mass = 12.0
length = 1.6

[springs]
k_drive = [0.45, 0.36, 0.30, 0.30, 0.25]

[friction]
law = "lugre"

[requirements]
peak_radial_load = 4000.0
deployment_time = 20.0
"""
#: warm runs of each command timed side by side (the best is kept)
WARM_RUNS = 3


def _solardeploy(*args: str) -> list[str]:
    return [sys.executable, "-m", "solardeploy", *args]


def bench_user(results: dict) -> None:
    """Every timing of the README's commands into ``results["user"]`` (seconds) and the record."""
    from solardeploy import __version__

    out: dict = {}
    with tempfile.TemporaryDirectory(prefix="solardeploy-user-") as tmp:
        work = Path(tmp)
        env = {**os.environ, "SOLARDEPLOY_CACHE": str(work / "cache")}  # cold: nothing compiled yet

        printed: dict[tuple[str, ...], list[str]] = {}
        stages: dict[tuple[str, ...], str] = {}

        def run(*args: str) -> float:
            seconds, stdout, stderr = _timed(args, env, work)
            printed.setdefault(args, []).append(stdout)
            stages[args] = stderr
            return seconds

        out["simulate_cold_s"] = run("simulate", "--out", "cold")
        warm = {"simulate_warm_s": ("simulate", "--out", "warm"),
                "simulate_no_plots_warm_s": ("simulate", "--no-plots", "--out", "warm_np")}
        run("simulate", "--wings", "2", "--no-plots", "--out", "wings_first")  # the 2-wing model's first use
        warm |= {"simulate_wings2_warm_s": ("simulate", "--wings", "2", "--out", "wings"),
                 "simulate_wings2_no_plots_warm_s": ("simulate", "--wings", "2", "--no-plots", "--out",
                                                     "wings_np")}
        times: dict[str, list[float]] = {k: [] for k in warm}
        for _ in range(WARM_RUNS):  # interleaved: the ratios side by side
            for key, args in warm.items():
                times[key].append(run(*args))
        out |= {k: min(v) for k, v in times.items()}
        default_runs = "".join(printed[warm["simulate_warm_s"]] + printed[warm["simulate_no_plots_warm_s"]])
        # simulate's own report of the four scenarios' integration, side by side
        out["simulate_integration_s"] = min(float(m) for m in re.findall(r"side by side: ([0-9.]+) s\)",
                                                                          default_runs))
        (work / "my_array.toml").write_text(MY_ARRAY)
        out["my_array_first_use_s"] = run("simulate", "--config", "my_array.toml", "--out", "mine")
        run("simulate", "--config", "my_array.toml", "--set", "springs.k_drive=0.5", "--scenario", "friction",
            "--out", "stiffer")
        out["animate_s"] = run("animate", "stiffer", "--out", "deploy.gif")
        out["montecarlo_200_s"] = run("montecarlo", "--config", "my_array.toml", "--runs", "200", "--out", "mc")
        generate = ("generate", "--config", "my_array.toml", "--out", "tree")
        fmu = ("fmu", "--config", "my_array.toml", "--out", "my_array.fmu")
        out["generate_s"] = run(*generate)
        out["fmu_s"] = run(*fmu)
        # the compiles they cannot avoid, from their own stage lines (side by side, the same runs)
        out["generate_compile_s"] = compile_seconds(stages[generate])
        out["fmu_compile_s"] = compile_seconds(stages[fmu])
    ratios = {"simulate_plots_over_no_plots": out["simulate_warm_s"] / out["simulate_no_plots_warm_s"],
              "wings2_plots_over_no_plots": (out["simulate_wings2_warm_s"]
                                             / out["simulate_wings2_no_plots_warm_s"]),
              "generate_over_its_compile": out["generate_s"] / out["generate_compile_s"],
              "fmu_over_its_compile": out["fmu_s"] / out["fmu_compile_s"]}
    results["user"] = {**out, **{f"ratio_{k}": v for k, v in ratios.items()}}
    results["user_record"] = {
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "system": f"{platform.system()} {platform.release()}", "python": platform.python_version()},
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d"),
        "solardeploy_version": __version__, "command": "solardeploy bench --section user",
        "timings_s": {k: round(v, 1) for k, v in out.items()},
        "ratios": {k: round(v, 2) for k, v in ratios.items()}}


def compile_seconds(stderr: str) -> float:
    """The seconds of a command's compile stages (its stage lines: '  compile ... 6.134 s')."""
    found = [float(m) for m in re.findall(r"^\s+compile .*?\s([0-9.]+) s$", stderr, flags=re.M)]
    if not found:
        raise RuntimeError(f"no compile stage in the command's output:\n{stderr[-1000:]}")
    return sum(found)


def _timed(args: tuple[str, ...], env: dict, work: Path) -> tuple[float, str, str]:
    """Wall seconds, stdout and stderr of ``solardeploy <args>`` run in ``work``; RuntimeError
    with its stderr if it fails."""
    t0 = time.perf_counter()
    proc = subprocess.run(_solardeploy(*args), cwd=work, env=env, capture_output=True, text=True,
                          check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"solardeploy {' '.join(args)} failed (exit {proc.returncode}):\n"
                           f"{proc.stderr[-2000:]}")
    return time.perf_counter() - t0, proc.stdout, proc.stderr
