"""Records read back by ``solardeploy report`` and ``animate``, planted or damaged (issue 46): each
shape the readers use is in its schema, so a record that departs from it is one line naming the
file and the key (exit 2), never a KeyError, RecursionError or numpy's pickle message."""

from __future__ import annotations

import hashlib
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from solardeploy.tests.conftest import solardeploy_cli


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("recorded")
    proc = solardeploy_cli("simulate", "--scenario", "free", "--no-plots", "--out", "run", cwd=folder)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return folder / "run"


def _planted(recorded: Path, target: Path, name: str, data: bytes) -> Path:
    """A copy of the run with ``name`` replaced by ``data``, its run.json hash updated to match (a
    planted file that passes the hash check: the shape check is what must refuse it)."""
    shutil.copytree(recorded, target)
    (target / name).write_bytes(data)
    record = json.loads((target / "run.json").read_text())
    record["files"][name] = hashlib.sha256(data).hexdigest()
    (target / "run.json").write_text(json.dumps(record))
    return target


def _summary(recorded: Path, change) -> bytes:
    document = json.loads((recorded / "summary.json").read_text())
    change(document)
    return json.dumps(document).encode()


def _npz(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _free(d):
    return d["scenarios"]["free"]


SUMMARY_CASES = [
    ("events_of_empty_objects", lambda d: _free(d).__setitem__("events", [{}]),
     r"key 'scenarios/free/events/0': must contain \['event', 'hinge', 't_s'\]"),
    ("latch_outcomes_of_empty_objects", lambda d: _free(d).__setitem__("latch_outcomes", [{}]),
     r"key 'scenarios/free/latch_outcomes/0': must contain \['hinge', 'outcome'\]"),
    ("machine_a_string", lambda d: d["provenance"].__setitem__("machine", "x"),
     r"key 'provenance/machine': must be object"),
    ("non_finite_bogus", lambda d: d.__setitem__("non_finite", {"/scenarios/free/settling_time_s": "Bogus"}),
     r"key 'non_finite/.*': must be one of \['Infinity', '-Infinity', 'NaN'\]"),
]


@pytest.mark.parametrize(("change", "message"), [c[1:] for c in SUMMARY_CASES],
                         ids=[c[0] for c in SUMMARY_CASES])
def test_a_summary_of_another_shape_is_refused_naming_the_key(recorded, tmp_path, change, message):
    import re

    folder = _planted(recorded, tmp_path / "run", "summary.json", _summary(recorded, change))
    proc = solardeploy_cli("report", str(folder), cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert re.search(r"summary\.json: " + message, proc.stderr), proc.stderr


def test_a_summary_nested_deeper_than_a_reader_follows_is_refused(recorded, tmp_path):
    deep = b"[" * 100_000 + b"]" * 100_000
    folder = _planted(recorded, tmp_path / "run", "summary.json", deep)
    proc = solardeploy_cli("report", str(folder), cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "summary.json: arrays or objects nested too deep to read" in proc.stderr


NPZ_CASES = [
    ("no_columns", lambda table: _npz(data=table["data"]), "trajectory_free.npz: holds no columns"),
    ("object_array", lambda table: _npz(data=np.array([{"a": 1}], dtype=object), columns=table["columns"]),
     "trajectory_free.npz: not a trajectory solardeploy wrote (it holds Python objects, which are never"),
    ("random_bytes", lambda table: bytes(range(256)) * 10, "trajectory_free.npz: not a"),
    ("columns_of_another_count", lambda table: _npz(data=table["data"], columns=table["columns"][:3]),
     "are not a trajectory's"),
]


@pytest.mark.parametrize(("make", "message"), [c[1:] for c in NPZ_CASES], ids=[c[0] for c in NPZ_CASES])
@pytest.mark.parametrize("command", ["report", "animate"])
def test_a_trajectory_of_another_shape_is_refused_naming_the_file(recorded, tmp_path, make, message, command):
    with np.load(recorded / "trajectory_free.npz") as table:
        data = make(table)
    folder = _planted(recorded, tmp_path / "run", "trajectory_free.npz", data)
    args = ("report", str(folder)) if command == "report" else ("animate", str(folder), "--out", "a.gif")
    proc = solardeploy_cli(*args, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert message in proc.stderr, proc.stderr
    assert not (tmp_path / "a.gif").exists()
