"""solardeploy examples: the shipped examples written out, each a valid configuration or script of
the installed package; a folder holding other contents is refused before anything is written."""

from __future__ import annotations

import tomllib

from solardeploy.runtime.examples import shipped_examples
from solardeploy.tests.conftest import folder_bytes, solardeploy_cli


def test_the_shipped_examples_round_trip_and_validate(tmp_path):
    shipped = shipped_examples()
    assert {"arrays/reference.toml", "arrays/ground_test.toml", "tuning/mechanism.toml",
            "basilisk/deploy_with_mrp_feedback.py"} <= set(shipped)
    proc = solardeploy_cli("examples", "--out", "ex", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert folder_bytes(tmp_path / "ex") == shipped  # every file, byte for byte
    for rel in shipped:
        if rel.startswith("arrays/"):
            check = solardeploy_cli("config", f"ex/{rel}", cwd=tmp_path)
            assert check.returncode == 0 and "valid" in check.stdout, (rel, check.stderr)
        elif rel.endswith(".toml"):
            assert "tuning" in tomllib.loads(shipped[rel].decode())
    again = solardeploy_cli("examples", "--out", "ex", cwd=tmp_path)
    assert again.returncode == 0 and "wrote 0 of the" in again.stdout


def test_a_folder_with_other_contents_is_refused_before_anything_is_written(tmp_path):
    (tmp_path / "ex" / "arrays").mkdir(parents=True)
    (tmp_path / "ex" / "arrays" / "reference.toml").write_text("# my own\n")
    proc = solardeploy_cli("examples", "--out", "ex", cwd=tmp_path)
    assert proc.returncode != 0 and "arrays/reference.toml exist with other contents" in proc.stderr
    assert folder_bytes(tmp_path / "ex") == {"arrays/reference.toml": b"# my own\n"}
