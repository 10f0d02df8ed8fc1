"""Faults around output folders and generated trees: nothing a user had is lost. Each test is a
reported reproduction; each checks the exit code, the message's key words, and that every file
the user had is still there byte for byte (or moved where the message says)."""

from __future__ import annotations

import hashlib
import json
import shutil

import pytest

from solardeploy.codegen.generate import IN_PROGRESS, render_tree, tree_differences, write_tree
from solardeploy.modeling.config import load_config_for
from solardeploy.runtime.model_store import COMMITTED_TREE, ModelFilesError, read_tree
from solardeploy.runtime.run_folder import RunFolderError, read_run
from solardeploy.tests.conftest import folder_bytes, solardeploy_cli

MC = ("montecarlo", "--scheduler", "serial", "--runs", "6", "--seed", "1", "--no-plots")


def test_simulate_refuses_a_montecarlo_folder_and_leaves_it_whole(tmp_path):
    assert solardeploy_cli(*MC, "--out", "mc", cwd=tmp_path).returncode == 0
    before = folder_bytes(tmp_path / "mc")
    assert {"runs.jsonl", "sweep.json", "runs.csv", "statistics.json"} <= set(before)
    proc = solardeploy_cli("simulate", "--scenario", "free", "--no-plots", "--out", "mc", cwd=tmp_path)
    assert proc.returncode == 2
    assert "'mc'" in proc.stderr and "solardeploy montecarlo" in proc.stderr and "Traceback" not in proc.stderr
    assert folder_bytes(tmp_path / "mc") == before
    assert read_run(tmp_path / "mc")["command"] == "montecarlo"


def test_montecarlo_refuses_a_simulate_folder_and_leaves_it_whole(tmp_path):
    assert solardeploy_cli("simulate", "--scenario", "free", "--no-plots", "--out", "sim",
                           cwd=tmp_path).returncode == 0
    before = folder_bytes(tmp_path / "sim")
    proc = solardeploy_cli(*MC, "--out", "sim", cwd=tmp_path)
    assert proc.returncode == 2
    assert "solardeploy simulate" in proc.stderr and "Traceback" not in proc.stderr
    assert folder_bytes(tmp_path / "sim") == before


def test_a_rerun_moves_edited_and_foreign_outputs_aside_and_removes_only_its_own(tmp_path):
    out = tmp_path / "um"
    assert solardeploy_cli("simulate", "--scenario", "free", "friction", "--no-plots", "--out", "um",
                           cwd=tmp_path).returncode == 0
    edited = out / "trajectory_friction.csv"
    edited.write_bytes(edited.read_bytes() + b"note\n")
    edited_bytes = edited.read_bytes()
    (out / "trajectory_mine.csv").write_text("a user's own table named like an output\n")
    (out / "notes.txt").write_text("mine\n")
    proc = solardeploy_cli("simulate", "--scenario", "free", "--no-plots", "--out", "um", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "trajectory_friction.csv" in proc.stderr and "superseded" in proc.stderr
    moved = out / "superseded" / "1"
    assert (moved / "trajectory_friction.csv").read_bytes() == edited_bytes
    assert (moved / "trajectory_mine.csv").read_text().startswith("a user's own table")
    assert (out / "notes.txt").read_text() == "mine\n" and "notes.txt" in proc.stderr
    assert not (out / "trajectory_friction.npz").exists()  # the earlier run's own, unchanged: removed
    record = read_run(out)
    assert record["status"] == "complete" and "trajectory_free.csv" in record["files"]
    assert sorted(record["superseded"]) == ["trajectory_friction.csv", "trajectory_mine.csv"]


@pytest.mark.parametrize("name", ["..", "../victim.txt", "/etc/hostname", "sub/x.csv"])
def test_a_record_naming_a_path_outside_the_folder_is_refused(tmp_path, name):
    out = tmp_path / "out"
    out.mkdir()
    (tmp_path / "victim.txt").write_text("keep me\n")
    (out / "run.json").write_text(json.dumps({"command": "simulate", "status": "complete",
                                              "files": {name: "0" * 64}}))
    proc = solardeploy_cli("simulate", "--scenario", "free", "--no-plots", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "not a file of the folder" in proc.stderr and "Traceback" not in proc.stderr
    assert (tmp_path / "victim.txt").read_text() == "keep me\n"
    with pytest.raises(RunFolderError, match="not a file of the folder"):
        read_run(out)


def test_a_damaged_record_is_refused_not_overwritten(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "run.json").write_text("{ not json")
    (out / "summary.json").write_text("{}")
    before = folder_bytes(out)
    proc = solardeploy_cli("simulate", "--scenario", "free", "--no-plots", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 2 and "not a solardeploy run record" in proc.stderr
    assert folder_bytes(out) == before


def test_generate_of_one_law_keeps_the_other_models_of_the_tree(tmp_path):
    tree = tmp_path / "tree"
    shutil.copytree(COMMITTED_TREE, tree, ignore=shutil.ignore_patterns("__pycache__"))
    patched = tree / "array3_stribeck" / "array3_stribeck.c"
    patched.write_bytes(patched.read_bytes() + b"/* a user's patch */\n")
    stribeck = {rel: data for rel, data in folder_bytes(tree).items() if rel.startswith("array3_stribeck/")}
    proc = solardeploy_cli("generate", "--friction", "lugre", "--no-compile", "--out", str(tree), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    after = folder_bytes(tree)
    assert {rel: after[rel] for rel in stribeck} == stribeck  # every file, the patched one too
    manifest = json.loads((tree / "manifest.json").read_text())
    assert {"array3_stribeck", "array3_lugre"} <= set(manifest["models"])
    assert read_tree(tree, "array3_lugre") is not None
    with pytest.raises(ModelFilesError, match=r"array3_stribeck\.c does not match"):
        read_tree(tree, "array3_stribeck")  # the runtime compiles the tree's C: a patched file is named
    committed = json.loads((COMMITTED_TREE / "manifest.json").read_text())
    rel = "array3_stribeck/array3_stribeck.c"
    assert manifest["files"][rel] == committed["files"][rel]  # the hand patch stays detectable
    check = solardeploy_cli("generate", "--check", "--friction", "lugre", "--out", str(tree), cwd=tmp_path)
    assert check.returncode == 0, check.stderr


class _KilledAfter(dict):
    """A tree's files whose writing stops (as a SIGKILL would) after ``n`` files."""

    def __init__(self, files: dict[str, bytes], n: int) -> None:
        super().__init__(files)
        self.left = n

    def __getitem__(self, key: str) -> bytes:
        if key != "manifest.json":
            self.left -= 1
            if self.left < 0:
                raise KeyboardInterrupt("killed while writing")
        return super().__getitem__(key)


def test_a_generation_killed_while_writing_a_new_folder_is_completed_by_the_rerun(tmp_path):
    files, _ = render_tree([load_config_for(panels=1)])
    tree = tmp_path / "tree"
    with pytest.raises(KeyboardInterrupt):
        write_tree(_KilledAfter(files, 3), tree)
    assert (tree / IN_PROGRESS).exists() and not (tree / "manifest.json").exists()
    proc = solardeploy_cli("generate", "--panels", "1", "--friction", "stribeck", "--no-compile",
                           "--out", str(tree), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert tree_differences(files, tree) == [] and not (tree / IN_PROGRESS).exists()
    assert read_tree(tree, "array1_stribeck") is not None


def test_generate_removes_an_obsolete_file_only_while_it_is_unedited(tmp_path):
    files, _ = render_tree([load_config_for(panels=1)])
    tree = tmp_path / "tree"
    write_tree(files, tree)
    manifest = json.loads(files["manifest.json"])
    extra = {"array1_stribeck/obsolete.casadi": b"old", "array1_stribeck/edited.casadi": b"old"}
    manifest["files"].update({rel: hashlib.sha256(data).hexdigest() for rel, data in extra.items()})
    older = {**files, **extra, "manifest.json": json.dumps(manifest).encode()}
    write_tree(older, tree)
    (tree / "array1_stribeck" / "edited.casadi").write_bytes(b"edited by hand")
    kept = write_tree(files, tree)
    assert not (tree / "array1_stribeck" / "obsolete.casadi").exists()
    assert (tree / "array1_stribeck" / "edited.casadi").read_bytes() == b"edited by hand"
    assert kept == ["array1_stribeck/edited.casadi"]
