"""The validation comparisons: generated functions vs Pinocchio, frictionless deployment vs MuJoCo."""

from __future__ import annotations

import pytest

from modeling.config import load_config_for


@pytest.mark.parametrize("panels", [1, 3])
def test_generated_functions_match_pinocchio(panels):
    pytest.importorskip("pinocchio", reason="pinocchio (pip package 'pin') is not installed")
    from runtime.validate import pinocchio_comparison

    rows = pinocchio_comparison(load_config_for(panels=panels), samples=20, seed=panels)
    assert len(rows) == 3
    for row in rows:
        assert row["max_relative_difference"] < 1e-9, row


def test_frictionless_deployment_matches_mujoco(tmp_path):
    """Both integrate the same 40 s deployment; MuJoCo's RK4 at 1e-4 s holds the latch torque over
    each step, so after contact the difference is O(1e-4 s) impact timing: under 1e-3 rad."""
    pytest.importorskip("mujoco", reason="mujoco is not installed")
    from runtime.validate import mujoco_comparison

    rows = mujoco_comparison(load_config_for(), tmp_path)
    for row in rows:
        assert row["pass"], row
    assert (tmp_path / "validate_mujoco.png").exists()
    by_name = {r["comparison"].split(" [")[0]: r for r in rows}
    assert by_name["MuJoCo: hinge angles, 0-40 s"]["max_difference"] < 1e-3
