"""Faults of Monte Carlo sweeps: damaged or doubled records, concurrent resumes, wall-clock budgets,
impossible requests, bad options, a scheduler that is not there or goes away. The Monte Carlo
cases compare runs.csv and statistics.json with a clean serial run of the same seed."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from solardeploy.modeling.config import ConfigError, load_config
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.integrate import IntegratorOptions
from solardeploy.runtime.montecarlo import runs as runs_module
from solardeploy.runtime.montecarlo.dispersions import load_dispersions
from solardeploy.runtime.montecarlo.runs import SweepSpec, run_batch
from solardeploy.runtime.montecarlo.sweep import REJECTED_RUNS_FILE, run_sweep
from solardeploy.runtime.native import simulation_library as simulation_library_module
from solardeploy.tests.conftest import folder_bytes, solardeploy_cli

ARGS = ("montecarlo", "--scheduler", "serial", "--runs", "12", "--seed", "1", "--no-plots", "--batch-size", "3")
STUCK = "[friction]\nmu_static = 1000.0\nmu_dynamic = 1000.0\n"


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> dict[str, bytes]:
    """runs.csv, statistics.json and runs.jsonl of an uninterrupted serial sweep."""
    folder = tmp_path_factory.mktemp("clean")
    proc = solardeploy_cli(*ARGS, "--out", "mc", cwd=folder)
    assert proc.returncode == 0, proc.stderr
    return folder_bytes(folder / "mc")


def _sweep_copy(tmp_path: Path, clean: dict[str, bytes]) -> Path:
    out = tmp_path / "mc"
    out.mkdir()
    for name in ("runs.jsonl", "sweep.json"):  # an interrupted sweep: its records, no results yet
        (out / name).write_bytes(clean[name])
    return out


def _lines(clean: dict[str, bytes]) -> list[bytes]:
    return clean["runs.jsonl"].splitlines(keepends=True)


def _assert_results_equal_clean(out: Path, clean: dict[str, bytes]) -> None:
    assert (out / "runs.csv").read_bytes() == clean["runs.csv"]
    assert (out / "statistics.json").read_bytes() == clean["statistics.json"]


def test_a_bad_line_is_set_aside_and_every_valid_record_is_kept(tmp_path, clean):
    out = _sweep_copy(tmp_path, clean)
    lines = _lines(clean)
    damaged = [*lines[:10], b"this is not a record\n", *lines[10:]]
    (out / "runs.jsonl").write_bytes(b"".join(damaged))
    proc = solardeploy_cli(*ARGS, "--out", "mc", "--resume", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "line 11: not JSON" in proc.stderr and REJECTED_RUNS_FILE in proc.stderr
    assert (out / REJECTED_RUNS_FILE).read_bytes() == b"this is not a record\n"
    assert (out / "runs.jsonl").read_bytes() == clean["runs.jsonl"]  # nothing recomputed, nothing cut
    _assert_results_equal_clean(out, clean)


def test_a_line_nested_50000_deep_is_set_aside_not_a_recursion_error(tmp_path, clean):
    out = _sweep_copy(tmp_path, clean)
    lines = _lines(clean)
    deep = b'{"run": 3, "x": ' + b"[" * 50_000 + b"]" * 50_000 + b"}\n"
    (out / "runs.jsonl").write_bytes(b"".join([*lines[:4], deep, *lines[4:]]))
    proc = solardeploy_cli(*ARGS, "--out", "mc", "--resume", cwd=tmp_path)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert "line 5: nested deeper than a record ever is" in proc.stderr
    assert (out / REJECTED_RUNS_FILE).read_bytes() == deep
    _assert_results_equal_clean(out, clean)


@pytest.mark.parametrize("mutation", ["run -1", "no run", "a list", "string index", "another sweep",
                                      "torn last line", "identical duplicate", "a string outcome",
                                      "a sample that is no number"])
def test_records_that_are_not_of_this_sweep_are_set_aside_and_recomputed(tmp_path, clean, mutation):
    out = _sweep_copy(tmp_path, clean)
    lines = _lines(clean)
    record = json.loads(lines[3])
    bad = {"run -1": {**record, "run": -1}, "no run": {k: v for k, v in record.items() if k != "run"},
           "a list": [record], "string index": {**record, "run": "3"},
           "another sweep": {**record, "sweep": "0" * 64},
           "a string outcome": {**record, "outcomes": {**record["outcomes"], "deployment_time": "late"}},
           "a sample that is no number": {**record, "samples": {k: [v] for k, v in record["samples"].items()}},
           }.get(mutation)
    if mutation == "torn last line":
        text = b"".join(lines[:-1]) + lines[-1][:-40]
    elif mutation == "identical duplicate":
        text = b"".join([*lines, json.dumps({**record, "wall_time_s": 9.0}).encode() + b"\n"])
    else:
        text = b"".join([*lines[:5], json.dumps(bad).encode() + b"\n", *lines[5:]])
    (out / "runs.jsonl").write_bytes(text)
    proc = solardeploy_cli(*ARGS, "--out", "mc", "--resume", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert ("kept once" if mutation == "identical duplicate" else REJECTED_RUNS_FILE) in proc.stderr
    _assert_results_equal_clean(out, clean)
    stats = json.loads((out / "statistics.json").read_text())
    assert stats["runs"] == 12


def test_a_run_recorded_twice_with_other_outcomes_is_refused(tmp_path, clean):
    out = _sweep_copy(tmp_path, clean)
    lines = _lines(clean)
    record = json.loads(lines[3])
    record["outcomes"]["deployment_time"] += 1.0
    (out / "runs.jsonl").write_bytes(b"".join([*lines, json.dumps(record).encode() + b"\n"]))
    before = folder_bytes(out)
    proc = solardeploy_cli(*ARGS, "--out", "mc", "--resume", cwd=tmp_path)
    assert proc.returncode == 2
    assert f"run {record['run']} is recorded twice with different outcomes" in proc.stderr
    assert folder_bytes(out) == before


@pytest.mark.parametrize("definition", [b"garbage", b"[]", None])
def test_a_damaged_or_missing_sweep_definition_is_named_with_one_piece_of_advice(tmp_path, clean, definition):
    out = _sweep_copy(tmp_path, clean)
    if definition is None:
        (out / "sweep.json").unlink()
    else:
        (out / "sweep.json").write_bytes(definition)
    before = folder_bytes(out)
    resumed = solardeploy_cli(*ARGS, "--out", "mc", "--resume", cwd=tmp_path)
    plain = solardeploy_cli(*ARGS, "--out", "mc", cwd=tmp_path)
    for proc in (resumed, plain):
        assert proc.returncode == 2
        assert "Expecting value" not in proc.stderr and "Traceback" not in proc.stderr
        assert "sweep.json" in proc.stderr and "another folder" in proc.stderr
    assert "--resume" not in plain.stderr  # a resume cannot help here: no contradictory advice
    assert folder_bytes(out) == before


@pytest.mark.slow  # default-run time (issue 35): CI's slow set runs it
def test_a_second_resume_is_refused_while_the_first_runs_and_takes_over_once_it_is_dead(tmp_path, clean):
    args = [a if a != "12" else "200" for a in ARGS]
    out = _sweep_copy(tmp_path, clean)
    first = subprocess.Popen([sys.executable, "-m", "solardeploy", *args, "--out", "mc", "--resume"],
                             cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             start_new_session=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and (out / "runs.jsonl").read_bytes().count(b"\n") < 20:
            time.sleep(0.05)
        second = solardeploy_cli(*args, "--out", "mc", "--resume", cwd=tmp_path)
        assert first.poll() is None, "the first resume ended before the second could meet it"
        assert second.returncode == 2
        assert "another solardeploy run" in second.stderr and f"pid {first.pid}" in second.stderr
    finally:
        os.killpg(first.pid, signal.SIGKILL)  # the first dies holding the lock
        first.communicate()
    third = solardeploy_cli(*args, "--out", "mc", "--resume", cwd=tmp_path)
    assert third.returncode == 0, third.stderr
    runs = [json.loads(line)["run"] for line in (out / "runs.jsonl").read_bytes().splitlines()]
    assert sorted(runs) == list(range(200))  # every run once: no duplicate work


def test_runs_stopped_by_their_budget_are_incomplete_not_unlatched(tmp_path):
    (tmp_path / "stuck.toml").write_text(STUCK)
    (tmp_path / "mass.toml").write_text('[dispersions."panel.mass"]\ndistribution = "uniform"\nlow = -0.01\n'
                                        "high = 0.01\nrelative = true\n")
    proc = solardeploy_cli("montecarlo", "--config", "stuck.toml", "--dispersions", "mass.toml",
                           "--scheduler", "serial", "--runs", "2",
                           "--method", "dopri5", "--max-wall", "0.5", "--no-plots", "--out", "mc", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "2 of 2 runs met their wall-clock budget" in proc.stderr and "incomplete" in proc.stderr
    assert "no run completed" in proc.stdout and "P = 0.0000" not in proc.stdout
    stats = json.loads((tmp_path / "mc" / "statistics.json").read_text())
    assert stats["incomplete_runs"] == 2 and stats["completed_runs"] == 0
    assert stats["all_latched"]["probability"] is None
    rows = (tmp_path / "mc" / "runs.csv").read_text().splitlines()[1:]
    assert all(row.split(",")[1] == "incomplete" for row in rows)


def test_the_library_load_is_not_charged_to_the_first_run(tmp_path, monkeypatch):
    """The first run of a process used to pay for loading the compiled library inside its budget;
    a load made slow on purpose (1 s, budget 0.5 s) must leave every run complete."""
    cfg = load_config()
    model = ensure_model(cfg)
    real = simulation_library_module.simulation_library
    loaded: list[int] = []

    def slow_first_load(m):
        if not loaded:
            loaded.append(1)
            time.sleep(1.0)
        return real(m)

    for module in (runs_module, sys.modules["solardeploy.runtime.integrate"]):
        if hasattr(module, "simulation_library"):
            monkeypatch.setattr(module, "simulation_library", slow_first_load)
    spec = SweepSpec(cfg.to_dict(), tuple(load_dispersions(None, model.parameter_names)), "friction",
                     IntegratorOptions(), 0, 0.5, ensure_model)
    records = run_batch(spec, [0, 1])
    assert loaded and [r["status"] for r in records] == ["ok", "ok"]


def test_an_impossible_run_count_is_refused_with_an_estimate_before_anything_is_written(tmp_path):
    proc = solardeploy_cli("montecarlo", "--scheduler", "serial", "--runs", str(10**12), "--out", "mc",
                           cwd=tmp_path, timeout=120)
    assert proc.returncode == 2 and "--runs = 1000000000000" in proc.stderr and "GiB" in proc.stderr
    assert not (tmp_path / "mc").exists()


@pytest.mark.parametrize(("option", "value"), [("--seed", "-1"), ("--workers", "0"), ("--batch-size", "0"),
                                               ("--runs", "0"), ("--max-wall", "0"), ("--rtol", "1e-300")])
def test_a_bad_option_is_named_before_anything_is_written(tmp_path, option, value):
    args = {"--runs": "4", "--scheduler": "serial", option: value}
    proc = solardeploy_cli("montecarlo", *[w for kv in args.items() for w in kv], "--out", "mc", cwd=tmp_path)
    assert proc.returncode == 2 and f"{option}" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "mc").exists()
    if option == "--seed":  # nothing was left that blocks the corrected command
        fixed = solardeploy_cli("montecarlo", "--runs", "2", "--scheduler", "serial", "--seed", "1",
                                "--no-plots", "--out", "mc", cwd=tmp_path)
        assert fixed.returncode == 0, fixed.stderr


def test_a_truncation_too_narrow_to_sample_is_refused_at_once(tmp_path):
    (tmp_path / "d.toml").write_text('[dispersions."friction.mu_static"]\ndistribution = "normal"\n'
                                     "sigma = 0.01\ntruncate = 1e-12\n")
    t0 = time.perf_counter()
    proc = solardeploy_cli("montecarlo", "--dispersions", "d.toml", "--scheduler", "serial", "--runs", "2",
                           "--max-wall", "5", "--out", "mc", cwd=tmp_path, timeout=120)
    assert time.perf_counter() - t0 < 60
    assert proc.returncode == 2 and "truncate = 1e-12" in proc.stderr and "standard deviations" in proc.stderr


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow  # default-run time (issue 35): CI's slow set runs it
def test_an_unreachable_scheduler_is_named_and_nothing_is_written(tmp_path):
    address = f"tcp://127.0.0.1:{_free_port()}"
    t0 = time.perf_counter()
    proc = solardeploy_cli("montecarlo", "--scheduler", address, "--runs", "4", "--out", "mc", cwd=tmp_path,
                           timeout=120)
    assert time.perf_counter() - t0 < 60
    assert proc.returncode == 2 and address in proc.stderr and "no Dask scheduler answered" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "mc" / "sweep.json").exists() and not (tmp_path / "mc" / "runs.jsonl").exists()


def test_a_scheduler_that_dies_mid_sweep_keeps_the_finished_records(tmp_path, clean):
    pytest.importorskip("distributed")
    port = _free_port()
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                  "--port", str(port), "--no-dashboard"], cwd=tmp_path,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                               "--nworkers", "1", "--nthreads", "1", "--no-dashboard"], cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    args = [a if a != "12" else "300" for a in ARGS if a not in ("--scheduler", "serial")]
    try:
        sweep = subprocess.Popen([sys.executable, "-m", "solardeploy", *args, "--batch-size", "1",
                                  "--scheduler", f"tcp://127.0.0.1:{port}", "--workers", "1", "--out", "mc"],
                                 cwd=tmp_path,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        records = tmp_path / "mc" / "runs.jsonl"
        deadline = time.time() + 120
        while time.time() < deadline and (not records.exists() or records.read_bytes().count(b"\n") < 5):
            time.sleep(0.05)
        os.killpg(scheduler.pid, signal.SIGKILL)
        os.killpg(worker.pid, signal.SIGKILL)
        _, err = sweep.communicate(timeout=180)
    finally:
        for proc in (scheduler, worker):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert sweep.returncode == 1, err
    assert "went away after" in err and "--resume" in err and "Traceback" not in err
    done = records.read_bytes().count(b"\n")
    assert 5 <= done < 300
    lines = records.read_bytes().splitlines(keepends=True)
    clean_by_run = {json.loads(line)["run"]: json.loads(line) for line in _lines(clean)}
    for line in lines:  # what was kept is what a clean serial sweep records for those runs
        r = json.loads(line)
        if r["run"] in clean_by_run:
            r.pop("wall_time_s", None)
            assert r == {k: v for k, v in clean_by_run[r["run"]].items() if k != "wall_time_s"}


@pytest.mark.slow  # 30 s; .ci/run's slow step runs it
def test_statistics_of_a_hundred_thousand_records_stay_in_bounded_memory(tmp_path, clean):
    """The records are streamed from runs.jsonl, never held together: 10^5 records (about 700 MB of
    JSON) are summarised by a process whose peak resident memory stays under 300 MiB (the records
    as Python objects would take several GiB)."""
    template = json.loads(_lines(clean)[0])
    out = tmp_path / "mc"
    out.mkdir()
    rng = np.random.default_rng(0)
    runs = 100_000
    with (out / "runs.jsonl").open("w") as fh:
        for i in range(runs):
            template["run"] = i
            template["outcomes"]["deployment_time"] = float(10.0 + rng.normal())
            fh.write(json.dumps(template, sort_keys=True) + "\n")
    script = f"""
import json
from pathlib import Path
import numpy as np
from solardeploy.runtime.montecarlo.dispersions import Dispersion
from solardeploy.runtime.montecarlo.statistics import SweepColumns, statistics, write_runs_csv
from solardeploy.runtime.montecarlo.sweep import scan_records
from solardeploy.runtime.folder_files import Folder
out = Path({str(out)!r})
folder = Folder.open(out)
template = json.loads(out.joinpath("runs.jsonl").open().readline())
disp = [Dispersion(n, "normal", True, sigma=0.1) for n in sorted(template["samples"])]
records = scan_records(folder, template["sweep"], {runs}, {runs})
n_h = len(template["outcomes"]["first_latch_time"])
cols = SweepColumns(records.in_order(), disp, n_h, {runs})
stats = statistics(cols, disp, n_h, 2.0)
write_runs_csv(folder, records.in_order(), disp, n_h)
# VmHWM, the peak of this process image (ru_maxrss would carry over the peak of the forking parent)
hwm = [line for line in open("/proc/self/status") if line.startswith("VmHWM:")][0]
print(json.dumps({{"runs": stats["runs"], "p50": stats["outcomes"]["deployment_time"]["p50"],
                  "rss_mib": int(hwm.split()[1]) / 1024}}))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["runs"] == runs
    print(f"peak RSS summarising {runs} records: {result['rss_mib']:.0f} MiB")
    assert result["rss_mib"] < 300, result
    assert (out / "runs.csv").read_text().count("\n") == runs + 1


def test_run_sweep_refuses_bad_options_by_name(tmp_path):
    cfg = load_config()
    model = ensure_model(cfg)
    spec = SweepSpec(cfg.to_dict(), tuple(load_dispersions(None, model.parameter_names)), "friction",
                     IntegratorOptions(), -1, 60.0, ensure_model)
    with pytest.raises(ConfigError, match="--seed = -1"):
        run_sweep(spec, 2, tmp_path / "mc", "serial")
    assert not (tmp_path / "mc").exists()


def test_a_wall_budget_shorter_than_any_run_makes_every_run_incomplete(tmp_path):
    """--max-wall 1e-6: every run is incomplete, whether the budget's stop cut it or the timer woke
    after the run had ended (it once marked 1 of 3, depending on when the thread was scheduled)."""
    proc = solardeploy_cli("montecarlo", "--scheduler", "serial", "--runs", "3", "--max-wall", "1e-6",
                           "--no-plots", "--out", "mc", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "3 of 3 runs met their wall-clock budget" in proc.stderr
    records = [json.loads(line) for line in (tmp_path / "mc" / "runs.jsonl").read_text().splitlines()]
    assert [r["status"] for r in records] == ["incomplete"] * 3
    assert all("wall-clock budget of 1e-06 s exceeded" in r["reason"] for r in records)
    assert json.loads((tmp_path / "mc" / "statistics.json").read_text())["incomplete_runs"] == 3
