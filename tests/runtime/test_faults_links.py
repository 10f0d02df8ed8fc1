"""A shared output folder where someone planted a link, a FIFO or a folder: nothing is written,
moved or read through it. Each case was a reproduction on the code before the folder handle
(runtime/folder_files.py): a write that left the folder, a read that embedded an outside file, a
command that blocked forever or ended in a traceback."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import pytest

from solardeploy.cli import main
from solardeploy.runtime.folder_files import Folder, UnsafeFileError
from solardeploy.runtime.run_folder import claim, read_run
from solardeploy.tests.conftest import folder_bytes, solardeploy_cli

SIMULATE = ("simulate", "--scenario", "free", "--no-plots")
MONTECARLO = ("montecarlo", "--scheduler", "serial", "--runs", "2", "--no-plots")
#: a name of every kind of file each command writes (or, resuming, reads)
SIMULATE_NAMES = ("summary.json", "trajectory_free.csv", "trajectory_free.npz", "hinge_angles.svg",
                  "config.toml", "report.html", "run.json")
MONTECARLO_NAMES = ("runs.jsonl", "sweep.json", "runs.csv", "statistics.json", "runs.rejected.jsonl",
                    "distributions.png", "config.toml", "report.html", "run.json")
KINDS = ("dangling link", "link to a file", "FIFO", "folder")


def _plant(folder: Path, name: str, kind: str, outside: Path) -> None:
    """``folder/name`` as ``kind``; ``outside``: the folder a link points into."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / name
    if kind == "dangling link":
        target.symlink_to(outside / f"created-{name}")
    elif kind == "link to a file":
        victim = outside / f"victim-{name}"
        victim.write_text("a file outside the folder\n")
        target.symlink_to(victim)
    elif kind == "FIFO":
        os.mkfifo(target)
    else:
        target.mkdir()
        (target / "inside").write_text("keep\n")


def _outside_untouched(outside: Path) -> None:
    for p in outside.iterdir():
        assert p.name.startswith("victim-"), f"{p} was created outside the folder"
        assert p.read_text() == "a file outside the folder\n", f"{p} was written through a link"


def _run(capsys, *args: str) -> tuple[int, str]:
    code = main(list(args))
    return code, capsys.readouterr().err


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", SIMULATE_NAMES)
def test_simulate_refuses_a_planted_name_and_writes_nothing_through_it(tmp_path, capsys, name, kind):
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    out = tmp_path / "out"
    _plant(out, name, kind, outside)
    code, err = _run(capsys, *SIMULATE, "--out", str(out))
    assert code == 2, err
    assert name in err and "Traceback" not in err
    assert {"dangling link": "symbolic link", "link to a file": "symbolic link", "FIFO": "a FIFO",
            "folder": "a directory"}[kind] in err
    _outside_untouched(outside)
    assert sorted(p.name for p in out.iterdir()) == [name]  # nothing written beside it either


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", MONTECARLO_NAMES)
def test_montecarlo_refuses_a_planted_name_and_writes_nothing_through_it(tmp_path, capsys, name, kind):
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    out = tmp_path / "mc"
    _plant(out, name, kind, outside)
    code, err = _run(capsys, *MONTECARLO, "--out", str(out))
    assert code == 2, err
    assert name in err and "Traceback" not in err
    _outside_untouched(outside)
    assert sorted(p.name for p in out.iterdir()) == [name]


def test_a_planted_temporary_of_the_record_is_not_written_through(tmp_path):
    """The record's temporary was `.run.json.<pid>.tmp`: a link of that name (pid known to the
    planter) made the run overwrite the link's target with the run record."""
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / f".run.json.{os.getpid()}.tmp").symlink_to(victim)
    run = claim(out, "simulate")
    try:
        run.start()
    finally:
        run.release()
    assert victim.read_text() == "keep me\n"
    assert json.loads((out / "run.json").read_text())["status"] == "running"


def test_a_superseded_link_to_another_folder_moves_nothing_out(tmp_path, capsys):
    out, other = tmp_path / "out", tmp_path / "other"
    other.mkdir()
    assert _run(capsys, *SIMULATE, "--out", str(out))[0] == 0
    edited = out / "trajectory_free.csv"
    edited.write_bytes(edited.read_bytes() + b"a user's note\n")
    (out / "superseded").symlink_to(other, target_is_directory=True)
    before = folder_bytes(out)
    code, err = _run(capsys, *SIMULATE, "--out", str(out))
    assert code == 2 and "superseded" in err and "symbolic link" in err and "Traceback" not in err
    assert list(other.iterdir()) == []
    assert folder_bytes(out) == before


def test_a_write_is_not_followed_even_when_the_link_appears_after_the_check(tmp_path):
    """The output's name is checked again just before the rename: a link planted while the bytes
    were written is refused, and nothing reaches its target."""
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    with Folder.open(tmp_path / "out", create=True) as folder:
        def fill(fh):
            fh.write(b"data")
            (tmp_path / "out" / "summary.json").symlink_to(victim)

        with pytest.raises(UnsafeFileError, match="symbolic link"):
            folder.write("summary.json", fill)
    assert victim.read_text() == "keep me\n"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["summary.json"]  # no temporary left


# ----------------------------------------------------------------------------- report's reads
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("links") / "run"
    proc = solardeploy_cli("simulate", "--out", str(folder), cwd=folder.parent)  # the default run
    assert proc.returncode == 0, proc.stderr
    return folder


def _copy(run: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(run, out)
    return out


def _rerecord(folder: Path, name: str) -> None:
    """What someone with write access can do as well: record the file's new hash in run.json."""
    record = json.loads((folder / "run.json").read_text())
    record["files"][name] = hashlib.sha256((folder / name).read_bytes()).hexdigest()
    (folder / "run.json").write_text(json.dumps(record))


@pytest.mark.parametrize("name", ["hinge_angles.svg", "summary.json", "config.toml"])
def test_report_does_not_follow_a_recorded_file_that_is_a_link(finished_run, tmp_path, capsys, name):
    """The link's target holds the recorded bytes: only the link rule stops the read."""
    out = _copy(finished_run, tmp_path)
    outside = tmp_path / f"outside-{name}"
    shutil.move(out / name, outside)
    (out / name).symlink_to(outside)
    before = (out / "report.html").read_bytes()
    code, err = _run(capsys, "report", str(out))
    assert code == 2 and name in err and "symbolic link" in err and "Traceback" not in err
    assert (out / "report.html").read_bytes() == before


@pytest.mark.parametrize("kind", ["FIFO", "folder"])
def test_report_refuses_a_fifo_or_folder_in_place_of_a_recorded_file(finished_run, tmp_path, capsys, kind):
    out = _copy(finished_run, tmp_path)
    (out / "summary.json").unlink()
    os.mkfifo(out / "summary.json") if kind == "FIFO" else (out / "summary.json").mkdir()
    code, err = _run(capsys, "report", str(out))
    assert code == 2 and "summary.json" in err and "Traceback" not in err


def test_report_refuses_a_summary_the_record_does_not_list(finished_run, tmp_path, capsys):
    out = _copy(finished_run, tmp_path)
    record = json.loads((out / "run.json").read_text())
    del record["files"]["summary.json"]
    (out / "run.json").write_text(json.dumps(record))
    code, err = _run(capsys, "report", str(out))
    assert code == 2 and "summary.json" in err and "not a file of the recorded run" in err


@pytest.mark.parametrize(("content", "named"), [
    ('{"x": 1}', "the top level"),
    ("[1, 2]", "the top level"),
    ("{not json", "not valid JSON"),
    ("STRING-FOR-NUMBER", "scenarios/free/friction_work_J"),
    ("SHORT-LIST", "scenarios/free/peak_radial_load_N"),
])
def test_report_names_the_file_and_key_of_a_summary_of_the_wrong_shape(finished_run, tmp_path, capsys, content,
                                                                         named):
    out = _copy(finished_run, tmp_path)
    if content in ("STRING-FOR-NUMBER", "SHORT-LIST"):
        summary = json.loads((out / "summary.json").read_text())
        if content == "STRING-FOR-NUMBER":
            summary["scenarios"]["free"]["friction_work_J"] = "a lot"
        else:
            summary["scenarios"]["free"]["peak_radial_load_N"] = [1.0]
        content = json.dumps(summary)
    (out / "summary.json").write_text(content)
    _rerecord(out, "summary.json")
    code, err = _run(capsys, "report", str(out))
    assert code == 2, err
    assert "summary.json" in err and named in err and "Traceback" not in err


@pytest.mark.parametrize(("key", "value"), [("provenance", "abc"), ("failures", ["x"]), ("files", [1]),
                                             ("status", 3)])
def test_report_names_the_key_of_a_run_record_of_the_wrong_shape(finished_run, tmp_path, capsys, key, value):
    out = _copy(finished_run, tmp_path)
    record = json.loads((out / "run.json").read_text())
    record[key] = value
    (out / "run.json").write_text(json.dumps(record))
    code, err = _run(capsys, "report", str(out))
    assert code == 2, err
    assert "run.json" in err and key in err and "Traceback" not in err


def test_every_json_of_a_run_and_a_sweep_is_strict_json(finished_run, tmp_path):
    """No Infinity or NaN (JavaScript's JSON.parse and jq refuse them): a non-finite value is null,
    and the file's non_finite object says what it was. The frictionless scenario's static
    motorization ratio is infinite."""
    def strict(text: str):
        def refuse(constant):
            raise ValueError(f"{constant} is not JSON")
        return json.loads(text, parse_constant=refuse)

    proc = solardeploy_cli("montecarlo", "--scheduler", "serial", "--runs", "2", "--scenario", "free",
                           "--no-plots", "--out", "mc", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    files = [*finished_run.glob("*.json"), *(tmp_path / "mc").glob("*.json")]
    assert {p.name for p in files} >= {"summary.json", "run.json", "statistics.json", "sweep.json"}
    for path in files:
        strict(path.read_text())
    for line in (tmp_path / "mc" / "runs.jsonl").read_text().splitlines():
        strict(line)
    summary = strict((finished_run / "summary.json").read_text())
    free = summary["scenarios"]["free"]
    assert free["static_motorization_ratio"] == [None] * 4
    assert summary["non_finite"]["/scenarios/free/static_motorization_ratio/0"] == "Infinity"
    # solardeploy's own reader puts the values back: the report shows them as before
    # (None read as a number would show '-'; the restored infinities read 'no resistance')
    assert "no resistance at any hinge" in (finished_run / "report.html").read_text()
    assert read_run(finished_run)["status"] == "complete"


def test_a_planted_record_removes_nothing_it_names_outside_the_commands_outputs(tmp_path, capsys):
    """run.json planted to list notes.txt (a name simulate never writes) with that file's true hash:
    the next simulate refuses the record by name and removes nothing (it deleted notes.txt before)."""
    out = tmp_path / "out"
    out.mkdir()
    notes = out / "notes.txt"
    notes.write_text("my notes\n")
    digest = hashlib.sha256(notes.read_bytes()).hexdigest()
    (out / "run.json").write_text(json.dumps({"command": "simulate", "status": "complete",
                                              "files": {"notes.txt": digest}}))
    before = folder_bytes(out)
    code, err = _run(capsys, *SIMULATE, "--out", str(out))
    assert code == 2
    line = err.strip().splitlines()[-1]
    assert "records 'notes.txt', which simulate never writes" in line and "nothing was moved or removed" in line
    assert folder_bytes(out) == before


OUTPUT_PATH_CASES = [
    ("dangling_link_out", ("simulate", "--scenario", "free", "--no-plots"), "lnk",
     "is a link to '/nonexistent/target', which does not exist"),
    ("name_of_300_characters", ("simulate", "--scenario", "free", "--no-plots"), "x" * 300,
     "has 300 bytes; a name holds at most 255 here"),
    ("montecarlo_name_of_300_characters", ("montecarlo", "--runs", "2", "--scheduler", "serial"), "y" * 300,
     "has 300 bytes; a name holds at most 255 here"),
    ("examples_into_a_file", ("examples",), "afile", "is an existing file, not a folder"),
    ("examples_into_a_dangling_link", ("examples",), "lnk", "which does not exist"),
    ("fmu_into_a_folder", ("fmu",), "adir",
     "is a folder; give the FMU's file name (e.g. 'adir/array3_stribeck.fmu')"),
    ("tune_into_a_name_of_300_characters", ("tune",), "z" * 296 + ".toml", "a name holds at most 255 here"),
]


@pytest.mark.parametrize(("command", "out", "message"), [c[1:] for c in OUTPUT_PATH_CASES],
                         ids=[c[0] for c in OUTPUT_PATH_CASES])
def test_an_output_path_the_file_system_cannot_take_is_refused_in_one_line(tmp_path, command, out, message):
    """Each raised FileExistsError, OSError (name too long), NotADirectoryError or IsADirectoryError:
    now exit 2 and one line, and the link, the file and the folder are left as they were."""
    (tmp_path / "lnk").symlink_to("/nonexistent/target")
    (tmp_path / "afile").write_text("the user's\n")
    (tmp_path / "adir").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    proc = solardeploy_cli(*command, "--out", out, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert message in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (tmp_path / "afile").read_text() == "the user's\n"
    assert os.readlink(tmp_path / "lnk") == "/nonexistent/target"


def test_an_fmu_request_takes_str_paths_and_names_a_wrong_type():
    from solardeploy.modeling.config import load_config
    from solardeploy.pipeline import FmuRequest

    assert FmuRequest(load_config(), "model.fmu").out == Path("model.fmu")
    with pytest.raises(TypeError, match=r"FmuRequest\(out = None\): must be a file name"):
        FmuRequest(load_config(), None)
    with pytest.raises(TypeError, match=r"FmuRequest\(config = 'x'\): must be a Config"):
        FmuRequest("x", "model.fmu")
